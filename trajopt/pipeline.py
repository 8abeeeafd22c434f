"""plan -> prune -> smooth -> retime -> (movers) -> certify.

This is one of the three places (with :mod:`trajopt.bench` and
:mod:`trajopt.cli`) allowed to join the sampling front end and the back end.

Every stage returns a typed, frozen result (:class:`PlanStage`,
:class:`PruneStage`, :class:`SmoothStage`, :class:`RetimeStage`,
:class:`~trajopt.spacetime.MoverResolution`, :class:`CertifyStage`), joined
in a :class:`PipelineResult`; the ``spec/result.md`` dictionary exists only
at the file edge (:meth:`PipelineResult.to_dict`, written by
:func:`trajopt.results.write_result`).

Stages
------
plan
    :func:`sampling.plan` (planner, seed, budget, stop, planner parameters).
prune
    :func:`sampling.prune`, once, in the planner's mode, timed at
    ``cruise_speed`` against moving obstacles.
smooth
    :func:`trajopt.smooth` with the chosen smoother (default ``osqp``).
    ``none`` keeps the pruned polyline (a degree-1 B-spline, no retiming).
    **Fallback** (``fallback=True``, the default): when the chosen *optimiser*
    (``osqp`` or ``casadi``) returns no certified curve, the other optimiser
    is tried, then the heuristics (``bezier``, then ``bspline``); the first
    curve whose certificate holds is kept, and the stage (and the run) is
    ``approximate``, with ``fallback_from`` (the chosen smoother) and
    ``reason`` (its status and message).  A chosen *heuristic* is not
    replaced: its curve is kept when it is collision-free with the margin
    (``approximate``: its stage says which flyability limits it breaks).
    Without fallback the chosen smoother's curve is kept on the same terms
    (``trajopt compare``).  When no curve qualifies the polyline is kept,
    the stage keeps the chosen smoother's status, and there is no retiming.
retime
    :func:`trajopt.retime` of the curve, rest to rest; its trajectory
    (sampled, :class:`~trajopt.core.trajectory.SampledTrajectory`) is the one
    written and certified.
movers
    Only in scenes with moving obstacles:
    :func:`trajopt.spacetime.resolve_movers` certifies the trajectory in
    space-time and, on a conflict, waits at the start and/or slows down
    uniformly (speed and acceleration limits can only get further from
    their bounds); an unresolved conflict is ``infeasible`` and the run is
    never ``ok``.
certify
    :func:`trajopt.results.check_result` on exactly what the file holds
    (the curve and the trajectory, joined), i.e. what ``trajopt check``
    recomputes from the file.

The run's ``status`` is the worst stage's; a result whose certificate fails
is never ``ok``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.core.errors import BackendUnavailableError, TrajoptError
from trajopt.core.status import Status
from trajopt.core.verdict import certificate_status, limits_of

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.certificate import Certificate
    from trajopt.core.curve import BSplineCurve, PiecewiseBezier
    from trajopt.core.trajectory import SampledTrajectory
    from trajopt.smoothing.result import SmoothResult
    from trajopt.spacetime import MoverOptions, MoverResolution
    from trajopt.world.scene import Scene

__all__ = [
    "DEFAULT_SMOOTHER",
    "HEURISTICS",
    "OPTIMISERS",
    "SMOOTHERS",
    "CertifyStage",
    "PipelineResult",
    "PlanStage",
    "Planned",
    "PruneStage",
    "RetimeStage",
    "SmoothStage",
    "available_smoothers",
    "certificate_status",
    "fallback_chain",
    "finish",
    "plan_and_prune",
    "run",
    "run_pipeline",
    "sample_curve",
]

#: The optimised smoothers (fall back to each other, then to the heuristics).
OPTIMISERS = ("osqp", "casadi")
#: The papers' heuristics (000 §2.3 Bezier blends, 001 §2.3 B-spline with gradient descent).
HEURISTICS = ("bezier", "bspline")
#: Every smoother name the pipeline accepts (``none``: the pruned polyline), in the registry's
#: order (that of ``trajopt compare``'s table).
SMOOTHERS = ("none", "bezier", "bspline", "casadi", "osqp")
#: ``trajopt plan``'s default.
DEFAULT_SMOOTHER = "osqp"


def available_smoothers() -> list[str]:
    """``none`` plus the registered smoothers whose backend is installed, in :data:`SMOOTHERS` order."""
    from trajopt.smoothing import available_smoothers as installed

    have = set(installed())
    return [s for s in SMOOTHERS if s == "none" or s in have]


def fallback_chain(smoother: str, available: list[str] | None = None) -> list[str]:
    """The smoothers tried, in order, for ``smoother`` (module docstring).

    ``osqp`` -> ``casadi`` -> ``bezier`` -> ``bspline`` (and ``casadi`` ->
    ``osqp`` -> ...); a heuristic or ``none`` alone.  Smoothers not in
    ``available`` (default: the installed ones) are left out, except the
    first.
    """
    avail = available_smoothers() if available is None else available
    if smoother not in OPTIMISERS:
        return [smoother]
    rest = [m for m in (*OPTIMISERS, *HEURISTICS) if m != smoother and m in avail]
    return [smoother, *rest]


# ---------------------------------------------------------------------------------------------
# Stage results
# ---------------------------------------------------------------------------------------------
def _r(x: float | None) -> float | None:
    return None if x is None else round(float(x), 6)


@dataclass(frozen=True)
class PlanStage:
    """The planner's outcome (``stages.plan``)."""

    status: Status
    time_s: float
    nodes: int
    iterations: int
    collision_checks: int
    time_to_first_s: float | None
    length: float | None

    def to_dict(self) -> dict[str, Any]:
        """``stages.plan``."""
        return {
            "status": self.status.value,
            "time_s": round(self.time_s, 6),
            "nodes": self.nodes,
            "iterations": self.iterations,
            "collision_checks": self.collision_checks,
            "time_to_first_s": self.time_to_first_s,
            "length": _r(self.length),
        }


@dataclass(frozen=True)
class PruneStage:
    """Greedy pruning (``stages.prune``); ``status`` is set only when it failed."""

    time_s: float
    length: float | None = None
    waypoints: int = 0
    status: Status | None = None
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        """``stages.prune``."""
        if self.status is not None:
            return {
                "status": self.status.value,
                "time_s": round(self.time_s, 6),
                "message": self.message,
            }
        return {
            "time_s": round(self.time_s, 6),
            "length": _r(self.length),
            "waypoints": self.waypoints,
        }


@dataclass(frozen=True)
class SmoothAttempt:
    """One smoother tried by the smooth stage."""

    method: str
    status: Status
    time_s: float
    backend_status: str = ""
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        """An entry of ``stages.smooth.attempts``."""
        out = {
            "method": self.method,
            "status": self.status.value,
            "time_s": round(self.time_s, 6),
            "backend_status": self.backend_status,
        }
        if self.message:
            out["message"] = self.message
        return out


@dataclass(frozen=True)
class SmoothStage:
    """The smoothing stage (``stages.smooth``).

    Attributes
    ----------
    status : Status
        ``ok`` when the chosen smoother's curve certifies; ``approximate`` for a
        fallback curve (certified) or a chosen heuristic's curve that breaks
        only flyability limits; otherwise the chosen smoother's status (the
        polyline is then kept).
    requested : str
        The chosen smoother.
    method : str
        Whose curve is kept (``"none"``: the polyline).
    result : SmoothResult or None
        The kept smoother's result (``None`` for the polyline).
    attempts : tuple of SmoothAttempt
        Every smoother tried, in order.
    fallback_from : str or None
        The chosen smoother when another one's curve (or the polyline) is kept.
    reason : str
        Why the chosen smoother's curve was not kept.
    time_s : float
        Wall time of every attempt together (s), certification included.
    """

    status: Status
    requested: str
    method: str
    result: SmoothResult | None
    attempts: tuple[SmoothAttempt, ...]
    fallback_from: str | None = None
    reason: str = ""
    time_s: float = 0.0

    @property
    def curve(self) -> BSplineCurve | PiecewiseBezier | None:
        """The kept curve (``None``: the polyline)."""
        return None if self.result is None else self.result.curve

    def to_dict(self) -> dict[str, Any]:
        """``stages.smooth``: the kept result's entry plus the fallback record."""
        out: dict[str, Any] = {}
        if self.result is not None:
            out.update(self.result.to_stage_dict())
        out["status"] = self.status.value
        out["method"] = self.method
        out["time_s"] = round(self.time_s, 6)
        out.setdefault("backend_status", self.attempts[0].backend_status if self.attempts else "")
        if self.fallback_from is not None:
            out["fallback_from"] = self.fallback_from
            out["reason"] = self.reason
        if len(self.attempts) > 1 or self.fallback_from is not None:
            out["attempts"] = [a.to_dict() for a in self.attempts]
        if self.result is None and self.attempts:
            out.setdefault("message", self.attempts[0].message)
        return out


@dataclass(frozen=True)
class RetimeStage:
    """The retiming stage (``stages.retime``).

    Attributes
    ----------
    status : Status
    time_s : float
    trajectory : SampledTrajectory or None
        The retimed trajectory as samples (what the file holds).
    duration_s : float or None
    backend_status, message : str
    info : dict
        The timing back end's own stage entry (``TimedResult.to_stage_dict()``).
    """

    status: Status
    time_s: float
    trajectory: SampledTrajectory | None
    duration_s: float | None = None
    backend_status: str = ""
    message: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """``stages.retime``."""
        out = dict(self.info)
        out.update(
            {
                "status": self.status.value,
                "time_s": round(self.time_s, 6),
                "duration_s": _r(self.duration_s),
                "backend_status": self.backend_status,
            }
        )
        if self.message:
            out["message"] = self.message
        return out


@dataclass(frozen=True)
class CertifyStage:
    """The final certificate of what the file holds (``stages.certify``)."""

    status: Status
    time_s: float
    certificate: Certificate

    def to_dict(self) -> dict[str, Any]:
        """``stages.certify``."""
        details = self.certificate.violation_details
        return {
            "status": self.status.value,
            "time_s": round(self.time_s, 6),
            "violations": len(details),
            "violated": limits_of(details),
        }


@dataclass(frozen=True)
class PipelineResult:
    """Everything one run produced; :meth:`to_dict` is the ``spec/result.md`` object."""

    scene: str
    planner: str
    smoother: str
    seed: int
    status: Status
    plan: PlanStage
    prune: PruneStage | None = None
    smooth: SmoothStage | None = None
    retime: RetimeStage | None = None
    movers: MoverResolution | None = None
    certify: CertifyStage | None = None
    raw_waypoints: np.ndarray | None = None
    waypoints: np.ndarray | None = None
    curve: BSplineCurve | PiecewiseBezier | None = None
    samples: np.ndarray | None = None
    trajectory: SampledTrajectory | None = None

    @property
    def certificate(self) -> Certificate | None:
        """The final certificate (``None`` when the run stopped before it)."""
        return None if self.certify is None else self.certify.certificate

    def stages(self) -> dict[str, dict[str, Any]]:
        """``stages``: the entries of the stages that ran, in pipeline order."""
        out: dict[str, dict[str, Any]] = {"plan": self.plan.to_dict()}
        for name in ("prune", "smooth", "retime", "movers"):
            st = getattr(self, name)
            if st is not None:
                out[name] = st.to_stage_dict() if name == "movers" else st.to_dict()
        if self.certify is not None:
            out["certify"] = self.certify.to_dict()
        return out

    def to_dict(self) -> dict[str, Any]:
        """The result object of ``spec/result.md`` (JSON-ready but for non-finite floats)."""

        def pts(a: np.ndarray | None) -> list[list[float]]:
            return [] if a is None else np.asarray(a, float).tolist()

        cert = self.certificate
        return {
            "version": 1,
            "scene": self.scene,
            "planner": self.planner,
            "smoother": self.smoother,
            "seed": int(self.seed),
            "status": self.status.value,
            "stages": self.stages(),
            "raw_waypoints": pts(self.raw_waypoints),
            "waypoints": pts(self.waypoints),
            "curve": None if self.curve is None else self.curve.to_dict(),
            "samples": pts(self.samples),
            "trajectory": None if self.trajectory is None else self.trajectory.to_dict(),
            "certificate": None if cert is None else cert.to_dict(),
        }


# ---------------------------------------------------------------------------------------------
# Geometry helpers
# ---------------------------------------------------------------------------------------------
def sample_curve(curve: Any, spacing: float) -> np.ndarray:
    """Dense samples of a curve: the chord between neighbours deviates from it by < ``spacing / 2``.

    Each polynomial piece (``curve.bezier_pieces()``, degree p, control
    points ``P_k``) is sampled uniformly in its parameter with
    ``n = ceil(p max_k |P_{k+1} - P_k| / spacing)`` intervals: by the hull of
    the hodograph the arc between two samples is at most ``spacing``, so a
    chord deviates from its arc by at most ``spacing / 2``.  With
    ``spacing = margin / 10`` (:func:`trajopt.certificate.default_spacing`)
    this meets ``spec/result.md``'s ``margin / 10``.

    Returns
    -------
    numpy.ndarray, shape (m, d)
        From ``curve(0)`` to ``curve(1)``, joints included once.
    """
    from trajopt.core.curve import bernstein

    out = []
    for i, (_, _, ctrl) in enumerate(curve.bezier_pieces()):
        ctrl = np.asarray(ctrl, float)
        p = ctrl.shape[0] - 1
        reach = p * float(np.linalg.norm(np.diff(ctrl, axis=0), axis=1).max(initial=0.0))
        n = max(1, math.ceil(reach / spacing))
        u = np.linspace(0.0, 1.0, n + 1)
        if i:
            u = u[1:]
        out.append(bernstein(p, u) @ ctrl)
    return np.concatenate(out)


def _polyline_samples(waypoints: np.ndarray, spacing: float) -> np.ndarray:
    from trajopt.core.path import densify_polyline

    return densify_polyline(waypoints, spacing)


# ---------------------------------------------------------------------------------------------
# Stages
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Planned:
    """What the front end hands to the back end (:func:`plan_and_prune` -> :func:`finish`).

    Attributes
    ----------
    plan, prune : PlanStage, PruneStage or None
    raw : numpy.ndarray (n, d) or None
        The planner's path (``None``: no path).
    pruned : numpy.ndarray (m, d) or None
        The pruned path (``None``: planning or pruning failed).
    failed : Status or None
        The run's status when it ends here; ``None`` when the back end runs.
    """

    plan: PlanStage
    prune: PruneStage | None
    raw: np.ndarray | None
    pruned: np.ndarray | None
    failed: Status | None


def plan_and_prune(
    scene: Scene,
    planner: str = "sat-rrt",
    seed: int = 0,
    budget: float = 1.0,
    stop: str = "first",
    params: dict[str, Any] | None = None,
) -> Planned:
    """The front end: plan, then prune once (module docstring)."""
    import sampling
    from trajopt import coldstart
    from trajopt.core.path import polyline_length

    params = dict(params or {})
    spec = sampling.get_planner(planner)
    declared = {p.name for p in spec.params}
    prune_mode = str(params.get("prune_mode", "furthest"))
    if "prune" in declared and "prune" not in params:
        # Planners that prune themselves (improved RRT*) hand the raw path to
        # the pipeline, which prunes once, in the planner's mode.
        params["prune"] = False
    problem = sampling.Problem.from_scene(scene)
    # a first run (empty numba cache) compiles on two cores (trajopt.coldstart); warm: one probe.
    # Bad planner parameters fail first, before anything compiles.
    spec.resolve(params)
    cold = coldstart.begin(problem.checker, scene, planner, problem.speed)
    try:
        try:
            res = sampling.plan(
                scene,
                planner=planner,
                seed=seed,
                budget=budget,
                stop=stop,
                problem=problem,
                **params,
            )
        except BaseException:
            if cold is not None:
                cold.close()
            raise
        if cold is not None:
            cold.planned(pruning=res.path is not None)
        plan = PlanStage(
            status=Status(res.status),
            time_s=float(res.time_s),
            nodes=res.nodes,
            iterations=res.iterations,
            collision_checks=res.collision_checks,
            time_to_first_s=res.time_to_first_s,
            length=None if res.path is None else res.path.length(),
        )
        if res.path is None:
            return Planned(plan, None, None, None, plan.status)
        raw = np.asarray(res.path.waypoints, float)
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
            st = PruneStage(time.perf_counter() - t0, status=Status.SOLVER_ERROR, message=str(exc))
            return Planned(plan, st, raw, None, Status.worst(plan.status, Status.SOLVER_ERROR))
        pruned = np.asarray(pruned, float)
        st = PruneStage(time.perf_counter() - t0, polyline_length(pruned), len(pruned))
        return Planned(plan, st, raw, pruned, None)
    finally:
        coldstart.end()  # numba's own pipeline again (trajopt.world.fastcompile)


def _smooth_stage(
    pruned: np.ndarray,
    scene: Scene,
    smoother: str,
    options: dict[str, dict[str, Any]],
    fallback: bool,
) -> SmoothStage:
    from trajopt.smoothing import smooth

    t_begin = time.perf_counter()
    chain = fallback_chain(smoother) if fallback else [smoother]
    attempts: list[SmoothAttempt] = []
    results: list[SmoothResult] = []
    for method in chain:
        t0 = time.perf_counter()
        try:
            res = smooth(pruned, scene, method, **options.get(method, {}))
        except TrajoptError as exc:
            # the chosen smoother and its options were checked before planning: what is left
            # (a fallback not installed, a path the backend refuses) is this attempt's failure
            attempts.append(
                SmoothAttempt(method, Status.SOLVER_ERROR, time.perf_counter() - t0, "", str(exc))
            )
            continue
        results.append(res)
        attempts.append(
            SmoothAttempt(
                method,
                res.status,
                time.perf_counter() - t0,
                res.backend_status,
                res.message,
            )
        )
        if res.ok:
            break
    elapsed = time.perf_counter() - t_begin
    first = results[0] if results and results[0].method == smoother else None
    chosen = attempts[0]
    reason = f"{smoother}: {chosen.status.value}" + (
        f": {chosen.message}" if chosen.message else ""
    )
    if first is not None and first.ok:
        return SmoothStage(Status.OK, smoother, smoother, first, tuple(attempts), time_s=elapsed)
    accepted = next((r for r in results if r.ok), None)
    if accepted is not None:
        return SmoothStage(
            Status.APPROXIMATE,
            smoother,
            accepted.method,
            accepted,
            tuple(attempts),
            fallback_from=smoother,
            reason=reason,
            time_s=elapsed,
        )
    if (
        (smoother in HEURISTICS or not fallback)
        and first is not None
        and first.curve is not None
        and first.status is Status.APPROXIMATE
    ):
        # a heuristic's usual outcome, or the chosen smoother's own without fallback: a
        # collision-free curve breaking only flyability limits, kept and reported so
        return SmoothStage(
            Status.APPROXIMATE, smoother, smoother, first, tuple(attempts), time_s=elapsed
        )
    # nothing certified: the pruned polyline (collision-free) is kept, with the chosen status
    status = chosen.status if chosen.status is not Status.OK else Status.SOLVER_ERROR
    tried = ", ".join(f"{a.method} {a.status.value}" for a in attempts)
    return SmoothStage(
        status,
        smoother,
        "none",
        None,
        tuple(attempts),
        fallback_from=smoother,
        reason=f"{reason} (no certified curve: {tried}; the pruned polyline is kept)",
        time_s=elapsed,
    )


def _retime_stage(curve: Any, vehicle: Any, options: dict[str, Any]) -> RetimeStage | None:
    """Retime ``curve`` rest to rest; ``None`` when no timing back end is installed."""
    from trajopt.core.trajectory import SampledTrajectory

    try:
        from trajopt.timing import retime
    except ImportError:
        return None
    t0 = time.perf_counter()
    try:
        timed = retime(curve, vehicle, v_start=0.0, v_end=0.0, **options)
    except TrajoptError as exc:  # a curve the retimer refuses: this run's failure, not bad input
        return RetimeStage(Status.SOLVER_ERROR, time.perf_counter() - t0, None, message=str(exc))
    elapsed = time.perf_counter() - t0
    info = dict(timed.to_stage_dict())
    # the timing back end's own samples for the result file (certified by it); else sample
    traj = getattr(timed, "sampled", None)
    if traj is None and timed.trajectory is not None:
        traj = timed.trajectory
        if not isinstance(traj, SampledTrajectory):
            traj = traj.sample(_sample_dt(traj))
    status = Status(timed.status)
    if traj is None and status is Status.OK:
        status = Status.SOLVER_ERROR
    return RetimeStage(
        status=status,
        time_s=float(getattr(timed, "time_s", elapsed)),
        trajectory=traj,
        duration_s=None if traj is None else traj.duration,
        backend_status=str(timed.backend_status),
        message=str(timed.message or ""),
        info={k: v for k, v in info.items() if k not in ("status", "time_s")},
    )


def _bounded_timings(
    curve: Any, scene: Scene, options: dict[str, Any] | None
) -> list[tuple[str, SampledTrajectory]]:
    """The retiming with the speed bounded to ``cruise_speed`` (the planner's timing), if slower.

    Asked for by the movers stage only when the time-optimal trajectory
    conflicts with a mover; empty when there is no cruise speed below the
    speed limit or the retiming fails.
    """
    v = scene.vehicle
    if v.cruise_speed is None or (v.max_speed is not None and v.cruise_speed >= v.max_speed):
        return []
    bounded = dataclasses.replace(v, max_speed=v.cruise_speed)
    st = _retime_stage(curve, bounded, dict(options or {}))
    if st is None or st.trajectory is None or st.status is not Status.OK:
        return []
    return [(f"speed <= cruise_speed {v.cruise_speed:g} m/s", st.trajectory)]


def _sample_dt(traj: Any) -> float:
    """Sampling step for a trajectory object that is not already samples (1,000 per trajectory)."""
    return max(float(traj.duration) / 1000.0, 1e-6)


def _certify_stage(
    scene: Scene, held: dict[str, Any], trajectory_certificate: Certificate | None = None
) -> CertifyStage:
    from trajopt.results import check_result

    t0 = time.perf_counter()
    cert = check_result(scene, held, trajectory_certificate=trajectory_certificate)
    return CertifyStage(certificate_status(cert.violation_details), time.perf_counter() - t0, cert)


def finish(
    scene: Scene,
    planned: Planned,
    *,
    planner: str,
    seed: int,
    smoother: str = DEFAULT_SMOOTHER,
    smoother_options: dict[str, dict[str, Any]] | None = None,
    fallback: bool = True,
    retime_options: dict[str, Any] | None = None,
    mover_options: MoverOptions | None = None,
) -> PipelineResult:
    """The back end on a planned, pruned path: smooth, retime, movers, certify."""
    from trajopt.certificate import default_spacing
    from trajopt.core.curve import BSplineCurve

    base = PipelineResult(
        scene=scene.name,
        planner=planner,
        smoother=smoother,
        seed=int(seed),
        status=planned.failed or Status.SOLVER_ERROR,
        plan=planned.plan,
        prune=planned.prune,
        raw_waypoints=planned.raw,
    )
    if planned.failed is not None or planned.pruned is None:
        return base
    pruned = planned.pruned
    spacing = default_spacing(scene)
    smooth_st = retime_st = movers_st = None
    curve: Any = None
    traj = None
    if smoother != "none" and len(pruned) >= 2:
        smooth_st = _smooth_stage(pruned, scene, smoother, dict(smoother_options or {}), fallback)
        curve = smooth_st.curve
    if curve is not None:
        samples = sample_curve(curve, spacing)
        retime_st = _retime_stage(curve, scene.vehicle, dict(retime_options or {}))
        traj = None if retime_st is None else retime_st.trajectory
        if traj is not None and any(ob.moving for ob in scene.obstacles):
            from trajopt.spacetime import resolve_movers

            movers_st = resolve_movers(
                traj,
                scene,
                mover_options,
                alternatives=lambda: _bounded_timings(curve, scene, retime_options),
            )
            traj = movers_st.trajectory
    else:
        # the pruned polyline as a degree-1 B-spline (a start equal to the goal
        # leaves one point: no curve, the point is the samples)
        curve = BSplineCurve(pruned, degree=1) if len(pruned) >= 2 else None
        samples = _polyline_samples(pruned, spacing)
    held = {
        "curve": None if curve is None else curve.to_dict(),
        "trajectory": None if traj is None else traj.to_dict(),
        "samples": samples.tolist(),
        "waypoints": pruned.tolist(),
    }
    # the movers stage certified exactly this trajectory (default arguments): not computed twice
    known = None if movers_st is None else movers_st.certificate
    cert_st = _certify_stage(scene, held, known)
    stages = [planned.plan.status, cert_st.status]
    stages += [st.status for st in (smooth_st, retime_st, movers_st) if st is not None]
    return dataclasses.replace(
        base,
        status=Status.worst(*stages),
        smooth=smooth_st,
        retime=retime_st,
        movers=movers_st,
        certify=cert_st,
        waypoints=pruned,
        curve=curve,
        samples=samples,
        trajectory=traj,
    )


def check_smoother(smoother: str, options: dict[str, Any] | None = None) -> None:
    """Fail fast (before planning) on an unknown or missing smoother or bad options.

    Raises
    ------
    BackendUnavailableError, InvalidParameterError
    """
    if smoother not in SMOOTHERS:
        raise BackendUnavailableError(
            f"smoother: unknown smoother {smoother!r} (available: "
            f"{', '.join(available_smoothers())})"
        )
    if smoother == "none":
        if options:
            raise BackendUnavailableError(
                f"smoother: 'none' takes no options, got {', '.join(sorted(options))}"
            )
        return
    from trajopt.smoothing import get_smoother

    get_smoother(smoother).make_options(dict(options or {}))


def run(
    scene: Scene,
    planner: str = "sat-rrt",
    seed: int = 0,
    budget: float = 1.0,
    stop: str = "first",
    smoother: str = DEFAULT_SMOOTHER,
    params: dict[str, Any] | None = None,
    *,
    smoother_options: dict[str, Any] | None = None,
    fallback: bool = True,
    retime_options: dict[str, Any] | None = None,
    mover_options: MoverOptions | None = None,
) -> PipelineResult:
    """Run every stage on ``scene`` (module docstring).

    Parameters
    ----------
    scene : Scene
    planner, seed, budget, stop, params :
        Passed to :func:`sampling.plan`.
    smoother : str
        One of :data:`SMOOTHERS` (installed); default ``osqp``.
    smoother_options : dict, optional
        Options of the *chosen* smoother (its ``*Options`` fields); fallbacks
        run with their defaults.
    fallback : bool
        Fall back as the module docstring says (default); ``False`` keeps the
        chosen smoother's outcome (``trajopt compare``).
    retime_options : dict, optional
        Passed to :func:`trajopt.retime`.
    mover_options : MoverOptions, optional
        For :func:`trajopt.spacetime.resolve_movers`.

    Returns
    -------
    PipelineResult

    Raises
    ------
    BackendUnavailableError, InvalidParameterError
        Unknown planner or smoother, bad parameters (before planning).
    """
    check_smoother(smoother, smoother_options)
    planned = plan_and_prune(scene, planner, seed, budget, stop, params)
    return finish(
        scene,
        planned,
        planner=planner,
        seed=seed,
        smoother=smoother,
        smoother_options={smoother: dict(smoother_options or {})},
        fallback=fallback,
        retime_options=retime_options,
        mover_options=mover_options,
    )


def run_pipeline(
    scene: Scene,
    planner: str = "sat-rrt",
    seed: int = 0,
    budget: float = 1.0,
    stop: str = "first",
    smoother: str = DEFAULT_SMOOTHER,
    params: dict[str, Any] | None = None,
    **kwargs: Any,
) -> dict[str, Any]:
    """:func:`run`, as the ``spec/result.md`` dictionary (:meth:`PipelineResult.to_dict`)."""
    return run(scene, planner, seed, budget, stop, smoother, params, **kwargs).to_dict()
