"""Shared by the planner tests: independent path checks (not the planners' own checker), scenes,
and :func:`plan_fixed`, the machine-independent way the tests run a planner."""

from __future__ import annotations

from typing import Any

import numpy as np

from trajopt.world.reference import min_signed_distance
from trajopt.world.scene import Scene, scene_from_dict

#: Wall-time cap (s) of every planner run in the tests: a guard against a hang, never what ends a
#: run on a working machine.  Runs end on their iteration (or node) limit instead, so the same seed
#: gives the same outcome, path and statistics on any machine: no test measures success under a
#: wall-time budget or asserts a wall-clock bound (timings belong to ``trajopt bench``).
HANG_CAP_S = 120.0
#: Iteration limit of the planner statistics (success rates, determinism, certificates): 3x the
#: most any seed of the suite needs (measured with an unlimited budget: 6,419 iterations for
#: sat-rrt on paper001-3d-corridor, seed 14; every other case needs at most 3,623).
MAX_ITERATIONS = 20_000


def plan_fixed(scene: Scene, planner: str, seed: int = 0, **params: Any) -> Any:
    """``sampling.plan`` ended by ``max_iterations`` (default :data:`MAX_ITERATIONS`), not by time.

    ``stop`` and every planner parameter pass through; ``budget`` is the hang cap
    :data:`HANG_CAP_S`.  With ``stop="budget"`` the run improves until ``max_iterations``.
    """
    from sampling.api import plan

    params.setdefault("max_iterations", MAX_ITERATIONS)
    return plan(scene, planner, seed=seed, budget=HANG_CAP_S, **params)


def path_times(w: np.ndarray, speed: float | None) -> np.ndarray:
    """Arrival times at the waypoints: cumulative length / speed (0 when static)."""
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(w, axis=0), axis=1))])
    return np.zeros_like(cum) if speed is None or not np.isfinite(speed) else cum / speed


def densify(w: np.ndarray, times: np.ndarray, ds: float) -> tuple[np.ndarray, np.ndarray]:
    pts, ts = [w[:1]], [times[:1]]
    for a, b, ta, tb in zip(w[:-1], w[1:], times[:-1], times[1:], strict=True):
        k = max(2, int(np.ceil(np.linalg.norm(b - a) / ds)) + 1)
        s = np.linspace(0.0, 1.0, k)[1:]
        pts.append(a + s[:, None] * (b - a))
        ts.append(ta + s * (tb - ta))
    return np.concatenate(pts), np.concatenate(ts)


def certify_path(scene: Scene, w: np.ndarray) -> None:
    """Independent check: clearance >= inflation at the arrival times, bounds, band, endpoints."""
    w = np.asarray(w, float)
    assert w.ndim == 2 and w.shape[1] == scene.dim and len(w) >= 2
    np.testing.assert_allclose(w[0], scene.start, atol=1e-12)
    np.testing.assert_allclose(w[-1], scene.goal, atol=1e-12)
    assert np.all(np.linalg.norm(np.diff(w, axis=0), axis=1) > 0.0), "repeated waypoint"
    moving = any(ob.moving for ob in scene.obstacles)
    speed = scene.vehicle.cruise_speed if moving else None
    diag = float(np.linalg.norm(scene.bounds_max - scene.bounds_min))
    pts, ts = densify(w, path_times(w, speed), diag / 4000.0)
    if scene.obstacles:
        vals, _ = min_signed_distance(scene.obstacles, pts, ts)
        assert vals.min() >= scene.inflation - 1e-9, f"clearance {vals.min()} < {scene.inflation}"
    assert np.all(pts >= scene.bounds_min - 1e-12) and np.all(pts <= scene.bounds_max + 1e-12)
    if scene.altitude is not None:
        assert np.all(pts[:, 2] > scene.altitude[0]) and np.all(pts[:, 2] < scene.altitude[1])
    # the project's own certificate as well (pitch/turn limits do not apply to a raw polyline)
    from trajopt.certificate import certify

    cert = certify(w, scene)
    from trajopt.core.verdict import SAFETY  # clearance, bounds, altitude, start, goal, timing

    bad = [v.message for v in cert.violation_details if v.limit in SAFETY]
    assert not bad, bad


def scene_enclosed() -> Scene:
    """The goal sits in a closed square room: no path exists."""
    walls = [
        {"rectangle": {"center": [150, 130], "size": [44, 4]}},
        {"rectangle": {"center": [150, 170], "size": [44, 4]}},
        {"rectangle": {"center": [130, 150], "size": [4, 44]}},
        {"rectangle": {"center": [170, 150], "size": [4, 44]}},
    ]
    return scene_from_dict(
        {
            "version": 1,
            "name": "planner-test-enclosed",
            "bounds": {"min": [0, 0], "max": [200, 200]},
            "start": [10, 10],
            "goal": [150, 150],
            "vehicle": {"radius": 1.0},
            "obstacles": walls,
        }
    )


def scene_moving() -> Scene:
    """A disc sweeps across the straight line start -> goal while the vehicle flies it.

    At 10 m/s the vehicle reaches x = 50 at t = 4.5 s; the disc (r = 12) moves
    down through (50, 50) at t = 4.5 s.
    """
    return scene_from_dict(
        {
            "version": 1,
            "name": "planner-test-moving",
            "bounds": {"min": [0, 0], "max": [100, 100]},
            "start": [5, 50],
            "goal": [95, 50],
            "vehicle": {"radius": 0.5, "cruise_speed": 10.0},
            "obstacles": [
                {"circle": {"center": [50, 77], "radius": 12, "velocity": [0, -6]}},
                {"circle": {"center": [75, 15], "radius": 6}},
            ],
        }
    )


def clock_jumps(monkeypatch: Any, step: float = 1.0) -> None:
    """Make every ``time.perf_counter()`` read ``step`` seconds later than the last one.

    A wall-time budget then runs out at the planners' first clock check on any
    machine, however fast or loaded: a test of the budget gives one verdict everywhere.
    """
    import itertools
    import time as time_mod

    ticks = itertools.count()
    origin = time_mod.perf_counter()
    monkeypatch.setattr(time_mod, "perf_counter", lambda: origin + step * next(ticks))
