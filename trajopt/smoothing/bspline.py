"""``bspline``: adaptive cubic B-spline smoothing with gradient-descent correction (paper 001, §2.3).

Paper 001 defines a cubic B-spline on the path's points,
``C(s) = sum_i N_{i,3}(s) p_i``, samples it densely, checks every sample
``q_j`` against ``d_safe`` and corrects the control points by gradient
descent ``p_i <- p_i - eta grad_{p_i} E`` on

.. math:: E(P) = w_{smooth} \\int_0^1 \\|C''(s)\\|^2 ds
          + w_{obs} \\sum_{j=1}^{m} \\max(0, d_{safe} - d(q_j))^2 .

The paper leaves the control-point density, the knots, the weights, the
step size, the stopping rule and the "adaptive" part unstated; the choices
here (each a parameter of :class:`BSplineOptions`):

Control points and knots
    The path's points, each segment split into ``ceil(|seg| / h0)`` equal
    parts (``h0`` = :attr:`~BSplineOptions.spacing`, default
    ``2 min_turn_radius``: for a uniform cubic B-spline through a corner of
    angle ``theta`` with control points ``h`` apart, the curvature near the
    corner is about ``2 sin(theta/2) / (h cos^2(theta/2))``, i.e. at most
    ``1/r_min`` up to ``theta`` of about 75 deg at ``h = 2 r_min``; without a
    turn limit ``L / 20``).  Every waypoint stays a control point.  The
    paper's literal choice (the path's points only) is ``spacing=inf``.
    Clamped knots by chord-length averaging: with ``u_i`` the normalised
    cumulative chord length of the control polygon, the interior knots are
    ``t_{j+3} = (u_j + u_{j+1} + u_{j+2}) / 3`` (Piegl & Tiller, eq. 9.8),
    so that ``s`` is close to normalised arc length.
Smoothness term, exactly
    ``int_0^1 |C''|^2 ds = sum_k P_k^T G P_k`` over the coordinates ``k``,
    with the Gram matrix ``G_{ab} = int N_a'' N_b'' ds`` of the second
    derivatives of the basis (``basis_matrix(..., order=2)``): ``N''`` is
    piecewise linear, so two Gauss-Legendre points per knot span integrate it
    exactly.
Obstacle term
    ``q = B P`` at ``m`` fixed parameters ``s_j`` (``B`` the sparse basis
    matrix of :func:`trajopt.core.bspline_ops.basis_matrix`, spacing of the samples at most ``h`` = the certificate's
    spacing), ``d`` the signed distance of
    :meth:`CollisionChecker.distance` and its unit gradient ``n_j``:
    ``grad_P = -2 w_obs B^T [max(0, d_t - d(q_j)) n_j]``; the target is
    ``d_t = d_safe + buffer`` (:attr:`~BSplineOptions.buffer`, default ``h``)
    so that the penalty's equilibrium, where the smoothing pull balances it,
    stays outside ``d_safe``; ``d_safe`` = vehicle radius + margin.  With
    moving obstacles the samples are timed at ``vehicle.cruise_speed`` along
    the current curve (the times are held fixed in the gradient).
Weights
    ``w_obs`` (default 1) and ``w_smooth``; by default ``w_smooth = rho
    tr(B^T B) / tr(G) w_obs`` with ``rho`` = :attr:`~BSplineOptions.smooth_ratio`
    (default 0.05): the ratio of the two terms' stiffness per control point,
    independent of the scene's scale and of the numbers of control points and
    samples.
Gradient descent
    Endpoints fixed (the clamped spline then keeps start and goal).  Step
    ``eta = 1 / Lip`` with ``Lip = 2 w_smooth lambda_max(G) + 2 w_obs
    lambda_max(B^T B)`` (an upper bound of the Lipschitz constant of the
    gradient: the obstacle term's Gauss-Newton part with unit ``n_j``), halved
    while ``E`` does not decrease; each step is projected onto the workspace
    box and the altitude band (the curve lies in the hull of its control
    points, so it keeps both).  At most :attr:`~BSplineOptions.max_iterations`
    steps per round; stops when no control point moves more than
    ``tol h``.  The distances are evaluated lazily: ``d`` is 1-Lipschitz in
    space and ``v_obs``-Lipschitz in time, so a sample whose last distance
    minus its displacement since is still above the target has no penalty
    and is not evaluated again (same ``E`` and gradient, fewer queries).
Check and adaptive insertion
    The curve is then checked at its samples with the Lipschitz bound of
    :mod:`trajopt.smoothing.clearance` (arc between samples bounded by the
    derivative's control points of the span), failing intervals bisected up
    to 12 times (at most 200,000 distance evaluations); an interval passes
    when its bound is at least ``d_safe (1 - CURVE_CLEARANCE_RTOL / 2)``, half
    the certificate's tolerance for curved pieces.  Where samples still violate ``d_safe``, control points are
    inserted: on the knot spans around each violation the spacing of the
    initial polygon (on the path) is halved, and the round restarts from the
    refined polygon (at most :attr:`~BSplineOptions.max_rounds` rounds and
    :attr:`~BSplineOptions.max_control_points`).  A denser polygon on the
    path keeps the curve closer to the collision-free path.  A curve that
    passes is certified with :func:`trajopt.certify`; a clearance violation
    found there counts as a failed round too.  After the last round the path
    itself is returned (as a cubic B-spline with triple interior knots,
    exactly the polyline), status ``approximate``.

The backend's status is ``approximate`` (the method does not aim at the
pitch or curvature limits); :func:`trajopt.smooth` certifies the curve and
reports ``ok`` when every limit holds.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.certificate import CURVE_CLEARANCE_RTOL
from trajopt.core.bspline_ops import basis_matrix, derivative_matrix
from trajopt.core.curve import BSplineCurve, PiecewiseBezier
from trajopt.core.status import Status
from trajopt.smoothing.clearance import (
    REPAIRABLE,
    check_int,
    check_real,
    cruise_timing,
    obstacle_speed,
)
from trajopt.smoothing.result import BackendOutput

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.certificate import Certificate
    from trajopt.smoothing.problem import SmoothProblem
    from trajopt.world.collision import CollisionChecker

__all__ = [
    "BSplineEnergy",
    "BSplineOptions",
    "chord_knots",
    "gram_second_derivative",
    "smooth_bspline",
]

_DEGREE = 3
#: Bisection levels of a failing sample interval.
_REFINE_LEVELS = 12
#: Distance evaluations of one check (samples plus bisection points) before it gives up.
_MAX_EVALUATIONS = 200_000


@dataclass(frozen=True)
class BSplineOptions:
    """Options of the ``bspline`` smoother (see the module docstring for the method).

    Attributes
    ----------
    spacing : float or None
        Initial control-point spacing along the path, m (> 0, ``inf`` = the
        path's points only, as the paper); default ``2 min_turn_radius``, or
        ``L / 20`` without a turn limit.
    w_smooth : float or None
        Weight of ``int |C''|^2 ds`` (>= 0); default from :attr:`smooth_ratio`.
    w_obs : float
        Weight of the obstacle term (> 0, default 1).
    smooth_ratio : float
        ``rho >= 0`` of the default ``w_smooth`` (default 0.05).
    buffer : float or None
        Penalty target above ``d_safe``, m (>= 0); default the sample spacing.
    sample_spacing : float or None
        Arc spacing of the samples ``q_j``, m (> 0); default
        :func:`trajopt.certificate.default_spacing`.
    max_iterations : int
        Gradient steps per round (>= 0, default 150).
    tol : float
        Stop when no control point moves more than ``tol`` times the sample
        spacing (> 0, default 1e-3).
    max_rounds : int
        Insertion rounds (>= 1, default 6).
    max_control_points : int
        Cap on the control points (>= 4, default 400).
    max_samples : int
        Cap on the samples ``m`` (>= 16, default 20000).
    """

    spacing: float | None = None
    w_smooth: float | None = None
    w_obs: float = 1.0
    smooth_ratio: float = 0.05
    buffer: float | None = None
    sample_spacing: float | None = None
    max_iterations: int = 150
    tol: float = 1e-3
    max_rounds: int = 6
    max_control_points: int = 400
    max_samples: int = 20_000

    def __post_init__(self) -> None:
        m = "bspline"
        if not (isinstance(self.spacing, (int, float)) and self.spacing == math.inf):
            check_real(m, "spacing", self.spacing, lo=0.0, lo_open=True, allow_none=True)
        check_real(m, "w_smooth", self.w_smooth, lo=0.0, allow_none=True)
        check_real(m, "w_obs", self.w_obs, lo=0.0, lo_open=True)
        check_real(m, "smooth_ratio", self.smooth_ratio, lo=0.0)
        check_real(m, "buffer", self.buffer, lo=0.0, allow_none=True)
        check_real(m, "sample_spacing", self.sample_spacing, lo=0.0, lo_open=True, allow_none=True)
        check_int(m, "max_iterations", self.max_iterations, lo=0)
        check_real(m, "tol", self.tol, lo=0.0, lo_open=True)
        check_int(m, "max_rounds", self.max_rounds, lo=1)
        check_int(m, "max_control_points", self.max_control_points, lo=4)
        check_int(m, "max_samples", self.max_samples, lo=16)


# ---------------------------------------------------------------------------------------------
# linear operators (trajopt.core.bspline_ops)
# ---------------------------------------------------------------------------------------------
def chord_knots(ctrl: np.ndarray) -> np.ndarray:
    """Clamped cubic knots over [0, 1] by chord-length averaging of the control polygon.

    ``u_i`` = normalised cumulative chord length of ``ctrl`` (n points);
    interior knots ``t_{j+3} = (u_j + u_{j+1} + u_{j+2}) / 3``, ``j = 1 .. n-4``.
    Falls back to uniform knots for a degenerate polygon.
    """
    n = len(ctrl)
    chord = np.linalg.norm(np.diff(ctrl, axis=0), axis=1)
    total = float(chord.sum())
    if total <= 0.0:
        return np.concatenate([np.zeros(3), np.linspace(0.0, 1.0, n - 2), np.ones(3)])
    u = np.concatenate([[0.0], np.cumsum(chord)]) / total
    inner = np.array([u[j : j + 3].mean() for j in range(1, n - 3)])
    t = np.concatenate([np.zeros(4), inner, np.ones(4)])
    # keep interior knots strictly inside and at most triple
    return np.maximum.accumulate(t)


def gram_second_derivative(knots: np.ndarray) -> np.ndarray:
    """``G_ab = int_0^1 N_a''(s) N_b''(s) ds`` for the clamped cubic basis over ``knots``, exact.

    ``N''`` is linear on each knot span, so the integrand is quadratic there
    and two Gauss-Legendre points per span integrate it exactly.
    """
    edges = np.unique(knots)
    a, b = edges[:-1], edges[1:]
    x, wq = np.polynomial.legendre.leggauss(2)
    mid, half = 0.5 * (a + b), 0.5 * (b - a)
    s = (mid[:, None] + half[:, None] * x[None, :]).ravel()
    weights = (half[:, None] * wq[None, :]).ravel()
    d2 = np.asarray(basis_matrix(knots, _DEGREE, s, order=2))
    return np.asarray((d2 * weights[:, None]).T @ d2)


class BSplineEnergy:
    """The energy ``E(P)`` of paper 001 for fixed knots and sample parameters, with its gradient.

    Parameters
    ----------
    knots : numpy.ndarray, shape (n + 4,)
        Clamped cubic knots over [0, 1].
    s : numpy.ndarray, shape (m,)
        Sample parameters ``s_j``.
    checker : CollisionChecker
        ``d(q)`` and its gradient.
    w_smooth, w_obs : float
        Weights.
    target : float
        ``d_safe + buffer`` (m).
    inv_speed : float
        ``1 / cruise_speed`` when obstacles move (samples timed along the
        curve, times fixed in the gradient), else 0.

    Notes
    -----
    ``E = w_smooth sum_k P_k^T G P_k + w_obs sum_j max(0, target - d(B_j P))^2``.
    """

    def __init__(
        self,
        knots: np.ndarray,
        s: np.ndarray,
        checker: CollisionChecker,
        w_smooth: float,
        w_obs: float,
        target: float,
        inv_speed: float = 0.0,
        v_obs: float = 0.0,
    ) -> None:
        self.knots = np.asarray(knots, float)
        self.s = np.asarray(s, float)
        self.G = gram_second_derivative(self.knots)
        basis: Any = basis_matrix(self.knots, _DEGREE, self.s, sparse=True)
        self.B: Any = basis
        self.BT: Any = basis.T.tocsr()
        self.checker = checker
        self.w_smooth = float(w_smooth)
        self.w_obs = float(w_obs)
        self.target = float(target)
        self.inv_speed = float(inv_speed)
        self.v_obs = float(v_obs)
        self.evaluations = 0
        self._ref: tuple[np.ndarray, np.ndarray | None, np.ndarray] | None = None

    def times(self, q: np.ndarray) -> np.ndarray | None:
        """Sample times along the sampled curve at cruise speed (``None`` when static)."""
        if self.inv_speed == 0.0:
            return None
        chords = np.linalg.norm(np.diff(q, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(chords)]) * self.inv_speed

    def value_and_grad(
        self, P: np.ndarray, times: np.ndarray | None = None, lazy: bool = False
    ) -> tuple[float, np.ndarray, np.ndarray]:
        """``(E, dE/dP (n, d), d(q_j) (m,))``; ``times`` overrides the cruise timing.

        With ``lazy=True`` the distance is evaluated only at the samples that
        may be within the target: ``d`` is 1-Lipschitz in space and
        ``v_obs``-Lipschitz in time, so a sample whose last known distance
        minus its displacement since (``|q_j - q_j'| + v_obs |t_j - t_j'|``)
        is still above the target has no penalty and no gradient.  ``E`` and
        its gradient are the same as without; the returned distances are then
        lower bounds where they were not evaluated.
        """
        q = self.B @ P
        t = self.times(q) if times is None else times
        dist, grad = self._distance(q, t, lazy)
        viol = np.maximum(0.0, self.target - dist)
        GP = self.G @ P
        e = self.w_smooth * float(np.sum(P * GP)) + self.w_obs * float(viol @ viol)
        g = 2.0 * self.w_smooth * GP - 2.0 * self.w_obs * (self.BT @ (viol[:, None] * grad))
        return e, np.asarray(g), np.asarray(dist)

    def _distance(
        self, q: np.ndarray, t: np.ndarray | None, lazy: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        if not lazy or self._ref is None:
            dist, grad = self.checker.distance(q, t, gradient=True)
            self.evaluations += len(q)
            self._ref = (q, t, np.asarray(dist, float))
            return np.asarray(dist), np.asarray(grad)
        q0, t0, lb0 = self._ref
        lb = lb0 - np.linalg.norm(q - q0, axis=1)
        if t is not None and t0 is not None and self.v_obs > 0.0:
            lb = lb - self.v_obs * np.abs(t - t0)
        idx = np.flatnonzero(lb <= self.target)
        grad = np.zeros_like(q)
        if idx.size:
            d_i, g_i = self.checker.distance(q[idx], None if t is None else t[idx], gradient=True)
            self.evaluations += idx.size
            lb[idx] = d_i
            grad[idx] = g_i
        self._ref = (q, t, lb)
        return lb, grad

    def lipschitz(self) -> float:
        """``2 w_smooth lambda_max(G) + 2 w_obs lambda_max(B^T B)`` (module doc)."""
        lam_g = float(np.linalg.eigvalsh(self.G)[-1]) if self.G.size else 0.0
        btb = (self.BT @ self.B).toarray()
        lam_b = float(np.linalg.eigvalsh(btb)[-1]) if btb.size else 0.0
        return 2.0 * self.w_smooth * lam_g + 2.0 * self.w_obs * lam_b


# ---------------------------------------------------------------------------------------------
# control polygon on the path
# ---------------------------------------------------------------------------------------------
class _PathPolygon:
    """Control points at arc positions along the polyline (every waypoint included)."""

    def __init__(self, w: np.ndarray) -> None:
        self.w = w
        seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
        self.cum = np.concatenate([[0.0], np.cumsum(seg)])

    def point(self, a: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(a, float), 0.0, self.cum[-1])
        j = np.clip(np.searchsorted(self.cum, a, side="right") - 1, 0, len(self.w) - 2)
        lam = (a - self.cum[j]) / (self.cum[j + 1] - self.cum[j])
        return self.w[j] + lam[:, None] * (self.w[j + 1] - self.w[j])

    def initial(self, spacing: float) -> np.ndarray:
        arcs = [0.0]
        for i in range(len(self.w) - 1):
            ell = self.cum[i + 1] - self.cum[i]
            k = 1 if not math.isfinite(spacing) else max(1, math.ceil(ell / spacing))
            arcs.extend(self.cum[i] + ell * np.arange(1, k + 1) / k)
        a = np.asarray(arcs)
        while len(a) < 4:  # a cubic needs 4 control points: split the longest gap
            j = int(np.argmax(np.diff(a)))
            a = np.insert(a, j + 1, 0.5 * (a[j] + a[j + 1]))
        a[-1] = self.cum[-1]
        return a


def _exact_polyline(w: np.ndarray) -> BSplineCurve:
    """The polyline itself as a cubic B-spline (collinear control points, triple knots)."""
    segs = np.stack(
        [
            np.stack([a, a + (b - a) / 3.0, a + 2.0 * (b - a) / 3.0, b])
            for a, b in itertools.pairwise(w)
        ]
    )
    seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
    br = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()
    return PiecewiseBezier(segs, breaks=br).to_bspline()


# ---------------------------------------------------------------------------------------------
# check
# ---------------------------------------------------------------------------------------------
def _span_speed(knots: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Per knot index j (span [t_j, t_{j+1}]), an upper bound of |C'(s)| on the span.

    ``C'`` is the B-spline of the derivative control points ``Q = D P``
    (:func:`~trajopt.core.bspline_ops.derivative_matrix`); on span ``j`` it
    lies in the hull of ``Q_{j-3} .. Q_{j-1}`` (knots over [0, 1]: ``d/ds = d/du``).
    """
    n = len(P)
    D, _ = derivative_matrix(knots, _DEGREE)
    qn = np.linalg.norm(np.asarray(D) @ P, axis=1)
    out = np.zeros(len(knots))
    for j in range(_DEGREE, n):
        out[j] = qn[j - _DEGREE : j].max()
    return out


def _check(
    curve: BSplineCurve,
    s: np.ndarray,
    checker: CollisionChecker,
    inv_speed: float,
    v_obs: float,
) -> tuple[np.ndarray, int]:
    """Parameters of intervals that are not proven clear (empty: clear), and distance evaluations."""
    knots, P = curve.knots, curve.control_points
    speed = _span_speed(knots, P)
    n = len(P)
    # half the certificate's tolerance for curved pieces: a curve that touches d_safe along a
    # stretch (a path parallel to a face at exactly d_safe) passes after a few bisections
    R = checker.radius * (1.0 - 0.5 * CURVE_CLEARANCE_RTOL)

    def bound(sa: np.ndarray, sb: np.ndarray) -> np.ndarray:
        """Arc bound of each interval: (sb - sa) times the largest span speed bound it meets."""
        ja = np.clip(np.searchsorted(knots, sa, side="right") - 1, _DEGREE, n - 1)
        jb = np.clip(np.searchsorted(knots, sb, side="left") - 1, _DEGREE, n - 1)
        jb = np.maximum(ja, jb)
        out = np.maximum(speed[ja], speed[jb])
        for k in np.flatnonzero(jb - ja > 1):
            out[k] = speed[ja[k] : jb[k] + 1].max()
        return out * (sb - sa)

    pts = curve(s)
    chords = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(chords)])
    times = arc * inv_speed if inv_speed > 0.0 else None
    d = np.asarray(checker.distance(pts, times))
    evals = len(s)
    sa, sb, da, db = s[:-1], s[1:], d[:-1], d[1:]
    ta = tb = None
    if times is not None:
        ta, tb = times[:-1], times[1:]
    bad: list[np.ndarray] = []
    for level in range(_REFINE_LEVELS + 1):
        reach = bound(sa, sb)
        if ta is not None and tb is not None:
            reach = reach + v_obs * np.abs(tb - ta)
        fail = 0.5 * (da + db - reach) < R
        hard = fail & ((da < R) | (db < R))
        if np.any(hard):
            bad.append(0.5 * (sa[hard] + sb[hard]))
        soft = fail & ~hard
        if not np.any(soft):
            break
        if level == _REFINE_LEVELS or evals + int(soft.sum()) > _MAX_EVALUATIONS:
            # out of bisections or of the evaluation budget: not proven clear
            bad.append(0.5 * (sa[soft] + sb[soft]))
            break
        sa, sb, da, db = sa[soft], sb[soft], da[soft], db[soft]
        sm = 0.5 * (sa + sb)
        tm = None
        if ta is not None and tb is not None:
            ta, tb = ta[soft], tb[soft]
            tm = 0.5 * (ta + tb)
        dm = np.asarray(checker.distance(curve(sm), tm))
        evals += len(sm)
        sa, sb = np.concatenate([sa, sm]), np.concatenate([sm, sb])
        da, db = np.concatenate([da, dm]), np.concatenate([dm, db])
        if ta is not None and tb is not None and tm is not None:
            ta, tb = np.concatenate([ta, tm]), np.concatenate([tm, tb])
    out = np.sort(np.concatenate(bad)) if bad else np.zeros(0)
    return out, evals


# ---------------------------------------------------------------------------------------------
# the backend
# ---------------------------------------------------------------------------------------------
def _descend(
    energy: BSplineEnergy,
    P0: np.ndarray,
    opts: BSplineOptions,
    lo: np.ndarray,
    hi: np.ndarray,
    move_tol: float,
) -> tuple[np.ndarray, int, float, float]:
    """Projected gradient descent, endpoints fixed; ``(P, steps, E_first, E_last)``."""
    P = P0.copy()
    free = slice(1, len(P) - 1)
    P[free] = np.clip(P[free], lo, hi)
    lip = energy.lipschitz()
    eta = 1.0 / lip if lip > 0.0 else 0.0
    e, g, _ = energy.value_and_grad(P, lazy=True)
    e_first = e
    steps = 0
    for _ in range(opts.max_iterations):
        if eta == 0.0:
            break
        trial = P.copy()
        trial[free] = np.clip(P[free] - eta * g[free], lo, hi)
        e_new, g_new, _ = energy.value_and_grad(trial, lazy=True)
        halvings = 0
        while e_new > e and halvings < 30:
            eta *= 0.5
            halvings += 1
            trial[free] = np.clip(P[free] - eta * g[free], lo, hi)
            e_new, g_new, _ = energy.value_and_grad(trial, lazy=True)
        if e_new > e:
            break
        move = float(np.max(np.abs(trial - P)))
        P, e, g = trial, e_new, g_new
        steps += 1
        if move <= move_tol:
            break
    return P, steps, e_first, e


def smooth_bspline(problem: SmoothProblem, options: BSplineOptions) -> BackendOutput:
    """Cubic B-spline on the path, corrected by gradient descent, refined where it collides.

    Parameters
    ----------
    problem : SmoothProblem
        The pruned, collision-free polyline (n, d) and its scene.
    options : BSplineOptions

    Returns
    -------
    BackendOutput
        A clamped cubic :class:`~trajopt.core.curve.BSplineCurve` from start
        to goal, status ``approximate``, its :func:`trajopt.certify`
        certificate; ``info`` has per round the control points, gradient
        steps, energies and violating samples.
    """
    from trajopt.certificate import certify, default_spacing
    from trajopt.world.collision import CollisionChecker

    t_start = time.perf_counter()
    scene = problem.scene
    w = np.asarray(problem.waypoints, float)
    length = problem.length
    r_min = scene.vehicle.min_turn_radius
    if options.spacing is not None:
        spacing = float(options.spacing)
    elif r_min is not None:
        spacing = 2.0 * float(r_min)
    else:
        spacing = length / 20.0
    h = float(options.sample_spacing or default_spacing(scene))
    buffer = h if options.buffer is None else float(options.buffer)
    checker = CollisionChecker.from_scene(scene)
    d_safe = checker.radius
    inv_speed = cruise_timing(scene)
    v_obs = obstacle_speed(scene)
    lo = np.asarray(scene.bounds_min, float).copy()
    hi = np.asarray(scene.bounds_max, float).copy()
    if scene.altitude is not None:
        h0, h1 = (float(x) for x in scene.altitude)
        eps = 1e-6 * (h1 - h0)
        lo[2], hi[2] = max(lo[2], h0 + eps), min(hi[2], h1 - eps)
    poly = _PathPolygon(w)
    arcs = poly.initial(spacing)
    if len(arcs) > options.max_control_points:
        arcs = poly.initial(length / max(options.max_control_points - len(w), 1))
    t_build = time.perf_counter() - t_start

    rounds: list[dict[str, Any]] = []
    cert: Certificate | None = None
    curve: BSplineCurve | None = None
    t_gd = t_check = t_cert = 0.0
    total_steps = 0
    backend_status = "clear"
    for r in range(options.max_rounds):
        P0 = poly.point(arcs)
        knots = chord_knots(P0)
        m = min(options.max_samples, max(16, math.ceil(length / h) + 1))
        s = np.linspace(0.0, 1.0, m)
        t0 = time.perf_counter()
        energy = BSplineEnergy(
            knots, s, checker, 0.0, options.w_obs, d_safe + buffer, inv_speed, v_obs
        )
        if options.w_smooth is not None:
            energy.w_smooth = float(options.w_smooth)
        else:
            tr_g = float(np.trace(energy.G))
            tr_b = float(energy.B.multiply(energy.B).sum())
            energy.w_smooth = (
                options.smooth_ratio * tr_b / tr_g * options.w_obs if tr_g > 0 else 0.0
            )
        P, steps, e0, e1 = _descend(energy, P0, options, lo, hi, options.tol * h)
        total_steps += steps
        t1 = time.perf_counter()
        t_gd += t1 - t0
        curve = BSplineCurve(P, degree=_DEGREE, knots=knots)
        # the control polygon's length bounds the curve's (convex hull of the hodograph)
        poly_len = float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())
        m_chk = min(options.max_samples, max(16, math.ceil(poly_len / h) + 1))
        bad, evals = _check(curve, np.linspace(0.0, 1.0, m_chk), checker, inv_speed, v_obs)
        t2 = time.perf_counter()
        t_check += t2 - t1
        info = {
            "control_points": len(P),
            "steps": steps,
            "energy_start": e0,
            "energy_end": e1,
            "w_smooth": energy.w_smooth,
            "violating": len(bad),
            "evaluations": evals,
            "descent_evaluations": energy.evaluations,
        }
        rounds.append(info)
        if len(bad) == 0:
            cert = certify(curve, scene)
            t_cert += time.perf_counter() - t2
            unsafe = [v for v in cert.violation_details if v.limit in REPAIRABLE]
            info["certificate_unsafe"] = len(unsafe)
            if not unsafe:
                break
            bad = np.array([float((v.where or {}).get("param", 0.5)) for v in unsafe])
        cert = None
        if r == options.max_rounds - 1:
            break
        new_arcs = _insert(arcs, knots, bad, options.max_control_points)
        if len(new_arcs) == len(arcs):
            break
        arcs = new_arcs
    if cert is None:
        backend_status = "fallback_polyline"
        curve = _exact_polyline(w)
        t2 = time.perf_counter()
        cert = certify(curve, scene)
        t_cert += time.perf_counter() - t2
    assert curve is not None
    return BackendOutput(
        curve=curve,
        status=Status.APPROXIMATE,
        backend_status=backend_status,
        iterations=total_steps,
        timings={"build": t_build, "descent": t_gd, "check": t_check, "certify_inner": t_cert},
        message=""
        if backend_status == "clear"
        else "samples still violate d_safe after the last round: the path itself returned",
        info={"rounds": rounds, "spacing": spacing, "sample_spacing": h, "buffer": buffer},
        certificate=cert,
    )


def _insert(arcs: np.ndarray, knots: np.ndarray, bad: np.ndarray, cap: int) -> np.ndarray:
    """Halve the polygon spacing on the knot spans around the violating parameters."""
    n = len(arcs)
    marks = np.zeros(n - 1, dtype=bool)  # gaps (arcs[i], arcs[i+1]) to split
    for sb in bad:
        j = int(np.clip(np.searchsorted(knots, sb, side="right") - 1, _DEGREE, n - 1))
        marks[max(j - _DEGREE - 1, 0) : min(j + 1, n - 1)] = True
    gaps = np.flatnonzero(marks)
    room = cap - n
    if room <= 0:
        return arcs
    gaps = gaps[:room]
    mids = 0.5 * (arcs[gaps] + arcs[gaps + 1])
    return np.sort(np.concatenate([arcs, mids]))
