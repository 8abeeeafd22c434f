"""plan -> prune -> smooth -> retime -> certify, producing a ``spec/result.md`` dict.

This is one of the three places (with :mod:`trajopt.bench` and
:mod:`trajopt.cli`) allowed to join the sampling front end and the back end.
Stages that do not exist yet (smoothing, retiming) are simply absent from
``stages``; the smoother ``"none"`` keeps the pruned polyline as the final
geometry.
"""

from __future__ import annotations

import itertools
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.core.errors import BackendUnavailableError
from trajopt.core.status import Status

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.world.scene import Scene

#: Smoothers the pipeline knows; later issues add the optimised back ends.
SMOOTHERS = ("none",)


def _polyline_samples(waypoints: np.ndarray, spacing: float) -> np.ndarray:
    """Densify a polyline so consecutive samples are at most ``spacing`` apart."""
    out = [waypoints[:1]]
    for a, b in itertools.pairwise(waypoints):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        s = np.linspace(0.0, 1.0, k + 1)[1:, None]
        out.append(a + s * (b - a))
    return np.concatenate(out)


def run_pipeline(
    scene: Scene,
    planner: str = "sat-rrt",
    seed: int = 0,
    budget: float = 1.0,
    stop: str = "first",
    smoother: str = "none",
    params: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run every stage that exists on ``scene`` and return the result dict.

    Parameters
    ----------
    scene : Scene
    planner, seed, budget, stop, params :
        Passed to :func:`sampling.plan`.
    smoother : str
        One of :data:`SMOOTHERS`.

    Returns
    -------
    dict
        The result object of ``spec/result.md``.  The file's ``status`` is the
        worst stage's status; the certificate is computed by
        :func:`trajopt.certify` on the final geometry, and a result whose
        certificate fails is never reported ``ok``.

    Raises
    ------
    BackendUnavailableError, InvalidParameterError
        Unknown planner or smoother, bad parameters.
    """
    import sampling
    from trajopt.certificate import default_spacing
    from trajopt.core.curve import BSplineCurve
    from trajopt.results import check_result
    from trajopt.world.collision import CollisionChecker

    if smoother not in SMOOTHERS:
        raise BackendUnavailableError(
            f"smoother: unknown smoother {smoother!r} (available: {', '.join(SMOOTHERS)})"
        )
    result: dict[str, Any] = {
        "version": 1,
        "scene": scene.name,
        "planner": planner,
        "smoother": smoother,
        "seed": int(seed),
        "status": Status.OK.value,
        "stages": {},
        "raw_waypoints": [],
        "waypoints": [],
        "curve": None,
        "samples": [],
        "trajectory": None,
        "certificate": None,
    }
    plan = sampling.plan(
        scene, planner=planner, seed=seed, budget=budget, stop=stop, **(params or {})
    )
    result["stages"]["plan"] = {
        "status": plan.status.value,
        "time_s": round(plan.time_s, 6),
        "nodes": plan.nodes,
        "iterations": plan.iterations,
        "collision_checks": plan.collision_checks,
        "time_to_first_s": plan.time_to_first_s,
        "length": None if plan.path is None else round(plan.path.length(), 6),
    }
    if plan.path is None:
        result["status"] = plan.status.value
        return result
    raw = np.asarray(plan.path.waypoints)
    result["raw_waypoints"] = raw.tolist()
    t0 = time.perf_counter()
    checker = CollisionChecker.from_scene(scene)
    pruned = sampling.prune(raw, checker, speed=_timing_speed(scene))
    prune_s = time.perf_counter() - t0
    length = float(np.linalg.norm(np.diff(pruned, axis=0), axis=1).sum())
    result["stages"]["prune"] = {
        "time_s": round(prune_s, 6),
        "length": round(length, 6),
        "waypoints": len(pruned),
    }
    result["waypoints"] = pruned.tolist()
    # Without a smoother the final geometry is the polyline itself: a degree-1
    # B-spline through the pruned waypoints (retiming fills "trajectory" later).
    result["curve"] = BSplineCurve(pruned, degree=1).to_dict()
    result["samples"] = _polyline_samples(pruned, default_spacing(scene)).tolist()
    # The stored certificate is exactly what `trajopt check` recomputes from the file.
    cert = check_result(scene, result)
    result["certificate"] = cert.to_dict()
    statuses = [plan.status]
    if not cert.ok:
        # The path is collision-free by construction but may break limits a
        # polyline cannot meet (turn radius, pitch): report, never hide.
        statuses.append(Status.APPROXIMATE)
    result["status"] = Status.worst(*statuses).value
    return result


def _timing_speed(scene: Scene) -> float:
    moving = any(ob.moving for ob in scene.obstacles)
    if moving and scene.vehicle.cruise_speed is not None:
        return float(scene.vehicle.cruise_speed)
    return float("inf")
