"""Statistical tests of the bidirectional planners and DRRT.

``birrt`` (paper 001 §1.2), ``rrt-connect`` (Kuffner & LaValle 2000),
``sat-rrt`` (paper 001 §2.1-2.2) and ``dynamic-rrt`` (Ferguson et al. 2006).
Fixed seeds, success rate >= threshold, every returned path certified
independently (dense sampling with the numpy reference distances at the
arrival times, bounds and altitude band), determinism, timeouts, moving
obstacles in space-time (joined-path re-validation, DRRT repairs), the APF
kernels against a numpy reference, and parameter validation.

Every run ends on an iteration or node limit (:func:`pathcheck.plan_fixed`), never on
wall time, so every assertion holds or fails the same way on any machine.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pathcheck import (
    certify_path,
    clock_jumps,
    densify,
    path_times,
    plan_fixed,
    scene_enclosed,
    scene_moving,
)

from sampling.api import Problem, plan
from sampling.registry import get_planner
from sampling.rrt import default_step
from trajopt.core.errors import InvalidParameterError, SceneError
from trajopt.core.status import Status
from trajopt.world.reference import min_signed_distance
from trajopt.world.scene import Scene, scene_from_dict

PLANNERS = ["birrt", "rrt-connect", "sat-rrt", "dynamic-rrt"]


# --------------------------------------------------------------------------- scenes


def scene_2d() -> Scene:
    """200 m x 200 m, circles and rectangles between the corners."""
    return scene_from_dict(
        {
            "version": 1,
            "name": "bidir-test-2d",
            "bounds": {"min": [0, 0], "max": [200, 200]},
            "start": [10, 10],
            "goal": [190, 190],
            "vehicle": {"radius": 1.0, "max_speed": 8.0},
            "margin": 0.5,
            "obstacles": [
                {"circle": {"center": [60, 60], "radius": 25}},
                {"circle": {"center": [140, 140], "radius": 25}},
                {"circle": {"center": [140, 60], "radius": 20}},
                {"circle": {"center": [60, 140], "radius": 20}},
                {"rectangle": {"center": [100, 100], "size": [60, 12], "angle_deg": -45}},
                {"polygon": {"vertices": [[95, 10], [105, 10], [108, 50], [92, 50]]}},
            ],
        }
    )


def scene_3d() -> Scene:
    """20 m cube, every 3D kind, altitude band 1..19 m."""
    return scene_from_dict(
        {
            "version": 1,
            "name": "bidir-test-3d",
            "bounds": {"min": [0, 0, 0], "max": [20, 20, 20]},
            "altitude": [1, 19],
            "start": [1, 1, 2],
            "goal": [19, 19, 18],
            "vehicle": {"radius": 0.3, "max_speed": 3.0},
            "obstacles": [
                {"sphere": {"center": [7, 7, 7], "radius": 3}},
                {"box": {"center": [10, 4, 10], "size": [2, 6, 16]}},
                {"box": {"center": [4, 14, 8], "size": [6, 2, 10], "rpy_deg": [0, 0, 30]}},
                {"cylinder": {"center": [15, 6], "radius": 2, "z": [0, 15]}},
                {
                    "polyhedron": {
                        "vertices": [
                            [11, 11, 11],
                            [16, 12, 11],
                            [12, 16, 12],
                            [13, 13, 16],
                            [14, 14, 10],
                        ]
                    }
                },
            ],
        }
    )


def builtin(name: str) -> Scene:
    """A built-in scene; the catalogue ships them, so a load error fails the test (no skip)."""
    from trajopt.scenes import load_builtin

    return load_builtin(name)


# --------------------------------------------------------------------------- certificate


def check_ok(scene: Scene, res) -> None:
    """A successful result: certified path and sane statistics."""
    certify_path(scene, res.path.waypoints)
    assert res.nodes >= 2 and res.collision_checks >= 1
    assert res.time_to_first_s is not None and res.time_to_first_s >= 0.0
    assert len(res.cost_history) == 1
    assert res.cost_history[0, 1] == pytest.approx(res.length, rel=1e-12)


# --------------------------------------------------------------------------- warm-up


@pytest.fixture(scope="module", autouse=True)
def _warm() -> None:
    """Compile (or load from cache) once, up front (no test depends on it: none is timed)."""
    for name in PLANNERS:
        plan_fixed(scene_2d(), name, seed=0)
        plan_fixed(scene_moving(), name, seed=0)
    plan_fixed(scene_2d(), "sat-rrt", seed=0, connect=True, combine="sum")


# --------------------------------------------------------------------------- success + certificate


@pytest.mark.parametrize("name", PLANNERS)
@pytest.mark.parametrize("make", [scene_2d, scene_3d], ids=["2d", "3d"])
def test_success_rate_and_certified(name: str, make) -> None:
    scene = make()
    ok = 0
    for seed in range(10):
        res = plan_fixed(scene, name, seed=seed)
        if res.status == Status.OK:
            ok += 1
            check_ok(scene, res)
        else:
            assert res.status == Status.TIMEOUT and res.path is None
    assert ok >= 9, f"{name}: {ok}/10 successes"


@pytest.mark.parametrize(
    "builtin_name",
    ["paper001-2d-simple", "paper001-2d-complex", "paper001-3d-simple", "paper000-env1"],
)
@pytest.mark.parametrize("name", PLANNERS)
def test_builtin_scenes(builtin_name: str, name: str) -> None:
    scene = builtin(builtin_name)
    ok = 0
    for seed in range(5):
        res = plan_fixed(scene, name, seed=seed)
        if res.status == Status.OK:
            ok += 1
            check_ok(scene, res)
    assert ok >= 4, f"{name} on {builtin_name}: {ok}/5"


def test_sat_rrt_solves_the_narrow_corridor() -> None:
    """Paper 001's narrow corridor (1.5 m hole, R = 0.3 m, movers): >= 18/20 seeds within
    20,000 iterations (the most any seed needs is 6,419)."""
    scene = builtin("paper001-3d-corridor")
    ok = 0
    for seed in range(20):
        res = plan_fixed(scene, "sat-rrt", seed=seed)
        if res.status == Status.OK:
            ok += 1
            check_ok(scene, res)
    assert ok >= 18, f"sat-rrt on the corridor: {ok}/20"


@pytest.mark.parametrize(
    "params",
    [
        {"connect": True},
        {"combine": "sum"},
        {"expand_from": "nearest", "goal_attractor": "start"},
        {"fallback": False, "alpha": 0.5},
        {"v_max": 20.0, "rho_threshold": 1.0, "k_rep_dense": 2.0},
    ],
)
def test_sat_rrt_variants_certified(params: dict) -> None:
    scene = scene_3d()
    ok = 0
    for seed in range(4):
        res = plan_fixed(scene, "sat-rrt", seed=seed, **params)
        if res.status == Status.OK:
            ok += 1
            check_ok(scene, res)
            assert res.extra["apf_evaluations"] >= 1
    assert ok >= 3


def test_sat_rrt_alpha_one_is_birrt() -> None:
    """With alpha = 1 every step is random: SAT-RRT reduces exactly to B-RRT."""
    scene = scene_2d()
    for seed in range(3):
        a = plan_fixed(scene, "sat-rrt", seed=seed, alpha=1.0)
        b = plan_fixed(scene, "birrt", seed=seed)
        assert a.status == b.status == Status.OK
        assert np.array_equal(a.path.waypoints, b.path.waypoints)
        assert a.extra["apf_evaluations"] == 0


@pytest.mark.parametrize("name", PLANNERS)
def test_edges_respect_step(name: str) -> None:
    scene = scene_3d()
    res = plan_fixed(scene, name, seed=1, step=1.0)
    assert res.status == Status.OK and res.extra["step"] == 1.0
    seg = np.linalg.norm(np.diff(res.path.waypoints, axis=0), axis=1)
    assert seg.max() <= 1.0 + 1e-9


@pytest.mark.parametrize("name", PLANNERS)
def test_goal_within_one_step(name: str) -> None:
    scene = scene_from_dict(
        {
            "version": 1,
            "name": "open",
            "bounds": {"min": [0, 0], "max": [10, 10]},
            "start": [1, 1],
            "goal": [1.4, 1.4],
        }
    )
    res = plan_fixed(scene, name, seed=0)
    assert res.status == Status.OK
    np.testing.assert_allclose(res.path.waypoints, [[1, 1], [1.4, 1.4]])


# --------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("name", PLANNERS)
@pytest.mark.parametrize("make", [scene_3d, scene_moving], ids=["3d", "moving"])
def test_same_seed_same_path(name: str, make) -> None:
    scene = make()
    a = plan_fixed(scene, name, seed=3)
    b = plan_fixed(scene, name, seed=3)
    c = plan_fixed(scene, name, seed=4)
    assert a.status == b.status == Status.OK
    assert np.array_equal(a.path.waypoints, b.path.waypoints)
    assert a.iterations == b.iterations and a.nodes == b.nodes
    assert a.collision_checks == b.collision_checks
    assert a.extra == b.extra
    assert c.status != Status.OK or not np.array_equal(a.path.waypoints, c.path.waypoints)


# --------------------------------------------------------------------------- timeouts and limits


@pytest.mark.parametrize("name", PLANNERS)
def test_enclosed_goal_times_out(name: str) -> None:
    """No path exists: the iteration limit ends the run (exactly there, on any machine)."""
    res = plan_fixed(scene_enclosed(), name, seed=1, max_iterations=2000)
    assert res.status == Status.TIMEOUT
    assert res.path is None and res.length is None and res.time_to_first_s is None
    assert res.iterations == 2000
    assert res.message == "no path: max_iterations reached"


@pytest.mark.parametrize("name", PLANNERS)
def test_wall_time_budget_ends_a_hopeless_run(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The budget works: with no iteration limit a hopeless run ends on the budget.  The clock
    jumps 1 s per read (:func:`pathcheck.clock_jumps`), so the 0.02 s budget is spent at the
    first check on any machine, long before the default node limit (200,000)."""
    clock_jumps(monkeypatch)
    res = plan(scene_enclosed(), name, seed=1, budget=0.02)
    assert res.status == Status.TIMEOUT and res.path is None
    assert res.message == "no path: time budget spent"


@pytest.mark.parametrize("name", PLANNERS)
def test_iteration_and_node_limits(name: str) -> None:
    res = plan_fixed(scene_enclosed(), name, seed=0, max_iterations=500)
    assert res.status == Status.TIMEOUT and res.iterations <= 500
    assert "max_iterations" in res.message
    res = plan_fixed(scene_enclosed(), name, seed=0, max_nodes=200)
    assert res.status == Status.TIMEOUT
    assert "max_nodes" in res.message


# --------------------------------------------------------------------------- moving obstacles


def test_moving_obstacle_blocks_the_straight_line() -> None:
    """The test scene is meaningful: flying straight at cruise speed collides."""
    scene = scene_moving()
    w = np.array([scene.start, scene.goal])
    pts, ts = densify(w, path_times(w, scene.vehicle.cruise_speed), 0.05)
    vals, _ = min_signed_distance(scene.obstacles, pts, ts)
    assert vals.min() < scene.inflation
    # while the same line is free of the static obstacle and of the disc at t = 0
    vals0, _ = min_signed_distance(scene.obstacles, pts, 0.0)
    assert vals0.min() >= scene.inflation


@pytest.mark.parametrize("name", PLANNERS)
def test_moving_obstacle_avoided_in_space_time(name: str) -> None:
    scene = scene_moving()
    ok = 0
    for seed in range(10):
        res = plan_fixed(scene, name, seed=seed)
        if res.status == Status.OK:
            ok += 1
            check_ok(scene, res)
    assert ok >= 9


@pytest.mark.parametrize("name", ["birrt", "rrt-connect", "sat-rrt"])
def test_joined_path_revalidated_in_space_time(name: str) -> None:
    """The goal tree is timed by an estimate; some joins fail at the true times and are
    rejected (their valid prefix grafted), yet every returned path is certified."""
    scene = scene_moving()
    rejected = grafted = 0
    for seed in range(10):
        res = plan_fixed(scene, name, seed=seed)
        assert res.status == Status.OK
        check_ok(scene, res)
        rejected += res.extra["st_rejections"]
        grafted += res.extra["grafted"]
        assert res.extra["nodes_start"] + res.extra["nodes_goal"] == res.nodes
    assert rejected >= 1 and grafted >= 1


def test_dynamic_rrt_reports_repairs() -> None:
    scene = scene_moving()
    repairs = trimmed = 0
    for seed in range(10):
        res = plan_fixed(scene, "dynamic-rrt", seed=seed)
        assert res.status == Status.OK
        check_ok(scene, res)
        repairs += res.extra["repairs"]
        trimmed += res.extra["trimmed"]
        assert res.nodes + res.extra["trimmed"] == res.extra["nodes_total"]
        if res.extra["repairs"]:
            assert res.extra["t_hat_s"] > 9.0  # the estimate grew beyond the straight line
    assert repairs >= 1 and trimmed >= 1
    static = plan_fixed(scene_2d(), "dynamic-rrt", seed=0)
    assert static.extra["repairs"] == 0 and static.extra["recheck_edges"] == 0


# --------------------------------------------------------------------------- property test


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    circles=st.lists(
        st.tuples(st.floats(15, 85), st.floats(15, 85), st.floats(2, 12)), min_size=1, max_size=8
    ),
    seed=st.integers(0, 1000),
)
def test_random_scenes_certified_or_timeout(circles, seed) -> None:
    try:
        scene = scene_from_dict(
            {
                "version": 1,
                "name": "h",
                "bounds": {"min": [0, 0], "max": [100, 100]},
                "start": [3, 3],
                "goal": [97, 97],
                "vehicle": {"radius": 0.5},
                "obstacles": [{"circle": {"center": [x, y], "radius": r}} for x, y, r in circles],
            }
        )
    except SceneError:
        return
    for name in PLANNERS:
        res = plan_fixed(scene, name, seed=seed, max_iterations=2000)
        if res.status == Status.OK:
            certify_path(scene, res.path.waypoints)
        else:
            assert res.status == Status.TIMEOUT and res.path is None


# --------------------------------------------------------------------------- APF kernels


def _apf(scene: Scene, p, target, d0, amp=None, it=0, gamma=0.9, ks=0.5, kd=0.8, rho=2.0):
    from sampling.apf import apf_direction_nb

    checker = Problem.from_scene(scene).checker
    n = len(scene.obstacles)
    d = scene.dim
    amp = np.ones(n) if amp is None else amp
    out = np.zeros(d)
    m = max(1, n)
    count = apf_direction_nb(
        checker.data,
        np.asarray(p, float),
        0.0,
        np.asarray(target, float),
        d0,
        ks,
        kd,
        rho,
        amp,
        np.zeros(n, np.int64),
        gamma,
        it,
        np.zeros(m, np.int64),
        np.zeros(m),
        np.zeros((m, d)),
        out,
    )
    return out, count


def _apf_reference(scene: Scene, p, target, d0, ks=0.5, kd=0.8, rho=2.0, amp=None):
    """The force of sampling.apf written out in numpy for circles (independent of the kernels)."""
    p, target = np.asarray(p, float), np.asarray(target, float)
    f = (target - p) / max(np.linalg.norm(target - p), d0)
    near = []
    for i, ob in enumerate(scene.obstacles):
        v = p - ob.center
        dist = np.linalg.norm(v) - ob.radius
        if dist < d0:
            near.append((i, dist, v / np.linalg.norm(v)))
    kappa = kd if len(near) >= rho else ks
    for i, dist, g in near:
        x = d0 / max(dist, 1e-3 * d0)
        f = f + kappa * (1.0 if amp is None else amp[i]) * (x - 1.0) * x * x * g
    return f / np.linalg.norm(f), len(near)


def _circles(*circles) -> Scene:
    return scene_from_dict(
        {
            "version": 1,
            "name": "apf",
            "bounds": {"min": [0, 0], "max": [100, 100]},
            "start": [1, 1],
            "goal": [99, 99],
            "obstacles": [{"circle": {"center": [x, y], "radius": r}} for x, y, r in circles],
        }
    )


def test_apf_far_from_obstacles_points_at_the_attractor() -> None:
    scene = _circles((50, 50, 5))
    out, count = _apf(scene, [10, 10], [90, 30], d0=3.0)
    assert count == 0
    np.testing.assert_allclose(out, np.array([80, 20]) / np.hypot(80, 20), atol=1e-12)


@pytest.mark.parametrize("point", [[43, 50], [50, 42.5], [46, 46], [55.5, 50]])
def test_apf_matches_numpy_reference(point) -> None:
    scene = _circles((50, 50, 5), (50, 38, 3), (62, 50, 4))
    for target in ([90, 50], [50, 90], [10, 10]):
        out, count = _apf(scene, point, target, d0=4.0)
        ref, nref = _apf_reference(scene, point, target, 4.0)
        assert count == nref
        np.testing.assert_allclose(out, ref, atol=1e-9)


def test_apf_repulsion_pushes_away_and_density_switches_gain() -> None:
    scene = _circles((50, 50, 5))
    # attractor straight through the obstacle: repulsion wins close to it
    out, count = _apf(scene, [44, 50], [90, 50], d0=4.0)
    assert count == 1 and out[0] < 0.0
    # one obstacle within d0: sparse gain; with rho_threshold 1 the dense gain applies
    sparse, _ = _apf(scene, [44, 51], [90, 50], d0=4.0, rho=2.0)
    dense, _ = _apf(scene, [44, 51], [90, 50], d0=4.0, rho=1.0)
    ref_s, _ = _apf_reference(scene, [44, 51], [90, 50], 4.0, rho=2.0)
    ref_d, _ = _apf_reference(scene, [44, 51], [90, 50], 4.0, rho=1.0)
    np.testing.assert_allclose(sparse, ref_s, atol=1e-9)
    np.testing.assert_allclose(dense, ref_d, atol=1e-9)
    assert not np.allclose(sparse, dense)


def test_apf_amplification_and_decay() -> None:
    from sampling.apf import amp_value_nb, amplify_nb

    amp = np.ones(3)
    it = np.zeros(3, np.int64)
    amplify_nb(amp, it, 1, 2.0, 5.0, 0.5, 10)
    assert amp_value_nb(amp, it, 1, 0.5, 10) == pytest.approx(2.0)
    assert amp_value_nb(amp, it, 1, 0.5, 12) == pytest.approx(1.0 + 1.0 * 0.25)
    assert amp_value_nb(amp, it, 0, 0.5, 12) == 1.0
    for _ in range(5):
        amplify_nb(amp, it, 1, 2.0, 5.0, 0.5, 10)
    assert amp[1] == 5.0  # capped
    # an amplified obstacle repels harder (reference with the same multiplier)
    scene = _circles((50, 50, 5), (50, 38, 3))
    mult = np.array([3.0, 1.0])
    out, _ = _apf(scene, [44, 47], [90, 50], d0=4.0, amp=mult.copy())
    ref, _ = _apf_reference(scene, [44, 47], [90, 50], 4.0, amp=mult)
    np.testing.assert_allclose(out, ref, atol=1e-9)


def test_influence_distance() -> None:
    from sampling.sat_rrt import influence_distance

    pr = Problem.from_scene(scene_3d())  # R = 0.3, max_speed 3
    assert influence_distance(pr, 1.0) == pytest.approx(0.3 + 0.9)
    assert influence_distance(pr, 1.0, v_max=10.0) == pytest.approx(3.3)
    pr = Problem.from_scene(scene_enclosed())  # R = 1, no max_speed: one step
    assert influence_distance(pr, 7.0) == pytest.approx(8.0)


# --------------------------------------------------------------------------- parameters


@pytest.mark.parametrize("name", PLANNERS)
def test_unknown_parameter_lists_valid_ones(name: str) -> None:
    with pytest.raises(InvalidParameterError) as exc:
        plan(scene_2d(), name, seed=0, budget=0.1, stepsize=3.0)
    msg = str(exc.value)
    assert "stepsize" in msg
    for p in get_planner(name).params:
        assert p.name in msg


@pytest.mark.parametrize(
    ("name", "params"),
    [
        ("sat-rrt", {"alpha": 0.0}),
        ("sat-rrt", {"alpha": -0.1}),
        ("sat-rrt", {"alpha": 1.5}),
        ("sat-rrt", {"lambda_amp": 1.0}),
        ("sat-rrt", {"amp_decay": 0.0}),
        ("sat-rrt", {"amp_cap": 0.5}),
        ("sat-rrt", {"rho_threshold": 0.0}),
        ("sat-rrt", {"k_rep_sparse": -1.0}),
        ("sat-rrt", {"v_max": 0.0}),
        ("sat-rrt", {"combine": "product"}),
        ("sat-rrt", {"expand_from": "oldest"}),
        ("sat-rrt", {"goal_attractor": "goal"}),
        ("sat-rrt", {"connect": "yes"}),
        ("birrt", {"step": 0.0}),
        ("rrt-connect", {"max_nodes": 1}),
        ("dynamic-rrt", {"bias": 1.5}),
        ("dynamic-rrt", {"max_iterations": -1}),
    ],
)
def test_out_of_range_parameter(name: str, params: dict) -> None:
    with pytest.raises(InvalidParameterError) as exc:
        plan(scene_2d(), name, seed=0, budget=0.1, **params)
    assert next(iter(params)) in str(exc.value)


def test_parameters_declared() -> None:
    for name in PLANNERS:
        spec = get_planner(name)
        names = {p.name for p in spec.params}
        assert {"step", "max_nodes", "max_iterations"} <= names
        assert spec.summary and spec.fn.__doc__


# --------------------------------------------------------------------------- paper 001's claim


@pytest.mark.slow
def test_paper001_node_counts() -> None:
    """Paper 001 claims SAT-RRT grows fewer nodes than Goal-RRT and RRT-Connect.

    Measured (median nodes over 20 seeds, 1 s budget; goal-rrt / rrt-connect /
    sat-rrt): 2d-simple 90 / 46 / 48, 2d-complex 271 / 118 / 168, 3d-simple
    272 / 46 / 48, 3d-corridor 1810 / 1174 / 523.  SAT-RRT grows fewer nodes
    than goal-rrt everywhere, but fewer than rrt-connect only in the corridor;
    only the Goal-RRT half of the claim is asserted (run with ``-s`` for the
    figures).
    """
    rows = []
    for sc_name in [
        "paper001-2d-simple",
        "paper001-2d-complex",
        "paper001-3d-simple",
        "paper001-3d-corridor",
    ]:
        scene = builtin(sc_name)
        med = {}
        # one step for the three (D/20, sat-rrt's and goal-rrt's default; rrt-connect's own
        # default is OMPL's range 0.2 D)
        step = default_step(Problem.from_scene(scene))
        for name in ["goal-rrt", "rrt-connect", "sat-rrt"]:
            nodes = []
            kw = {"step": step} if name == "rrt-connect" else {}
            for seed in range(20):
                res = plan_fixed(scene, name, seed=seed, **kw)
                if res.status == Status.OK:
                    nodes.append(res.nodes)
            med[name] = float(np.median(nodes)) if nodes else np.inf
        rows.append((sc_name, med))
        assert med["sat-rrt"] < med["goal-rrt"], (sc_name, med)
    for sc_name, med in rows:
        print(sc_name, {k: round(v) for k, v in med.items()})
