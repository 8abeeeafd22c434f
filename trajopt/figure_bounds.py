"""Certified maxima of pitch, curvature and speed over Bezier pieces (part of the certificate).

:func:`trajopt.certify` samples an object densely; this module bounds the
tangent figures for *every* parameter value of every polynomial piece, not
only at the samples.  It is plain numpy and shares nothing with the
planners, the smoothers or the compiled kernels.

Method
------
A piece ``c(u) = sum_k B_{k,p}(u) P_k``, ``u in [0, 1]``, has the hodograph
``c'(u) = sum_k B_{k,p-1}(u) Q_k``, ``Q_k = p (P_{k+1} - P_k)``, and
``c''(u) = sum_k B_{k,p-2}(u) R_k``, ``R_k = (p - 1)(Q_{k+1} - Q_k)``.
Products of Bernstein polynomials are Bernstein polynomials,

.. math:: \\Big(\\sum_i B_{i,a} A_i\\Big)\\Big(\\sum_j B_{j,b} C_j\\Big)
          = \\sum_{l=0}^{a+b} B_{l,a+b}
            \\sum_{i+j=l} \\frac{\\binom{a}{i}\\binom{b}{j}}{\\binom{a+b}{l}} A_i C_j,

and a polynomial whose Bernstein coefficients are all ``>= 0`` is ``>= 0``
on ``[0, 1]`` (convex-hull property).  Each figure's limit is written as a
polynomial inequality and tested that way on the coefficients:

pitch ``<= gamma`` (3D), ``T = tan gamma``
    ``G(u) = T^2 (x'^2 + y'^2) + nu^2 - z'^2 >= 0``;
curvature ``<= K``, ``kappa = |c' x c''| / |c'|^3``
    ``F(u) = K^2 |c'|^6 + nu^2 (|c'|^2 + |c''|^2) - |c' x c''|^2 >= 0``
    (all terms elevated to degree ``6 (p - 1)``);
speed ``<= V`` (trajectories, piece of duration ``w``)
    ``V^2 w^2 - |c'|^2 >= 0``.

``nu`` is a noise floor of a few ulps of the piece's largest coordinate
(``nu = NOISE_ULPS p^2 eps max_k |P_k|_inf``, metres in the piece's own
parameter): it keeps the rounding of exactly straight or level control
points from reading as curvature or pitch.  The figures *found* at points
use the same floor, ``pitch = atan2(max(0, |z'| - nu), |(x', y')|)`` and
``kappa = sqrt(max(0, |c' x c''|^2 - nu^2 (|c'|^2 + |c''|^2))) / |c'|^3``,
so the test and the values agree: ``G >= 0`` (``F >= 0``) on a piece is
exactly "the figure is ``<=`` its limit everywhere on it".

Refinement
----------
Pieces whose coefficients are not all ``>= 0`` are halved by de Casteljau
(the coefficients of the halves converge to the polynomial's values,
quadratically in the width) and tested again; every new midpoint is
evaluated, so the largest value *found* grows towards the true maximum.
The refinement stops when every piece passes (the limit is certified),
when a point found breaks the limit (a true violation), or when
``max_refine`` subdivisions would be exceeded (not certified).  Without a
limit the target is the largest value found times ``1 + FIGURE_RTOL``, so
the reported maximum is certified within that relative precision.

Parts of a piece with no tangent -- where ``|c'|`` is at most
``tangent_floor`` on a whole sub-piece (a stationary point of the
parameterisation, a vehicle at rest) -- are dropped for pitch and
curvature: they have no direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from trajopt.core.curve import bernstein

__all__ = [
    "FIGURE_RTOL",
    "NOISE_ULPS",
    "FigureBound",
    "max_accel",
    "max_curvature",
    "max_pitch",
    "max_speed",
    "noise_floor",
]

#: Without a limit, the maximum is certified within this relative precision.
FIGURE_RTOL = 1e-3
#: Noise floor ``nu`` in units of ``p^2 eps max|P|`` (see the module docstring).
NOISE_ULPS = 16.0
_EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class FigureBound:
    """Largest value of a figure found on Bezier pieces, and its certified upper bound.

    Attributes
    ----------
    value : float
        Largest value found (at the given points and at every subdivision point).
    piece, u : int, float
        Where ``value`` is attained: piece index and local parameter in [0, 1];
        ``piece = -1`` when no point has the figure (no tangent anywhere).
    upper : float
        Certified upper bound over every parameter value: the target every
        piece passed (the limit, or ``value (1 + FIGURE_RTOL)`` without one);
        ``inf`` when the refinement did not conclude (a point broke the limit,
        or the cap was reached).
    subdivisions : int
        de Casteljau halvings made.
    capped : bool
        True when ``max_refine`` stopped the refinement before it concluded.
    """

    value: float
    piece: int
    u: float
    upper: float
    subdivisions: int
    capped: bool


# ---------------------------------------------------------------------------------------------
# Bernstein algebra
# ---------------------------------------------------------------------------------------------
@lru_cache(maxsize=64)
def _product_weights(a: int, b: int) -> np.ndarray:
    """``W[l, i, j] = C(a, i) C(b, j) / C(a + b, l)`` for ``i + j = l``, shape (a+b+1, a+1, b+1)."""
    w = np.zeros((a + b + 1, a + 1, b + 1))
    for i in range(a + 1):
        for j in range(b + 1):
            w[i + j, i, j] = math.comb(a, i) * math.comb(b, j) / math.comb(a + b, i + j)
    w.setflags(write=False)
    return w


@lru_cache(maxsize=64)
def _elevation(n: int, m: int) -> np.ndarray:
    """Degree elevation ``n -> m``: ``E[k, i] = C(n, i) C(m - n, k - i) / C(m, k)``, shape (m+1, n+1)."""
    e = np.zeros((m + 1, n + 1))
    for k in range(m + 1):
        for i in range(max(0, k - (m - n)), min(n, k) + 1):
            e[k, i] = math.comb(n, i) * math.comb(m - n, k - i) / math.comb(m, k)
    e.setflags(write=False)
    return e


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Coefficients of ``A(u) . B(u)`` for vector polynomials (m, a+1, d), (m, b+1, d)."""
    w = _product_weights(a.shape[1] - 1, b.shape[1] - 1)
    return np.einsum("lij,mij->ml", w, np.einsum("mid,mjd->mij", a, b))


def _mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Coefficients of ``A(u) B(u)`` for scalar polynomials (m, a+1), (m, b+1)."""
    w = _product_weights(a.shape[1] - 1, b.shape[1] - 1)
    return np.einsum("lij,mi,mj->ml", w, a, b)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Coefficients of ``A(u) x B(u)``: (m, a+b+1, 3) in 3D, (m, a+b+1, 1) in 2D."""
    w = _product_weights(a.shape[1] - 1, b.shape[1] - 1)
    if a.shape[2] == 2:
        c = a[:, :, None, 0] * b[:, None, :, 1] - a[:, :, None, 1] * b[:, None, :, 0]
        return np.einsum("lij,mij->ml", w, c)[:, :, None]
    c = np.cross(a[:, :, None, :], b[:, None, :, :])
    return np.einsum("lij,mijd->mld", w, c)


def _elevate(c: np.ndarray, m: int) -> np.ndarray:
    """Scalar coefficients (k, n+1) elevated to degree m."""
    return c @ _elevation(c.shape[1] - 1, m).T


def _hodograph(ctrl: np.ndarray) -> np.ndarray:
    return (ctrl.shape[1] - 1) * np.diff(ctrl, axis=1)


def _split(ctrl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """de Casteljau at ``u = 1/2``: control points of both halves, each (m, p + 1, d)."""
    rows = [ctrl]
    for _ in range(ctrl.shape[1] - 1):
        rows.append(0.5 * (rows[-1][:, :-1] + rows[-1][:, 1:]))
    left = np.stack([r[:, 0] for r in rows], axis=1)
    right = np.stack([r[:, -1] for r in rows[::-1]], axis=1)
    return left, right


def _derivs(ctrl: np.ndarray, piece: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``c'(u)``, ``c''(u)`` of the pieces ``piece`` at ``u`` (w.r.t. the piece's own parameter)."""
    p = ctrl.shape[1] - 1
    q = _hodograph(ctrl)[piece]
    d1 = np.einsum("mk,mkd->md", bernstein(p - 1, u), q)
    if p >= 2:
        r = _hodograph(q)
        d2 = np.einsum("mk,mkd->md", bernstein(p - 2, u), r)
    else:
        d2 = np.zeros_like(d1)
    return d1, d2


def noise_floor(ctrl: np.ndarray) -> np.ndarray:
    """``nu`` of every piece (m): ``NOISE_ULPS p^2 eps max_k |P_k|_inf``."""
    p = ctrl.shape[1] - 1
    return NOISE_ULPS * max(p, 1) ** 2 * _EPS * np.abs(ctrl).max(axis=(1, 2))


# ---------------------------------------------------------------------------------------------
# The refinement
# ---------------------------------------------------------------------------------------------
def _refine(
    ctrl: np.ndarray,
    live: np.ndarray,
    piece: np.ndarray,
    u: np.ndarray,
    figure: Any,
    passes: Any,
    drop: Any,
    limit: float | None,
    max_refine: int,
) -> FigureBound:
    """Largest ``figure`` over the pieces ``live``, certified against ``limit`` (see module).

    ``figure(piece, u)`` -> values at points (``nan`` where it has no value);
    ``passes(sub_ctrl, piece, rho, target)`` -> bool per sub-piece (the test);
    ``drop(sub_ctrl, piece, rho)`` -> bool per sub-piece (no tangent on it).
    ``rho`` is the width of a sub-piece in its piece's parameter.
    """
    sel = live[piece]
    piece, u = piece[sel], u[sel]
    value, at_piece, at_u = -math.inf, -1, 0.0
    if piece.size:
        vals = figure(piece, u)
        if np.any(np.isfinite(vals)):
            k = int(np.nanargmax(vals))
            value, at_piece, at_u = float(vals[k]), int(piece[k]), float(u[k])

    def target_of(v: float) -> float:
        if limit is not None:
            return limit
        return max(v, 0.0) * (1.0 + FIGURE_RTOL)

    idx = np.flatnonzero(live)
    c, a, rho = ctrl[idx], np.zeros(idx.size), np.ones(idx.size)
    target = target_of(value)
    keep = ~drop(c, idx, rho)
    c, idx, a, rho = c[keep], idx[keep], a[keep], rho[keep]
    ok = passes(c, idx, rho, target)
    c, idx, a, rho = c[~ok], idx[~ok], a[~ok], rho[~ok]
    subdivisions, capped = 0, False
    while idx.size:
        if limit is not None and value > limit:
            break  # a point breaks the limit: a true violation
        if subdivisions + idx.size > max_refine:
            capped = True
            break
        left, right = _split(c)
        subdivisions += idx.size
        mid = a + 0.5 * rho
        vals = figure(idx, mid)
        if np.any(np.isfinite(vals)):
            k = int(np.nanargmax(vals))
            if vals[k] > value:
                value, at_piece, at_u = float(vals[k]), int(idx[k]), float(mid[k])
        target = target_of(value)
        c = np.concatenate([left, right])
        idx = np.concatenate([idx, idx])
        a = np.concatenate([a, mid])
        rho = np.concatenate([0.5 * rho, 0.5 * rho])
        keep = ~drop(c, idx, rho)
        c, idx, a, rho = c[keep], idx[keep], a[keep], rho[keep]
        ok = passes(c, idx, rho, target)
        c, idx, a, rho = c[~ok], idx[~ok], a[~ok], rho[~ok]
    upper = math.inf if idx.size else target
    if value == -math.inf:
        value = 0.0
    return FigureBound(value, at_piece, at_u, max(upper, value), subdivisions, capped)


def _no_tangent(ctrl: np.ndarray, floor: np.ndarray) -> Any:
    """``drop`` of a sub-piece whose hodograph is within ``floor`` (piece units) of zero."""

    def drop(c: np.ndarray, piece: np.ndarray, rho: np.ndarray) -> np.ndarray:
        q = np.linalg.norm(_hodograph(c), axis=2).max(axis=1)
        return q <= floor[piece] * rho

    return drop


def max_pitch(
    ctrl: np.ndarray,
    piece: np.ndarray,
    u: np.ndarray,
    *,
    limit_deg: float | None,
    max_refine: int,
    tangent_floor: np.ndarray,
    live: np.ndarray | None = None,
) -> FigureBound:
    """Largest pitch ``atan(|z'| / |(x', y')|)`` (deg) over 3D Bezier pieces (see the module).

    Parameters
    ----------
    ctrl : numpy.ndarray, shape (m, p + 1, 3)
    piece, u : numpy.ndarray, shape (k,)
        Points evaluated first (the dense samples): piece index and local parameter.
    limit_deg : float or None
        The limit certified against; ``None``: refine to ``FIGURE_RTOL``.
    max_refine : int
    tangent_floor : numpy.ndarray, shape (m,)
        ``|c'|`` (piece units) at or below which a point has no tangent.
    live : numpy.ndarray of bool, shape (m,), optional
        Pieces to consider (default all).
    """
    m = ctrl.shape[0]
    live = np.ones(m, bool) if live is None else live
    nu = noise_floor(ctrl)
    if limit_deg is not None and limit_deg >= 90.0:
        limit_deg = None  # every direction has pitch <= 90

    def figure(pc: np.ndarray, uu: np.ndarray) -> np.ndarray:
        d1, _ = _derivs(ctrl, pc, uu)
        speed = np.linalg.norm(d1, axis=1)
        z = np.maximum(np.abs(d1[:, 2]) - nu[pc], 0.0)
        out = np.degrees(np.arctan2(z, np.hypot(d1[:, 0], d1[:, 1])))
        return np.where(speed > tangent_floor[pc], out, np.nan)

    def passes(c: np.ndarray, pc: np.ndarray, rho: np.ndarray, target: float) -> np.ndarray:
        if target >= 90.0:
            return np.ones(c.shape[0], bool)
        t2 = math.tan(math.radians(target)) ** 2
        q = _hodograph(c)
        sxy = _dot(q[:, :, :2], q[:, :, :2])
        szz = _dot(q[:, :, 2:], q[:, :, 2:])
        g = t2 * sxy + ((nu[pc] * rho) ** 2)[:, None] - szz
        return g.min(axis=1) >= 0.0

    limit = None if limit_deg is None else limit_deg * (1.0 + 1e-9)
    return _refine(
        ctrl, live, piece, u, figure, passes, _no_tangent(ctrl, tangent_floor), limit, max_refine
    )


def max_curvature(
    ctrl: np.ndarray,
    piece: np.ndarray,
    u: np.ndarray,
    *,
    limit: float | None,
    max_refine: int,
    tangent_floor: np.ndarray,
    live: np.ndarray | None = None,
) -> FigureBound:
    """Largest curvature ``|c' x c''| / |c'|^3`` (1/m) over Bezier pieces of degree >= 2.

    Parameters as :func:`max_pitch` (``limit`` in 1/m).  Degree-1 pieces
    are straight: their curvature is 0 (corners between pieces are the
    caller's business).
    """
    m, p = ctrl.shape[0], ctrl.shape[1] - 1
    live = np.ones(m, bool) if live is None else live
    if p < 2:
        return FigureBound(0.0, -1, 0.0, 0.0, 0, False)
    nu = noise_floor(ctrl)
    deg = 6 * (p - 1)

    def figure(pc: np.ndarray, uu: np.ndarray) -> np.ndarray:
        d1, d2 = _derivs(ctrl, pc, uu)
        s = np.einsum("ij,ij->i", d1, d1)
        if d1.shape[1] == 2:
            x2 = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) ** 2
        else:
            x2 = (np.cross(d1, d2) ** 2).sum(axis=1)
        num = np.maximum(x2 - nu[pc] ** 2 * (s + np.einsum("ij,ij->i", d2, d2)), 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.sqrt(num) / s**1.5
        return np.where(np.sqrt(s) > tangent_floor[pc], out, np.nan)

    def passes(c: np.ndarray, pc: np.ndarray, rho: np.ndarray, target: float) -> np.ndarray:
        q = _hodograph(c)
        r = _hodograph(q)
        s = _dot(q, q)
        s3 = _mul(_mul(s, s), s)
        s2 = _dot(r, r)
        x = _cross(q, r)
        xx = _dot(x, x)
        noise = (nu[pc] ** 2)[:, None] * (
            (rho**4)[:, None] * _elevate(s, deg) + (rho**2)[:, None] * _elevate(s2, deg)
        )
        f = target**2 * s3 + noise - _elevate(xx, deg)
        return f.min(axis=1) >= 0.0

    return _refine(
        ctrl,
        live,
        piece,
        u,
        figure,
        passes,
        _no_tangent(ctrl, tangent_floor),
        None if limit is None else limit * (1.0 + 1e-9),
        max_refine,
    )


def max_speed(
    ctrl: np.ndarray,
    width: np.ndarray,
    piece: np.ndarray,
    u: np.ndarray,
    *,
    limit: float | None,
    max_refine: int,
) -> FigureBound:
    """Largest speed ``|c'(u)| / w`` (m/s) over time pieces of durations ``width`` (s)."""
    m = ctrl.shape[0]

    def figure(pc: np.ndarray, uu: np.ndarray) -> np.ndarray:
        d1, _ = _derivs(ctrl, pc, uu)
        return np.linalg.norm(d1, axis=1) / width[pc]

    def passes(c: np.ndarray, pc: np.ndarray, rho: np.ndarray, target: float) -> np.ndarray:
        q = _hodograph(c)
        f = (target * width[pc] * rho) ** 2 - np.einsum("mkd,mkd->mk", q, q).max(axis=1)
        # |c'|^2 <= max_k |Q_k|^2 on the hull; the Bernstein form of |c'|^2 is tighter:
        tight = ((target * width[pc] * rho) ** 2)[:, None] - _dot(q, q)
        return (f >= 0.0) | (tight.min(axis=1) >= 0.0)

    def drop(c: np.ndarray, pc: np.ndarray, rho: np.ndarray) -> np.ndarray:
        return np.zeros(c.shape[0], bool)

    return _refine(
        ctrl,
        np.ones(m, bool),
        piece,
        u,
        figure,
        passes,
        drop,
        None if limit is None else limit * (1.0 + 1e-9),
        max_refine,
    )


def max_accel(ctrl: np.ndarray, width: np.ndarray) -> FigureBound:
    """Largest ``|c''(u)| / w^2`` (m/s^2) over *cubic* time pieces: exact.

    ``c''`` of a cubic is linear in ``u`` and ``|.|`` is convex, so the
    maximum over a piece is at one of its ends.  The noise floor ``nu`` of
    the piece is taken off ``|c''|`` (piece units): rounding of exactly
    uniform control points is not an acceleration.
    """
    if ctrl.shape[1] != 4:  # pragma: no cover - trajectories are cubic
        raise ValueError("max_accel: cubic pieces only")
    r = _hodograph(_hodograph(ctrl))  # (m, 2, d)
    mag = np.maximum(np.linalg.norm(r, axis=2) - noise_floor(ctrl)[:, None], 0.0)
    acc = mag / (width**2)[:, None]
    k = int(np.argmax(acc))
    i, end = divmod(k, 2)
    value = float(acc[i, end])
    return FigureBound(value, i, float(end), value, 0, False)
