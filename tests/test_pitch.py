"""Pitch limit of paper 001 §1.1: the pruner never steepens a path, sat-rrt grows no steep edge.

``tan(gamma) = |dz| / |dxy|`` between successive waypoints, ``|gamma| <= gamma_max``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from pathcheck import certify_path, plan_fixed
from test_prune import (
    _keep_clear,
    all_segments_free,
    assert_pruned_ok,
    checker_of,
    discs,
    scene_around,
)

from sampling.api import Problem
from sampling.pruning import prune
from trajopt.core.errors import InvalidParameterError
from trajopt.core.status import Status
from trajopt.scenes import load_builtin

#: Slack (degrees) of the pitch assertions: rounding of atan2 only, the tests are not knife-edge.
TOL_DEG = 1e-9
SEEDS = range(6)


def pitches(w: np.ndarray) -> np.ndarray:
    """Pitch (degrees) of every segment of a 3D polyline."""
    d = np.diff(np.asarray(w, float), axis=0)
    return np.degrees(np.arctan2(np.abs(d[:, 2]), np.hypot(d[:, 0], d[:, 1])))


# --------------------------------------------------------------------------- pruner invariants

coord = st.floats(1.0, 29.0, allow_nan=False)
polyline3 = st.lists(st.tuples(coord, coord, coord), min_size=2, max_size=10).map(
    lambda pts: np.array(pts, dtype=float)
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    w=polyline3,
    ds=discs(3, False),
    limit=st.sampled_from([10.0, 30.0, 45.0, 60.0, 89.0]),
    mode=st.sampled_from(["furthest", "paper"]),
)
def test_prune_never_makes_the_pitch_worse(w, ds, limit: float, mode: str) -> None:
    assume(np.all(np.linalg.norm(np.diff(w, axis=0), axis=1) > 1e-6))
    assume(len(np.unique(w, axis=0)) == len(w))  # kept waypoints map back to one index
    scene = scene_around(w, _keep_clear(w, ds, 3, 0.5), 30.0, None)
    checker = checker_of(scene)
    assume(all_segments_free(checker, w, np.inf))
    out = prune(w, checker, mode=mode, max_pitch_deg=limit)
    assert_pruned_ok(scene, checker, w, out, np.inf)
    # never above the limit unless the input already was, and then never steeper than it
    assert pitches(out).max() <= max(limit, pitches(w).max()) + TOL_DEG
    if pitches(w).max() <= limit:
        assert pitches(out).max() <= limit + TOL_DEG
    # each pruned segment is within the limit or no steeper than the steepest leg it replaces
    idx = [int(np.flatnonzero((w == p).all(axis=1))[0]) for p in out]
    legs = pitches(w)
    for a, b, g in zip(idx[:-1], idx[1:], pitches(out), strict=True):
        assert g <= limit + TOL_DEG or g <= legs[a:b].max() + TOL_DEG


def test_prune_pitch_keeps_the_climb_steps() -> None:
    """A staircase of 30-degree legs in free space: 45 degrees lets it be cut, 20 cannot."""
    scene = scene_around(np.array([[1.0, 1, 1], [29, 29, 29]]), [], 30.0, None)
    checker = checker_of(scene)
    h = 1.0 / np.tan(np.radians(30.0))
    w = np.array([[1.0, 1.0, 1.0], [1.0 + h, 1.0, 2.0], [1.0 + 2 * h, 1.0, 3.0], [20.0, 1.0, 3.0]])
    blind = prune(w, checker)
    np.testing.assert_array_equal(blind, w[[0, 3]])
    limited = prune(w, checker, max_pitch_deg=45.0)
    np.testing.assert_array_equal(limited, w[[0, 3]])  # 5.8 degrees overall
    # an input that already breaks the limit may be cut, but never steepened
    v = np.array([[1.0, 1.0, 1.0], [1.5, 1.0, 10.0], [2.0, 1.0, 20.0], [25.0, 1.0, 20.0]])
    out = prune(v, checker, max_pitch_deg=20.0)
    assert pitches(out).max() <= pitches(v).max() + TOL_DEG  # the input is above the limit
    # 0 -> 3 (38 deg) breaks the 20 deg limit but is far flatter than the 87 deg legs it replaces
    np.testing.assert_array_equal(out, v[[0, 3]])
    # a climbing U-turn: legs of 0 and 24 deg, the cut 0 -> 2 would climb at 83 deg
    steep = np.array([[1.0, 1.0, 1.0], [10.0, 1.0, 1.0], [1.0, 1.5, 5.0]])
    np.testing.assert_array_equal(prune(steep, checker, max_pitch_deg=45.0), steep)
    np.testing.assert_array_equal(prune(steep, checker), steep[[0, 2]])


def test_prune_pitch_argument_checks_and_2d() -> None:
    scene = scene_around(np.array([[1.0, 1], [29, 29]]), [], 30.0, None)
    checker = checker_of(scene)
    w = np.array([[1.0, 1.0], [1.0, 20.0], [20.0, 20.0]])
    np.testing.assert_array_equal(prune(w, checker, max_pitch_deg=10.0), w[[0, 2]])  # 2D: off
    for bad in (0.0, -5.0, 91.0, float("nan")):
        with pytest.raises(InvalidParameterError, match=r"prune\.max_pitch_deg"):
            prune(w, checker, max_pitch_deg=bad)


# --------------------------------------------------------------------------- planner + pruner


@pytest.fixture(scope="module")
def simple3d():
    scene = load_builtin("paper001-3d-simple")
    return scene, Problem.from_scene(scene)


@pytest.mark.parametrize("seed", SEEDS)
def test_sat_rrt_paths_keep_the_pitch_limit(simple3d, seed: int) -> None:
    scene, problem = simple3d
    limit = scene.vehicle.max_pitch_deg
    assert limit is not None and limit < 90.0
    res = plan_fixed(scene, "sat-rrt", seed=seed)
    assert res.status == Status.OK
    raw = res.path.waypoints
    assert pitches(raw).max() <= limit + TOL_DEG
    pruned = prune(raw, problem.checker, speed=problem.speed, max_pitch_deg=limit)
    assert pitches(pruned).max() <= limit + TOL_DEG
    assert len(pruned) <= len(raw)
    certify_path(scene, pruned)  # clearance at the arrival times (moving obstacles), bounds, band
    again = plan_fixed(scene, "sat-rrt", seed=seed)
    np.testing.assert_array_equal(again.path.waypoints, raw)
    np.testing.assert_array_equal(
        prune(raw, problem.checker, speed=problem.speed, max_pitch_deg=limit), pruned
    )


def test_sat_rrt_pitch_limit_off_is_the_blind_planner(simple3d) -> None:
    """``pitch_limit=False`` grows steep edges on this scene (the limit is what bounds them)."""
    scene, _ = simple3d
    worst = max(
        pitches(plan_fixed(scene, "sat-rrt", seed=s, pitch_limit=False).path.waypoints).max()
        for s in SEEDS
    )
    assert worst > scene.vehicle.max_pitch_deg + 5.0
