"""Fly the followers around the leader: :func:`fly_formation`.

At every control step ``t_k = t_0 + k dt`` each follower (in index order)

1. computes its ideal point ``T = max(dt, lookahead)`` ahead, ``Tar_i(t_k +
   T)`` (:func:`~trajopt.formation.forces.ideal_points`; moved into the
   workspace box shrunk by the stopping distance), and the APF forces of
   paper 000 at its position: ``F = F_k + F_c + F_p``
   (:mod:`trajopt.formation.forces`; threats from
   :meth:`CollisionChecker.obstacles_near`, moving ones at ``t_k``, the
   band tested on the predicted distance when ``predictive``);
2. turns ``F`` into a velocity command (:func:`apf_velocity`): direction
   ``F / |F|``, speed ``|Tar_i(t_k + T) - x| / T`` (what reaches the ideal
   point in ``T``), at most ``(1 - reserve)`` of the speed polytope.  The
   paper's forces are gains times unit vectors and it gives no dynamics;
   this is the classic fixed-step APF ("move along the force").  With ``m =
   1e10`` the repulsion decides the direction wherever it acts;
3. solves its step QP (:class:`~trajopt.formation.step.FollowerStep`): the
   acceleration closest to the speed-and-heading command
   :func:`apf_acceleration` within its limits, separations and clearances,
   a heavy slack keeping it feasible;
4. integrates exactly (constant acceleration over the step).

The "before APF" baseline flies the ideal points themselves (the paper's
comparison): positions ``Tar_i(t_k)``, velocities and accelerations by
second-order finite differences.

Metrics (:class:`FormationResult.metrics`): minimum signed distance to the
threat surfaces before and after (m; over every follower and step, exact
distances from :class:`~trajopt.world.collision.CollisionChecker`), its
standard deviation over the flight (of the per-step minimum over the
followers), formation RMS error ``sqrt(mean |x_i - Tar_i|^2)``, minimum
separation between any two vehicles at the steps, steps that needed slack,
repaired and fallback steps, and QP solve times.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.core.errors import InvalidParameterError
from trajopt.core.status import Status
from trajopt.core.trajectory import SampledTrajectory
from trajopt.formation.forces import ApfParams, ideal_points
from trajopt.formation.step import FollowerStep

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.certificate import Certificate
    from trajopt.formation.check import SeparationReport
    from trajopt.world.scene import Scene

__all__ = [
    "FollowerTrack",
    "FormationOptions",
    "FormationResult",
    "apf_acceleration",
    "apf_velocity",
    "auto_dt",
    "auto_lookahead",
    "fly_formation",
]


@dataclass(frozen=True)
class FormationOptions:
    """Everything of the follower model the paper leaves open (all parameters).

    Attributes
    ----------
    attract_threshold, dead_zone : float
        See :class:`~trajopt.formation.forces.ApfParams` (m).
    influence : float or None
        Width ``Delta R`` of the repulsion band (m); default ``1.5 (R +
        margin)`` of the scene (1 % of the bounds diagonal when that is 0),
        and ``R + margin`` when the formation reshapes (see ``reshape``).
    predictive : bool
        Choose the repulsion's branch on the distance the follower reaches
        before it can stop approaching (see
        :func:`~trajopt.formation.forces.repulsion`; the deceleration used
        is half of ``min(max_accel, v^2 / min_turn_radius)``); default on.
    lookahead : float or None
        How far ahead (s) the ideal point of ``F_k`` is taken: the paper's
        ``x_k(t+1)`` is its simulation's next step, whose length it does not
        state; we use ``t + max(dt, lookahead)``, which makes the command a
        pure pursuit of the ideal point (error time constant ``lookahead``)
        that a vehicle with a turn radius can follow.  Default
        (:func:`auto_lookahead`): ``min(5 s, 1.25 R_min / v_cruise)``, 5 s in
        the paper-000 scenes.  ``lookahead = 0`` is the literal one-step
        reading.
    reshape : bool or None
        Let the formation change shape where an ideal point is not free: the
        APF pulls towards the ideal point projected along the segment to the
        follower's trail point (the leader's position ``ell_i`` earlier), see
        :mod:`trajopt.formation.reshape`.  Default (``None``): on when the
        formation is wider than the default repulsion band, ``max |Delta_i| >
        1.5 (R + margin)`` -- then an obstacle can lie between a follower and the
        leader, where the repulsion cannot push the follower around it (the
        paper-001 cubes, ``demo``); off otherwise (paper 000: ``|Delta| = 260
        m < Delta R = 315 m``, the paper's model unchanged).
    turn_brake : bool
        Size the brake row of each step from the deceleration the APF command
        asks for (plus ``TURN_BRAKE a_max``) instead of the full brake, which
        loosens the turn-radius rows; a step that then needs slack is solved
        again with the full brake.  Default on.
    reshape_buffer : float
        A goal point must keep ``(1 + reshape_buffer) (R + margin)`` from every
        obstacle (default 0.5).
    trail_spacing : float
        Followers in single file are ``trail_spacing * separation`` apart
        along the leader's track (>= 1; default 2).
    reshape_lead : float
        The goal moves between the ideal point and the trail within
        ``reshape_lead |Delta_i| / v`` seconds (default 4).
    reserve : float
        The APF command is saturated at ``(1 - reserve)`` of the polytopes'
        inradius (speed and acceleration), so that tracking at full speed or
        acceleration does not sit on dozens of nearly active facets (where
        ADMM needs hundreds of iterations); the QP may still use the full
        polytope when a constraint asks for it.  Default 0.05.
    min_speed : float or None
        Lowest speed a follower may slow to (m/s); default half the
        vehicle's cruise speed (0 without one); at each step at most half
        the leader's speed then (a leader starting or stopping at rest).
    tau : float
        Velocity time constant of the APF acceleration, s (``max(tau, dt)``).
    facets : int
        Facets of the speed/acceleration polytopes (>= 8).
    max_obstacles : int
        Nearest obstacles with clearance rows per step.
    slack_weight : float
        Linear penalty of the slack (the quadratic one is 1), per metre.
    slack_scale : float
        The QP's slack variable is ``s / slack_scale`` (same problem; keeps
        the multiplier of ``s >= 0`` near the others', which ADMM needs to
        converge in tens of iterations instead of thousands).
    slack_tol : float
        A step whose slack exceeds this (m) is flagged.
    clearance_buffer : float
        Relative extra clearance the QP asks for beyond ``R + margin``.
    separation_buffer : float
        Relative extra separation the QP asks for.
    certify : bool
        Certify every follower and the separation (default; the benchmark
        turns it off).
    solver_settings : dict
        Extra settings of the QP solver.
    backup_solver : str or None
        qpsolvers solver tried on a step whose first answer fails the
        residual check (default ``clarabel``, an interior-point method: robust
        where ADMM stalls on many nearly active facets); ``None``: none, the
        step is repaired directly.
    active_rows : int
        Rows of the reduced QP an osqp step solves first (the rows nearest to
        active at the APF command; its point is checked against every row and
        the full QP solved when it misses one); 0: always the full QP.
        Default 16 (of about 190).
    record_qp : bool
        Keep every step's QP (``FormationResult.qp_log``, per follower a
        list of ``(q, A, lo, hi)``) for replaying it with other solvers.
    """

    attract_threshold: float = 1.0
    dead_zone: float = 25.0
    influence: float | None = None
    predictive: bool = True
    lookahead: float | None = None
    reserve: float = 0.05
    min_speed: float | None = None
    tau: float = 0.0
    facets: int = 64
    max_obstacles: int = 4
    slack_weight: float = 1e4
    slack_scale: float = 1e-3
    slack_tol: float = 1e-4
    clearance_buffer: float = 1e-3
    separation_buffer: float = 1e-3
    reshape: bool | None = None
    turn_brake: bool = True
    reshape_buffer: float = 0.5
    trail_spacing: float = 2.0
    reshape_lead: float = 4.0
    certify: bool = True
    solver_settings: dict[str, Any] = field(default_factory=dict)
    backup_solver: str | None = "clarabel"
    record_qp: bool = False
    active_rows: int = 16

    def __post_init__(self) -> None:
        if self.lookahead is not None and not (
            math.isfinite(self.lookahead) and self.lookahead >= 0.0
        ):
            raise InvalidParameterError(
                f"formation.lookahead: must be >= 0, got {self.lookahead!r}"
            )
        for name in (
            "reshape_buffer",
            "reserve",
            "tau",
            "slack_tol",
            "clearance_buffer",
            "separation_buffer",
        ):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0.0):
                raise InvalidParameterError(f"formation.{name}: must be >= 0, got {v!r}")
        if not (math.isfinite(self.slack_weight) and self.slack_weight > 0):
            raise InvalidParameterError(
                f"formation.slack_weight: must be > 0, got {self.slack_weight!r}"
            )
        if not (math.isfinite(self.trail_spacing) and self.trail_spacing >= 1.0):
            raise InvalidParameterError(
                f"formation.trail_spacing: must be >= 1, got {self.trail_spacing!r}"
            )
        if int(self.facets) < 8:
            raise InvalidParameterError(f"formation.facets: must be >= 8, got {self.facets!r}")
        if int(self.active_rows) < 0:
            raise InvalidParameterError(
                f"formation.active_rows: must be >= 0, got {self.active_rows!r}"
            )
        if int(self.max_obstacles) < 0:
            raise InvalidParameterError(
                f"formation.max_obstacles: must be >= 0, got {self.max_obstacles!r}"
            )


@dataclass
class FollowerTrack:
    """One follower's flight.

    Attributes
    ----------
    offset : numpy.ndarray, shape (3,)
        ``Delta`` in the leader's body frame, m.
    trajectory : SampledTrajectory
        After APF (the QP rollout).
    baseline : SampledTrajectory
        Before APF: the ideal points ``Tar_i(t_k)``.
    status : numpy.ndarray of str, shape (K,)
        Per step: ``solved``, ``slack``, ``repaired`` or ``fallback``.
    slack : numpy.ndarray, shape (K,)
    solve_time_s : numpy.ndarray, shape (K,)
        Wall time of each QP update and solve, s.
    solve_cpu_s : numpy.ndarray, shape (K,)
        Its CPU time (``time.process_time``), s.
    iterations : numpy.ndarray of int, shape (K,)
    distance_before, distance_after : numpy.ndarray, shape (K + 1,)
        Signed distance to the nearest threat surface at each step, m.
    certificate : Certificate or None
    """

    offset: np.ndarray
    trajectory: SampledTrajectory
    baseline: SampledTrajectory
    status: np.ndarray
    slack: np.ndarray
    solve_time_s: np.ndarray
    iterations: np.ndarray
    distance_before: np.ndarray
    distance_after: np.ndarray
    certificate: Certificate | None = None
    solve_cpu_s: np.ndarray | None = None

    def to_dict(self) -> dict[str, Any]:
        """The ``followers[i]`` object of a formation result file."""
        counts = {
            s: int(np.sum(self.status == s)) for s in ("solved", "slack", "repaired", "fallback")
        }
        return {
            "offset": self.offset.tolist(),
            "trajectory": self.trajectory.to_dict(),
            "baseline": self.baseline.to_dict(),
            "steps": counts,
            "slack_steps": np.flatnonzero(self.status == "slack").tolist(),
            "max_slack": float(self.slack.max(initial=0.0)),
            "min_distance_before": float(self.distance_before.min()),
            "min_distance_after": float(self.distance_after.min()),
            "certificate": None if self.certificate is None else self.certificate.to_dict(),
        }


@dataclass
class FormationResult:
    """What :func:`fly_formation` returns.

    Attributes
    ----------
    status : Status
        ``ok`` when every step solved without slack and (if certified) every
        follower and the separation are certified; ``approximate`` when some
        step needed slack or a repair but every certificate holds;
        ``solver_error`` when a certificate fails.
    leader : trajectory
        The leader's trajectory as given.
    followers : list of FollowerTrack
    times : numpy.ndarray, shape (K + 1,)
        Control step times, s.
    dt : float
        The step actually used (``duration / ceil(duration / dt)``), s.
    solver : str
    metrics : dict
        See the module docstring.
    separation : SeparationReport or None
    time_s : float
        Wall time of the whole rollout (certificates excluded), s.
    """

    status: Status
    leader: Any
    followers: list[FollowerTrack]
    times: np.ndarray
    dt: float
    solver: str
    metrics: dict[str, Any]
    separation: SeparationReport | None
    time_s: float
    options: FormationOptions
    qp_log: list[list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]] | None = None

    def to_dict(self) -> dict[str, Any]:
        """Stage summary (``stages.formation``) plus the metrics."""
        return {
            "status": self.status.value,
            "time_s": round(self.time_s, 6),
            "solver": self.solver,
            "dt": self.dt,
            "steps": int(self.times.size - 1),
            "metrics": self.metrics,
            "separation": None if self.separation is None else self.separation.to_dict(),
        }


def apf_velocity(
    force: np.ndarray, x: np.ndarray, target_next: np.ndarray, dt: float, max_speed: float | None
) -> np.ndarray:
    """Velocity command from the summed APF force.

    ``v = s F / |F|`` with ``s = min(|Tar(t+T) - x| / T, max_speed)`` (``T``
    the lookahead, passed as ``dt``); when ``F = 0`` (the follower already at
    that ideal point) ``v = (Tar(t+T) - x) / T``.
    """
    e = target_next - x
    s = float(np.sqrt(e @ e)) / dt
    if max_speed is not None:
        s = min(s, max_speed)
    nf = float(np.sqrt(force @ force))
    if nf == 0.0 or not math.isfinite(nf):
        return e / dt
    d = force / nf
    return s * d


def apf_acceleration(v: np.ndarray, v_cmd: np.ndarray, tau: float) -> np.ndarray:
    """The acceleration that turns ``v`` into the command ``v_cmd`` in about ``tau`` seconds.

    Written in speed and heading, as a fixed-wing vehicle flies: with
    ``theta`` the angle from ``v`` to ``v_cmd`` and ``w`` the unit normal
    towards ``v_cmd`` in their plane,

    .. math:: a = \\frac{|v_{cmd}| - |v|}{\\tau} \\hat v + |v| \\frac{\\theta}{\\tau} w,

    equal to ``(v_cmd - v) / tau`` to first order in ``theta``, but a
    command behind the vehicle (a threat straight ahead, ``theta`` near pi)
    asks for a turn, not for braking through zero speed (straight behind:
    ``w`` the horizontal left normal).  At rest: ``(v_cmd - v) / tau``.
    """
    sp = float(np.sqrt(v @ v))
    sc = float(np.sqrt(v_cmd @ v_cmd))
    if sp <= 1e-9 or sc <= 1e-9:
        return (v_cmd - v) / tau
    vh = v / sp
    d = v_cmd / sc
    c = float(d @ vh)
    w = d - c * vh
    nw = float(np.sqrt(w @ w))
    theta = math.atan2(nw, c)
    if nw <= 1e-12:
        if c > 0:
            return (sc - sp) / tau * vh
        w = np.array([-vh[1], vh[0], 0.0])
        nw = float(np.sqrt(w @ w)) or 1.0
    return (sc - sp) / tau * vh + sp * theta / tau * (w / nw)


def _leader_span(traj: Any) -> tuple[float, float]:
    t = getattr(traj, "t", None)
    if t is not None:
        return float(t[0]), float(t[-1])
    return 0.0, float(traj.duration)


def _project_velocity(v: np.ndarray, step: FollowerStep) -> np.ndarray:
    """``v`` made to meet the hard rows at the start: pitch wedge, then the speed polytope."""
    v = np.array(v, float)
    if step.tan_pitch is not None:
        vxy = math.hypot(v[0], v[1])
        lim = step.tan_pitch * vxy * (1 - 1e-9)
        v[2] = float(np.clip(v[2], -lim, lim))
    if step.max_speed is not None:
        worst = float(np.max(step.N @ v))
        cap = step.rho * step.max_speed
        if worst > cap:
            v *= cap / worst * (1 - 1e-9)
    return v


def auto_dt(scene: Scene) -> float:
    """Default control step: ``min(0.5, (R + margin) / (2 v))`` s, ``v`` the cruise speed.

    ``v`` falls back to ``max_speed`` (then 0.5 s).  Over one step a
    follower then moves at most half the clearance it must keep, so the
    linearised clearance rows and the repulsion see a wall before they are
    at it.
    """
    veh = scene.vehicle
    v = veh.cruise_speed or veh.max_speed
    if not v or scene.inflation <= 0:
        return 0.5
    return float(min(0.5, scene.inflation / (2.0 * v)))


def auto_lookahead(scene: Scene) -> float:
    """Default lookahead of ``F_k``: ``min(5 s, 1.25 R_min / v)`` (5 s without a turn radius).

    A pure pursuit of a point ``T`` ahead turns with a radius of the order of
    ``v T``; ``1.25 R_min / v`` keeps it near the vehicle's own turn radius
    (5 s in the paper-000 scenes, 0.625 s in the paper-001 cubes, 1.67 s in
    ``demo``), so a follower does not cut the corners of a small scene.
    """
    veh = scene.vehicle
    v = veh.cruise_speed or veh.max_speed
    if veh.min_turn_radius is None or not v:
        return 5.0
    return float(min(5.0, 1.25 * veh.min_turn_radius / v))


def fly_formation(
    trajectory: Any,
    scene: Scene,
    dt: float | None = None,
    solver: str = "osqp",
    options: FormationOptions | None = None,
    **kwargs: Any,
) -> FormationResult:
    """Fly the scene's followers around ``trajectory`` (the leader).

    Parameters
    ----------
    trajectory : SampledTrajectory or any trajectory
        The leader: ``__call__(t, order)`` (m, m/s) and a time span.
    scene : Scene
        3D, with a ``formation`` block (offsets, separation, gains ``k0, c,
        m``); its vehicle limits, margin, bounds, altitude band and obstacles
        (moving ones at their place at each time) bind every follower.
    dt : float, optional
        Control step, s (> 0); the step used is ``duration / ceil(duration
        / dt)``.  Default (:func:`auto_dt`): ``min(0.5 s, (R + margin) / (2
        v_cruise))``, a step over which a follower moves at most half the
        required clearance (0.5 s in the paper-000 scenes, 0.075 s in the
        20 m paper-001 cubes).
    solver : str
        ``"osqp"`` (warm, default) or a qpsolvers solver name (see
        :func:`trajopt.formation.qp.available_solvers`).
    options : FormationOptions, optional
    **kwargs
        Fields of :class:`FormationOptions`, as a shortcut.

    Returns
    -------
    FormationResult

    Raises
    ------
    InvalidParameterError
        A 2D scene, a scene without a formation, a bad ``dt`` or option.
    BackendUnavailableError
        An unknown or missing solver.
    """
    from trajopt.world.collision import CollisionChecker

    if options is None:
        options = FormationOptions(**kwargs)
    elif kwargs:
        options = dataclasses.replace(options, **kwargs)
    if scene.dim != 3:
        raise InvalidParameterError(f"scene: the formation needs a 3D scene, got {scene.dim}D")
    if scene.formation is None:
        raise InvalidParameterError("scene.formation: the scene has no formation block")
    if dt is None:
        dt = auto_dt(scene)
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise InvalidParameterError(f"dt: must be > 0, got {dt!r}")
    form = scene.formation
    gains = form.gains
    band = 1.5 * scene.inflation or 0.01 * float(
        np.linalg.norm(np.asarray(scene.bounds_max) - np.asarray(scene.bounds_min))
    )
    # reshaping (see FormationOptions.reshape): on when the formation is wider than the band
    reshape = options.reshape
    if reshape is None:
        reshape = max((float(np.linalg.norm(f.offset)) for f in form.followers), default=0.0) > band
    influence = options.influence
    if influence is None:
        # the band is R + margin when the formation reshapes: the followers then fly the leader's
        # trail through passages barely wider than the clearance, where a band of 1.5 (R + margin)
        # covers the whole cross-section and the repulsion (m = 1e10) pushes them rim to rim
        influence = scene.inflation if (reshape and scene.inflation > 0) else band
    apf = ApfParams(
        k0=gains.k0,
        c=gains.c,
        m=gains.m,
        attract_threshold=options.attract_threshold,
        dead_zone=options.dead_zone,
        influence=influence,
    )
    t0, t1 = _leader_span(trajectory)
    K = max(1, math.ceil((t1 - t0) / dt - 1e-9))
    times = np.linspace(t0, t1, K + 1)
    h = float((t1 - t0) / K)
    L = np.asarray(trajectory(times, 0), float)
    V = np.asarray(trajectory(times, 1), float)
    # leader control points Q_2, Q_3, Q_4 of each step
    lead_cp = np.stack(
        [L[1:] - V[1:] * h / 3.0, L[1:], L[1:] + V[1:] * h / 3.0], axis=1
    )  # (K, 3, 3)
    veh = scene.vehicle
    offsets = [np.asarray(f.offset, float) for f in form.followers]
    nf = len(offsets)
    targets = [ideal_points(L, V, o) for o in offsets]
    desired = [float(np.linalg.norm(o)) for o in offsets]

    checker = CollisionChecker.from_scene(scene, radius=0.0)
    obs_vel = np.zeros((len(scene.obstacles), 3))
    for i, ob in enumerate(scene.obstacles):
        if ob.moving:
            obs_vel[i] = np.asarray(ob.velocity, float)
    v_obs = float(np.linalg.norm(obs_vel, axis=1).max(initial=0.0))
    r_need = scene.inflation * (1.0 + options.clearance_buffer) + 1e-6
    sep = 0.0 if form.separation is None else form.separation * (1.0 + options.separation_buffer)
    lo = np.array(scene.bounds_min, float)
    hi = np.array(scene.bounds_max, float)
    tiny = 1e-9 * float(np.abs(np.r_[lo, hi]).max(initial=1.0))
    lo += tiny
    hi -= tiny
    if scene.altitude is not None:
        band = scene.altitude[1] - scene.altitude[0]
        lo[2] = max(lo[2], scene.altitude[0] + 1e-6 * band)
        hi[2] = min(hi[2], scene.altitude[1] - 1e-6 * band)
    vmax = veh.max_speed or float(np.linalg.norm(V, axis=1).max() * 2.0 + 1.0)
    amax = veh.max_accel or 0.0
    reach = r_need + 2.0 * (vmax * 4.0 / 3.0 * h + amax * h * h) + v_obs * 4.0 / 3.0 * h
    r_query = max(apf.influence, reach)
    if options.predictive:  # threats the follower may need to start turning away from
        dec = veh.max_accel or math.inf
        if veh.min_turn_radius is not None:
            dec = min(dec, vmax * vmax / veh.min_turn_radius)
        if math.isfinite(dec):
            r_query = max(r_query, apf.influence + (vmax + v_obs) ** 2 / dec)
    steps = [
        FollowerStep(
            dt=h,
            n_others=nf,
            max_obstacles=options.max_obstacles,
            max_speed=veh.max_speed,
            max_accel=veh.max_accel,
            max_pitch_deg=veh.max_pitch_deg,
            min_turn_radius=veh.min_turn_radius,
            box_lo=lo,
            box_hi=hi,
            clearance=r_need,
            separation=sep,
            facets=int(options.facets),
            tau=options.tau,
            slack_weight=options.slack_weight,
            slack_tol=options.slack_tol,
            slack_scale=options.slack_scale,
            reserve=options.reserve,
            min_speed=(
                options.min_speed
                if options.min_speed is not None
                else 0.5 * (veh.cruise_speed or 0.0)
            ),
            solver=solver,
            solver_settings=options.solver_settings,
            backup=options.backup_solver,
            active_rows=int(options.active_rows),
        )
        for _ in range(nf)
    ]
    if options.record_qp:
        for stp in steps:
            stp.record = []
    # states
    P = np.zeros((nf, K + 1, 3))
    Vf = np.zeros((nf, K + 1, 3))
    Af = np.zeros((nf, K + 1, 3))
    tar_vel = [
        np.gradient(T, times, axis=0, edge_order=2) if K >= 2 else np.gradient(T, times, axis=0)
        for T in targets
    ]
    status = np.full((nf, K), "solved", dtype=object)
    slack = np.zeros((nf, K))
    solve_t = np.zeros((nf, K))
    solve_c = np.zeros((nf, K))
    iters = np.zeros((nf, K), dtype=np.int64)
    heading0 = V[0, :2] / max(float(np.hypot(V[0, 0], V[0, 1])), 1e-300)
    # the APF pulls towards the ideal points moved into the box shrunk by the stopping distance
    # (a follower whose ideal point lies outside the workspace, next to a leader flying along a
    # boundary, would otherwise be pulled into a wall it cannot stop or turn before)
    stop = vmax * vmax / (2.0 * amax) if amax > 0 else 0.0
    inset_apf = np.minimum(stop, 0.25 * (hi - lo))
    goals = targets
    alphas = [np.ones(K + 1) for _ in range(nf)]
    if reshape and nf:
        from trajopt.formation.reshape import reshaped_goals, trail_lags

        v_ref = float(np.median(np.sqrt(np.sum(V * V, axis=1)))) or vmax
        lags = trail_lags(offsets, form.separation or 0.0, v_ref, options.trail_spacing)
        need = r_need * (1.0 + options.reshape_buffer)
        goals, alphas = [], []
        for i in range(nf):
            rate = v_ref / max(options.reshape_lead * desired[i], 1e-9)
            g, al = reshaped_goals(
                trajectory, times, targets[i], float(lags[i]), checker, need, rate, lo, hi
            )
            goals.append(g)
            alphas.append(al)
    pull = [np.clip(T, lo + inset_apf, hi - inset_apf) for T in goals]
    inset = 1e-6 * (hi - lo)
    for i in range(nf):
        # the follower starts at its ideal point, moved into the workspace box and the altitude
        # band when the ideal point lies outside (a leader starting next to a boundary)
        P[i, 0] = np.clip(goals[i][0], lo + inset, hi - inset)
        # the leader's own velocity: the formation translating rigidly (the ideal points'
        # finite differences include the heading the leader picks as it starts from rest)
        Vf[i, 0] = _project_velocity(V[0], steps[i])
    lookahead = auto_lookahead(scene) if options.lookahead is None else options.lookahead
    ahead = max(1, round(lookahead / h))
    v_cap = (
        None if veh.max_speed is None else veh.max_speed * steps[0].rho * (1.0 - options.reserve)
    )
    from trajopt.world.kernels import obstacles_near_batch

    lead_speed = np.sqrt(np.sum(V * V, axis=1))
    data = checker.data
    cap = len(scene.obstacles)
    others_now = np.empty((nf, 3))
    others_cp = np.empty((nf, 3, 3))
    dec_accel = veh.max_accel or math.inf
    from trajopt.formation._rows import advance, apf_command, other_vehicles

    gains_arr = np.array(
        [apf.k0, apf.c, apf.m, apf.attract_threshold, apf.dead_zone, apf.influence]
    )
    tau_h = max(options.tau, h)
    start = time.perf_counter()
    cps = np.zeros((nf, 3, 3))
    for k in range(K):
        t = float(times[k])
        hk = V[k, :2]
        nh = float(np.hypot(hk[0], hk[1]))
        heading = hk / nh if nh > 1e-9 else heading0
        for i in range(nf):
            p, v = P[i, k], Vf[i, k]
            # forces
            # the checker's kernel directly (p is a C-contiguous float64 row: no conversion)
            idx, dist, grad = obstacles_near_batch(data, p, t, r_query, cap, False)
            ka = min(k + ahead, K)
            goal = pull[i][ka]
            # F = F_k + F_c + F_p, the velocity command and its acceleration, in one compiled
            # call (the same numbers as attraction, coupling, repulsion, apf_velocity and
            # apf_acceleration; tests/test_formation_rows.py)
            decel = -1.0
            vv = float(v @ v)
            ovel = obs_vel[idx]
            if options.predictive:
                dec = dec_accel
                if veh.min_turn_radius is not None:
                    dec = min(dec, vv / veh.min_turn_radius)
                if math.isfinite(dec):
                    decel = 0.5 * dec
            a_apf = apf_command(
                p,
                v,
                goal,
                L[k],
                desired[i],
                dist,
                grad,
                ovel,
                gains_arr,
                decel,
                (ka - k) * h,
                -1.0 if v_cap is None else v_cap,
                tau_h,
            )
            # other vehicles: leader, then followers (solved ones exactly, the rest predicted)
            other_vehicles(P, Vf, cps, L[k], lead_cp[k], i, k, h, others_now, others_cp)
            if idx.size > options.max_obstacles:
                order = np.argsort(dist)[: options.max_obstacles]
                od, og, ov = dist[order], grad[order], ovel[order]
            else:
                od, og, ov = dist, grad, ovel
            # never faster than needed to follow a leader that slows down (or starts at rest)
            steps[i].min_speed_now = min(steps[i].min_speed, 0.5 * lead_speed[k])
            if options.turn_brake:
                sv = math.sqrt(vv)
                steps[i].brake_hint = max(0.0, -float(a_apf @ v) / sv) if sv > 1e-9 else None
            A, lo_, hi_ = steps[i].build(
                t,
                p,
                v,
                others_now,
                others_cp,
                od,
                og,
                ov,
                heading,
            )
            res = steps[i].solve(a_apf, A, lo_, hi_)
            a = res.a
            status[i, k] = res.status
            slack[i, k] = res.slack
            solve_t[i, k] = res.outcome.time_s
            solve_c[i, k] = res.outcome.cpu_s
            iters[i, k] = res.outcome.iterations
            advance(P, Vf, Af, cps, i, k, a, h)  # P, V at k+1, Af[k], the step's control points
    rollout_s = time.perf_counter() - start
    Af[:, K] = Af[:, K - 1]
    tracks: list[FollowerTrack] = []
    for i in range(nf):
        traj = SampledTrajectory(times, P[i], Vf[i], Af[i])
        tv = tar_vel[i]
        ta = np.gradient(tv, times, axis=0)
        base = SampledTrajectory(times, targets[i], tv, ta)
        before = np.asarray(checker.distance(targets[i], times), float)
        after = np.asarray(checker.distance(P[i], times), float)
        tracks.append(
            FollowerTrack(
                offset=offsets[i],
                trajectory=traj,
                baseline=base,
                status=status[i].astype(str),
                slack=slack[i],
                solve_time_s=solve_t[i],
                solve_cpu_s=solve_c[i],
                iterations=iters[i],
                distance_before=before,
                distance_after=after,
            )
        )
    sep_report = None
    if options.certify:
        from trajopt.certificate import default_spacing
        from trajopt.formation.check import certify_follower, check_separation

        for tr in tracks:
            tr.certificate = certify_follower(tr.trajectory, scene)
        spacing = default_spacing(scene)
        sep_report = check_separation(
            [trajectory] + [tr.trajectory for tr in tracks], form.separation, spacing
        )
    metrics = _metrics(tracks, L, targets, P, form.separation, solve_t, steps)
    # a leader faster than the followers can fly leaves them behind: say so
    metrics["leader_max_speed"] = float(lead_speed.max())
    metrics["reshape"] = bool(reshape)
    metrics["reshaped_steps"] = int(sum(int(np.sum(al[:-1] < 1.0)) for al in alphas))
    metrics["follower_speed_cap"] = None if v_cap is None else float(v_cap)
    st = Status.OK
    flagged = any(np.any(tr.status != "solved") for tr in tracks)
    if flagged or not options.certify:
        st = Status.APPROXIMATE  # flagged steps, or nothing certified: never `ok`
    if options.certify:
        from trajopt.core.verdict import certificate_status

        for tr in tracks:
            if tr.certificate is not None:
                st = Status.worst(st, certificate_status(tr.certificate.violation_details))
        if sep_report is not None and not sep_report.ok:
            st = Status.worst(st, Status.SOLVER_ERROR)
    return FormationResult(
        status=st,
        leader=trajectory,
        followers=tracks,
        times=times,
        dt=h,
        solver=solver,
        metrics=metrics,
        separation=sep_report,
        time_s=rollout_s,
        options=options,
        qp_log=[stp.record for stp in steps] if options.record_qp else None,  # type: ignore[misc]
    )


def _metrics(
    tracks: list[FollowerTrack],
    L: np.ndarray,
    targets: list[np.ndarray],
    P: np.ndarray,
    separation: float | None,
    solve_t: np.ndarray,
    steps: list[FollowerStep],
) -> dict[str, Any]:
    before = np.min(np.stack([tr.distance_before for tr in tracks]), axis=0)
    after = np.min(np.stack([tr.distance_after for tr in tracks]), axis=0)
    err = np.concatenate([np.sum((P[i] - targets[i]) ** 2, axis=1) for i in range(len(tracks))])
    veh = np.concatenate([L[None], P], axis=0)  # (n, K + 1, 3)
    min_sep = math.inf
    for i in range(veh.shape[0]):
        for j in range(i + 1, veh.shape[0]):
            min_sep = min(min_sep, float(np.linalg.norm(veh[i] - veh[j], axis=1).min()))
    stat = np.concatenate([tr.status for tr in tracks])
    ts = solve_t.reshape(-1)
    return {
        "min_distance_before": float(before.min()),
        "min_distance_after": float(after.min()),
        "improvement_pct": _improvement(float(before.min()), float(after.min())),
        "distance_std_before": _finite_std(before),
        "distance_std_after": _finite_std(after),
        "formation_rms_error": float(np.sqrt(err.mean())),
        "min_separation": min_sep,
        "separation": separation,
        "separation_violations": int(0 if separation is None else _sep_violations(veh, separation)),
        "slack_steps": int(np.sum(stat == "slack")),
        "repaired_steps": int(np.sum(stat == "repaired")),
        "fallback_steps": int(np.sum(stat == "fallback")),
        "steps": int(stat.size),
        "backup_solves": int(sum(s.qp.backups for s in steps)),
        # osqp steps answered by the reduced QP (checked on every row) / that needed the full QP
        "reduced_qp_solves": int(sum(s.reduced_hits for s in steps)),
        "reduced_qp_misses": int(sum(s.reduced_misses for s in steps)),
        "solve_time_median_s": float(np.median(ts)) if ts.size else 0.0,
        "solve_time_p99_s": float(np.percentile(ts, 99)) if ts.size else 0.0,
    }


def _improvement(before: float, after: float) -> float | None:
    """``100 (after - before) / |before|``, or ``None`` without a finite, non-zero before."""
    if not (math.isfinite(before) and math.isfinite(after)) or before == 0.0:
        return None
    return 100.0 * (after - before) / abs(before)


def _finite_std(x: np.ndarray) -> float | None:
    """Standard deviation over the flight (``None`` without obstacles: infinite distances)."""
    return float(np.std(x)) if np.all(np.isfinite(x)) else None


def _sep_violations(veh: np.ndarray, separation: float) -> int:
    """Steps at which some pair of vehicles is closer than ``separation``."""
    bad = np.zeros(veh.shape[1], bool)
    for i in range(veh.shape[0]):
        for j in range(i + 1, veh.shape[0]):
            bad |= np.linalg.norm(veh[i] - veh[j], axis=1) < separation
    return int(bad.sum())
