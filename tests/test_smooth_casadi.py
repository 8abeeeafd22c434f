"""The ``casadi`` smoother: certificates on the built-in scenes, derivatives, the build cache,
impossible limits, determinism.  Runs end on iteration limits, never on wall time."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import trajopt
from trajopt.core.errors import InvalidParameterError
from trajopt.core.status import Status
from trajopt.scenes import load_builtin
from trajopt.smoothing import SmoothProblem
from trajopt.smoothing import _casadi_build as build
from trajopt.smoothing.casadi_nlp import CasadiOptions, smooth_casadi
from trajopt.smoothing.obstacle_bounds import lower_bound, shape_of, slot_row
from trajopt.world.obstacles import Box, Circle, Cylinder, Polygon, Polyhedron, Rectangle, Sphere
from trajopt.world.reference import signed_distance
from trajopt.world.scene import scene_from_dict

#: Scenes and seeds of the certificate test (one planner run each, ended by max_iterations).
CASES = [
    ("demo", 0),
    ("demo", 1),
    ("paper000-env1", 0),
    ("paper000-env2", 0),
    ("paper000-env3", 0),
    ("paper001-2d-simple", 0),
    ("paper001-2d-complex", 0),
    ("paper001-3d-simple", 0),
    ("paper001-3d-corridor", 0),
]


@functools.cache
def pruned(name: str, seed: int) -> np.ndarray:
    """The pruned sat-rrt path of a built-in scene (planner ended by its iteration limit)."""
    from pathcheck import plan_fixed

    import sampling

    scene = load_builtin(name)
    plan = plan_fixed(scene, "sat-rrt", seed=seed)
    assert plan.path is not None
    problem = sampling.Problem.from_scene(scene)
    return np.asarray(sampling.prune(plan.path.waypoints, problem.checker, speed=problem.speed))


@pytest.mark.parametrize(("name", "seed"), CASES)
def test_certified_on_builtin_scenes(name: str, seed: int) -> None:
    scene = load_builtin(name)
    w = pruned(name, seed)
    res = trajopt.smooth(w, scene, method="casadi")
    assert res.status is Status.OK, (res.backend_status, res.message, res.violated)
    assert res.certificate is not None and res.certificate.ok
    # the certificate is of exactly the returned curve
    again = trajopt.certify(res.curve, scene)
    assert again.ok
    assert res.certificate.max_curvature <= 1.0 / scene.vehicle.min_turn_radius * (1 + 1e-9)
    np.testing.assert_allclose(res.curve(0.0), scene.start, atol=1e-9)
    np.testing.assert_allclose(res.curve(1.0), scene.goal, atol=1e-9)


def test_deterministic() -> None:
    scene = load_builtin("demo")
    w = pruned("demo", 0)
    a = trajopt.smooth(w, scene, method="casadi")
    b = trajopt.smooth(w, scene, method="casadi")
    assert a.status == b.status
    np.testing.assert_array_equal(a.curve.control_points, b.curve.control_points)
    assert a.iterations == b.iterations


def test_build_is_cached_for_the_same_size() -> None:
    scene = load_builtin("demo")
    w = pruned("demo", 0)
    opts = CasadiOptions(n_control=14, refine_rounds=0, max_iter=30)
    problem = SmoothProblem.from_path(w, scene)
    smooth_casadi(problem, opts)
    before = dict(build.BUILD_COUNT)
    out = smooth_casadi(problem, opts)
    # another path of the same size (the knots and the data differ, the structure does not)
    other = SmoothProblem.from_path(pruned("demo", 1), scene)
    out2 = smooth_casadi(
        other,
        CasadiOptions(
            n_control=14, refine_rounds=0, max_iter=30, knot_spacing=tuple(np.linspace(1, 2, 11))
        ),
    )
    assert build.BUILD_COUNT == before
    assert out.timings["build"] == 0.0 and out2.timings["build"] == 0.0
    assert out.info["build_cached"] and out2.info["build_cached"]
    assert all(v == 1 for v in build.BUILD_COUNT.values())


def _u_turn_scene(min_turn_radius: float) -> object:
    """2D: a wall from the floor to y = 16 between start and goal in a 20 m box."""
    return scene_from_dict(
        {
            "version": 1,
            "name": "u-turn",
            "bounds": {"min": [0, 0], "max": [20, 20]},
            "start": [3, 2],
            "goal": [17, 2],
            "margin": 0.2,
            "vehicle": {"radius": 0.3, "min_turn_radius": min_turn_radius, "max_turn_deg": 90},
            "obstacles": [{"rectangle": {"center": [10, 8], "size": [2, 16]}}],
        }
    )


def test_impossible_turn_radius_is_not_ok_and_names_the_limit() -> None:
    scene = _u_turn_scene(min_turn_radius=40.0)  # a 40 m turn radius in a 20 m box
    w = np.array([[3, 2], [3, 18], [17, 18], [17, 2]], dtype=float)
    res = trajopt.smooth(w, scene, method="casadi", refine_rounds=1, max_iter=150)
    assert res.status is not Status.OK
    named = "max_curvature" in res.message or "max_curvature" in res.violated
    assert named, (res.status, res.message, res.violated)
    # and the same path with a turn radius that fits is certified
    ok = trajopt.smooth(w, _u_turn_scene(min_turn_radius=1.0), method="casadi")
    assert ok.status is Status.OK, (ok.message, ok.violated)


def test_options_are_validated() -> None:
    with pytest.raises(InvalidParameterError, match=r"casadi\.n_control: must be an integer >= 5"):
        CasadiOptions(n_control=3)
    with pytest.raises(InvalidParameterError, match=r"casadi\.tol"):
        CasadiOptions(tol=-1.0)
    with pytest.raises(InvalidParameterError, match=r"casadi\.knot_spacing"):
        CasadiOptions(knot_spacing=(1.0, -1.0))
    with pytest.raises(InvalidParameterError, match=r"casadi\.smooth_loss"):
        CasadiOptions(smooth_loss=1.5)
    with pytest.raises(InvalidParameterError, match=r"casadi\.ipopt_options"):
        CasadiOptions(ipopt_options={"mu_init": [1]})
    with pytest.raises(InvalidParameterError, match=r"casadi\.cold_retry: must be True or False"):
        CasadiOptions(cold_retry=1)
    with pytest.raises(InvalidParameterError, match=r"casadi\.nope: unknown option"):
        trajopt.smooth(
            np.array([[1.0, 1, 1], [9, 9, 9]]), load_builtin("demo"), method="casadi", nope=1
        )


# ---------------------------------------------------------------------------------------------
# the distance bounds: sound (below the exact signed distance) and the symbolic one matches
# ---------------------------------------------------------------------------------------------
OBSTACLES_3D = [
    Sphere([0.0, 0.0, 0.0], 1.5),
    Cylinder([0.5, -0.5], 1.0, [-1.0, 2.0]),
    Box([0.0, 0.0, 0.0], [2.0, 1.0, 3.0], rpy_deg=[10.0, 20.0, 30.0]),
    Polyhedron([[0, 0, 0], [2, 0, 0], [0, 2, 0], [0, 0, 2], [1.5, 1.5, 1.5]]),
]
OBSTACLES_2D = [
    Circle([0.0, 0.0], 1.0),
    Rectangle([0.0, 0.0], [2.0, 1.0], angle_deg=35.0),
    Polygon([[0, 0], [2, 0], [2.5, 1.5], [0.5, 2]]),
]


@settings(max_examples=60, deadline=None)
@given(
    which=st.integers(0, len(OBSTACLES_3D) + len(OBSTACLES_2D) - 1),
    pts=st.lists(st.tuples(*[st.floats(-4, 4)] * 3), min_size=1, max_size=8),
)
def test_lower_bound_is_below_the_signed_distance(which: int, pts: list) -> None:
    obs = OBSTACLES_3D + OBSTACLES_2D
    ob = obs[which]
    x = np.array(pts)[:, : ob.dim]
    ell = lower_bound(shape_of(ob), x)
    phi = signed_distance(ob, x)
    assert np.all(ell <= phi + 1e-9)


def _slot_function(dim: int, planes: int, beta: float):
    """The clearance expression of the build for one point and one slot, as a casadi Function."""
    import casadi as ca

    key = build.ModelKey(
        dim=dim, n=5, m=1, extra=0, k=1, planes=planes, max_iter=1, tol=1e-6, constr_tol=1e-8
    )
    model, _ = build.get_model(key)
    x = ca.SX.sym("x", model.key.n * dim)
    p = ca.SX.sym("p", model.n_params)
    g = model.g_fun(x, p)
    return model, ca.Function("g", [x, p], [g, ca.jacobian(g, x)])


@pytest.mark.parametrize("dim", [2, 3])
def test_symbolic_clearance_matches_bound_and_its_jacobian_finite_differences(dim: int) -> None:
    """The built clearance row equals ell_beta (within its loss below ell) and its Jacobian
    agrees with central differences (error of order h^(2/3) for h = 1e-6 relative)."""
    rng = np.random.default_rng(3)
    obs = OBSTACLES_3D if dim == 3 else OBSTACLES_2D
    beta = 200.0
    planes = 8
    model, fn = _slot_function(dim, planes, beta)
    sl = model.params
    for ob in obs:
        shape = shape_of(ob)
        p = np.zeros(model.n_params)
        p[sl["W0g"][0]] = np.tile([1.0, 0, 0, 0], model.key.n_grid)  # point = control point j
        p[sl["W1g"][0]] = np.tile([-3.0, 3.0, 0, 0], model.key.n_grid)
        p[sl["SLg"][0]] = np.tile(
            slot_row(shape, 0.0, np.zeros(dim), 1.0, beta, planes), model.key.n_grid
        )
        scal = np.zeros(len(build.SCALARS))
        scal[build.SCALARS.index("beta")] = beta
        p[sl["scalars"][0]] = scal
        for _ in range(5):
            ctrl = rng.uniform(-4, 4, size=(model.key.n, dim))
            x = ctrl.ravel()
            g, jac = (np.asarray(v) for v in fn(x, p))
            clr = g[model.blocks["clearance"]].ravel()
            ell = lower_bound(shape, ctrl[[0, 1]])  # grid points: span 0 (u=0), then s = 1 (span 1)
            off = math.log(shape.n_terms) / beta
            assert clr[0] <= ell[0] + 1e-9
            assert clr[0] >= ell[0] - off - 1e-8  # (the 1e-9 smoothing of the norm)
            h = 1e-6
            num = np.zeros(x.size)
            for i in range(x.size):
                e = np.zeros(x.size)
                e[i] = h
                gp = np.asarray(fn(x + e, p)[0]).ravel()[0]
                gm = np.asarray(fn(x - e, p)[0]).ravel()[0]
                num[i] = (gp - gm) / (2 * h)
            np.testing.assert_allclose(jac[0], num, atol=10 * h ** (2 / 3) * max(1.0, beta * h))


@pytest.mark.parametrize("name", ["demo", "paper001-2d-simple"])
def test_constraint_jacobian_matches_finite_differences(name: str) -> None:
    """Every constraint row (clearance, pitch, curvature, turn) on a real problem: the casadi
    Jacobian against central differences, within O(h^(1/3)) relative (h = 1e-6)."""
    import casadi as ca

    from trajopt.smoothing.casadi_nlp import _param_vector, _prepare

    scene = load_builtin(name)
    problem = SmoothProblem.from_path(pruned(name, 0), scene)
    st, ctrl, x, _, _, _ = _prepare(problem, CasadiOptions(n_control=12))
    p, lbg, _ = _param_vector(st, ctrl)
    xs = ca.SX.sym("x", x.size)
    g = st.model.g_fun(xs, p)
    fn = ca.Function("gj", [xs], [g, ca.jacobian(g, xs)])
    rng = np.random.default_rng(0)
    x = x + rng.normal(scale=1e-3, size=x.size)  # off the polyline's exact corners
    g0, jac = (np.asarray(v) for v in fn(x))
    live = np.isfinite(lbg)
    assert live.sum() > 10
    h = 1e-6
    num = np.zeros((g0.shape[0], x.size))
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        num[:, i] = (np.asarray(fn(x + e)[0]).ravel() - np.asarray(fn(x - e)[0]).ravel()) / (2 * h)
    rows = np.flatnonzero(live)
    scale = np.maximum(1.0, np.abs(jac[rows]).max(axis=1, keepdims=True))
    err = np.abs(jac[rows] - num[rows]) / scale
    assert err.max() < h ** (1 / 3), err.max()


@pytest.mark.parametrize("name", ["demo", "paper001-3d-simple"])
def test_chained_jacobian_and_hessian_match_automatic_differentiation(name: str) -> None:
    """The build's own constraint Jacobian and Lagrangian Hessian (taken per constraint point
    w.r.t. the curve's value and derivatives there, then chained through the basis rows) agree
    with casadi's automatic differentiation of the whole constraint vector and objective, and
    the Jacobian with central differences (O(h^(1/3)) relative, h = 1e-6)."""
    import casadi as ca

    from trajopt.smoothing.casadi_nlp import _param_vector, _prepare

    scene = load_builtin(name)
    problem = SmoothProblem.from_path(pruned(name, 0), scene)
    st_, ctrl, x, _, _, _ = _prepare(problem, CasadiOptions(n_control=12))
    p, lbg, _ = _param_vector(st_, ctrl)
    model = st_.model
    rng = np.random.default_rng(5)
    x = x + rng.normal(scale=1e-3, size=x.size)
    lam_g = rng.normal(size=model.n_g)
    lam_f = 0.7
    xs = ca.SX.sym("x", x.size)
    g = model.g_fun(xs, p)
    f = model.f_fun(xs, p)
    lag = lam_f * f + ca.dot(lam_g, g)
    ref = ca.Function("ref", [xs], [ca.jacobian(g, xs), ca.hessian(lag, xs)[0]])
    jac_ref, hess_ref = (np.asarray(v.full()) for v in ref(x))
    _, jac = (np.asarray(v.full()) for v in model.jac_fun(x, p))
    hess = np.asarray(model.hess_fun(x, p, lam_f, lam_g).full())
    np.testing.assert_allclose(jac, jac_ref, rtol=1e-9, atol=1e-9 * np.abs(jac_ref).max())
    np.testing.assert_allclose(
        hess, np.triu(hess_ref), rtol=1e-9, atol=1e-9 * np.abs(hess_ref).max()
    )
    h = 1e-6
    num = np.zeros_like(jac)
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        gp = np.asarray(model.g_fun(x + e, p)).ravel()
        gm = np.asarray(model.g_fun(x - e, p)).ravel()
        num[:, i] = (gp - gm) / (2 * h)
    rows = np.flatnonzero(np.isfinite(lbg))
    scale = np.maximum(1.0, np.abs(jac[rows]).max(axis=1, keepdims=True))
    assert (np.abs(jac[rows] - num[rows]) / scale).max() < h ** (1 / 3)
