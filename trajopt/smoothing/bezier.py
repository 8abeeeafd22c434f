"""``bezier``: cubic Bezier corner blends sized for the turn radius (paper 000, §2.3).

Paper 000 smooths the pruned polyline with cubic Bezier curves

.. math:: B(t) = (1-t)^3 P_0 + 3t(1-t)^2 P_1 + 3t^2(1-t) P_2 + t^3 P_3, \\qquad t \\in [0, 1],

"placing the control points so that the smoothed trajectory respects the
turning constraints", without saying how.  This module does it as follows.

Corner blend
------------
At an interior waypoint ``V`` with incoming and outgoing unit directions
``u_in``, ``u_out`` and turn angle ``theta = angle(u_in, u_out)``, the blend
of *size* ``d`` and *shape* ``k in (0, 1)`` is the cubic

.. math:: P_0 = V - d\\,u_{in},\\quad P_1 = V - k d\\,u_{in},\\quad
          P_2 = V + k d\\,u_{out},\\quad P_3 = V + d\\,u_{out}.

``P_0, P_1`` lie on the incoming leg and ``P_2, P_3`` on the outgoing one, so
the blend is tangent to both legs (G1) and lies in the triangle
``(P_0, V, P_3)`` (convex hull), inside the polyline's own workspace box and
altitude band.  Its curvature is ``kappa(t) = |B' x B''| / |B'|^3`` and
scales as ``1/d``: ``max_t kappa = g(theta, k) / d`` with ``g`` the maximum
curvature of the unit blend (``d = 1``).  At the ends
``kappa(0) = 2 k sin(theta) / (3 d (1 - k)^2)``, at the middle
``kappa(1/2) = 8 (1 - k) sin(theta/2) / (3 d (1 + k)^2 cos^2(theta/2))``;
the maximum over ``t`` lies at either or in between, so ``g`` is computed
numerically: on a 257-point grid over ``t in [0, 1/2]`` (the blend is
symmetric) refined by golden section around the best point (relative
accuracy about ``1e-10``).  The shape is the ``k`` minimising ``g`` (the
shortest blend that achieves the radius; golden section over ``k`` after a
97-point grid on ``[0.02, 0.98]``) unless :attr:`BezierOptions.shape` fixes it.
Its distance from the corner is ``|B(1/2) - V| = d (1 + 3k) sin(theta/2) / 4``.

Size
----
With ``r_min = vehicle.min_turn_radius`` the blend needs

.. math:: d_{req} = (1 + \\epsilon)\\, g(\\theta, k)\\, r_{min}

(``epsilon`` = :attr:`~BezierOptions.curvature_safety`, so that the
certificate's subdivision can prove ``kappa <= 1 / r_min``, which it cannot
for a curve exactly at the limit).  Without a turn-radius limit ``d_req`` is
the cap (the smoothest blend that fits).  The size is capped by the legs:
on the first and last segment the whole segment; on a segment shared by two
corners, each blend may take ``max(f |seg|, |seg| - d_req(neighbour))``
(``f`` = :attr:`~BezierOptions.segment_fraction`, 1/2 by default: half each
when both want more than half, the rest when the neighbour needs less), so
two blends never overlap.  Blends are symmetric (same ``d`` on both legs).
A collinear waypoint (``theta < 1e-9``) needs no blend; a reversal (``theta``
within ``1e-6`` of ``pi``) has none and stays sharp.

Collision
---------
Each blend is checked with :class:`~trajopt.world.collision.CollisionChecker`
samples (arc spacing at most ``h`` = :attr:`~BezierOptions.check_spacing`,
default the certificate's spacing) and the Lipschitz bound of
:mod:`trajopt.smoothing.clearance`; a blend that is not clear is shrunk by
the factor :attr:`~BezierOptions.shrink` up to
:attr:`~BezierOptions.max_shrinks` times, and the corner is finally kept
sharp (``d = 0``: the polyline's own corner, collision-free, with infinite
curvature -- a flyability violation the certificate reports).  With moving
obstacles the curve is timed at ``vehicle.cruise_speed`` (as the
certificate times it), the straight pieces are checked too (exact
swept-sphere test at their new times: blends shorten the path, so everything
after them arrives earlier), and a corner whose every size fails makes the
previous blend shrink one step (backtracking, at most
:attr:`~BezierOptions.max_backtracks` times; then every corner is kept sharp).

Finally the curve is certified with :func:`trajopt.certify`; while a safety
limit (clearance) is broken, the blend owning the worst point shrinks and the
placement is repeated (:attr:`~BezierOptions.max_rounds`); after that the
polyline itself is returned (as collinear cubics).

Curve
-----
A :class:`~trajopt.core.curve.PiecewiseBezier` of degree 3: straight pieces
``[a, a + (b-a)/3, a + 2(b-a)/3, b]`` and blends alternating.  Every piece has
the same speed ``|dB/du|`` at both ends (``|b - a|`` for a straight piece,
``3 d (1 - k)`` for a blend); the breakpoint widths are proportional to it,
so ``dc/ds`` is continuous at every joint: the curve is C1 except at corners
kept sharp.

The backend's status is ``approximate``: a heuristic does not aim at every
limit (pitch is not considered; corners that do not fit keep a tighter
radius).  :func:`trajopt.smooth` certifies the curve and reports ``ok`` when
every limit holds.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.core.curve import PiecewiseBezier, bernstein
from trajopt.core.status import Status
from trajopt.smoothing.clearance import (
    REPAIRABLE,
    check_int,
    check_real,
    cruise_timing,
    interval_bounds,
    obstacle_speed,
)
from trajopt.smoothing.result import BackendOutput

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.certificate import Certificate
    from trajopt.smoothing.problem import SmoothProblem
    from trajopt.world.collision import CollisionChecker

__all__ = ["BezierOptions", "blend_control_points", "blend_max_curvature", "smooth_bezier"]

_GOLD = 0.5 * (math.sqrt(5.0) - 1.0)
#: Turn angles below this (rad) are straight: no blend.
_STRAIGHT_RAD = 1e-9
#: Turn angles above this (rad) are reversals: no blend exists, the corner stays sharp.
_REVERSAL_RAD = math.pi - 1e-6


@dataclass(frozen=True)
class BezierOptions:
    """Options of the ``bezier`` smoother (see the module docstring for the method).

    Attributes
    ----------
    shape : float or None
        Blend shape ``k = |P_1 - V| / |P_0 - V|`` in ``(0, 1)``; ``None``
        (default): per corner, the ``k`` minimising the blend's maximum
        curvature for its size.
    curvature_safety : float
        ``epsilon >= 0``: blends are sized for ``kappa <= 1 / ((1 + epsilon) r_min)``
        (default ``1e-3``).
    segment_fraction : float
        Share ``f in (0, 1/2]`` of a segment between two corners that each blend
        may take when both need more (default 1/2).
    shrink : float
        Factor in ``(0, 1)`` applied to a colliding blend's size (default 0.7).
    max_shrinks : int
        Shrink steps before a corner is kept sharp (default 30).
    check_spacing : float or None
        Arc spacing of the collision samples of a blend, m (> 0); default
        :func:`trajopt.certificate.default_spacing` (margin / 10).
    max_rounds : int
        Certificate-driven repair rounds (>= 1, default 4).
    max_backtracks : int
        Backtracking steps with moving obstacles (default 50).
    """

    shape: float | None = None
    curvature_safety: float = 1e-3
    segment_fraction: float = 0.5
    shrink: float = 0.7
    max_shrinks: int = 30
    check_spacing: float | None = None
    max_rounds: int = 4
    max_backtracks: int = 50

    def __post_init__(self) -> None:
        m = "bezier"
        check_real(
            m, "shape", self.shape, lo=0.0, hi=1.0, lo_open=True, hi_open=True, allow_none=True
        )
        check_real(m, "curvature_safety", self.curvature_safety, lo=0.0)
        check_real(m, "segment_fraction", self.segment_fraction, lo=0.0, hi=0.5, lo_open=True)
        check_real(m, "shrink", self.shrink, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        check_int(m, "max_shrinks", self.max_shrinks, lo=0)
        check_real(m, "check_spacing", self.check_spacing, lo=0.0, lo_open=True, allow_none=True)
        check_int(m, "max_rounds", self.max_rounds, lo=1)
        check_int(m, "max_backtracks", self.max_backtracks, lo=0)


# ---------------------------------------------------------------------------------------------
# the blend and its curvature
# ---------------------------------------------------------------------------------------------
def blend_control_points(
    vertex: np.ndarray, u_in: np.ndarray, u_out: np.ndarray, size: float, shape: float
) -> np.ndarray:
    """Control points ``(P_0, P_1, P_2, P_3)`` of the corner blend, shape (4, d).

    ``P_0 = V - d u_in``, ``P_1 = V - k d u_in``, ``P_2 = V + k d u_out``,
    ``P_3 = V + d u_out`` (``d`` = size in m, ``k`` = shape).
    """
    v = np.asarray(vertex, float)
    return np.stack(
        [v - size * u_in, v - shape * size * u_in, v + shape * size * u_out, v + size * u_out]
    )


def _unit_curvature(theta: float, shape: Any, t: Any) -> Any:
    """Curvature of the unit blend (``d = 1``) at ``t`` (scalars or broadcasting arrays).

    With ``P_1 - P_0 = (1-k) u_in``, ``P_2 - P_1 = k (u_in + u_out)``,
    ``P_3 - P_2 = (1-k) u_out``: ``B' = 3 (alpha u_in + beta u_out)``,
    ``B'' = 6 (gamma u_in + delta u_out)`` and

    .. math:: \\kappa = \\frac{2}{3} \\frac{|\\alpha\\delta - \\beta\\gamma| \\sin\\theta}
              {(\\alpha^2 + \\beta^2 + 2\\alpha\\beta\\cos\\theta)^{3/2}}.
    """
    k = shape
    a = (1 - t) ** 2 * (1 - k) + 2 * t * (1 - t) * k
    b = t**2 * (1 - k) + 2 * t * (1 - t) * k
    c = (1 - t) * (2 * k - 1) - t * k
    d = (1 - t) * k + t * (1 - 2 * k)
    sq = a * a + b * b + 2 * a * b * math.cos(theta)
    return (2.0 / 3.0) * abs(a * d - b * c) * math.sin(theta) / sq**1.5


def _golden_max(f: Any, a: float, b: float, iters: int = 45) -> float:
    """Maximum of a unimodal scalar function on ``[a, b]`` by golden section (value)."""
    x1, x2 = b - _GOLD * (b - a), a + _GOLD * (b - a)
    f1, f2 = f(x1), f(x2)
    best = max(f(a), f(b), f1, f2)
    for _ in range(iters):
        if f1 >= f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - _GOLD * (b - a)
            f1 = f(x1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + _GOLD * (b - a)
            f2 = f(x2)
        best = max(best, f1, f2)
    return float(best)


#: Grid of the curvature maximum over ``t`` (the blend is symmetric about ``t = 1/2``).
_T_GRID = np.linspace(0.0, 0.5, 257)


@lru_cache(maxsize=4096)
def blend_max_curvature(theta: float, shape: float) -> float:
    """``g(theta, k)``: maximum curvature of the unit blend (``d = 1``), 1/m.

    The blend of size ``d`` has maximum curvature ``g / d``.  Grid of 257
    points over ``t in [0, 1/2]`` (the blend is symmetric), then golden
    section on the two grid intervals around the best point.
    """
    kap = _unit_curvature(theta, shape, _T_GRID)
    j = int(np.argmax(kap))
    a, b = _T_GRID[max(j - 1, 0)], _T_GRID[min(j + 1, len(_T_GRID) - 1)]
    g = _golden_max(lambda x: float(_unit_curvature(theta, shape, x)), float(a), float(b))
    return max(float(kap[j]), g)


@lru_cache(maxsize=4096)
def _best_shape(theta: float) -> tuple[float, float]:
    """``(k*, g(theta, k*))`` minimising the maximum curvature over the shape ``k``."""
    ks = np.linspace(0.02, 0.98, 97)
    grid = _unit_curvature(theta, ks[:, None], _T_GRID[None, :]).max(axis=1)
    j = int(np.argmin(grid))
    a, b = float(ks[max(j - 1, 0)]), float(ks[min(j + 1, len(ks) - 1)])
    x1, x2 = b - _GOLD * (b - a), a + _GOLD * (b - a)
    f1, f2 = blend_max_curvature(theta, x1), blend_max_curvature(theta, x2)
    for _ in range(40):
        if f1 <= f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - _GOLD * (b - a)
            f1 = blend_max_curvature(theta, x1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + _GOLD * (b - a)
            f2 = blend_max_curvature(theta, x2)
    kj = float(ks[j])
    gbest, kbest = min([(blend_max_curvature(theta, kj), kj), (f1, x1), (f2, x2)])
    return kbest, gbest


# ---------------------------------------------------------------------------------------------
# placement
# ---------------------------------------------------------------------------------------------
@dataclass
class _Geometry:
    w: np.ndarray  # (n, d) waypoints
    seg: np.ndarray  # (n - 1,) segment lengths
    u: np.ndarray  # (n - 1, d) unit directions
    theta: np.ndarray  # (n,) turn angle per vertex (0 at the ends)
    shape: np.ndarray  # (n,) blend shape per vertex
    g: np.ndarray  # (n,) g(theta, k) per vertex


class _Placer:
    """Sequential placement of the blends with collision shrinking (and backtracking)."""

    def __init__(
        self,
        geo: _Geometry,
        checker: CollisionChecker,
        opts: BezierOptions,
        spacing: float,
        inv_speed: float,
        v_obs: float,
    ) -> None:
        self.geo = geo
        self.checker = checker
        self.opts = opts
        self.h = spacing
        self.inv_speed = inv_speed
        self.v_obs = v_obs
        self.R = checker.radius
        self.timed = inv_speed > 0.0
        self.checks = 0
        self.backtracks = 0
        self.shrunk = np.zeros(len(geo.w), dtype=int)
        self._restart = 1

    def blend(self, i: int, d: float) -> np.ndarray:
        g = self.geo
        return blend_control_points(g.w[i], g.u[i - 1], g.u[i], d, float(g.shape[i]))

    def _blend_clear(self, ctrl: np.ndarray, arc0: float) -> tuple[bool, float]:
        """Is the blend clear (Lipschitz test)?  Also its arc length (sample chords)."""
        self.checks += 1
        lip = 3.0 * float(np.max(np.linalg.norm(np.diff(ctrl, axis=0), axis=1)))
        n = max(8, math.ceil(lip / self.h))
        u = np.linspace(0.0, 1.0, n + 1)
        pts = bernstein(3, u) @ ctrl
        chords = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        times = None
        if self.timed:
            times = (arc0 + np.concatenate([[0.0], np.cumsum(chords)])) * self.inv_speed
        _, _, lower = interval_bounds(self.checker, pts, np.full(n, lip / n), times, self.v_obs)
        return bool(np.all(lower >= self.R)), float(chords.sum())

    def _straight_clear(self, a: np.ndarray, b: np.ndarray, arc0: float) -> bool:
        if not self.timed:
            return True  # a sub-segment of the (collision-free) polyline
        ell = float(np.linalg.norm(b - a))
        if ell == 0.0:
            return True
        self.checks += 1
        t0, t1 = arc0 * self.inv_speed, (arc0 + ell) * self.inv_speed
        return bool(self.checker.segment_free(a, b, t0, t1))

    def place(self, caps: np.ndarray) -> np.ndarray:
        """Blend sizes per vertex (0 at the ends and at sharp corners)."""
        g = self.geo
        n = len(g.w)
        caps = caps.copy()
        sizes = np.zeros(n)
        start_pt: list[np.ndarray] = [g.w[0]] * n
        start_arc = np.zeros(n)
        i = 1
        while i <= n - 1:
            a, arc = start_pt[i], start_arc[i]
            if i == n - 1:  # the last straight piece, to the goal
                if self._straight_clear(a, g.w[-1], arc) or not self._backtrack(i, sizes, caps):
                    break
                i = self._restart
                continue
            found = False
            for d in self._candidates(caps[i], g.theta[i]):
                if d == 0.0:
                    ctrl = None
                    p0 = g.w[i]
                else:
                    ctrl = self.blend(i, d)
                    p0 = ctrl[0]
                if not self._straight_clear(a, p0, arc):
                    continue
                arc1 = arc + float(np.linalg.norm(p0 - a))
                if ctrl is not None:
                    ok, blen = self._blend_clear(ctrl, arc1)
                    if not ok:
                        self.shrunk[i] += 1
                        continue
                    start_pt[i + 1], start_arc[i + 1] = ctrl[3], arc1 + blen
                else:
                    start_pt[i + 1], start_arc[i + 1] = g.w[i], arc1
                sizes[i] = d
                found = True
                break
            if found:
                i += 1
                continue
            if not self._backtrack(i, sizes, caps):
                sizes[i] = 0.0  # nothing earlier to shrink: keep the polyline's corner
                start_pt[i + 1], start_arc[i + 1] = g.w[i], arc + float(np.linalg.norm(g.w[i] - a))
                i += 1
                continue
            i = self._restart
        return sizes

    def _candidates(self, cap: float, theta: float) -> list[float]:
        if theta < _STRAIGHT_RAD or theta > _REVERSAL_RAD or cap <= 0.0:
            return [0.0]  # straight, a reversal (no blend exists), or no room
        scale = float(np.max(np.abs(self.geo.w))) or 1.0
        out = [cap * self.opts.shrink**j for j in range(self.opts.max_shrinks + 1)]
        return [d for d in out if d > 1e-12 * scale] + [0.0]

    def _prev_blended(self, i: int, sizes: np.ndarray) -> int:
        for j in range(i - 1, 0, -1):
            if sizes[j] > 0.0:
                return j
        return 0

    def _backtrack(self, i: int, sizes: np.ndarray, caps: np.ndarray) -> bool:
        """Shrink the previous blend one step; False when none is left (or the cap is spent)."""
        j = self._prev_blended(i, sizes)
        if j == 0:
            return False
        self.backtracks += 1
        if self.backtracks > self.opts.max_backtracks:
            caps[1:-1] = 0.0
            self._restart = 1
            return True
        caps[j] = sizes[j] * self.opts.shrink
        self._restart = j
        return True


def _caps(geo: _Geometry, required: np.ndarray, fraction: float) -> np.ndarray:
    """Largest size per vertex allowed by the adjacent segments (module doc)."""
    n = len(geo.w)
    caps = np.zeros(n)
    for i in range(1, n - 1):
        left, right = geo.seg[i - 1], geo.seg[i]
        cap_l = left if i == 1 else max(fraction * left, left - required[i - 1])
        cap_r = right if i == n - 2 else max(fraction * right, right - required[i + 1])
        caps[i] = min(required[i], cap_l, cap_r)
    return caps


def _assemble(geo: _Geometry, sizes: np.ndarray) -> tuple[PiecewiseBezier, list[int]]:
    """The curve and, per piece, the vertex whose blend owns it (straight: the previous one)."""
    w = geo.w
    n = len(w)
    scale = float(np.max(np.abs(w))) or 1.0
    tiny = 1e-12 * scale
    segs: list[np.ndarray] = []
    speeds: list[float] = []
    owner: list[int] = []
    a = w[0]
    last = 0
    for i in range(1, n):
        if i < n - 1 and sizes[i] > 0.0:
            ctrl = blend_control_points(
                w[i], geo.u[i - 1], geo.u[i], float(sizes[i]), float(geo.shape[i])
            )
            b = ctrl[0]
        else:
            ctrl = None
            b = w[i]
        ell = float(np.linalg.norm(b - a))
        if ell > tiny:
            segs.append(np.stack([a, a + (b - a) / 3.0, a + 2.0 * (b - a) / 3.0, b]))
            speeds.append(ell)
            owner.append(last)
        elif segs:
            b = segs[-1][-1]
        if ctrl is not None:
            ctrl[0] = b  # snap the joint
            segs.append(ctrl)
            speeds.append(3.0 * float(sizes[i]) * (1.0 - float(geo.shape[i])))
            owner.append(i)
            a = ctrl[3]
            last = i
        else:
            a = b
    widths = np.asarray(speeds)
    breaks = np.concatenate([[0.0], np.cumsum(widths)]) / widths.sum()
    return PiecewiseBezier(np.stack(segs), breaks=breaks), owner


def _geometry(w: np.ndarray, shape: float | None) -> _Geometry:
    seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
    u = np.diff(w, axis=0) / seg[:, None]
    n = len(w)
    theta = np.zeros(n)
    k = np.full(n, 0.5 if shape is None else float(shape))
    g = np.zeros(n)
    for i in range(1, n - 1):
        c = float(np.clip(u[i - 1] @ u[i], -1.0, 1.0))
        s = float(np.linalg.norm(u[i] - c * u[i - 1]))
        theta[i] = math.atan2(s, c)
        if theta[i] < _STRAIGHT_RAD:
            continue
        if theta[i] > _REVERSAL_RAD:
            g[i] = math.inf
            continue
        th = round(float(theta[i]), 12)
        if shape is None:
            k[i], g[i] = _best_shape(th)
        else:
            g[i] = blend_max_curvature(th, float(shape))
    return _Geometry(w, seg, u, theta, k, g)


def smooth_bezier(problem: SmoothProblem, options: BezierOptions) -> BackendOutput:
    """Blend every corner of the pruned polyline with a cubic Bezier (paper 000, §2.3).

    Parameters
    ----------
    problem : SmoothProblem
        The pruned, collision-free polyline (n, d) and its scene.
    options : BezierOptions

    Returns
    -------
    BackendOutput
        A degree-3 :class:`~trajopt.core.curve.PiecewiseBezier` from start to
        goal (C1 except at corners kept sharp), status ``approximate``, its
        :func:`trajopt.certify` certificate, and in ``info`` per corner its
        turn angle, required and final blend size and curvature.
    """
    from trajopt.certificate import certify, default_spacing
    from trajopt.world.collision import CollisionChecker

    t_start = time.perf_counter()
    scene = problem.scene
    w = np.asarray(problem.waypoints, float)
    n = len(w)
    r_min = scene.vehicle.min_turn_radius
    geo = _geometry(w, options.shape)
    required = np.zeros(n)
    for i in range(1, n - 1):
        if geo.theta[i] < _STRAIGHT_RAD:
            continue  # straight: no blend needed
        required[i] = (
            math.inf
            if r_min is None
            else (1.0 + options.curvature_safety) * geo.g[i] * float(r_min)
        )
    caps = _caps(geo, required, options.segment_fraction)
    t_geo = time.perf_counter()
    checker = CollisionChecker.from_scene(scene)
    spacing = options.check_spacing or default_spacing(scene)
    placer = _Placer(
        geo, checker, options, float(spacing), cruise_timing(scene), obstacle_speed(scene)
    )
    t_build = time.perf_counter()
    rounds = 0
    cert: Certificate | None = None
    backend_status = "blended"
    t_cert = 0.0
    while True:
        rounds += 1
        sizes = placer.place(caps) if n > 2 else np.zeros(n)
        curve, owner = _assemble(geo, sizes)
        t0 = time.perf_counter()
        cert = certify(curve, scene)
        t_cert += time.perf_counter() - t0
        bad = [v for v in cert.violation_details if v.limit in REPAIRABLE]
        if not bad or not np.any(sizes > 0.0):
            break
        if rounds >= options.max_rounds:
            backend_status = "fallback_polyline"
            sizes = np.zeros(n)
            curve, owner = _assemble(geo, sizes)
            t0 = time.perf_counter()
            cert = certify(curve, scene)
            t_cert += time.perf_counter() - t0
            break
        hit = _owner_of(bad, curve, owner, sizes)
        if hit == 0:
            caps = np.where(sizes > 0.0, sizes * options.shrink, 0.0)
        else:
            caps = caps.copy()
            caps[hit] = sizes[hit] * options.shrink
    t_end = time.perf_counter()
    corners: list[dict[str, Any]] = []
    for i in range(1, n - 1):
        size = float(sizes[i])
        kap = geo.g[i] / size if size > 0.0 else (0.0 if geo.theta[i] < _STRAIGHT_RAD else math.inf)
        corners.append(
            {
                "vertex": i,
                "angle_deg": math.degrees(float(geo.theta[i])),
                "shape": float(geo.shape[i]),
                "required": None if not math.isfinite(required[i]) else float(required[i]),
                "size": size,
                "max_curvature": kap if math.isfinite(kap) else None,
                "shrinks": int(placer.shrunk[i]),
            }
        )
    k_lim = problem.max_curvature
    tight = [
        c
        for c in corners
        if c["angle_deg"] > 0 and (c["max_curvature"] is None or c["max_curvature"] > k_lim)
    ]
    message = ""
    if tight:
        message = (
            f"{len(tight)} of {len(corners)} corners turn tighter than min_turn_radius "
            "(legs too short or the corridor too narrow)"
        )
    return BackendOutput(
        curve=curve,
        status=Status.APPROXIMATE,
        backend_status=backend_status,
        iterations=rounds,
        timings={
            "geometry": t_geo - t_start,
            "build": t_build - t_geo,
            "place": t_end - t_build - t_cert,
            "certify_inner": t_cert,
        },
        message=message,
        info={
            "corners": corners,
            "collision_checks": placer.checks,
            "backtracks": placer.backtracks,
            "rounds": rounds,
        },
        certificate=cert,
    )


def _owner_of(bad: list[Any], curve: PiecewiseBezier, owner: list[int], sizes: np.ndarray) -> int:
    """The vertex whose blend to shrink for the first located safety violation (0: all)."""
    for v in bad:
        where = v.where or {}
        s = where.get("param")
        if s is None:
            continue
        j = int(
            np.clip(np.searchsorted(curve.breaks, float(s), side="right") - 1, 0, len(owner) - 1)
        )
        i = owner[j]
        if i > 0 and sizes[i] > 0.0:
            return i
    return 0
