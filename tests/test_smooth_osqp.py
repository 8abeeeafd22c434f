"""The ``osqp`` smoother: certified curves, sound corridors, the QP against cvxpy, statuses, solvers."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import trajopt
from trajopt.core.errors import BackendUnavailableError, InvalidParameterError
from trajopt.core.status import Status
from trajopt.smoothing.corridors import build_corridor, chebyshev_center, shapes_of
from trajopt.smoothing.osqp_sqp import OsqpOptions
from trajopt.world.obstacles import Box, Circle, Cylinder, Polygon, Polyhedron, Rectangle, Sphere
from trajopt.world.reference import signed_distance
from trajopt.world.scene import scene_from_dict

VEHICLE_2D = {"radius": 1.0, "max_turn_deg": 60, "min_turn_radius": 5, "cruise_speed": 5}


def _scene_2d(**vehicle: float) -> trajopt.Scene:
    return scene_from_dict(
        {
            "version": 1,
            "name": "osqp-test-2d",
            "bounds": {"min": [0, 0], "max": [100, 100]},
            "start": [5, 50],
            "goal": [95, 50],
            "margin": 0.5,
            "vehicle": {**VEHICLE_2D, **vehicle},
            "obstacles": [
                {"circle": {"center": [50, 50], "radius": 12}},
                {"rectangle": {"center": [75, 75], "size": [20, 6], "angle_deg": 30}},
            ],
        }
    )


#: A collision-free detour around the circle of :func:`_scene_2d`.
PATH_2D = np.array([[5.0, 50.0], [35.0, 66.0], [65.0, 66.0], [95.0, 50.0]])


def _scene_3d(**vehicle: float) -> trajopt.Scene:
    return scene_from_dict(
        {
            "version": 1,
            "name": "osqp-test-3d",
            "bounds": {"min": [0, 0, 0], "max": [100, 100, 40]},
            "altitude": [2, 38],
            "start": [8, 10, 10],
            "goal": [92, 88, 18],
            "margin": 1,
            "vehicle": {
                "radius": 1,
                "max_pitch_deg": 30,
                "max_turn_deg": 60,
                "min_turn_radius": 8,
                "cruise_speed": 6,
                **vehicle,
            },
            "obstacles": [{"sphere": {"center": [50, 50, 14], "radius": 12}}],
        }
    )


PATH_3D = np.array([[8.0, 10.0, 10.0], [60.0, 30.0, 14.0], [92.0, 88.0, 18.0]])


# --------------------------------------------------------------------------- options
def test_options_validate_with_the_field_name() -> None:
    with pytest.raises(
        InvalidParameterError, match=r"osqp\.max_iterations: must be an integer >= 1"
    ):
        OsqpOptions(max_iterations=0)
    with pytest.raises(InvalidParameterError, match=r"osqp\.continuity"):
        OsqpOptions(continuity=3)
    with pytest.raises(InvalidParameterError, match=r"osqp\.speed_floor"):
        OsqpOptions(speed_floor=1.5)
    with pytest.raises(InvalidParameterError, match=r"osqp\.trust_region"):
        OsqpOptions(trust_region=-1.0)
    with pytest.raises(InvalidParameterError, match=r"osqp\.knot_splits"):
        OsqpOptions(knot_splits=-1)
    with pytest.raises(InvalidParameterError, match=r"osqp\.reparametrise"):
        OsqpOptions(reparametrise=1)  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match=r"osqp\.linearised_fallback_first"):
        OsqpOptions(linearised_fallback_first="yes")  # type: ignore[arg-type]


@settings(max_examples=25, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(1, 5),
    st.sampled_from([2, 3]),
)
def test_split_pieces_is_the_same_curve_in_the_same_corridors(seed: int, n: int, d: int) -> None:
    """Knot insertion (:func:`_split_pieces`): same points for every s, halves in the parent's
    hull (so in its corridor), widths summing as before, the most-turning piece split."""
    from trajopt.core.curve import PiecewiseBezier
    from trajopt.smoothing import osqp_sqp as m

    rng = np.random.default_rng(seed)
    ctrl = rng.normal(size=(n, 4, d))
    ctrl[1:, 0] = ctrl[:-1, 3]
    h = rng.uniform(0.5, 2.0, n)
    h /= h.sum()
    lay = m._Layout([], np.arange(n), h.copy(), ctrl.copy(), np.zeros(d), 1.0, d)
    turns = m._piece_turns(ctrl)
    new = m._split_pieces(lay, ctrl)
    assert lay.n == new.shape[0] > n
    assert math.isclose(float(lay.h.sum()), 1.0)
    # every new piece comes from one parent and lies in the parent's bounding box (hull)
    for piece, par in zip(new, lay.owner, strict=True):  # owner: here the parent piece
        lo, hi = ctrl[par].min(axis=0), ctrl[par].max(axis=0)
        assert np.all(piece >= lo - 1e-12) and np.all(piece <= hi + 1e-12)
    assert np.bincount(lay.owner)[int(np.argmax(turns))] == 2
    s = np.linspace(0.0, 1.0, 101)
    b0 = np.concatenate([[0.0], np.cumsum(h)])
    b1 = np.concatenate([[0.0], np.cumsum(lay.h)])
    b0[-1] = b1[-1] = 1.0
    np.testing.assert_allclose(
        PiecewiseBezier(new, breaks=b1)(s), PiecewiseBezier(ctrl, breaks=b0)(s), atol=1e-9
    )


def test_arc_widths_follow_the_piece_lengths() -> None:
    from trajopt.smoothing import osqp_sqp as m

    seg = np.linspace(0.0, 1.0, 4)[:, None] * np.array([1.0, 0.0])
    ctrl = np.stack([seg, 3.0 * seg + np.array([1.0, 0.0])])  # lengths 1 and 3
    np.testing.assert_allclose(m._arc_widths(ctrl), [0.25, 0.75])


def test_unknown_solver_lists_the_installed_ones() -> None:
    import qpsolvers

    with pytest.raises(BackendUnavailableError, match="installed qpsolvers backends") as exc:
        trajopt.smooth(PATH_2D, _scene_2d(), "osqp", solver="no-such-solver")
    for name in qpsolvers.available_solvers:
        assert name in str(exc.value)


# --------------------------------------------------------------------------- curves
def test_2d_detour_certifies_with_every_limit() -> None:
    sc = _scene_2d()
    r = trajopt.smooth(PATH_2D, sc, "osqp")
    assert r.ok, r.message
    cert = r.certificate
    assert cert is not None and cert.ok
    assert cert.max_curvature <= 1.0 / 5.0 * (1 + 1e-9)
    # independently of the certificate: the clearance at dense samples
    pts = r.curve(np.linspace(0.0, 1.0, 4001))
    for ob in sc.obstacles:
        assert signed_distance(ob, pts).min() >= sc.inflation * (1 - 1e-6)
    poly = np.linalg.norm(np.diff(PATH_2D, axis=0), axis=1).sum()
    assert r.curve.length() <= poly * 1.03


def test_3d_path_keeps_pitch_and_curvature() -> None:
    sc = _scene_3d()
    r = trajopt.smooth(PATH_3D, sc, "osqp")
    assert r.ok, r.message
    assert r.certificate.max_pitch_deg <= 30 * (1 + 1e-9)
    # C1 at the joints, endpoints fixed
    np.testing.assert_allclose(r.curve(0.0), sc.start, atol=1e-9)
    np.testing.assert_allclose(r.curve(1.0), sc.goal, atol=1e-9)


@pytest.mark.parametrize(
    ("name", "seeds", "need"),
    [
        ("demo", (0, 1, 2), 3),
        ("paper000-env1", (0, 1), 2),
        ("paper000-env2", (0, 1), 2),
        ("paper000-env3", (0, 1), 2),
        ("paper001-2d-simple", (0, 1, 2), 3),
        ("paper001-2d-complex", (0, 1, 2, 3), 3),
        ("paper001-3d-simple", (0, 1, 2), 2),
        ("paper001-3d-corridor", (0, 1, 2), 2),
    ],
)
def test_builtin_scenes_certify_or_say_why(name: str, seeds: tuple[int, ...], need: int) -> None:
    """Pruned sat-rrt paths (iteration-limited): ok, or a failure status without an uncertified ok.

    The first seeds of each scene; the counts are those measured on 20 seeds (docs/smoothing.md)
    with a margin.  The paths are pruned with the pitch limit, as the pipeline prunes them;
    where the corridors cannot hold a curve that keeps a limit the result is ``infeasible``
    naming it.
    """
    from pathcheck import plan_fixed

    import sampling
    from trajopt.scenes import load_builtin

    sc = load_builtin(name)
    prob = sampling.Problem.from_scene(sc)
    ok = 0
    for seed in seeds:
        plan = plan_fixed(sc, "sat-rrt", seed=seed)
        assert plan.path is not None
        w = sampling.prune(
            np.asarray(plan.path.waypoints),
            prob.checker,
            speed=prob.speed,
            max_pitch_deg=sc.vehicle.max_pitch_deg,
        )
        r = trajopt.smooth(w, sc, "osqp")
        if r.ok:
            ok += 1
            assert r.certificate.ok
        else:
            assert r.status in (Status.INFEASIBLE, Status.TIMEOUT, Status.SOLVER_ERROR), r.status
            assert r.message
    assert ok >= need, f"{name}: {ok}/{len(seeds)} certified"


# --------------------------------------------------------------------------- statuses
def test_impossible_turn_radius_is_infeasible_and_named() -> None:
    sc = _scene_2d(min_turn_radius=400)
    r = trajopt.smooth(PATH_2D, sc, "osqp")
    assert r.status is Status.INFEASIBLE
    assert r.curve is None
    assert "min_turn_radius" in r.message
    assert r.info["infeasible_limit"] == "max_curvature"  # the verdict vocabulary


def test_impossible_pitch_is_infeasible_and_named() -> None:
    sc = _scene_3d(max_pitch_deg=1)
    path = np.array([[8.0, 10.0, 10.0], [20.0, 12.0, 30.0], [90.0, 30.0, 30.0], [92.0, 88.0, 18.0]])
    r = trajopt.smooth(path, sc, "osqp")
    assert r.status is Status.INFEASIBLE
    assert "max_pitch_deg" in r.message


# --------------------------------------------------------------------------- solvers
def _installed() -> list[str]:
    import qpsolvers

    return sorted(qpsolvers.available_solvers)


@pytest.mark.parametrize("solver", _installed())
def test_every_installed_qp_solver_by_name(solver: str) -> None:
    r = trajopt.smooth(PATH_2D, _scene_2d(), "osqp", solver=solver)
    assert r.ok, f"{solver}: {r.status} {r.message}"
    assert r.info["solver"] == solver


def test_default_osqp_smoothing_does_not_import_qpsolvers(monkeypatch: pytest.MonkeyPatch) -> None:
    """solver="osqp" calls osqp directly: qpsolvers (and every backend it imports) stays out.

    The demo's pruned sat-rrt path is smoothed once in this process with the qpsolvers path
    spied on (it must not be needed there: no fallback round), then in a fresh interpreter,
    whose ``sys.modules`` must hold ``osqp`` but neither ``qpsolvers`` nor ``clarabel``.
    """
    import json
    import subprocess
    import sys

    from pathcheck import plan_fixed

    import sampling
    from trajopt.scenes import load_builtin
    from trajopt.smoothing import osqp_sqp as m

    sc = load_builtin("demo")
    prob = sampling.Problem.from_scene(sc)
    plan = plan_fixed(sc, "sat-rrt", seed=0)
    assert plan.path is not None
    w = sampling.prune(
        np.asarray(plan.path.waypoints),
        prob.checker,
        speed=prob.speed,
        max_pitch_deg=sc.vehicle.max_pitch_deg,
    )
    calls: list[str] = []
    real = m._solve_qpsolvers
    real_clarabel = m._solve_clarabel

    def spy(qp, solver, x0, settings):  # type: ignore[no-untyped-def]
        calls.append(solver)
        return real(qp, solver, x0, settings)

    def spy_clarabel(qp, settings):  # type: ignore[no-untyped-def]
        calls.append("clarabel")
        return real_clarabel(qp, settings)

    monkeypatch.setattr(m, "_solve_qpsolvers", spy)
    monkeypatch.setattr(m, "_solve_clarabel", spy_clarabel)
    r = trajopt.smooth(w, sc, "osqp")
    assert r.ok, r.message
    assert calls == [], "the demo needed the fallback solver: pick another path for this test"
    code = (
        "import json, sys, numpy as np, trajopt\n"
        "from trajopt.scenes import load_builtin\n"
        "w = np.array(json.loads(sys.stdin.read()))\n"
        "r = trajopt.smooth(w, load_builtin('demo'), 'osqp')\n"
        "assert r.ok, r.message\n"
        "print(sorted(m for m in ('osqp', 'qpsolvers', 'clarabel') if m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        input=json.dumps(w.tolist()),
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == "['osqp']", out.stdout + out.stderr


# --------------------------------------------------------------------------- cvxpy reference
@pytest.mark.parametrize("round_", [0, 1])
def test_qp_matches_cvxpy(round_: int) -> None:
    """The same QP (round 0, and round 1 with pitch/curvature/trust region) solved by cvxpy."""
    import cvxpy as cp

    from trajopt.smoothing import osqp_sqp as m
    from trajopt.smoothing.problem import SmoothProblem

    sc = _scene_3d()
    prob = SmoothProblem(PATH_3D, sc)
    opts = OsqpOptions()
    cors, items = m._segments_with_corridors(prob, opts)
    lay = m._layout(prob, opts, cors, items)
    use = {"pitch": False, "curvature": False, "turn": False}
    qp = m.build_qp(lay, None, prob, opts, use, trust=False)
    status, x, _ = m._solve(qp, "osqp", None)
    assert status == "ok"
    if round_ == 1:
        prev = m._snap(lay, x, *(((w - lay.origin) / lay.scale) for w in (sc.start, sc.goal)), 2)
        use = {"pitch": True, "curvature": True, "turn": False}
        qp = m.build_qp(lay, prev, prob, opts, use, trust=True)
        status, x, _ = m._solve(qp, "osqp", None)
        assert status == "ok"
    P = qp.P.toarray()
    z = cp.Variable(P.shape[0])
    cons = [qp.G.toarray() @ z <= qp.h, qp.A.toarray() @ z == qp.b]
    if qp.lb is not None:
        cons += [z >= qp.lb, z <= qp.ub]
    if round_ == 1:
        assert qp.n_slack > 0  # elastic mode: slack columns after the control points
    pr = cp.Problem(cp.Minimize(0.5 * cp.quad_form(z, cp.psd_wrap(P)) + qp.q @ z), cons)
    pr.solve()
    assert pr.status == "optimal"
    ref = float(pr.value)
    ours = float(0.5 * x @ P @ x + qp.q @ x)
    assert abs(ours - ref) <= 1e-6 * abs(ref) + 1e-9
    assert np.max(np.abs(x - z.value)) <= 1e-4


# --------------------------------------------------------------------------- corridor soundness
def _exact_gap(cor, ob, window, r):
    """min over the corridor polytope of the distance to the (swept) obstacle, by cvxpy."""
    import cvxpy as cp

    d = cor.A.shape[1]
    x = cp.Variable(d)
    y = cp.Variable(d)
    tau = cp.Variable()
    cons = [cor.A @ x <= cor.c]
    shift = 0
    if ob.moving:
        cons += [tau >= window[0], tau <= window[1]]
        shift = tau * ob.velocity
    yy = y - shift
    if isinstance(ob, Sphere):
        cons.append(cp.norm(yy - ob.center) <= ob.radius)
    elif isinstance(ob, Cylinder):
        cons += [
            cp.norm(yy[:2] - ob.center) <= ob.radius,
            yy[2] >= ob.z[0],
            yy[2] <= ob.z[1],
        ]
    elif isinstance(ob, Box):
        loc = ob.rotation.T @ (yy - ob.center)
        cons += [loc <= ob.size / 2, loc >= -ob.size / 2]
    else:
        lam = cp.Variable(len(ob.points))
        cons += [lam >= 0, cp.sum(lam) == 1, yy == ob.points.T @ lam]
    pr = cp.Problem(cp.Minimize(cp.norm(x - y)), cons)
    pr.solve()
    assert pr.status in ("optimal", "optimal_inaccurate"), pr.status
    return float(pr.value) - r


def _obstacle(kind: int, rng: np.random.Generator, dim: int, moving: bool):
    vel = rng.normal(size=dim) * 0.5 if moving else None
    c = rng.uniform(40, 60, size=dim)
    if dim == 2:
        if kind == 0:
            return Circle(c, float(rng.uniform(3, 10)), velocity=vel)
        if kind == 1:
            ang = float(rng.uniform(0, 180))
            return Rectangle(c, rng.uniform(3, 15, size=2), angle_deg=ang, velocity=vel)
        return Polygon(c + rng.normal(size=(6, 2)) * 5, velocity=vel)
    if kind == 0:
        return Sphere(c, float(rng.uniform(3, 10)), velocity=vel)
    if kind == 1:
        return Box(
            c, rng.uniform(3, 15, size=3), rpy_deg=rng.uniform(-90, 90, size=3), velocity=vel
        )
    if kind == 2:
        return Cylinder(c[:2], float(rng.uniform(3, 8)), z=[c[2] - 8, c[2] + 8], velocity=vel)
    return Polyhedron(c + rng.normal(size=(8, 3)) * 5, velocity=vel)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    dim=st.sampled_from([2, 3]),
    kind=st.integers(0, 3),
    moving=st.booleans(),
)
def test_corridor_misses_every_inflated_obstacle_exactly(
    seed: int, dim: int, kind: int, moving: bool
) -> None:
    """The exact distance from the corridor polytope to each obstacle is >= the clearance."""
    rng = np.random.default_rng(seed)
    ob = _obstacle(kind, rng, dim, moving)
    lo, hi = np.zeros(dim), np.full(dim, 100.0)
    r = float(rng.uniform(0.5, 3.0))
    # a segment roughly passing the obstacle
    a = rng.uniform(5, 30, size=dim)
    b = rng.uniform(70, 95, size=dim)
    sc = scene_from_dict(
        {
            "version": 1,
            "name": "corridor-test",
            "bounds": {"min": lo.tolist(), "max": hi.tolist()},
            "start": [1.0] * dim,
            "goal": [99.0] * dim,
            "vehicle": {"radius": r, "cruise_speed": 5},
            "obstacles": [ob.to_dict()],
        }
    )
    ob = sc.obstacles[0]
    window = (float(rng.uniform(0, 5)), float(rng.uniform(6, 12))) if ob.moving else None
    pad = float(rng.choice([2.0, 20.0]))  # small pads: the broad phase skips the obstacle
    cor = build_corridor(sc, a, b, r, pad=pad, window=window)
    # with or without a half-space of its own (the local box may keep it out): exact gap >= 0
    gap = _exact_gap(cor, ob, window, r) if _nonempty(cor) else math.inf
    assert gap >= -1e-6 * (1 + r), gap


def _nonempty(cor) -> bool:
    try:
        _, rad = chebyshev_center(cor)
    except ValueError:
        return False
    return rad > 1e-9


def test_corridors_of_a_free_segment_contain_it() -> None:
    """A segment with clearance r (static balls, boxes, polytopes) stays inside its corridor."""
    sc = _scene_2d()
    for a, b in itertools.pairwise(PATH_2D):
        cor = build_corridor(sc, a, b, sc.inflation, pad=10.0)
        assert cor.room >= -1e-9
        centre, rad = chebyshev_center(cor)
        assert rad > 0 and cor.contains(centre[None])[0]
    assert len(shapes_of(sc)) == 2


def test_turn_cone_bounds_the_control_polygon() -> None:
    """``turn_cone=True``: successive control-polygon legs differ by at most max_turn_deg."""
    from trajopt.smoothing.osqp_sqp import _legs_turn

    sc = _scene_2d(max_turn_deg=12)  # round 0's polygon turns by 17 degrees
    opts = {"turn_cone": True, "pieces_per_corridor": 3, "corner_pieces": 2}
    r = trajopt.smooth(PATH_2D, sc, "osqp", **opts)
    assert r.ok, r.message
    assert any(":lin:" in x for x in r.info["rounds"])
    assert _legs_turn(np.asarray(r.curve.segments)) <= math.radians(12) * (1 + 1e-6)
    bad = trajopt.smooth(PATH_2D, _scene_2d(max_turn_deg=4), "osqp", **opts)
    assert bad.status is Status.INFEASIBLE
    assert "max_turn_deg" in bad.message


def test_bezier_operators_and_gram_matrices() -> None:
    """D1..D3 are the cubic's derivative maps; the Gram matrices integrate Bernstein products."""
    from trajopt.core.curve import PiecewiseBezier, bernstein
    from trajopt.smoothing.constraints import D1, D2, D3, ball_directions, bernstein_gram

    rng = np.random.default_rng(3)
    ctrl = rng.normal(size=(4, 2))
    curve = PiecewiseBezier(ctrl[None])
    u = np.linspace(0.0, 1.0, 7)
    np.testing.assert_allclose(bernstein(2, u) @ (D1 @ ctrl), curve(u, 1), atol=1e-12)
    np.testing.assert_allclose(bernstein(1, u) @ (D2 @ ctrl), curve(u, 2), atol=1e-12)
    np.testing.assert_allclose(np.repeat(D3 @ ctrl, 7, axis=0), curve(u, 3), atol=1e-12)
    x, w = np.polynomial.legendre.leggauss(8)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    for p in (1, 2, 3):
        b = bernstein(p, x)
        np.testing.assert_allclose(bernstein_gram(p), b.T @ (w[:, None] * b), atol=1e-14)
    for dim in (2, 3):  # the inner polytope lies in the unit ball: no vertex leaves it
        m, beta = ball_directions(dim)
        v = rng.normal(size=(20000, dim))
        v /= np.linalg.norm(v, axis=1)[:, None]
        # the polytope's support in direction v is <= 1 (ball radius) iff max over its
        # vertices is; sample boundary points t v with t the largest step inside the polytope
        t = np.min(beta / np.where(v @ m.T > 0, v @ m.T, np.inf), axis=1)
        assert np.all(t <= 1.0 + 1e-12)


def test_movers_without_cruise_speed_are_invalid_input() -> None:
    sc = scene_from_dict(
        {
            "version": 1,
            "name": "osqp-test-mover",
            "bounds": {"min": [0, 0], "max": [100, 100]},
            "start": [5, 50],
            "goal": [95, 50],
            "vehicle": {"radius": 1.0},
            "obstacles": [{"circle": {"center": [50, 80], "radius": 5, "velocity": [0, 1]}}],
        }
    )
    r = trajopt.smooth(np.array([[5.0, 50.0], [95.0, 50.0]]), sc, "osqp")
    assert r.status is Status.INVALID_INPUT
    assert "cruise_speed" in r.message


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), dim=st.sampled_from([2, 3]), moving=st.booleans())
def test_batched_corridors_are_the_per_obstacle_ones(seed: int, dim: int, moving: bool) -> None:
    """build_corridors (planes batched over segments and obstacles of a kind) gives, row for row,
    the corridors of build_corridor, whose obstacle rows are separating_plane's (the reference);
    with a mover, each segment's own window."""
    from trajopt.smoothing.corridors import build_corridors, separating_plane

    rng = np.random.default_rng(seed)
    obs = [_obstacle(k % (3 if dim == 2 else 4), rng, dim, moving and k == 0) for k in range(7)]
    # polytopes of very different sizes: batched in groups by size, padded within a group
    poly = Polygon if dim == 2 else Polyhedron
    for npts in (5, 60):
        obs.append(poly(rng.uniform(40, 60, size=dim) + rng.normal(size=(npts, dim)) * 5))
    sc = scene_from_dict(
        {
            "version": 1,
            "name": "batched-corridors",
            "bounds": {"min": [0.0] * dim, "max": [100.0] * dim},
            "start": [1.0] * dim,
            "goal": [99.0] * dim,
            "vehicle": {"radius": 1.0, "cruise_speed": 5},
            "obstacles": [ob.to_dict() for ob in obs],
        }
    )
    r = 1.5
    a = rng.uniform(5, 95, size=(9, dim))
    b = a + rng.normal(size=(9, dim)) * 15.0
    b[0] = a[0]  # a point
    pads = rng.uniform(1.0, 30.0, size=9)
    t0 = rng.uniform(0.0, 10.0, size=9)
    wins = [(float(t), float(t + 5.0)) for t in t0] if moving else None
    batch = build_corridors(sc, a, b, r, pads, wins)
    shapes = shapes_of(sc)
    for k in range(9):
        w = None if wins is None else wins[k]
        one = build_corridor(sc, a[k], b[k], r, pad=float(pads[k]), window=w)
        assert np.array_equal(one.rows, batch[k].rows)
        assert (one.window, one.movers) == (batch[k].window, batch[k].movers)
        assert np.allclose(one.A, batch[k].A, rtol=0, atol=1e-12)
        assert np.allclose(one.c, batch[k].c, rtol=1e-12, atol=1e-12)
        for j in np.flatnonzero(one.rows >= 0):
            n, c, _ = separating_plane(shapes[int(one.rows[j])], a[k], b[k], r, w)
            assert np.allclose(-one.A[j], n, rtol=0, atol=1e-12)
            assert abs(-one.c[j] - c) <= 1e-12 * (1 + abs(c))


def test_direct_clarabel_is_the_qpsolvers_clarabel() -> None:
    """Clarabel called directly solves the same conic problem as qpsolvers' clarabel path."""
    from trajopt.smoothing import osqp_sqp as m
    from trajopt.smoothing.problem import SmoothProblem

    sc = _scene_3d()
    prob = SmoothProblem(PATH_3D, sc)
    opts = OsqpOptions()
    cors, items = m._segments_with_corridors(prob, opts)
    lay = m._layout(prob, opts, cors, items)
    qp = m.build_qp(lay, None, prob, opts, {}, trust=False)
    _, x, _ = m._solve(qp, "osqp", None)
    prev = m._snap(lay, x, *(((w - lay.origin) / lay.scale) for w in (sc.start, sc.goal)), 2)
    qp = m.build_qp(lay, prev, prob, opts, {"pitch": True, "curvature": True}, trust=True)
    f1, x1, r1 = m._solve_clarabel(qp, {"verbose": False}, cones=False)
    f2, x2, r2 = m._solve_qpsolvers(qp, "clarabel", None, {"verbose": False})
    assert (f1, r1) == (f2, r2) and f1
    assert x1 is not None and x2 is not None
    assert np.max(np.abs(x1 - np.asarray(x2))) <= 1e-9


@pytest.mark.parametrize("dim", [2, 3])
def test_curvature_cones_match_cvxpy_and_bound_the_hull(dim: int) -> None:
    """The linearised QP with its curvature balls as second-order cones (Clarabel) has the
    optimum of the same model in cvxpy (rows without the replaced polytope rows, plus
    ``|w| <= rho + sigma``), its solution passes the exact residual check, every
    second-derivative control point lies in its ball, and the cone form is never more
    constrained than the inner polytope (objective <= the polytope QP's)."""
    import cvxpy as cp

    from trajopt.smoothing import osqp_sqp as m
    from trajopt.smoothing.constraints import D2
    from trajopt.smoothing.problem import SmoothProblem

    if dim == 3:
        sc, path = _scene_3d(), PATH_3D
    else:
        sc, path = _scene_2d(), PATH_2D
    prob = SmoothProblem(path, sc)
    opts = OsqpOptions()
    cors, items = m._segments_with_corridors(prob, opts)
    lay = m._layout(prob, opts, cors, items)
    qp = m.build_qp(lay, None, prob, opts, {}, trust=False)
    _, x, _ = m._solve(qp, "osqp", None)
    ends = [(w - lay.origin) / lay.scale for w in (sc.start, sc.goal)]
    prev = m._snap(lay, x, *ends, 2)
    use = {"pitch": True, "curvature": True}
    qp = m.build_qp(lay, prev, prob, opts, use, trust=False)
    assert qp.cones is not None
    assert qp.cones.replaces.size == 2 * lay.n * m.ball_directions(dim)[0].shape[0]
    f, xc, raw = m._solve_clarabel(qp, dict(m._SOLVER_DEFAULTS["clarabel"]))
    assert f and xc is not None, raw
    ctrl = m._snap(lay, xc, *ends, 2)
    assert m._check_residuals(qp, lay, ctrl, xc, 1e3 * opts.tol, cones=True) is None
    # the hull argument: |w_{i,k}| <= rho_i + sigma_i for the snapped control points
    rho = qp.cones.h_true[:: qp.cones.dim][::2]
    sig = np.maximum(xc[qp.slack_cols["curvature"]], 0.0)
    w = np.einsum("kj,njd->nkd", D2, ctrl)
    assert np.all(np.linalg.norm(w, axis=2) <= (rho + sig)[:, None] + 1e-9)
    # cvxpy: the same conic model
    keep = np.ones(qp.G.shape[0], dtype=bool)
    keep[qp.cones.replaces] = False
    z = cp.Variable(qp.P.shape[0])
    Gc, hc, k = qp.cones.G.toarray(), qp.cones.h, qp.cones.dim
    cons = [qp.G.toarray()[keep] @ z <= qp.h[keep], qp.A.toarray() @ z == qp.b]
    for j in range(0, Gc.shape[0], k):
        s = hc[j : j + k] - Gc[j : j + k] @ z
        cons.append(cp.norm(s[1:]) <= s[0])
    P = qp.P.toarray()
    pr = cp.Problem(cp.Minimize(0.5 * cp.quad_form(z, cp.psd_wrap(P)) + qp.q @ z), cons)
    pr.solve(solver=cp.CLARABEL)
    assert pr.status == "optimal"
    ours = float(0.5 * xc @ P @ xc + qp.q @ xc)
    assert abs(ours - float(pr.value)) <= 1e-6 * abs(float(pr.value)) + 1e-9
    # the polytope is inside the ball: the cone QP's optimum is not worse
    f2, xp, _ = m._solve_clarabel(qp, {"verbose": False}, cones=False)
    assert f2 and xp is not None
    assert ours <= float(0.5 * xp @ P @ xp + qp.q @ xp) + 1e-7 * abs(ours)


def test_corridor_growth_keeps_the_certificate_and_never_lengthens() -> None:
    """grow_corridors: corridors rebuilt around the curve, kept only when the curve gets shorter
    and certifies (on this 3D scene some corridors grow: the curve must be strictly shorter)."""
    sc = _scene_3d()
    base = trajopt.smooth(PATH_3D, sc, "osqp")
    grown = trajopt.smooth(PATH_3D, sc, "osqp", grow_corridors=2)
    assert base.ok and grown.ok, grown.message
    assert grown.info.get("corridors_grown", 0) > 0
    assert grown.curve.length() < base.curve.length() * (1 - 1e-6)
    with pytest.raises(InvalidParameterError, match=r"osqp\.grow_corridors"):
        OsqpOptions(grow_corridors=-1)


def test_polytope_groups_pad_at_most_twofold() -> None:
    """Static polytopes are grouped by size, so padding at most doubles any member's arrays
    (one big polyhedron must not inflate the work for every small one)."""
    from trajopt.smoothing.corridors import _cached_all

    rng = np.random.default_rng(3)
    obs = [Polyhedron(rng.uniform(20, 80, size=3) + rng.normal(size=(4, 3))) for _ in range(6)]
    obs.append(Polyhedron(rng.uniform(20, 80, size=3) + rng.normal(size=(300, 3)) * 5))
    sc = scene_from_dict(
        {
            "version": 1,
            "name": "poly-sizes",
            "bounds": {"min": [0.0] * 3, "max": [100.0] * 3},
            "start": [1.0] * 3,
            "goal": [99.0] * 3,
            "obstacles": [ob.to_dict() for ob in obs],
        }
    )
    shapes, _, (groups, group_of) = _cached_all(sc)
    assert len({int(g) for g in group_of}) >= 2
    for i, sh in enumerate(shapes):
        g = groups[int(group_of[i])]
        for mine, padded in ((sh.points, g.points), (sh.edges, g.edges)):
            assert padded.shape[1] <= 2 * max(len(mine), 1)


@pytest.mark.parametrize(
    ("raw", "proof"),
    [
        ("primal infeasible", True),
        ("PrimalInfeasible", True),
        ("infeasible", True),
        ("primal infeasible inaccurate", False),
        ("AlmostPrimalInfeasible", False),
        ("DualInfeasible", False),
        ("dual infeasible", False),
        ("AlmostDualInfeasible", False),
        ("maximum iterations reached", False),
        ("MaxIterations", False),
    ],
)
def test_only_a_proof_of_primal_infeasibility_is_infeasible(raw: str, proof: bool) -> None:
    """An approximate or dual verdict is "unsolved" (the next solver gets its turn)."""
    from trajopt.smoothing import osqp_sqp as m

    assert m._proves_infeasible(raw) is proof


@pytest.mark.parametrize("first", [True, False])
def test_linearised_qps_go_to_the_fallback_first(
    monkeypatch: pytest.MonkeyPatch, first: bool
) -> None:
    """With solver osqp, linearised rounds' QPs go to clarabel first (unless
    linearised_fallback_first=False); round 0's QP always to osqp first."""
    from trajopt.smoothing import osqp_sqp as m

    calls: list[tuple[str, bool]] = []
    real = m._solve

    def spy(qp, solver, x0, precise=False):  # type: ignore[no-untyped-def]
        calls.append((solver, m._linearised(qp)))
        return real(qp, solver, x0, precise)

    monkeypatch.setattr(m, "_solve", spy)
    sc = _scene_2d(min_turn_radius=40)  # too tight for round 0's curve: linearised rounds
    r = trajopt.smooth(PATH_2D, sc, "osqp", linearised_fallback_first=first)
    assert r.ok, r.message
    firsts = {}
    for name, lin in calls:
        firsts.setdefault(lin, name)
    assert firsts[False] == "osqp"
    assert True in firsts, "this path needs linearised rounds"
    assert firsts[True] == ("clarabel" if first else "osqp")
    assert r.info["qp_solvers"][0] == "osqp"


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), dim=st.sampled_from([2, 3]))
def test_irredundant_rows_keep_the_same_corridor(seed: int, dim: int) -> None:
    """``irredundant`` drops only rows the others imply (checked by an LP: max a_r x over the
    kept rows <= c_r) and keeps every row an LP finds needed; real corridors of random
    segments among many obstacles, with duplicated rows and box-only corridors."""
    from scipy.optimize import linprog

    from trajopt.smoothing.corridors import build_corridors, irredundant

    rng = np.random.default_rng(seed)
    obs = [_obstacle(k % (3 if dim == 2 else 4), rng, dim, False) for k in range(12)]
    sc = scene_from_dict(
        {
            "version": 1,
            "name": "irredundant",
            "bounds": {"min": [0.0] * dim, "max": [100.0] * dim},
            "start": [1.0] * dim,
            "goal": [99.0] * dim,
            "vehicle": {"radius": 1.0},
            "obstacles": [ob.to_dict() for ob in obs],
        }
    )
    a = rng.uniform(5, 95, size=(6, dim))
    b = a + rng.normal(size=(6, dim)) * 15.0
    cors = build_corridors(sc, a, b, 1.5, rng.uniform(2.0, 30.0, size=6))
    for cor in cors:
        A, c = cor.A, cor.c
        if len(A) > 2 * dim and rng.random() < 0.5:  # a duplicated obstacle row
            A, c = np.vstack([A, A[-1:]]), np.concatenate([c, c[-1:]])
        keep = irredundant(A, c, 1e-9 * 100.0)
        if cor.room < 0.0:
            continue
        free = [(None, None)] * dim
        for r in range(len(A)):
            others = np.delete(np.arange(len(A)), r)
            if not keep[r]:  # implied by the kept rows
                res = linprog(-A[r], A_ub=A[keep], b_ub=c[keep], bounds=free)
                assert res.status == 0
                assert -res.fun <= c[r] + 1e-7, (r, -res.fun, c[r])
            else:
                # a kept row touches the corridor (a vertex on its plane): without it the
                # polytope reaches its plane at least
                res = linprog(-A[r], A_ub=A[others], b_ub=c[others], bounds=free)
                assert res.status in (0, 3)  # 3: unbounded without it (a box row)
                assert res.status == 3 or -res.fun >= c[r] - 1e-6


def test_pruned_rows_give_the_same_qp_solution() -> None:
    """prune_rows drops only redundant corridor rows: the round-0 QP has the same optimum."""
    from trajopt.smoothing import osqp_sqp as m
    from trajopt.smoothing.problem import SmoothProblem

    sc = _scene_3d()
    prob = SmoothProblem(PATH_3D, sc)
    vals = []
    for prune in (False, True):
        opts = OsqpOptions(prune_rows=prune)
        cors, items = m._segments_with_corridors(prob, opts)
        lay = m._layout(prob, opts, cors, items)
        qp = m.build_qp(lay, None, prob, opts, {}, trust=False)
        f, x, raw = m._solve_clarabel(qp, {"verbose": False})
        assert f and x is not None, raw
        vals.append((qp.G.shape[0], float(0.5 * x @ (qp.P @ x) + qp.q @ x)))
    assert vals[1][0] < vals[0][0]  # pruning dropped rows
    assert abs(vals[0][1] - vals[1][1]) <= 1e-6 * abs(vals[0][1])


@pytest.mark.parametrize("dim", [2, 3])
def test_corner_chords_certify_and_contain_their_chords(dim: int) -> None:
    """corner_chords: each corner corridor is grown around a free chord across the corner
    (its segment inside it) or is the bisector corner; the smoothing certifies."""
    from trajopt.smoothing import osqp_sqp as m
    from trajopt.smoothing.problem import SmoothProblem

    sc, path = (_scene_3d(), PATH_3D) if dim == 3 else (_scene_2d(), PATH_2D)
    opts = OsqpOptions(corner_chords=0.5)
    prob = SmoothProblem(path, sc)
    cors, items = m._segments_with_corridors(prob, opts)
    corners = [(c, it) for c, it in zip(cors, items, strict=True) if it.corner]
    assert corners
    for cor, it in corners:
        if it.alt is not None:  # a chord corner: the chord is free, so inside its corridor
            assert cor.room >= -1e-6 * prob.clearance
            assert np.all(cor.contains(np.stack([it.a, it.b]), tol=1e-9))
    res = trajopt.smooth(path, sc, "osqp", corner_chords=0.5)
    assert res.ok, res.message


def test_fallback_first_gives_every_qp_to_the_fallback() -> None:
    """fallback_first: round 0 goes to clarabel as well; the result certifies."""
    sc = _scene_3d()
    res = trajopt.smooth(PATH_3D, sc, "osqp", fallback_first=True)
    assert res.ok, res.message
    assert res.info["qp_solvers"][0] == "clarabel"
    base = trajopt.smooth(PATH_3D, sc, "osqp")
    assert base.info["qp_solvers"][0] == "osqp"


def test_corner_chords_is_at_most_one() -> None:
    with pytest.raises(InvalidParameterError, match=r"osqp\.corner_chords: must be <= 1"):
        OsqpOptions(corner_chords=2.0)
