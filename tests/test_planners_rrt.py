"""Statistical tests of the single-tree planners (rrt, goal-rrt, rrt-star, improved-rrt-star).

Fixed seeds, success rate >= threshold, every returned path certified
independently (dense sampling with the numpy reference distances, bounds and
altitude band), determinism, timeouts, moving obstacles in space-time,
monotone RRT* cost, parameter validation and the tree primitives.

Every run ends on an iteration or node limit (:func:`pathcheck.plan_fixed`), never on
wall time, so every assertion holds or fails the same way on any machine.
"""

from __future__ import annotations

import numpy as np
import pytest
from pathcheck import (
    certify_path,
    clock_jumps,
    densify,
    path_times,
    plan_fixed,
    scene_enclosed,
    scene_moving,
)

from sampling.api import plan
from sampling.registry import get_planner
from trajopt.core.errors import InvalidParameterError
from trajopt.core.status import Status
from trajopt.world.reference import min_signed_distance
from trajopt.world.scene import Scene, scene_from_dict

PLANNERS = ["rrt", "goal-rrt", "rrt-star", "improved-rrt-star"]


# --------------------------------------------------------------------------- scenes


def scene_2d() -> Scene:
    """200 m x 200 m, circles and rectangles between the corners."""
    return scene_from_dict(
        {
            "version": 1,
            "name": "rrt-test-2d",
            "bounds": {"min": [0, 0], "max": [200, 200]},
            "start": [10, 10],
            "goal": [190, 190],
            "vehicle": {"radius": 1.0},
            "margin": 0.5,
            "obstacles": [
                {"circle": {"center": [60, 60], "radius": 25}},
                {"circle": {"center": [140, 140], "radius": 25}},
                {"circle": {"center": [140, 60], "radius": 20}},
                {"circle": {"center": [60, 140], "radius": 20}},
                {"rectangle": {"center": [100, 100], "size": [60, 12], "angle_deg": -45}},
                {"rectangle": {"center": [100, 30], "size": [10, 50]}},
            ],
        }
    )


def scene_3d() -> Scene:
    """20 m cube with spheres, boxes and a cylinder, altitude band 1..19 m."""
    return scene_from_dict(
        {
            "version": 1,
            "name": "rrt-test-3d",
            "bounds": {"min": [0, 0, 0], "max": [20, 20, 20]},
            "altitude": [1, 19],
            "start": [1, 1, 2],
            "goal": [19, 19, 18],
            "vehicle": {"radius": 0.3},
            "obstacles": [
                {"sphere": {"center": [7, 7, 7], "radius": 3}},
                {"sphere": {"center": [13, 13, 13], "radius": 3}},
                {"box": {"center": [10, 4, 10], "size": [2, 6, 16]}},
                {"box": {"center": [4, 14, 8], "size": [6, 2, 10], "rpy_deg": [0, 0, 30]}},
                {"cylinder": {"center": [15, 6], "radius": 2, "z": [0, 15]}},
            ],
        }
    )


def scene_3d_cluttered(seed: int = 7, n: int = 40) -> Scene:
    """20 m cube, ``n`` random spheres kept clear of start and goal."""
    rng = np.random.default_rng(seed)
    start, goal = np.array([1.0, 1.0, 1.0]), np.array([19.0, 19.0, 19.0])
    obs = []
    while len(obs) < n:
        c = rng.uniform(2, 18, 3)
        r = float(rng.uniform(0.8, 2.2))
        if min(np.linalg.norm(c - start), np.linalg.norm(c - goal)) > r + 1.5:
            obs.append({"sphere": {"center": c.tolist(), "radius": r}})
    return scene_from_dict(
        {
            "version": 1,
            "name": "rrt-test-3d-cluttered",
            "bounds": {"min": [0, 0, 0], "max": [20, 20, 20]},
            "start": start.tolist(),
            "goal": goal.tolist(),
            "vehicle": {"radius": 0.3},
            "obstacles": obs,
        }
    )


# --------------------------------------------------------------------------- certificate


# --------------------------------------------------------------------------- warm-up


@pytest.fixture(scope="module", autouse=True)
def _warm() -> None:
    """Compile (or load from cache) once, up front (no test depends on it: none is timed)."""
    for name in PLANNERS:
        plan_fixed(scene_2d(), name, seed=0)
        plan_fixed(scene_3d(), name, seed=0)
    plan_fixed(scene_moving(), "rrt-star", seed=0)
    plan_fixed(scene_moving(), "improved-rrt-star", seed=0)


# --------------------------------------------------------------------------- success + certificate


@pytest.mark.parametrize("name", PLANNERS)
@pytest.mark.parametrize("make", [scene_2d, scene_3d], ids=["2d", "3d"])
def test_success_rate_and_certified(name: str, make) -> None:
    scene = make()
    seeds = range(10)
    ok = 0
    for seed in seeds:
        res = plan_fixed(scene, name, seed=seed)
        if res.status == Status.OK:
            ok += 1
            certify_path(scene, res.path.waypoints)
            assert res.nodes >= 2 and res.iterations >= 1 and res.collision_checks >= 1
            assert res.time_to_first_s is not None and res.time_to_first_s >= 0.0
            assert len(res.cost_history) >= 1
        else:
            assert res.status == Status.TIMEOUT and res.path is None
    assert ok >= 9, f"{name}: {ok}/10 successes"


@pytest.mark.parametrize("name", PLANNERS)
def test_cluttered_3d(name: str) -> None:
    scene = scene_3d_cluttered()
    ok = 0
    for seed in range(5):
        res = plan_fixed(scene, name, seed=seed)
        if res.status == Status.OK:
            ok += 1
            certify_path(scene, res.path.waypoints)
    assert ok >= 4


@pytest.mark.parametrize("builtin", ["paper001-2d-simple", "paper000-env1"])
@pytest.mark.parametrize("name", PLANNERS)
def test_builtin_scenes(builtin: str, name: str) -> None:
    from trajopt.scenes import load_builtin  # the catalogue ships these: a failure is a failure

    scene = load_builtin(builtin)
    ok = 0
    for seed in range(5):
        res = plan_fixed(scene, name, seed=seed)
        if res.status == Status.OK:
            ok += 1
            certify_path(scene, res.path.waypoints)
    assert ok >= 4, f"{name} on {builtin}: {ok}/5"


# --------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("name", PLANNERS)
def test_same_seed_same_path(name: str) -> None:
    scene = scene_3d()
    a = plan_fixed(scene, name, seed=3)
    b = plan_fixed(scene, name, seed=3)
    c = plan_fixed(scene, name, seed=4)
    assert a.status == b.status == Status.OK
    assert np.array_equal(a.path.waypoints, b.path.waypoints)
    assert a.iterations == b.iterations and a.nodes == b.nodes
    assert a.collision_checks == b.collision_checks
    assert c.status != Status.OK or not np.array_equal(a.path.waypoints, c.path.waypoints)


def test_same_seed_same_path_budget_mode_with_iteration_limit() -> None:
    scene = scene_2d()
    a = plan_fixed(scene, "rrt-star", seed=5, stop="budget", max_iterations=3000)
    b = plan_fixed(scene, "rrt-star", seed=5, stop="budget", max_iterations=3000)
    assert a.iterations == b.iterations == 3000
    assert np.array_equal(a.path.waypoints, b.path.waypoints)
    np.testing.assert_array_equal(a.cost_history[:, 1], b.cost_history[:, 1])


# --------------------------------------------------------------------------- timeouts


@pytest.mark.parametrize("name", PLANNERS)
def test_enclosed_goal_times_out(name: str) -> None:
    """No path exists: the iteration limit ends the run (exactly there, on any machine)."""
    res = plan_fixed(scene_enclosed(), name, seed=1, max_iterations=2000)
    assert res.status == Status.TIMEOUT
    assert res.path is None and res.length is None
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


def test_node_limit_ends_run() -> None:
    res = plan_fixed(scene_enclosed(), "rrt", seed=0, max_nodes=300)
    assert res.status == Status.TIMEOUT and res.nodes <= 300
    assert res.message == "no path: max_nodes reached"


# --------------------------------------------------------------------------- moving obstacles


def test_moving_obstacle_blocks_the_straight_line() -> None:
    """The test scene is meaningful: flying straight at cruise speed collides."""
    scene = scene_moving()
    w = np.array([scene.start, scene.goal])
    pts, ts = densify(w, path_times(w, scene.vehicle.cruise_speed), 0.05)
    vals, _ = min_signed_distance(scene.obstacles, pts, ts)
    assert vals.min() < scene.inflation


@pytest.mark.parametrize("name", PLANNERS)
def test_moving_obstacle_avoided_in_space_time(name: str) -> None:
    scene = scene_moving()
    ok = 0
    for seed in range(6):
        res = plan_fixed(scene, name, seed=seed, stop="first")
        if res.status == Status.OK:
            ok += 1
            certify_path(scene, res.path.waypoints)
    assert ok >= 5


def test_moving_obstacle_rrt_star_budget_rewiring_stays_safe() -> None:
    scene = scene_moving()
    for seed in range(3):
        res = plan_fixed(scene, "rrt-star", seed=seed, stop="budget", max_iterations=3000)
        assert res.status == Status.OK
        certify_path(scene, res.path.waypoints)
        res = plan_fixed(scene, "improved-rrt-star", seed=seed, stop="budget", max_iterations=3000)
        assert res.status == Status.OK
        certify_path(scene, res.path.waypoints)


# --------------------------------------------------------------------------- optimality


@pytest.mark.parametrize("name", ["rrt-star", "improved-rrt-star"])
def test_rrt_star_cost_non_increasing(name: str) -> None:
    scene = scene_2d()
    for seed in range(3):
        res = plan_fixed(scene, name, seed=seed, stop="budget", max_iterations=3000)
        assert res.status == Status.OK
        h = res.cost_history
        assert h.shape[0] >= 2
        assert np.all(np.diff(h[:, 1]) <= 1e-12), h
        assert np.all(np.diff(h[:, 0]) >= 0)
        assert h[-1, 1] < h[0, 1]
        assert res.iterations == 3000
        # the tree cost of the final path equals the last recorded cost
        if name == "rrt-star":
            assert res.length == pytest.approx(h[-1, 1], rel=1e-9)
        else:
            assert res.length <= res.extra["unpruned_length"] + 1e-9
            assert res.extra["unpruned_length"] == pytest.approx(h[-1, 1], rel=1e-9)
        certify_path(scene, res.path.waypoints)


def test_rrt_star_beats_rrt_on_average() -> None:
    scene = scene_2d()
    rrt = [plan_fixed(scene, "rrt", seed=s).length for s in range(6)]
    star = [
        plan_fixed(scene, "rrt-star", seed=s, stop="budget", max_iterations=3000).length
        for s in range(6)
    ]
    assert np.mean(star) < np.mean(rrt)
    straight = float(np.linalg.norm(scene.goal - scene.start))
    assert min(star) >= straight - 1e-9


@pytest.mark.parametrize("bias", ["uniform-p0", "fixed", "decaying"])
@pytest.mark.parametrize("prune_mode", ["furthest", "paper"])
def test_improved_variants(bias: str, prune_mode: str) -> None:
    scene = scene_3d()
    for seed in range(3):
        res = plan_fixed(scene, "improved-rrt-star", seed=seed, bias=bias, prune_mode=prune_mode)
        assert res.status == Status.OK
        certify_path(scene, res.path.waypoints)
        assert res.length <= res.extra["unpruned_length"] + 1e-9
        assert len(res.path) <= res.extra["unpruned_waypoints"]


def test_improved_without_prune_returns_tree_path() -> None:
    scene = scene_2d()
    res = plan_fixed(scene, "improved-rrt-star", seed=2, prune=False)
    assert res.status == Status.OK and "unpruned_length" not in res.extra
    assert res.length == pytest.approx(res.cost_history[-1, 1], rel=1e-9)


def test_goal_visible_from_start() -> None:
    scene = scene_from_dict(
        {
            "version": 1,
            "name": "open",
            "bounds": {"min": [0, 0], "max": [10, 10]},
            "start": [1, 1],
            "goal": [1.4, 1.4],
            "obstacles": [],
        }
    )
    for name in PLANNERS:  # |goal - start| = 0.57 m < step = 14.1 / 20 m
        res = plan_fixed(scene, name, seed=0)
        assert res.status == Status.OK and res.iterations == 0
        np.testing.assert_allclose(res.path.waypoints, [[1, 1], [1.4, 1.4]])
    far = plan_fixed(scene, "improved-rrt-star", seed=0, goal_tolerance=0.1, step=0.1)
    assert far.status == Status.OK and len(far.path) == 2  # pruned to the straight line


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
        ("rrt", {"step": -1.0}),
        ("rrt", {"step": 0.0}),
        ("rrt", {"max_nodes": 1}),
        ("rrt", {"max_nodes": 10.5}),
        ("goal-rrt", {"goal_bias": 1.5}),
        ("goal-rrt", {"goal_tolerance": -2.0}),
        ("rrt-star", {"eta": 0.0}),
        ("rrt-star", {"gamma_factor": -1.0}),
        ("improved-rrt-star", {"bias": "sometimes"}),
        ("improved-rrt-star", {"prune": "yes"}),
        ("improved-rrt-star", {"prune_mode": "best"}),
        ("improved-rrt-star", {"goal_bias": float("nan")}),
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
        assert {"step", "goal_tolerance", "max_nodes"} <= names
        assert spec.summary


def test_explicit_step_is_used() -> None:
    scene = scene_2d()
    res = plan_fixed(scene, "rrt", seed=0, step=5.0)
    assert res.status == Status.OK
    seg = np.linalg.norm(np.diff(res.path.waypoints, axis=0), axis=1)
    assert seg[:-1].max() <= 5.0 + 1e-9
    assert res.extra["step"] == 5.0


# --------------------------------------------------------------------------- tree primitives


@pytest.mark.parametrize("dim", [2, 3])
def test_tree_nearest_and_near_match_brute_force(dim: int) -> None:
    from sampling.tree import Tree, add_node, near, nearest, path_to

    rng = np.random.default_rng(dim)
    lo = np.zeros(dim)
    hi = np.array([100.0, 50.0, 5.0][:dim])
    tree = Tree(dim, lo, hi, cap=16)
    tree.add_root(lo + 1)
    for k in range(3000):
        tree.reserve(1)
        p = lo + rng.random(dim) * (hi - lo)
        if k % 3 == 0:  # clustered nodes, as goal bias makes them
            p = p * 0.1
        add_node(tree.arrays, p, int(rng.integers(tree.n)), 0.0, 0.0, True)
    pos = tree.arrays.pos[: tree.n]
    out = np.zeros(tree.cap, np.int64)
    for _ in range(500):
        q = lo - 5 + rng.random(dim) * (hi - lo + 10)
        d = np.linalg.norm(pos - q, axis=1)
        assert d[nearest(tree.arrays, q)] == pytest.approx(d.min(), abs=1e-12)
        r = float(rng.random() * 20)
        m = near(tree.arrays, q, r, out)
        assert set(out[:m].tolist()) == set(np.nonzero(d <= r)[0].tolist())
    w = path_to(tree.arrays, tree.n - 1)
    assert np.array_equal(w[0], pos[0]) and np.array_equal(w[-1], pos[-1])


def test_tree_rewire_propagates_costs() -> None:
    from sampling.tree import Tree, add_node, propagate, set_parent

    tree = Tree(2, np.zeros(2), np.ones(2) * 10)
    tr = tree.arrays
    tree.add_root(np.array([0.0, 0.0]))
    a = add_node(tr, np.array([0.0, 5.0]), 0, 5.0, 0.5, True)
    b = add_node(tr, np.array([5.0, 5.0]), a, 10.0, 1.0, True)
    c = add_node(tr, np.array([5.0, 8.0]), b, 13.0, 1.3, True)
    set_parent(tr, b, 0)
    tr.cost[b] = np.hypot(5, 5)
    tr.time[b] = tr.cost[b] / 10.0
    assert propagate(tr, b, 10.0, tree.work) == 1
    assert tr.cost[c] == pytest.approx(np.hypot(5, 5) + 3.0)
    assert tr.time[c] == pytest.approx(tr.cost[c] / 10.0)
    assert tr.first_child[a] == -1


def test_tree_100k_nodes_memory() -> None:
    from sampling.tree import Tree

    tree = Tree(3, np.zeros(3), np.array([20000.0, 20000.0, 2000.0]))
    tree.reserve(100_000)
    assert tree.cap >= 100_000
    assert tree.nbytes() < 100e6


# --------------------------------------------------------------------------- machine independence


@pytest.fixture
def slow_machine(monkeypatch):
    """The planners' clock runs 100x fast: every run looks 100x slower, as on a slow machine."""
    import time as time_mod

    real = time_mod.perf_counter
    origin = real()
    monkeypatch.setattr(time_mod, "perf_counter", lambda: origin + 100.0 * (real() - origin))


@pytest.mark.parametrize("name", ["rrt", "improved-rrt-star", "rrt-connect", "sat-rrt"])
def test_plan_fixed_outcome_does_not_depend_on_machine_speed(name: str, request) -> None:
    """What the tests assert comes from iteration limits: the same on a 100x slower machine
    (where 1 s wall budgets would run out)."""
    scene = scene_2d()
    fast = [plan_fixed(scene, name, seed=s) for s in range(3)]
    fast.append(plan_fixed(scene, "rrt-star", seed=0, stop="budget", max_iterations=1500))
    request.getfixturevalue("slow_machine")
    slow = [plan_fixed(scene, name, seed=s) for s in range(3)]
    slow.append(plan_fixed(scene, "rrt-star", seed=0, stop="budget", max_iterations=1500))
    for a, b in zip(fast, slow, strict=True):
        assert a.status == b.status == Status.OK
        assert np.array_equal(a.path.waypoints, b.path.waypoints)
        assert (a.iterations, a.nodes, a.collision_checks) == (
            b.iterations,
            b.nodes,
            b.collision_checks,
        )
