"""Moving obstacles in space-time: certify a retimed trajectory against the movers, and repair it.

The planners time their states at ``vehicle.cruise_speed`` and find a path
that is free of the moving obstacles *at those times*.  Smoothing moves the
path and retiming changes every time, so the clearance to the movers has to
be established again, on the final trajectory ``p(t)``, in space-time:

.. math:: \\phi_j\\big(p(t) - v_j t\\big) - R \\ge \\text{margin}
          \\quad \\forall t \\in [0, T],\\ \\forall \\text{mover } j,

with ``phi_j`` the signed distance to mover ``j`` at ``t = 0`` and ``v_j`` its
constant velocity (scene model, ``spec/scene.md``).

:func:`resolve_movers` certifies the trajectory (:func:`trajopt.certify`);
when the clearance fails it keeps the geometry and changes only the timing,
within a two-parameter family that can never break a speed or acceleration
limit the input keeps:

.. math:: q(t) = p\\big((t - w) / k\\big) \\text{ for } t \\ge w, \\qquad
          q(t) = p(0) \\text{ for } 0 \\le t < w,

a *wait* of ``w >= 0`` seconds at the start (the vehicle hovers there; the
input must start at rest) followed by the trajectory *slowed down uniformly*
by ``k >= 1``: velocity ``p'/k``, acceleration ``p''/k^2``, the same points in
the same order (the Hermite samples scale exactly: ``t_i -> w + k t_i``,
``v_i -> v_i / k``, ``a_i -> a_i / k^2``, so the interpolated path is
unchanged).  The arrival time is ``w + k T``.

Candidates ``(w, k)`` on a grid (:class:`MoverOptions`) are sorted by arrival
time and *screened* with the compiled collision checker against the movers
only, at dense samples with a Lipschitz allowance: between two samples the
vehicle moves at most ``delta_p`` and a mover at most ``|v_j| dt``, so the
clearance between them is at least the smaller end value minus half of
``delta_p + |v_j| dt``.  The first screened candidates (in arrival order) are
then certified in full; the first whose certificate has no clearance
violation is returned.  A trajectory whose conflict no candidate resolves is
returned unchanged with status ``infeasible`` and its certificate (which
names the clearance violation, so the run is never ``ok``).

The caller may offer further timings of the same path (``alternatives``:
the pipeline offers the retiming bounded to ``cruise_speed``, the speed the
planner found the path free at); their ``(w, k)`` families join the same
search.

This is the simplest repair that keeps every limit for certain; a local
slow-down (a smooth time warp only around the conflict) or a stop-and-wait
mid-route would arrive earlier in some scenes and is not done here.
Module of the back end: imports :mod:`trajopt.world`, the core types and
:mod:`trajopt.certificate`, never :mod:`sampling`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.core.errors import InvalidParameterError
from trajopt.core.status import Status
from trajopt.core.trajectory import SampledTrajectory

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.certificate import Certificate
    from trajopt.world.scene import Scene

__all__ = [
    "Conflict",
    "MoverOptions",
    "MoverResolution",
    "find_conflicts",
    "resolve_movers",
    "wait_and_scale",
]

#: Default uniform slow-down factors tried (1 = the retimed speed profile).
DEFAULT_SCALES = (1.0, 1.1, 1.2, 1.35, 1.5, 1.75, 2.0, 2.5, 3.0, 4.0)


@dataclass(frozen=True)
class MoverOptions:
    """How :func:`resolve_movers` searches for a conflict-free timing.

    Attributes
    ----------
    scales : tuple of float
        Uniform slow-down factors ``k >= 1`` tried (``1`` keeps the speed profile).
    max_delay_s : float or None
        Longest wait at the start (s); ``None``: twice the input's duration.
    delay_steps : int
        Number of wait times ``w`` tried in ``(0, max_delay_s]``, >= 0, spaced
        quadratically (``w_j = max_delay_s (j / delay_steps)^2``: fine near 0).
    max_certify : int
        At most this many screened candidates are certified in full (>= 1).
    screen_spacing : float or None
        Distance (m) the vehicle moves between two screening samples; ``None``:
        a twentieth of ``vehicle.radius + margin`` (at least 1e-3 of the
        trajectory's extent).

    Raises
    ------
    InvalidParameterError
        ``movers.<field>: <rule>, got <value>``.
    """

    scales: tuple[float, ...] = DEFAULT_SCALES
    max_delay_s: float | None = None
    delay_steps: int = 60
    max_certify: int = 4
    screen_spacing: float | None = None

    def __post_init__(self) -> None:
        scales = tuple(float(k) for k in self.scales)
        if not scales or not all(math.isfinite(k) and k >= 1.0 for k in scales):
            raise InvalidParameterError(
                f"movers.scales: must be a non-empty list of numbers >= 1, got {self.scales!r}"
            )
        object.__setattr__(self, "scales", tuple(sorted(set(scales))))
        if self.max_delay_s is not None and not (
            math.isfinite(self.max_delay_s) and self.max_delay_s >= 0.0
        ):
            raise InvalidParameterError(
                f"movers.max_delay_s: must be a number >= 0 or null, got {self.max_delay_s!r}"
            )
        if not isinstance(self.delay_steps, int) or self.delay_steps < 0:
            raise InvalidParameterError(
                f"movers.delay_steps: must be an integer >= 0, got {self.delay_steps!r}"
            )
        if not isinstance(self.max_certify, int) or self.max_certify < 1:
            raise InvalidParameterError(
                f"movers.max_certify: must be an integer >= 1, got {self.max_certify!r}"
            )
        if self.screen_spacing is not None and not (
            math.isfinite(self.screen_spacing) and self.screen_spacing > 0.0
        ):
            raise InvalidParameterError(
                f"movers.screen_spacing: must be a number > 0 or null, got {self.screen_spacing!r}"
            )


@dataclass(frozen=True)
class Conflict:
    """A time interval in which a trajectory comes closer to a mover than the margin.

    Attributes
    ----------
    mover : str
        The mover's label (or ``"obstacles[i]"``).
    t_start, t_end : float
        First and last screening sample inside the conflict (s).
    min_clearance : float
        Smallest clearance to that mover in the interval (m; negative: contact).
    """

    mover: str
    t_start: float
    t_end: float
    min_clearance: float

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary (the ``stages.movers.conflicts`` entries)."""
        return {
            "mover": self.mover,
            "t_start": round(self.t_start, 6),
            "t_end": round(self.t_end, 6),
            "min_clearance": round(self.min_clearance, 6),
        }


@dataclass(frozen=True)
class MoverResolution:
    """Outcome of :func:`resolve_movers`.

    Attributes
    ----------
    status : Status
        ``ok``: no mover, or the clearance to every mover is certified (perhaps
        after a wait and a slow-down); ``infeasible``: no candidate resolves
        the conflict (the returned trajectory is the input, still in conflict).
    trajectory : SampledTrajectory
        The trajectory to fly (the input when nothing was changed).
    certificate : Certificate or None
        :func:`trajopt.certify` of ``trajectory`` (``None`` without movers:
        the caller certifies it).
    action : str
        ``"none"`` (no movers), ``"clear"`` (no conflict), ``"wait"``,
        ``"slow"``, ``"wait+slow"`` (each possibly after ``"bounded+"``: an
        alternative timing was used) or ``"unresolved"``.
    delay_s : float
        Wait at the start (s).
    scale : float
        Uniform slow-down factor.
    conflicts : tuple of Conflict
        The conflicts of the *input* trajectory.
    screened : int
        Candidates screened.
    certified : int
        Candidates certified in full.
    time_s : float
        Wall time (s).
    duration_in, duration_out : float
        Durations of the input and of the returned trajectory (s).
    message : str
        Why, when not ok; what was done otherwise.
    timing : str
        Which timing was waited on and scaled: ``"retimed"`` (the input) or
        the name of one of the ``alternatives``.
    """

    status: Status
    trajectory: SampledTrajectory
    certificate: Certificate | None
    action: str
    delay_s: float = 0.0
    scale: float = 1.0
    conflicts: tuple[Conflict, ...] = ()
    screened: int = 0
    certified: int = 0
    time_s: float = 0.0
    duration_in: float = 0.0
    duration_out: float = 0.0
    message: str = ""
    timing: str = "retimed"

    @property
    def ok(self) -> bool:
        """True when the status is ``ok``."""
        return self.status is Status.OK

    def to_stage_dict(self) -> dict[str, Any]:
        """The ``stages.movers`` entry of the result file."""
        out: dict[str, Any] = {
            "status": self.status.value,
            "time_s": round(self.time_s, 6),
            "action": self.action,
            "timing": self.timing,
            "delay_s": round(self.delay_s, 6),
            "scale": round(self.scale, 6),
            "duration_in_s": round(self.duration_in, 6),
            "duration_s": round(self.duration_out, 6),
            "conflicts": [c.to_dict() for c in self.conflicts],
            "screened": self.screened,
            "certified": self.certified,
        }
        if self.message:
            out["message"] = self.message
        return out


# ---------------------------------------------------------------------------------------------
# Timing transformations
# ---------------------------------------------------------------------------------------------
def wait_and_scale(
    traj: SampledTrajectory, delay: float = 0.0, scale: float = 1.0
) -> SampledTrajectory:
    """``q(t) = p(0)`` for ``t < w``, ``p((t - w) / k)`` after (module docstring).

    Parameters
    ----------
    traj : SampledTrajectory
        Starting at ``t = 0``; at rest there when ``delay > 0``.
    delay : float
        Wait ``w >= 0`` at the start (s).
    scale : float
        Slow-down ``k >= 1``.

    Returns
    -------
    SampledTrajectory
        Samples ``(w + k t_i, p_i, v_i / k, a_i / k^2)``, preceded by the rest
        sample ``(0, p_0, 0, 0)`` when ``w > 0``.  Speeds shrink by ``k`` and
        accelerations by ``k^2``; the positions are the same curve.

    Raises
    ------
    InvalidParameterError
        For ``k < 1``, ``w < 0``, or a wait before a start that is not at rest.
    """
    if not (math.isfinite(scale) and scale >= 1.0):
        raise InvalidParameterError(f"movers.scale: must be >= 1, got {scale!r}")
    if not (math.isfinite(delay) and delay >= 0.0):
        raise InvalidParameterError(f"movers.delay: must be >= 0, got {delay!r}")
    t = np.asarray(traj.t, float) - float(traj.t[0])
    p, v, a = traj.position, traj.velocity, traj.acceleration
    t = delay + scale * t
    v = v / scale
    a = a / (scale * scale)
    if delay > 0.0:
        vmax = float(np.linalg.norm(traj.velocity, axis=1).max(initial=0.0))
        if float(np.linalg.norm(traj.velocity[0])) > 1e-9 * max(vmax, 1.0):
            raise InvalidParameterError(
                "movers.delay: a wait needs a trajectory that starts at rest, got "
                f"start speed {float(np.linalg.norm(traj.velocity[0])):.6g} m/s"
            )
        zero = np.zeros((1, p.shape[1]))
        t = np.concatenate([[0.0], t])
        p = np.concatenate([p[:1], p])
        v = np.concatenate([zero, v])
        v[1] = 0.0
        a = np.concatenate([zero, a])
    return SampledTrajectory(t, p, v, a)


# ---------------------------------------------------------------------------------------------
# Screening
# ---------------------------------------------------------------------------------------------
def _movers(scene: Scene) -> list[tuple[int, Any]]:
    return [(i, ob) for i, ob in enumerate(scene.obstacles) if ob.moving]


def _mover_checker(scene: Scene, movers: list[tuple[int, Any]]) -> Any:
    from trajopt.world.collision import CollisionChecker
    from trajopt.world.obstacles import pack_obstacles

    packed = pack_obstacles([ob for _, ob in movers], scene.dim)
    return CollisionChecker(packed, radius=float(scene.vehicle.radius))


def _screen_samples(traj: SampledTrajectory, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Times (from 0) and positions with at most ``spacing`` of travel between neighbours."""
    t = np.asarray(traj.t, float)
    seg = np.linalg.norm(np.diff(traj.position, axis=0), axis=1)
    # arc of a Hermite piece <= h * max(|v_i|, |v_i+1|, chord/h) * 3/2 (hull of the hodograph)
    h = np.diff(t)
    speed = np.maximum(
        np.linalg.norm(traj.velocity[:-1], axis=1), np.linalg.norm(traj.velocity[1:], axis=1)
    )
    reach = np.maximum(1.5 * h * speed, 1.5 * seg)
    n = np.maximum(1, np.ceil(reach / spacing)).astype(int)
    parts = [t[i] + h[i] * np.arange(n[i]) / n[i] for i in range(len(h))]
    times = np.concatenate([*parts, t[-1:]])
    return times - t[0], traj(times)


def _spacing(traj: SampledTrajectory, scene: Scene, options: MoverOptions) -> float:
    if options.screen_spacing is not None:
        return float(options.screen_spacing)
    extent = float(np.ptp(traj.position, axis=0).max(initial=0.0))
    return max((float(scene.vehicle.radius) + float(scene.margin)) / 20.0, 1e-3 * extent, 1e-9)


def find_conflicts(
    traj: SampledTrajectory, scene: Scene, *, spacing: float | None = None
) -> tuple[Conflict, ...]:
    """The intervals where ``traj`` comes closer than the margin to a mover (at screening samples).

    A screening: the samples are ``spacing`` apart in space (default as
    :class:`MoverOptions`), and a conflict is a maximal run of samples whose
    clearance to one mover is below the margin.  Not a certificate: between
    the samples a conflict may be missed; :func:`trajopt.certify` decides.

    Returns
    -------
    tuple of Conflict
        Sorted by start time; empty without movers.
    """
    movers = _movers(scene)
    if not movers:
        return ()
    sp = _spacing(traj, scene, MoverOptions()) if spacing is None else float(spacing)
    times, pts = _screen_samples(traj, sp)
    t0 = float(traj.t[0])
    out: list[Conflict] = []
    radius, margin = float(scene.vehicle.radius), float(scene.margin)
    for i, ob in movers:
        cc = _mover_checker(scene, [(i, ob)])
        clear = cc.distance(pts, times + t0) - radius
        bad = clear < margin
        if not bad.any():
            continue
        edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(np.int8), [0]])))
        label = ob.label or f"obstacles[{i}]"
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            out.append(
                Conflict(
                    label, float(times[a] + t0), float(times[b - 1] + t0), float(clear[a:b].min())
                )
            )
    return tuple(sorted(out, key=lambda c: c.t_start))


@dataclass(frozen=True)
class _Screen:
    """Screening samples of one trajectory against the movers (built once per resolution)."""

    checker: Any
    times: np.ndarray
    points: np.ndarray
    radius: float
    margin: float
    v_obs: float
    spacing: float

    @classmethod
    def build(
        cls, traj: SampledTrajectory, scene: Scene, movers: list[tuple[int, Any]], spacing: float
    ) -> _Screen:
        times, pts = _screen_samples(traj, spacing)
        v_obs = max(float(np.linalg.norm(ob.velocity)) for _, ob in movers)
        return cls(
            _mover_checker(scene, movers),
            times,
            pts,
            float(scene.vehicle.radius),
            float(scene.margin),
            v_obs,
            spacing,
        )


def _screen(sc: _Screen, candidates: list[tuple[float, float]]) -> np.ndarray:
    """Per candidate ``(w, k)``: the screened clearance slack to the movers (m, >= 0 passes).

    ``min over samples of (clearance - margin - allowance)``, the allowance
    half the relative motion between two samples (module docstring), the
    wait at the start included (the start point over ``[0, w]``).
    """
    cc, times, pts = sc.checker, sc.times, sc.points
    radius, margin, v_obs, spacing = sc.radius, sc.margin, sc.v_obs, sc.spacing
    dt = np.diff(times).max(initial=0.0)
    n = len(times)
    out = np.empty(len(candidates))
    # the wait: the start point against the movers on [0, max w]
    w_max = max((w for w, _ in candidates), default=0.0)
    if w_max > 0.0:
        n_wait = max(2, math.ceil(w_max * v_obs / spacing) + 1)
        tw = np.linspace(0.0, w_max, n_wait)
        cw = cc.distance(np.repeat(pts[:1], n_wait, axis=0), tw) - radius - margin
        cw -= 0.5 * v_obs * (tw[1] - tw[0])
        prefix = np.minimum.accumulate(cw)
    block = max(1, 400_000 // max(n, 1))
    for b0 in range(0, len(candidates), block):
        chunk = candidates[b0 : b0 + block]
        w = np.array([c[0] for c in chunk])
        k = np.array([c[1] for c in chunk])
        tt = (w[:, None] + k[:, None] * times[None, :]).ravel()
        d = cc.distance(np.tile(pts, (len(chunk), 1)), tt).reshape(len(chunk), n)
        allowance = 0.5 * (spacing + v_obs * k * dt)
        out[b0 : b0 + block] = d.min(axis=1) - radius - margin - allowance
    if w_max > 0.0:
        for j, (wj, _) in enumerate(candidates):
            if wj > 0.0:
                idx = min(int(np.searchsorted(tw, wj, side="right")), n_wait) - 1
                out[j] = min(
                    out[j], float(prefix[max(idx, 0)]), float(prefix[min(idx + 1, n_wait - 1)])
                )
    return out


def _at_rest(traj: SampledTrajectory) -> bool:
    vmax = float(np.linalg.norm(traj.velocity, axis=1).max(initial=0.0))
    return float(np.linalg.norm(traj.velocity[0])) <= 1e-9 * max(vmax, 1.0)


def _clearance_ok(cert: Certificate) -> bool:
    return not any(v.limit in ("clearance", "timing") for v in cert.violation_details)


# ---------------------------------------------------------------------------------------------
# Resolution
# ---------------------------------------------------------------------------------------------
def resolve_movers(
    traj: SampledTrajectory,
    scene: Scene,
    options: MoverOptions | None = None,
    *,
    certificate: Certificate | None = None,
    alternatives: Callable[[], Sequence[tuple[str, SampledTrajectory]]] | None = None,
) -> MoverResolution:
    """Certify ``traj`` against the scene's movers; on a conflict, wait and/or slow down.

    Parameters
    ----------
    traj : SampledTrajectory
        The retimed trajectory, from ``t = 0`` (rest-to-rest for a wait).
    scene : Scene
    options : MoverOptions, optional
    certificate : Certificate, optional
        :func:`trajopt.certify` of ``traj`` if the caller already has it.
    alternatives : callable, optional
        Called only when there is a conflict: further timings of the *same
        path* as ``(name, trajectory)`` pairs -- the pipeline passes the
        retiming bounded to ``cruise_speed``, the speed the planner found the
        path free at.  Their ``(w, k)`` candidates join the search, in the
        same arrival order (``action`` then starts with ``bounded``).

    Returns
    -------
    MoverResolution
        See its attributes; ``ok`` only with a certificate whose clearance
        (against every obstacle, at the trajectory's own times) holds.

    Notes
    -----
    Deterministic: a fixed grid of candidates, no wall-time limit.  Costs one
    certificate of ``traj``, one vectorised screening of all candidates and
    at most ``options.max_certify`` further certificates.
    """
    from trajopt.certificate import certify

    opts = options or MoverOptions()
    t_begin = time.perf_counter()
    movers = _movers(scene)
    d_in = traj.duration
    if not movers:
        return MoverResolution(
            Status.OK,
            traj,
            certificate,
            "none",
            duration_in=d_in,
            duration_out=d_in,
            time_s=time.perf_counter() - t_begin,
        )
    cert = certificate if certificate is not None else certify(traj, scene)
    spacing = _spacing(traj, scene, opts)
    if _clearance_ok(cert):
        return MoverResolution(
            Status.OK,
            traj,
            cert,
            "clear",
            duration_in=d_in,
            duration_out=d_in,
            certified=1,
            time_s=time.perf_counter() - t_begin,
        )
    conflicts = find_conflicts(traj, scene, spacing=spacing)
    max_delay = 2.0 * d_in if opts.max_delay_s is None else float(opts.max_delay_s)
    bases: list[tuple[str, SampledTrajectory]] = [("retimed", traj)]
    if alternatives is not None:
        bases += [(str(name), tr) for name, tr in alternatives()]
    # candidates (base, w, k), in arrival order w + k T_base
    candidates: list[tuple[int, float, float]] = []
    for b, (_, base) in enumerate(bases):
        delays = [0.0]
        if opts.delay_steps and max_delay > 0.0 and _at_rest(base):
            # quadratic spacing: fine near 0 (a short wait often suffices), coarse further on
            grid = np.linspace(0.0, 1.0, opts.delay_steps + 1)[1:] ** 2
            delays += [float(w) for w in max_delay * grid]
        candidates += [
            (b, w, float(k)) for w in delays for k in opts.scales if (b, w, k) != (0, 0.0, 1.0)
        ]
    candidates.sort(key=lambda c: (c[1] + c[2] * bases[c[0]][1].duration, c[2], c[0]))
    # screened lazily, in arrival order: blocks of candidates until one certifies
    screens = [_Screen.build(base, scene, movers, spacing) for _, base in bases]
    n_cert, n_screened, n_passed = 1, 0, 0
    block = 16
    for b0 in range(0, len(candidates), block):
        if n_cert > opts.max_certify:
            break
        chunk = candidates[b0 : b0 + block]
        slack = np.empty(len(chunk))
        for b in {c[0] for c in chunk}:
            idx = [i for i, c in enumerate(chunk) if c[0] == b]
            slack[idx] = _screen(screens[b], [chunk[i][1:] for i in idx])
        n_screened += len(chunk)
        for (b, w, k), sl in zip(chunk, slack, strict=True):
            if sl < 0.0:
                continue
            n_passed += 1
            if n_cert > opts.max_certify:
                break
            name, base = bases[b]
            trial = wait_and_scale(base, w, k)
            c = certify(trial, scene)
            n_cert += 1
            if not _clearance_ok(c):
                continue
            steps = (("bounded", b > 0), ("wait", w > 0.0), ("slow", k > 1.0))
            action = "+".join(a for a, on in steps if on)
            of = "" if b == 0 else f" of the timing with {name}"
            msg = (
                f"mover conflict resolved: wait {w:.6g} s at the start, slow-down x{k:.6g}{of} "
                f"(duration {d_in:.6g} s -> {trial.duration:.6g} s)"
            )
            return MoverResolution(
                Status.OK,
                trial,
                c,
                action,
                delay_s=w,
                scale=k,
                conflicts=conflicts,
                screened=n_screened,
                certified=n_cert,
                duration_in=d_in,
                duration_out=trial.duration,
                time_s=time.perf_counter() - t_begin,
                message=msg,
                timing=name,
            )
    first = conflicts[0] if conflicts else None
    where = (
        f" with {first.mover} in t = [{first.t_start:.6g}, {first.t_end:.6g}] s"
        if first is not None
        else ""
    )
    msg = (
        f"mover conflict{where} not resolved by a wait <= {max_delay:.6g} s and a slow-down "
        f"<= x{max(opts.scales):.6g} of {len(bases)} timing(s) ({n_passed} of {n_screened} candidates screened passed, "
        f"{n_cert - 1} certified)"
    )
    return MoverResolution(
        Status.INFEASIBLE,
        traj,
        cert,
        "unresolved",
        conflicts=conflicts,
        screened=n_screened,
        certified=n_cert,
        duration_in=d_in,
        duration_out=d_in,
        time_s=time.perf_counter() - t_begin,
        message=msg,
    )
