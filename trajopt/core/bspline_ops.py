"""Linear operators of B-spline curves: basis matrices, derivative maps, Bezier extraction.

A B-spline of degree ``p`` over the knots ``t_0 <= ... <= t_{m+p}`` with
control points ``P_0 .. P_{m-1}`` is

.. math:: c(u) = \\sum_{i=0}^{m-1} N_{i,p}(u) P_i, \\qquad u \\in [t_p, t_m],

so every quantity a solver needs is *linear* in the control points:

* values and derivatives at parameters ``u_k``:
  ``c^{(r)}(u_k) = (B_r P)_k`` with the basis matrix ``B_r``
  (:func:`basis_matrix`, dense or ``scipy.sparse.csr_matrix``, at most
  ``p + 1`` non-zeros per row);
* the derivative curve's control points:
  ``Q = D P``, ``Q_i = p (P_{i+1} - P_i) / (t_{i+p+1} - t_{i+1})``
  (:func:`derivative_matrix`), a B-spline of degree ``p - 1`` over
  ``t_1 .. t_{m+p-1}``;
* the Bezier control points of each non-empty knot span:
  ``V_j = E_j P`` (:func:`bezier_extraction`), exact.

Everything here works in the *knot parameter* ``u`` (derivatives with
respect to ``u``).  :class:`trajopt.core.curve.BSplineCurve` maps its
``s in [0, 1]`` onto ``[t_p, t_m]`` and scales derivatives by
``(t_m - t_p)^r``.

Algorithms
----------
Basis values: the triangular Cox-de Boor recursion of Piegl & Tiller,
*The NURBS Book* (2nd ed., 1997), algorithm A2.2, run on arrays (one pass per
degree level for all parameters at once, never a Python loop per point).
Derivatives lift the degree-``(p - r)`` values through

.. math:: \\frac{d}{du} N_{i,q} = q \\Big(\\frac{N_{i,q-1}}{t_{i+q} - t_i}
          - \\frac{N_{i+1,q-1}}{t_{i+q+1} - t_{i+1}}\\Big)

(terms with an empty support dropped), which is A2.3 in matrix form.

Bezier extraction evaluates the *blossom* (polar form) of each span's
polynomial: on ``[a, b] = [t_j, t_{j+1}]`` the Bezier control points are
``V_{j,k} = f(a^{p-k}, b^k)``, ``k = 0..p`` (Ramshaw 1989), and de Boor's
algorithm with the argument ``x_r`` at level ``r`` computes
``f(x_1, ..., x_p)``:

.. math:: d_i^{r} = (1 - \\alpha_{i,r}) d_{i-1}^{r-1} + \\alpha_{i,r} d_i^{r-1},
          \\qquad \\alpha_{i,r} = \\frac{x_r - t_i}{t_{i+p+1-r} - t_i}.

Run on the identity instead of the control points this gives the
``(p + 1) x (p + 1)`` extraction operator ``C_j^T`` of Borden et al.,
"Isogeometric finite element data structures based on Bezier extraction
of NURBS", IJNME 87 (2011), exactly (every ``alpha`` lies in ``[0, 1]``: the
map is a product of convex combinations, as stable as knot insertion).  It
needs only the knots ``t_{j-p+1} .. t_{j+p}`` of the span, so clamped and
unclamped knot vectors are treated alike.

:class:`BezierPieces` holds stacked Bezier pieces (any breakpoints) and is
the fast evaluation path of both curve classes: a ``searchsorted`` for the
pieces, then Horner's rule on cached power-basis coefficients of each piece
in ``dx = x - b_i`` (``p + 1`` gathers and ``2 p`` array operations for all points at
once; the hodographs of every order cached; a Python float takes a
pure-Python path).  Its arc length is
adaptive Gauss-Legendre quadrature with an error estimate (:meth:`BezierPieces.arc_length`).

This module is part of the core types: numpy at import time, scipy only
inside :func:`basis_matrix` / :func:`derivative_matrix` /
:meth:`BezierExtraction.sparse` when a sparse matrix is asked for.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import lru_cache
from math import comb
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from scipy.sparse import csr_matrix

__all__ = [
    "BezierExtraction",
    "BezierPieces",
    "basis_matrix",
    "bezier_extraction",
    "de_casteljau",
    "derivative_matrix",
    "evaluate",
    "hodograph",
    "local_basis",
    "split_bezier",
]

#: Gauss-Legendre orders of the length quadrature (estimate = |I_hi - I_lo|, I_hi returned).
_GL_LO, _GL_HI = 16, 32
#: Bisection rounds of the adaptive length quadrature before it gives up refining.
_LENGTH_MAX_ROUNDS = 40


# ---------------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------------
def _check_knots(knots: Any, degree: Any) -> tuple[np.ndarray, int, int]:
    """``(t, p, m)`` for a valid knot vector; ``m`` the number of control points."""
    if isinstance(degree, bool) or not float(degree).is_integer() or int(degree) < 0:
        raise ValueError(f"degree must be an integer >= 0, got {degree!r}")
    p = int(degree)
    t = np.asarray(knots, dtype=float)
    if t.ndim != 1 or t.shape[0] < 2 * p + 2:
        raise ValueError(
            f"knots must be a 1-D array of at least 2 (degree + 1) = {2 * p + 2} values, "
            f"got shape {t.shape}"
        )
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0.0):
        raise ValueError("knots must be finite and non-decreasing")
    m = t.shape[0] - p - 1
    if not t[p] < t[m]:
        raise ValueError("knots: the domain [t_p, t_m] is empty")
    return t, p, m


def _check_order(order: Any) -> int:
    if isinstance(order, bool) or not float(order).is_integer() or int(order) < 0:
        raise ValueError(f"order must be an integer >= 0, got {order!r}")
    return int(order)


def _domain_params(s: Any, lo: float, hi: float) -> np.ndarray:
    """``s`` as a 1-D float array in ``[lo, hi]`` (values within 1e-12 relative outside are clipped)."""
    u = np.asarray(s, dtype=float)
    if u.ndim == 0:
        u = u[None]
    if u.ndim != 1:
        raise ValueError(f"s must be a scalar or a 1-D array, got shape {u.shape}")
    if u.size:
        tol = 1e-12 * max(1.0, abs(lo), abs(hi))
        umin, umax = float(u.min()), float(u.max())
        if not (np.isfinite(umin) and np.isfinite(umax)) or umin < lo - tol or umax > hi + tol:
            raise ValueError(f"s must lie in the knot domain [{lo:.17g}, {hi:.17g}]")
        if umin < lo or umax > hi:
            u = np.clip(u, lo, hi)
    return u


# ---------------------------------------------------------------------------------------------
# basis functions
# ---------------------------------------------------------------------------------------------
def _span_index(t: np.ndarray, p: int, m: int, u: np.ndarray) -> np.ndarray:
    """Span ``j`` with ``t_j <= u < t_{j+1}`` (the last non-empty span at ``u = t_m``)."""
    j = np.searchsorted(t[p + 1 : m], u, side="right") + p
    if t[m - 1] == t[m]:  # u = t_m would land on an empty span: take the last non-empty one
        jmax = int(np.flatnonzero(t[p:m] < t[p + 1 : m + 1])[-1]) + p
        j = np.minimum(j, jmax)
    return j


def _basis_values(t: np.ndarray, j: np.ndarray, u: np.ndarray, q: int) -> np.ndarray:
    """``N_{j-q..j, q}(u)``, shape (n, q + 1): NURBS Book A2.2 on arrays.

    The denominators ``t_{j+r+1} - t_{j+1-k+r} >= t_{j+1} - t_j > 0`` never
    vanish on a non-empty span.
    """
    n = u.shape[0]
    vals = np.zeros((n, q + 1))
    vals[:, 0] = 1.0
    left = np.empty((q + 1, n))
    right = np.empty((q + 1, n))
    for k in range(1, q + 1):
        left[k] = u - t[j + 1 - k]
        right[k] = t[j + k] - u
        saved = np.zeros(n)
        for r in range(k):
            temp = vals[:, r] / (right[r + 1] + left[k - r])
            vals[:, r] = saved + right[r + 1] * temp
            saved = left[k - r] * temp
        vals[:, k] = saved
    return vals


def _basis_derivatives(t: np.ndarray, p: int, j: np.ndarray, u: np.ndarray, r: int) -> np.ndarray:
    """``d^r/du^r N_{j-p..j, p}(u)``, shape (n, p + 1), for ``0 <= r <= p``."""
    vals = _basis_values(t, j, u, p - r)  # functions j-(p-r) .. j
    n = u.shape[0]
    for q in range(p - r + 1, p + 1):
        # degree q-1 functions j-q+1..j -> derivative of degree-q functions j-q..j
        i = j[:, None] - q + np.arange(q + 1)[None, :]
        den1 = t[i + q] - t[i]
        den2 = t[i + q + 1] - t[i + 1]
        pad = np.zeros((n, q + 2))
        pad[:, 1 : q + 1] = vals
        a = pad[:, : q + 1] / np.where(den1 > 0.0, den1, 1.0)
        b = pad[:, 1:] / np.where(den2 > 0.0, den2, 1.0)
        vals = q * (a - b)
    return vals


def local_basis(knots: Any, degree: int, s: Any, order: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The non-zero basis values of each parameter, compactly.

    Parameters
    ----------
    knots : array_like, shape (m + p + 1,)
        Non-decreasing knots with ``t_p < t_m``.
    degree : int
        ``p >= 0``.
    s : float or array_like, shape (n,)
        Knot parameters in ``[t_p, t_m]``.
    order : int
        Derivative order ``r >= 0`` (with respect to the knot parameter).

    Returns
    -------
    values : numpy.ndarray, shape (n, p + 1)
        ``d^r N_{first_k + l, p} / du^r (s_k)`` for ``l = 0..p`` (zeros when
        ``r > p``).
    first : numpy.ndarray of int, shape (n,)
        Index of the first control point the row touches, ``j - p`` for the
        span ``j`` of ``s_k`` (right-continuous: at an interior knot the span
        to its right; at ``t_m`` the last non-empty span).

    Raises
    ------
    ValueError
        On invalid knots, a parameter outside the domain or ``order < 0``.
    """
    t, p, m = _check_knots(knots, degree)
    r = _check_order(order)
    u = _domain_params(s, float(t[p]), float(t[m]))
    j = _span_index(t, p, m, u)
    if r > p:
        return np.zeros((u.shape[0], p + 1)), j - p
    return _basis_derivatives(t, p, j, u, r), j - p


def basis_matrix(
    knots: Any, degree: int, s: Any, order: int = 0, *, sparse: bool = False
) -> np.ndarray | csr_matrix:
    """Basis matrix ``B`` with ``(B P)_k = d^r c / du^r (s_k)``.

    .. math:: B_{k,i} = \\frac{d^r}{du^r} N_{i,p}(s_k),

    at most ``p + 1`` non-zeros per row (``i = j - p .. j`` for the span
    ``j`` of ``s_k``).  Right-continuous at interior knots, the last span at
    ``s = t_m`` (as :class:`scipy.interpolate.BSpline`).

    Parameters
    ----------
    knots : array_like, shape (m + p + 1,)
        Non-decreasing knots with ``t_p < t_m``.
    degree : int
        ``p >= 0``.
    s : float or array_like, shape (n,)
        Knot parameters in ``[t_p, t_m]`` (within 1e-12 relative outside: clipped).
    order : int
        Derivative order ``r`` (0..3 typical, any ``r >= 0``; all zeros when ``r > p``).
    sparse : bool
        Return a ``scipy.sparse.csr_matrix`` instead of a dense array.

    Returns
    -------
    numpy.ndarray or scipy.sparse.csr_matrix, shape (n, m)

    Raises
    ------
    ValueError
        On invalid knots, a parameter outside the domain or ``order < 0``.
    """
    vals, first = local_basis(knots, degree, s, order)
    n, k = vals.shape
    m = np.asarray(knots).shape[0] - k
    cols = first[:, None] + np.arange(k)[None, :]
    if sparse:
        from scipy.sparse import csr_matrix

        if order > k - 1:
            return csr_matrix((n, m))
        return csr_matrix((vals.ravel(), cols.ravel(), np.arange(0, n * k + 1, k)), shape=(n, m))
    out = np.zeros((n, m))
    out[np.arange(n)[:, None], cols] = vals
    return out


def evaluate(knots: Any, degree: int, control_points: Any, s: Any, order: int = 0) -> np.ndarray:
    """``d^r c / du^r`` at the knot parameters ``s`` without forming the basis matrix.

    ``c^{(r)}(s_k) = sum_l values[k, l] P[first_k + l]`` with
    :func:`local_basis`.

    Parameters
    ----------
    knots, degree, s, order
        As :func:`basis_matrix`.
    control_points : array_like, shape (m, d)

    Returns
    -------
    numpy.ndarray, shape (n, d)
    """
    vals, first = local_basis(knots, degree, s, order)
    pts = np.asarray(control_points, dtype=float)
    if pts.ndim != 2 or pts.shape[0] != np.asarray(knots).shape[0] - vals.shape[1]:
        raise ValueError(
            f"control_points must have shape (len(knots) - degree - 1, d), got {pts.shape}"
        )
    gathered = pts[first[:, None] + np.arange(vals.shape[1])[None, :]]  # (n, p + 1, d)
    return np.einsum("nk,nkd->nd", vals, gathered)


# ---------------------------------------------------------------------------------------------
# derivative map
# ---------------------------------------------------------------------------------------------
def derivative_matrix(
    knots: Any, degree: int, order: int = 1, *, sparse: bool = False
) -> tuple[np.ndarray | csr_matrix, np.ndarray]:
    """Linear map from control points to the derivative curve's control points.

    .. math:: Q_i = \\frac{p\\,(P_{i+1} - P_i)}{t_{i+p+1} - t_{i+1}},
              \\qquad i = 0 .. m - 2,

    i.e. ``D[i, i] = -c_i``, ``D[i, i + 1] = c_i``; ``c'(u) = sum_i
    N_{i,p-1}(u) Q_i`` over the knots ``t_1 .. t_{m+p-1}``.  A zero
    denominator (a knot of multiplicity ``p + 1``, where the curve jumps)
    gives a zero row: the map then describes the derivative on each side of
    the jump and drops the jump itself.  ``order = r`` composes ``r`` such
    maps (degree ``p - r``, knots ``t_r .. t_{m+p-r}``).

    Parameters
    ----------
    knots : array_like, shape (m + p + 1,)
    degree : int
        ``p >= order``.
    order : int
        ``1 <= r <= p``.
    sparse : bool
        Return a ``scipy.sparse.csr_matrix``.

    Returns
    -------
    matrix : numpy.ndarray or scipy.sparse.csr_matrix, shape (m - r, m)
    derivative_knots : numpy.ndarray, shape (m + p + 1 - 2 r,)

    Raises
    ------
    ValueError
        On invalid knots or ``order`` outside ``1..p``.
    """
    t, p, m = _check_knots(knots, degree)
    r = _check_order(order)
    if not 1 <= r <= p:
        raise ValueError(f"order must lie in 1..degree = {p}, got {order!r}")
    mat = np.eye(m)
    tk = t
    for q in range(p, p - r, -1):
        mk = mat.shape[0]
        den = tk[q + 1 : q + mk] - tk[1:mk]
        c = np.where(den > 0.0, q / np.where(den > 0.0, den, 1.0), 0.0)
        mat = c[:, None] * (mat[1:] - mat[:-1])
        tk = tk[1:-1]
    if sparse:
        from scipy.sparse import csr_matrix

        return csr_matrix(mat), tk.copy()
    return mat, tk.copy()


# ---------------------------------------------------------------------------------------------
# Bezier extraction
# ---------------------------------------------------------------------------------------------
def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class BezierExtraction:
    """Exact per-span Bezier extraction operators of a knot vector.

    Span ``j`` (the ``j``-th non-empty knot span ``[breaks[j], breaks[j+1]]``)
    has the Bezier control points

    .. math:: V_j = E_j P, \\qquad E_j = [0 \\ldots 0\\; L_j\\; 0 \\ldots 0]
              \\in \\mathbb{R}^{(p+1) \\times m},

    with the dense local block ``L_j = local[j]`` in the columns
    ``first[j] .. first[j] + p`` (``L_j = C_j^T`` of Borden et al. 2011).

    Attributes
    ----------
    degree : int
        ``p``.
    n_ctrl : int
        ``m``, the number of control points.
    breaks : numpy.ndarray, shape (S + 1,)
        Span ends in the knot parameter (the distinct knots in ``[t_p, t_m]``).
    span_index : numpy.ndarray of int, shape (S,)
        Knot index ``j`` of each span (``t_j < t_{j+1}``).
    first : numpy.ndarray of int, shape (S,)
        First control point each span uses, ``j - p``.
    local : numpy.ndarray, shape (S, p + 1, p + 1)
        The local operators ``L_j``.
    """

    degree: int
    n_ctrl: int
    breaks: np.ndarray
    span_index: np.ndarray
    first: np.ndarray
    local: np.ndarray
    _cols: np.ndarray = field(repr=False)

    def __len__(self) -> int:
        return int(self.local.shape[0])

    def __getitem__(self, j: int) -> np.ndarray:
        """Dense ``E_j``, shape (p + 1, m)."""
        out = np.zeros((self.degree + 1, self.n_ctrl))
        out[:, self._cols[j]] = self.local[j]
        return out

    def __iter__(self) -> Iterator[np.ndarray]:
        return (self[j] for j in range(len(self)))

    def matrices(self) -> np.ndarray:
        """All ``E_j`` stacked densely, shape (S, p + 1, m)."""
        s, k = self.local.shape[:2]
        out = np.zeros((s, k, self.n_ctrl))
        out[np.arange(s)[:, None, None], np.arange(k)[None, :, None], self._cols[:, None, :]] = (
            self.local
        )
        return out

    def sparse(self) -> csr_matrix:
        """``[E_0; E_1; ...]`` as one ``scipy.sparse.csr_matrix`` of shape (S (p + 1), m)."""
        from scipy.sparse import csr_matrix

        s, k = self.local.shape[:2]
        cols = np.broadcast_to(self._cols[:, None, :], (s, k, k))
        return csr_matrix(
            (self.local.ravel(), cols.ravel(), np.arange(0, s * k * k + 1, k)),
            shape=(s * k, self.n_ctrl),
        )

    def apply(self, control_points: Any) -> np.ndarray:
        """Bezier control points of every span, ``V_j = E_j P``, shape (S, p + 1, d).

        Raises
        ------
        ValueError
            If ``control_points`` is not of shape (m, d).
        """
        pts = np.asarray(control_points, dtype=float)
        if pts.ndim != 2 or pts.shape[0] != self.n_ctrl:
            raise ValueError(f"control_points must have shape ({self.n_ctrl}, d), got {pts.shape}")
        return np.einsum("skl,sld->skd", self.local, pts[self._cols])


@lru_cache(maxsize=128)
def _extraction(key: bytes, p: int) -> BezierExtraction:
    t = np.frombuffer(key, dtype=float)
    m = t.shape[0] - p - 1
    spans = np.flatnonzero(t[p:m] < t[p + 1 : m + 1]) + p
    s = spans.shape[0]
    k = np.arange(p + 1)
    a, b = t[spans], t[spans + 1]
    # d[span, bezier index k, local ctrl l, original local column]
    d = np.broadcast_to(np.eye(p + 1), (s, p + 1, p + 1, p + 1)).copy()
    for r in range(1, p + 1):
        x = np.where(r <= k[None, :], b[:, None], a[:, None])  # blossom argument x_r of V_k
        i = spans[:, None] + (np.arange(r, p + 1) - p)[None, :]  # (S, p + 1 - r)
        den = t[i + p + 1 - r] - t[i]  # >= t_{j+1} - t_j > 0
        alpha = (x[:, :, None] - t[i][:, None, :]) / den[:, None, :]  # (S, p + 1, p + 1 - r)
        alpha = alpha[..., None]
        d[:, :, r:, :] = (1.0 - alpha) * d[:, :, r - 1 : p, :] + alpha * d[:, :, r:, :]
    local = d[:, :, p, :]
    breaks = np.concatenate([a, b[-1:]])
    first = spans - p
    return BezierExtraction(
        degree=p,
        n_ctrl=m,
        breaks=_readonly(breaks),
        span_index=_readonly(spans),
        first=_readonly(first),
        local=_readonly(local),
        _cols=_readonly(first[:, None] + k[None, :]),
    )


def bezier_extraction(knots: Any, degree: int) -> BezierExtraction:
    """Exact Bezier extraction of every non-empty knot span (blossoming; see module doc).

    ``bezier_extraction(t, p).apply(P)[j]`` are the ``p + 1`` Bezier control
    points of the curve on ``[breaks[j], breaks[j + 1]]``, exact up to
    rounding (convex combinations only).  Results are cached per knot vector
    (immutable: the arrays are read-only).

    Parameters
    ----------
    knots : array_like, shape (m + p + 1,)
        Non-decreasing knots with ``t_p < t_m`` (clamped or not).
    degree : int
        ``p >= 0``.

    Returns
    -------
    BezierExtraction

    Raises
    ------
    ValueError
        On an invalid knot vector.
    """
    t, p, _ = _check_knots(knots, degree)
    return _extraction(np.ascontiguousarray(t, dtype=float).tobytes(), p)


# ---------------------------------------------------------------------------------------------
# Bezier pieces: fast evaluation and arc length
# ---------------------------------------------------------------------------------------------
def hodograph(ctrl: Any, order: int = 1) -> np.ndarray:
    """Control points of the ``order``-th derivative of stacked Bezier pieces (w.r.t. local u).

    ``Q_k = p (P_{k+1} - P_k)`` applied ``order`` times.

    Parameters
    ----------
    ctrl : array_like, shape (S, p + 1, d)
    order : int

    Returns
    -------
    numpy.ndarray, shape (S, p + 1 - order, d), or (S, 1, d) zeros when ``order > p``
    """
    q = np.asarray(ctrl, dtype=float)
    for _ in range(_check_order(order)):
        p = q.shape[1] - 1
        if p == 0:
            return np.zeros((q.shape[0], 1, q.shape[2]))
        q = p * np.diff(q, axis=1)
    return q


def de_casteljau(ctrl: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Bezier values by de Casteljau's algorithm, one piece per point.

    Parameters
    ----------
    ctrl : numpy.ndarray, shape (n, k, d)
        Control points of the piece of each point (degree ``k - 1``).
    u : numpy.ndarray, shape (n,)
        Local parameters in [0, 1].

    Returns
    -------
    numpy.ndarray, shape (n, d)
    """
    b = ctrl
    w = u[:, None, None]
    for _ in range(ctrl.shape[1] - 1):
        b = b[:, :-1] + w * (b[:, 1:] - b[:, :-1])
    return b[:, 0]


def split_bezier(ctrl: np.ndarray, u: float) -> tuple[np.ndarray, np.ndarray]:
    """Split one Bezier piece at ``u`` by de Casteljau's algorithm.

    Parameters
    ----------
    ctrl : numpy.ndarray, shape (k, d)
        Control points of the piece (degree ``k - 1``).
    u : float
        Split parameter in [0, 1].

    Returns
    -------
    left, right : numpy.ndarray, shape (k, d) each
        Control points of ``[0, u]`` and ``[u, 1]``, each re-parameterised to
        [0, 1]: the same curve, and (as convex combinations of ``ctrl``) inside
        its control polygon's hull.
    """
    rows = [ctrl]
    while rows[-1].shape[0] > 1:
        r = rows[-1]
        rows.append((1.0 - u) * r[:-1] + u * r[1:])
    return np.stack([r[0] for r in rows]), np.stack([r[-1] for r in rows[::-1]])


class BezierPieces:
    """Stacked Bezier pieces of one degree with breakpoints: the fast evaluation path.

    Piece ``i`` covers ``[b_i, b_{i+1}]`` with ``u = (x - b_i) / (b_{i+1} - b_i)``
    and ``c(x) = sum_k B_{k,p}(u) V_{i,k}``; derivatives with respect to ``x``
    are ``c^{(r)}(x) = (b_{i+1} - b_i)^{-r} sum_k B_{k,p-r}(u) V^{(r)}_{i,k}``
    (hodograph control points cached per order).  Pieces need not join.

    Parameters
    ----------
    breaks : array_like, shape (S + 1,)
        Strictly increasing breakpoints.
    ctrl : array_like, shape (S, p + 1, d)
        Control points per piece.
    """

    def __init__(self, breaks: Any, ctrl: Any) -> None:
        b = np.array(breaks, dtype=float)
        v = np.array(ctrl, dtype=float)
        if v.ndim != 3 or b.shape != (v.shape[0] + 1,) or v.shape[0] < 1:
            raise ValueError(
                f"breaks (S + 1,) and ctrl (S, p + 1, d) do not match: {b.shape}, {v.shape}"
            )
        if not np.all(np.isfinite(b)) or np.any(np.diff(b) <= 0.0):
            raise ValueError("breaks must be finite and strictly increasing")
        self.breaks = _readonly(b)
        self.ctrl = _readonly(v)
        self.width = _readonly(np.diff(b))
        self._hodo: dict[int, np.ndarray] = {0: self.ctrl}
        self._mono: dict[int, np.ndarray] = {}
        self._shift: dict[int, np.ndarray] = {}
        self._rows: dict[int, list[list[list[float]]]] = {}
        self._blist: list[float] = b.tolist()
        self._lengths: dict[float, tuple[float, float]] = {}

    @property
    def degree(self) -> int:
        """Degree p."""
        return int(self.ctrl.shape[1] - 1)

    def derivative_ctrl(self, order: int) -> np.ndarray:
        """``V^{(r)} / w^r``: control points of the r-th derivative w.r.t. x, shape (S, p + 1 - r, d)."""
        h = self._hodo.get(order)
        if h is None:
            h = hodograph(self.ctrl, order) / self.width[:, None, None] ** order
            h.setflags(write=False)
            self._hodo[order] = h
        return h

    def _monomial(self, order: int) -> np.ndarray:
        """Power-basis coefficients in the local u of the r-th derivative w.r.t. x, shape (k, S, d).

        ``c^{(r)}(x) = sum_j a_j u^j`` with ``a_j = C(q, j) sum_{i<=j} (-1)^{j-i} C(j, i) W_i``
        for the Bezier points ``W = V^{(r)} / w^r`` of degree ``q`` (evaluated by Horner's rule).
        """
        a = self._mono.get(order)
        if a is None:
            w = self.derivative_ctrl(order)
            q = w.shape[1] - 1
            a = np.ascontiguousarray(np.einsum("ji,sid->jsd", _bernstein_to_power(q), w))
            a.setflags(write=False)
            self._mono[order] = a
        return a

    def _shifted(self, order: int) -> np.ndarray:
        """Coefficients ``g_j = a_j / w^j`` in ``dx = x - b_i``, shape (k, S, d), C-contiguous."""
        g = self._shift.get(order)
        if g is None:
            a = self._monomial(order)
            scale = self.width[None, :, None] ** -np.arange(a.shape[0], dtype=float)[:, None, None]
            g = np.ascontiguousarray(a * scale)
            g.setflags(write=False)
            self._shift[order] = g
        return g

    def locate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Piece index (right-continuous, the last piece at the end) and local u of each x."""
        b = self.breaks
        idx = np.searchsorted(b[1:-1], x, side="right")
        u = (x - b[idx]) / self.width[idx]
        np.clip(u, 0.0, 1.0, out=u)
        return idx, u

    def __call__(self, x: np.ndarray, order: int = 0) -> np.ndarray:
        """Values (``order = 0``) or derivatives at ``x`` (a 1-D array inside the breaks), shape (n, d).

        Horner's rule in ``dx = x - b_i`` on the cached power-basis coefficients of each piece
        (``k`` contiguous gathers and ``2 (k - 1)`` array operations for all points at once).
        """
        b = self.breaks
        idx = np.searchsorted(b[1:-1], x, side="right")
        dx = (x - b.take(idx))[:, None]
        g = self._shifted(order)
        acc = g[-1].take(idx, axis=0)
        for j in range(g.shape[0] - 2, -1, -1):
            acc *= dx
            acc += g[j].take(idx, axis=0)
        return acc

    def at(self, x: float, order: int = 0) -> np.ndarray:
        """One point: as :meth:`__call__` for a scalar ``x`` inside the breaks, shape (d,)."""
        rows = self._rows.get(order)
        if rows is None:
            rows = (
                self._monomial(order).transpose(1, 2, 0)[:, :, ::-1].tolist()
            )  # [S][d][k], high first
            self._rows[order] = rows
        blist = self._blist
        i = min(max(bisect_right(blist, x) - 1, 0), len(rows) - 1)
        u = min(max((x - blist[i]) / (blist[i + 1] - blist[i]), 0.0), 1.0)
        out = []
        for coef in rows[i]:
            acc = 0.0
            for c in coef:
                acc = acc * u + c
            out.append(acc)
        return np.array(out)

    def pieces(self) -> list[tuple[float, float, np.ndarray]]:
        """``(x0, x1, control points (p + 1, d))`` per piece (read-only views)."""
        b = self.breaks.tolist()
        return [(b[i], b[i + 1], self.ctrl[i]) for i in range(self.ctrl.shape[0])]

    def arc_length(self, rtol: float = 1e-10) -> tuple[float, float]:
        """Arc length ``L = sum_i int_0^1 |V_i'(u)| du`` and an estimate of its error.

        Adaptive Gauss-Legendre quadrature on the exact pieces, all intervals
        at once:

        1. pieces whose hodograph hull contains the origin (where ``|c'|`` can
           have a kink, at a cusp) are first cut at the real roots of
           ``c' . c''`` in (0, 1), which include every cusp as a simple root;
        2. on every interval the 16- and the 32-point rule are applied;
           ``|I_32 - I_16|`` (the error of ``I_16``; that of the ``I_32``
           returned is far smaller for the analytic speed between cusps) is
           compared with the interval's share ``rtol L (x1 - x0) / (b_S - b_0)``
           of the tolerance, and failing intervals are halved (de Casteljau),
           at most 40 times.

        Straight pieces (constant speed) and pieces of degree <= 2 away from
        cusps converge at the first pass.

        Parameters
        ----------
        rtol : float
            Target relative error (> 0; floored at 100 machine epsilons).

        Returns
        -------
        length : float
            In the units of the control points.
        error : float
            Sum of the per-interval estimates ``|I_32 - I_16|`` (conservative, not a rigorous bound).
        """
        if not rtol > 0.0:
            raise ValueError(f"rtol must be > 0, got {rtol!r}")
        hit = self._lengths.get(rtol)
        if hit is not None:
            return hit
        out = _arc_length(self, max(float(rtol), 100.0 * np.finfo(float).eps))
        self._lengths[rtol] = out
        return out


@lru_cache(maxsize=4)
def _gauss_rule(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w  # on [0, 1]


@lru_cache(maxsize=16)
def _bernstein_to_power(q: int) -> np.ndarray:
    """``M`` with ``a = M V``: power-basis coefficients (ascending) of a degree-q Bezier ``V``.

    ``a_j = C(q, j) sum_{i <= j} (-1)^{j-i} C(j, i) V_i``.
    """
    m = np.array(
        [
            [comb(q, j) * comb(j, i) * (-1.0) ** (j - i) if i <= j else 0.0 for i in range(q + 1)]
            for j in range(q + 1)
        ]
    )
    m.setflags(write=False)
    return m


@lru_cache(maxsize=16)
def _length_rule(q: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cached for degree ``q``: Bernstein values at the nodes of both Gauss rules (n, q + 1),
    the weights as an (n, 2) block (column 0 the low rule, column 1 the high one) and the
    de Casteljau halving operators (2, q + 1, q + 1)."""
    xl, wl = _gauss_rule(_GL_LO)
    xh, wh = _gauss_rule(_GL_HI)
    nodes = np.concatenate([xl, xh])
    k = np.arange(q + 1)
    coef = np.array([comb(q, i) for i in range(q + 1)], dtype=float)
    bern = coef * nodes[:, None] ** k * (1.0 - nodes[:, None]) ** (q - k)
    weights = np.zeros((nodes.shape[0], 2))
    weights[: xl.shape[0], 0] = wl
    weights[xl.shape[0] :, 1] = wh
    # de Casteljau at u = 1/2 on the identity: left half = first points of each level, right = last
    levels = [np.eye(q + 1)]
    for _ in range(q):
        b = levels[-1]
        levels.append(0.5 * (b[:-1] + b[1:]))
    left = np.stack([lev[0] for lev in levels])
    right = np.stack([lev[-1] for lev in levels[::-1]])
    return bern, weights, np.stack([left, right])


def _away_from_zero(h: np.ndarray) -> np.ndarray:
    """Pieces (S, k, d) whose hodograph hull excludes the origin: ``v.Q_k > 0`` for all k, v = mean."""
    v = h.sum(axis=1)
    return np.einsum("skd,sd->sk", h, v).min(axis=1) > 0.0


def _subpieces(ctrl: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Control points of Bezier pieces (K, k, d) restricted to ``[lo, hi]`` (K,), re-parameterised.

    Blossoming: the i-th control point of the restriction is ``f(lo^{q-i}, hi^i)``,
    de Casteljau's algorithm with the argument ``hi`` at the first i levels and ``lo`` after.
    """
    q = ctrl.shape[1] - 1
    i = np.arange(q + 1)
    cur = np.broadcast_to(ctrl[:, None], (ctrl.shape[0], q + 1, q + 1, ctrl.shape[2]))
    for r in range(1, q + 1):
        x = np.where(r <= i[None, :], hi[:, None], lo[:, None])[:, :, None, None]  # (K, q + 1)
        cur = (1.0 - x) * cur[:, :, :-1] + x * cur[:, :, 1:]
    return cur[:, :, 0]


def _split_at_stationary_speed(
    h: np.ndarray, share: np.ndarray, width: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split hodograph pieces whose hull contains the origin where their speed is stationary.

    ``|c'|`` has a kink only where ``c' = 0`` (a cusp), which needs the origin in the
    hodograph's hull.  There ``c'(u) = (u - c) g(u)``, so
    ``c' . c'' = (u - c)(|g|^2 + (u - c) g . g')`` has a *simple* root at ``c``: the real
    roots in (0, 1) of ``c' . c''`` (eigenvalues of its companion matrix, all pieces at once)
    include every cusp accurately, and cutting there leaves pieces on which the speed is
    analytic -- the Gauss rules converge geometrically and their comparison is a sound
    estimate (a kink close to an end of an interval fools both rules alike otherwise).
    """
    q = h.shape[1] - 1
    if q == 0:
        return h, share, width
    todo = np.flatnonzero(~_away_from_zero(h))
    if todo.size == 0:
        return h, share, width
    a = _bernstein_to_power(q) @ h[todo]  # ascending powers of u, (T, q + 1, d)
    da = a[:, 1:] * np.arange(1, q + 1)[None, :, None]  # (T, q, d)
    n = 2 * q - 1  # degree of c' . c''
    g = np.zeros((todo.size, n + 1))
    for i in range(q + 1):
        g[:, i : i + q] += np.einsum("td,tjd->tj", a[:, i], da)
    scale = np.abs(g).max(axis=1)
    # the leading coefficient may vanish (a lower degree): drop vanishing top terms
    small = np.abs(g) <= 1e-13 * scale[:, None]
    deg = np.full(todo.size, n)
    if small[:, n].any():
        nonzero = ~small
        deg = np.where(nonzero.any(axis=1), n - np.argmax(nonzero[:, ::-1], axis=1), 0)
    roots = np.full((todo.size, n), np.nan)
    for d in np.unique(deg[deg > 0]):
        rows = np.flatnonzero(deg == d)
        comp = np.zeros((rows.size, d, d))
        comp[:, np.arange(1, d), np.arange(d - 1)] = 1.0
        comp[:, :, -1] = -g[rows, :d] / g[rows, d : d + 1]
        ev = np.linalg.eigvals(comp)
        real = np.where(np.abs(ev.imag) <= 1e-6, ev.real, np.nan)
        roots[rows, :d] = real
    roots = np.where((roots > 1e-9) & (roots < 1.0 - 1e-9), roots, 1.0)  # nan compares False
    cuts = np.sort(np.concatenate([np.zeros((todo.size, 1)), roots, np.ones((todo.size, 1))], 1), 1)
    lo, hi = cuts[:, :-1], cuts[:, 1:]
    live = hi > lo
    if live.sum() == todo.size:  # no cut anywhere
        return h, share, width
    owner = np.broadcast_to(todo[:, None], live.shape)[live]
    lo, hi = lo[live], hi[live]
    keep = np.ones(h.shape[0], dtype=bool)
    keep[todo] = False
    return (
        np.concatenate([h[keep], _subpieces(h[owner], lo, hi)]),
        np.concatenate([share[keep], share[owner]]),
        np.concatenate([width[keep], width[owner] * (hi - lo)]),
    )


def _arc_length(pieces: BezierPieces, rtol: float) -> tuple[float, float]:
    if pieces.degree == 0:
        return 0.0, 0.0
    h = hodograph(pieces.ctrl, 1)  # d/du, (S, q + 1, d), q = p - 1
    bern, weights, halves = _length_rule(h.shape[1] - 1)
    # an interval: its own Bezier control points (a sub-piece of the hodograph re-parameterised
    # to [0, 1]) and its share of the whole parameter range (for its part of the tolerance)
    share = pieces.width / float(pieces.breaks[-1] - pieces.breaks[0])
    width = np.ones(h.shape[0])
    h, share, width = _split_at_stationary_speed(h, share, width)
    total = 0.0
    err_total = 0.0
    target = None
    for rnd in range(_LENGTH_MAX_ROUNDS + 1):
        vals = bern @ h  # (K, n, d)
        speed = np.sqrt(np.einsum("snd,snd->sn", vals, vals))
        ints = (speed @ weights) * width[:, None]  # (K, 2): I_16, I_32
        i_hi = ints[:, 1]
        # |I_32 - I_16| estimates the error of I_16: that of the I_32 returned is smaller
        # still (conservative; no extrapolation of the estimate is trusted).
        err = np.abs(i_hi - ints[:, 0])
        if target is None:
            target = rtol * float(np.sum(i_hi))
        done = err <= target * share * width
        if rnd == _LENGTH_MAX_ROUNDS or np.all(done):
            total += float(np.sum(i_hi))
            err_total += float(np.sum(err))
            break
        total += float(np.sum(i_hi[done]))
        err_total += float(np.sum(err[done]))
        keep = ~done
        h = (halves[:, None] @ h[keep][None]).reshape(-1, *h.shape[1:])  # left halves, right halves
        share = np.tile(share[keep], 2)
        width = np.tile(0.5 * width[keep], 2)
    return total, err_total
