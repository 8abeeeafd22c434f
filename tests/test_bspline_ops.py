"""Linear operators of B-splines (trajopt.core.bspline_ops) against independent references.

References: :class:`scipy.interpolate.BSpline` (values, derivatives and its
own ``derivative()``), the Bernstein formula of :func:`trajopt.core.curve.bernstein`,
central finite differences, and a dense composite Gauss-Legendre quadrature
for the arc length.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.interpolate import BSpline

from trajopt.core import bspline_ops as ops
from trajopt.core.curve import BSplineCurve, PiecewiseBezier, bernstein

coords = st.floats(-100.0, 100.0, allow_nan=False, allow_infinity=False)


@st.composite
def splines(
    draw: st.DrawFn, max_degree: int = 5, allow_jumps: bool = True
) -> tuple[np.ndarray, int, np.ndarray]:
    """``(knots, degree, control points)``: clamped or not, repeated interior knots, any domain.

    Interior knots lie on a 1/16 grid (no knife-edge gaps); multiplicities up
    to ``p + 1`` (a jump) when ``allow_jumps``, else up to ``p``.
    """
    p = draw(st.integers(1, max_degree))
    grid = draw(st.lists(st.integers(1, 15), min_size=0, max_size=8))
    vals, counts = np.unique(np.array(grid, dtype=float) / 16.0, return_counts=True)
    interior = np.repeat(vals, np.minimum(counts, p + 1 if allow_jumps else p))
    if draw(st.booleans()):  # clamped
        t = np.concatenate([np.zeros(p + 1), interior, np.ones(p + 1)])
    else:  # distinct end knots: the domain [t_p, t_m] is still [0, 1]
        ends = np.arange(p + 1) / 16.0
        t = np.concatenate([ends[::-1] * -1.0, interior, 1.0 + ends])
    scale = draw(st.sampled_from([0.5, 1.0, 7.0, 60.0]))
    offset = draw(st.floats(-10.0, 10.0))
    t = t * scale + offset
    m = t.shape[0] - p - 1
    pts = draw(arrays(float, (m, draw(st.sampled_from([2, 3]))), elements=coords))
    return t, p, pts


def _hmin(t: np.ndarray) -> float:
    d = np.diff(t)
    return float(d[d > 0.0].min())


def _params(t: np.ndarray, p: int, rng: np.random.Generator, n: int = 40) -> np.ndarray:
    """Random parameters in the domain, plus every knot of the domain (right-continuity)."""
    m = t.shape[0] - p - 1
    lo, hi = t[p], t[m]
    knots = t[(t >= lo) & (t <= hi)]
    return np.concatenate([rng.uniform(lo, hi, n), knots])


def _tol(pts: np.ndarray, t: np.ndarray, p: int, order: int, rel: float = 1e-11) -> float:
    """Rounding scale of an order-r derivative: ``rel max|P| (p / h_min)^r``."""
    return rel * (1.0 + float(np.abs(pts).max())) * (max(p, 1) / _hmin(t)) ** order


@settings(max_examples=60, deadline=None)
@given(splines(), st.integers(0, 2**32 - 1))
def test_basis_matrix_matches_scipy(data: tuple[np.ndarray, int, np.ndarray], seed: int) -> None:
    t, p, pts = data
    s = _params(t, p, np.random.default_rng(seed))
    ref = BSpline(t, pts, p, extrapolate=False)
    for order in range(4):
        want = ref(s, nu=order) if order <= p else np.zeros((s.size, pts.shape[1]))
        tol = _tol(pts, t, p, order)
        dense = ops.basis_matrix(t, p, s, order)
        sparse = ops.basis_matrix(t, p, s, order, sparse=True)
        assert dense.shape == sparse.shape == (s.size, pts.shape[0])
        assert np.all(np.count_nonzero(dense, axis=1) <= p + 1)
        np.testing.assert_allclose(dense @ pts, want, rtol=0, atol=tol)
        np.testing.assert_allclose(sparse @ pts, want, rtol=0, atol=tol)
        np.testing.assert_allclose(ops.evaluate(t, p, pts, s, order), want, rtol=0, atol=tol)
        if order == 0:  # partition of unity, non-negative
            np.testing.assert_allclose(dense.sum(axis=1), 1.0, atol=1e-13)
            assert dense.min() >= -1e-15


@settings(max_examples=60, deadline=None)
@given(splines(), st.integers(0, 2**32 - 1))
def test_extraction_reproduces_the_spline(
    data: tuple[np.ndarray, int, np.ndarray], seed: int
) -> None:
    t, p, pts = data
    rng = np.random.default_rng(seed)
    ext = ops.bezier_extraction(t, p)
    ref = BSpline(t, pts, p, extrapolate=False)
    ctrl = ext.apply(pts)
    m = pts.shape[0]
    assert ctrl.shape == (len(ext), p + 1, pts.shape[1])
    np.testing.assert_array_equal(ext.breaks, np.unique(t[(t >= t[p]) & (t <= t[m])]))
    scale = 1.0 + float(np.abs(pts).max())
    mats = ext.matrices()
    stacked = ext.sparse() @ pts
    for j in range(len(ext)):
        a, b = ext.breaks[j], ext.breaks[j + 1]
        u = np.concatenate([rng.uniform(0.0, 1.0, 9), [0.0]])  # not u = 1: right-continuity
        got = bernstein(p, u) @ ctrl[j]
        np.testing.assert_allclose(got, ref(a + u * (b - a)), rtol=0, atol=1e-12 * scale)
        e_j = ext[j]
        assert e_j.shape == (p + 1, m)
        np.testing.assert_allclose(e_j @ pts, ctrl[j], rtol=0, atol=1e-13 * scale)
        np.testing.assert_array_equal(mats[j], e_j)
        np.testing.assert_allclose(
            stacked[j * (p + 1) : (j + 1) * (p + 1)], ctrl[j], atol=1e-13 * scale
        )
    # a product of convex combinations: rows non-negative and affine (sum to one)
    assert ext.local.min() >= 0.0
    np.testing.assert_allclose(ext.local.sum(axis=2), 1.0, atol=1e-13)


@settings(max_examples=50, deadline=None)
@given(
    splines(allow_jumps=False), st.integers(0, 2**32 - 1)
)  # scipy refuses to differentiate jumps
def test_derivative_matrix_matches_scipy_derivative(
    data: tuple[np.ndarray, int, np.ndarray], seed: int
) -> None:
    t, p, pts = data
    s = _params(t, p, np.random.default_rng(seed))
    ref = BSpline(t, pts, p, extrapolate=False)
    for order in range(1, min(p, 3) + 1):
        mat, tk = ops.derivative_matrix(t, p, order)
        assert mat.shape == (pts.shape[0] - order, pts.shape[0])
        np.testing.assert_array_equal(tk, t[order:-order])
        sparse, _ = ops.derivative_matrix(t, p, order, sparse=True)
        np.testing.assert_allclose(sparse.toarray(), mat)
        q = mat @ pts
        want = ref(s, nu=order)
        tol = _tol(pts, t, p, order)
        np.testing.assert_allclose(BSpline(tk, q, p - order)(s), want, rtol=0, atol=tol)
        try:  # scipy's own derivative curve, where it accepts the knots
            theirs = ref.derivative(order)
        except ValueError:  # "internal repeated knots": the order-r derivative jumps there
            pass
        else:
            np.testing.assert_array_equal(theirs.t, tk)
            np.testing.assert_allclose(theirs.c[: q.shape[0]], q, rtol=0, atol=tol)
        # the derivative basis composed with the map is the order-r basis matrix
        composed = ops.basis_matrix(tk, p - order, s) @ mat
        np.testing.assert_allclose(composed @ pts, ops.basis_matrix(t, p, s, order) @ pts, atol=tol)


@settings(max_examples=40, deadline=None)
@given(splines(allow_jumps=False), st.integers(0, 2**32 - 1))
def test_derivatives_against_finite_differences(
    data: tuple[np.ndarray, int, np.ndarray], seed: int
) -> None:
    t, p, pts = data
    rng = np.random.default_rng(seed)
    ext = ops.bezier_extraction(t, p)
    # points well inside spans (the derivative may jump at a knot)
    j = rng.integers(0, len(ext), 12)
    a, b = ext.breaks[j], ext.breaks[j + 1]
    s = a + rng.uniform(0.25, 0.75, j.size) * (b - a)
    h = 1e-5 * _hmin(t)
    scale = 1.0 + float(np.abs(pts).max())
    for order in range(1, min(p, 3) + 1):
        lower = lambda x, r=order - 1: ops.evaluate(t, p, pts, x, r)  # noqa: E731
        fd = (lower(s + h) - lower(s - h)) / (2.0 * h)
        # truncation h^2 c^(r+2) / 6 and rounding eps c^(r-1) / h, both in units of scale / h_min^r
        tol = 1e-4 * scale * (max(p, 1) / _hmin(t)) ** order
        np.testing.assert_allclose(ops.evaluate(t, p, pts, s, order), fd, rtol=0, atol=tol)
        q = ops.derivative_matrix(t, p)[0] @ pts
        np.testing.assert_allclose(
            ops.evaluate(t[1:-1], p - 1, q, s, order - 1), fd, rtol=0, atol=tol
        )


def _reference_length(c: BSplineCurve, sub: int = 8) -> float:
    """Adaptive ``scipy.integrate.quad`` of scipy's derivative norm on ``sub`` parts of each span.

    (QUADPACK's extrapolation copes with the kinks of ``|c'|`` where the speed vanishes.)
    """
    from scipy.integrate import quad

    spl = BSpline(c.knots, c.control_points, c.degree).derivative()
    u0, u1 = c.domain
    edges = np.unique(c.knots[(c.knots >= u0) & (c.knots <= u1)])
    total = 0.0
    for a, b in itertools.pairwise(edges):
        cuts = np.linspace(a, b, sub + 1)
        for lo, hi in itertools.pairwise(cuts):
            val, _ = quad(
                lambda u: float(np.linalg.norm(spl(u))), lo, hi, epsabs=0.0, epsrel=1e-13, limit=400
            )
            total += val
    return total


@settings(max_examples=30, deadline=None)
@given(splines(max_degree=5, allow_jumps=False))
def test_length_against_dense_quadrature(data: tuple[np.ndarray, int, np.ndarray]) -> None:
    t, p, pts = data
    c = BSplineCurve(pts, degree=p, knots=t)
    ref = _reference_length(c)
    got = c.length(rtol=1e-10)
    polygon = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    assert got == pytest.approx(ref, rel=1e-9, abs=1e-9 * (1.0 + polygon))
    chord = float(np.linalg.norm(c(1.0) - c(0.0)))
    assert chord * (1 - 1e-12) - 1e-12 <= got <= polygon * (1 + 1e-12) + 1e-12


def test_length_through_a_cusp() -> None:
    # a planar cubic with a cusp (zero speed) inside, and one with zero speed at an end
    cusp = BSplineCurve([[0.0, 0.0], [2.0, 1.0], [-1.0, 1.0], [1.0, 0.0]], degree=3)
    rest = BSplineCurve([[0.0, 0.0], [0.0, 0.0], [1.0, 2.0], [3.0, 0.0], [4.0, 1.0]], degree=3)
    for c in (cusp, rest):
        ref = _reference_length(c, sub=16)
        val, err = c._pieces().arc_length(1e-10)
        assert val == pytest.approx(ref, rel=1e-9)
        assert err <= 1e-9 * val
        assert c.length(rtol=1e-6) == pytest.approx(ref, rel=1e-6)


@settings(max_examples=40, deadline=None)
@given(splines(allow_jumps=False), st.integers(0, 2**32 - 1))
def test_curve_evaluation_and_operators(
    data: tuple[np.ndarray, int, np.ndarray], seed: int
) -> None:
    t, p, pts = data
    c = BSplineCurve(pts, degree=p, knots=t)
    u0, u1 = c.domain
    ref = BSpline(t, pts, p, extrapolate=False)
    rng = np.random.default_rng(seed)
    s = np.concatenate([rng.uniform(0.0, 1.0, 30), c.breaks])
    u = np.clip(u0 + s * (u1 - u0), u0, u1)
    for order in range(4):
        want = (ref(u, nu=order) if order <= p else np.zeros((s.size, c.dim))) * (u1 - u0) ** order
        tol = _tol(pts, t, p, order) * (u1 - u0) ** order * 10
        got = c(s, order)
        np.testing.assert_allclose(got, want, rtol=0, atol=tol)
        np.testing.assert_allclose(c.basis(s, order) @ pts, want, rtol=0, atol=tol)
        np.testing.assert_allclose(c.basis(s, order, sparse=True) @ pts, want, rtol=0, atol=tol)
        for k in (0, 7, s.size - 1):  # the scalar path agrees with the batch path
            np.testing.assert_allclose(c(float(s[k]), order), got[k], rtol=0, atol=tol)
    # exact Bezier pieces, joined
    bz = c.to_bezier()
    scale = 1.0 + float(np.abs(pts).max())
    for s0, s1, ctrl in c.bezier_pieces():
        x = rng.uniform(0.0, 1.0, 5)
        np.testing.assert_allclose(
            bernstein(p, x) @ ctrl, ref(u0 + (s0 + x * (s1 - s0)) * (u1 - u0)), atol=1e-12 * scale
        )
    np.testing.assert_allclose(bz(s), c(s), rtol=0, atol=1e-12 * scale)
    np.testing.assert_array_equal(c.spans[:, 0], c.breaks[:-1])
    np.testing.assert_array_equal(c.spans[:, 1], c.breaks[1:])
    assert c.breaks[0] == 0.0 and c.breaks[-1] == 1.0
    assert len(c.extraction) == c.spans.shape[0]


@settings(max_examples=30, deadline=None)
@given(
    st.integers(1, 5),
    st.integers(1, 6),
    st.sampled_from([2, 3]),
    st.integers(0, 2**32 - 1),
)
def test_piecewise_bezier_is_vectorised_bernstein(p: int, n: int, d: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    seg = rng.normal(size=(n, p + 1, d)) * 10
    seg[1:, 0] = seg[:-1, -1]
    breaks = np.concatenate(
        [[0.0], np.sort(rng.choice(np.arange(1, 16), n - 1, replace=False)) / 16, [1.0]]
    )
    c = PiecewiseBezier(seg, breaks=breaks)
    s = np.concatenate([rng.uniform(0.0, 1.0, 25), breaks])
    idx = np.clip(np.searchsorted(breaks, s, side="right") - 1, 0, n - 1)
    w = breaks[idx + 1] - breaks[idx]
    u = (s - breaks[idx]) / w
    for order in range(3):
        want = np.empty((s.size, d))
        for k in range(s.size):
            q = seg[idx[k]]
            for _ in range(order):
                q = (q.shape[0] - 1) * np.diff(q, axis=0) if q.shape[0] > 1 else np.zeros((1, d))
            want[k] = bernstein(q.shape[0] - 1, u[k : k + 1])[0] @ q / w[k] ** order
        tol = 1e-11 * (1.0 + np.abs(seg).max()) * (16.0 * p) ** order
        np.testing.assert_allclose(c(s, order), want, rtol=0, atol=tol)
        np.testing.assert_allclose(c(float(s[3]), order), want[3], rtol=0, atol=tol)


def test_degree_zero_and_order_beyond_the_degree() -> None:
    t = np.array([0.0, 0.25, 0.5, 1.0])
    pts = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    s = np.array([0.0, 0.1, 0.25, 0.7, 1.0])
    np.testing.assert_allclose(ops.evaluate(t, 0, pts, s), pts[[0, 0, 1, 2, 2]])
    assert not ops.basis_matrix(t, 0, s, order=1).any()
    assert ops.basis_matrix(t, 0, s, order=2, sparse=True).nnz == 0
    assert len(ops.bezier_extraction(t, 0)) == 3
    c = BSplineCurve(np.eye(4, 3), degree=2)
    assert not c(np.linspace(0, 1, 5), 3).any() and not c(0.5, 4).any()


def test_extraction_is_cached_and_read_only() -> None:
    t = np.array([0, 0, 0, 0, 0.3, 0.3, 0.6, 1, 1, 1, 1], dtype=float)
    a, b = ops.bezier_extraction(t, 3), ops.bezier_extraction(t.tolist(), 3)
    assert a is b
    with pytest.raises(ValueError):
        a.local[0, 0, 0] = 2.0
    c = BSplineCurve(np.arange(14.0).reshape(7, 2), degree=3, knots=t)
    with pytest.raises(ValueError):
        c.bezier_pieces()[0][2][0, 0] = 1.0


def test_operators_reject_misuse() -> None:
    t = np.array([0, 0, 0, 0.5, 1, 1, 1], dtype=float)
    with pytest.raises(ValueError, match="knot domain"):
        ops.basis_matrix(t, 2, [1.5])
    with pytest.raises(ValueError, match="knot domain"):
        ops.basis_matrix(t, 2, [np.nan])
    with pytest.raises(ValueError, match="order"):
        ops.basis_matrix(t, 2, [0.5], order=-1)
    with pytest.raises(ValueError, match="non-decreasing"):
        ops.basis_matrix(t[::-1], 2, [0.5])
    with pytest.raises(ValueError, match="at least"):
        ops.bezier_extraction([0.0, 1.0], 2)
    with pytest.raises(ValueError, match=r"1\.\.degree"):
        ops.derivative_matrix(t, 2, order=3)
    with pytest.raises(ValueError, match="shape"):
        ops.evaluate(t, 2, np.zeros((3, 2)), [0.5])
    with pytest.raises(ValueError, match="rtol"):
        BSplineCurve(np.zeros((4, 2))).length(rtol=0.0)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        BSplineCurve(np.zeros((4, 2))).basis([2.0])


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 5), st.integers(0, 2**32 - 1))
def test_de_casteljau_and_hodograph_helpers(p: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    ctrl = rng.normal(size=(7, p + 1, 3))
    u = rng.uniform(0.0, 1.0, 7)
    want = np.einsum(
        "nk,nkd->nd", np.stack([bernstein(p, u[i : i + 1])[0] for i in range(7)]), ctrl
    )
    np.testing.assert_allclose(ops.de_casteljau(ctrl, u), want, atol=1e-12)
    h = ops.hodograph(ctrl, 1)
    assert h.shape == (7, max(p, 1), 3)
    if p >= 1:
        eps = 1e-6
        fd = (ops.de_casteljau(ctrl, u + eps) - ops.de_casteljau(ctrl, u - eps)) / (2 * eps)
        np.testing.assert_allclose(ops.de_casteljau(h, u), fd, atol=1e-5)
    assert not ops.hodograph(ctrl, p + 1).any()
    with pytest.raises(ValueError, match="strictly increasing"):
        ops.BezierPieces([0.0, 0.0], ctrl[:1])


@given(st.integers(2, 7), st.floats(0.05, 0.95), st.integers(0, 10_000))
@settings(max_examples=40, deadline=None)
def test_split_bezier_halves_trace_the_same_curve(k: int, u: float, seed: int) -> None:
    """``[0, u]`` and ``[u, 1]`` of a split piece, re-parameterised, equal the piece there."""
    ctrl = np.random.default_rng(seed).normal(size=(k, 3))
    left, right = ops.split_bezier(ctrl, u)
    w = np.linspace(0.0, 1.0, 17)
    whole = ops.de_casteljau(np.repeat(ctrl[None], 17, axis=0), w * u)
    np.testing.assert_allclose(
        ops.de_casteljau(np.repeat(left[None], 17, axis=0), w), whole, atol=1e-12
    )
    whole = ops.de_casteljau(np.repeat(ctrl[None], 17, axis=0), u + w * (1 - u))
    np.testing.assert_allclose(
        ops.de_casteljau(np.repeat(right[None], 17, axis=0), w), whole, atol=1e-12
    )
