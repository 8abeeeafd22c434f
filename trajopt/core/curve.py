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

import itertools
from math import comb
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from scipy.interpolate import BSpline

__all__ = ["BSplineCurve", "PiecewiseBezier", "bernstein", "curve_from_dict"]

#: Relative tolerance (of the control-point extent) for continuity checks.
_CONTINUITY_RTOL = 1e-9


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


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
    arr = np.atleast_1d(arr)
    if arr.ndim != 1:
        raise ValueError(f"s must be a scalar or a 1-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < -1e-12) or np.any(arr > 1.0 + 1e-12):
        raise ValueError("s must lie in [0, 1]")
    return np.clip(arr, 0.0, 1.0), scalar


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
        ss, scalar = _params(s)
        b = self._breaks
        idx = np.clip(np.searchsorted(b, ss, side="right") - 1, 0, len(self) - 1)
        width = b[idx + 1] - b[idx]
        u = np.clip((ss - b[idx]) / width, 0.0, 1.0)
        out = np.empty((ss.shape[0], self.dim))
        for i in np.unique(idx):
            m = idx == i
            q = bezier_derivative_control(self._segments[i], order)
            out[m] = bernstein(q.shape[0] - 1, u[m]) @ q / width[m][:, None] ** order
        return out[0] if scalar else out

    def bezier_pieces(self) -> list[tuple[float, float, np.ndarray]]:
        """The segments as ``(s0, s1, control points (p + 1, d))`` triples, in order."""
        b = self._breaks
        return [(float(b[i]), float(b[i + 1]), self._segments[i]) for i in range(len(self))]

    def length(self, rtol: float = 1e-10) -> float:
        """Arc length ``L = \\int_0^1 |c'(s)| ds`` in metres, by adaptive quadrature per segment.

        Parameters
        ----------
        rtol : float
            Relative tolerance passed to :func:`scipy.integrate.quad`.
        """
        return _piecewise_length(self.bezier_pieces(), rtol)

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
    ``s``, i.e. ``d^r c / ds^r = (u_1 - u_0)^r d^r c / du^r``.  Evaluation uses
    :class:`scipy.interpolate.BSpline` (imported on first use).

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
        self._spline_cache: BSpline | None = None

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

    def __repr__(self) -> str:
        return f"BSplineCurve(control_points={self._control.shape[0]}, degree={self._degree}, dim={self.dim})"

    def _spline(self) -> BSpline:
        if self._spline_cache is None:
            from scipy.interpolate import BSpline

            self._spline_cache = BSpline(self._knots, self._control, self._degree, extrapolate=True)
        return self._spline_cache

    # -- evaluation -------------------------------------------------------------------------
    def __call__(self, s: Any, order: int = 0) -> np.ndarray:
        """Evaluate the curve or its ``order``-th derivative with respect to s.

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
        ss, scalar = _params(s)
        u0, u1 = self.domain
        if order > self._degree:
            out = np.zeros((ss.shape[0], self.dim))
        else:
            out = np.asarray(self._spline()(u0 + ss * (u1 - u0), nu=order)) * (u1 - u0) ** order
        return out[0] if scalar else out

    def derivative(self) -> BSplineCurve:
        """The derivative ``c'(s)`` as a B-spline of degree ``p - 1`` over the same domain.

        .. math:: Q_i = \\frac{p (P_{i+1} - P_i)}{t_{i+p+1} - t_{i+1}} (u_1 - u_0),
                  \\qquad \\text{knots } t_1 \\ldots t_{m+p-1}.

        Raises
        ------
        ValueError
            For a degree-0 or a discontinuous curve (its derivative is not a
            B-spline curve).
        """
        p = self._degree
        if p == 0:
            raise ValueError("a degree-0 B-spline has no derivative curve")
        t, c = self._knots, self._control
        u0, u1 = self.domain
        _, counts = np.unique(t[(t > u0) & (t < u1)], return_counts=True)
        if np.any(counts > p):
            raise ValueError(
                "the curve is discontinuous (a knot repeated degree + 1 times): no derivative curve"
            )
        den = t[p + 1 : p + c.shape[0]] - t[1 : c.shape[0]]
        with np.errstate(divide="ignore", invalid="ignore"):
            q = np.where(den[:, None] > 0.0, p * np.diff(c, axis=0) / den[:, None], 0.0)
        return BSplineCurve(q * (u1 - u0), degree=p - 1, knots=t[1:-1])

    def to_bezier(self) -> PiecewiseBezier:
        """The same curve as a :class:`PiecewiseBezier`, one segment per non-empty knot span.

        On each span ``[t_j, t_{j+1}]`` the spline is a polynomial of degree p;
        its Bezier control points solve ``B V = c(u_k)`` at ``p + 1`` Chebyshev
        nodes inside the span (``B`` the Bernstein matrix there), exact up to
        rounding.  Breakpoints are the span ends mapped to s.

        The end control points of every segment are set to the exact joint
        values ``c(t_j)``.

        Raises
        ------
        ValueError
            For degree 0, or when the curve is discontinuous (a knot repeated
            ``p + 1`` times inside the domain).
        """
        p = self._degree
        if p == 0:
            raise ValueError("a degree-0 B-spline is not a continuous curve")
        u0, u1 = self.domain
        t = self._knots
        edges, counts = np.unique(t[(t >= u0) & (t <= u1)], return_counts=True)
        jump = np.flatnonzero(counts[1:-1] > p)
        if jump.size:
            u = float(edges[1 + jump[0]])
            raise ValueError(
                f"the curve is discontinuous at s = {(u - u0) / (u1 - u0):.6g} "
                f"(knot repeated {p + 1} times)"
            )
        k = np.arange(p + 1)
        x = 0.5 - 0.5 * np.cos((2 * k + 1) * np.pi / (2 * (p + 1)))  # Chebyshev nodes in (0, 1)
        basis_inv = np.linalg.inv(bernstein(p, x))
        spl = self._spline()
        ends = np.asarray(spl(edges))  # exact joint values (the curve is continuous)
        segs = []
        for j, (a, b) in enumerate(itertools.pairwise(edges)):
            ctrl = basis_inv @ np.asarray(spl(a + x * (b - a)))
            ctrl[0], ctrl[-1] = ends[j], ends[j + 1]
            segs.append(ctrl)
        return PiecewiseBezier(np.stack(segs), breaks=(edges - u0) / (u1 - u0))

    def bezier_pieces(self) -> list[tuple[float, float, np.ndarray]]:
        """The polynomial pieces as ``(s0, s1, Bezier control points (p + 1, d))``; see :meth:`to_bezier`."""
        return self.to_bezier().bezier_pieces()

    def length(self, rtol: float = 1e-10) -> float:
        """Arc length ``L = \\int_0^1 |c'(s)| ds`` in metres, by adaptive quadrature per knot span.

        Parameters
        ----------
        rtol : float
            Relative tolerance passed to :func:`scipy.integrate.quad`.
        """
        if self._degree == 0:
            return 0.0
        return _piecewise_length(self.bezier_pieces(), rtol)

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


def _piecewise_length(pieces: list[tuple[float, float, np.ndarray]], rtol: float) -> float:
    from scipy.integrate import quad

    total = 0.0
    for s0, s1, ctrl in pieces:
        q = bezier_derivative_control(ctrl, 1)  # d/du, u in [0, 1]
        deg = q.shape[0] - 1

        def speed(u: float, q: np.ndarray = q, deg: int = deg) -> float:
            return float(np.linalg.norm(bernstein(deg, np.array([u]))[0] @ q))

        bound = float(np.sum(np.linalg.norm(np.diff(ctrl, axis=0), axis=1)))
        if bound == 0.0 or s1 <= s0:
            continue
        val, _ = quad(speed, 0.0, 1.0, epsabs=rtol * bound * 1e-3, epsrel=rtol, limit=200)
        total += val
    return total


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
