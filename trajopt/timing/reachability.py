"""TOPP-RA's two passes in numpy: controllable sets by Fourier-Motzkin elimination, greedy forward.

The algorithm is Pham & Pham's (2018) reachability analysis, the same problem
toppra solves with its ``seidel`` wrapper; only the stage LPs are solved
differently.  At stage ``i`` (grid point ``s_i``, ``Delta_i = s_{i+1} - s_i``)
the variables are ``u = sddot`` and ``x = sdot^2``, and the constraints are
toppra's canonical rows

.. math:: \\alpha_{ik} u + \\beta_{ik} x \\le \\gamma_{ik} \\quad (k = 1..R), \\qquad
          \\underline x_i \\le x \\le \\overline x_i, \\qquad |u| \\le 10^8,

(``alpha = a F^T``, ``beta = b F^T``, ``gamma = g - c F^T``; toppra's
variable box of ``1e8``), and, towards the next stage,
``k_0 \\le x + 2 \\Delta_i u \\le k_1`` with ``[k_0, k_1] = K_{i+1}``.

**Backward pass.**  The controllable set ``K_i`` is the projection of that
polygon on the ``x`` axis, an interval.  Eliminating ``u`` (Fourier-Motzkin):
every pair of a row with ``alpha_p > 0`` (an upper bound of ``u``) and a row
with ``alpha_m < 0`` (a lower bound) gives, with the non-negative weights
``alpha_p`` and ``-alpha_m``,

.. math:: (\\alpha_p \\beta_m - \\alpha_m \\beta_p)\\, x \\le
          \\alpha_p \\gamma_m - \\alpha_m \\gamma_p ,

and the rows with ``alpha = 0`` are bounds of ``x`` already; the projection
is exactly the intersection of these half-lines (a point ``x`` has a
feasible ``u`` iff every lower bound of ``u`` is below every upper bound).
The pairs among the stage's own rows do not depend on ``K_{i+1}`` and are
reduced for all stages at once; only the pairs with the two rows of
``K_{i+1}`` are evaluated stage by stage (each an affine function of
``k_1`` or ``k_0``), so a stage costs a few numpy reductions of ``R``
numbers.  Both ends of ``K_i`` come out of one elimination (toppra solves two
LPs).  A coefficient within ``1e-12`` of its scale is zero; such a row then
only requires its right-hand side to be at least ``-1e-9`` of its scale.

**Forward pass.**  With ``x_i`` fixed, ``u`` ranges over the interval given
by the rows, and the time-optimal choice is its upper end (toppra's forward
LP with ``x_min = x_max = x_i``): ``x_{i+1} = x_i + 2 Delta_i u`` kept exact
(clipped into ``K_{i+1}`` against rounding).

Shares no code with toppra; :mod:`trajopt.timing.toppra_backend` keeps the
toppra route (``solver="seidel"``) as the independent reference of the
tests.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["VAR_MAX", "Forward", "backward", "stage_rows"]

#: toppra's box on every variable (its seidel wrapper's ``VAR_MIN`` / ``VAR_MAX``).
VAR_MAX = 1e8
#: Relative size below which an eliminated coefficient counts as zero.
_ZERO = 1e-12
#: Relative slack of a row whose coefficient vanished, and of the forward pass's test.
_SLACK = 1e-9
#: Stage-row pairs formed at once by the vectorised elimination (bounds its memory).
_BLOCK = 1 << 17


def stage_rows(
    a: np.ndarray | None, b: np.ndarray | None, F: np.ndarray | None, g: np.ndarray | None, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows ``alpha u + beta x <= gamma`` of every grid point, with toppra's box on ``u``.

    Parameters
    ----------
    a, b : numpy.ndarray, shape (n, m) or None
        Canonical coefficients (``c = 0``) of the constraint ``F (a u + b x) <= g``.
    F : numpy.ndarray, shape (R, m) or None
    g : numpy.ndarray, shape (R,) or None
    n : int
        Number of grid points.

    Returns
    -------
    alpha, beta, gamma : numpy.ndarray, shape (n, R + 2)
    """
    r = 0 if F is None else F.shape[0]
    alpha = np.zeros((n, r + 2))
    beta = np.zeros((n, r + 2))
    gamma = np.empty((n, r + 2))
    if F is not None and a is not None and b is not None and g is not None:
        alpha[:, :r] = a @ F.T
        beta[:, :r] = b @ F.T
        gamma[:, :r] = g
    alpha[:, r] = 1.0  # u <= VAR_MAX
    alpha[:, r + 1] = -1.0  # -u <= VAR_MAX
    gamma[:, r:] = VAR_MAX
    return alpha, beta, gamma


def _bound(
    c: np.ndarray, d: np.ndarray, cs: np.ndarray, ds: np.ndarray, axis: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reduce half-lines ``c x <= d`` to ``(lo, hi, bad)`` along ``axis`` (scales ``cs``, ``ds``)."""
    pos = c > _ZERO * cs
    neg = c < -_ZERO * cs
    with np.errstate(divide="ignore", invalid="ignore"):
        q = d / c
    hi = np.where(pos, q, np.inf).min(axis=axis)
    lo = np.where(neg, q, -np.inf).max(axis=axis)
    bad = (~pos & ~neg & (d < -_SLACK * ds)).any(axis=axis)
    return lo, hi, bad


class _Coupling:
    """Per stage, the pairs of the stage's rows with one row of ``K_{i+1}``, affine in its bound.

    The row ``sign (2 Delta u + x) <= sign k`` paired with each stage row of
    the opposite sign of ``alpha`` gives ``c x <= d0 + e k``; this stores, per
    stage, ``x <= A + B k`` (rows with ``c > 0``), ``x >= A + B k`` (``c < 0``)
    and the least ``k`` the vanished rows allow (``kmin``, or the largest ``k``:
    ``kmax``).
    """

    def __init__(
        self, alpha: np.ndarray, beta: np.ndarray, gamma: np.ndarray, two_d: np.ndarray, sign: float
    ) -> None:
        # sign +1: row 2D u + x <= k1, paired with alpha < 0 (weight w = -alpha, 2D on the row)
        # sign -1: row -2D u - x <= -k0, paired with alpha > 0 (weight w = alpha)
        w = np.maximum(-sign * alpha, 0.0)
        mask = w > 0.0
        td = two_d[:, None]
        c = td * beta + sign * w  # x coefficient
        d0 = td * gamma  # right-hand side: d0 + sign * w * k
        e = sign * w
        cs = td * np.abs(beta) + w
        ds = td * np.abs(gamma) + w
        pos = mask & (c > _ZERO * cs)
        neg = mask & (c < -_ZERO * cs)
        zero = mask & ~pos & ~neg
        with np.errstate(divide="ignore", invalid="ignore"):
            a_ = d0 / c
            b_ = e / c
        self.hi_a = np.where(pos, a_, np.inf)
        self.hi_b = np.where(pos, b_, 0.0)
        self.lo_a = np.where(neg, a_, -np.inf)
        self.lo_b = np.where(neg, b_, 0.0)
        # vanished rows: d0 + e k >= -slack ds; e > 0 (sign +1): k >= (-slack ds - d0) / e,
        # e < 0 (sign -1): k <= (slack ds + d0) / w
        with np.errstate(divide="ignore", invalid="ignore"):
            lim = np.where(zero, (-_SLACK * ds - d0) / np.where(zero, e, 1.0), np.nan)
        if sign > 0:
            self.kmin = np.where(zero, lim, -np.inf).max(axis=1)
            self.kmax = np.full(alpha.shape[0], np.inf)
        else:
            self.kmin = np.full(alpha.shape[0], -np.inf)
            self.kmax = np.where(zero, lim, np.inf).min(axis=1)

    def at(self, i: int, k: float) -> tuple[float, float, bool]:
        """``(lo, hi, bad)`` of stage ``i`` for the bound ``k``."""
        hi = float((self.hi_a[i] + self.hi_b[i] * k).min())
        lo = float((self.lo_a[i] + self.lo_b[i] * k).max())
        bad = not (self.kmin[i] <= k <= self.kmax[i])
        return lo, hi, bad


def _static_sets(
    alpha: np.ndarray, beta: np.ndarray, gamma: np.ndarray, xbound: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per stage the projection of its own rows and ``xbound`` on ``x``: ``(lo, hi, bad)``."""
    n, r = alpha.shape
    lo = np.maximum(xbound[:, 0], -VAR_MAX)
    hi = np.minimum(xbound[:, 1], VAR_MAX)
    bad = np.zeros(n, dtype=bool)
    # rows with alpha = 0 are x bounds as they stand
    z = alpha == 0.0
    if z.any():
        l0, h0, b0 = _bound(
            np.where(z, beta, 0.0), np.where(z, gamma, 1.0), np.abs(beta), np.abs(gamma), axis=1
        )
        lo, hi, bad = np.maximum(lo, l0), np.minimum(hi, h0), bad | b0
    # only (alpha > 0, alpha < 0) pairs eliminate u: sort every stage's rows by alpha and pair
    # the leading kp columns (all its positive rows) with the trailing km (all its negative
    # ones); the other pairs in those blocks are masked out (no constraint)
    order = np.argsort(-alpha, axis=1, kind="stable")
    sa = np.take_along_axis(alpha, order, axis=1)
    sb = np.take_along_axis(beta, order, axis=1)
    sg = np.take_along_axis(gamma, order, axis=1)
    kp = int((alpha > 0.0).sum(axis=1).max(initial=0))
    km = int((alpha < 0.0).sum(axis=1).max(initial=0))
    if kp == 0 or km == 0:
        return lo, hi, bad
    wp = np.maximum(sa[:, :kp], 0.0)
    wm = np.maximum(-sa[:, r - km :], 0.0)
    bp_, gp_ = sb[:, :kp], sg[:, :kp]
    bm_, gm_ = sb[:, r - km :], sg[:, r - km :]
    step = max(1, _BLOCK // (kp * km))
    for s in range(0, n, step):
        sl = slice(s, s + step)
        p, m = wp[sl, :, None], wm[sl, None, :]
        bp, bm = bp_[sl, :, None], bm_[sl, None, :]
        gp, gm = gp_[sl, :, None], gm_[sl, None, :]
        # a pair eliminates u only when both weights are positive; others are no constraint
        valid = ((p > 0.0) & (m > 0.0)).reshape(p.shape[0], -1)
        c = (p * bm + m * bp).reshape(p.shape[0], -1)
        d = (p * gm + m * gp).reshape(p.shape[0], -1)
        cs = (p * np.abs(bm) + m * np.abs(bp)).reshape(p.shape[0], -1)
        pos = valid & (c > _ZERO * cs)
        neg = valid & (c < -_ZERO * cs)
        with np.errstate(divide="ignore", invalid="ignore"):
            q = d / c
        h1 = np.where(pos, q, np.inf).min(axis=1)
        l1 = np.where(neg, q, -np.inf).max(axis=1)
        zero = valid & ~pos & ~neg & (d < 0.0)
        if zero.any():  # a vanished coefficient: its right-hand side must be >= -slack
            ds = (p * np.abs(gm) + m * np.abs(gp)).reshape(p.shape[0], -1)
            b1 = (zero & (d < -_SLACK * ds)).any(axis=1)
            bad[sl] |= b1
        lo[sl], hi[sl] = np.maximum(lo[sl], l1), np.minimum(hi[sl], h1)
    return lo, hi, bad


def backward(
    alpha: np.ndarray,
    beta: np.ndarray,
    gamma: np.ndarray,
    xbound: np.ndarray,
    deltas: np.ndarray,
    x_end: float,
) -> np.ndarray:
    """Controllable sets ``K`` (N + 1, 2); NaN rows from the first empty set on (going back).

    ``K_N = {x_end}``; ``K_i`` is the projection described in the module
    docstring, with its lower end raised to 0 (``x = sdot^2``).
    """
    n = deltas.shape[0]
    K = np.full((n + 1, 2), np.nan)
    K[n] = x_end
    a, b, g = alpha[:n], beta[:n], gamma[:n]
    slo, shi, sbad = _static_sets(a, b, g, xbound[:n])
    two_d = 2.0 * deltas
    up = _Coupling(a, b, g, two_d, +1.0)
    down = _Coupling(a, b, g, two_d, -1.0)
    # ending at rest with (u = 0, x = 0) feasible at every stage (gamma >= 0 and no
    # positive lower bound of x: true of every limit retime builds, checked here, not
    # assumed), every K_i is [0, max] and the pairs with the lower row of K_{i+1}
    # (k_0 = 0) are evaluated at once; otherwise stage by stage
    rest = bool(x_end == 0.0 and np.all(g >= 0.0) and np.all(xbound[:n, 0] <= 0.0))
    if rest:
        r_lo = (down.lo_a).max(axis=1)
        r_hi = (down.hi_a).min(axis=1)
        r_bad = ~((down.kmin <= 0.0) & (0.0 <= down.kmax))
    k0, k1 = float(x_end), float(x_end)
    for i in range(n - 1, -1, -1):
        if sbad[i] or k0 > k1:
            break
        lo1, hi1, bad1 = up.at(i, k1)
        if rest:
            lo0, hi0, bad0 = float(r_lo[i]), float(r_hi[i]), bool(r_bad[i])
        else:
            lo0, hi0, bad0 = down.at(i, k0)
        if bad1 or bad0:
            break
        lo = max(float(slo[i]), lo1, lo0, 0.0)
        hi = min(float(shi[i]), hi1, hi0)
        if not (math.isfinite(hi) and lo <= hi + _SLACK * max(1.0, abs(hi))):
            break
        hi = max(hi, 0.0)  # within the slack: the set is the point lo (rounding)
        lo = min(lo, hi)
        K[i, 0], K[i, 1] = lo, hi
        k0, k1 = lo, hi
    return K


class Forward:
    """The forward pass's stage problem: the largest ``u`` at a fixed ``x_i`` (NaN if none)."""

    def __init__(
        self,
        alpha: np.ndarray,
        beta: np.ndarray,
        gamma: np.ndarray,
        xbound: np.ndarray,
        deltas: np.ndarray,
    ) -> None:
        n = deltas.shape[0]
        a, b, g = alpha[:n], beta[:n], gamma[:n]
        up, down, zero = a > 0.0, a < 0.0, a == 0.0
        safe = np.where(zero, 1.0, a)
        # u <= (gamma - beta x) / alpha on rows alpha > 0, >= on rows alpha < 0
        self.up_g = np.where(up, g / safe, np.inf)
        self.up_b = np.where(up, b / safe, 0.0)
        self.dn_g = np.where(down, g / safe, -np.inf)
        self.dn_b = np.where(down, b / safe, 0.0)
        self.z_b = np.where(zero, b, 0.0)
        self.z_g = np.where(zero, g, np.inf)
        self.z_s = np.where(zero, np.abs(g), 0.0)
        self.has_zero = zero.any(axis=1).tolist()
        self.xbound = xbound.tolist()
        self.two_d = (2.0 * deltas).tolist()

    def on_upper(self, K: np.ndarray) -> np.ndarray:
        """:meth:`step` at every stage for ``x_i = K_i[1]`` and ``[k0, k1] = K_{i+1}``, at once.

        The same arithmetic as :meth:`step`, vectorised over the stages (NaN
        where it would return NaN): where the profile rides the upper end of
        the controllable sets -- the cruise and the braking phases -- the
        forward pass reads its step from here instead of one call per stage.
        """
        n = len(self.two_d)
        x = K[:n, 1]
        k0, k1 = K[1 : n + 1, 0], K[1 : n + 1, 1]
        td = np.asarray(self.two_d)
        xb = np.asarray(self.xbound)[:n]
        tol = _SLACK * np.maximum(1.0, np.abs(x))
        bad = ~((xb[:, 0] - tol <= x) & (x <= xb[:, 1] + tol))
        zb = self.z_b * x[:, None]
        bad |= (zb > self.z_g + _SLACK * (np.abs(zb) + self.z_s)).any(axis=1)
        hi = np.minimum((self.up_g - self.up_b * x[:, None]).min(axis=1), (k1 - x) / td)
        lo = np.maximum((self.dn_g - self.dn_b * x[:, None]).max(axis=1), (k0 - x) / td)
        bad |= lo > hi + _SLACK * np.maximum(np.maximum(1.0, np.abs(hi)), np.abs(x) / td)
        bad |= ~np.isfinite(x)
        return np.where(bad, np.nan, hi)

    def step(self, i: int, x: float, k0: float, k1: float) -> float:
        """Largest ``u`` with ``(u, x)`` feasible at stage ``i`` and ``x + 2 Delta_i u in [k0, k1]``."""
        tol = _SLACK * max(1.0, abs(x))
        xb = self.xbound[i]
        if not (xb[0] - tol <= x <= xb[1] + tol):
            return math.nan
        if self.has_zero[i]:
            zb = self.z_b[i] * x
            if np.any(zb > self.z_g[i] + _SLACK * (np.abs(zb) + self.z_s[i])):
                return math.nan
        td = self.two_d[i]
        hi = min(float((self.up_g[i] - self.up_b[i] * x).min()), (k1 - x) / td)
        lo = max(float((self.dn_g[i] - self.dn_b[i] * x).max()), (k0 - x) / td)
        if lo > hi + _SLACK * max(1.0, abs(hi), abs(x) / td):
            return math.nan
        return hi
