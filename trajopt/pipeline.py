"""plan -> prune -> smooth -> retime -> certify, producing a ``spec/result.md`` dict.

This is one of the three places (with :mod:`trajopt.bench` and
:mod:`trajopt.cli`) allowed to join the sampling front end and the back end.
Stages that do not exist yet (smoothing, retiming) are simply absent from
``stages``; the smoother ``"none"`` keeps the pruned polyline as the final
geometry.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.core.errors import BackendUnavailableError, TrajoptError
from trajopt.core.status import Status
from trajopt.core.verdict import certificate_status, limits_of

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.world.scene import Scene

#: Smoothers the pipeline knows; later issues add the optimised back ends.
SMOOTHERS = ("none",)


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
        certificate fails is never reported ``ok``.  The ``certify`` stage's
        status is :func:`certificate_status` of the certificate's
        ``violation_details``; the stage also lists the ``violated`` limits.

    Raises
    ------
    BackendUnavailableError, InvalidParameterError
        Unknown planner or smoother, bad parameters.
    """
    import sampling
    from trajopt.certificate import default_spacing
    from trajopt.core.curve import BSplineCurve
    from trajopt.core.path import densify_polyline, polyline_length
    from trajopt.results import check_result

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
    params = dict(params or {})
    spec = sampling.get_planner(planner)
    declared = {p.name for p in spec.params}
    prune_mode = str(params.get("prune_mode", "furthest"))
    if "prune" in declared and "prune" not in params:
        # Planners that prune themselves (improved RRT*) hand the raw path to
        # the pipeline, which prunes once, in the planner's mode.
        params["prune"] = False
    problem = sampling.Problem.from_scene(scene)
    plan = sampling.plan(
        scene, planner=planner, seed=seed, budget=budget, stop=stop, problem=problem, **params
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
    try:
        pruned = sampling.prune(
            raw,
            problem.checker,
            speed=problem.speed,
            mode=prune_mode,
            max_pitch_deg=scene.vehicle.max_pitch_deg,  # paper 001: never steepen the path
        )
    except TrajoptError as exc:
        # prune rejects a path that is not collision-free: a planner fault, so
        # the file is still written, with the status and the reason.
        result["stages"]["prune"] = {
            "status": Status.SOLVER_ERROR.value,
            "time_s": round(time.perf_counter() - t0, 6),
            "message": str(exc),
        }
        result["status"] = Status.worst(plan.status, Status.SOLVER_ERROR).value
        return result
    prune_s = time.perf_counter() - t0
    length = polyline_length(pruned)
    result["stages"]["prune"] = {
        "time_s": round(prune_s, 6),
        "length": round(length, 6),
        "waypoints": len(pruned),
    }
    result["waypoints"] = pruned.tolist()
    # Without a smoother the final geometry is the polyline itself: a degree-1
    # B-spline through the pruned waypoints (retiming fills "trajectory" later).
    # (a start equal to the goal leaves one point: no curve, the point is the samples)
    result["curve"] = BSplineCurve(pruned, degree=1).to_dict() if len(pruned) >= 2 else None
    result["samples"] = densify_polyline(pruned, default_spacing(scene)).tolist()
    # The stored certificate is exactly what `trajopt check` recomputes from the file.
    t0 = time.perf_counter()
    cert = check_result(scene, result)
    result["certificate"] = cert.to_dict()
    result["stages"]["certify"] = {
        "status": certificate_status(cert.violation_details).value,
        "time_s": round(time.perf_counter() - t0, 6),
        "violations": len(cert.violation_details),
        "violated": limits_of(cert.violation_details),
    }
    result["status"] = Status.worst(
        *(st["status"] for st in result["stages"].values() if "status" in st)
    ).value
    return result


__all__ = ["SMOOTHERS", "certificate_status", "run_pipeline"]
