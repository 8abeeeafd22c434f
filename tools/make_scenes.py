#!/usr/bin/env python
"""Generate the built-in scenes of :mod:`trajopt.scenes` and check them independently.

The YAML files in ``trajopt/scenes/data/`` are written by this script and
committed; rerunning it must reproduce them byte for byte (a test checks
this).  Every random choice comes from ``numpy.random.default_rng`` with a
fixed seed (``SEEDS``); every number written is rounded, so the files do not
depend on the last bit of floating point.

Usage (from the repository root)::

    python tools/make_scenes.py             # write trajopt/scenes/data/*.yaml
    python tools/make_scenes.py --check     # exit 1 if a file differs from what would be written
    python tools/make_scenes.py --verify    # print the figures quoted in docs/scenes.md
    python tools/make_scenes.py --search paper000-env2   # first seed >= 0 meeting the criteria

The figures of ``--verify`` come from geometry written here, independently of
``trajopt.world`` (own signed distances, own visibility graph, own grid
search):

* 2D scenes and the threat fields of paper 000 (at a fixed altitude, where
  each inflated zone is a disc): the shortest path of a visibility graph
  whose nodes lie on polygons circumscribing the inflated obstacles.  Every
  edge is checked exactly against every obstacle, so the path is feasible and
  its length is an upper bound on the true shortest length (within about
  0.1 % of it).
* 3D scenes: Dijkstra on a 26-connected grid whose nodes keep a clearance of
  at least ``inflation + h*sqrt(3)/2`` (so every grid edge is free, the
  distance being 1-Lipschitz), then greedy shortcutting and waypoint
  straightening with segments checked at a sample spacing ``s`` against
  ``inflation + s/2``, every segment within ``vehicle.max_pitch_deg``.
  Again a feasible path, so an upper bound.
* Threat fields also get a lower estimate: the same graph with every zone
  shrunk to its smallest cross-section over the altitude band; the
  projection of any feasible 3D path avoids those discs.

Moving obstacles are left out of the shortest-path search; the path found is
then flown at ``vehicle.cruise_speed`` (time = arc length / cruise speed, as
the planners time moving obstacles) and its clearance to the moving
obstacles is reported.  When it is positive the figure is also the shortest
path of the scene with its moving obstacles.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
DATA_DIR = ROOT / "trajopt" / "scenes" / "data"
if str(ROOT) not in sys.path:  # run as a script from a checkout without an install
    sys.path.insert(0, str(ROOT))

from trajopt.scenes import SUMMARIES  # noqa: E402  (after the sys.path fix above)

# ---------------------------------------------------------------------------
# YAML writer: a fixed layout, so the files diff well and never depend on the
# version of PyYAML.
# ---------------------------------------------------------------------------

_PLAIN = re.compile(r"[A-Za-z][A-Za-z0-9_.-]*")


def _scalar(x: Any) -> str:
    """One YAML 1.1 scalar (the dialect PyYAML reads).

    Integral floats are written as integers; a float with an exponent gets a
    decimal point and a signed exponent (``1.0e+10``), which YAML 1.1 needs to
    read it as a float and not as a string.
    """
    if x is None:
        return "null"
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int | np.integer):
        return str(int(x))
    if isinstance(x, float | np.floating):
        x = float(x)
        if not math.isfinite(x):
            raise ValueError(f"not finite: {x}")
        if abs(x) >= 1e7 or (x != 0.0 and abs(x) < 1e-4):
            mant, exp = f"{x:e}".split("e")
            mant = mant.rstrip("0")
            mant = mant + "0" if mant.endswith(".") else mant
            return f"{mant}e{int(exp):+03d}"
        if x.is_integer():
            return str(int(x))
        return repr(x)
    if isinstance(x, str):
        plain = _PLAIN.fullmatch(x) is not None and yaml.safe_load(x) == x
        return x if plain else json.dumps(x)
    raise TypeError(f"cannot write {type(x).__name__} to YAML")


def _flow(v: Any) -> str:
    """A value in YAML flow style (``{a: 1, b: [2, 3]}``)."""
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_flow(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_flow(x) for x in v) + "]"
    return _scalar(v)


def to_yaml(scene: dict[str, Any], header: list[str]) -> str:
    """Render a scene dictionary of ``spec/scene.md`` as YAML text.

    Parameters
    ----------
    scene : dict
        Top-level keys in the order of the spec; ``bounds``, ``vehicle`` and
        ``formation`` become block mappings, each obstacle one flow mapping on
        its own line (static obstacles first, then the moving ones).
    header : list of str
        Comment lines written first (without the ``#``).

    Returns
    -------
    str
        The file text, ending with a newline.
    """
    lines = [f"# {h}".rstrip() for h in header]
    for key, value in scene.items():
        if key in ("bounds", "vehicle"):
            lines.append(f"{key}:")
            lines.extend(f"  {k}: {_flow(v)}" for k, v in value.items())
        elif key == "obstacles":
            lines.append("obstacles:")
            moving_seen = False
            for ob in value:
                ((kind, body),) = ob.items()
                if "velocity" in body and not moving_seen:
                    lines.append("  # moving: constant velocity (m/s) from t = 0")
                    moving_seen = True
                lines.append(f"  - {kind}: {_flow(body)}")
        elif key == "formation":
            lines.append("formation:")
            lines.append("  followers:")
            lines.extend(f"    - offset: {_flow(f['offset'])}" for f in value["followers"])
            lines.extend(f"  {k}: {_flow(v)}" for k, v in value.items() if k != "followers")
        else:
            lines.append(f"{key}: {_flow(value)}")
    text = "\n".join(lines) + "\n"
    if yaml.safe_load(text) != scene:  # the writer must be lossless
        raise AssertionError(f"YAML round trip changed scene {scene.get('name')!r}")
    return text


# ---------------------------------------------------------------------------
# Small helpers shared by the builders
# ---------------------------------------------------------------------------


def _r(x: Any, nd: int) -> Any:
    """Round a number or nested list to ``nd`` decimals (negative: to tens, ...).

    Rounded values are returned as ``int`` when ``nd <= 0`` so the files show
    ``1750`` and not ``1750.0``.
    """
    if isinstance(x, list | tuple | np.ndarray):
        return [_r(v, nd) for v in x]
    v = round(float(x), nd)
    v = 0.0 if v == 0.0 else v  # no "-0.0"
    return int(v) if nd <= 0 else v


def _rotation_rpy(rpy_deg: Any) -> np.ndarray:
    """``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (intrinsic Z-Y-X), as ``spec/scene.md`` boxes use."""
    r, p, y = np.radians(np.asarray(rpy_deg, dtype=float))
    rz = np.array([[np.cos(y), -np.sin(y), 0.0], [np.sin(y), np.cos(y), 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[np.cos(p), 0.0, np.sin(p)], [0.0, 1.0, 0.0], [-np.sin(p), 0.0, np.cos(p)]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(r), -np.sin(r)], [0.0, np.sin(r), np.cos(r)]])
    return rz @ ry @ rx


def _random_hull(rng: np.random.Generator, center: np.ndarray, radius: float, k: int) -> np.ndarray:
    """``k`` points on a sphere (circle in 2D) around ``center``, radii in [0.6, 1] * radius.

    Their convex hull is a full-dimensional convex polytope (checked by the
    caller through :class:`_Hull`).
    """
    d = center.shape[0]
    u = rng.normal(size=(k, d))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return center + u * (radius * rng.uniform(0.6, 1.0, size=(k, 1)))


# ---------------------------------------------------------------------------
# Scenes
# ---------------------------------------------------------------------------

#: Seeds of the random scenes.  Each is the first seed >= 0 whose scene meets
#: the scene's acceptance criteria (``CRITERIA``); ``--search NAME`` finds it.
SEEDS: dict[str, int] = {
    "paper000-env1": 27,
    "paper000-env2": 49,
    "paper000-env3": 62,
    "paper001-2d-simple": 35,
    "paper001-2d-complex": 4,
    "paper001-3d-simple": 3,
}

# --- paper 000: threat fields ------------------------------------------------

P000 = {
    "bounds": {"min": [0, 0, 0], "max": [20000, 20000, 2000]},
    "altitude": [100, 1500],
    "start": [1750, 8500, 600],
    "goal": [18000, 11400, 600],
    "margin": 200,
    "vehicle": {
        "radius": 10,
        "max_pitch_deg": 20,
        "max_turn_deg": 60,
        "min_turn_radius": 400,
        "max_speed": 60,
        "max_accel": 8,
        "cruise_speed": 50,
    },
    "formation": {
        "followers": [{"offset": [-150, -150, -150]}],
        "separation": 100,
        "gains": {"k0": 5.0, "c": 0.1, "m": 1.0e10},
    },
}
#: Zones per environment (env1 moderately dense, env2 and env3 denser).
P000_ZONES = {"paper000-env1": 12, "paper000-env2": 16, "paper000-env3": 20}
#: Radar hemispheres: radius range (m); artillery cylinders: radius range, z extent.
P000_RADAR_R = (1800.0, 2800.0)
P000_ART_R = (900.0, 1600.0)
P000_ART_Z = [0, 2000]
#: Zone centres are drawn in this box (x range, y range), m.
P000_AREA = ((3500.0, 16500.0), (2500.0, 17500.0))
#: Horizontal keep-out around start and goal beyond the inflated zone, m.
P000_CLEAR = 500.0


def paper000(name: str, seed: int) -> dict[str, Any]:
    """A threat field after paper 000: radar hemispheres and artillery cylinders.

    Half the zones (on average) are radar zones, spheres centred on the
    ground (hemispheres) of radius 1.8-2.8 km: at least the top of the
    altitude band plus the inflation, so no radar zone can be overflown.  The
    others are artillery zones, vertical cylinders of radius 0.9-1.6 km from
    the ground to 2 km, above the band.  Centres are uniform in
    ``P000_AREA`` and kept ``P000_CLEAR`` away (horizontally, beyond the
    inflated radius) from start and goal; all values rounded to 10 m.
    """
    n = P000_ZONES[name]
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = P000_AREA
    inflation = P000["vehicle"]["radius"] + P000["margin"]
    ends = np.array([P000["start"][:2], P000["goal"][:2]], dtype=float)
    zones: list[tuple[str, int, int, int]] = []
    while len(zones) < n:
        radar = bool(rng.random() < 0.5)
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        r = rng.uniform(*(P000_RADAR_R if radar else P000_ART_R))
        x, y, r = _r(x, -1), _r(y, -1), _r(r, -1)
        if np.min(np.hypot(ends[:, 0] - x, ends[:, 1] - y)) < r + inflation + P000_CLEAR:
            continue
        zones.append(("radar" if radar else "artillery", x, y, r))
    obstacles = []
    count = {"radar": 0, "artillery": 0}
    for kind, x, y, r in zones:
        count[kind] += 1
        label = f"{kind}-{count[kind]}"
        if kind == "radar":
            obstacles.append({"sphere": {"center": [x, y, 0], "radius": r, "label": label}})
        else:
            obstacles.append(
                {"cylinder": {"center": [x, y], "radius": r, "z": P000_ART_Z, "label": label}}
            )
    return _assemble(name, P000, obstacles)


def _assemble(name: str, base: dict[str, Any], obstacles: list[dict[str, Any]]) -> dict[str, Any]:
    """The scene dictionary with keys in the order of ``spec/scene.md``."""
    out: dict[str, Any] = {"version": 1, "name": name}
    for key in ("bounds", "altitude", "start", "goal", "margin", "vehicle"):
        if key in base:
            out[key] = base[key]
    out["obstacles"] = obstacles
    if "formation" in base:
        out["formation"] = base["formation"]
    return out


# --- paper 001: 2D maps ------------------------------------------------------

P001_2D = {
    "bounds": {"min": [0, 0], "max": [200, 200]},
    "start": [5, 5],
    "goal": [195, 195],
    "margin": 0,
    "vehicle": {
        "radius": 1.0,
        "max_turn_deg": 60,
        "min_turn_radius": 5,
        "max_speed": 8,
        "max_accel": 6,
        "cruise_speed": 5,
    },
}
#: Left normal of the start-goal diagonal of the 2D maps (towards the north-west).
_PERP = np.array([-1.0, 1.0]) / math.sqrt(2.0)


def _shape_2d(rng: np.random.Generator, center: np.ndarray, size: float) -> dict[str, Any]:
    """A random circle, rectangle or convex polygon of characteristic size ``size`` (m)."""
    kind = ("circle", "rectangle", "polygon")[int(rng.integers(3))]
    c = _r(center, 2)
    if kind == "circle":
        return {"circle": {"center": c, "radius": _r(size, 2)}}
    if kind == "rectangle":
        w, h = size * rng.uniform(1.2, 2.4), size * rng.uniform(0.5, 1.0)
        return {
            "rectangle": {
                "center": c,
                "size": _r([w, h], 2),
                "angle_deg": _r(rng.uniform(0, 180), 1),
            }
        }
    pts = _random_hull(rng, np.asarray(c), size * 1.2, int(rng.integers(5, 9)))
    return {"polygon": {"vertices": _r(_hull_vertices(pts), 2)}}


def _hull_vertices(pts: np.ndarray, hull: Any = None) -> np.ndarray:
    """The extreme points of ``pts`` (counter-clockwise in 2D, by index in 3D).

    ``hull`` is the ``scipy.spatial.ConvexHull`` of ``pts`` when the caller
    has it already.
    """
    from scipy.spatial import ConvexHull

    hull = ConvexHull(pts) if hull is None else hull
    return pts[hull.vertices] if pts.shape[1] == 2 else pts[np.unique(hull.vertices)]


def _movers_2d(specs: list[tuple[float, float, float, float, float]]) -> list[dict[str, Any]]:
    """Moving circles from ``(t, offset, radius, speed, sign)``.

    Each starts at the point ``t`` of the way along the start-goal diagonal,
    displaced ``offset`` metres along its left normal, and moves along the
    normal with ``speed`` (m/s) towards the diagonal (``sign`` = +1) or away
    from it (-1).  Values rounded to 1 cm and 1 cm/s.
    """
    s, g = np.array(P001_2D["start"], float), np.array(P001_2D["goal"], float)
    out = []
    for i, (t, off, radius, speed, sign) in enumerate(specs, 1):
        c = s + t * (g - s) + off * _PERP
        v = -sign * math.copysign(1.0, off) * speed * _PERP
        out.append(
            {
                "circle": {
                    "center": _r(c, 2),
                    "radius": radius,
                    "velocity": _r(v, 2),
                    "label": f"mover-{i}",
                }
            }
        )
    return out


def paper001_2d_simple(name: str, seed: int) -> dict[str, Any]:
    """The simple 2D map of paper 001: 8 medium obstacles near the diagonal, 2 movers.

    Centres are the diagonal point at fraction U(0.2, 0.8) displaced
    U(-40, 40) m along the normal; sizes U(12, 22) m.
    """
    rng = np.random.default_rng(seed)
    s, g = np.array(P001_2D["start"], float), np.array(P001_2D["goal"], float)
    obstacles = []
    for _ in range(8):
        c = s + rng.uniform(0.2, 0.8) * (g - s) + rng.uniform(-40, 40) * _PERP
        obstacles.append(_shape_2d(rng, c, rng.uniform(12, 22)))
    obstacles += _movers_2d([(0.35, 45.0, 5.0, 1.0, 1), (0.7, -40.0, 5.0, 1.5, 1)])
    return _assemble(name, P001_2D, obstacles)


def paper001_2d_complex(name: str, seed: int) -> dict[str, Any]:
    """The complex 2D map of paper 001: two barriers, dense clutter, 4 movers.

    Two long rectangles (6 m thick) lie across the diagonal at 35 % and 65 %
    of the way, the first open only on the north-west side, the second only
    on the south-east side, so every path zig-zags.  28 clutter obstacles,
    centres uniform in [15, 185]^2 and at least 25 m from start and goal,
    sizes U(5, 11) m.
    """
    rng = np.random.default_rng(seed)
    s, g = np.array(P001_2D["start"], float), np.array(P001_2D["goal"], float)
    obstacles = []
    # barrier across the diagonal: from `lo` to `hi` metres along the left normal
    for i, (t, lo, hi) in enumerate([(0.35, -110.0, 28.0), (0.65, -28.0, 110.0)], 1):
        c = s + t * (g - s) + 0.5 * (lo + hi) * _PERP
        obstacles.append(
            {
                "rectangle": {
                    "center": _r(c, 2),
                    "size": [_r(hi - lo, 2), 6.0],
                    "angle_deg": 135.0,
                    "label": f"barrier-{i}",
                }
            }
        )
    while len(obstacles) < 30:
        c = rng.uniform(15, 185, size=2)
        if min(np.linalg.norm(c - s), np.linalg.norm(c - g)) < 25:
            continue
        obstacles.append(_shape_2d(rng, c, rng.uniform(5, 11)))
    obstacles += _movers_2d(
        [
            (0.25, -30.0, 4.0, 1.0, 1),
            (0.5, -35.0, 4.0, 0.8, 1),
            (0.5, 40.0, 4.0, 1.2, 1),
            (0.8, 30.0, 4.0, 1.5, 1),
        ]
    )
    return _assemble(name, P001_2D, obstacles)


# --- paper 001: 3D cube -------------------------------------------------------

P001_3D = {
    "bounds": {"min": [0, 0, 0], "max": [20, 20, 20]},
    "altitude": [0.5, 19.5],
    "start": [1, 1, 1],
    "goal": [19, 19, 19],
    "margin": 0,
    "vehicle": {
        "radius": 0.3,
        "max_pitch_deg": 45,
        "max_turn_deg": 90,
        "min_turn_radius": 1.0,
        "max_speed": 3,
        "max_accel": 4,
        "cruise_speed": 2,
    },
}


def _solid_3d(rng: np.random.Generator, center: np.ndarray, size: float) -> dict[str, Any]:
    """A random oriented box or convex polyhedron of characteristic size ``size`` (m)."""
    c = _r(center, 2)
    if rng.random() < 0.5:
        dims = size * rng.uniform(0.6, 1.6, size=3)
        rpy = [0.0, 0.0, rng.uniform(0, 90)] if rng.random() < 0.5 else rng.uniform(0, 90, size=3)
        return {"box": {"center": c, "size": _r(dims, 2), "rpy_deg": _r(rpy, 1)}}
    pts = _random_hull(rng, np.asarray(c), size * 0.9, int(rng.integers(6, 11)))
    return {"polyhedron": {"vertices": _r(_hull_vertices(pts), 2)}}


#: Formation of paper001-3d-simple and -3d-corridor: two followers behind the leader, left and
#: right, 4 (R + margin) out, separation 2 (R + margin); both fly it certified without slack, the
#: formation reshaping into single file where it does not fit (docs/formation.md).
P001_3D_FORMATION = {
    "followers": [{"offset": [-1.2, 1.2, 0]}, {"offset": [-1.2, -1.2, 0]}],
    "separation": 0.6,
    "gains": {"k0": 5.0, "c": 0.1, "m": 1.0e10},
}


def paper001_3d_simple(name: str, seed: int) -> dict[str, Any]:
    """The simple 3D cube of paper 001: 20 convex solids, 3 slow movers.

    Static solids: centres on the start-goal diagonal at fraction
    U(0.15, 0.85) displaced up to 5 m in a random direction normal to it,
    sizes U(1.5, 3.5) m, each a box or a polyhedron with equal odds.
    Movers are hand-placed (see the code) and move at 0.2-0.3 m/s.
    """
    rng = np.random.default_rng(seed)
    s, g = np.array(P001_3D["start"], float), np.array(P001_3D["goal"], float)
    axis = (g - s) / np.linalg.norm(g - s)
    obstacles = []
    for _ in range(20):
        u = rng.normal(size=3)
        u -= axis * (u @ axis)
        u /= np.linalg.norm(u)
        c = s + rng.uniform(0.15, 0.85) * (g - s) + rng.uniform(0, 5) * u
        obstacles.append(_solid_3d(rng, c, rng.uniform(1.5, 3.5)))
    obstacles += [
        {
            "box": {
                "center": [6.0, 14.0, 8.0],
                "size": [1.5, 1.5, 1.5],
                "rpy_deg": [0.0, 0.0, 0.0],
                "velocity": [0.0, -0.3, 0.0],
                "label": "mover-1",
            }
        },
        {
            "box": {
                "center": [14.0, 6.0, 12.0],
                "size": [2.0, 1.0, 1.0],
                "rpy_deg": [0.0, 0.0, 45.0],
                "velocity": [0.0, 0.0, -0.2],
                "label": "mover-2",
            }
        },
        {
            "polyhedron": {
                "vertices": [
                    [9.0, 9.0, 15.0],
                    [11.0, 9.0, 15.0],
                    [10.0, 11.0, 15.0],
                    [10.0, 10.0, 17.0],
                ],
                "velocity": [0.25, 0.0, 0.0],
                "label": "mover-3",
            }
        },
    ]
    # the formation flown by `trajopt formation` (docs/formation.md): two followers behind the
    # leader, left and right, 4 (R + margin) out, separation 2 (R + margin)
    return _assemble(name, {**P001_3D, "formation": P001_3D_FORMATION}, obstacles)


#: The narrow corridor: wall across the cube at x in [9.5, 10.5], square hole.
CORRIDOR = {"x": (9.5, 10.5), "hole_center": (18.0, 13.0), "hole_size": 1.5}


def paper001_3d_corridor(name: str, seed: int | None = None) -> dict[str, Any]:
    """The narrow-corridor cube of paper 001 (hand-placed, no randomness).

    A 1 m thick wall at x in [9.5, 10.5] spans the whole y-z cross-section of
    the cube (and 1 m beyond it), so start (x = 1) and goal (x = 19) are
    separated except through a square hole of 1.5 m side centred at
    (y, z) = (18, 13).  With R = 0.3 m and margin 0 the hole leaves the
    vehicle centre a 0.9 m square.  The wall is four boxes: below, above,
    south and north of the hole (the side pieces overlap the others by 0.25 m
    so no hairline gap exists).  Two boxes and two polyhedra stand on either
    side of the wall away from the hole; three slow movers stay more than
    5 m from the hole.
    """
    (xa, xb), (hy, hz), w = CORRIDOR["x"], CORRIDOR["hole_center"], CORRIDOR["hole_size"]
    xc, th = 0.5 * (xa + xb), xb - xa
    lo, hi, half = -1.0, 21.0, 0.5 * w

    def slab(label: str, y0: float, y1: float, z0: float, z1: float) -> dict[str, Any]:
        return {
            "box": {
                "center": [xc, 0.5 * (y0 + y1), 0.5 * (z0 + z1)],
                "size": [th, y1 - y0, z1 - z0],
                "rpy_deg": [0.0, 0.0, 0.0],
                "label": label,
            }
        }

    obstacles = [
        slab("wall-below", lo, hi, lo, hz - half),
        slab("wall-above", lo, hi, hz + half, hi),
        slab("wall-south", lo, hy - half, hz - half - 0.25, hz + half + 0.25),
        slab("wall-north", hy + half, hi, hz - half - 0.25, hz + half + 0.25),
        {"box": {"center": [5.0, 6.0, 6.0], "size": [3.0, 2.0, 4.0], "rpy_deg": [0.0, 0.0, 30.0]}},
        {
            "polyhedron": {
                "vertices": [
                    [3.0, 12.0, 10.0],
                    [6.0, 12.0, 10.0],
                    [4.5, 15.0, 10.0],
                    [4.5, 13.0, 14.0],
                ]
            }
        },
        {
            "box": {
                "center": [15.0, 14.0, 14.0],
                "size": [2.0, 4.0, 2.0],
                "rpy_deg": [20.0, 0.0, 45.0],
            }
        },
        {
            "polyhedron": {
                "vertices": [
                    [14.0, 4.0, 8.0],
                    [17.0, 5.0, 8.0],
                    [15.0, 7.0, 8.0],
                    [15.5, 5.5, 11.0],
                    [15.0, 5.0, 6.0],
                ]
            }
        },
        {
            "box": {
                "center": [5.0, 10.0, 16.0],
                "size": [1.5, 1.5, 1.5],
                "rpy_deg": [0.0, 0.0, 0.0],
                "velocity": [0.0, -0.25, 0.0],
                "label": "mover-1",
            }
        },
        {
            "box": {
                "center": [15.0, 9.0, 16.0],
                "size": [1.5, 1.5, 1.5],
                "rpy_deg": [0.0, 0.0, 0.0],
                "velocity": [0.0, 0.0, -0.2],
                "label": "mover-2",
            }
        },
        {
            "polyhedron": {
                "vertices": [
                    [3.0, 15.0, 3.0],
                    [5.0, 15.0, 3.0],
                    [4.0, 17.0, 3.0],
                    [4.0, 16.0, 5.0],
                ],
                "velocity": [0.0, -0.2, 0.0],
                "label": "mover-3",
            }
        },
    ]
    # its formation (docs/formation.md): two abreast, which falls into single file at the hole
    return _assemble(name, {**P001_3D, "formation": P001_3D_FORMATION}, obstacles)


# --- demo -----------------------------------------------------------------------

DEMO = {
    "bounds": {"min": [0, 0, 0], "max": [100, 100, 40]},
    "altitude": [2, 38],
    "start": [8, 10, 10],
    "goal": [92, 88, 18],
    "margin": 1,
    "vehicle": {
        "radius": 1,
        "max_pitch_deg": 30,
        "max_turn_deg": 60,
        "min_turn_radius": 8,
        "max_speed": 10,
        "max_accel": 5,
        "cruise_speed": 6,
    },
}


def demo(name: str, seed: int | None = None) -> dict[str, Any]:
    """The default scene of ``trajopt demo``: one obstacle of each 3D kind plus one more box.

    Hand-placed, static, in a 100 m x 100 m x 40 m box; the straight line
    from start to goal runs through the sphere.
    """
    obstacles = [
        {"sphere": {"center": [35, 38, 12], "radius": 10, "label": "dome"}},
        {"cylinder": {"center": [62, 60], "radius": 8, "z": [0, 30], "label": "tower"}},
        {
            "box": {
                "center": [50, 22, 10],
                "size": [16, 8, 20],
                "rpy_deg": [0, 0, 30],
                "label": "block",
            }
        },
        {
            "box": {
                "center": [30, 70, 8],
                "size": [10, 10, 16],
                "rpy_deg": [0, 0, 0],
                "label": "hangar",
            }
        },
        {
            "polyhedron": {
                "vertices": [[72, 76, 0], [86, 74, 0], [80, 88, 0], [79, 79, 26]],
                "label": "spire",
            }
        },
    ]
    return _assemble(name, DEMO, obstacles)


# --- the catalogue ---------------------------------------------------------------

BUILDERS: dict[str, Callable[[str, int], dict[str, Any]]] = {
    "demo": demo,
    "paper000-env1": paper000,
    "paper000-env2": paper000,
    "paper000-env3": paper000,
    "paper001-2d-simple": paper001_2d_simple,
    "paper001-2d-complex": paper001_2d_complex,
    "paper001-3d-simple": paper001_3d_simple,
    "paper001-3d-corridor": paper001_3d_corridor,
}


def build(name: str) -> dict[str, Any]:
    """The scene dictionary of built-in scene ``name`` (with its fixed seed)."""
    return BUILDERS[name](name, SEEDS.get(name, 0))


def render(name: str) -> str:
    """The YAML text of built-in scene ``name``, header comment included."""
    seed = f", seed {SEEDS[name]}" if name in SEEDS else ""
    header = [
        f"{name}: {SUMMARIES[name]}",
        f"Generated by tools/make_scenes.py ({BUILDERS[name].__name__}{seed}); do not edit by hand:",
        "change the generator and run `python tools/make_scenes.py`.  See docs/scenes.md.",
        "Format: spec/scene.md (version 1).  Units: m, s, deg.",
    ]
    return to_yaml(build(name), header)


def render_all() -> dict[str, str]:
    """YAML text of every built-in scene, by name (what the data directory must hold)."""
    return {name: render(name) for name in BUILDERS}


# ---------------------------------------------------------------------------
# Independent geometry (numpy only): signed distances, visibility graph, grid
# ---------------------------------------------------------------------------


def _seg_point_dist(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance from points ``c`` to segments ``a``-``b``, broadcasting over leading axes."""
    ab = b - a
    den = np.sum(ab * ab, axis=-1)
    t = np.sum((c - a) * ab, axis=-1) / np.where(den > 0.0, den, 1.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(a + t[..., None] * ab - c, axis=-1)


@dataclass
class _Shape:
    """A convex obstacle of the checks, at ``t = 0``, with its velocity (m/s)."""

    dim: int
    lo: np.ndarray
    hi: np.ndarray
    velocity: np.ndarray | None = field(default=None, kw_only=True)

    def dist(self, p: np.ndarray) -> np.ndarray:  # pragma: no cover - overridden
        """Signed distance (m) of points ``p`` (n, d) at ``t = 0``: negative inside."""
        raise NotImplementedError

    def clear(self, p: np.ndarray, need: float) -> bool:
        """Whether every point of ``p`` (n, d) is at signed distance >= ``need``."""
        near = np.all((p >= self.lo - need) & (p <= self.hi + need), axis=1)
        return bool(np.all(self.dist(p[near]) >= need)) if near.any() else True


@dataclass
class _Ball(_Shape):
    """Sphere or circle."""

    center: np.ndarray = field(default_factory=lambda: np.zeros(0))
    radius: float = 0.0

    def dist(self, p: np.ndarray) -> np.ndarray:
        return np.linalg.norm(p - self.center, axis=1) - self.radius


@dataclass
class _Cyl(_Shape):
    """Vertical capped cylinder."""

    center: np.ndarray = field(default_factory=lambda: np.zeros(2))
    radius: float = 0.0
    z: tuple[float, float] = (0.0, 0.0)

    def dist(self, p: np.ndarray) -> np.ndarray:
        dr = np.linalg.norm(p[:, :2] - self.center, axis=1) - self.radius
        dz = np.maximum(self.z[0] - p[:, 2], p[:, 2] - self.z[1])
        out = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
        return np.where((dr <= 0.0) & (dz <= 0.0), np.maximum(dr, dz), out)


@dataclass
class _Hull(_Shape):
    """Convex hull of vertices: polygon (2D) or polyhedron (3D).

    Inside, the signed distance is the largest (negative) face-plane value;
    outside, the least distance to a boundary simplex (edge in 2D, triangle
    in 3D).  Both are exact for a convex polytope.
    """

    normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    offsets: np.ndarray = field(default_factory=lambda: np.zeros(0))
    simplices: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    vertices: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @classmethod
    def of(cls, pts: Any, velocity: Any = None) -> _Hull:
        """Hull of ``pts`` (k, d)."""
        from scipy.spatial import ConvexHull

        pts = np.asarray(pts, dtype=float)
        h = ConvexHull(pts)
        if h.volume <= 1e-9:
            raise ValueError("degenerate hull")
        verts = _hull_vertices(pts, h)
        return cls(
            pts.shape[1],
            pts.min(axis=0),
            pts.max(axis=0),
            velocity=velocity,
            normals=h.equations[:, :-1],
            offsets=-h.equations[:, -1],
            simplices=pts[h.simplices],
            vertices=verts,
        )

    def clear(self, p: np.ndarray, need: float) -> bool:
        near = np.all((p >= self.lo - need) & (p <= self.hi + need), axis=1)
        q = p[near]
        plane = np.max(q @ self.normals.T - self.offsets, axis=1) if len(q) else q[:, 0]
        unsure = plane < need  # the face-plane value bounds the distance from below
        if not unsure.any():
            return True
        if np.any(plane[unsure] <= 0.0):
            return False
        return bool(np.all(self.dist(q[unsure]) >= need))

    def dist(self, p: np.ndarray) -> np.ndarray:
        out = np.max(p @ self.normals.T - self.offsets, axis=1)
        outside = np.nonzero(out > 0.0)[0]
        for chunk in np.array_split(outside, max(1, len(outside) // 4096)):
            if len(chunk):
                out[chunk] = _point_simplex_dist(p[chunk], self.simplices).min(axis=1)
        return out


def _point_simplex_dist(p: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Distances (n, m) from points ``p`` (n, d) to segments (d = 2) or triangles (d = 3) ``s`` (m, d, d)."""
    if s.shape[1] == 2:
        return _seg_point_dist(s[None, :, 0], s[None, :, 1], p[:, None, :])
    a, b, c = s[:, 0], s[:, 1], s[:, 2]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    q = p[:, None, :]
    h = np.sum((q - a) * n, axis=-1)  # (n, m) signed plane distance
    proj = q - h[..., None] * n
    inside = np.ones(h.shape, dtype=bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.sum(np.cross(v - u, proj - u) * n, axis=-1) >= 0.0
    edge = np.minimum(
        np.minimum(_seg_point_dist(a, b, q), _seg_point_dist(b, c, q)), _seg_point_dist(c, a, q)
    )
    return np.where(inside, np.abs(h), edge)


def shapes_of(scene: dict[str, Any]) -> list[_Shape]:
    """The obstacles of a scene dictionary as check shapes (own parsing, not trajopt's)."""
    out: list[_Shape] = []
    for ob in scene.get("obstacles", []):
        ((kind, b),) = ob.items()
        v = None if "velocity" not in b else np.asarray(b["velocity"], float)
        if kind in ("sphere", "circle"):
            c = np.asarray(b["center"], float)
            out.append(
                _Ball(
                    len(c),
                    c - b["radius"],
                    c + b["radius"],
                    velocity=v,
                    center=c,
                    radius=float(b["radius"]),
                )
            )
        elif kind == "cylinder":
            c, r, (z0, z1) = np.asarray(b["center"], float), float(b["radius"]), b["z"]
            out.append(
                _Cyl(
                    3,
                    np.r_[c - r, z0],
                    np.r_[c + r, z1],
                    velocity=v,
                    center=c,
                    radius=r,
                    z=(z0, z1),
                )
            )
        elif kind in ("box", "rectangle"):
            c, half = np.asarray(b["center"], float), 0.5 * np.asarray(b["size"], float)
            d = len(c)
            if d == 3:
                rot = _rotation_rpy(b.get("rpy_deg", [0, 0, 0]))
            else:
                a = math.radians(b.get("angle_deg", 0.0))
                rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
            signs = np.array(np.meshgrid(*([[-1.0, 1.0]] * d), indexing="ij")).reshape(d, -1).T
            out.append(_Hull.of(c + (signs * half) @ rot.T, v))
        elif kind in ("polyhedron", "polygon"):
            out.append(_Hull.of(b["vertices"], v))
        else:
            raise ValueError(f"unknown obstacle kind {kind}")
    return out


def inflation_of(scene: dict[str, Any]) -> float:
    """``vehicle.radius + margin`` of a scene dictionary."""
    return float(scene.get("vehicle", {}).get("radius", 0.0)) + float(scene.get("margin", 0.0))


def min_dist(shapes: list[_Shape], p: np.ndarray, t: np.ndarray | float = 0.0) -> np.ndarray:
    """Least signed distance of points ``p`` (n, d) to ``shapes`` at times ``t`` (+inf if none)."""
    p = np.atleast_2d(np.asarray(p, float))
    t = np.broadcast_to(np.asarray(t, float), (len(p),))
    out = np.full(len(p), np.inf)
    for s in shapes:
        q = p if s.velocity is None else p - t[:, None] * s.velocity
        out = np.minimum(out, s.dist(q))
    return out


def segment_free(shapes: list[_Shape], a: Any, b: Any, rho: float, step: float) -> bool:
    """Whether segment ``a``-``b`` keeps signed distance >= ``rho`` from the static ``shapes``.

    Samples at most ``step`` apart must have distance >= ``rho`` plus half
    their spacing; the distance being 1-Lipschitz, every point of the segment
    then has distance >= ``rho`` (a certificate, conservative by ``step / 2``).
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(2, math.ceil(np.linalg.norm(b - a) / step) + 1)
    pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    need = rho + 0.5 * float(np.linalg.norm(b - a)) / (n - 1)
    return all(sh.clear(pts, need) for sh in shapes)


def _sampled_clearance(shapes: list[_Shape], path: np.ndarray, step: float) -> float:
    """Least signed distance (static) over samples at most ``step`` apart along a polyline."""
    pts = [
        a
        + np.linspace(0.0, 1.0, max(2, math.ceil(np.linalg.norm(b - a) / step) + 1))[:, None]
        * (b - a)
        for a, b in itertools.pairwise(path)
    ]
    return float(min_dist(shapes, np.vstack(pts)).min())


def path_length(path: np.ndarray) -> float:
    """Length (m) of a polyline (n, d)."""
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def timed_clearance(shapes: list[_Shape], path: np.ndarray, speed: float, step: float) -> float:
    """Least signed distance from ``path`` flown at ``speed`` (m/s) to the moving ``shapes``.

    Samples every ``step`` metres of arc length at time ``arc / speed``; the
    result is reduced by the most the distance can change between samples
    (``step / 2 * (1 + |v| / speed)``), so it is a lower bound.
    """
    movers = [s for s in shapes if s.velocity is not None]
    if not movers:
        return math.inf
    pts, times = [], []
    arc = 0.0
    for a, b in itertools.pairwise(path):
        seg = float(np.linalg.norm(b - a))
        n = max(2, math.ceil(seg / step) + 1)
        s = np.linspace(0.0, 1.0, n)
        pts.append(a + s[:, None] * (b - a))
        times.append((arc + s * seg) / speed)
        arc += seg
    p, t = np.vstack(pts), np.concatenate(times)
    vmax = max(float(np.linalg.norm(s.velocity)) for s in movers)
    return float(min_dist(movers, p, t).min()) - 0.5 * step * (1.0 + vmax / speed)


# --- 2D visibility graph ---------------------------------------------------------------


def _ring(shape: _Shape, rho: float, n: int = 64) -> np.ndarray:
    """Nodes on a polygon circumscribing the obstacle inflated by ``rho`` (2D).

    A disc gets a regular ``n``-gon; a polygon gets, at each vertex, a
    polyline circumscribing the rounded corner with steps of at most
    ``2 pi / n``.  Consecutive nodes see each other (their segment is tangent
    to the inflated obstacle), so paths can wrap around it.
    """
    grow = 1.0 + 1e-7
    if isinstance(shape, _Ball):
        th = 2.0 * np.pi * np.arange(n) / n
        r = (shape.radius + rho) / math.cos(math.pi / n) * grow
        return shape.center + r * np.c_[np.cos(th), np.sin(th)]
    assert isinstance(shape, _Hull)
    v = shape.vertices  # counter-clockwise
    k = len(v)
    e = np.roll(v, -1, axis=0) - v
    nrm = np.c_[e[:, 1], -e[:, 0]] / np.linalg.norm(
        e, axis=1, keepdims=True
    )  # outward normal of edge i
    out = []
    for i in range(k):
        a0 = math.atan2(nrm[i - 1, 1], nrm[i - 1, 0])
        ext = (math.atan2(nrm[i, 1], nrm[i, 0]) - a0) % (2.0 * np.pi)
        m = max(1, math.ceil(ext / (2.0 * np.pi / n)))
        d = ext / m
        angles = [a0] + [a0 + (j + 0.5) * d for j in range(m)] + [a0 + ext]
        radii = [rho] + [rho / math.cos(0.5 * d)] * m + [rho]
        out += [
            v[i] + r * grow * np.array([math.cos(a), math.sin(a)])
            for a, r in zip(angles, radii, strict=True)
        ]
    return np.array(out)


def _segments_clear_2d(shape: _Shape, a: np.ndarray, b: np.ndarray, rho: float) -> np.ndarray:
    """Whether each segment ``a``-``b`` (M, 2) keeps distance >= ``rho`` from ``shape`` (exact)."""
    tol = rho * 1e-9 + 1e-12
    if isinstance(shape, _Ball):
        return _seg_point_dist(a, b, shape.center) >= shape.radius + rho - tol
    assert isinstance(shape, _Hull)
    v, nrm, off = shape.vertices, shape.normals, shape.offsets
    # intersection by separating axes: the polygon's face normals and the segment's normal
    pa, pb = a @ nrm.T - off, b @ nrm.T - off
    sep = np.any(np.minimum(pa, pb) > 0.0, axis=1)
    m = np.c_[a[:, 1] - b[:, 1], b[:, 0] - a[:, 0]]
    side = v @ m.T - np.sum(a * m, axis=1)  # (K, M)
    sep |= np.all(side > 0.0, axis=0) | np.all(side < 0.0, axis=0)
    # disjoint: the least distance is between a vertex of one and the other
    dv = _seg_point_dist(a[None], b[None], v[:, None, :]).min(axis=0)
    d = np.minimum(dv, np.minimum(shape.dist(a), shape.dist(b)))
    return sep & (d >= rho - tol)


def shortest_path_2d(
    shapes: list[_Shape], rho: float, start: Any, goal: Any, lo: Any, hi: Any, n: int = 64
) -> tuple[float, np.ndarray]:
    """Shortest path among convex 2D obstacles inflated by ``rho`` (visibility graph + Dijkstra).

    Parameters
    ----------
    shapes : list
        Circles (:class:`_Ball`) and convex polygons (:class:`_Hull`).
    rho : float
        Inflation (m): vehicle radius plus margin.
    start, goal, lo, hi : array_like, shape (2,)
        End points and the bounds box the path must stay in.
    n : int
        Nodes per full turn of the circumscribing polygons.

    Returns
    -------
    length : float
        Length (m) of the path found, ``inf`` if start and goal are not
        connected.  Feasible, hence >= the exact shortest length, and within
        a factor ``1 / cos(pi / n)`` of it on the arcs.
    path : numpy.ndarray, shape (k, 2)
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    ends = np.vstack([np.asarray(start, float), np.asarray(goal, float)])
    rings = [_ring(s, rho, n) for s in shapes]
    p = np.vstack([ends, *rings])
    # ring neighbours of every node (start and goal: themselves, i.e. no tangency test)
    prev = np.vstack([ends, *[np.roll(r, 1, axis=0) for r in rings]])
    nxt = np.vstack([ends, *[np.roll(r, -1, axis=0) for r in rings]])
    keep = np.all((p >= lo) & (p <= hi), axis=1) & (min_dist(shapes, p) >= rho * (1.0 - 1e-9))
    keep[:2] = True
    p, prev, nxt = p[keep], prev[keep], nxt[keep]
    i, j = np.triu_indices(len(p), 1)
    # reduced visibility graph: a shortest path only leaves a ring node along a
    # line that has both ring neighbours of the node on one side (a tangent)
    ok = np.ones(len(i), dtype=bool)
    for a, b in ((i, j), (j, i)):
        d, u, w = p[b] - p[a], prev[a] - p[a], nxt[a] - p[a]
        c1 = d[:, 0] * u[:, 1] - d[:, 1] * u[:, 0]
        c2 = d[:, 0] * w[:, 1] - d[:, 1] * w[:, 0]
        scale = np.sum(d * d, axis=1) * np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1)
        ok &= c1 * c2 >= -1e-12 * scale
    for s in shapes:
        a, b = p[i], p[j]
        near = (
            ok
            & np.all(np.minimum(a, b) <= s.hi + rho, axis=1)
            & np.all(np.maximum(a, b) >= s.lo - rho, axis=1)
        )
        idx = np.nonzero(near)[0]
        ok[idx[~_segments_clear_2d(s, a[idx], b[idx], rho)]] = False
    w = np.linalg.norm(p[i[ok]] - p[j[ok]], axis=1)
    graph = csr_matrix((w, (i[ok], j[ok])), shape=(len(p), len(p)))
    dist, pred = dijkstra(graph, directed=False, indices=0, return_predecessors=True)
    if not np.isfinite(dist[1]):
        return math.inf, np.zeros((0, 2))
    path, k = [], 1
    while k >= 0:
        path.append(p[k])
        k = pred[k]
    return float(dist[1]), np.array(path[::-1])


def zone_discs(scene: dict[str, Any], *altitudes: float) -> list[_Shape]:
    """Cross-sections of the zones of a threat field, already inflated.

    The inflated sphere of radius ``R`` (zone radius plus inflation) cuts the
    plane ``z`` in a disc of radius ``sqrt(R^2 - (z - c_z)^2)``; the inflated
    cylinder (Minkowski sum with a ball) in a disc of radius ``r + rho``
    inside its z extent and ``r + sqrt(rho^2 - dz^2)`` within ``rho`` of a
    cap.  With several altitudes each zone gets its smallest cross-section
    among them; for the two ends of the altitude band that is its smallest
    over the whole band (the radius is concave in ``z``), so every feasible
    3D path projects onto the plane outside these discs.  Returned discs
    carry the full radius, so they are used with ``rho = 0``.
    """
    rho = inflation_of(scene)
    out: list[_Shape] = []
    for s in shapes_of(scene):
        radii = []
        for z in altitudes:
            if isinstance(s, _Ball):
                rr = (s.radius + rho) ** 2 - (z - s.center[2]) ** 2
                radii.append(math.sqrt(rr) if rr > 0.0 else 0.0)
            elif isinstance(s, _Cyl):
                dz = max(s.z[0] - z, z - s.z[1], 0.0)
                radii.append(s.radius + math.sqrt(rho * rho - dz * dz) if dz < rho else 0.0)
            else:
                raise ValueError("threat fields hold spheres and cylinders only")
        r, c = min(radii), s.center[:2]
        if r > 0.0:
            out.append(_Ball(2, c - r, c + r, center=c, radius=r))
    return out


# --- 3D grid search ------------------------------------------------------------------------


def shortest_path_3d(
    shapes: list[_Shape],
    rho: float,
    start: Any,
    goal: Any,
    lo: Any,
    hi: Any,
    h: float,
    step: float,
    max_pitch_deg: float | None = None,
) -> tuple[float, np.ndarray]:
    """A short feasible path among static 3D obstacles (grid Dijkstra, shortcut, straighten).

    Parameters
    ----------
    shapes : list
        Static obstacles (velocities ignored).
    rho : float
        Inflation (m).
    start, goal : array_like, shape (3,)
    lo, hi : array_like, shape (3,)
        The box the path stays in (bounds intersected with the altitude band).
    h : float
        Grid spacing (m).  Nodes are kept when their clearance is at least
        ``rho + h * sqrt(3) / 2``, so every 26-neighbour edge is free.
    step : float
        Sample spacing (m) of the segment checks of shortcutting.
    max_pitch_deg : float, optional
        When given, segments of the path climb or descend at most this
        steeply: shortcuts always, grid edges when the limit is at least
        45 deg (below, a grid path could not climb at all).  Check the result
        when the limit is lower.

    Returns
    -------
    length : float
        Length of the path (m), ``inf`` when the grid does not connect start
        and goal.  The path is feasible, so this bounds the shortest length
        from above (among paths within the pitch limit, when that holds).
    path : numpy.ndarray, shape (k, 3)
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    slope = math.inf if max_pitch_deg is None else math.tan(math.radians(max_pitch_deg)) + 1e-12

    def ok(a: np.ndarray, b: np.ndarray) -> bool:
        d = b - a
        return abs(d[2]) <= slope * math.hypot(d[0], d[1]) and segment_free(shapes, a, b, rho, step)

    # a grid edge climbs at 0, 35.3, 45 or 90 deg: a limit below 45 deg would
    # leave the grid flat, so it is then applied to the shortcuts only
    grid_slope = slope if slope >= 1.0 else math.inf
    axes = [np.arange(lo[k], hi[k] + 1e-9, h) for k in range(3)]
    shape = tuple(len(a) for a in axes)
    need = rho + h * math.sqrt(3.0) / 2.0
    free = np.ones(shape, dtype=bool)
    for s in shapes:
        sl = []
        for k in range(3):
            i0 = int(np.searchsorted(axes[k], s.lo[k] - need, "left"))
            i1 = int(np.searchsorted(axes[k], s.hi[k] + need, "right"))
            sl.append(slice(i0, i1))
        sub = np.stack(np.meshgrid(*(axes[k][sl[k]] for k in range(3)), indexing="ij"), axis=-1)
        if sub.size:
            free[tuple(sl)] &= (s.dist(sub.reshape(-1, 3)) >= need).reshape(sub.shape[:3])
    ids = np.arange(free.size).reshape(shape)
    rows, cols, wts = [], [], []
    for off in [(a, b, c) for a in (0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)]:
        if off <= (0, 0, 0) or abs(off[2]) > grid_slope * math.hypot(off[0], off[1]):
            continue
        src = tuple(slice(max(0, -o), n - max(0, o)) for o, n in zip(off, shape, strict=True))
        dst = tuple(slice(max(0, o), n - max(0, -o)) for o, n in zip(off, shape, strict=True))
        both = free[src] & free[dst]
        rows.append(ids[src][both])
        cols.append(ids[dst][both])
        wts.append(np.full(int(both.sum()), h * math.sqrt(sum(o * o for o in off))))
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    n = free.size
    extra = []  # start (n) and goal (n + 1) to free grid nodes within 2 h
    for e, pt in ((n, start), (n + 1, goal)):
        near = np.nonzero(free.ravel() & (np.linalg.norm(grid - pt, axis=1) <= 2.0 * h))[0]
        extra += [(e, k, float(np.linalg.norm(grid[k] - pt))) for k in near if ok(pt, grid[k])]
    if extra:
        ex = np.array(extra)
        rows.append(ex[:, 0].astype(np.int64))
        cols.append(ex[:, 1].astype(np.int64))
        wts.append(ex[:, 2])
    graph = coo_matrix(
        (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(n + 2, n + 2)
    )
    dist, pred = dijkstra(graph.tocsr(), directed=False, indices=n, return_predecessors=True)
    if not np.isfinite(dist[n + 1]):
        return math.inf, np.zeros((0, 3))
    pts, k = [], n + 1
    while k >= 0:
        pts.append(goal if k == n + 1 else start if k == n else grid[k])
        k = pred[k]
    path = _straighten(ok, _shortcut(ok, np.array(pts[::-1])))
    return path_length(path), path


Segment = Callable[[np.ndarray, np.ndarray], bool]


def _shortcut(ok: Segment, path: np.ndarray) -> np.ndarray:
    """Greedy shortcut: from each kept waypoint jump to the furthest one ``ok`` accepts."""
    out, i = [path[0]], 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not ok(path[i], path[j]):
            j -= 1
        out.append(path[j])
        i = j
    return np.array(out)


def _straighten(ok: Segment, path: np.ndarray, sweeps: int = 60) -> np.ndarray:
    """Pull interior waypoints towards the chord of their neighbours while ``ok`` accepts both segments."""
    path = path.copy()
    for _ in range(sweeps):
        before = path_length(path)
        i = 1
        while i < len(path) - 1:
            a, p, b = path[i - 1], path[i], path[i + 1]
            if ok(a, b):
                path = np.delete(path, i, axis=0)
                continue
            ab = b - a
            q = a + np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0) * ab  # nearest chord point
            for f in 0.5 ** np.arange(1, 11):  # halve the move until both segments pass
                c = p + f * (q - p)
                if ok(a, c) and ok(c, b):
                    path[i] = c
                    break
            i += 1
        if before - path_length(path) < 1e-4:
            break
    return path


# ---------------------------------------------------------------------------
# Figures and acceptance criteria
# ---------------------------------------------------------------------------


def _counts(scene: dict[str, Any]) -> dict[str, Any]:
    """Obstacle counts: total, moving, and by kind for the static and the moving ones."""
    static: dict[str, int] = {}
    moving: dict[str, int] = {}
    for ob in scene.get("obstacles", []):
        ((kind, body),) = ob.items()
        bucket = moving if "velocity" in body else static
        bucket[kind] = bucket.get(kind, 0) + 1
    n_moving = sum(moving.values())
    return {
        "n_obstacles": n_moving + sum(static.values()),
        "n_moving": n_moving,
        "static_kinds": static,
        "moving_kinds": moving,
    }


def _blocking(scene: dict[str, Any], step: float) -> int:
    """Number of static obstacles the straight segment start-goal comes closer to than the inflation."""
    rho = inflation_of(scene)
    a, b = np.asarray(scene["start"], float), np.asarray(scene["goal"], float)
    n = math.ceil(np.linalg.norm(b - a) / step) + 1
    pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    return sum(int(np.any(s.dist(pts) < rho)) for s in shapes_of(scene) if s.velocity is None)


def figures(name: str, scene: dict[str, Any] | None = None) -> dict[str, Any]:
    """Independent figures of a built-in scene.

    Returns the obstacle counts, the straight start-goal distance, how many
    static obstacles block the straight segment, the clearance of start and
    goal, and a shortest-path estimate with its ratio to the straight
    distance (see the module docstring for the methods).  For a threat field
    ``shortest`` is at the start altitude (a constant-altitude path, feasible)
    and ``shortest_low`` the lower estimate over the altitude band; climbing
    is not free, so the 3D optimum lies in between.
    """
    scene = build(name) if scene is None else scene
    rho = inflation_of(scene)
    dim = len(scene["bounds"]["min"])
    s, g = np.asarray(scene["start"], float), np.asarray(scene["goal"], float)
    shapes = shapes_of(scene)
    static = [x for x in shapes if x.velocity is None]
    lo, hi = np.asarray(scene["bounds"]["min"], float), np.asarray(scene["bounds"]["max"], float)
    straight = float(np.linalg.norm(g - s))
    cruise = float(scene.get("vehicle", {}).get("cruise_speed") or 1.0)
    out: dict[str, Any] = {
        "name": name,
        "dim": dim,
        **_counts(scene),
        "inflation": rho,
        "straight": straight,
    }
    out["end_clearance"] = float(min_dist(shapes, np.vstack([s, g])).min()) - rho
    scale = straight / 2000.0
    out["blocking"] = _blocking(scene, scale)
    if name.startswith("paper000"):
        z0 = float(s[2])
        band = scene["altitude"]
        length, path = shortest_path_2d(
            zone_discs(scene, z0), 0.0, s[:2], g[:2], lo[:2], hi[:2], 96
        )
        low = shortest_path_2d(zone_discs(scene, *band), 0.0, s[:2], g[:2], lo[:2], hi[:2], 96)[0]
        p3 = np.c_[path, np.full(len(path), z0)]
        out["path_clearance"] = _sampled_clearance(static, p3, 1.0) - rho
        out["shortest_low"] = low
        out["ratio_low"] = low / straight
    elif dim == 2:
        length, path = shortest_path_2d(static, rho, s, g, lo, hi, 64)
    else:
        band = scene.get("altitude") or [lo[2], hi[2]]
        blo, bhi = lo.copy(), hi.copy()
        blo[2], bhi[2] = max(lo[2], band[0]), min(hi[2], band[1])
        h = 0.25 if hi[0] - lo[0] <= 50 else 1.0
        inner = np.array([h, h, h]) * 1e-6
        pitch = scene.get("vehicle", {}).get("max_pitch_deg")
        length, path = shortest_path_3d(
            static, rho, s, g, blo + inner, bhi - inner, h, h / 10.0, pitch
        )
    out["shortest"] = length
    out["ratio"] = length / straight
    out["waypoints"] = len(path)
    if dim == 3 and path.shape[1] == 3:
        d = np.diff(path, axis=0)
        out["max_pitch_deg"] = float(
            np.degrees(np.arctan2(np.abs(d[:, 2]), np.hypot(d[:, 0], d[:, 1]))).max()
        )
    out["mover_clearance"] = (
        timed_clearance(shapes, path, cruise, scale / 10.0) - rho if len(path) else None
    )
    out["path"] = path
    return out


#: Acceptance criteria of the random scenes (seed search): the window of
#: ``ratio`` (shortest / straight), and a predicate on the other figures.
CRITERIA: dict[str, tuple[tuple[float, float], Callable[[dict[str, Any]], bool]]] = {
    "paper000-env1": ((1.020, 1.030), lambda f: f["blocking"] >= 2 and f["ratio_low"] >= 1.015),
    "paper000-env2": ((1.070, 1.085), lambda f: f["blocking"] >= 3 and f["ratio_low"] >= 1.05),
    "paper000-env3": ((1.040, 1.055), lambda f: f["blocking"] >= 3 and f["ratio_low"] >= 1.03),
    "paper001-2d-simple": (
        (1.07, 1.10),
        lambda f: f["blocking"] >= 2 and f["mover_clearance"] > 1.0,
    ),
    "paper001-2d-complex": (
        (1.13, 1.16),
        lambda f: f["blocking"] >= 4 and f["mover_clearance"] > 1.0,
    ),
    "paper001-3d-simple": (
        (1.04, 1.08),
        lambda f: f["blocking"] >= 3 and f["mover_clearance"] > 0.3,
    ),
}


def _coarse_ratio(name: str, scene: dict[str, Any]) -> float:
    """A cheap estimate of ``ratio`` to skip hopeless seeds (2D: coarse graph; 3D: none)."""
    s, g = np.asarray(scene["start"], float), np.asarray(scene["goal"], float)
    lo, hi = scene["bounds"]["min"][:2], scene["bounds"]["max"][:2]
    if name.startswith("paper000"):
        length = shortest_path_2d(zone_discs(scene, float(s[2])), 0.0, s[:2], g[:2], lo, hi, 24)[0]
    elif len(s) == 2:
        static = [x for x in shapes_of(scene) if x.velocity is None]
        length = shortest_path_2d(static, inflation_of(scene), s, g, lo, hi, 16)[0]
    else:
        return math.nan
    return length / float(np.linalg.norm(g - s))


def search(name: str, first: int = 0, tries: int = 1000) -> int:
    """The first seed ``>= first`` whose scene meets ``CRITERIA[name]``.

    Raises
    ------
    RuntimeError
        If none of ``tries`` seeds does.
    """
    (r0, r1), pred = CRITERIA[name]
    for seed in range(first, first + tries):
        scene = BUILDERS[name](name, seed)
        coarse = _coarse_ratio(name, scene)
        if not math.isnan(coarse) and not r0 - 0.01 <= coarse <= r1 + 0.03:  # coarse: < 2 % over
            continue
        f = figures(name, scene)
        ok = f["end_clearance"] > 0.0 and r0 <= f["ratio"] <= r1 and pred(f)
        print(
            f"{name} seed {seed}: ratio {f['ratio']:.4f} blocking {f['blocking']}"
            f"{' <- accepted' if ok else ''}",
            file=sys.stderr,
        )
        if ok:
            return seed
    raise RuntimeError(f"no seed in [{first}, {first + tries}) meets the criteria of {name}")


def _report(f: dict[str, Any]) -> str:
    def kinds(d: dict[str, int]) -> str:
        return ", ".join(f"{v} {k}" for k, v in d.items()) or "none"

    lines = [
        f"{f['name']}: {f['dim']}D, {f['n_obstacles']} obstacles, static: {kinds(f['static_kinds'])}; "
        f"moving: {kinds(f['moving_kinds'])}; inflation {f['inflation']:g} m",
        f"  straight {f['straight']:.2f} m, blocked by {f['blocking']} static obstacle(s), "
        f"start/goal clearance {f['end_clearance']:.2f} m",
    ]
    if "shortest" in f:
        pitch = f" (steepest segment {f['max_pitch_deg']:.1f} deg)" if "max_pitch_deg" in f else ""
        lines.append(
            f"  shortest {f['shortest']:.2f} m (x {f['ratio']:.4f}), {f['waypoints']} waypoints{pitch}"
        )
    if "shortest_low" in f:
        lines.append(
            f"  lower estimate over the band {f['shortest_low']:.2f} m (x {f['ratio_low']:.4f}), "
            f"path clearance {f['path_clearance']:.2f} m"
        )
    if f.get("mover_clearance") is not None and math.isfinite(f["mover_clearance"]):
        lines.append(
            f"  clearance to moving obstacles at cruise speed {f['mover_clearance']:.2f} m"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line: write, check, verify or search (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if a data file differs")
    ap.add_argument("--verify", action="store_true", help="print independent figures")
    ap.add_argument("--search", metavar="NAME", help="print the first seed meeting NAME's criteria")
    ap.add_argument("--out", type=Path, default=DATA_DIR, help="directory of the YAML files")
    ap.add_argument("names", nargs="*", help="scenes (default: all)")
    args = ap.parse_args(argv)
    names = args.names or list(BUILDERS)
    unknown = sorted(set(names) - set(BUILDERS))
    if unknown or (args.search and args.search not in CRITERIA):
        ap.error(f"unknown scene {(unknown or [args.search])[0]!r}; valid: {', '.join(BUILDERS)}")
    if args.search:
        print(search(args.search))
        return 0
    if args.verify:
        for name in names:
            print(_report(figures(name)))
        return 0
    texts = {name: render(name) for name in names}
    if args.check:
        bad = [
            n
            for n, t in texts.items()
            if not (args.out / f"{n}.yaml").is_file()
            or (args.out / f"{n}.yaml").read_text(encoding="utf-8") != t
        ]
        for n in bad:
            print(f"{args.out / (n + '.yaml')}: differs from the generator", file=sys.stderr)
        return 1 if bad else 0
    args.out.mkdir(parents=True, exist_ok=True)
    for name, text in texts.items():
        (args.out / f"{name}.yaml").write_text(text, encoding="utf-8", newline="\n")
        print(f"wrote {args.out / (name + '.yaml')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
