"""``trajopt bench vs-ompl``: the sampling planners against OMPL 2.0, same run, same scenes.

The peer is what a Python user would pick instead: OMPL from PyPI driven
from Python (:mod:`trajopt.bench.ompl_peer`), in two configurations (issue 9):
the strongest a careful user builds -- an exact whole-edge ``MotionValidator``
making one compiled call of our swept-sphere segment test per edge, our
compiled point kernel as the state validity checker (:data:`PEERS`
``"exact"``, used by every OMPL figure) -- and the former peer, OMPL's
discrete motion check calling Python once per state (``"discrete"``, a second,
labelled row of each time-to-first figure).
Every figure is a median over seeds ``0 .. N-1`` (``N = 20``, quick: 3) on
the same scene and the same wall-time budget, and every comparison is a ratio
ours / peer measured in the same process.

Scenes: the built-ins ``paper000-env1`` (20 x 20 x 2 km threat field,
kilometre-radius zones, 200 m margin), ``paper001-3d-simple`` (20 m cube,
boxes and polyhedra, R = 0.3 m) and ``paper001-3d-corridor`` (a wall with
one 1.5 m hole).  OMPL's geometric planners have no time axis, so where a
scene has moving obstacles both sides run on its static part (the movers
removed; the table says how many).  A built-in scene that fails to load
ends the suite with an error naming it, before anything is measured: the
generated scenes (:func:`threat_field`, :func:`box_clutter`,
:func:`corridor`) are never substituted for a built-in one.

Figures
-------
1. **Time to first solution** on the threat field, the cube and the
   generated suite scenes (:func:`suite_benches`): ``rrt-connect`` and
   ``sat-rrt`` against OMPL ``RRTConnect`` in both peer configurations, run
   interleaved seed by seed (:meth:`Runner.interleaved`), and on the two
   built-in scenes ``improved-rrt-star`` against OMPL ``RRTstar`` (stopped at
   its first solution).  Targets (:func:`time_target`): ratio <= 0.5 against
   the exact peer, <= 0.2 where its median is >= 5 ms; <= 0.2 against the
   discrete peer.  Our cell also gives the fixed per-call cost (median call
   wall time minus time to first solution; issue 9 target <= 50 us).  Both times run from the start of the
   solve to the first solution path in hand, and exclude one-off set-up
   (building the collision checker, JIT compilation): ours is the planner's
   own ``time_to_first_s`` -- from the start of the planner function (after
   ``sampling.plan`` built the problem), so tree allocation, seeding, every
   compiled chunk and the path's extraction are charged; only a process's
   first call has its JIT compilation / cache load paused out -- and OMPL's
   is the wall time of ``solve`` after ``SimpleSetup.setup`` (the planner
   and its nearest-neighbour structures are allocated in ``setup``, not
   charged; ``solve`` builds the path it returns).  Post-processing is in
   neither: OMPL's ``RRTstar`` returns its tree path, and the improved
   RRT*'s pruning (paper 000 §2.2) runs after its first solution (its time
   is in the record, ``prune_time_s``).  Both sides reuse the scene's
   collision checker, built once per scene (``sampling.plan(...,
   problem=...)`` for us).  Each cell also shows the median *call* time: for
   us the whole ``sampling.plan`` (parameter validation, the solve, and the
   improved RRT*'s pruning), for OMPL the set-up of space, planner and
   ``SimpleSetup`` plus ``solve``.  A run without a path within the budget
   counts as ``+inf`` (so the median is honest about failures); success
   counts shown.
2. **Path length**: ``improved-rrt-star`` with ``stop="budget"`` for 0.2 s,
   its path pruned (paper 000 §2.2, the planner's default), against OMPL
   ``BITstar`` after 1 s plus ``PathSimplifier.simplifyMax``.  Target: ours
   no longer (ratio <= 1).  When some OMPL paths fail our exact check, the
   median of the valid ones is shown too.  Issue 9's stronger form
   (:func:`_bit_rows`): the same 0.2 s run against ``BITstar`` after
   ``Settings.bit_budget`` (10 s) + ``simplifyMax`` with the exact peer,
   exact-valid paths only, interleaved seed by seed over
   ``Settings.bit_seeds`` seeds (5 in the full suite: 10 s runs), on every
   static scene of the suite (the moving scene is left out: OMPL would plan
   through frozen movers).  Target: ratio <= 1.005.  And
   (:func:`_corridor_first_rows`) ``improved-rrt-star`` successes within
   0.2 s (``stop="first"``) in both narrow corridors over all seeds.
3. **Narrow corridor**: success counts of ``sat-rrt`` and
   ``improved-rrt-star`` within 1 s against OMPL ``RRTstar`` within 1 s.
   Target: at least OMPL's count.
4. **Node counts** at the first solution, ``sat-rrt`` vs ``goal-rrt`` vs
   ``rrt-connect`` on paper 001's 3D scenes, all at one step D/20 (its
   claim: SAT-RRT needs the fewest).  Medians over the successful runs.
5. **Scale**: median time to first solution with 2,000 obstacles divided by
   that with 20 (target <= 10x), for ``rrt-connect`` and ``sat-rrt``, with
   OMPL ``RRTConnect``'s ratio on the same scenes for context.  Both scenes
   are :func:`scale_scene`: the same 100 m cube and the same occupied
   volume (20 random oriented boxes with edges U(10, 30) m, or 2,000 with
   edges scaled by (20/2000)^(1/3)).  The many small boxes fragment the free
   space, so more iterations are needed; the time per iteration and the node
   counts are shown to separate the cost of a query from the difficulty of
   the problem.
6. **Memory** of a 100,000-node tree (target < 100 MB): ``rrt-star`` with
   ``max_nodes=100000`` grows until the node limit in a fresh subprocess on a
   scene whose goal is sealed in a box (so no solution stops it early); the
   figure is the planner's ``extra["tree_bytes"]`` and the growth of the
   subprocess's peak resident set during the run (:func:`memory_probe`).

OMPL's paths are re-checked with our exact swept-sphere test; how many fail
it is reported (OMPL checks motions at discrete states, see
:mod:`trajopt.bench.ompl_peer`).

Records
-------
Each run is one JSON line in ``./trajopt-out/bench/vs-ompl.jsonl``
(``vs-ompl-quick.jsonl`` for ``--quick``), keyed by a fingerprint of the code
under test (:func:`code_fingerprint`), the scene (with a fingerprint of its
content), implementation, planner, budget, stop rule and seed.  A run already
recorded is not repeated, so an interrupted suite resumes where it stopped
(:class:`trajopt.bench.records.RunLog`), and records of other code are never
recalled.  Delete the file (or pass ``fresh=True``) to measure afresh;
records from another machine would mix timings.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path as FsPath
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.bench.ompl_peer import INSTALL_HINT, exact_check, ompl_available, ompl_plan
from trajopt.bench.records import RunLog, default_path
from trajopt.core.errors import TrajoptError

if TYPE_CHECKING:  # pragma: no cover
    from sampling.api import Problem
    from trajopt.world.scene import Scene

SUITE = "vs-ompl"

#: Target ratio ours / OMPL (strongest peer) of the median time to the first solution.
TIME_RATIO_TARGET = 0.5
#: The same where OMPL's median is at least :data:`SLOW_PEER_S`.
TIME_RATIO_TARGET_SLOW = 0.2
#: Peer median (s) from which :data:`TIME_RATIO_TARGET_SLOW` applies.
SLOW_PEER_S = 0.005
#: Target ratio against the former (discrete-motion) peer configuration.
TIME_RATIO_TARGET_DISCRETE = 0.2
#: Target ratio of the median first-solution time, 2,000 / 20 obstacles.
SCALE_RATIO_TARGET = 10.0
#: Target memory of a 100,000-node tree (bytes).
MEMORY_TARGET = 100 * 2**20


@dataclass(frozen=True)
class Settings:
    """Sizes and budgets of one suite run (defaults: the full suite).

    Attributes
    ----------
    seeds : int
        Seeds ``0 .. seeds - 1`` for every figure.
    first_budget : float
        Budget of the time-to-first-solution runs (s).
    ours_length_budget, ompl_length_budget : float
        Budgets of the path-length comparison (s): ours with
        ``stop="budget"`` and pruning, OMPL BIT* followed by ``simplifyMax``.
    corridor_budget : float
        Budget of every narrow-corridor run (s).
    scale_counts : tuple of int
        Obstacle counts of the scale figure (small, large).
    memory_nodes : int
        Tree size of the memory figure.
    ompl_callback : {"kernel", "is_free"}
        State-validity callback of the ``"discrete"`` peer: our compiled point
        kernel called from Python (default, the faster peer) or
        ``checker.is_free``.
    peers : tuple of {"exact", "discrete"}
        OMPL configurations of the time-to-first rows (:data:`PEERS`): the
        strongest (an exact whole-edge ``MotionValidator``), and the former
        peer (OMPL's discrete motion check).  Every other OMPL figure uses
        ``"exact"``.
    suite_scenes : bool
        Also measure the generated suite scenes (:func:`suite_benches`).
    bit_budget : float
        Budget (s) of OMPL BIT* in the issue-9 length figure (:func:`_bit_rows`):
        ours pruned after ``ours_length_budget`` against BIT* after
        ``bit_budget`` + ``simplifyMax`` (exact peer).  Issue 9: 10 s.
    bit_seeds : int
        Seeds ``0 .. bit_seeds - 1`` of that figure (both sides, interleaved):
        BIT* at 10 s x 20 seeds x 7 scenes would take 23 minutes, so the full
        suite runs 5 seeds (a smaller, stated sample).
    corridor_first_budget : float
        Budget (s) of the issue-9 corridor figure: ``improved-rrt-star``
        ``stop="first"`` successes over ``seeds`` seeds (target: all).
    """

    seeds: int = 20
    first_budget: float = 2.0
    ours_length_budget: float = 0.2
    ompl_length_budget: float = 1.0
    corridor_budget: float = 1.0
    scale_counts: tuple[int, int] = (20, 2000)
    memory_nodes: int = 100_000
    ompl_callback: str = "kernel"
    peers: tuple[str, ...] = ("exact", "discrete")
    suite_scenes: bool = True
    bit_budget: float = 10.0
    bit_seeds: int = 5
    corridor_first_budget: float = 0.2

    @classmethod
    def quick(cls) -> Settings:
        """The ``--quick`` sizes: 3 seeds, 1 s first-solution budget, BIT* for 1 s."""
        return cls(seeds=3, first_budget=1.0, bit_budget=1.0, bit_seeds=3)


# --------------------------------------------------------------------------- #
# Scenes
# --------------------------------------------------------------------------- #


def _scene(d: dict[str, Any]) -> Scene:
    from trajopt.world.scene import scene_from_dict

    return scene_from_dict(d)


def _clear_of(obstacles: list[Any], points: np.ndarray, clearance: float) -> list[Any]:
    """The obstacles whose signed distance to every point exceeds ``clearance``."""
    from trajopt.world.reference import signed_distance

    return [ob for ob in obstacles if float(np.min(signed_distance(ob, points))) > clearance]


def threat_field(n: int = 20, seed: int = 0) -> Scene:
    """A generated threat field: 20 x 20 x 2 km, ``n`` zones, 200 m margin.

    Half of the zones are centred within 1.5 km of the start-goal diagonal
    (so the straight line is blocked), the others uniform; alternately
    full-height vertical cylinders and ground-centred spheres (domes), radii
    U(800, 2000) m; zones within 300 m (plus the
    margin) of the start ``(500, 500, 500)`` or the goal
    ``(19500, 19500, 500)`` are dropped.  Altitude band (100, 1800) m.
    """
    from trajopt.world.obstacles import Cylinder, Sphere

    rng = np.random.default_rng(seed)
    ends = np.array([[500.0, 500.0, 500.0], [19500.0, 19500.0, 500.0]])
    obs: list[Any] = []
    diag = np.array([1.0, 1.0]) / np.sqrt(2.0)
    normal = np.array([-1.0, 1.0]) / np.sqrt(2.0)
    for i in range(n):
        if i < n // 2:  # on the start-goal diagonal, so the straight line is blocked
            c = 10000.0 + rng.uniform(-11000.0, 11000.0) * diag
            c += rng.uniform(-1500.0, 1500.0) * normal
        else:
            c = rng.uniform(2000.0, 18000.0, size=2)
        r = float(rng.uniform(800.0, 2000.0))
        if i % 2 == 0:
            obs.append(Cylinder(c, r, np.array([0.0, 2000.0])))
        else:
            obs.append(Sphere(np.array([c[0], c[1], 0.0]), r))
    obs = _clear_of(obs, ends, 500.0)
    return _scene(
        {
            "version": 1,
            "name": f"generated-threat-field-{n}",
            "bounds": {"min": [0, 0, 0], "max": [20000, 20000, 2000]},
            "altitude": [100, 1800],
            "start": ends[0].tolist(),
            "goal": ends[1].tolist(),
            "margin": 200.0,
            "obstacles": [ob.to_dict() for ob in obs],
        }
    )


def box_clutter(
    n: int = 30,
    seed: int = 0,
    side: float = 20.0,
    size: tuple[float, float] = (0.5, 3.0),
    radius: float = 0.3,
    sealed_goal: bool = False,
) -> Scene:
    """``n`` random oriented boxes in a cube of side ``side`` (m), vehicle radius R.

    Half of the box centres are near the start-goal diagonal (normal
    scatter of ``side / 15``, so the straight line is blocked), the others
    uniform in the cube; edges U(*size), roll/pitch/yaw uniform;
    boxes within 1 m (plus R) of the start ``(1, 1, 1) side/20`` or the goal
    (the opposite corner) are dropped.  With ``sealed_goal`` the goal is
    enclosed by six walls (no path exists: used to grow a tree to its node
    limit).
    """
    from trajopt.world.obstacles import Box

    rng = np.random.default_rng(seed)
    s = side / 20.0
    ends = np.array([[s, s, s], [side - s, side - s, side - s]])
    centers = rng.uniform(0.0, side, size=(n, 3))
    half = n // 2  # these are centred near the start-goal diagonal, to block the straight line
    u = rng.uniform(0.1, 0.9, size=(half, 1))
    centers[:half] = ends[0] + u * (ends[1] - ends[0]) + rng.normal(0.0, side / 15.0, (half, 3))
    sizes = rng.uniform(size[0], size[1], size=(n, 3))
    rpys = rng.uniform(-180.0, 180.0, size=(n, 3))
    obs: list[Any] = [Box(c, e, r) for c, e, r in zip(centers, sizes, rpys, strict=True)]
    obs = _clear_of(obs, ends, radius + 1.0)
    if sealed_goal:
        g, h, t = ends[1], 0.6 * s + radius, 0.1
        for axis in range(3):
            for sign in (-1.0, 1.0):
                c = g.copy()
                c[axis] += sign * (h + t)
                e = np.full(3, 2.0 * (h + 2.0 * t))
                e[axis] = t
                obs.append(Box(c, e, np.zeros(3)))
    return _scene(
        {
            "version": 1,
            "name": f"generated-box-clutter-{n}" + ("-sealed" if sealed_goal else ""),
            "bounds": {"min": [0, 0, 0], "max": [side, side, side]},
            "start": ends[0].tolist(),
            "goal": ends[1].tolist(),
            "vehicle": {"radius": radius},
            "obstacles": [ob.to_dict() for ob in obs],
        }
    )


def corridor(hole: float = 1.5, radius: float = 0.3) -> Scene:
    """A 20 m cube split by a 1 m wall at x = 10 with one ``hole`` x ``hole`` m opening.

    The opening is centred at ``(y, z) = (10, 10)``; start ``(2, 4, 4)`` and
    goal ``(18, 4, 16)`` are placed so that the straight line hits the wall.
    """
    from trajopt.world.obstacles import Box

    c, h, t = 10.0, hole / 2.0, 1.0
    walls = [  # four slabs around the square hole centred at (y, z) = (10, 10)
        Box(
            np.array([c, (c + h + 20.0) / 2, 10.0]), np.array([t, 20.0 - c - h, 20.0]), np.zeros(3)
        ),
        Box(np.array([c, (c - h) / 2, 10.0]), np.array([t, c - h, 20.0]), np.zeros(3)),
        Box(np.array([c, c, (c + h + 20.0) / 2]), np.array([t, 2 * h, 20.0 - c - h]), np.zeros(3)),
        Box(np.array([c, c, (c - h) / 2]), np.array([t, 2 * h, c - h]), np.zeros(3)),
    ]
    return _scene(
        {
            "version": 1,
            "name": "generated-corridor",
            "bounds": {"min": [0, 0, 0], "max": [20, 20, 20]},
            "start": [2.0, 4.0, 4.0],
            "goal": [18.0, 4.0, 16.0],
            "vehicle": {"radius": radius},
            "obstacles": [ob.to_dict() for ob in walls],
        }
    )


def mixed_2d(n: int = 120, seed: int = 0, side: float = 200.0, radius: float = 0.5) -> Scene:
    """A dense 2D map: ``n`` obstacles, circles, rectangles and convex polygons in turn.

    ``side`` x ``side`` m, start ``(5, 5)``, goal the opposite corner; half of
    the obstacles are centred near the start-goal diagonal (normal scatter of
    ``side / 10``), the others uniform; sizes U(4, 14) m (circle diameter,
    rectangle sides, polygon span: the hull of 6 random points); obstacles
    within ``radius + 2`` m of the start or the goal are dropped.  Deterministic
    in ``seed``.
    """
    from trajopt.world.obstacles import Circle, Polygon, Rectangle

    rng = np.random.default_rng(seed)
    ends = np.array([[5.0, 5.0], [side - 5.0, side - 5.0]])
    obs: list[Any] = []
    for i in range(n):
        if i % 2 == 0:
            u = rng.uniform(0.05, 0.95)
            c = ends[0] + u * (ends[1] - ends[0]) + rng.normal(0.0, side / 10.0, 2)
        else:
            c = rng.uniform(0.0, side, 2)
        size = float(rng.uniform(4.0, 14.0))
        kind = i % 3
        if kind == 0:
            obs.append(Circle(c, size / 2.0))
        elif kind == 1:
            e = rng.uniform(0.3, 1.0, 2) * size
            obs.append(Rectangle(c, e, angle_deg=float(rng.uniform(-90.0, 90.0))))
        else:
            obs.append(Polygon(c + rng.uniform(-size / 2.0, size / 2.0, (6, 2))))
    obs = _clear_of(obs, ends, radius + 2.0)
    return _scene(
        {
            "version": 1,
            "name": f"generated-mixed-2d-{n}",
            "bounds": {"min": [0, 0], "max": [side, side]},
            "start": ends[0].tolist(),
            "goal": ends[1].tolist(),
            "vehicle": {"radius": radius},
            "obstacles": [ob.to_dict() for ob in obs],
        }
    )


def sphere_field(n: int = 2000, seed: int = 0, side: float = 1000.0) -> Scene:
    """``n`` small spheres (radius U(5, 15) m) in a cube of side ``side`` m.

    Half are centred near the start-goal diagonal (normal scatter of
    ``side / 20``) so the straight line is blocked, the others uniform;
    vehicle radius 1 m, margin 2 m; start ``(20, 20, 20)``, goal the opposite
    corner; spheres within 10 m of either are dropped.
    """
    from trajopt.world.obstacles import Sphere

    rng = np.random.default_rng(seed)
    ends = np.array([[20.0, 20.0, 20.0], [side - 20.0, side - 20.0, side - 20.0]])
    centers = rng.uniform(0.0, side, (n, 3))
    half = n // 2
    u = rng.uniform(0.02, 0.98, (half, 1))
    centers[:half] = ends[0] + u * (ends[1] - ends[0]) + rng.normal(0.0, side / 20.0, (half, 3))
    radii = rng.uniform(5.0, 15.0, n)
    obs: list[Any] = [Sphere(c, float(r)) for c, r in zip(centers, radii, strict=True)]
    near = np.min(np.linalg.norm(centers[:, None, :] - ends[None, :, :], axis=2), axis=1) - radii
    obs = [ob for ob, dn in zip(obs, near, strict=True) if dn > 10.0]
    return _scene(
        {
            "version": 1,
            "name": f"generated-sphere-field-{n}",
            "bounds": {"min": [0, 0, 0], "max": [side, side, side]},
            "start": ends[0].tolist(),
            "goal": ends[1].tolist(),
            "margin": 2.0,
            "vehicle": {"radius": 1.0},
            "obstacles": [ob.to_dict() for ob in obs],
        }
    )


def moving_scene(seed: int = 0) -> Scene:
    """A small 3D scene with moving obstacles: a 30 m cube, 8 static boxes, 6 moving spheres.

    The spheres (radius 1.5 m) cross the start-goal diagonal at 1 m/s; the
    vehicle (R = 0.3 m) is timed at its cruise speed of 3 m/s.  Start
    ``(2, 2, 2)``, goal the opposite corner.
    """
    from trajopt.world.obstacles import Box, Sphere

    rng = np.random.default_rng(seed)
    ends = np.array([[2.0, 2.0, 2.0], [28.0, 28.0, 28.0]])
    obs: list[Any] = []
    for _ in range(8):
        u = rng.uniform(0.15, 0.85)
        c = ends[0] + u * (ends[1] - ends[0]) + rng.normal(0.0, 3.0, 3)
        obs.append(Box(c, rng.uniform(2.0, 5.0, 3), rng.uniform(-180.0, 180.0, 3)))
    for k in range(6):
        u = (k + 1) / 7.0
        c = ends[0] + u * (ends[1] - ends[0]) + rng.normal(0.0, 1.0, 3)
        v = rng.normal(0.0, 1.0, 3)
        v -= v.dot([1, 1, 1]) / 3.0  # across the diagonal
        v /= max(float(np.linalg.norm(v)), 1e-9)
        c = c - 4.0 * v  # reaches the diagonal after ~4 s
        obs.append(Sphere(c, 1.5, velocity=v))
    obs = _clear_of(obs, ends, 1.3)
    return _scene(
        {
            "version": 1,
            "name": "generated-moving",
            "bounds": {"min": [0, 0, 0], "max": [30, 30, 30]},
            "start": ends[0].tolist(),
            "goal": ends[1].tolist(),
            "vehicle": {"radius": 0.3, "cruise_speed": 3.0},
            "obstacles": [ob.to_dict() for ob in obs],
        }
    )


def frozen(scene: Scene) -> tuple[Scene, int]:
    """``scene`` with every moving obstacle frozen at its ``t = 0`` position.

    What OMPL's geometric planners (no time axis) can be given of a scene
    with movers; returns the scene and how many obstacles were frozen.
    """
    movers = sum(1 for ob in scene.obstacles if ob.moving)
    if movers == 0:
        return scene, 0
    d = scene.to_dict()
    obs = []
    for ob in scene.obstacles:
        item = ob.to_dict()
        for body in item.values():
            if isinstance(body, dict):
                body.pop("velocity", None)
        obs.append(item)
    d["obstacles"] = obs
    d["name"] = f"{scene.name}-frozen"
    return _scene(d), movers


def scale_scene(n: int, seed: int = 0) -> Scene:
    """``n`` boxes in a 100 m cube at the occupied volume of 20 boxes of edge U(10, 30) m."""
    k = (20.0 / n) ** (1.0 / 3.0)
    return box_clutter(n, seed=seed, side=100.0, size=(10.0 * k, 30.0 * k))


def static_part(scene: Scene) -> tuple[Scene, int]:
    """``scene`` without its moving obstacles, and how many were removed.

    OMPL's geometric planners have no time axis, so both sides are measured
    on the static part of a scene with movers.
    """
    movers = sum(1 for ob in scene.obstacles if ob.moving)
    if movers == 0:
        return scene, 0
    d = scene.to_dict()
    d["obstacles"] = [ob.to_dict() for ob in scene.obstacles if not ob.moving]
    d["name"] = f"{scene.name}-static"
    return _scene(d), movers


def suite_benches() -> list[Bench]:
    """The generated suite scenes of issue 9 (deterministic; built on each call).

    A 20 km threat field of cylinders and domes (:func:`threat_field`), a
    20 m cube with 30 boxes (:func:`box_clutter`), a narrow corridor
    (:func:`corridor`), a dense 2D map of circles, rectangles and polygons
    (:func:`mixed_2d`), 2,000 small spheres in a 1 km cube
    (:func:`sphere_field`) and a small scene with moving obstacles
    (:func:`moving_scene`; OMPL is given them frozen at t = 0).
    """
    return [
        Bench(threat_field(20), "gen: 20 km threat field, 20 zones"),
        Bench(box_clutter(30), "gen: 20 m cube, 30 boxes"),
        Bench(corridor(), "gen: narrow corridor (1.5 m hole)"),
        Bench(mixed_2d(), "gen: 2D map, 120 circles/rectangles/polygons"),
        Bench(sphere_field(), "gen: 2,000 spheres in a 1 km cube"),
        Bench(moving_scene(), "gen: 30 m cube, 6 moving spheres (OMPL: frozen)"),
    ]


def _builtin(name: str) -> tuple[Scene, str]:
    """The built-in scene ``name`` (its static part) and its label for the table.

    Raises
    ------
    TrajoptError
        When the scene cannot be loaded: the suite measures the built-in scenes
        and never substitutes another scene for one of them.
    """
    from trajopt.scenes import load_builtin

    try:
        scene, label = load_builtin(name), name
    except (LookupError, ValueError, OSError) as exc:
        raise TrajoptError(
            f"bench vs-ompl: built-in scene {name!r} failed to load, nothing measured: "
            + " ".join(str(exc).split())
        ) from None
    scene, movers = static_part(scene)
    if movers:
        label += f" (static part: {movers} movers removed)"
    return scene, label


def fingerprint(scene: Scene) -> str:
    """First 10 hex digits of the SHA-1 of the scene's canonical JSON."""
    text = json.dumps(scene.to_dict(), sort_keys=True)
    return hashlib.sha1(text.encode("utf-8")).hexdigest()[:10]


@functools.cache
def code_fingerprint() -> str:
    """First 8 hex digits of the SHA-1 of the code a run's figures depend on.

    The sources of :mod:`sampling`, :mod:`trajopt.world` and the OMPL peer,
    plus the installed OMPL version.  It is part of every record key, so a
    record measured with other code is not recalled (a resumed suite mixes
    no stale figures in).
    """
    import sampling
    import trajopt.world

    h = hashlib.sha1()
    files = [FsPath(__file__).with_name("ompl_peer.py")]
    for pkg in (sampling, trajopt.world):
        files += sorted(FsPath(next(iter(pkg.__path__))).glob("*.py"))
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    h.update(_ompl_version().encode())
    return h.hexdigest()[:8]


# --------------------------------------------------------------------------- #
# Runs
# --------------------------------------------------------------------------- #


@dataclass
class Bench:
    """One scene under test.

    Attributes
    ----------
    scene : Scene
    label : str
        Shown in the table and part of the record keys.
    fp : str
        :func:`fingerprint` of the scene (computed).
    """

    scene: Scene
    label: str
    fp: str = ""
    _problem: Problem | None = field(default=None, repr=False)
    _peer: tuple[Scene, Problem | None] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.fp = fingerprint(self.scene)

    @property
    def scene_has_movers(self) -> bool:
        """True when an obstacle of :attr:`scene` moves."""
        return any(ob.moving for ob in self.scene.obstacles)

    @property
    def peer_scene(self) -> Scene:
        """What OMPL is given: the scene, its moving obstacles frozen at t = 0 (:func:`frozen`)."""
        if self._peer is None:
            fz, movers = frozen(self.scene)
            self._peer = (fz, None if movers else self.problem)
        return self._peer[0]

    @property
    def peer_problem(self) -> Problem:
        """The :class:`sampling.api.Problem` of :attr:`peer_scene` (built once)."""
        fz = self.peer_scene
        assert self._peer is not None
        if self._peer[1] is None:
            from sampling.api import Problem

            self._peer = (fz, Problem.from_scene(fz))
        return self._peer[1]  # type: ignore[return-value]

    @property
    def problem(self) -> Problem:
        """The :class:`sampling.api.Problem` (built once; its checker is reused)."""
        if self._problem is None:
            from sampling.api import Problem

            self._problem = Problem.from_scene(self.scene)
        return self._problem


def run_key(
    bench: Bench, impl: str, planner: str, stop: str, budget: float, seed: int, extra: str = ""
) -> str:
    """The record key naming one run completely."""
    tail = f"|{extra}" if extra else ""
    return (
        f"{SUITE}|code={code_fingerprint()}|{bench.label}@{bench.fp}|{impl}:{planner}"
        f"|stop={stop}|budget={budget:g}{tail}|seed={seed}"
    )


def ours_record(
    bench: Bench,
    planner: str,
    seed: int,
    budget: float,
    stop: str,
    params: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run ``sampling.plan`` once (with planner ``params``, if any); the record (no waypoints).

    The scene's prepared problem (:attr:`Bench.problem`) is passed in, so the
    collision checker is built once per scene and reused by every seed --
    exactly as OMPL's runs reuse it (:func:`ompl_record`).
    """
    import sampling

    problem = bench.problem
    t0 = time.perf_counter()
    res = sampling.plan(
        bench.scene, planner, seed=seed, budget=budget, stop=stop, problem=problem, **(params or {})
    )
    call = time.perf_counter() - t0
    ok = str(res.status) == "ok" and res.path is not None
    invalid = exact_check(bench.problem.checker, res.path.waypoints) if ok else None
    ttf = res.time_to_first_s
    if ok and ttf is None and stop == "first":
        ttf = res.time_s
    return {
        "impl": "trajopt",
        "scene": bench.label,
        "planner": planner,
        "seed": seed,
        "budget": budget,
        "stop": stop,
        "status": str(res.status),
        "time_to_first_s": ttf if ok or stop == "budget" else None,
        "time_s": res.time_s,
        "call_time_s": call,
        "nodes": res.nodes,
        "iterations": res.iterations,
        "collision_checks": res.collision_checks,
        "length": res.length,
        "waypoints": None if res.path is None else len(res.path),
        "unpruned_length": res.extra.get("unpruned_length"),
        "prune_time_s": res.extra.get("prune_time_s"),
        "tree_bytes": res.extra.get("tree_bytes"),
        "invalid_segments": invalid,
        "exact_valid": None if invalid is None else invalid == 0,
    }


def ompl_record(
    bench: Bench,
    planner: str,
    seed: int,
    budget: float,
    stop: str,
    simplify: bool = False,
    callback: str = "kernel",
    motion: str = "exact",
) -> dict[str, Any]:
    """Run :func:`~trajopt.bench.ompl_peer.ompl_plan` once; the record (no path).

    OMPL runs on :attr:`Bench.peer_scene` (moving obstacles frozen at t = 0).
    """
    out = ompl_plan(
        bench.peer_scene,
        planner,
        seed=seed,
        budget=budget,
        simplify=simplify,
        stop=stop,
        problem=bench.peer_problem,
        callback=callback,
        motion=motion,
    )
    path = out.pop("path")
    out["waypoints"] = None if path is None else len(path)
    out.update(impl="ompl", scene=bench.label, simplify=simplify, callback=callback)
    return out


#: The OMPL peer configurations: record tag -> ``ompl_plan(motion=...)``.
PEERS = {"exact": "exact", "discrete": "discrete"}
#: Their labels in the table.
PEER_LABELS = {
    "exact": "OMPL {p} (exact edge MotionValidator)",
    "discrete": "OMPL {p} (discrete motion check, former peer)",
}


class Runner:
    """Runs (or recalls) the seeds of one configuration, warming up first.

    Parameters
    ----------
    log : RunLog
    seeds : int
    console : rich.console.Console or None
        Progress lines go here.
    ompl_callback : {"kernel", "is_free"}
        OMPL's state-validity callback (see :func:`~trajopt.bench.ompl_peer.ompl_plan`).
    """

    def __init__(
        self, log: RunLog, seeds: int, console: Any = None, ompl_callback: str = "kernel"
    ) -> None:
        self.log = log
        self.seeds = seeds
        self.console = console
        self.ompl_callback = ompl_callback
        self._warm: set[tuple[str, str, str]] = set()
        self.ran = 0
        self.recalled = 0

    def _say(self, text: str) -> None:
        if self.console is not None:
            self.console.log(text)

    def seeds_of(
        self,
        bench: Bench,
        impl: str,
        planner: str,
        stop: str,
        budget: float,
        simplify: bool = False,
        motion: str = "exact",
        params: dict[str, Any] | None = None,
    ) -> list[dict[str, Any]]:
        """The records of seeds ``0 .. seeds-1`` of one configuration.

        Parameters
        ----------
        bench : Bench
        impl : {"trajopt", "ompl"}
        planner : str
            Registry name (ours) or ``ompl.geometric`` class name (OMPL).
        stop : {"first", "budget"}
        budget : float
            Seconds per run.
        simplify : bool
            OMPL only: ``simplifyMax`` after the run.
        motion : {"exact", "discrete"}
            OMPL only: the peer configuration (see :data:`PEERS`).
        params : dict, optional
            Ours only: planner parameters (part of the record key).

        Returns
        -------
        list of dict
            One record per seed, recalled from the log or measured now (and
            appended) -- after one unrecorded warm-up run when anything is
            measured.
        """
        cfg: tuple[Any, ...] = (impl, planner, stop, budget, simplify, motion)
        if params:
            cfg += (tuple(sorted(params.items())),)
        return self.interleaved(bench, [cfg])[0]

    def _key(
        self,
        bench: Bench,
        impl: str,
        planner: str,
        stop: str,
        budget: float,
        simplify: bool,
        motion: str,
        seed: int,
        params: tuple[tuple[str, Any], ...] = (),
    ) -> str:
        tags = ["simplifyMax"] if simplify else []
        if params:
            tags.append("params=" + ",".join(f"{k}={v!r}" for k, v in params))
        if impl == "ompl":
            tags.append(f"motion={motion}")
            if motion == "discrete" and self.ompl_callback != "kernel":
                tags.append(f"callback={self.ompl_callback}")
        return run_key(bench, impl, planner, stop, budget, seed, "|".join(tags))

    def interleaved(
        self, bench: Bench, configs: Sequence[tuple[Any, ...]]
    ) -> list[list[dict[str, Any]]]:
        """The records of several configurations, run seed by seed in turn.

        ``configs`` are ``(impl, planner, stop, budget, simplify, motion)``
        tuples, optionally followed by ours' parameters as sorted ``(name,
        value)`` pairs (see :meth:`seeds_of`).  For seed 0 every configuration runs,
        then seed 1, ...: slow drifts of the machine's load hit every
        configuration alike.  Returns one list of records per configuration.
        """
        keys = [[self._key(bench, *c[:6], s, *c[6:]) for s in range(self.seeds)] for c in configs]
        for c, ks in zip(configs, keys, strict=True):
            todo = [k for k in ks if k not in self.log]
            if todo:
                impl, planner, stop, budget, _simp, motion = c[:6]
                self._say(
                    f"{bench.label}: {impl} {planner}"
                    + (f" ({motion})" if impl == "ompl" else "")
                    + f" stop={stop} budget={budget:g}s - {len(todo)} runs "
                    f"({len(ks) - len(todo)} recorded)"
                )
                self._warmup(bench, impl, planner, motion)

        def measure(c: tuple[Any, ...], seed: int) -> dict[str, Any]:
            impl, planner, stop, budget, simplify, motion = c[:6]
            if impl == "ompl":
                return ompl_record(
                    bench, planner, seed, budget, stop, simplify, self.ompl_callback, motion
                )
            if c[6:]:
                return ours_record(bench, planner, seed, budget, stop, params=dict(c[6]))
            return ours_record(bench, planner, seed, budget, stop)

        out: list[list[dict[str, Any]]] = [[] for _ in configs]
        # one fsync after the loop, not one before every timed run (each put the process to
        # sleep and resumed it with cold caches: tens of microseconds on both sides, issue 9)
        with self.log.deferred_sync():
            for seed in range(self.seeds):
                for j, c in enumerate(configs):
                    key = keys[j][seed]
                    if key in self.log:
                        self.recalled += 1
                    else:
                        self.ran += 1
                    out[j].append(self.log.run(key, functools.partial(measure, c, seed)))
        return out

    def _warmup(self, bench: Bench, impl: str, planner: str, motion: str = "exact") -> None:
        """One unrecorded run, so JIT compilation and caches are not timed."""
        tag = (bench.label, impl, planner + (f"|{motion}" if impl == "ompl" else ""))
        if tag in self._warm:
            return
        self._warm.add(tag)
        seed = 10_000
        if impl == "ompl":
            ompl_plan(
                bench.peer_scene,
                "RRTConnect",
                seed=seed,
                budget=0.2,
                problem=bench.peer_problem,
                callback=self.ompl_callback,
                motion=motion,
            )
        else:
            ours_record(bench, planner, seed, 0.3, "first")


# --------------------------------------------------------------------------- #
# Statistics and formatting
# --------------------------------------------------------------------------- #


def _ok(rec: dict[str, Any]) -> bool:
    return rec.get("status") == "ok"


def successes(recs: Sequence[dict[str, Any]]) -> int:
    """Runs with status ``ok``."""
    return sum(1 for r in recs if _ok(r))


def median_time(recs: Sequence[dict[str, Any]]) -> float:
    """Median time to first solution (s); a failed run counts as ``+inf``."""
    vals = [
        float(r["time_to_first_s"]) if _ok(r) and r.get("time_to_first_s") is not None else math.inf
        for r in recs
    ]
    return statistics.median(vals) if vals else math.nan


def median_of(recs: Sequence[dict[str, Any]], name: str) -> float:
    """Median of ``name`` over the successful runs (``nan`` when none)."""
    vals = [float(r[name]) for r in recs if _ok(r) and r.get(name) is not None]
    return statistics.median(vals) if vals else math.nan


def exact_invalid(recs: Sequence[dict[str, Any]]) -> int:
    """Successful runs whose path fails our exact check."""
    return sum(1 for r in recs if _ok(r) and r.get("exact_valid") is False)


def _ms(t: float) -> str:
    if math.isnan(t):
        return "n/a"
    if math.isinf(t):
        return "no solution"
    return f"{t * 1e3:.1f} ms" if t < 10 else f"{t:.1f} s"


def _ratio(a: float, b: float) -> float:
    if math.isnan(a) or math.isnan(b):
        return math.nan
    if math.isinf(a) and math.isinf(b):
        return math.nan
    if b == 0:
        return math.inf
    return a / b


def _fmt_ratio(r: float) -> str:
    if math.isnan(r):
        return "n/a"
    if math.isinf(r):
        return "inf"
    return f"{r:.3f}" if r < 0.1 else f"{r:.2f}"


def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("met" if ok else "NOT met")


def _succ_text(recs: Sequence[dict[str, Any]]) -> str:
    return f"{successes(recs)}/{len(recs)}"


def _ompl_succ_text(recs: Sequence[dict[str, Any]]) -> str:
    bad = exact_invalid(recs)
    return f"{successes(recs)}/{len(recs)}" + (f", {bad} fail exact check" if bad else "")


Row = tuple[str, str, str, str, str, str, str]
COLUMNS = ("scene", "measure", "trajopt", "OMPL / peer", "ratio", "target", "verdict")


# --------------------------------------------------------------------------- #
# The suite
# --------------------------------------------------------------------------- #


def time_target(t_peer: float) -> float:
    """Target ratio ours / OMPL (strongest peer) for a peer median of ``t_peer`` seconds.

    :data:`TIME_RATIO_TARGET_SLOW` where OMPL needs at least
    :data:`SLOW_PEER_S`, else :data:`TIME_RATIO_TARGET`.
    """
    return TIME_RATIO_TARGET_SLOW if t_peer >= SLOW_PEER_S else TIME_RATIO_TARGET


def _time_rows(
    runner: Runner, bench: Bench, st: Settings, have_ompl: bool, full: bool = True
) -> tuple[list[Row], list[dict[str, Any]]]:
    """Time-to-first rows of one scene (and, with ``full``, RRT* and path length).

    ``rrt-connect``, ``sat-rrt`` and OMPL ``RRTConnect`` in every peer
    configuration of ``st.peers`` run interleaved seed by seed.
    """
    rows: list[Row] = []
    ompl_all: list[dict[str, Any]] = []
    ours = ("rrt-connect", "sat-rrt")
    peers = st.peers if have_ompl else ()
    configs = [("trajopt", p, "first", st.first_budget, False, "") for p in ours]
    configs += [("ompl", "RRTConnect", "first", st.first_budget, False, m) for m in peers]
    recs = runner.interleaved(bench, configs)
    mine_by = dict(zip(ours, recs[: len(ours)], strict=True))
    theirs_by = dict(zip(peers, recs[len(ours) :], strict=True))
    for r in theirs_by.values():
        ompl_all += r
    pairs: list[tuple[str, list[dict[str, Any]], str, list[dict[str, Any]] | None, str]] = []
    for planner in ours:
        if not peers:
            pairs.append((planner, mine_by[planner], "RRTConnect", None, ""))
        for m in peers:
            pairs.append((planner, mine_by[planner], "RRTConnect", theirs_by[m], m))
    if full:
        rs_configs = [("trajopt", "improved-rrt-star", "first", st.first_budget, False, "")]
        if have_ompl:
            rs_configs.append(("ompl", "RRTstar", "first", st.first_budget, False, "exact"))
        rs = runner.interleaved(bench, rs_configs)
        if have_ompl:
            ompl_all += rs[1]
        pairs.append(("improved-rrt-star", rs[0], "RRTstar", rs[1] if have_ompl else None, "exact"))
    for planner, mine, peer, theirs, motion in pairs:
        t_ours = median_time(mine)
        label = PEER_LABELS.get(motion, "OMPL {p}").format(p=peer)
        target_text = "<= 0.5 (0.2 if OMPL >= 5 ms)"
        if theirs is not None:
            t_peer = median_time(theirs)
            ratio = _ratio(t_ours, t_peer)
            if motion == "exact":
                target = time_target(t_peer)
            else:
                target, target_text = (
                    TIME_RATIO_TARGET_DISCRETE,
                    f"<= {TIME_RATIO_TARGET_DISCRETE:g}",
                )
            peer_text = (
                f"{_ms(t_peer)} ({_ompl_succ_text(theirs)}; "
                f"call {_ms(median_of(theirs, 'call_time_s'))})"
            )
            verdict = _verdict(None if math.isnan(ratio) else ratio <= target)
        else:
            peer_text, ratio, verdict = "OMPL not installed", math.nan, "n/a"
        overhead = median_of(
            [dict(r, overhead=r["call_time_s"] - r["time_to_first_s"]) for r in mine if _ok(r)],
            "overhead",
        )
        rows.append(
            (
                bench.label,
                f"time to first solution: {planner} vs {label}",
                f"{_ms(t_ours)} ({_succ_text(mine)}; call {_ms(median_of(mine, 'call_time_s'))}; "
                f"fixed {_us(overhead)})",
                peer_text,
                _fmt_ratio(ratio),
                target_text,
                verdict,
            )
        )
    if not full:
        return rows, ompl_all
    # path length: ours 0.2 s pruned vs BIT* 1 s + simplifyMax
    mine = runner.seeds_of(bench, "trajopt", "improved-rrt-star", "budget", st.ours_length_budget)
    l_ours = median_of(mine, "length")
    straight = float(np.linalg.norm(bench.scene.goal - bench.scene.start))
    if have_ompl:
        theirs = runner.seeds_of(
            bench, "ompl", "BITstar", "budget", st.ompl_length_budget, simplify=True
        )
        ompl_all += theirs
        l_peer = median_of(theirs, "length")
        ratio = _ratio(l_ours, l_peer)
        peer_text = f"{_len(l_peer)} ({_ompl_succ_text(theirs)})"
        if exact_invalid(theirs):
            valid = [r for r in theirs if r.get("exact_valid")]
            peer_text += f"; exact-valid only {_len(median_of(valid, 'length'))}"
        verdict = _verdict(None if math.isnan(ratio) else ratio <= 1.0)
    else:
        peer_text, ratio, verdict = "OMPL not installed", math.nan, "n/a"
    rows.append(
        (
            bench.label,
            f"path length: improved-rrt-star {st.ours_length_budget:g} s pruned vs OMPL BITstar "
            f"{st.ompl_length_budget:g} s + simplifyMax (straight line {_len(straight)})",
            f"{_len(l_ours)} ({_succ_text(mine)})",
            peer_text,
            _fmt_ratio(ratio),
            "<= 1",
            verdict,
        )
    )
    return rows, ompl_all


def _len(x: float) -> str:
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "no solution"
    return f"{x / 1000:.2f} km" if x >= 1000 else f"{x:.2f} m"


def _nodes_row(runner: Runner, bench: Bench, budget: float) -> Row:
    """Paper 001's node counts: the three planners at one step, D/20 (sat-rrt's default).

    ``rrt-connect``'s own default step is OMPL's range, 4x longer, which
    needs fewer nodes for a reason that is not the algorithm; the paper
    compares the algorithms at one step size.
    """
    from sampling.rrt import default_step

    step = default_step(bench.problem)
    med = {}
    counts = {}
    for planner in ("sat-rrt", "goal-rrt", "rrt-connect"):
        params = {"step": step} if planner == "rrt-connect" else None
        recs = runner.seeds_of(bench, "trajopt", planner, "first", budget, params=params)
        med[planner] = median_of(recs, "nodes")
        counts[planner] = _succ_text(recs)
    others = [med["goal-rrt"], med["rrt-connect"]]
    known = not any(math.isnan(v) for v in (med["sat-rrt"], *others))
    fewest = known and med["sat-rrt"] <= min(others)
    text = ", ".join(
        f"{p} {'n/a' if math.isnan(v) else f'{v:.0f}'} ({counts[p]})" for p, v in med.items()
    )
    ratio = _ratio(med["sat-rrt"], min(others)) if known else math.nan
    return (
        bench.label,
        "nodes at first solution (median), one step D/20: sat-rrt vs goal-rrt vs rrt-connect",
        text,
        "paper 001: SAT-RRT fewest",
        _fmt_ratio(ratio),
        "sat-rrt / min(others) <= 1",
        _verdict(fewest if known else None),
    )


def _corridor_rows(
    runner: Runner, bench: Bench, st: Settings, have_ompl: bool
) -> tuple[list[Row], list[dict[str, Any]]]:
    rows: list[Row] = []
    theirs: list[dict[str, Any]] = []
    n_peer = None
    if have_ompl:
        theirs = runner.seeds_of(bench, "ompl", "RRTstar", "first", st.corridor_budget)
        n_peer = successes(theirs)
    for planner in ("sat-rrt", "improved-rrt-star"):
        mine = runner.seeds_of(bench, "trajopt", planner, "first", st.corridor_budget)
        n = successes(mine)
        rows.append(
            (
                bench.label,
                f"successes within {st.corridor_budget:g} s: {planner} vs OMPL RRTstar",
                f"{n}/{len(mine)} (median {_ms(median_time(mine))})",
                "OMPL not installed"
                if n_peer is None
                else f"{_ompl_succ_text(theirs)} (median {_ms(median_time(theirs))})",
                "n/a" if not n_peer else _fmt_ratio(n / n_peer),
                ">= OMPL",
                _verdict(None if n_peer is None else n >= n_peer),
            )
        )
    return rows, theirs


#: Target of the issue-9 length figure: ours pruned at 0.2 s / BIT* at 10 s + simplifyMax.
BIT_LENGTH_TARGET = 1.005


def _corridor_first_rows(runner: Runner, benches: Sequence[Bench], st: Settings) -> list[Row]:
    """``improved-rrt-star``, ``stop="first"``: successes within ``corridor_first_budget``."""
    rows: list[Row] = []
    for bench in benches:
        mine = runner.seeds_of(
            bench, "trajopt", "improved-rrt-star", "first", st.corridor_first_budget
        )
        n = successes(mine)
        worst = max(
            (float(r["time_to_first_s"]) for r in mine if _ok(r) and r.get("time_to_first_s")),
            default=math.nan,
        )
        its = [int(r["iterations"]) for r in mine if r.get("iterations") is not None]
        rows.append(
            (
                bench.label,
                f"successes within {st.corridor_first_budget:g} s: improved-rrt-star "
                "(stop at first solution)",
                f"{n}/{len(mine)} (median {_ms(median_time(mine))}, slowest {_ms(worst)}; "
                f"iterations median {_num(statistics.median(its) if its else math.nan)}, "
                f"max {max(its, default=0)})",
                "",
                "",
                "all seeds",
                _verdict(n == len(mine)),
            )
        )
    return rows


def _bit_rows(
    log: RunLog, benches: Sequence[Bench], st: Settings, have_ompl: bool, console: Any
) -> tuple[list[Row], list[dict[str, Any]]]:
    """Issue 9's length figure: ours pruned at 0.2 s against BIT* at 10 s + ``simplifyMax``.

    ``improved-rrt-star`` (``stop="budget"``, ``ours_length_budget``, pruned)
    and OMPL ``BITstar`` with the exact peer (``bit_budget``, then
    ``simplifyMax``), interleaved seed by seed over ``bit_seeds`` seeds.  The
    ratio is median(ours) / median(BIT*, exact-valid paths only); a seed
    without a path counts as ``+inf`` length.  Target
    :data:`BIT_LENGTH_TARGET`.
    """
    runner = Runner(log, st.bit_seeds, console)
    rows: list[Row] = []
    ompl_all: list[dict[str, Any]] = []
    for bench in benches:
        configs = [("trajopt", "improved-rrt-star", "budget", st.ours_length_budget, False, "")]
        if have_ompl:
            configs.append(("ompl", "BITstar", "budget", st.bit_budget, True, "exact"))
        recs = runner.interleaved(bench, configs)
        mine = recs[0]
        lengths = [float(r["length"]) if _ok(r) and r.get("length") else math.inf for r in mine]
        l_ours = statistics.median(lengths) if lengths else math.nan
        unpruned = median_of(mine, "unpruned_length")
        its = median_of(mine, "iterations")
        measure = (
            f"path length: improved-rrt-star {st.ours_length_budget:g} s pruned vs OMPL BITstar "
            f"{st.bit_budget:g} s + simplifyMax (exact peer, {st.bit_seeds} seeds)"
        )
        ours_text = (
            f"{_len(l_ours)} ({_succ_text(mine)}; unpruned {_len(unpruned)}; "
            f"{_num(its)} iterations)"
        )
        if not have_ompl:
            rows.append((bench.label, measure, ours_text, "OMPL not installed", "n/a", "", "n/a"))
            continue
        theirs = recs[1]
        ompl_all += theirs
        valid = [
            float(r["length"]) if _ok(r) and r.get("exact_valid") and r.get("length") else math.inf
            for r in theirs
        ]
        l_peer = statistics.median(valid) if valid else math.nan
        ratio = _ratio(l_ours, l_peer)
        paired = [a / b for a, b in zip(lengths, valid, strict=True) if math.isfinite(a + b)]
        peer_text = (
            f"{_len(l_peer)} ({_ompl_succ_text(theirs)}; exact-valid only; "
            f"per-seed ratio max {_fmt_ratio(max(paired, default=math.nan))})"
        )
        rows.append(
            (
                bench.label,
                measure,
                ours_text,
                peer_text,
                f"{ratio:.4f}" if math.isfinite(ratio) else _fmt_ratio(ratio),
                f"<= {BIT_LENGTH_TARGET:g}",
                _verdict(None if math.isnan(ratio) else ratio <= BIT_LENGTH_TARGET),
            )
        )
    return rows, ompl_all


def _per_iteration(recs: Sequence[dict[str, Any]]) -> float:
    """Median seconds per iteration over the successful runs (``nan`` when none)."""
    vals = [
        float(r["time_to_first_s"]) / float(r["iterations"])
        for r in recs
        if _ok(r) and r.get("time_to_first_s") is not None and r.get("iterations")
    ]
    return statistics.median(vals) if vals else math.nan


def _scale_rows(
    runner: Runner, st: Settings, have_ompl: bool
) -> tuple[list[Row], list[dict[str, Any]]]:
    small, large = st.scale_counts
    benches = {n: Bench(scale_scene(n), f"generated {n:,} boxes") for n in (small, large)}
    scene_text = f"100 m cube, {small:,} vs {large:,} boxes"
    peer_text, ompl_all = "OMPL not installed", []
    if have_ompl:
        theirs = {
            n: runner.seeds_of(b, "ompl", "RRTConnect", "first", st.first_budget)
            for n, b in benches.items()
        }
        ompl_all = theirs[small] + theirs[large]
        tp = {n: median_time(r) for n, r in theirs.items()}
        peer_text = (
            f"OMPL RRTConnect {_ms(tp[large])} vs {_ms(tp[small])} "
            f"(ratio {_fmt_ratio(_ratio(tp[large], tp[small]))})"
        )
    rows: list[Row] = []
    for planner in ("rrt-connect", "sat-rrt"):
        recs = {
            n: runner.seeds_of(b, "trajopt", planner, "first", st.first_budget)
            for n, b in benches.items()
        }
        t = {n: median_time(r) for n, r in recs.items()}
        it = {n: _per_iteration(r) for n, r in recs.items()}
        nodes = {n: median_of(r, "nodes") for n, r in recs.items()}
        ratio = _ratio(t[large], t[small])
        rows.append(
            (
                scene_text,
                f"scale: {planner} time to first solution, {large:,} / {small:,} obstacles",
                f"{_ms(t[large])} vs {_ms(t[small])} ({_succ_text(recs[large])} vs "
                f"{_succ_text(recs[small])}); per iteration {_us(it[large])} vs {_us(it[small])}; "
                f"nodes {_num(nodes[large])} vs {_num(nodes[small])}",
                peer_text,
                _fmt_ratio(ratio),
                f"<= {SCALE_RATIO_TARGET:g}",
                _verdict(None if math.isnan(ratio) else ratio <= SCALE_RATIO_TARGET),
            )
        )
    return rows, ompl_all


def _us(t: float) -> str:
    return "n/a" if math.isnan(t) else f"{t * 1e6:.1f} us"


def _num(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{x:.0f}"


def _exactness_row(ok: Sequence[dict[str, Any]]) -> Row:
    """How many OMPL solutions fail our exact check, and how deep."""
    bad = [r for r in ok if r.get("exact_valid") is False]
    text = f"{len(bad)}/{len(ok)}"
    if bad:
        by_simplify = sum(1 for r in bad if r.get("simplify") and r.get("exact_valid_raw"))
        depth = [
            -float(r["min_clearance_m"]) / float(r["step_m"])
            for r in bad
            if r.get("min_clearance_m") is not None and r.get("step_m")
        ]
        text += f"; {by_simplify} were valid before simplifyMax"
        if depth:
            text += f"; deepest entry into the margin {max(depth):.1%} of R + margin"
    return ("all", "OMPL solutions failing our exact swept-sphere check", "", text, "", "", "")


def memory_probe(nodes: int, planner: str = "rrt-star") -> dict[str, Any]:
    """Grow a ``nodes``-node tree of ``planner`` and measure its memory (this process).

    The scene is :func:`box_clutter` with the goal sealed (no solution), so
    the planner grows until ``max_nodes``.  Run it in a fresh process (as
    :func:`run` does) so that the resident-set figures belong to this tree
    alone: the peak RSS is reset (``/proc/self/clear_refs``) after a warm-up
    run, and ``rss_growth_bytes`` is the peak during the run minus the RSS
    before it.

    Returns
    -------
    dict
        ``planner``, ``nodes_requested``, ``nodes``, ``status``,
        ``tree_bytes`` (the planner's own figure, or None), ``rss_growth_bytes``
        (or None off Linux), ``time_s``.
    """
    import sampling

    scene = box_clutter(30, seed=1, sealed_goal=True)
    sampling.plan(scene, planner, seed=0, budget=5.0, stop="first", max_nodes=2000)
    rss0 = _proc_status_kb("VmRSS")
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        reset = True
    except OSError:
        reset = False
    t0 = time.perf_counter()
    res = sampling.plan(scene, planner, seed=0, budget=600.0, stop="first", max_nodes=nodes)
    elapsed = time.perf_counter() - t0
    hwm = _proc_status_kb("VmHWM")
    growth = None
    if reset and rss0 is not None and hwm is not None:
        growth = max(hwm - rss0, 0) * 1024
    return {
        "planner": planner,
        "nodes_requested": nodes,
        "nodes": res.nodes,
        "status": str(res.status),
        "tree_bytes": res.extra.get("tree_bytes"),
        "rss_growth_bytes": growth,
        "time_s": elapsed,
    }


def _proc_status_kb(field_name: str) -> int | None:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field_name + ":"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def _memory_row(log: RunLog, st: Settings, console: Any) -> Row:
    planner = "rrt-star"
    key = f"{SUITE}|code={code_fingerprint()}|memory|trajopt:{planner}|max_nodes={st.memory_nodes}"

    def probe() -> dict[str, Any]:
        if console is not None:
            console.log(f"memory: {planner} tree of {st.memory_nodes:,} nodes (subprocess)")
        cmd = [
            sys.executable,
            "-m",
            "trajopt.bench.vs_ompl",
            "--memory-probe",
            str(st.memory_nodes),
            planner,
        ]
        env = dict(os.environ)
        root = str(FsPath(__file__).resolve().parents[2])
        env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
        done = subprocess.run(
            cmd, capture_output=True, text=True, env=env, timeout=900, check=False
        )
        if done.returncode != 0:
            return {"status": "error", "message": done.stderr.strip().splitlines()[-1:]}
        return dict(json.loads(done.stdout.strip().splitlines()[-1]))

    rec = log.run(key, probe)
    if rec.get("status") == "error":
        return (
            "open scene, sealed goal",
            f"memory of a {st.memory_nodes:,}-node tree",
            f"probe failed: {rec.get('message')}",
            "",
            "",
            "< 100 MB",
            "n/a",
        )
    tree = rec.get("tree_bytes")
    rss = rec.get("rss_growth_bytes")
    worst = max(v for v in (tree, rss, 0) if v is not None)
    parts = []
    if tree is not None:
        parts.append(f"{tree / 2**20:.1f} MB tree arrays")
    if rss is not None:
        parts.append(f"{rss / 2**20:.1f} MB peak RSS growth")
    return (
        "20 m cube, sealed goal",
        f"memory of a {planner} tree of {rec.get('nodes', 0):,} nodes "
        f"({rec.get('time_s', 0):.1f} s to grow)",
        ", ".join(parts) or "n/a",
        "",
        "",
        "< 100 MB",
        _verdict(worst < MEMORY_TARGET if parts else None),
    )


def run(
    quick: bool = False,
    records: str | os.PathLike[str] | None = None,
    fresh: bool = False,
    settings: Settings | None = None,
) -> str:
    """Run the suite, print the table and return it as Markdown.

    Parameters
    ----------
    quick : bool
        3 seeds and shorter budgets (well under a minute once compiled).
    records : path, optional
        JSON-lines file of per-run records; default
        ``./trajopt-out/bench/vs-ompl[-quick].jsonl``.  Runs already in it are
        not repeated.
    fresh : bool
        Delete ``records`` first and measure everything again.
    settings : Settings, optional
        Override the sizes and budgets (``quick`` is then ignored).

    Returns
    -------
    str
        The Markdown report (title, command, date, environment, table, notes).
    """
    from rich.console import Console
    from rich.table import Table

    st = settings or (Settings.quick() if quick else Settings())
    con = Console(stderr=True, log_path=False)
    out_con = Console() if Console().is_terminal else Console(width=200)
    path = FsPath(records) if records is not None else default_path(SUITE, quick)
    log = RunLog(path, fresh=fresh)
    runner = Runner(log, st.seeds, con, st.ompl_callback)
    have_ompl = ompl_available()
    notes: list[str] = []
    if not have_ompl:
        msg = f"OMPL is not installed: only trajopt's side is measured. Install it with {INSTALL_HINT}"
        out_con.print(f"[yellow]{msg}[/yellow]")
        notes.append(msg)
    t_start = time.perf_counter()

    rows: list[Row] = []
    ompl_recs: list[dict[str, Any]] = []
    threat = Bench(*_builtin("paper000-env1"))
    cube = Bench(*_builtin("paper001-3d-simple"))
    corr = Bench(*_builtin("paper001-3d-corridor"))
    for bench in (threat, cube):
        r, o = _time_rows(runner, bench, st, have_ompl)
        rows += r
        ompl_recs += o
    if st.suite_scenes:
        for bench in suite_benches():
            r, o = _time_rows(runner, bench, st, have_ompl, full=False)
            rows += r
            ompl_recs += o
    r, o = _corridor_rows(runner, corr, st, have_ompl)
    rows += r
    ompl_recs += o
    gen_corr = [b for b in suite_benches() if b.label.startswith("gen: narrow corridor")]
    rows += _corridor_first_rows(runner, [*gen_corr, corr], st)
    length_benches = [threat, cube]
    if st.suite_scenes:  # (not the moving scene: OMPL would plan through frozen movers)
        length_benches += [b for b in suite_benches() if not b.scene_has_movers]
    r, o = _bit_rows(log, length_benches, st, have_ompl, con)
    rows += r
    ompl_recs += o
    for bench in (cube, corr):
        rows.append(_nodes_row(runner, bench, st.corridor_budget))
    r, o = _scale_rows(runner, st, have_ompl)
    rows += r
    ompl_recs += o
    rows.append(_memory_row(log, st, con))
    if ompl_recs:
        ok = [r for r in ompl_recs if _ok(r)]
        rows.append(_exactness_row(ok))
        steps = sorted({(r["scene"], r["step_m"]) for r in ok if r.get("step_m") is not None})
        notes.append(
            "OMPL motion-check step (m): "
            + ", ".join(f"{s}: {v:g}" for s, v in steps)
            + " (the inflation R + margin of each scene)."
        )
    elapsed = time.perf_counter() - t_start

    title = f"trajopt bench {SUITE}" + (" (quick)" if quick else "")
    table = Table(title=title)
    for col in COLUMNS:
        table.add_column(col)
    for row in rows:
        table.add_row(*row)
    out_con.print(table)

    ompl_version = _ompl_version() if have_ompl else "not installed"
    code = code_fingerprint()
    md = [
        f"## {title}",
        "",
        f"Command: `trajopt bench {SUITE}{' --quick' if quick else ''}`; "
        f"date {datetime.now(UTC):%Y-%m-%d %H:%M} UTC; "
        f"{st.seeds} seeds per figure; records `{path}` "
        f"({runner.ran} runs measured now, {runner.recalled} recalled); "
        f"{elapsed:.0f} s; code fingerprint {code}.",
        "",
        f"Environment: Python {platform.python_version()}, {platform.machine()}, "
        f"{os.cpu_count()} CPUs, OMPL {ompl_version} (validity callback: "
        f"{st.ompl_callback}).",
        "",
        *markdown_table(rows),
    ]
    if notes:
        md += [""] + [f"- {n}" for n in notes]
    text = "\n".join(md) + "\n"
    for n in notes:
        out_con.print(n)
    return text


def markdown_table(rows: list[Row]) -> list[str]:
    """The suite's table in Markdown: the header of :data:`COLUMNS`, then one line per row."""
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    return lines + ["| " + " | ".join(c.replace("|", "/") for c in row) + " |" for row in rows]


def _ompl_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ompl")
    except PackageNotFoundError:
        return "not installed"


def _main(argv: list[str]) -> int:
    if len(argv) >= 2 and argv[0] == "--memory-probe":
        planner = argv[2] if len(argv) > 2 else "rrt-star"
        print(json.dumps(memory_probe(int(argv[1]), planner)))
        return 0
    print("usage: python -m trajopt.bench.vs_ompl --memory-probe NODES [PLANNER]", file=sys.stderr)
    return 2


if __name__ == "__main__":  # pragma: no cover - subprocess entry
    raise SystemExit(_main(sys.argv[1:]))
