"""The heuristic smoothers ``bezier`` (paper 000 §2.3) and ``bspline`` (paper 001 §2.3).

Properties, not golden numbers: every curve certified free of safety violations on every
built-in scene (2D and 3D, static and moving obstacles), the turn radius held by ``bezier``
where the corridor has room, exact Gram matrices and gradients against independent
references (quadrature of the curve's own derivatives, central finite differences),
determinism.  Planner runs end on an iteration limit (:func:`pathcheck.plan_fixed`).
"""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pathcheck import plan_fixed

import trajopt
from trajopt.core.curve import BSplineCurve, PiecewiseBezier
from trajopt.core.errors import InvalidParameterError
from trajopt.core.status import Status
from trajopt.core.verdict import SAFETY
from trajopt.scenes import load_builtin, scene_names
from trajopt.smoothing.bezier import (
    BezierOptions,
    blend_control_points,
    blend_max_curvature,
)
from trajopt.smoothing.bspline import (
    BSplineEnergy,
    BSplineOptions,
    chord_knots,
    gram_second_derivative,
)
from trajopt.world.collision import CollisionChecker
from trajopt.world.scene import Scene, scene_from_dict

METHODS = ("bezier", "bspline")
#: Small caps keep the whole file well under a minute of CPU.
FAST = {"bezier": {}, "bspline": {"max_iterations": 60, "max_rounds": 4}}


@functools.cache
def pruned(name: str, seed: int = 0) -> tuple[Scene, np.ndarray]:
    import sampling

    scene = load_builtin(name)
    res = plan_fixed(scene, "sat-rrt", seed=seed)
    assert res.path is not None, f"{name}: no path on seed {seed}"
    problem = sampling.Problem.from_scene(scene)
    w = sampling.prune(res.path.waypoints, problem.checker, speed=problem.speed)
    return scene, np.asarray(w)


@functools.cache
def smoothed(name: str, method: str) -> trajopt.smoothing.SmoothResult:
    scene, w = pruned(name)
    return trajopt.smooth(w, scene, method, **FAST[method])


def curvature_at(curve, s: np.ndarray) -> np.ndarray:
    d1, d2 = curve(s, 1), curve(s, 2)
    if d1.shape[1] == 2:
        cross = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    else:
        cross = np.linalg.norm(np.cross(d1, d2), axis=1)
    return cross / np.linalg.norm(d1, axis=1) ** 3


# ---------------------------------------------------------------------------------------------
# every built-in scene
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", scene_names())
def test_curve_is_safe_on_every_scene(name: str, method: str) -> None:
    scene, _ = pruned(name)
    res = smoothed(name, method)
    assert res.curve is not None
    np.testing.assert_allclose(
        res.curve(0.0), scene.start, atol=1e-9 * (1 + np.abs(scene.start).max())
    )
    np.testing.assert_allclose(
        res.curve(1.0), scene.goal, atol=1e-9 * (1 + np.abs(scene.goal).max())
    )
    cert = res.certificate
    unsafe = [v.message for v in cert.violation_details if v.limit in SAFETY]
    assert not unsafe, unsafe
    # flyability violations are allowed, but reported, and then the status is approximate
    assert res.status in (Status.OK, Status.APPROXIMATE)
    assert res.ok == cert.ok
    assert set(res.violated) == {v.limit for v in cert.violation_details}
    # the backend's own certificate is the wrapper's (computed on exactly this curve)
    again = trajopt.certify(res.curve, scene)
    assert again.ok == cert.ok and again.min_clearance == pytest.approx(cert.min_clearance)


@pytest.mark.parametrize("name", scene_names())
def test_bezier_blends_reach_the_turn_radius_where_they_fit(name: str) -> None:
    scene, _ = pruned(name)
    res = smoothed(name, "bezier")
    corners = res.info["corners"]
    full = all(
        c["angle_deg"] == 0.0
        or (c["required"] is not None and c["size"] >= c["required"] * (1 - 1e-12))
        for c in corners
    )
    if full:
        assert res.certificate.max_curvature <= 1.0 / scene.vehicle.min_turn_radius
        assert "max_curvature" not in res.violated
    else:
        assert res.message  # says which corners are tighter


# ---------------------------------------------------------------------------------------------
# bezier: synthetic corners
# ---------------------------------------------------------------------------------------------
def _scene_2d(obstacles: list, r_min: float = 5.0) -> Scene:
    return scene_from_dict(
        {
            "version": 1,
            "name": "heuristics-L",
            "bounds": {"min": [0, 0], "max": [100, 100]},
            "start": [10, 10],
            "goal": [90, 90],
            "margin": 0.5,
            "vehicle": {"radius": 0.5, "min_turn_radius": r_min},
            "obstacles": obstacles,
        }
    )


def _scene_3d() -> Scene:
    return scene_from_dict(
        {
            "version": 1,
            "name": "heuristics-L-3d",
            "bounds": {"min": [0, 0, 0], "max": [100, 100, 50]},
            "altitude": [1, 49],
            "start": [10, 10, 10],
            "goal": [90, 90, 30],
            "margin": 0.5,
            "vehicle": {"radius": 0.5, "min_turn_radius": 6.0, "max_pitch_deg": 30},
            "obstacles": [{"sphere": {"center": [70, 30, 10], "radius": 8}}],
        }
    )


L_PATH_2D = np.array([[10.0, 10.0], [90.0, 10.0], [90.0, 90.0]])
L_PATH_3D = np.array([[10.0, 10.0, 10.0], [90.0, 10.0, 20.0], [90.0, 90.0, 30.0]])


@pytest.mark.parametrize("dim", [2, 3])
def test_bezier_l_shape_with_room_keeps_the_turn_radius(dim: int) -> None:
    scene = _scene_2d([{"circle": {"center": [50, 50], "radius": 10}}]) if dim == 2 else _scene_3d()
    path = L_PATH_2D if dim == 2 else L_PATH_3D
    res = trajopt.smooth(path, scene, "bezier")
    assert res.status is Status.OK, res.message
    k_max = 1.0 / scene.vehicle.min_turn_radius
    assert res.certificate.max_curvature <= k_max
    # tight: the blend is sized for the radius, not far beyond it
    assert res.certificate.max_curvature >= 0.99 * k_max
    # an independent look at the curvature, densely
    s = np.linspace(0.0, 1.0, 20001)
    assert curvature_at(res.curve, s).max() <= k_max * (1 + 1e-6)


def test_bezier_is_c1_and_degree_3() -> None:
    res = trajopt.smooth(L_PATH_2D, _scene_2d([]), "bezier")
    curve = res.curve
    assert isinstance(curve, PiecewiseBezier) and curve.degree == 3
    for s0, s1, ctrl in curve.bezier_pieces()[:-1]:
        left = 3.0 * (ctrl[3] - ctrl[2]) / (s1 - s0)
        nxt = next(p for p in curve.bezier_pieces() if p[0] == s1)
        right = 3.0 * (nxt[2][1] - nxt[2][0]) / (nxt[1] - nxt[0])
        np.testing.assert_allclose(left, right, rtol=1e-9, atol=1e-9 * np.abs(left).max())


def test_bezier_shrinks_a_blend_that_would_cut_into_an_obstacle() -> None:
    # a disc just inside the corner: the full blend (r_min = 20) would cut through it
    scene = _scene_2d([{"circle": {"center": [84, 16], "radius": 3}}], r_min=20.0)
    res = trajopt.smooth(L_PATH_2D, scene, "bezier")
    corner = res.info["corners"][0]
    assert corner["size"] < corner["required"]
    assert corner["shrinks"] >= 1
    unsafe = [v for v in res.certificate.violation_details if v.limit in SAFETY]
    assert not unsafe
    # the tighter corner is reported: curvature above the limit, status approximate
    assert "max_curvature" in res.violated and res.status is Status.APPROXIMATE
    assert res.message


def test_bezier_keeps_the_corner_sharp_when_no_size_is_clear() -> None:
    # no shrink steps allowed: the one colliding size is refused and the corner stays sharp
    scene = _scene_2d([{"circle": {"center": [84, 16], "radius": 3}}], r_min=20.0)
    res = trajopt.smooth(L_PATH_2D, scene, "bezier", max_shrinks=0)
    assert res.info["corners"][0]["size"] == 0.0
    unsafe = [v for v in res.certificate.violation_details if v.limit in SAFETY]
    assert not unsafe
    assert res.certificate.max_curvature == math.inf and "max_curvature" in res.violated


def test_bezier_backtracks_when_a_blend_makes_it_meet_a_mover() -> None:
    # a disc crosses the outgoing leg just before the polyline's vehicle gets there: a full
    # blend shortens the path, the vehicle arrives earlier and would meet it
    scene = scene_from_dict(
        {
            "version": 1,
            "name": "heuristics-mover",
            "bounds": {"min": [0, 0], "max": [100, 100]},
            "start": [10, 10],
            "goal": [90, 90],
            "margin": 0.5,
            "vehicle": {"radius": 0.5, "min_turn_radius": 20.0, "cruise_speed": 10.0},
            "obstacles": [{"circle": {"center": [145, 50], "radius": 2, "velocity": [-5, 0]}}],
        }
    )
    assert not [v for v in trajopt.certify(L_PATH_2D, scene).violation_details if v.limit in SAFETY]
    res = trajopt.smooth(L_PATH_2D, scene, "bezier")
    assert res.info["backtracks"] >= 1
    corner = res.info["corners"][0]
    assert 0.0 < corner["size"] < corner["required"]
    assert not [v for v in res.certificate.violation_details if v.limit in SAFETY]
    assert "max_curvature" in res.violated


@pytest.mark.parametrize("theta_deg", [10.0, 45.0, 90.0, 135.0])
@pytest.mark.parametrize("shape", [0.2, 0.5, 0.8])
def test_blend_max_curvature_matches_dense_evaluation(theta_deg: float, shape: float) -> None:
    th = math.radians(theta_deg)
    ctrl = blend_control_points(
        np.zeros(2), np.array([1.0, 0.0]), np.array([math.cos(th), math.sin(th)]), 1.0, shape
    )
    curve = PiecewiseBezier(ctrl[None])
    dense = curvature_at(curve, np.linspace(0.0, 1.0, 200001)).max()
    g = blend_max_curvature(th, shape)
    assert g == pytest.approx(dense, rel=1e-7)
    # the closed forms at the ends and at the middle are lower bounds of the maximum
    k0 = 2 * shape * math.sin(th) / (3 * (1 - shape) ** 2)
    km = 8 * (1 - shape) * math.sin(th / 2) / (3 * (1 + shape) ** 2 * math.cos(th / 2) ** 2)
    assert curvature_at(curve, np.array([0.0]))[0] == pytest.approx(k0, rel=1e-9)
    assert curvature_at(curve, np.array([0.5]))[0] == pytest.approx(km, rel=1e-9)
    assert g >= max(k0, km) * (1 - 1e-12)


# ---------------------------------------------------------------------------------------------
# bspline: exact matrices, gradient, fallback
# ---------------------------------------------------------------------------------------------
def test_gram_matrix_is_the_exact_integral() -> None:
    rng = np.random.default_rng(3)
    ctrl = np.cumsum(rng.uniform(0.5, 2.0, size=(9, 2)), axis=0)
    knots = chord_knots(ctrl)
    G = gram_second_derivative(knots)
    P = rng.normal(size=(9, 2))
    curve = BSplineCurve(P, degree=3, knots=knots)
    # independent: composite Gauss-Legendre of the curve's own second derivative per span
    edges = np.unique(knots)
    x, wq = np.polynomial.legendre.leggauss(6)
    total = 0.0
    for a, b in itertools.pairwise(edges):
        s = 0.5 * (a + b) + 0.5 * (b - a) * x
        total += 0.5 * (b - a) * float(wq @ np.sum(curve(s, 2) ** 2, axis=1))
    assert float(np.sum(P * (G @ P))) == pytest.approx(total, rel=1e-10)
    np.testing.assert_allclose(G, G.T, atol=1e-12 * np.abs(G).max())


@pytest.mark.parametrize("dim", [2, 3])
def test_energy_gradient_matches_finite_differences(dim: int) -> None:
    if dim == 2:
        scene = _scene_2d([{"circle": {"center": [50, 14], "radius": 5}}])
        w = L_PATH_2D
    else:
        scene = _scene_3d()
        w = L_PATH_3D
    rng = np.random.default_rng(7)
    ctrl = np.concatenate(
        [np.linspace(w[0], w[1], 7)[:-1], np.linspace(w[1], w[2], 7)]
    ) + rng.normal(scale=0.3, size=(13, dim))
    ctrl[0], ctrl[-1] = w[0], w[-1]
    knots = chord_knots(ctrl)
    checker = CollisionChecker.from_scene(scene)
    energy = BSplineEnergy(knots, np.linspace(0, 1, 400), checker, 0.01, 1.0, checker.radius + 15.0)
    _, g, dist = energy.value_and_grad(ctrl)
    assert np.any(dist < checker.radius + 15.0), "the obstacle term must be active"
    eps = np.finfo(float).eps
    h = eps ** (1 / 3) * max(1.0, float(np.abs(ctrl).max()))
    fd = np.zeros_like(ctrl)
    for idx in np.ndindex(ctrl.shape):
        p, m = ctrl.copy(), ctrl.copy()
        p[idx] += h
        m[idx] -= h
        fd[idx] = (energy.value_and_grad(p)[0] - energy.value_and_grad(m)[0]) / (2 * h)
    # central differences: error O(h^2) + O(eps/h), i.e. of order eps^(2/3) relative
    scale = float(np.abs(g).max())
    np.testing.assert_allclose(g, fd, rtol=0, atol=1e-5 * scale + 1e3 * h**2 * scale)


def test_lazy_distances_give_the_same_energy_and_gradient() -> None:
    # the descent skips samples that are provably beyond the target (Lipschitz bound): the
    # energy and gradient must be those of the full evaluation, also with a moving obstacle
    scene = scene_from_dict(
        {
            "version": 1,
            "name": "heuristics-lazy",
            "bounds": {"min": [0, 0], "max": [100, 100]},
            "start": [10, 10],
            "goal": [90, 90],
            "vehicle": {"radius": 0.5, "cruise_speed": 10.0},
            "obstacles": [
                {"circle": {"center": [50, 14], "radius": 5}},
                {"circle": {"center": [95, 40], "radius": 3, "velocity": [-1, 0]}},
            ],
        }
    )
    rng = np.random.default_rng(11)
    w = L_PATH_2D
    ctrl = np.concatenate([np.linspace(w[0], w[1], 7)[:-1], np.linspace(w[1], w[2], 7)])
    knots = chord_knots(ctrl)
    checker = CollisionChecker.from_scene(scene)
    lazy = BSplineEnergy(
        knots, np.linspace(0, 1, 500), checker, 0.01, 1.0, checker.radius + 4.0, 0.1, 1.0
    )
    full = BSplineEnergy(
        knots, np.linspace(0, 1, 500), checker, 0.01, 1.0, checker.radius + 4.0, 0.1, 1.0
    )
    P = ctrl.copy()
    for _ in range(25):
        P[1:-1] += rng.normal(scale=0.4, size=P[1:-1].shape)
        e1, g1, _ = lazy.value_and_grad(P, lazy=True)
        e2, g2, _ = full.value_and_grad(P)
        assert e1 == pytest.approx(e2, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(g1, g2, rtol=1e-12, atol=1e-12 * np.abs(g2).max())
    assert lazy.evaluations < full.evaluations


def test_bspline_falls_back_to_the_path_when_it_cannot_repair() -> None:
    # a huge smoothing weight pulls the curve through the disc, and one round is all it gets
    scene = _scene_2d([{"circle": {"center": [80, 20], "radius": 5}}])
    res = trajopt.smooth(L_PATH_2D, scene, "bspline", smooth_ratio=1e3, max_rounds=1)
    assert res.backend_status == "fallback_polyline"
    assert isinstance(res.curve, BSplineCurve)
    unsafe = [v for v in res.certificate.violation_details if v.limit in SAFETY]
    assert not unsafe
    assert res.status is Status.APPROXIMATE and "max_curvature" in res.violated


def test_bspline_inserts_control_points_where_samples_violate() -> None:
    # a disc inside the corner: the first spline cuts into it, the refined polygon does not
    scene = _scene_2d([{"circle": {"center": [84, 16], "radius": 3}}])
    res = trajopt.smooth(L_PATH_2D, scene, "bspline")
    rounds = res.info["rounds"]
    assert res.backend_status == "clear" and res.status is Status.OK
    assert len(rounds) >= 2 and rounds[0]["violating"] > 0 and rounds[-1]["violating"] == 0
    counts = [r["control_points"] for r in rounds]
    assert all(b > a for a, b in itertools.pairwise(counts))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    "path",
    [
        [[10.0, 10.0], [90.0, 90.0]],  # one segment
        [[10.0, 10.0], [50.0, 50.0], [90.0, 90.0]],  # a collinear waypoint
        [[10.0, 10.0], [80.0, 10.0], [20.0, 10.0], [90.0, 90.0]],  # a full reversal
    ],
)
def test_degenerate_paths(method: str, path: list) -> None:
    w = np.asarray(path)
    res = trajopt.smooth(w, _scene_2d([]), method)
    assert not [v for v in res.certificate.violation_details if v.limit in SAFETY]
    np.testing.assert_allclose(res.curve(0.0), w[0], atol=1e-9)
    np.testing.assert_allclose(res.curve(1.0), w[-1], atol=1e-9)
    if len(w) == 2 or len(w) == 3:
        assert res.status is Status.OK and res.certificate.max_curvature == pytest.approx(
            0.0, abs=1e-9
        )


def test_bspline_paper_literal_start_from_the_path_points() -> None:
    # spacing=inf: the control points are the path's points only (paper 001), insertion refines
    scene, w = pruned("paper001-2d-simple")
    res = trajopt.smooth(w, scene, "bspline", spacing=math.inf, max_iterations=60)
    rounds = res.info["rounds"]
    assert rounds[0]["control_points"] == max(len(w), 4)
    assert not [v for v in res.certificate.violation_details if v.limit in SAFETY]


# ---------------------------------------------------------------------------------------------
# invariants on random polylines (no obstacles: every limit but the turns is the box)
# ---------------------------------------------------------------------------------------------
def _open_scene(dim: int, start: list, goal: list) -> Scene:
    return scene_from_dict(
        {
            "version": 1,
            "name": "heuristics-open",
            "bounds": {"min": [0.0] * dim, "max": [100.0] * dim},
            "start": start,
            "goal": goal,
            "vehicle": {"radius": 0.5, "min_turn_radius": 4.0},
            "obstacles": [],
        }
    )


def _polylines(dim: int) -> st.SearchStrategy:
    point = st.lists(st.floats(5.0, 95.0), min_size=dim, max_size=dim)
    return st.lists(point, min_size=2, max_size=6).filter(
        lambda w: np.all(np.linalg.norm(np.diff(np.asarray(w), axis=0), axis=1) > 1.0)
    )


@pytest.mark.parametrize("dim", [2, 3])
@settings(max_examples=15, deadline=None, derandomize=True)
@given(data=st.data())
def test_bezier_invariants_on_random_polylines(dim: int, data: st.DataObject) -> None:
    w = np.asarray(data.draw(_polylines(dim)))
    scene = _open_scene(dim, w[0].tolist(), w[-1].tolist())
    res = trajopt.smooth(w, scene, "bezier")
    cert = res.certificate
    assert not [v for v in cert.violation_details if v.limit in SAFETY]
    # a blend is a convex arc inside the triangle of its corner: never longer than the legs
    assert res.curve.length() <= float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum()) * (
        1 + 1e-9
    )
    corners = res.info["corners"]
    full = all(
        c["angle_deg"] < 1e-6
        or (c["required"] is not None and c["size"] >= c["required"] * (1 - 1e-12))
        for c in corners
    )
    if full:
        assert cert.max_curvature <= 1.0 / scene.vehicle.min_turn_radius
    # a corner that fell short says so
    assert full or res.message
    # C1 at every joint except the corners kept sharp
    sharp = [w[c["vertex"]] for c in corners if c["size"] == 0.0 and c["angle_deg"] > 1e-6]
    pieces = res.curve.bezier_pieces()
    for (a0, a1, left), (b0, b1, right) in itertools.pairwise(pieces):
        if any(np.allclose(left[-1], v, atol=1e-9) for v in sharp):
            continue
        d_left = 3.0 * (left[3] - left[2]) / (a1 - a0)
        d_right = 3.0 * (right[1] - right[0]) / (b1 - b0)
        np.testing.assert_allclose(d_left, d_right, rtol=1e-8, atol=1e-8 * np.abs(d_left).max())


@pytest.mark.parametrize("dim", [2, 3])
@settings(max_examples=8, deadline=None, derandomize=True)
@given(data=st.data())
def test_bspline_invariants_on_random_polylines(dim: int, data: st.DataObject) -> None:
    w = np.asarray(data.draw(_polylines(dim)))
    scene = _open_scene(dim, w[0].tolist(), w[-1].tolist())
    res = trajopt.smooth(w, scene, "bspline", max_iterations=30, max_rounds=2)
    assert not [v for v in res.certificate.violation_details if v.limit in SAFETY]
    np.testing.assert_allclose(res.curve(0.0), w[0], atol=1e-9)
    np.testing.assert_allclose(res.curve(1.0), w[-1], atol=1e-9)


# ---------------------------------------------------------------------------------------------
# options, determinism
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("method", "field", "value"),
    [
        ("bezier", "shrink", 1.5),
        ("bezier", "shape", 0.0),
        ("bezier", "max_rounds", 0),
        ("bezier", "segment_fraction", 0.7),
        ("bspline", "w_obs", 0.0),
        ("bspline", "max_iterations", -1),
        ("bspline", "spacing", -2.0),
        ("bspline", "tol", float("nan")),
    ],
)
def test_bad_options_name_the_field(method: str, field: str, value: object) -> None:
    cls = BezierOptions if method == "bezier" else BSplineOptions
    with pytest.raises(InvalidParameterError, match=rf"^{method}\.{field}: must be"):
        cls(**{field: value})


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", ["paper001-2d-simple", "paper001-3d-corridor"])
def test_deterministic(name: str, method: str) -> None:
    scene, w = pruned(name)
    a = trajopt.smooth(w, scene, method, **FAST[method])
    b = trajopt.smooth(w, scene, method, **FAST[method])
    np.testing.assert_array_equal(a.curve.control_points, b.curve.control_points)
    np.testing.assert_array_equal(a.curve.knots, b.curve.knots)
    assert a.status == b.status and a.iterations == b.iterations
