"""Curves (B-spline, piecewise Bezier) and sampled trajectories of trajopt.core."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from trajopt.core.curve import BSplineCurve, PiecewiseBezier, curve_from_dict
from trajopt.core.trajectory import SampledTrajectory

coords = st.floats(-1000.0, 1000.0, allow_nan=False, allow_infinity=False)


@st.composite
def splines(draw: st.DrawFn) -> BSplineCurve:
    degree = draw(st.integers(1, 5))
    dim = draw(st.sampled_from([2, 3]))
    m = draw(st.integers(degree + 1, degree + 8))
    pts = draw(arrays(float, (m, dim), elements=coords))
    if draw(st.booleans()):
        return BSplineCurve(pts, degree=degree)
    # random clamped knots with interior multiplicities up to the degree
    interior = sorted(
        draw(
            st.lists(
                st.sampled_from([0.2, 0.35, 0.5, 0.8]),
                min_size=m - degree - 1,
                max_size=m - degree - 1,
            )
        )
    )
    _, counts = np.unique(interior, return_counts=True)
    if counts.size and counts.max() > degree:
        interior = list(np.linspace(0.1, 0.9, m - degree - 1))
    knots = np.concatenate(
        [np.full(degree + 1, -2.0), np.array(interior) * 6.0 - 2.0, np.full(degree + 1, 4.0)]
    )
    return BSplineCurve(pts, degree=degree, knots=knots)


S = np.linspace(0.0, 1.0, 37)


def test_import_is_light() -> None:
    code = (
        "import sys, trajopt.core.curve, trajopt.core.trajectory\n"
        "bad = [m for m in sys.modules if m.startswith(('scipy', 'trajopt.world'))]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_default_knots_are_clamped_uniform() -> None:
    c = BSplineCurve(np.arange(12.0).reshape(6, 2), degree=3)
    np.testing.assert_allclose(c.knots, [0, 0, 0, 0, 1 / 3, 2 / 3, 1, 1, 1, 1])
    np.testing.assert_allclose(c(0.0), [0, 1])
    np.testing.assert_allclose(c(1.0), [10, 11])
    assert c(S).shape == (S.size, 2)
    assert c(0.5).shape == (2,)


@settings(max_examples=40, deadline=None)
@given(splines())
def test_bezier_pieces_reproduce_the_spline(c: BSplineCurve) -> None:
    bz = c.to_bezier()
    tol = 1e-8 * (1.0 + np.abs(c.control_points).max())
    for order in (0, 1, 2):
        np.testing.assert_allclose(bz(S, order), c(S, order), atol=tol * 100**order)
    np.testing.assert_allclose(bz.to_bspline()(S), c(S), atol=tol)


@settings(max_examples=40, deadline=None)
@given(splines())
def test_derivative_curve_matches_order_one(c: BSplineCurve) -> None:
    tol = 1e-8 * (1.0 + np.abs(c.control_points).max())
    d = c.derivative()
    assert d.degree == c.degree - 1
    np.testing.assert_allclose(d(S), c(S, 1), atol=tol * 100)
    _, counts = np.unique(c.knots[c.degree + 1 : -c.degree - 1], return_counts=True)
    if c.degree >= 2 and not np.any(counts >= c.degree):  # else c' is discontinuous
        np.testing.assert_allclose(d.derivative()(S), c(S, 2), atol=tol * 1e4)


@settings(max_examples=25, deadline=None)
@given(arrays(float, 3, elements=coords), arrays(float, 3, elements=coords), st.integers(1, 4))
def test_length_of_a_straight_spline(a: np.ndarray, b: np.ndarray, degree: int) -> None:
    pts = a + np.linspace(0.0, 1.0, degree + 3)[:, None] * (b - a)
    c = BSplineCurve(pts, degree=degree)
    assert c.length() == pytest.approx(np.linalg.norm(b - a), rel=1e-8, abs=1e-9)


def test_length_of_a_circle_interpolant() -> None:
    from scipy.interpolate import make_interp_spline

    r = 7.0
    th = np.linspace(0.0, np.pi, 60)
    spl = make_interp_spline(th / np.pi, np.c_[r * np.cos(th), r * np.sin(th)], k=3)
    c = BSplineCurve(spl.c, degree=3, knots=spl.t)
    assert c.length() == pytest.approx(np.pi * r, rel=1e-6)


@settings(max_examples=25, deadline=None)
@given(splines())
def test_bspline_dict_round_trip(c: BSplineCurve) -> None:
    d = json.loads(json.dumps(c.to_dict()))
    assert set(d) == {"kind", "degree", "knots", "control_points"} and d["kind"] == "bspline"
    back = curve_from_dict(d)
    assert back == c


def test_bspline_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="at least 4 control points"):
        BSplineCurve(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="knots must have"):
        BSplineCurve(np.zeros((4, 3)), knots=[0, 1])
    with pytest.raises(ValueError, match="non-decreasing"):
        BSplineCurve(np.zeros((4, 2)), knots=[0, 0, 0, 1, 0, 1, 1, 1])
    with pytest.raises(ValueError, match="finite"):
        BSplineCurve([[0, 0], [1, np.nan], [2, 0], [3, 0]])
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        BSplineCurve(np.zeros((4, 2)))(1.5)
    with pytest.raises(ValueError, match="kind"):
        BSplineCurve.from_dict({"kind": "bezier", "degree": 3, "knots": [], "control_points": []})
    with pytest.raises(ValueError, match="missing"):
        curve_from_dict({"kind": "bspline"})
    discontinuous = BSplineCurve(
        np.arange(8.0).reshape(4, 2), degree=1, knots=[0, 0, 0.5, 0.5, 1, 1]
    )
    with pytest.raises(ValueError, match="discontinuous"):
        discontinuous.to_bezier()


def test_piecewise_bezier_formula_and_joints() -> None:
    seg = [
        np.array([[0, 0], [1, 2], [3, 2], [4, 0]], float),
        np.array([[4, 0], [5, -2], [7, -2], [8, 0]], float),
    ]
    c = PiecewiseBezier(seg, breaks=[0.0, 0.25, 1.0])
    u = 0.3
    p0, p1, p2, p3 = seg[0]
    expect = (1 - u) ** 3 * p0 + 3 * u * (1 - u) ** 2 * p1 + 3 * u**2 * (1 - u) * p2 + u**3 * p3
    np.testing.assert_allclose(c(0.25 * u), expect)
    deriv = 3 * ((1 - u) ** 2 * (p1 - p0) + 2 * u * (1 - u) * (p2 - p1) + u**2 * (p3 - p2)) / 0.25
    np.testing.assert_allclose(c(0.25 * u, 1), deriv)
    np.testing.assert_allclose(c(1.0), [8, 0])
    assert c.control_points.shape == (7, 2)
    np.testing.assert_allclose(c.to_bspline()(S), c(S), atol=1e-12)
    np.testing.assert_allclose(c.to_bspline()(S, 1), c(S, 1), atol=1e-9)
    back = curve_from_dict(json.loads(json.dumps(c.to_dict())))
    assert isinstance(back, PiecewiseBezier) and back == c
    assert c.to_dict()["kind"] == "bezier"
    straight = PiecewiseBezier([np.linspace([0, 0, 0], [3, 4, 0], 4)])
    assert straight.length() == pytest.approx(5.0, rel=1e-10)


def test_piecewise_bezier_rejects_gaps_and_bad_breaks() -> None:
    with pytest.raises(ValueError, match="do not join"):
        PiecewiseBezier([np.zeros((4, 2)), np.ones((4, 2))])
    with pytest.raises(ValueError, match="strictly increasing"):
        PiecewiseBezier([np.zeros((4, 2)), np.zeros((4, 2))], breaks=[0, 0, 1])
    with pytest.raises(ValueError, match="from 0 to 1"):
        PiecewiseBezier([np.zeros((4, 2))], breaks=[0, 2])
    with pytest.raises(ValueError, match="n p \\+ 1"):
        PiecewiseBezier.from_dict(
            {"kind": "bezier", "degree": 3, "knots": [0, 1], "control_points": [[0, 0]] * 5}
        )


# ---------------------------------------------------------------------------------------------
# SampledTrajectory
# ---------------------------------------------------------------------------------------------
@st.composite
def cubic_motion(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    coef = draw(arrays(float, (4, 3), elements=st.floats(-10, 10)))
    gaps = draw(st.lists(st.floats(0.05, 3.0), min_size=1, max_size=8))
    t = np.concatenate([[draw(st.floats(-5, 5))], np.cumsum(gaps)])
    t[1:] += t[0]
    return coef, t


def _poly(coef: np.ndarray, t: np.ndarray, order: int) -> np.ndarray:
    """``order``-th derivative of ``sum_k coef[k] t^k``."""
    return np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyder(coef, order)).T


@settings(max_examples=40, deadline=None)
@given(cubic_motion())
def test_hermite_reproduces_cubics(data: tuple[np.ndarray, np.ndarray]) -> None:
    coef, t = data
    tr = SampledTrajectory(t, _poly(coef, t, 0), _poly(coef, t, 1), _poly(coef, t, 2))
    q = np.linspace(t[0], t[-1], 53)
    scale = 1.0 + np.abs(_poly(coef, q, 0)).max()
    np.testing.assert_allclose(tr(q), _poly(coef, q, 0), atol=1e-9 * scale)
    np.testing.assert_allclose(tr(q, 1), _poly(coef, q, 1), atol=1e-8 * scale)
    np.testing.assert_allclose(tr(t, 2), _poly(coef, t, 2), atol=1e-9 * scale)  # at the samples
    assert tr.duration == pytest.approx(t[-1] - t[0])


def test_acceleration_is_linear_between_samples() -> None:
    tr = SampledTrajectory([0.0, 2.0], [[0, 0], [1, 0]], [[0, 0], [1, 0]], [[1, 0], [3, 2]])
    np.testing.assert_allclose(tr(0.5, 2), [1.5, 0.5])
    np.testing.assert_allclose(tr(np.array([0.0, 2.0])), [[0, 0], [1, 0]])


def test_trajectory_sample_and_round_trip() -> None:
    t = np.array([0.0, 1.0, 2.5])
    tr = SampledTrajectory(
        t, [[0, 0, 0], [1, 0, 0], [2, 1, 0]], [[1, 0, 0], [1, 0, 0], [0, 1, 0]], np.zeros((3, 3))
    )
    res = tr.sample(0.4)
    np.testing.assert_allclose(res.t, [0, 0.4, 0.8, 1.2, 1.6, 2.0, 2.4, 2.5])
    np.testing.assert_allclose(res.position, tr(res.t))
    np.testing.assert_allclose(res.velocity, tr(res.t, 1))
    d = json.loads(json.dumps(tr.to_dict()))
    assert set(d) == {"t", "position", "velocity", "acceleration"}
    assert SampledTrajectory.from_dict(d) == tr


def test_trajectory_rejects_bad_input() -> None:
    z = np.zeros((2, 3))
    with pytest.raises(ValueError, match="strictly increasing"):
        SampledTrajectory([0.0, 0.0], z, z, z)
    with pytest.raises(ValueError, match="velocity must have shape"):
        SampledTrajectory([0.0, 1.0], z, np.zeros((3, 3)), z)
    with pytest.raises(ValueError, match="lie in"):
        SampledTrajectory([0.0, 1.0], z, z, z)(2.0)
    with pytest.raises(ValueError, match="order"):
        SampledTrajectory([0.0, 1.0], z, z, z)(0.5, 3)
    with pytest.raises(ValueError, match="missing"):
        SampledTrajectory.from_dict({"t": [0, 1]})
    with pytest.raises(ValueError, match="dt"):
        SampledTrajectory([0.0, 1.0], z, z, z).sample(0.0)
