"""Path geometry for the retiming: arc length, unit tangent and curvature vector.

The retiming parameterises the path by its arc length ``sigma`` (m), whatever
the curve's own parameter ``s in [0, 1]`` does: with ``c_s = dc/ds`` and
``c_ss = d^2c/ds^2``

.. math:: \\sigma(s) = \\int_0^s |c_s|\\,ds, \\qquad
          T = \\frac{c_s}{|c_s|} = \\frac{dc}{d\\sigma}, \\qquad
          K = \\frac{d^2c}{d\\sigma^2} = \\frac{c_{ss} - (c_{ss}\\cdot T)\\,T}{|c_s|^2},

``|T| = 1`` and ``K = kappa N`` orthogonal to it.  A grid point whose
tangent just before it differs from its own by more than ``CORNER_RAD`` is a
corner (a polyline's vertex, a cusp): the curvature there is unbounded, the
vehicle passes it at rest.  A point where ``c_s``
vanishes (duplicate or near-coincident control points, a cusp) therefore has
no special role: its speed ``|dc/dsigma|`` is 1 like everywhere else, only its
curvature may be large -- and where ``kappa L > KAPPA_STOP`` (or ``|c_s| <=
1e-9 max |c_s|``) the point is a *stop*: the vehicle passes it at rest.

Arc length is integrated by Gauss-Legendre quadrature on a fine table of
``check_factor`` sub-intervals per grid interval; the same table carries the
between-grid-points check and seeds the inversion ``s(sigma)``
(:meth:`PathTable.invert`, Newton steps on the quadrature, safeguarded by
bisection).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

__all__ = [
    "KAPPA_STOP",
    "LiveCurve",
    "PathTable",
    "breakpoints",
    "chord_tangents",
    "frame",
    "piece_lengths",
]

#: Scaled curvature ``kappa L`` beyond which a point is a stop (passed at rest).
KAPPA_STOP = 1e8
#: ``|c_s| <= SPEED_FLOOR max |c_s|``: no tangent, a stop.
SPEED_FLOOR = 1e-9
#: Angle (rad) between the one-sided tangents of a grid point that makes it a corner (a stop).
CORNER_RAD = 1e-6
#: Offset (fraction of the grid interval before) where the left tangent is taken.
CORNER_STEP = 1e-7
#: Parameter step of the chords that give one-sided tangents at stops.
CHORD_STEP = 1e-4
#: Gauss-Legendre nodes per fine sub-interval.
N_GAUSS = 4


@lru_cache(maxsize=8)
def _gauss(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    return (x + 1.0) / 2.0, w / 2.0  # on [0, 1]


def breakpoints(curve: Any) -> np.ndarray:
    """Parameters ``0 = b_0 < ... < b_n = 1`` of the curve's polynomial pieces.

    A :class:`~trajopt.core.curve.BSplineCurve`: its distinct knots in the
    domain, mapped to s; a :class:`~trajopt.core.curve.PiecewiseBezier`: its
    breaks; any other object with ``__call__(s, order)``: 16 equal pieces.
    """
    kind = getattr(curve, "kind", None)
    if kind == "bspline":
        u0, u1 = curve.domain
        t = np.unique(np.asarray(curve.knots, dtype=float))
        t = t[(t > u0) & (t < u1)]
        b = np.concatenate([[0.0], (t - u0) / (u1 - u0), [1.0]])
    elif kind == "bezier":
        b = np.asarray(curve.breaks, dtype=float)
    else:
        b = np.linspace(0.0, 1.0, 17)
    b = np.unique(np.clip(b, 0.0, 1.0))
    return b


def arc_lengths(curve: Any, s0: np.ndarray, s1: np.ndarray, n: int = N_GAUSS) -> np.ndarray:
    """``int_{s0}^{s1} |c_s| ds`` for every pair, n-point Gauss-Legendre (m), shape (m,)."""
    x, w = _gauss(n)
    s0 = np.asarray(s0, dtype=float)
    h = np.asarray(s1, dtype=float) - s0
    nodes = np.clip(s0[:, None] + h[:, None] * x[None, :], 0.0, 1.0)
    sp = np.linalg.norm(curve(nodes.ravel(), 1), axis=1).reshape(nodes.shape)
    return h * (sp @ w)


def piece_lengths(curve: Any, b: np.ndarray) -> np.ndarray:
    """Arc length (m) of every piece ``[b_i, b_{i+1}]``, 8-point Gauss on halves of it."""
    mid = (b[:-1] + b[1:]) / 2.0
    return arc_lengths(curve, b[:-1], mid, 8) + arc_lengths(curve, mid, b[1:], 8)


def frame(
    curve: Any,
    s: np.ndarray,
    length: float,
    *,
    speed_max: float | None = None,
    cap: bool = True,
    chord: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(|c_s|, T, K, kappa, stop)`` at the parameters ``s`` (unit tangent, curvature vector).

    ``stop`` marks points without a tangent (``|c_s| <= SPEED_FLOOR speed_max``,
    ``speed_max`` by default the largest ``|c_s|`` of the query) and, with
    ``cap``, points with ``kappa L > KAPPA_STOP``.  At a stop ``K = 0`` and
    ``kappa`` is ``inf`` without a tangent, its value otherwise (the vehicle is
    at rest at a stop grid point; at rest only the
    tangential acceleration remains and its direction does not change the
    norm); ``T`` is the direction of ``c_s``, or where ``c_s`` vanishes the
    tangent after the point (before it at ``s = 1``) from a short chord
    (:func:`chord_tangents`, ``chord=True``) or from ``+-c_ss``.
    """
    s = np.asarray(s, dtype=float)
    cs = curve(s, 1)
    css = curve(s, 2)
    sp = np.linalg.norm(cs, axis=1)
    top = float(sp.max()) if speed_max is None and sp.size else float(speed_max or 0.0)
    good = sp > SPEED_FLOOR * top
    safe = np.where(good, sp, 1.0)
    T = cs / safe[:, None]
    along = np.einsum("ij,ij->i", css, T)
    K = (css - along[:, None] * T) / (safe**2)[:, None]
    kappa = np.linalg.norm(K, axis=1)
    stop = ~good
    tangentless = ~good
    if cap:
        stop |= kappa * length > KAPPA_STOP
    if np.any(stop) and chord:
        tl, tr = chord_tangents(curve, s, np.zeros_like(s), np.ones_like(s))
        T[stop & ~good] = np.where((s >= 1.0)[:, None], tl, tr)[stop & ~good]
        good = good | stop
    if np.any(stop):
        # where c_s vanishes, c_s ~ (s - s*) c_ss: the tangent after the point is
        # +c_ss, before it -c_ss (used at s = 1, where only "before" exists)
        side = np.where(s >= 1.0, -1.0, 1.0)
        for src in (css, cs):
            n = np.linalg.norm(src, axis=1)
            fix = stop & (n > 0.0) & ~good
            T[fix] = side[fix, None] * src[fix] / n[fix, None]
            good = good | fix
        dead = stop & ~good
        T[dead] = 0.0
        T[dead, 0] = 1.0
        K[stop] = 0.0
        kappa[tangentless] = np.inf  # a capped curvature keeps its (finite) value
    return sp, T, K, kappa, stop


@dataclass
class PathTable:
    """Geometry on a grid in s and on ``check_factor`` times denser points.

    Attributes
    ----------
    s, sigma : numpy.ndarray, shape (M,)
        Fine parameters and their arc lengths (m), ``M = N F + 1`` for ``N``
        grid intervals of ``F`` sub-intervals; grid point ``k`` is fine point
        ``k F``.
    speed_s : numpy.ndarray, shape (M,)
        ``|c_s|`` (m per unit s).
    T, K : numpy.ndarray, shape (M, d)
        Unit tangent and curvature vector (1/m).
    kappa : numpy.ndarray, shape (M,)
    stop : numpy.ndarray of bool, shape (M,)
    factor : int
        ``F``.
    K_left, kappa_left : numpy.ndarray, shape (N + 1, d) and (N + 1,)
        Left limits of ``K`` and ``kappa`` at the grid points (the values above
        are the right ones; they differ where the curvature jumps, at a joint
        that is only C1); 0 at stops.
    """

    curve: Any
    s: np.ndarray
    sigma: np.ndarray
    speed_s: np.ndarray
    T: np.ndarray
    K: np.ndarray
    kappa: np.ndarray
    stop: np.ndarray
    factor: int
    K_left: np.ndarray
    kappa_left: np.ndarray

    @classmethod
    def build(cls, curve: Any, grid: np.ndarray, factor: int, length: float) -> PathTable:
        """The table of ``curve`` for grid parameters ``grid`` (increasing, from 0 to 1)."""
        n = grid.shape[0] - 1
        j = np.arange(factor) / factor
        fine = (grid[:-1, None] + np.diff(grid)[:, None] * j[None, :]).ravel()
        fine = np.append(fine, 1.0)
        seg = arc_lengths(curve, fine[:-1], fine[1:])
        sigma = np.concatenate([[0.0], np.cumsum(seg)])
        sp, T, K, kappa, stop = frame(curve, fine, length)
        # the left limits at the grid points (the curvature of a C1 joint jumps),
        # and corners: a grid point whose tangent just before it differs from its
        # own (a joint of the curve's pieces: a polyline's vertex, a C0 knot, a cusp)
        all_g = np.arange(n + 1) * factor
        K_left = K[all_g].copy()
        kappa_left = kappa[all_g].copy()
        gi = all_g[1:-1]
        if gi.size:
            before = fine[gi] - CORNER_STEP * (fine[gi] - fine[gi - factor])
            _, Tl, Kl, kl, sl = frame(curve, before, length, speed_max=float(sp.max()), cap=False)
            K_left[1:-1] = np.where(sl[:, None], 0.0, Kl)
            kappa_left[1:-1] = np.where(sl, 0.0, kl)
            cos = np.einsum("ij,ij->i", Tl, T[gi])
            sharp = cos < math.cos(CORNER_RAD)
            stop[gi[sharp]] = True
            K[gi[sharp]] = 0.0
            kappa[gi[sharp]] = np.inf
        gstop = stop[all_g]
        K_left[gstop] = 0.0
        kappa_left[gstop] = 0.0
        return cls(curve, fine, sigma, sp, T, K, kappa, stop, factor, K_left, kappa_left)

    @property
    def grid_index(self) -> np.ndarray:
        """Fine indices of the grid points."""
        return np.arange(0, self.s.shape[0], self.factor)

    def invert(self, sigma: np.ndarray, iters: int = 60) -> np.ndarray:
        """Parameters ``s`` with ``sigma(s) = sigma`` (vectorised), shape like ``sigma``.

        The fine table brackets every query; Newton steps on
        ``f(s) = sigma_j + int_{s_j}^{s} |c_s| - sigma`` (Gauss-Legendre) refine the
        linear guess while they stay inside the bracket and at least halve it,
        bisection otherwise (so it converges even where ``|c_s|`` vanishes like
        a power of ``s - s*``), until ``|f| <= 1e-14 L``.
        """
        q = np.array(sigma, dtype=float, ndmin=1)
        tab_s, tab_sig = self.s, self.sigma
        j = np.clip(np.searchsorted(tab_sig, q, side="right") - 1, 0, tab_s.shape[0] - 2)
        lo, hi = tab_s[j], tab_s[j + 1]
        sig0, sig1 = tab_sig[j], tab_sig[j + 1]
        q = np.clip(q, sig0, sig1)
        span = sig1 - sig0
        w = np.where(span > 0.0, (q - sig0) / np.where(span > 0.0, span, 1.0), 0.0)
        s = lo + w * (hi - lo)
        a, b = lo.copy(), hi.copy()
        tol = 1e-14 * max(float(tab_sig[-1]), 1e-300)
        live = np.flatnonzero(span > 0.0)
        for _ in range(iters):
            if live.size == 0:
                break
            sl = s[live]
            f = sig0[live] + arc_lengths(self.curve, lo[live], sl) - q[live]
            keep = np.abs(f) > tol
            live, sl, f = live[keep], sl[keep], f[keep]
            if live.size == 0:
                break
            a[live] = np.where(f < 0.0, sl, a[live])
            b[live] = np.where(f > 0.0, sl, b[live])
            d = np.linalg.norm(self.curve(sl, 1), axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.where(d > 0.0, sl - f / d, np.nan)
            al, bl = a[live], b[live]
            ok = (
                np.isfinite(step)
                & (step > al)
                & (step < bl)
                & (np.abs(step - sl) <= 0.5 * (bl - al))
            )
            s[live] = np.where(ok, step, 0.5 * (al + bl))
            done = (bl - al) <= 4.0 * np.spacing(np.maximum(np.abs(bl), 1e-300))
            live = live[~done]
        return s.reshape(np.shape(sigma))

    def sigma_at(self, s: np.ndarray) -> np.ndarray:
        """Arc length (m) at parameters ``s``: the fine table plus quadrature from its node below."""
        s = np.asarray(s, dtype=float)
        j = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, self.s.shape[0] - 2)
        return self.sigma[j] + arc_lengths(self.curve, self.s[j], np.maximum(s, self.s[j]))


def chord_tangents(
    curve: Any, s: np.ndarray, left: np.ndarray, right: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One-sided unit tangents at ``s`` from short chords towards ``left`` and ``right``.

    ``T- = (c(s) - c(s - d-)) / |.|`` and ``T+ = (c(s + d+) - c(s)) / |.|`` with
    ``d = min(CHORD_STEP, |s - neighbour|)`` in the curve's parameter: robust
    where ``c_s`` (and ``c_ss``) vanish -- the chord then follows the first
    derivative that does not, and even a triple point's ``|c(s + d) - c(s)| ~
    d^3`` stays far above rounding -- and within ``O(d)`` of the tangent elsewhere.  A side
    without a neighbour (``left == s`` or ``right == s``) takes the other side's.
    """
    s = np.asarray(s, dtype=float)
    p = curve(s, 0)
    scale = 1.0 + float(np.max(np.abs(p))) if p.size else 1.0
    step = CHORD_STEP
    tl = np.zeros_like(p)
    tr = np.zeros_like(p)
    for _ in range(5):  # a stationary stretch (coincident control points): longer chords
        dl = np.clip(s - np.minimum(step, s - left), 0.0, 1.0)
        dr = np.clip(s + np.minimum(step, right - s), 0.0, 1.0)
        nl0 = np.linalg.norm(tl, axis=1)
        nr0 = np.linalg.norm(tr, axis=1)
        tiny = 1e-12 * scale
        tl = np.where((nl0 > tiny)[:, None], tl, p - curve(dl, 0))
        tr = np.where((nr0 > tiny)[:, None], tr, curve(dr, 0) - p)
        if np.all(np.linalg.norm(tl, axis=1) > tiny) and np.all(np.linalg.norm(tr, axis=1) > tiny):
            break
        step *= 10.0
    nl = np.linalg.norm(tl, axis=1)
    nr = np.linalg.norm(tr, axis=1)
    tl = np.where(nl[:, None] > 0.0, tl / np.where(nl > 0.0, nl, 1.0)[:, None], 0.0)
    tr = np.where(nr[:, None] > 0.0, tr / np.where(nr > 0.0, nr, 1.0)[:, None], 0.0)
    tl = np.where((nl > 0.0)[:, None], tl, tr)
    tr = np.where((nr > 0.0)[:, None], tr, tl)
    return tl, tr


class LiveCurve:
    """The curve with its stationary pieces cut out, over ``r in [0, 1]``.

    A piece of zero length (four or more coincident control points of a cubic,
    a duplicated Bezier segment) is a single point of the path but a whole
    interval of ``s``; arc-length tables and grids are simpler without it.  The
    live pieces ``[b_i, b_{i+1}]`` keep their order and are mapped linearly
    onto consecutive intervals of ``r`` (widths proportional to theirs), so
    positions are the curve's own and ``d^k c / dr^k = (ds/dr)^k d^k c / ds^k``
    with ``ds/dr`` constant per piece.
    """

    kind = "bezier"  # for :func:`breakpoints`: its pieces are given by ``breaks``

    def __init__(self, curve: Any, b: np.ndarray, live: np.ndarray) -> None:
        self._curve = curve
        s0, s1 = b[:-1][live], b[1:][live]
        w = s1 - s0
        r = np.concatenate([[0.0], np.cumsum(w)]) / float(w.sum())
        r[-1] = 1.0
        self._s0, self._r0 = s0, r[:-1]
        self._scale = w / np.diff(r)  # ds/dr per live piece
        self.breaks = r

    @property
    def base(self) -> Any:
        """The original curve."""
        return self._curve

    def to_s(self, r: np.ndarray) -> np.ndarray:
        """The original curve's parameters of ``r``."""
        rr = np.clip(np.asarray(r, dtype=float), 0.0, 1.0)
        i = np.clip(np.searchsorted(self.breaks, rr, side="right") - 1, 0, self._s0.shape[0] - 1)
        return np.clip(self._s0[i] + (rr - self._r0[i]) * self._scale[i], 0.0, 1.0)

    def __call__(self, r: Any, order: int = 0) -> np.ndarray:
        rr = np.asarray(r, dtype=float)
        scalar = rr.ndim == 0
        rr = np.clip(np.atleast_1d(rr), 0.0, 1.0)
        i = np.clip(np.searchsorted(self.breaks, rr, side="right") - 1, 0, self._s0.shape[0] - 1)
        s = np.clip(self._s0[i] + (rr - self._r0[i]) * self._scale[i], 0.0, 1.0)
        out = self._curve(s, order)
        if order:
            out = out * (self._scale[i] ** order)[:, None]
        return out[0] if scalar else out
