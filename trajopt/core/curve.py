"""Geometric curves: clamped B-splines and piecewise Bezier curves.

Both kinds are parameterised over ``s in [0, 1]`` and evaluate their
derivatives *with respect to s* (``__call__(s, order)``).  Their dictionary
form is the ``curve`` object of ``spec/result.md``::

    {"kind": "bspline", "degree": p, "knots": [...], "control_points": [[...], ...]}
    {"kind": "bezier",  "degree": p, "knots": [...], "control_points": [[...], ...]}

For ``"bezier"`` the ``knots`` are the *breakpoints* ``0 = b_0 < ... < b_n = 1``
of the ``n`` segments and ``control_points`` the ``n p + 1`` control points of
the segments in order, each segment sharing its first point with the end of
the previous one (the curve is continuous).

This module is part of the core types: it imports only numpy at import time
(scipy is imported inside the functions that need it) and nothing of
:mod:`trajopt.world`.
"""

from __future__ import annotations

from math import comb
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.core.arrays import readonly_copy as _readonly
from trajopt.core.bspline_ops import (
    BezierExtraction,
    BezierPieces,
    basis_matrix,
    bezier_extraction,
    derivative_matrix,
)

if TYPE_CHECKING:  # pragma: no cover
    from scipy.sparse import csr_matrix

__all__ = ["BSplineCurve", "PiecewiseBezier", "bernstein", "curve_from_dict"]

#: Relative tolerance (of the control-point extent) for continuity checks.
_CONTINUITY_RTOL = 1e-9


def _control_array(control_points: Any, name: str = "control_points") -> np.ndarray:
    p = np.asarray(control_points, dtype=float)
    if p.ndim != 2 or p.shape[0] < 1 or p.shape[1] < 1:
        raise ValueError(f"{name} must have shape (m, d), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be finite")
    return p


def _params(s: Any) -> tuple[np.ndarray, bool]:
    """``s`` as a float array in [0, 1] (clipped within 1e-12) and whether it was scalar."""
    arr = np.asarray(s, dtype=float)
    scalar = arr.ndim == 0
    if scalar:
        arr = arr[None]
    if arr.ndim != 1:
        raise ValueError(f"s must be a scalar or a 1-D array, got shape {arr.shape}")
    if arr.size:
        lo, hi = float(arr.min()), float(arr.max())
        if not (lo >= -1e-12 and hi <= 1.0 + 1e-12):  # also catches NaN
            raise ValueError("s must lie in [0, 1]")
        if lo < 0.0 or hi > 1.0:
            arr = np.clip(arr, 0.0, 1.0)
    return arr, scalar


def _scalar_param(s: Any) -> float | None:
    """``s`` as a float in [0, 1] when it is a Python or numpy scalar number, else None."""
    if isinstance(s, (float, int, np.floating, np.integer)) and not isinstance(s, bool):
        x = float(s)
        if not -1e-12 <= x <= 1.0 + 1e-12:  # also catches NaN
            raise ValueError("s must lie in [0, 1]")
        return min(max(x, 0.0), 1.0)
    return None


def bernstein(degree: int, u: np.ndarray) -> np.ndarray:
    """Bernstein basis ``B_{i,p}(u) = C(p, i) u^i (1 - u)^(p - i)``.

    Parameters
    ----------
    degree : int
        ``p >= 0``.
    u : numpy.ndarray, shape (n,)
        Local parameters in [0, 1].

    Returns
    -------
    numpy.ndarray, shape (n, p + 1)
    """
    u = np.asarray(u, dtype=float)[:, None]
    i = np.arange(degree + 1)[None, :]
    coef = np.array([comb(degree, k) for k in range(degree + 1)], dtype=float)[None, :]
    return coef * u**i * (1.0 - u) ** (degree - i)


def bezier_derivative_control(ctrl: np.ndarray, order: int) -> np.ndarray:
    """Control points of the ``order``-th derivative (w.r.t. the local u) of a Bezier segment.

    ``Q_i = p (P_{i+1} - P_i)`` applied ``order`` times; the derivative of a
    degree-p segment is a degree-(p - 1) segment.  Returns shape
    ``(max(p + 1 - order, 1), d)`` (a single zero point when ``order > p``).
    """
    q = np.asarray(ctrl, dtype=float)
    for _ in range(order):
        p = q.shape[0] - 1
        if p == 0:
            return np.zeros((1, q.shape[1]))
        q = p * np.diff(q, axis=0)
    return q


class PiecewiseBezier:
    """A continuous chain of Bezier segments of one degree, over ``s in [0, 1]``.

    Segment ``i`` covers ``b_i <= s <= b_{i+1}`` with the local parameter
    ``u = (s - b_i) / (b_{i+1} - b_i)`` and

    .. math:: c(s) = \\sum_{k=0}^{p} B_{k,p}(u) P_{i,k},

    the cubic case (``p = 3``) being paper 000's smoothing curve
    ``B(t) = (1-t)^3 P_0 + 3t(1-t)^2 P_1 + 3t^2(1-t) P_2 + t^3 P_3``.

    Parameters
    ----------
    segments : array_like, shape (n, p + 1, d) or a list of (p + 1, d) arrays
        Control points of each segment; ``segments[i][-1]`` must equal
        ``segments[i + 1][0]`` within ``1e-9`` of the control-point extent
        (the joint is then snapped to the former).
    breaks : array_like, shape (n + 1,), optional
        Strictly increasing breakpoints from 0 to 1; uniform by default.

    Raises
    ------
    ValueError
        On a malformed shape, non-finite values, bad breakpoints or a gap
        between segments.
    """

    kind = "bezier"

    def __init__(self, segments: Any, breaks: Any = None) -> None:
        seg = np.array(segments, dtype=float)
        if seg.ndim != 3 or seg.shape[0] < 1 or seg.shape[1] < 2 or seg.shape[2] < 1:
            raise ValueError(f"segments must have shape (n, p + 1, d) with p >= 1, got {seg.shape}")
        if not np.all(np.isfinite(seg)):
            raise ValueError("segments must be finite")
        n = seg.shape[0]
        if breaks is None:
            b = np.linspace(0.0, 1.0, n + 1)
        else:
            b = np.array(breaks, dtype=float)
            if b.shape != (n + 1,):
                raise ValueError(f"breaks must have shape ({n + 1},), got {b.shape}")
            if not np.all(np.isfinite(b)) or np.any(np.diff(b) <= 0.0):
                raise ValueError("breaks must be finite and strictly increasing")
            if abs(b[0]) > 1e-12 or abs(b[-1] - 1.0) > 1e-12:
                raise ValueError(f"breaks must run from 0 to 1, got {b[0]!r} .. {b[-1]!r}")
            b[0], b[-1] = 0.0, 1.0
        flat = seg.reshape(-1, seg.shape[2])
        scale = float(np.max(np.ptp(flat, axis=0))) or 1.0
        if n > 1:
            gap = np.linalg.norm(seg[1:, 0] - seg[:-1, -1], axis=1)
            bad = np.flatnonzero(gap > _CONTINUITY_RTOL * scale)
            if bad.size:
                i = int(bad[0])
                raise ValueError(
                    f"segments {i} and {i + 1} do not join (gap {gap[i]:.3g}); the curve must be continuous"
                )
            seg[1:, 0] = seg[:-1, -1]
        self._segments = _readonly(seg)
        self._breaks = _readonly(b)
        self._pieces_cache: BezierPieces | None = None

    # -- attributes -------------------------------------------------------------------------
    @property
    def segments(self) -> np.ndarray:
        """Control points per segment, shape (n, p + 1, d), read-only."""
        return self._segments

    @property
    def breaks(self) -> np.ndarray:
        """Breakpoints ``b_0 = 0 < ... < b_n = 1``, shape (n + 1,), read-only."""
        return self._breaks

    @property
    def knots(self) -> np.ndarray:
        """Alias of :attr:`breaks` (the ``knots`` of the dictionary form)."""
        return self._breaks

    @property
    def degree(self) -> int:
        """Degree p of every segment."""
        return int(self._segments.shape[1] - 1)

    @property
    def dim(self) -> int:
        """Dimension d."""
        return int(self._segments.shape[2])

    @property
    def control_points(self) -> np.ndarray:
        """The ``n p + 1`` control points of all segments, joints shared, shape (n p + 1, d)."""
        seg = self._segments
        return np.concatenate([seg[0], seg[1:, 1:].reshape(-1, seg.shape[2])])

    def __len__(self) -> int:
        return int(self._segments.shape[0])

    def __repr__(self) -> str:
        return f"PiecewiseBezier(segments={len(self)}, degree={self.degree}, dim={self.dim})"

    # -- evaluation -------------------------------------------------------------------------
    def __call__(self, s: Any, order: int = 0) -> np.ndarray:
        """Evaluate the curve or its ``order``-th derivative with respect to s.

        .. math:: \\frac{d^r c}{ds^r} = \\frac{1}{(b_{i+1} - b_i)^r}
                  \\sum_k B_{k,p-r}(u)\\, Q^{(r)}_{i,k}

        with ``Q^(r)`` the r-th difference control points
        (:func:`bezier_derivative_control`).  At a breakpoint the segment to
        its right is used (the left one at ``s = 1``).

        Parameters
        ----------
        s : float or array_like, shape (n,)
            Parameters in [0, 1].
        order : int
            Derivative order, >= 0.

        Returns
        -------
        numpy.ndarray, shape (d,) for a scalar s, else (n, d)
        """
        if order < 0:
            raise ValueError(f"order must be >= 0, got {order}")
        x = _scalar_param(s)
        if x is not None:
            return self._pieces().at(x, order)
        ss, scalar = _params(s)
        out = self._pieces()(ss, order)
        return out[0] if scalar else out

    def _pieces(self) -> BezierPieces:
        if self._pieces_cache is None:
            self._pieces_cache = BezierPieces(self._breaks, self._segments)
        return self._pieces_cache

    def bezier_pieces(self) -> list[tuple[float, float, np.ndarray]]:
        """The segments as ``(s0, s1, control points (p + 1, d))`` triples, in order."""
        return self._pieces().pieces()

    def length(self, rtol: float = 1e-10) -> float:
        """Arc length ``L = \\int_0^1 |c'(s)| ds`` in metres.

        Adaptive Gauss-Legendre quadrature on the segments
        (:meth:`trajopt.core.bspline_ops.BezierPieces.arc_length`), cached.

        Parameters
        ----------
        rtol : float
            Target relative error (> 0).
        """
        return self._pieces().arc_length(rtol)[0]

    def to_bspline(self) -> BSplineCurve:
        """The same curve as a :class:`BSplineCurve` (interior knots of multiplicity p), exactly."""
        p = self.degree
        b = self._breaks
        knots = np.concatenate([np.zeros(p + 1), np.repeat(b[1:-1], p), np.ones(p + 1)])
        return BSplineCurve(self.control_points, degree=p, knots=knots)

    # -- dictionary form --------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The ``curve`` object of ``spec/result.md`` with ``kind: "bezier"`` (see module doc)."""
        return {
            "kind": self.kind,
            "degree": self.degree,
            "knots": self._breaks.tolist(),
            "control_points": self.control_points.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PiecewiseBezier:
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        ValueError
            On a wrong ``kind``, a missing key or inconsistent sizes.
        """
        _check_kind(data, cls.kind)
        p = _int_degree(data["degree"])
        if p < 1:
            raise ValueError(f"degree must be >= 1, got {p}")
        b = np.asarray(data["knots"], dtype=float)
        pts = _control_array(data["control_points"])
        if b.ndim != 1 or b.shape[0] < 2:
            raise ValueError("knots must list at least 2 breakpoints")
        n = b.shape[0] - 1
        if pts.shape[0] != n * p + 1:
            raise ValueError(
                f"control_points must have n p + 1 = {n * p + 1} rows for {n} segments "
                f"of degree {p}, got {pts.shape[0]}"
            )
        segs = np.stack([pts[i * p : i * p + p + 1] for i in range(n)])
        return cls(segs, breaks=b)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PiecewiseBezier):
            return NotImplemented
        return bool(
            np.array_equal(self._segments, other._segments)
            and np.array_equal(self._breaks, other._breaks)
        )

    __hash__ = None  # type: ignore[assignment]


class BSplineCurve:
    """A B-spline curve of degree p, parameterised over ``s in [0, 1]``.

    .. math:: c(s) = \\sum_{i=0}^{m-1} N_{i,p}(u) P_i, \\qquad
              u = u_0 + s (u_1 - u_0),

    with ``N_{i,p}`` the B-spline basis over the knots ``t`` and the domain
    ``[u_0, u_1] = [t_p, t_m]``.  Derivatives are taken with respect to
    ``s``, i.e. ``d^r c / ds^r = (u_1 - u_0)^r d^r c / du^r``.

    The linear operators of :mod:`trajopt.core.bspline_ops` are exposed for
    solvers: :meth:`basis` (``B`` with ``B P = d^r c / ds^r``),
    :meth:`derivative` and :attr:`extraction` (exact Bezier pieces
    ``V_j = E_j P``).  Evaluation runs on the exact Bezier pieces, computed
    once per curve and cached (the curve is immutable): a ``searchsorted``
    and de Casteljau on all points at once.

    Parameters
    ----------
    control_points : array_like, shape (m, d)
        ``m >= degree + 1`` control points (metres).
    degree : int
        ``p >= 0`` (3 by default).
    knots : array_like, shape (m + p + 1,), optional
        Non-decreasing knots, each value at most ``p + 1`` times, with
        ``t_p < t_m``.  Default: clamped uniform, i.e. ``p + 1`` zeros,
        ``m - p - 1`` equally spaced interior knots, ``p + 1`` ones.

    Raises
    ------
    ValueError
        On a malformed shape, non-finite values or an invalid knot vector.
    """

    kind = "bspline"

    def __init__(self, control_points: Any, degree: int = 3, knots: Any = None) -> None:
        pts = _control_array(control_points)
        p = _int_degree(degree)
        m = pts.shape[0]
        if m < p + 1:
            raise ValueError(
                f"a degree-{p} B-spline needs at least {p + 1} control points, got {m}"
            )
        if knots is None:
            t = np.concatenate([np.zeros(p), np.linspace(0.0, 1.0, m - p + 1), np.ones(p)])
        else:
            t = np.array(knots, dtype=float)
            if t.shape != (m + p + 1,):
                raise ValueError(f"knots must have m + p + 1 = {m + p + 1} entries, got {t.shape}")
            if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0.0):
                raise ValueError("knots must be finite and non-decreasing")
            if not t[p] < t[m]:
                raise ValueError("knots: the domain [t_p, t_m] is empty")
            _, counts = np.unique(t, return_counts=True)
            if np.any(counts > p + 1):
                raise ValueError(f"knots: no value may repeat more than degree + 1 = {p + 1} times")
        self._control = _readonly(pts)
        self._knots = _readonly(t)
        self._degree = p
        self._pieces_cache: BezierPieces | None = None
        self._discontinuity: str | None = None  # "" once checked continuous

    # -- attributes -------------------------------------------------------------------------
    @property
    def control_points(self) -> np.ndarray:
        """Control points, shape (m, d), read-only."""
        return self._control

    @property
    def knots(self) -> np.ndarray:
        """Knot vector, shape (m + p + 1,), read-only."""
        return self._knots

    @property
    def degree(self) -> int:
        """Degree p."""
        return self._degree

    @property
    def dim(self) -> int:
        """Dimension d."""
        return int(self._control.shape[1])

    @property
    def domain(self) -> tuple[float, float]:
        """Knot-parameter domain ``(u_0, u_1) = (t_p, t_m)`` that ``s in [0, 1]`` maps onto."""
        p, m = self._degree, self._control.shape[0]
        return float(self._knots[p]), float(self._knots[m])

    @property
    def extraction(self) -> BezierExtraction:
        """Exact Bezier extraction of the knot vector (in the knot parameter u), cached.

        ``self.extraction.apply(self.control_points)[j]`` are the Bezier
        control points of span ``j``; ``self.extraction[j]`` is the dense
        ``(p + 1, m)`` matrix ``E_j``.  See
        :func:`trajopt.core.bspline_ops.bezier_extraction`.
        """
        return bezier_extraction(self._knots, self._degree)

    @property
    def breaks(self) -> np.ndarray:
        """Span ends in s, ``0 = b_0 < ... < b_S = 1`` (the distinct knots of the domain), read-only."""
        return self._pieces().breaks

    @property
    def spans(self) -> np.ndarray:
        """``[s0, s1]`` of every non-empty knot span, shape (S, 2)."""
        b = self._pieces().breaks
        return np.stack([b[:-1], b[1:]], axis=1)

    def __repr__(self) -> str:
        return f"BSplineCurve(control_points={self._control.shape[0]}, degree={self._degree}, dim={self.dim})"

    def _pieces(self) -> BezierPieces:
        """Exact Bezier pieces over s (may be discontinuous; never validated here)."""
        if self._pieces_cache is None:
            ext = self.extraction
            u0, u1 = self.domain
            b = (ext.breaks - u0) / (u1 - u0)
            b[0], b[-1] = 0.0, 1.0
            self._pieces_cache = BezierPieces(b, ext.apply(self._control))
        return self._pieces_cache

    def _check_continuous(self) -> None:
        """Raise ValueError for a degree-0 or discontinuous curve (the verdict is cached)."""
        if self._discontinuity is None:
            self._discontinuity = self._find_discontinuity()
        if self._discontinuity:
            raise ValueError(self._discontinuity)

    def _find_discontinuity(self) -> str:
        p = self._degree
        if p == 0:
            return "a degree-0 B-spline is not a continuous curve"
        u0, u1 = self.domain
        t = self._knots
        edges, counts = np.unique(t[(t >= u0) & (t <= u1)], return_counts=True)
        jump = np.flatnonzero(counts[1:-1] > p)
        if jump.size:
            u = float(edges[1 + jump[0]])
            return (
                f"the curve is discontinuous at s = {(u - u0) / (u1 - u0):.6g} "
                f"(knot repeated {p + 1} times)"
            )
        return ""

    # -- evaluation -------------------------------------------------------------------------
    def __call__(self, s: Any, order: int = 0) -> np.ndarray:
        """Evaluate the curve or its ``order``-th derivative with respect to s.

        Right-continuous at interior knots (where a derivative may jump), the
        last span at ``s = 1``.

        Parameters
        ----------
        s : float or array_like, shape (n,)
            Parameters in [0, 1] (values within 1e-12 outside are clipped).
        order : int
            Derivative order, >= 0 (zero beyond the degree).

        Returns
        -------
        numpy.ndarray, shape (d,) for a scalar s, else (n, d)

        Raises
        ------
        ValueError
            If ``s`` leaves [0, 1] or ``order < 0``.
        """
        if order < 0:
            raise ValueError(f"order must be >= 0, got {order}")
        x = _scalar_param(s)
        if x is not None:
            return np.zeros(self.dim) if order > self._degree else self._pieces().at(x, order)
        ss, scalar = _params(s)
        if order > self._degree:
            out = np.zeros((ss.shape[0], self.dim))
        else:
            out = self._pieces()(ss, order)
        return out[0] if scalar else out

    def basis(self, s: Any, order: int = 0, *, sparse: bool = False) -> np.ndarray | csr_matrix:
        """Basis matrix ``B`` with ``B @ control_points == self(s, order)``.

        .. math:: B_{k,i} = (u_1 - u_0)^r \\frac{d^r N_{i,p}}{du^r}(u_0 + s_k (u_1 - u_0))

        Parameters
        ----------
        s : float or array_like, shape (n,)
            Parameters in [0, 1].
        order : int
            Derivative order r >= 0 (with respect to s).
        sparse : bool
            Return a ``scipy.sparse.csr_matrix`` (at most p + 1 non-zeros per row).

        Returns
        -------
        numpy.ndarray or scipy.sparse.csr_matrix, shape (n, m) (n = 1 for a scalar s)
        """
        if order < 0:
            raise ValueError(f"order must be >= 0, got {order}")
        ss, _ = _params(s)
        u0, u1 = self.domain
        mat = basis_matrix(self._knots, self._degree, u0 + ss * (u1 - u0), order, sparse=sparse)
        if order:
            mat = mat * (u1 - u0) ** order
        return mat

    def derivative(self) -> BSplineCurve:
        """The derivative ``c'(s)`` as a B-spline of degree ``p - 1`` over the same domain.

        .. math:: Q_i = \\frac{p (P_{i+1} - P_i)}{t_{i+p+1} - t_{i+1}} (u_1 - u_0),
                  \\qquad \\text{knots } t_1 \\ldots t_{m+p-1}

        (:func:`trajopt.core.bspline_ops.derivative_matrix`).

        Raises
        ------
        ValueError
            For a degree-0 or a discontinuous curve (its derivative is not a
            B-spline curve).
        """
        p = self._degree
        if p == 0:
            raise ValueError("a degree-0 B-spline has no derivative curve")
        u0, u1 = self.domain
        t = self._knots
        _, counts = np.unique(t[(t > u0) & (t < u1)], return_counts=True)
        if np.any(counts > p):
            raise ValueError(
                "the curve is discontinuous (a knot repeated degree + 1 times): no derivative curve"
            )
        mat, tk = derivative_matrix(t, p)
        return BSplineCurve((mat @ self._control) * (u1 - u0), degree=p - 1, knots=tk)

    def to_bezier(self) -> PiecewiseBezier:
        """The same curve as a :class:`PiecewiseBezier`, one segment per non-empty knot span.

        Exact: the Bezier control points of span ``j`` are ``E_j P`` by
        Bezier extraction (blossoming, :func:`trajopt.core.bspline_ops.bezier_extraction`),
        breakpoints are the span ends mapped to s.

        Raises
        ------
        ValueError
            For degree 0, or when the curve is discontinuous (a knot repeated
            ``p + 1`` times inside the domain).
        """
        self._check_continuous()
        pcs = self._pieces()
        return PiecewiseBezier(pcs.ctrl, breaks=pcs.breaks)

    def bezier_pieces(self) -> list[tuple[float, float, np.ndarray]]:
        """The polynomial pieces as ``(s0, s1, Bezier control points (p + 1, d))``; see :meth:`to_bezier`.

        The control-point arrays are read-only views of the curve's cache.

        Raises
        ------
        ValueError
            As :meth:`to_bezier`.
        """
        self._check_continuous()
        return self._pieces().pieces()

    def length(self, rtol: float = 1e-10) -> float:
        """Arc length ``L = \\int_0^1 |c'(s)| ds`` in metres.

        Adaptive Gauss-Legendre quadrature on the exact Bezier pieces with an
        error estimate (:meth:`trajopt.core.bspline_ops.BezierPieces.arc_length`),
        cached per ``rtol``.

        Parameters
        ----------
        rtol : float
            Target relative error (> 0).

        Raises
        ------
        ValueError
            For a discontinuous curve.
        """
        if self._degree == 0:
            return 0.0
        self._check_continuous()
        return self._pieces().arc_length(rtol)[0]

    # -- dictionary form --------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The ``curve`` object of ``spec/result.md``: kind, degree, knots, control_points."""
        return {
            "kind": self.kind,
            "degree": self._degree,
            "knots": self._knots.tolist(),
            "control_points": self._control.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BSplineCurve:
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        ValueError
            On a wrong ``kind``, a missing key or an invalid spline.
        """
        _check_kind(data, cls.kind)
        return cls(data["control_points"], degree=_int_degree(data["degree"]), knots=data["knots"])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, BSplineCurve):
            return NotImplemented
        return bool(
            self._degree == other._degree
            and np.array_equal(self._control, other._control)
            and np.array_equal(self._knots, other._knots)
        )

    __hash__ = None  # type: ignore[assignment]


def _check_kind(data: Any, kind: str) -> None:
    if not isinstance(data, dict):
        raise ValueError(f"a curve must be an object, got {type(data).__name__}")
    missing = [k for k in ("kind", "degree", "knots", "control_points") if k not in data]
    if missing:
        raise ValueError(f"curve is missing {', '.join(missing)}")
    if data["kind"] != kind:
        raise ValueError(f"kind must be {kind!r}, got {data['kind']!r}")


def _int_degree(degree: Any) -> int:
    if isinstance(degree, bool) or not float(degree).is_integer() or int(degree) < 0:
        raise ValueError(f"degree must be an integer >= 0, got {degree!r}")
    return int(degree)


def curve_from_dict(data: dict[str, Any]) -> BSplineCurve | PiecewiseBezier:
    """Build the curve of a ``spec/result.md`` ``curve`` object by its ``kind``.

    Raises
    ------
    ValueError
        On an unknown kind or an invalid curve.
    """
    if not isinstance(data, dict):
        raise ValueError(f"a curve must be an object, got {type(data).__name__}")
    kinds: dict[str, type[BSplineCurve] | type[PiecewiseBezier]] = {
        "bspline": BSplineCurve,
        "bezier": PiecewiseBezier,
    }
    kind = data.get("kind")
    if kind not in kinds:
        raise ValueError(f"kind must be one of {sorted(kinds)}, got {kind!r}")
    return kinds[kind].from_dict(data)
