"""``casadi`` smoother: an NLP over the cubic B-spline control points, solved by IPOPT.

The curve is a clamped cubic B-spline ``c(s) = sum_i N_i(s) P_i``,
``s in [0, 1]``, with ``n`` control points (start and goal fixed).  The NLP,
built once per size with CasADi (:mod:`trajopt.smoothing._casadi_build`) and
solved by the IPOPT shipped in casadi, is

.. math::

    \\min_P\\; w_{len} \\int_0^1 |c'| ds + w_{legs} (n - 1) \\sum_i |P_{i+1} - P_i|^2
           + w_{smooth} \\int_0^1 |c''|^2 ds

subject to, at every constraint point ``s_k`` (``m`` per knot span plus the
refinement points):

- clearance: ``ell_beta(c(s_k)) >= (R + margin)(1 + clearance_buffer)`` for
  the ``K`` obstacles nearest to ``c(s_k)`` (broad phase on the current
  iterate), ``ell_beta`` a smooth *lower bound* of the signed distance
  (:mod:`trajopt.smoothing.obstacle_bounds`: exact for spheres and circles,
  the max of face planes for boxes and polytopes, side and caps for
  cylinders, smoothed by a log-sum-exp that loses at most
  ``smooth_loss (R + margin)``);
- pitch: ``tan^2(p) |c'_{xy}|^2 - c_z'^2 >= 0``;
- curvature: ``|c' x c''|^2 <= kappa^2 |c'|^6`` with ``kappa = 1 / r_min``;

and, for every ``s`` by the convex-hull property, on the control points:
the workspace box and the (open) altitude band as variable bounds, and the
turn between successive control-polygon legs ``<= max_turn_deg``.  Pitch
and curvature use the limits shrunk by ``limit_buffer``.

Certificate-guided refinement: the solved curve is certified
(:func:`trajopt.certify`); where a limit fails between constraint points,
points are added there (the certificate's worst points and the local worst
points of a dense scan) and the NLP is solved again from the last iterate,
at most ``refine_rounds`` times.  The structure does not change: the
refinement fills ``extra_per_span`` spare slots per span whose rows are parameters, so
the rounds reuse the same build.

Moving obstacles are placed at the time the vehicle reaches each constraint
point at cruise speed along the current iterate (frozen during one solve,
updated every round); the certificate checks the result in space-time.

Initial guess (``init``): the control points spread along the pruned
polyline (default), or the ``osqp`` smoother's certified curve, a C2
piecewise cubic that is exactly a cubic B-spline on its breakpoints
(:func:`_osqp_guess`: the NLP then uses those knots, with knots inserted up
to a multiple of 4 control points); the polyline guess when osqp has no
certified curve, and once more from the polyline when the warm-started solves
do not certify (``init_fallback``).

IPOPT's "Solve_Succeeded" is never trusted: the status is ``ok`` only when
the certificate of the returned curve holds.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.core.errors import InvalidParameterError
from trajopt.core.status import Status
from trajopt.smoothing.result import BackendOutput

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.certificate import Certificate
    from trajopt.core.curve import BSplineCurve
    from trajopt.smoothing._casadi_build import Model
    from trajopt.smoothing.problem import SmoothProblem

__all__ = ["CasadiOptions", "smooth_casadi"]

#: IPOPT statuses that report infeasibility.
_INFEASIBLE = ("Infeasible_Problem_Detected",)
#: IPOPT statuses of a solve that ended at a (local) solution.
_SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: IPOPT statuses of an iteration or time cap.
_CAPPED = ("Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded", "Maximum_WallTime_Exceeded")
#: Initial guesses of the first solve.
_INITS = ("polyline", "osqp")


def _fail(field: str, rule: str, value: Any) -> InvalidParameterError:
    return InvalidParameterError(f"casadi.{field}: {rule}, got {value!r}")


@dataclass(frozen=True)
class CasadiOptions:
    """Options of the ``casadi`` smoother.

    Attributes
    ----------
    n_control : int or None
        Number of control points; ``None`` = the rule
        ``clip(control_per_segment * (waypoints - 1) + 4, min_control, max_control)``.
    control_per_segment, min_control, max_control : int
        The rule's factors (defaults 4, 12, 32).
    points_per_span : int or None
        Regular constraint points per knot span ``m``; ``None`` = the rule
        ``clip(ceil(L / ((n - 3) 2 (R + margin))), 4, 8)`` (about one point per
        two clearances of arc, at least 4).
    extra_per_span : int
        Spare constraint-point slots per knot span for the refinement
        (default 3): inactive until the refinement places a point there.
    obstacles_per_point : int
        Obstacle slots per constraint point ``K`` (default 3), the nearest ones.
    planes_per_slot : int
        Planes per obstacle slot (default 6: every face of a box); a polytope
        with more faces keeps, per constraint point and round, the faces of
        largest plane distance at the current iterate (still a lower bound).
    refine_rounds : int
        Re-solves after the first one when the certificate fails (default 5).
    max_iter : int
        IPOPT iteration cap per solve (default 200).
    tol, constr_tol : float
        IPOPT ``tol`` and ``constr_viol_tol`` (defaults 1e-5, 1e-8) (normalised units: lengths
        divided by the polyline length).
    w_length, w_legs, w_smooth : float
        Objective weights (defaults 1, 0.1, 1e-4), in normalised units.
    clearance_buffer : float
        Required clearance ``(R + margin)(1 + clearance_buffer)`` at the
        constraint points (default 0.01).
    limit_buffer : float
        Pitch and curvature limits used as ``limit (1 - limit_buffer)``
        (default 0.01).
    smooth_loss : float
        The log-sum-exp smoothing of the distance bound loses at most this
        fraction of ``R + margin`` (default 0.01).
    knot_spacing : tuple of float or None
        Relative widths of the ``n - 3`` knot spans; ``None`` = uniform.
    cold_retry : bool
        When a refinement round's solve fails (iteration cap, restoration failure),
        solve the same round once more from the last solved curve with zero multipliers
        instead of going on from the failed iterate (default True).
    ipopt_options : dict or tuple of (name, value) pairs
        Extra IPOPT options (``{"mu_strategy": "monotone"}``); part of the
        cache key.
    init : str
        Initial guess of the first solve: ``"polyline"`` (default: control points
        spread along the pruned polyline by arc length) or ``"osqp"`` (the
        ``osqp`` smoother's curve for the same path: the NLP then takes osqp's
        breakpoints as its knots, with knots inserted up to a multiple of 4
        control points and at least ``min_control``, so the least-squares fit
        :func:`_fit_controls` is exact for its C2 curve; ``n_control`` and
        ``knot_spacing`` are refused with it, and ``max_control`` applies to
        the polyline solve of the fallback only; its time is part of the
        call, ``timings["init"]``; when osqp returns no certified curve the
        polyline guess is used and ``info["init"]`` says so).
    init_fallback : bool
        With ``init="osqp"``: when the warm-started solves end without a
        certified curve, solve once more from the polyline guess (default True).
    """

    n_control: int | None = None
    control_per_segment: int = 4
    min_control: int = 12
    max_control: int = 32
    points_per_span: int | None = None
    extra_per_span: int = 3
    obstacles_per_point: int = 3
    planes_per_slot: int = 6
    refine_rounds: int = 5
    max_iter: int = 200
    tol: float = 1e-5
    constr_tol: float = 1e-8
    w_length: float = 1.0
    w_legs: float = 0.1
    w_smooth: float = 1e-4
    clearance_buffer: float = 0.01
    limit_buffer: float = 0.01
    smooth_loss: float = 0.01
    knot_spacing: tuple[float, ...] | None = None
    cold_retry: bool = True
    ipopt_options: Any = ()
    init: str = "polyline"
    init_fallback: bool = True

    def __post_init__(self) -> None:
        def integer(name: str, lo: int) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise _fail(name, f"must be an integer >= {lo}", v)

        if self.n_control is not None:
            integer("n_control", 5)
        if self.points_per_span is not None:
            integer("points_per_span", 1)
        for name, lo in (
            ("control_per_segment", 1), ("min_control", 5), ("max_control", 5),
            ("extra_per_span", 0), ("obstacles_per_point", 1),
            ("refine_rounds", 0), ("max_iter", 1), ("planes_per_slot", 2),
        ):  # fmt: skip
            integer(name, lo)
        if self.max_control < self.min_control:
            raise _fail(
                "max_control", f"must be >= min_control ({self.min_control})", self.max_control
            )
        for name in ("tol", "constr_tol"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise _fail(name, "must be a finite number > 0", v)
        for name in ("w_length", "w_legs", "w_smooth", "clearance_buffer", "limit_buffer"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise _fail(name, "must be a finite number >= 0", v)
        if self.w_length + self.w_legs + self.w_smooth <= 0:
            raise _fail("w_length", "w_length + w_legs + w_smooth must be > 0", self.w_length)
        if self.limit_buffer >= 1:
            raise _fail("limit_buffer", "must be < 1", self.limit_buffer)
        v = self.smooth_loss
        if not isinstance(v, (int, float)) or not (0 < v < 1):
            raise _fail("smooth_loss", "must be in (0, 1)", v)
        if self.knot_spacing is not None:
            ks = np.asarray(self.knot_spacing, dtype=float)
            if ks.ndim != 1 or ks.size < 2 or not np.all(np.isfinite(ks)) or np.any(ks <= 0):
                raise _fail(
                    "knot_spacing", "must be a list of >= 2 finite widths > 0", self.knot_spacing
                )
            if self.n_control is not None and ks.size != self.n_control - 3:
                raise _fail(
                    "knot_spacing",
                    f"must have n_control - 3 = {self.n_control - 3} widths",
                    ks.size,
                )
            object.__setattr__(self, "knot_spacing", tuple(float(x) for x in ks))

        for name in ("cold_retry", "init_fallback"):
            if not isinstance(getattr(self, name), bool):
                raise _fail(name, "must be True or False", getattr(self, name))
        if self.init not in _INITS:
            raise _fail("init", f"must be one of {', '.join(_INITS)}", self.init)
        if self.init == "osqp":  # the knots are osqp's: a size given here would be ignored
            for name in ("n_control", "knot_spacing"):
                if getattr(self, name) is not None:
                    raise _fail(
                        name,
                        "applies to init='polyline' only (init='osqp' takes osqp's knots)",
                        getattr(self, name),
                    )
        raw = self.ipopt_options
        items = raw.items() if isinstance(raw, dict) else raw
        try:
            pairs = tuple(sorted((str(k), v) for k, v in items))
        except (TypeError, ValueError):
            raise _fail("ipopt_options", "must be a dict of IPOPT options", raw) from None
        for k, v in pairs:
            if not isinstance(v, (str, int, float)) or isinstance(v, bool):
                raise _fail(f"ipopt_options.{k}", "must be a string or a number", v)
        object.__setattr__(self, "ipopt_options", pairs)

    def control_count(self, n_waypoints: int) -> int:
        """The number of control points for a polyline of ``n_waypoints`` points."""
        if self.knot_spacing is not None:
            return len(self.knot_spacing) + 3
        if self.n_control is not None:
            return int(self.n_control)
        n = self.control_per_segment * (n_waypoints - 1) + 4
        return int(min(max(n, self.min_control), self.max_control))


# ---------------------------------------------------------------------------------------------
# knots, basis rows, initial guess
# ---------------------------------------------------------------------------------------------
def _knots(n: int, spacing: tuple[float, ...] | None) -> np.ndarray:
    """Clamped cubic knots over [0, 1] for ``n`` control points (uniform or given span widths)."""
    if spacing is None:
        inner = np.linspace(0.0, 1.0, n - 2)
    else:
        w = np.asarray(spacing, float)
        inner = np.concatenate([[0.0], np.cumsum(w) / w.sum()])
        inner[-1] = 1.0
    return np.concatenate([[0.0, 0.0, 0.0], inner, [1.0, 1.0, 1.0]])


def _basis(knots: np.ndarray, s: np.ndarray, order: int) -> np.ndarray:
    """Dense basis matrix ``B[k, i] = d^r N_i / ds^r (s_k)``, shape (len(s), n).

    :func:`trajopt.core.bspline_ops.basis_matrix`; the knots span [0, 1], so
    the knot parameter is ``s``.
    """
    from trajopt.core.bspline_ops import basis_matrix

    return np.asarray(basis_matrix(knots, 3, np.clip(s, 0.0, 1.0), order))


def _span_of(knots: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Index ``j`` of the span holding each ``s`` (its controls are ``j .. j + 3``)."""
    n = knots.size - 4
    j = np.searchsorted(knots, s, side="right") - 4
    return np.clip(j, 0, n - 4)


def _polyline_at(w: np.ndarray, frac: np.ndarray) -> np.ndarray:
    seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()
    return np.stack([np.interp(frac, cum, w[:, k]) for k in range(w.shape[1])], axis=1)


def _initial_controls(w: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """Control points spread along the polyline by arc length at the Greville abscissae."""
    n = knots.size - 4
    greville = np.array([knots[i + 1 : i + 4].mean() for i in range(n)])
    p = _polyline_at(w, greville)
    p[0], p[-1] = w[0], w[-1]
    return p


def _fit_controls(
    curve: Any,
    knots: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    per_span: int = 8,
    by_arc: bool = False,
) -> np.ndarray:
    """Control points of the clamped cubic spline on ``knots`` nearest to ``curve`` (m).

    ``curve`` (any curve over ``[0, 1]``, e.g. the ``osqp`` smoother's
    piecewise Bezier) is sampled at ``y_k = curve(u_k)``, ``per_span`` points per
    knot span: ``u_k = s_k`` (the spline keeps the curve's parameter: exact when
    ``curve`` is a C2 piecewise cubic whose breakpoints are among the knots), or
    with ``by_arc`` ``sigma(u_k) = s_k``, ``sigma`` the normalised arc length
    (a fit of about constant speed).  The interior control points solve

    .. math:: \\min_P \\sum_k |\\sum_i N_i(s_k) P_i - y_k|^2,
              \\quad P_0 = \\text{start},\\ P_{n-1} = \\text{goal}.

    Returns an array of shape (n, d).
    """
    inner_knots = np.unique(knots[3:-3])
    frac = (np.arange(per_span) + 0.5) / per_span
    s_fit = (inner_knots[:-1, None] + np.diff(inner_knots)[:, None] * frac).ravel()
    u_fit = s_fit
    if by_arc:
        u = np.linspace(0.0, 1.0, 64 * inner_knots.size + 1)
        pts = np.asarray(curve(u), float)
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        if cum[-1] > 0:
            u_fit = np.interp(s_fit * cum[-1], cum, u)
    y = np.asarray(curve(u_fit), float)
    b = _basis(knots, s_fit, 0)
    rhs = y - np.outer(b[:, 0], start) - np.outer(b[:, -1], goal)
    inner, *_ = np.linalg.lstsq(b[:, 1:-1], rhs, rcond=None)
    return np.vstack([start, inner, goal])


def _osqp_guess(
    problem: SmoothProblem, opts: CasadiOptions
) -> tuple[np.ndarray | None, np.ndarray | None, str]:
    """The ``osqp`` smoother's certified curve for ``problem`` as a clamped cubic B-spline.

    osqp's curve is a C2 piecewise cubic Bezier on breakpoints ``b``, that is
    a cubic B-spline on the knots ``b`` (simple interior knots).  Knots are
    inserted at the midpoints of the widest spans until the control count is
    a multiple of 4 and at least ``min_control`` (so that few sizes are
    built), and the control points are fitted exactly
    (:func:`_fit_controls`).  Returns the control points (m), the knots and
    ``"osqp"``, or ``None, None`` and why not (``"polyline (osqp: <status>)"``)
    when osqp has no certified curve.
    """
    from trajopt.smoothing.osqp_sqp import OsqpOptions, smooth_osqp

    out = smooth_osqp(problem, OsqpOptions())
    if out.curve is None or Status(out.status) is not Status.OK:
        return None, None, f"polyline (osqp: {Status(out.status).value})"
    breaks = np.asarray(out.curve.breaks, float)
    n = breaks.size + 2
    target = max(opts.min_control, 4 * math.ceil(n / 4))
    while breaks.size + 2 < target:
        j = int(np.argmax(np.diff(breaks)))
        breaks = np.insert(breaks, j + 1, 0.5 * (breaks[j] + breaks[j + 1]))
    knots = np.concatenate([[0.0, 0.0, 0.0], breaks, [1.0, 1.0, 1.0]])
    w = problem.waypoints
    ctrl = _fit_controls(out.curve, knots, np.asarray(w[0]), np.asarray(w[-1]))
    return ctrl, knots, "osqp"


# ---------------------------------------------------------------------------------------------
# the solve
# ---------------------------------------------------------------------------------------------
@dataclass
class _Setup:
    """Data of one problem that stays fixed over the refinement rounds."""

    problem: SmoothProblem
    options: CasadiOptions
    model: Model
    knots: np.ndarray
    origin: np.ndarray
    scale: float
    s_grid: np.ndarray
    span_grid: np.ndarray
    active: np.ndarray
    shapes: list[Any]
    beta: float
    clr: float
    m_regular: int = 4
    last_near: np.ndarray | None = None


def _grid(knots: np.ndarray, m: int, e: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Constraint points: ``m`` regular ones per span (active) and ``e`` spare ones (inactive).

    Returns ``s``, the span of each point and the active mask; the last point is ``s = 1``.
    """
    n = knots.size - 4
    s, span, active = [], [], []
    for j in range(n - 3):
        a, b = knots[j + 3], knots[j + 4]
        for i in range(m):
            s.append(a + (b - a) * i / m)
            span.append(j)
            active.append(True)
        for _ in range(e):
            s.append(0.5 * (a + b))
            span.append(j)
            active.append(False)
    s.append(1.0)
    span.append(n - 4)
    active.append(True)
    return np.array(s), np.array(span), np.array(active)


def _times(curve: BSplineCurve, s: np.ndarray, cruise: float | None) -> np.ndarray:
    """Time (s) at which the vehicle reaches each ``s`` at cruise speed along ``curve``."""
    if not cruise:
        return np.zeros_like(s)
    fine = np.linspace(0.0, 1.0, 2001)
    pts = curve(fine)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return np.interp(s, fine, cum) / float(cruise)


def _param_vector(st: _Setup, ctrl: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parameters ``p`` and the constraint bounds ``lbg, ubg`` for the current iterate ``ctrl`` (m)."""
    from trajopt.core.curve import BSplineCurve
    from trajopt.smoothing._casadi_build import N_GAUSS, SCALARS
    from trajopt.smoothing.obstacle_bounds import select_near, slot_row

    model, key, opts, problem = st.model, st.model.key, st.options, st.problem
    n, K, F = key.n, key.k, key.planes
    knots, L = st.knots, st.scale
    p = np.zeros(model.n_params)

    def put(name: str, value: np.ndarray) -> None:
        sl, shape = model.params[name]
        p[sl] = np.asarray(value, float).reshape(shape).ravel()

    ng = key.n_grid
    for r in range(3):
        full = _basis(knots, st.s_grid, r)
        put(f"W{r}g", np.stack([full[i, j : j + 4] for i, j in enumerate(st.span_grid)]))
    # length quadrature and smoothness
    gx, gw = np.polynomial.legendre.leggauss(N_GAUSS)
    sq, wq, spans = [], [], []
    for j in range(n - 3):
        a, b = knots[j + 3], knots[j + 4]
        sq.extend(a + (b - a) * (gx + 1) / 2)
        wq.extend((b - a) / 2 * gw)
        spans.extend([j] * N_GAUSS)
    sq_a = np.array(sq)
    b1 = _basis(knots, sq_a, 1)
    put("G1", np.stack([b1[i, j : j + 4] for i, j in enumerate(spans)]))
    put("wq", np.array(wq))
    b2 = _basis(knots, sq_a, 2)
    put("Q", (b2 * np.array(wq)[:, None]).T @ b2)
    # obstacle slots on the current iterate (broad phase)
    curve = BSplineCurve(ctrl, degree=3, knots=knots)
    pts = curve(st.s_grid)
    times = _times(curve, st.s_grid, problem.scene.vehicle.cruise_speed)
    reach = st.clr * 2.0 + 0.05 * L
    near = select_near(st.shapes, pts, times, reach, K)
    near[~st.active] = -1
    st.last_near = near
    rows = np.zeros((ng * K, key.slot))
    lbg = np.full(model.n_g, -np.inf)
    ubg = np.full(model.n_g, np.inf)
    clr_rows = model.blocks["clearance"]
    need = st.clr * (1.0 + opts.clearance_buffer) / L
    empty = slot_row(None, 0.0, st.origin, L, st.beta, F)
    for i in range(ng):
        for k in range(K):
            idx = int(near[i, k])
            if idx < 0:
                rows[i * K + k] = empty
                continue
            shape = st.shapes[idx]
            rows[i * K + k] = slot_row(shape, float(times[i]), st.origin, L, st.beta, F, pts[i])
            lbg[clr_rows.start + i * K + k] = need
    put("SLg", rows)
    pitch = problem.max_pitch_rad
    tan2 = 0.0
    if "max_pitch_deg" in model.blocks and pitch is not None:
        tan2 = math.tan(pitch * (1.0 - opts.limit_buffer)) ** 2
        lbg[model.blocks["max_pitch_deg"]][st.active] = 0.0
    invk2 = 0.0
    if math.isfinite(problem.max_curvature):
        kappa = problem.max_curvature * L * (1.0 - opts.limit_buffer)
        invk2 = 1.0 / kappa**2
        lbg[model.blocks["max_curvature"]][st.active] = 0.0
    cos_turn = -1.0
    if problem.max_turn_rad is not None:
        cos_turn = math.cos(problem.max_turn_rad)
        lbg[model.blocks["max_turn_deg"]] = 0.0
    scalars = {
        "beta": st.beta, "tan2": tan2, "invk2": invk2, "cos_turn": cos_turn,
        "w_len": opts.w_length, "w_legs": opts.w_legs, "w_smooth": opts.w_smooth,
    }  # fmt: skip
    put("scalars", np.array([scalars[k] for k in SCALARS]))
    return p, lbg, ubg


def _bounds(st: _Setup) -> tuple[np.ndarray, np.ndarray]:
    """``lbx, ubx``: workspace box and altitude band on every control point, endpoints fixed."""
    scene, key = st.problem.scene, st.model.key
    n, d, L, o = key.n, key.dim, st.scale, st.origin
    lo = (np.asarray(scene.bounds_min, float) - o) / L
    hi = (np.asarray(scene.bounds_max, float) - o) / L
    lbx = np.tile(lo, (n, 1))
    ubx = np.tile(hi, (n, 1))
    if d == 3 and scene.altitude is not None:
        z0, z1 = (float(z) for z in scene.altitude)
        delta = 1e-6 * (z1 - z0)  # the band is open
        lbx[:, 2] = np.maximum(lbx[:, 2], (z0 + delta - o[2]) / L)
        ubx[:, 2] = np.minimum(ubx[:, 2], (z1 - delta - o[2]) / L)
    w = st.problem.waypoints
    for i, pt in ((0, w[0]), (n - 1, w[-1])):
        lbx[i] = ubx[i] = (pt - o) / L
    return lbx.ravel(), ubx.ravel()


def _curve(st: _Setup, x: np.ndarray) -> tuple[BSplineCurve, np.ndarray]:
    from trajopt.core.curve import BSplineCurve

    key = st.model.key
    ctrl = np.asarray(x, float).reshape(key.n, key.dim) * st.scale + st.origin
    w = st.problem.waypoints
    ctrl[0], ctrl[-1] = w[0], w[-1]
    return BSplineCurve(ctrl, degree=3, knots=st.knots), ctrl


def _most_violated(st: _Setup, x: np.ndarray, p: np.ndarray, lbg: np.ndarray) -> tuple[str, float]:
    """The limit whose constraints the iterate breaks most (relative), and that amount."""
    g = np.asarray(st.model.g_fun(x, p)).ravel()
    worst, amount = "", 0.0
    for name, sl in st.model.blocks.items():
        lo = lbg[sl]
        live = np.isfinite(lo)
        if not np.any(live):
            continue
        viol = float(np.max(np.maximum(lo[live] - g[sl][live], 0.0)))
        if name == "clearance":
            viol /= max(st.clr / st.scale, 1e-12)
        if viol > amount:
            worst, amount = name, viol
    return worst, amount


def _refine_points(st: _Setup, curve: BSplineCurve, cert: Certificate) -> int:
    """Activate spare constraint points where the certificate (or a dense scan) finds a limit broken.

    Candidates: the certificate's worst point of every violated limit, and the
    worst sample of every run of violating samples of a dense scan (16 per
    grid interval, of the limits the certificate found broken: reference
    clearance, curvature, pitch).  Each goes to a free spare slot of its knot
    span; when the span has none, the spare point nearest to it (not placed
    in this round) moves there.  Returns the number of points placed.
    """
    from trajopt.world.reference import min_signed_distance

    key, problem = st.model.key, st.problem
    cand: list[tuple[float, float]] = []  # (badness, s)
    broken = {v.limit for v in cert.violation_details}
    for v in cert.violation_details:
        where = v.where or {}
        if where.get("param") is not None:
            cand.append((math.inf, float(where["param"])))
    fine = np.linspace(0.0, 1.0, 16 * (key.n - 3) * key.m + 1)
    bad = np.zeros(fine.size)
    scene = problem.scene
    if scene.obstacles and "clearance" in broken:
        pts = curve(fine)
        t = _times(curve, fine, scene.vehicle.cruise_speed)
        dist, _ = min_signed_distance(scene.obstacles, pts, t)
        bad = np.maximum(bad, (problem.clearance - dist) / max(problem.clearance, 1e-12))
    d1, d2 = curve(fine, 1), curve(fine, 2)
    sp = np.linalg.norm(d1, axis=1)
    if d1.shape[1] == 2:
        crn = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    else:
        crn = np.linalg.norm(np.cross(d1, d2), axis=1)
    if math.isfinite(problem.max_curvature) and "max_curvature" in broken:
        kappa = crn / np.maximum(sp, 1e-300) ** 3
        bad = np.maximum(bad, kappa / problem.max_curvature - 1.0)
    if problem.max_pitch_rad is not None and "max_pitch_deg" in broken:
        pitch = np.arctan2(np.abs(d1[:, 2]), np.linalg.norm(d1[:, :2], axis=1))
        bad = np.maximum(bad, pitch / problem.max_pitch_rad - 1.0)
    idx = np.flatnonzero(bad > 0.0)
    if idx.size:
        breaks = np.flatnonzero(np.diff(idx) > 1) + 1
        for run in np.split(idx, breaks):
            i = int(run[np.argmax(bad[run])])
            cand.append((float(bad[i]), float(fine[i])))
    cand.sort(key=lambda c: -c[0])
    added = 0
    # first the worst point of every candidate, then its neighbours at +-h/4 (h the regular
    # spacing of its span) while spare slots remain
    primary = [s0 for _, s0 in cand]
    secondary = []
    for s0 in primary:
        j0 = int(_span_of(st.knots, np.array([min(max(s0, 0.0), 1.0)]))[0])
        h = (st.knots[j0 + 4] - st.knots[j0 + 3]) / st.m_regular
        secondary.extend([s0 - h / 4, s0 + h / 4])
    placed: set[int] = set()
    for s in primary + secondary:
        if not 0.0 < s < 1.0:
            continue
        j = int(_span_of(st.knots, np.array([s]))[0])
        h = (st.knots[j + 4] - st.knots[j + 3]) / st.m_regular
        if np.min(np.abs(st.s_grid[st.active] - s)) < h / 8:
            continue  # a constraint point is already there
        # the span's spare slots (the last span also holds s = 1, after them)
        spare = np.flatnonzero(st.span_grid == j)[
            st.m_regular : st.m_regular + st.options.extra_per_span
        ]
        free = [i for i in spare if not st.active[i]]
        if free:
            slot = free[0]
        else:  # all spares of the span in use: move the nearest one not placed in this round
            movable = [i for i in spare if i not in placed]
            if not movable:
                continue
            slot = min(movable, key=lambda i: abs(st.s_grid[i] - s))
        st.s_grid[slot] = s
        st.active[slot] = True
        placed.add(int(slot))
        added += 1
    return added


def _prepare(
    problem: SmoothProblem, opts: CasadiOptions, knots: np.ndarray | None = None
) -> tuple[_Setup, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """The model (cached), the fixed data, the initial control points (m) and iterate, ``lbx, ubx``.

    ``knots``: the spline's knots (default: ``n_control`` and ``knot_spacing`` of ``opts``).
    """
    from trajopt.smoothing._casadi_build import ModelKey, get_model
    from trajopt.smoothing.obstacle_bounds import shape_of

    w = problem.waypoints
    scene = problem.scene
    if knots is None:
        knots = _knots(opts.control_count(len(w)), opts.knot_spacing)
    n = knots.size - 4
    shapes = [shape_of(ob) for ob in scene.obstacles]
    m_regular = opts.points_per_span
    if m_regular is None:
        arc = problem.length / (n - 3)
        m_regular = int(np.clip(math.ceil(arc / (2.0 * max(problem.clearance, 1e-9))), 4, 8))
    max_planes = max((s.n_planes for s in shapes), default=0)
    planes = 0 if max_planes == 0 else int(2 ** math.ceil(math.log2(max(max_planes, 2))))
    planes = min(planes, opts.planes_per_slot)
    key = ModelKey(
        dim=problem.dim,
        n=n,
        m=m_regular + opts.extra_per_span,
        extra=0,
        k=opts.obstacles_per_point if shapes else 1,
        planes=planes,
        max_iter=opts.max_iter,
        tol=float(opts.tol),
        constr_tol=float(opts.constr_tol),
        ipopt=opts.ipopt_options,
    )
    t0 = time.perf_counter()
    model, built = get_model(key)
    build_s = time.perf_counter() - t0 if built else 0.0
    scale = max(problem.length, 1e-9)
    clr = problem.clearance
    clr_n = max(clr, 1e-3 * scale) / scale
    beta = math.log(1 + max(planes, 1)) / (opts.smooth_loss * clr_n)
    s_grid, span_grid, active = _grid(knots, m_regular, opts.extra_per_span)
    st = _Setup(
        problem=problem, options=opts, model=model, knots=knots, origin=np.array(w[0], float),
        scale=scale, s_grid=s_grid, span_grid=span_grid, active=active, shapes=shapes, beta=beta, clr=clr,
        m_regular=m_regular,
    )  # fmt: skip
    ctrl = _initial_controls(w, knots)
    x = ((ctrl - st.origin) / scale).ravel()
    lbx, ubx = _bounds(st)
    x = np.clip(x, lbx, ubx)
    return st, ctrl, x, lbx, ubx, build_s


def smooth_casadi(problem: SmoothProblem, options: CasadiOptions) -> BackendOutput:
    """Smooth ``problem`` with the CasADi/IPOPT NLP (see the module docstring).

    Parameters
    ----------
    problem : SmoothProblem
    options : CasadiOptions

    Returns
    -------
    BackendOutput
        ``ok`` only with a curve whose certificate (in ``certificate``,
        computed by :func:`trajopt.certify` on exactly that curve) holds;
        ``infeasible`` when IPOPT reports infeasibility, ``timeout`` when it
        stops at ``max_iter`` with an uncertified iterate, ``solver_error``
        otherwise (no curve for the last two without one to show; the message
        names the limit the iterate breaks most).  ``backend_status`` is
        IPOPT's raw return status of the last solve; ``timings`` has
        ``build`` (0 when the build was cached), ``init`` (the osqp smoother's
        call with ``init="osqp"``, else 0), ``setup``, ``solve`` and
        ``certify_rounds`` (s); ``iterations`` the IPOPT iterations of all solves;
        ``info`` the sizes, rounds and per-round statuses, and ``init``: the
        guess used (``"polyline"``, ``"osqp"``, ``"polyline (osqp: <status>)"``
        or ``"osqp, then polyline"``).
    """
    t_start = time.perf_counter()
    opts = options
    init = "polyline"
    guess = knots = None
    t_init = 0.0
    if opts.init == "osqp":
        guess, knots, init = _osqp_guess(problem, opts)
        t_init = time.perf_counter() - t_start
    st, ctrl, x, lbx, ubx, build_s = _prepare(problem, opts, knots)
    timings = {"build": build_s, "init": t_init, "setup": 0.0, "solve": 0.0, "certify_rounds": 0.0}
    rounds: list[dict[str, Any]] = []
    if guess is not None:
        ctrl = guess
        x = np.clip(((ctrl - st.origin) / st.scale).ravel(), lbx, ubx)
    timings["setup"] += time.perf_counter() - t_start - build_s - t_init
    out = _solve_rounds(st, ctrl, x, lbx, ubx, timings, rounds, 0)
    certified = out.certificate is not None and out.certificate.ok
    if init == "osqp" and opts.init_fallback and not certified:
        # the warm-started solves did not certify: the polyline guess, from scratch
        t1 = time.perf_counter()
        st, ctrl, x, lbx, ubx, _ = _prepare(problem, opts)
        timings["setup"] += time.perf_counter() - t1
        for r in rounds:
            r["init"] = "osqp"
        out = _solve_rounds(st, ctrl, x, lbx, ubx, timings, rounds, out.iterations)
        init = "osqp, then polyline"
    out.info["init"] = init
    return out


def _solve_rounds(
    st: _Setup,
    ctrl: np.ndarray,
    x: np.ndarray,
    lbx: np.ndarray,
    ubx: np.ndarray,
    timings: dict[str, float],
    rounds: list[dict[str, Any]],
    iterations: int,
) -> BackendOutput:
    """The first solve from ``x`` and the refinement rounds (see :func:`smooth_casadi`).

    ``timings`` and ``rounds`` are added to; ``iterations`` counts those before.
    """
    from trajopt.certificate import certify

    opts, problem = st.options, st.problem
    scene = problem.scene
    status_raw = ""
    cert = None
    curve = None
    pvec = lbg = None
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None
    lbg_prev: np.ndarray | None = None
    for rnd in range(opts.refine_rounds + 1):
        t1 = time.perf_counter()
        prev_near, prev_lbg = st.last_near, lbg_prev
        pvec, lbg, ubg = _param_vector(st, ctrl)
        if lam_g is not None and prev_near is not None:
            # warm start: keep the multipliers of the rows that mean the same as before
            same = np.isfinite(lbg) & (lbg == prev_lbg)
            clr_rows = st.model.blocks["clearance"]
            same[clr_rows] &= (st.last_near.ravel() == prev_near.ravel()) & (prev_near.ravel() >= 0)
            lam_g = np.where(same, lam_g, 0.0)
        else:
            lam_g = np.zeros(st.model.n_g)
            lam_x = np.zeros(x.size)
        lbg_prev = lbg
        t2 = time.perf_counter()
        solver = st.model.solver
        sol = solver(x0=x, p=pvec, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_x0=lam_x, lam_g0=lam_g)
        stats = solver.stats()
        status_raw = str(stats.get("return_status", ""))
        iters = int(stats.get("iter_count", 0))
        retried = False
        if rnd > 0 and opts.cold_retry and status_raw not in _SOLVED:
            # a refinement round that failed (typically its iteration cap, lost in the
            # restoration phase from the warm multipliers): the same constraint set once more
            # from the last solved curve with cold (zero) multipliers
            sol = st.model.solver(
                x0=x, p=pvec, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg,
                lam_x0=np.zeros(x.size), lam_g0=np.zeros(st.model.n_g),
            )  # fmt: skip
            stats = st.model.solver.stats()
            status_raw = str(stats.get("return_status", ""))
            iters += int(stats.get("iter_count", 0))
            retried = True
        t3 = time.perf_counter()
        iterations += iters
        timings["setup"] += t2 - t1
        timings["solve"] += t3 - t2
        x_new = np.asarray(sol["x"]).ravel()
        lam_x = np.asarray(sol["lam_x"]).ravel()
        lam_g = np.asarray(sol["lam_g"]).ravel()
        info_round: dict[str, Any] = {
            "status": status_raw, "iterations": iters, "active_points": int(st.active.sum()),
            "solve_s": t3 - t2, "cold_retry": retried,
        }  # fmt: skip
        rounds.append(info_round)
        if not np.all(np.isfinite(x_new)):
            break
        if status_raw in _INFEASIBLE:
            limit, amount = _most_violated(st, x_new, pvec, lbg)
            info_round["most_violated"] = limit
            return _out(
                None, Status.INFEASIBLE, status_raw, iterations, timings, st, rounds, None,
                f"IPOPT: {status_raw}; the limit it cannot meet: {limit or 'unknown'} "
                f"(violation {amount:.3g}, relative)",
            )  # fmt: skip
        x = x_new
        curve, ctrl = _curve(st, x)
        t4 = time.perf_counter()
        cert = certify(curve, scene)
        timings["certify_rounds"] += time.perf_counter() - t4
        info_round["certified"] = bool(cert.ok)
        if cert.ok:
            msg = (
                ""
                if status_raw in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
                else (f"IPOPT stopped with {status_raw}; its iterate is certified")
            )
            return _out(curve, Status.OK, status_raw, iterations, timings, st, rounds, cert, msg)
        if rnd == opts.refine_rounds:
            break
        if _refine_points(st, curve, cert) == 0:
            break
    # no certified curve
    if curve is None or cert is None:
        return _out(
            None, Status.SOLVER_ERROR, status_raw, iterations, timings, st, rounds, None,
            f"IPOPT: {status_raw}; no finite iterate",
        )  # fmt: skip
    limit, amount = _most_violated(st, x, pvec, lbg)
    failed = ", ".join(dict.fromkeys(v.limit for v in cert.violation_details))
    if status_raw in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        status = Status.OK  # the wrapper turns the certificate's verdict into the status
        msg = f"certificate fails after {len(rounds)} solve(s): {failed}"
        return _out(curve, status, status_raw, iterations, timings, st, rounds, cert, msg)
    status = Status.TIMEOUT if status_raw in _CAPPED else Status.SOLVER_ERROR
    msg = (
        f"IPOPT: {status_raw}; most violated constraint: {limit or 'none'} "
        f"(violation {amount:.3g}, relative); certificate fails: {failed}"
    )
    return _out(None, status, status_raw, iterations, timings, st, rounds, None, msg)


def _out(
    curve: BSplineCurve | None,
    status: Status,
    raw: str,
    iterations: int,
    timings: dict[str, float],
    st: _Setup,
    rounds: list[dict[str, Any]],
    cert: Certificate | None,
    message: str,
) -> BackendOutput:
    key = st.model.key
    info = {
        "n_control": key.n,
        "points_per_span": st.m_regular,
        "constraint_points": key.n_grid,
        "extra_per_span": st.options.extra_per_span,
        "obstacles_per_point": key.k,
        "planes_per_slot": key.planes,
        "rounds": rounds,
        "build_cached": timings.get("build", 0.0) == 0.0,
        "model_build_s": st.model.build_s,
    }
    return BackendOutput(
        curve=curve,
        status=status,
        backend_status=raw,
        iterations=iterations,
        timings=dict(timings),
        message=message,
        info=info,
        certificate=cert if curve is not None else None,
    )
