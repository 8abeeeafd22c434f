"""Scene loading and lossless round trips (YAML, JSON, dictionaries)."""

from __future__ import annotations

import dataclasses
import itertools
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from trajopt.world.obstacles import Box, Cylinder, Polyhedron, Rectangle, Sphere
from trajopt.world.scene import (
    Follower,
    Formation,
    FormationGains,
    Scene,
    Vehicle,
    boundary_tolerance,
    load_scene,
    scene_from_dict,
)

# The example of spec/scene.md, verbatim.
SPEC_EXAMPLE = """\
version: 1                      # required
name: threat-field-1            # required, used in reports
bounds:                         # required: the workspace box
  min: [0, 0, 0]
  max: [20000, 20000, 2000]
altitude: [100, 1800]           # optional, 3D only: H_min < z < H_max
start: [0, 0, 500]              # required, must be free
goal: [20000, 20000, 500]       # required, must be free
margin: 200                     # optional, default 0: extra clearance to every obstacle
vehicle:                        # optional; every limit optional, null = no limit
  radius: 0.3                   # safety sphere R, default 0
  max_pitch_deg: 25             # |climb/descent angle| of the path
  max_turn_deg: 60              # heading change between successive path segments
  min_turn_radius: 300          # curvature <= 1 / min_turn_radius
  max_speed: 40                 # norm of velocity
  max_accel: 5                  # norm of acceleration
  cruise_speed: 30              # used to time moving obstacles before retiming
obstacles:                      # optional list; each item has exactly one key
  - sphere:     {center: [8000, 9000, 0], radius: 2000}
  - cylinder:   {center: [12000, 5000], radius: 1500, z: [0, 2000]}   # vertical
  - box:        {center: [5, 5, 5], size: [2, 1, 3], rpy_deg: [0, 0, 30]}
  - polyhedron: {vertices: [[0,0,0],[1,0,0],[0,1,0],[0,0,1]]}         # convex hull
  - sphere:     {center: [10, 10, 10], radius: 1, velocity: [0.5, 0, 0]}  # moves from t=0
  # 2D scenes use: circle {center, radius}, rectangle {center, size, angle_deg},
  # polygon {vertices}; each may also take velocity.
  # every obstacle may carry an optional label: "radar-1"
formation:                      # optional
  followers:
    - offset: [-150, -150, -150]   # in the leader's body frame (x forward, y left, z up)
  separation: 100               # minimum distance between any two vehicles
  gains: {k0: 5, c: 0.1, m: 1.0e10}   # paper 000's names; all optional
"""

SCENE_2D: dict[str, Any] = {
    "version": 1,
    "name": "flat",
    "bounds": {"min": [-10, -10], "max": [110, 110.5]},
    "start": [-10, 0],
    "goal": [100, 100],
    "margin": 0.5,
    "vehicle": {"radius": 0.25, "max_turn_deg": 45, "max_speed": None},
    "obstacles": [
        {"circle": {"center": [50, 50], "radius": 10, "label": "hill"}},
        {"rectangle": {"center": [20, 70], "size": [10, 5], "angle_deg": 30}},
        {"rectangle": {"center": [70, 70], "size": [3, 4]}},
        {"polygon": {"vertices": [[70, 20], [80, 20], [75, 30], [75, 25]], "velocity": [-1, 0.5]}},
        {"circle": {"center": [30, 30], "radius": 2, "velocity": [0.1, 0.2]}},
    ],
    "formation": {"followers": [{"offset": [-5, 5]}, {"offset": [-5, -5]}], "gains": {"c": 0.2}},
}


def _write(path: Path, d: dict[str, Any]) -> Path:
    if path.suffix == ".json" or path.suffix == ".scene":
        path.write_text(json.dumps(d))
    else:
        path.write_text(yaml.safe_dump(d, sort_keys=False))
    return path


# --------------------------------------------------------------------------- the spec example


def test_spec_example_loads(tmp_path: Path) -> None:
    f = tmp_path / "example.yaml"
    f.write_text(SPEC_EXAMPLE)
    s = load_scene(f)
    assert s.source == str(f)
    assert (s.version, s.name, s.dim) == (1, "threat-field-1", 3)
    np.testing.assert_array_equal(s.bounds_max, [20000, 20000, 2000])
    assert s.altitude == (100.0, 1800.0)
    assert s.margin == 200.0
    assert s.vehicle == Vehicle(0.3, 25, 60, 300, 40, 5, 30)
    assert s.inflation == pytest.approx(200.3)
    kinds = [type(ob) for ob in s.obstacles]
    assert kinds == [Sphere, Cylinder, Box, Polyhedron, Sphere]
    assert s.obstacles[4].moving and not s.obstacles[0].moving
    np.testing.assert_array_equal(s.obstacles[4].velocity, [0.5, 0, 0])
    assert s.formation is not None
    assert s.formation.gains == FormationGains(5.0, 0.1, 1e10)  # "1.0e10" is a float
    assert s.formation.separation == 100.0
    np.testing.assert_array_equal(s.formation.followers[0].offset, [-150, -150, -150])
    packed = s.packed()
    assert packed is s.packed()
    assert (packed.n, packed.dim) == (5, 3)


def test_spec_example_round_trips_through_every_format(tmp_path: Path) -> None:
    f = tmp_path / "example.yaml"
    f.write_text(SPEC_EXAMPLE)
    s = load_scene(f)
    d = s.to_dict()
    assert scene_from_dict(d) == s
    assert scene_from_dict(d).to_dict() == d
    for name in ("a.yaml", "a.yml", "a.json", "a.scene"):
        back = load_scene(_write(tmp_path / name, d))
        assert back == s
        assert back.to_dict() == d
    # to_dict is plain Python: JSON and YAML dump it without help
    assert json.loads(json.dumps(d)) == d
    assert yaml.safe_load(yaml.safe_dump(d)) == d


# --------------------------------------------------------------------------- 2D, defaults


def test_2d_scene_round_trip(tmp_path: Path) -> None:
    s = scene_from_dict(SCENE_2D)
    assert s.dim == 2 and s.altitude is None
    assert s.vehicle.max_speed is None and s.vehicle.max_turn_deg == 45.0
    assert s.formation is not None and s.formation.separation is None
    assert s.formation.gains == FormationGains(c=0.2)
    assert isinstance(s.obstacles[1], Rectangle) and s.obstacles[1].angle_deg == 30.0
    d = s.to_dict()
    assert "max_speed" not in d["vehicle"]  # null = no limit = absent
    assert "angle_deg" not in d["obstacles"][2]["rectangle"]  # absent stays absent
    assert d["formation"]["gains"] == {"c": 0.2}
    for name in ("b.yaml", "b.json"):
        assert load_scene(_write(tmp_path / name, d)) == s
    assert scene_from_dict(d).to_dict() == d
    assert s.packed().dim == 2


def test_minimal_scene_keeps_optional_keys_absent() -> None:
    d = {
        "version": 1,
        "name": "m",
        "bounds": {"min": [0, 0, 0], "max": [1, 2, 3]},
        "start": [0, 0, 0],
        "goal": [1, 2, 3],
    }
    s = scene_from_dict(d)
    assert s.margin == 0.0 and s.vehicle == Vehicle() and s.obstacles == () and s.formation is None
    assert s.altitude is None and s.inflation == 0.0 and s.source is None
    assert s.to_dict() == {
        "version": 1,
        "name": "m",
        "bounds": {"min": [0.0, 0.0, 0.0], "max": [1.0, 2.0, 3.0]},
        "start": [0.0, 0.0, 0.0],
        "goal": [1.0, 2.0, 3.0],
    }
    assert s.packed().n == 0


def test_null_optional_keys_mean_absent() -> None:
    base = {
        "version": 1,
        "name": "m",
        "bounds": {"min": [0, 0], "max": [1, 1]},
        "start": [0, 0],
        "goal": [1, 1],
    }
    nulls = {
        **base,
        "altitude": None,
        "margin": None,
        "vehicle": None,
        "obstacles": None,
        "formation": None,
    }
    assert scene_from_dict(nulls) == scene_from_dict(base)
    assert scene_from_dict(nulls).to_dict() == scene_from_dict(base).to_dict()
    v = scene_from_dict({**base, "vehicle": {"radius": None, "max_speed": None}})
    assert v.vehicle == Vehicle()


def test_explicit_defaults_are_dropped_and_box_orientation_optional() -> None:
    d = {
        "version": 1,
        "name": "m",
        "bounds": {"min": [0, 0, 0], "max": [10, 10, 10]},
        "start": [0, 0, 0],
        "goal": [10, 10, 10],
        "margin": 0,
        "obstacles": [
            {"box": {"center": [5, 5, 5], "size": [1, 1, 1]}},
            {"box": {"center": [5, 2, 5], "size": [1, 1, 1], "rpy_deg": [0, 0, 0]}},
        ],
        "formation": {
            "followers": [{"offset": [-1, 0, 0]}],
            "gains": {"k0": 5, "c": 0.1, "m": 1e10},
        },
    }
    out = scene_from_dict(d).to_dict()
    assert "margin" not in out
    assert out["obstacles"] == [
        {"box": {"center": [5.0, 5.0, 5.0], "size": [1.0, 1.0, 1.0]}},
        {"box": {"center": [5.0, 2.0, 5.0], "size": [1.0, 1.0, 1.0]}},
    ]
    assert out["formation"] == {"followers": [{"offset": [-1.0, 0.0, 0.0]}]}


def test_numpy_and_tuple_input() -> None:
    d = {
        "version": 1,
        "name": "np",
        "bounds": {"min": np.zeros(3), "max": (10, 10, np.float64(10))},
        "start": np.array([1, 1, 1]),
        "goal": [np.int64(9), 9, 9],
        "obstacles": [{"sphere": {"center": np.full(3, 5.0), "radius": np.float64(1)}}],
    }
    s = scene_from_dict(d)
    assert s.to_dict()["goal"] == [9.0, 9.0, 9.0]
    assert type(s.to_dict()["goal"][0]) is float


# --------------------------------------------------------------------------- start/goal freedom


def _with_obstacle(ob: dict[str, Any], **extra: Any) -> dict[str, Any]:
    return {
        "version": 1,
        "name": "free",
        "bounds": {"min": [0, 0, 0], "max": [100, 100, 100]},
        "start": [10, 10, 10],
        "goal": [90, 90, 90],
        "obstacles": [ob],
        **extra,
    }


def test_goal_inside_moving_obstacle_at_t0_is_allowed() -> None:
    s = scene_from_dict(
        _with_obstacle({"sphere": {"center": [90, 90, 90], "radius": 5, "velocity": [1, 0, 0]}})
    )
    assert s.obstacles[0].moving


def _surface_point(kind: str, s: float) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """An obstacle of size ~ ``20 s`` centred at ``50 s``, a point of its surface whose nearest
    surface point it is along the outward unit normal ``n`` (a face centre, or any point of a
    sphere), so that ``x + h n`` has signed distance ``h`` for ``|h|`` small."""
    c3, c2 = np.array([50.0, 50.0, 50.0]) * s, np.array([50.0, 50.0]) * s
    yaw = np.radians(30.0)
    rot2 = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    ex3, ex2 = np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0])
    if kind in ("sphere", "circle"):
        c = c3 if kind == "sphere" else c2
        n = np.ones(c.size) / np.sqrt(c.size)
        return {kind: {"center": c.tolist(), "radius": 10 * s}}, c + 10 * s * n, n
    if kind == "cylinder":
        ob = {"cylinder": {"center": c2.tolist(), "radius": 10 * s, "z": [40 * s, 60 * s]}}
        return ob, c3 + 10 * s * ex3, ex3
    if kind == "box":
        ob = {"box": {"center": c3.tolist(), "size": [20 * s] * 3, "rpy_deg": [0, 0, 30]}}
        n = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        return ob, c3 + 10 * s * n, n
    if kind == "rectangle":
        ob = {"rectangle": {"center": c2.tolist(), "size": [20 * s] * 2, "angle_deg": 30}}
        n = rot2 @ ex2
        return ob, c2 + 10 * s * n, n
    corners = np.array(
        list(itertools.product([-1.0, 1.0], repeat=3 if kind == "polyhedron" else 2))
    )
    c = c3 if kind == "polyhedron" else c2
    ob = {kind: {"vertices": (c + 10 * s * corners).tolist()}}
    n = ex3 if kind == "polyhedron" else ex2
    return ob, c + 10 * s * n, n


@pytest.mark.parametrize("scale", [1e-2, 1.0, 1e3, 1e6])
@pytest.mark.parametrize(
    "kind", ["sphere", "cylinder", "box", "polyhedron", "circle", "rectangle", "polygon"]
)
def test_start_on_the_inflated_surface_at_tolerance_plus_minus_a_clear_step(
    kind: str, scale: float
) -> None:
    """Boundary semantics of the loader: inside means ``d < r - tau`` (``boundary_tolerance``).

    ``tau`` is 1e-9 of the coordinates, rounding 1e-16 of them: steps of ``tau / 2`` are clear.
    """
    ob, x, n = _surface_point(kind, scale)
    d = x.size
    r = 0.75 * scale  # vehicle radius 0.5 s + margin 0.25 s
    hi = [100 * scale] * d

    def doc(h: float) -> dict[str, Any]:
        return {
            "version": 1,
            "name": "boundary",
            "bounds": {"min": [0.0] * d, "max": hi},
            "start": (x + (r + h) * n).tolist(),
            "goal": [5.0 * scale] * d,
            "margin": 0.25 * scale,
            "vehicle": {"radius": 0.5 * scale},
            "obstacles": [ob],
        }

    probe = scene_from_dict(doc(0.0))  # touching exactly: allowed
    tau = boundary_tolerance(r, probe.start, probe.obstacles[0])
    lo, hi_box = probe.obstacles[0].aabb()
    magnitude = max(1.0, r, *np.abs(probe.start), *np.abs(lo), *np.abs(hi_box))
    assert tau == 1e-9 * magnitude  # the documented formula (docs/scene-format.md)
    for h in (-0.5 * tau, tau, 10 * tau):  # touching within tau, or outside: allowed
        scene_from_dict(doc(h))
    for h in (-2.0 * tau, -10 * tau, -0.5 * r):  # inside by more than tau: refused
        with pytest.raises(ValueError, match=r"^start: inside obstacles\[0\]"):
            scene_from_dict(doc(h))


def test_static_obstacle_with_zero_velocity_blocks_the_goal() -> None:
    with pytest.raises(ValueError, match=r"^goal: inside obstacles\[0\] \(box 'wall'\)"):
        scene_from_dict(
            _with_obstacle(
                {
                    "box": {
                        "center": [90, 90, 90],
                        "size": [4, 4, 4],
                        "velocity": [0, 0, 0],
                        "label": "wall",
                    }
                }
            )
        )


# --------------------------------------------------------------------------- the value object


def test_scene_is_immutable_and_arrays_read_only() -> None:
    s = scene_from_dict(SCENE_2D)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.name = "x"  # type: ignore[misc]
    for a in (s.bounds_min, s.bounds_max, s.start, s.goal, s.formation.followers[0].offset):
        assert a.dtype == np.float64 and not a.flags.writeable
        with pytest.raises(ValueError):
            a[0] = 1.0
    assert isinstance(s.obstacles, tuple) and isinstance(s.formation.followers, tuple)


def test_equality_and_hash() -> None:
    a = scene_from_dict(SCENE_2D, source="a.yaml")
    b = scene_from_dict(SCENE_2D)
    assert a == b and hash(a) == hash(b)  # source is not part of the value
    assert a.source == "a.yaml" and b.source is None
    c = scene_from_dict({**SCENE_2D, "goal": [100, 99]})
    assert a != c
    assert a != SCENE_2D
    assert len({a, b, c}) == 2


def test_direct_construction_normalises() -> None:
    s = Scene(
        version=1,
        name="direct",
        bounds_min=[0, 0],
        bounds_max=[5, 5],
        start=[0, 0],
        goal=[5, 5],
        formation=Formation(followers=[Follower([1, 0])], separation=0.5),
    )
    assert s.dim == 2 and s.start.dtype == np.float64 and not s.start.flags.writeable
    assert isinstance(s.formation.followers, tuple)
    assert scene_from_dict(s.to_dict()) == s


def test_import_is_light() -> None:
    code = (
        "import sys, trajopt.world.scene; "
        "print(sorted(m for m in ('scipy', 'numba', 'trajopt.certificate', 'sampling') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).parents[1],
    )
    assert out.stdout.strip() == "[]"


# --------------------------------------------------------------------------- property: any valid scene round-trips


def _num(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def _vec(n: int, lo: float, hi: float) -> st.SearchStrategy[list[float]]:
    return st.lists(_num(lo, hi), min_size=n, max_size=n)


def _maybe(d: dict[str, Any], key: str, draw: Any, strategy: st.SearchStrategy[Any]) -> None:
    if draw(st.booleans()):
        d[key] = draw(strategy)


@st.composite
def scene_docs(draw: Any) -> dict[str, Any]:
    """Valid documents: obstacles in the middle 40 % of the box, start and goal at corners."""
    dim = draw(st.sampled_from([2, 3]))
    lo = np.array(draw(_vec(dim, -1e4, 1e4)))
    size = draw(_num(10.0, 1e4))
    hi = lo + size
    mid = lambda: [float(x) for x in lo + size * np.array(draw(_vec(dim, 0.3, 0.7)))]  # noqa: E731
    small = _num(1e-3, 0.1 * size)
    d: dict[str, Any] = {
        "version": 1,
        "name": draw(st.text(min_size=1, max_size=12)),
        "bounds": {"min": lo.tolist(), "max": hi.tolist()},
        "start": lo.tolist(),
        "goal": hi.tolist(),
    }
    if dim == 3 and draw(st.booleans()):
        d["altitude"] = [float(lo[2] - draw(_num(1e-3, 100))), float(hi[2] + draw(_num(1e-3, 100)))]
    # 0, or a size the doubles resolve at the box (bounds precision rule: ulp <= 1e-3 r)
    inflation = st.one_of(st.just(0.0), _num(1e-6 * size, 0.02 * size))
    _maybe(d, "margin", draw, inflation)
    if draw(st.booleans()):
        vehicle = {"radius": draw(inflation)}
        for k, top in (
            ("max_pitch_deg", 90),
            ("max_turn_deg", 180),
            ("min_turn_radius", 1e3),
            ("max_accel", 10),
        ):
            _maybe(vehicle, k, draw, _num(1e-3, top))
        if draw(st.booleans()):
            vehicle["max_speed"] = draw(_num(1.0, 100))
            vehicle["cruise_speed"] = vehicle["max_speed"] * draw(_num(0.1, 1.0))
        d["vehicle"] = vehicle
    obstacles = []
    kinds = (
        ["sphere", "cylinder", "box", "polyhedron"]
        if dim == 3
        else ["circle", "rectangle", "polygon"]
    )
    for kind in draw(st.lists(st.sampled_from(kinds), max_size=6)):
        if kind in ("sphere", "circle"):
            body: dict[str, Any] = {"center": mid(), "radius": draw(small)}
        elif kind == "cylinder":
            c = mid()
            h = draw(small)
            body = {"center": c[:2], "radius": draw(small), "z": [c[2] - h, c[2] + h]}
        elif kind in ("box", "rectangle"):
            body = {"center": mid(), "size": draw(_vec(dim, 1e-3, 0.1 * size))}
            if kind == "box":
                _maybe(body, "rpy_deg", draw, _vec(3, -360, 360))
            else:
                _maybe(body, "angle_deg", draw, _num(-360, 360))
        else:
            c = np.array(mid())
            simplex = np.vstack([np.zeros(dim), np.eye(dim)]) * 0.05 * size
            extra = (
                np.array(draw(st.lists(_vec(dim, -0.05, 0.05), max_size=5))).reshape(-1, dim) * size
            )
            body = {"vertices": (c + np.vstack([simplex, extra])).tolist()}
        _maybe(body, "velocity", draw, _vec(dim, -50, 50))
        _maybe(body, "label", draw, st.text(max_size=8))
        obstacles.append({kind: body})
    if obstacles or draw(st.booleans()):
        d["obstacles"] = obstacles
    if draw(st.booleans()):
        spacing = draw(_num(1.0, 200))
        followers = []
        for j in range(draw(st.integers(1, 4))):
            rest = draw(_vec(dim - 1, -spacing / 4, spacing / 4))
            followers.append({"offset": [-(j + 1) * spacing, *rest]})
        formation: dict[str, Any] = {"followers": followers}
        _maybe(formation, "separation", draw, _num(1e-3, spacing))
        if draw(st.booleans()):
            gains: dict[str, Any] = {}
            for k in ("k0", "c", "m"):
                _maybe(gains, k, draw, _num(1e-6, 1e12))
            formation["gains"] = gains
        d["formation"] = formation
    return d


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scene_docs())
def test_property_any_valid_scene_round_trips(d: dict[str, Any]) -> None:
    s = scene_from_dict(d)
    out = s.to_dict()
    assert set(out) <= set(d)  # absent stays absent
    again = scene_from_dict(out)
    assert again == s and again.to_dict() == out
    assert scene_from_dict(yaml.safe_load(yaml.safe_dump(out))) == s
    assert scene_from_dict(json.loads(json.dumps(out))) == s
    assert out["start"] == [float(x) for x in d["start"]]
    assert len(s.obstacles) == len(d.get("obstacles") or [])
    for ob, raw in zip(s.obstacles, d.get("obstacles") or [], strict=True):
        assert ob.kind == next(iter(raw))
