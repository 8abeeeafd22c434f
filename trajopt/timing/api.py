"""``trajopt.retime``: a time-optimal speed profile along a curve under norm limits (TOPPRA)."""

from __future__ import annotations

import math
import time
from numbers import Real
from typing import Any

import numpy as np

from trajopt.core.errors import InvalidParameterError, format_value
from trajopt.core.status import Status
from trajopt.timing.constraints import stage_arrays
from trajopt.timing.geometry import LiveCurve, PathTable, breakpoints, piece_lengths
from trajopt.timing.options import RetimeOptions
from trajopt.timing.result import TimedResult
from trajopt.timing.toppra_backend import solve_profile
from trajopt.timing.trajectory import TimedTrajectory, hermite_pieces

__all__ = ["retime"]

#: A curve shorter than this many ulps of its largest coordinate has no length.
_ZERO_ULPS = 64
#: Stored accelerations of the samples within this fraction of ``a_max`` of the
#: Hermite cubics' own (the certificate allows 1 %).
_STORED_ACCEL_RTOL = 5e-3
#: Largest ``samples_per_interval`` tried for the result-file samples.
_MAX_SAMPLES_PER_INTERVAL = 128


def _limit(vehicle: Any, name: str) -> float | None:
    if not hasattr(vehicle, name):
        raise InvalidParameterError(
            f"retime: vehicle must have max_speed and max_accel (a trajopt Vehicle), "
            f"got {type(vehicle).__name__}"
        )
    v = getattr(vehicle, name)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, Real) or not math.isfinite(v) or v <= 0:
        raise InvalidParameterError(
            f"retime: vehicle.{name}: must be > 0 or null, got {format_value(v)}"
        )
    return float(v)


def _speed_arg(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, Real) or not math.isfinite(v) or v < 0:
        raise InvalidParameterError(
            f"retime.{name}: must be a finite speed >= 0 (m/s), got {format_value(v)}"
        )
    return float(v)


def _initial_grid(
    b: np.ndarray, lengths: np.ndarray, total: float, opts: RetimeOptions
) -> np.ndarray:
    """Grid in s: per piece ``max(points_per_piece, ceil(min_points L_i / L))`` equal steps."""
    n = np.maximum(opts.points_per_piece, np.ceil(opts.min_points * lengths / total)).astype(int)
    piece = np.repeat(np.arange(lengths.shape[0]), n)
    j = np.arange(piece.shape[0]) - np.repeat(np.cumsum(n) - n, n)
    grid = b[piece] + (b[piece + 1] - b[piece]) * j / n[piece]
    return np.unique(np.append(grid, 1.0))


def _merge_zero_intervals(grid: np.ndarray, table: PathTable, total: float) -> np.ndarray | None:
    """Grid without intervals of zero arc length (stationary pieces), or None when there are none."""
    sig = table.sigma[table.grid_index]
    bad = np.flatnonzero(np.diff(sig) <= 1e-12 * total)
    if bad.size == 0:
        return None
    drop = set()
    n = grid.shape[0] - 1
    for k in bad.tolist():
        drop.add(k + 1 if k + 1 < n else k)
    keep = np.array([i not in drop for i in range(n + 1)])
    keep[0] = keep[-1] = True
    return grid[keep]


def _pre_refine(
    grid: np.ndarray, table: PathTable, v_lim: float | None, a_lim: float, opts: RetimeOptions
) -> np.ndarray:
    """Split intervals where a profile on the maximum-velocity curve would break the tolerance.

    With ``xbar_k = min(v_lim^2, a_lim / kappa_k)`` (0 at a stop) at the grid
    points and ``x`` linear between them, the normal acceleration ``kappa x``
    at the fine points is compared with ``a_lim (1 + grid_tol)``: a geometric
    prediction of the check after the solve, so that it rarely needs another
    round.  Units: m, m/s, m/s^2.
    """
    F = table.factor
    gi = table.grid_index
    kap = np.where(table.stop, np.inf, table.kappa)
    with np.errstate(divide="ignore"):
        xbar = np.where(kap[gi] > 0.0, a_lim / kap[gi], np.inf)
    if v_lim is not None:
        xbar = np.minimum(xbar, v_lim**2)
    n = gi.shape[0] - 1
    idx = np.arange(n)[:, None] * F + np.arange(F + 1)[None, :]
    w = np.arange(F + 1)[None, :] / F
    lo, hi = xbar[:-1, None], xbar[1:, None]
    with np.errstate(invalid="ignore"):
        x = np.where(np.isfinite(lo) & np.isfinite(hi), lo + w * (hi - lo), np.inf)
        normal = np.where(x > 0.0, np.where(np.isfinite(x), table.kappa[idx] * x, 0.0), 0.0)
    normal = np.where(table.stop[idx], 0.0, normal)
    worst = normal.max(axis=1) / a_lim
    # heading change of every interval (trapezoid rule on the fine table)
    kf = np.where(table.stop, 0.0, table.kappa)
    seg = 0.5 * (kf[1:] + kf[:-1]) * np.diff(table.sigma)
    turn = seg.reshape(n, F).sum(axis=1)
    by_tol = np.where(
        worst > 1.0 + opts.grid_tol,
        np.ceil(1.25 * np.sqrt(np.maximum(worst - 1.0, 0.0) / opts.grid_tol)),
        1.0,
    )
    by_turn = np.ceil(turn / opts.max_turn)
    want = np.maximum(by_tol, by_turn)
    bad = np.flatnonzero(want > 1.0)
    if bad.size == 0:
        return grid
    parts = np.clip(want[bad], 2, F).astype(int)
    return _split(grid, table, bad, parts)


def _hidden_cusps(curve: Any, table: PathTable) -> np.ndarray:
    """Parameters of cusps between fine points: where the tangent turns back without curvature.

    A reversal inside a piece (``c_s`` vanishes between two fine points, the
    direction flips) carries no curvature in arc length -- it is a corner the
    check cannot see.  Where consecutive fine tangents differ by more than 0.5
    rad and by more than three times ``int kappa dsigma`` between them, the
    minimiser of ``|c_s|^2`` in that sub-interval (golden section) is returned,
    to become a grid point (and there a stop).
    """
    T = table.T
    cos = np.einsum("ij,ij->i", T[:-1], T[1:])
    ang = np.arccos(np.clip(cos, -1.0, 1.0))
    kf = np.where(table.stop, 0.0, table.kappa)
    turn = 0.5 * (kf[1:] + kf[:-1]) * np.diff(table.sigma)
    j = np.flatnonzero((ang > 0.5) & (ang > 3.0 * turn) & ~table.stop[:-1] & ~table.stop[1:])
    if j.size == 0:
        return j.astype(float)
    a, b = table.s[j].copy(), table.s[j + 1].copy()
    g = (math.sqrt(5.0) - 1.0) / 2.0

    def f(x: np.ndarray) -> np.ndarray:
        d = curve(x, 1)
        return np.einsum("ij,ij->i", d, d)

    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(60):
        left = fc < fd
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        c_new = b - g * (b - a)
        d_new = a + g * (b - a)
        c, d = np.where(left, c_new, d), np.where(left, c, d_new)
        fc, fd = np.where(left, f(c_new), fd), np.where(left, fc, f(d_new))
    return 0.5 * (a + b)


def _split(grid: np.ndarray, table: PathTable, bad: np.ndarray, parts: np.ndarray) -> np.ndarray:
    """``grid`` with interval ``bad[i]`` cut into ``parts[i]`` near-equal parts at fine points."""
    F = table.factor
    new = [
        table.s[k * F + (np.arange(1, p) * F) // p]
        for k, p in zip(bad.tolist(), parts.tolist(), strict=True)
    ]
    return np.unique(np.concatenate([grid, *new]))


def _check(
    table: PathTable,
    x: np.ndarray,
    u: np.ndarray,
    v_lim: float | np.ndarray | None,
    a_lim: float | None,
    scale_l: float,
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Worst ratio to the limits per interval, the fine index of it, the largest speed and accel.

    At the ``F + 1`` fine points of every interval (both ends included)
    ``x = x_k + 2 u_k (sigma - sigma_k)`` and ``|a|^2 = u_k^2 + (kappa x)^2``
    (``T`` and ``K`` are orthogonal); a stop between grid points needs
    ``x = 0``.  ``v_lim`` is a number or one limit per fine point (a speed
    cap).  Scaled units (``scale_l`` turns curvature 1/m into 1/L).
    """
    F = table.factor
    n = u.shape[0]
    idx = np.arange(n)[:, None] * F + np.arange(F + 1)[None, :]
    k = np.arange(n)[:, None]
    sig = table.sigma[idx] / scale_l
    off = np.maximum(sig - sig[:, :1], 0.0)
    xf = np.maximum(x[k] + 2.0 * u[k] * off, 0.0)
    xf[:, -1] = np.maximum(x[1:], 0.0)
    xf[:, 0] = np.maximum(x[:-1], 0.0)
    # a stop without a tangent (kappa = inf) needs x = 0; one of capped
    # curvature is measured with its curvature
    stop = table.stop[idx] & ~np.isfinite(table.kappa[idx])
    kap = np.where(stop, 0.0, table.kappa[idx] * scale_l)
    kap[:, -1] = table.kappa_left[1:] * scale_l  # the interval's end: the left limit
    stop[:, -1] = False  # (a stop there has x = 0 and K_left = 0)
    acc = np.sqrt(u[k] ** 2 + (kap * xf) ** 2)
    moving_stop = stop & (xf > 1e-12)
    spd = np.sqrt(xf)
    ratio = np.zeros_like(xf)
    if v_lim is not None:
        lim = v_lim[idx] if isinstance(v_lim, np.ndarray) else np.full_like(spd, v_lim)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(
                lim > 0.0, spd / np.where(lim > 0.0, lim, 1.0), np.where(spd > 1e-6, np.inf, 0.0)
            )
        ratio = np.maximum(ratio, r)
    if a_lim is not None:
        ratio = np.maximum(ratio, acc / a_lim)
        ratio = np.where(moving_stop, np.inf, ratio)
    j = np.argmax(ratio, axis=1)
    worst = ratio[np.arange(n), j]
    return (
        worst,
        idx[np.arange(n), j],
        float(spd.max()),
        float(np.where(moving_stop, np.inf, acc).max()),
    )


def _caps(opts: RetimeOptions, curve: Any, s: np.ndarray) -> np.ndarray:
    """``opts.speed_cap`` at the curve parameters ``s`` (m/s), validated."""
    to_s = getattr(curve, "to_s", None)
    s_orig = to_s(s) if to_s is not None else s
    cap = np.asarray(opts.speed_cap(s_orig), dtype=float)  # type: ignore[misc]
    if cap.shape != s.shape or np.any(np.isnan(cap)) or np.any(cap < 0.0):
        raise InvalidParameterError(
            f"retime.speed_cap: must return one speed >= 0 (m/s, inf = none) per parameter, "
            f"got shape {cap.shape}"
        )
    return cap


def retime(
    curve: Any, vehicle: Any, *, v_start: float = 0.0, v_end: float = 0.0, **options: Any
) -> TimedResult:
    """Time-optimal speed profile along ``curve`` with norm limits on speed and acceleration.

    TOPPRA (toppra's reachability analysis, seidel LP solver) on the curve
    parameterised by arc length ``sigma``, with ``x = sdot^2``, ``u = sddot``:

    - speed ``|T| sdot <= v_max`` through the unit tangent: ``x <= v_max^2``;
    - acceleration ``a = T u + kappa N x`` inside an inner polytope of the
      ball ``|a| <= a_max`` (``accel_model``, :mod:`trajopt.timing.constraints`),
      so the norm cannot exceed the limit at a grid point;
    - grid rule: at ``check_factor`` (10) times denser points the norms stay
      within ``grid_tol`` (0.5 %) of the limits the problem used, else the
      failing intervals are split and the problem solved again;
    - the problem uses ``(1 - safety)`` times the vehicle's limits (1 %), so
      the trajectory, between the grid points too, keeps the limits themselves.

    Parameters
    ----------
    curve : BSplineCurve or PiecewiseBezier
        The geometry over ``s in [0, 1]`` (any object with ``__call__(s, order)``
        for orders 0-2 works; its pieces then default to 16 equal ones).
    vehicle : Vehicle
        ``max_speed`` (m/s) and ``max_accel`` (m/s^2); either may be ``None``
        (unconstrained in that respect; without ``max_accel`` the speed jumps
        within the first and last grid interval).  When both are ``None`` the
        ``cruise_speed`` is the speed limit.
    v_start, v_end : float
        Speeds (m/s, >= 0) at the start and end; rest to rest by default.
    **options
        :class:`~trajopt.timing.options.RetimeOptions` fields.

    Returns
    -------
    TimedResult
        ``ok`` with the trajectory and its samples; ``infeasible`` when no
        profile meets the boundary speeds (the message says which);
        ``solver_error`` when toppra fails or the grid does not converge;
        ``invalid_input`` for a curve of zero length.  Never a NaN profile.

    Raises
    ------
    InvalidParameterError
        Bad options, speeds or limits, or a vehicle with no limit and no cruise speed.
    """
    t_begin = time.perf_counter()
    opts = RetimeOptions.from_kwargs(options)
    v0 = _speed_arg("v_start", v_start)
    v1 = _speed_arg("v_end", v_end)
    v_max = _limit(vehicle, "max_speed")
    a_max = _limit(vehicle, "max_accel")
    note = ""
    if v_max is None and a_max is None:
        cruise = getattr(vehicle, "cruise_speed", None)
        if cruise is None:
            raise InvalidParameterError(
                "retime: vehicle has no max_speed, max_accel or cruise_speed: no time-optimal "
                "profile exists (its duration would be 0)"
            )
        v_max = _limit(vehicle, "cruise_speed")
        note = "no max_speed/max_accel: cruise_speed used as the speed limit"
    if not callable(curve):
        raise InvalidParameterError(
            f"retime: curve must be a BSplineCurve or PiecewiseBezier, got {type(curve).__name__}"
        )
    timings = {"geometry": 0.0, "solve": 0.0, "check": 0.0, "sample": 0.0}

    def done(status: Status, backend: str, message: str, **kw: Any) -> TimedResult:
        return TimedResult(
            status=status,
            trajectory=kw.pop("trajectory", None),
            sampled=kw.pop("sampled", None),
            time_s=time.perf_counter() - t_begin,
            backend_status=backend,
            message=message,
            timings=timings,
            **kw,
        )

    for name, v in (("v_start", v0), ("v_end", v1)):
        if v_max is not None and v > v_max * (1.0 + 1e-12):
            return done(
                Status.INFEASIBLE,
                "not_solved",
                f"{name} = {v:.6g} m/s exceeds max_speed {v_max:.6g} m/s",
            )

    t0 = time.perf_counter()
    b = breakpoints(curve)
    lengths = piece_lengths(curve, b)
    total = float(lengths.sum())
    xmax = float(np.max(np.abs(curve(b, 0))))
    if not np.isfinite(total) or total <= _ZERO_ULPS * float(np.spacing(max(xmax, 1e-300))):
        timings["geometry"] += time.perf_counter() - t0
        return done(
            Status.INVALID_INPUT,
            "not_solved",
            f"the curve has no length ({total:.3g} m): nothing to retime",
        )
    live = lengths > 1e-12 * total
    if not np.all(live):
        # stationary pieces (coincident control points): cut out of the parameter
        curve = LiveCurve(curve, b, live)
        b = curve.breaks
        lengths = lengths[live]
    s_fac = 1.0 - opts.safety
    v_lim = None if v_max is None else s_fac * v_max
    a_lim = None if a_max is None else s_fac * a_max
    # scaled units: length L, acceleration A, so sigma, x and u are O(1) whatever the size
    acc_ref = a_lim if a_lim is not None else v_lim**2 / total  # type: ignore[operator]
    vel_ref = math.sqrt(total * acc_ref)
    grid = _initial_grid(b, lengths, total, opts)
    timings["geometry"] += time.perf_counter() - t0

    info: dict[str, Any] = {
        "length_m": total,
        "v_limit": v_lim,
        "a_limit": a_lim,
        "accel_model": opts.accel_model,
        "safety": opts.safety,
    }
    if note:
        info["note"] = note
    if opts.speed_cap is not None:
        ends = _caps(opts, curve, np.array([0.0, 1.0]))
        for name, v, cap in (("v_start", v0, ends[0]), ("v_end", v1, ends[1])):
            if v > cap * (1.0 + 1e-12):
                return done(
                    Status.INFEASIBLE,
                    "not_solved",
                    f"{name} = {v:.6g} m/s exceeds speed_cap {cap:.6g} m/s there",
                )
        info["speed_cap"] = True
    rounds = 0
    t0 = time.perf_counter()
    table = PathTable.build(curve, grid, opts.check_factor, total)
    if a_lim is not None and opts.pre_refine:
        grid = _pre_refine(grid, table, v_lim, a_lim, opts)
        if grid.shape[0] != table.grid_index.shape[0]:
            table = PathTable.build(curve, grid, opts.check_factor, total)
    timings["geometry"] += time.perf_counter() - t0
    while True:
        t0 = time.perf_counter()
        if rounds:
            table = PathTable.build(curve, grid, opts.check_factor, total)
        for _ in range(4):
            merged = _merge_zero_intervals(grid, table, total)
            if merged is None:
                break
            grid = merged
            table = PathTable.build(curve, grid, opts.check_factor, total)
        cusps = _hidden_cusps(curve, table)
        if cusps.size and rounds < opts.max_refine:
            grid = np.unique(np.concatenate([grid, cusps]))
            table = PathTable.build(curve, grid, opts.check_factor, total)
        # two stops in a row: the vehicle must start and stop again between them,
        # which one interval of constant acceleration cannot do -- halve it
        # (two stops closer than 1e-9 L are one: the later is dropped)
        for _ in range(8):
            gi = table.grid_index
            st = table.stop[gi]
            pair = np.flatnonzero(st[:-1] & st[1:])
            if pair.size == 0:
                break
            close = np.diff(table.sigma[gi])[pair] <= 1e-9 * total
            if np.any(close):
                drop = np.minimum(pair[close] + 1, grid.shape[0] - 1)
                drop = np.where(drop == grid.shape[0] - 1, drop - 1, drop)
                keep = np.ones(grid.shape[0], dtype=bool)
                keep[drop] = False
                keep[0] = keep[-1] = True
                grid = grid[keep]
            else:
                grid = _split(grid, table, pair, np.full(pair.size, 2))
            table = PathTable.build(curve, grid, opts.check_factor, total)
        gi = table.grid_index
        if np.any(table.stop[gi][:-1] & table.stop[gi][1:]):
            k = int(np.flatnonzero(table.stop[gi][:-1] & table.stop[gi][1:])[0])
            return done(
                Status.SOLVER_ERROR,
                "not_solved",
                f"the path has no usable tangent or an unbounded curvature all along "
                f"{table.sigma[gi[k]]:.6g} .. {table.sigma[gi[k + 1]]:.6g} m: no profile can move there",
                grid_points=int(gi.shape[0]),
                refinements=rounds,
                info=info,
            )
        sig = table.sigma[gi] / total
        accel, xbound = stage_arrays(
            table.T[gi],
            table.K[gi] * total,
            table.kappa[gi] * total,
            table.stop[gi],
            table.K_left * total,
            table.kappa_left * total,
            v_lim=None if v_lim is None else v_lim / vel_ref,
            a_lim=None if a_lim is None else a_lim / acc_ref,
            model=opts.accel_model,
            faces=opts.faces,
            directions=opts.directions,
        )
        v_check: float | np.ndarray | None = None if v_lim is None else v_lim / vel_ref
        if opts.speed_cap is not None:
            cap = s_fac * _caps(opts, curve, table.s) / vel_ref
            v_check = cap if v_check is None else np.minimum(cap, v_check)
            xbound[:, 1] = np.minimum(xbound[:, 1], cap[gi] ** 2)
        x0, x1 = (v0 / vel_ref) ** 2, (v1 / vel_ref) ** 2
        if not table.stop[gi[0]]:
            xbound[0, 1] = max(xbound[0, 1], x0)
        if not table.stop[gi[-1]]:
            xbound[-1, 1] = max(xbound[-1, 1], x1)
        timings["geometry"] += time.perf_counter() - t0

        t0 = time.perf_counter()
        out = solve_profile(
            sig,
            accel,
            xbound,
            x0,
            x1,
            solver=opts.solver,
            interpolation=opts.discretization == "interpolation",
        )
        timings["solve"] += time.perf_counter() - t0
        n_grid = int(gi.shape[0])
        if out.status != "ok":
            where = ""
            if out.index >= 0:
                where = f" (at {table.sigma[gi[out.index]]:.6g} m of {total:.6g} m)"
            msg = out.message + where
            if out.status == "infeasible":
                msg = f"v_start = {v0:.6g} m/s, v_end = {v1:.6g} m/s: " + msg
            return done(
                Status(out.status),
                out.backend_status,
                msg,
                grid_points=n_grid,
                refinements=rounds,
                info=info,
            )
        assert out.x is not None and out.u is not None

        t0 = time.perf_counter()
        worst, fidx, spd, acc = _check(
            table,
            out.x,
            out.u,
            v_check,
            None if a_lim is None else a_lim / acc_ref,
            total,
        )
        info["max_speed"] = spd * vel_ref
        info["max_accel"] = None if a_lim is None else acc * acc_ref
        bad = np.flatnonzero(worst > 1.0 + opts.grid_tol)
        timings["check"] += time.perf_counter() - t0
        if bad.size == 0:
            break
        if rounds >= opts.max_refine or n_grid - 1 + bad.size > opts.max_points:
            i = int(bad[np.argmax(worst[bad])])
            return done(
                Status.SOLVER_ERROR,
                out.backend_status,
                f"grid refinement did not converge: between grid points the norms reach "
                f"{worst[i]:.4g} x the limits (near {table.sigma[fidx[i]]:.6g} m of {total:.6g} m) "
                f"after {rounds} rounds and {n_grid} grid points",
                grid_points=n_grid,
                refinements=rounds,
                info=info,
            )
        # the excess between grid points shrinks like the square of the spacing:
        # cut each failing interval into enough equal parts (at fine points)
        F = opts.check_factor
        parts = np.clip(np.ceil(1.25 * np.sqrt((worst[bad] - 1.0) / opts.grid_tol)), 2, F).astype(
            int
        )
        grid = _split(grid, table, bad, parts)
        rounds += 1

    try:
        traj = TimedTrajectory(table, out.x * vel_ref**2, out.u * acc_ref, total)
    except ValueError as exc:  # a profile at rest at both ends of an interval
        return done(
            Status.SOLVER_ERROR,
            out.backend_status,
            f"the profile has no finite duration: {exc}",
            grid_points=n_grid,
            refinements=rounds,
            info=info,
        )
    if not opts.sample:
        return done(
            Status.OK,
            out.backend_status,
            note,
            trajectory=traj,
            grid_points=n_grid,
            refinements=rounds,
            info=info,
        )
    t0 = time.perf_counter()
    counts = np.full(traj.path_accel.shape[0], opts.samples_per_interval)
    # rounding: a Hermite p'' carries ~ 6 * 64 ulp(|x|) / h^2 of position rounding;
    # steps below h_floor would add more than 1e-3 a_max of it, so counts stop there
    ulp = 64.0 * float(np.spacing(max(xmax, 1e-300)))
    h_floor = math.sqrt(6.0 * ulp / (1e-3 * a_max)) if a_max is not None else 0.0
    dt_grid = np.diff(traj.grid_times)
    while True:
        sampled, piece_k = traj._samples(counts)
        sp, ac, err = hermite_pieces(sampled)
        bad_piece = np.zeros(sp.shape[0], dtype=bool)
        if v_max is not None:
            bad_piece |= sp > v_max
        if a_max is not None:
            bad_piece |= ac > a_max
            bad_sample = err > _STORED_ACCEL_RTOL * a_max
            bad_piece |= bad_sample[:-1] | bad_sample[1:]
        good = not np.any(bad_piece)
        grow = np.unique(piece_k[bad_piece])
        grow = grow[
            (counts[grow] < _MAX_SAMPLES_PER_INTERVAL)
            & (dt_grid[grow] / counts[grow] > 2.0 * h_floor)
        ]
        if good or grow.size == 0:
            break
        # the Hermite error shrinks like the square of the step: grow the counts so
        excess = np.ones(counts.shape[0])
        if a_max is not None:
            np.maximum.at(
                excess, piece_k, np.maximum(err[:-1], err[1:]) / (_STORED_ACCEL_RTOL * a_max)
            )
        factor = np.clip(np.ceil(1.25 * np.sqrt(excess[grow])), 2, 8).astype(int)
        counts[grow] = np.minimum(counts[grow] * factor, _MAX_SAMPLES_PER_INTERVAL)
    sp, ac, err = float(sp.max()), float(ac.max()), float(err.max())
    per = int(counts.max())
    timings["sample"] += time.perf_counter() - t0
    info["samples"] = len(sampled)
    info["max_samples_per_interval"] = per
    info["hermite_max_speed"] = sp
    info["hermite_max_accel"] = ac
    info["hermite_stored_accel_error"] = err
    if not good:
        return done(
            Status.SOLVER_ERROR,
            out.backend_status,
            f"the Hermite samples of the profile break a limit with up to {per} samples per interval: "
            f"speed bound {sp:.6g}, acceleration {ac:.6g}, stored-acceleration error {err:.3g}",
            grid_points=n_grid,
            refinements=rounds,
            info=info,
        )
    return done(
        Status.OK,
        out.backend_status,
        note,
        trajectory=traj,
        sampled=sampled,
        grid_points=n_grid,
        refinements=rounds,
        info=info,
    )
