"""Issue 9's front-end helpers: compiled SplitMix64 seeding, the parameter cache, the fast
result construction of ``sampling.plan`` and the partial shortcuts (``sampling.shortcut``).

No timing is asserted (timings belong to ``trajopt bench vs-ompl``): each test checks that a
fast path gives exactly what the slow, reference path gives.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst
from pathcheck import certify_path, plan_fixed, scene_moving

from sampling import seeding
from sampling.api import PlanResult, plan
from sampling.registry import get_planner
from sampling.shortcut import densify, shorten
from trajopt.core.errors import InvalidParameterError
from trajopt.core.path import Path
from trajopt.core.status import Status
from trajopt.world.collision import CollisionChecker
from trajopt.world.scene import scene_from_dict


@given(hst.integers(min_value=0, max_value=2**80), hst.integers(min_value=1, max_value=9))
@settings(max_examples=200, deadline=None)
def test_compiled_splitmix_is_the_reference(seed: int, n: int) -> None:
    seeding.warm()
    s = seeding.SeededStream(seed)
    got = np.concatenate([s.words(n), s.words(3)])
    ref, state = seeding.splitmix64_words(seed, n + 3)
    assert got.dtype == np.uint64 and got.tolist() == list(ref)
    assert s._state == state


def test_resolve_cache_keeps_validation_by_type() -> None:
    spec = get_planner("improved-rrt-star")
    assert spec.resolve({"prune": True})["prune"] is True
    with pytest.raises(InvalidParameterError, match="true or false"):
        spec.resolve({"prune": 1})  # 1 == True, but not a boolean
    with pytest.raises(InvalidParameterError, match="true or false"):
        spec.resolve({"prune": 1})  # a failure is never cached
    a = spec.resolve({"step": 2})
    a["step"] = -1.0  # the caller's copy
    assert spec.resolve({"step": 2})["step"] == 2.0
    assert spec.resolve({"max_iterations": 3.0})["max_iterations"] == 3
    with pytest.raises(InvalidParameterError, match="integer"):
        spec.resolve({"max_iterations": 3.5})
    assert spec.resolve({}) == spec._resolve({})


def _open_scene():
    return scene_from_dict(
        {
            "version": 1,
            "name": "two-walls",
            "bounds": {"min": [0, 0], "max": [100, 100]},
            "start": [5, 5],
            "goal": [95, 95],
            "vehicle": {"radius": 0.5},
            "obstacles": [
                {"rectangle": {"center": [35, 40], "size": [6, 70]}},
                {"rectangle": {"center": [65, 60], "size": [6, 70]}},
            ],
        }
    )


def test_plan_result_is_what_the_constructors_build() -> None:
    scene = _open_scene()
    res = plan_fixed(scene, "rrt-connect", seed=4)
    assert isinstance(res, PlanResult) and isinstance(res.path, Path)
    again = PlanResult(**{f.name: getattr(res, f.name) for f in dataclasses.fields(PlanResult)})
    assert vars(again).keys() == vars(res).keys()
    for name in vars(res):
        assert getattr(again, name) is getattr(res, name)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.seed = 3  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.path.planner = "x"  # type: ignore[misc]
    assert not res.path.waypoints.flags.writeable
    ref = Path(res.path.waypoints, planner="rrt-connect", seed=4, info=res.path.info)
    assert vars(ref).keys() == vars(res.path).keys()
    np.testing.assert_array_equal(ref.waypoints, res.path.waypoints)
    assert (ref.planner, ref.seed, ref.info) == (res.path.planner, res.path.seed, res.path.info)
    assert res.cost_history.shape == (1, 2)
    # the same seed, the same path (the compiled seeding included)
    again_path = plan_fixed(scene, "rrt-connect", seed=4).path.waypoints
    np.testing.assert_array_equal(again_path, res.path.waypoints)
    fail = plan(scene, "rrt", seed=0, budget=60.0, max_iterations=1)
    assert fail.path is None and fail.cost_history.shape == (0, 2)


def test_densify_keeps_shape_and_timing() -> None:
    w = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 10.0]])
    d = densify(w, 4)
    assert d.shape == (9, 2)
    np.testing.assert_allclose(d[::4], w)
    seg = np.linalg.norm(np.diff(d, axis=0), axis=1)
    np.testing.assert_allclose(seg, [1.25] * 4 + [1.5] * 4)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_shorten_is_free_shorter_and_deterministic(seed: int) -> None:
    scene = _open_scene()
    checker = CollisionChecker.from_scene(scene)
    raw = plan_fixed(scene, "improved-rrt-star", seed=seed, shortcut=False)
    w = raw.path.waypoints
    s = shorten(w, checker)
    length = lambda x: float(np.linalg.norm(np.diff(x, axis=0), axis=1).sum())  # noqa: E731
    assert length(s) <= length(w) + 1e-12
    np.testing.assert_array_equal(s[0], w[0])
    np.testing.assert_array_equal(s[-1], w[-1])
    certify_path(scene, s)
    np.testing.assert_array_equal(shorten(w, checker), s)
    full = plan_fixed(scene, "improved-rrt-star", seed=seed)
    np.testing.assert_allclose(full.path.waypoints, s)


def test_shorten_with_movers_is_free_at_its_times() -> None:
    scene = scene_moving()
    for seed in range(3):
        res = plan_fixed(scene, "improved-rrt-star", seed=seed)
        assert res.length <= res.extra["unpruned_length"] + 1e-9
        certify_path(scene, res.path.waypoints)


def test_bound_chunk_calls_the_same_overload() -> None:
    from numba import njit

    from sampling.fastcall import BoundChunk

    @njit
    def add_into(a, k, out):  # type: ignore[no-untyped-def]
        for i in range(a.shape[0]):
            out[i] = a[i] + k
        return out.sum()

    call = BoundChunk(add_into)
    a, out = np.arange(4.0), np.empty(4)
    assert call(a, 2, out) == add_into(a, 2, np.empty(4)) == 14.0  # via the dispatcher
    assert call._call is not add_into  # then the entry point
    assert call(a, 3, out) == 18.0
    np.testing.assert_array_equal(out, a + 3)
    plain = BoundChunk(lambda x: x + 1)  # not a numba function: stays the callable itself
    assert plain(1) == 2 and plain(2) == 3


def test_bound_chunk_falls_back_on_another_argument_type() -> None:
    """A float where the bound overload has an int, a list where it has an array: the dispatcher."""
    from numba import njit

    from sampling.fastcall import BoundChunk

    @njit
    def scaled_sum(a, k):  # type: ignore[no-untyped-def]
        return a.sum() * k

    call = BoundChunk(scaled_sum)
    a = np.arange(4.0)
    assert call(a, 2) == 12.0  # binds the (float64[::1], int64) overload
    assert call._call is not scaled_sum
    assert call(a, 2.5) == 15.0  # not truncated to 2
    assert call(a, 3) == 18.0


def test_tree_arrays_keep_their_layout_when_they_grow() -> None:
    """BoundChunk's promise: the trees' arrays keep dtype, ndim and C order across growth."""
    from sampling.tree import Tree

    tree = Tree(3, np.zeros(3), np.ones(3), cap=4, max_nodes=10_000)
    before = [(x.dtype, x.ndim, x.flags.c_contiguous) for x in tree.arrays]
    cap = tree.arrays.pos.shape[0]
    assert tree.reserve(64) >= 64
    assert tree.arrays.pos.shape[0] > cap  # it grew: new arrays
    after = [(x.dtype, x.ndim, x.flags.c_contiguous) for x in tree.arrays]
    assert before == after


def test_reused_problem_gives_fresh_results() -> None:
    from sampling.api import Problem

    scene = _open_scene()
    problem = Problem.from_scene(scene)
    for planner in ("rrt-connect", "sat-rrt", "birrt"):
        for seed in (0, 5, 0):
            a = plan(scene, planner, seed=seed, budget=60.0, problem=problem, max_iterations=5000)
            b = plan(scene, planner, seed=seed, budget=60.0, max_iterations=5000)
            np.testing.assert_array_equal(a.path.waypoints, b.path.waypoints)
            assert (a.iterations, a.nodes) == (b.iterations, b.nodes)


def test_compiled_seeding_of_a_run_is_rng_state() -> None:
    # the chunk seeds its xoshiro state itself (INIT_SEED): the words rng_state takes
    from sampling.tree import rng_state, seed_state_nb

    seeding.warm()
    for seed in (0, 1, 7, 12345, 2**40 + 3, 2**63 - 1):
        got = np.zeros(4, np.uint64)
        seed_state_nb(seed, got)
        assert got.tolist() == rng_state(seeding.SeededStream(seed)).tolist()


def test_rrt_connect_default_step_is_ompl_range() -> None:
    scene = _open_scene()
    res = plan(scene, "rrt-connect", seed=3, budget=60.0, max_iterations=5000)
    assert res.status == Status.OK
    assert res.extra["step"] == pytest.approx(0.2 * np.hypot(100.0, 100.0))
    seg = np.linalg.norm(np.diff(res.path.waypoints, axis=0), axis=1)
    assert seg.max() <= res.extra["step"] + 1e-9
    certify_path(scene, res.path.waypoints)


def test_retry_step_keeps_edges_within_the_step_and_is_used() -> None:
    scene = _open_scene()
    retried = 0
    for seed in range(5):
        res = plan(
            scene, "rrt-connect", seed=seed, budget=60.0, max_iterations=5000, retry_step=5.0
        )
        assert res.status == Status.OK and res.extra["retry_step"] == 5.0
        seg = np.linalg.norm(np.diff(res.path.waypoints, axis=0), axis=1)
        assert seg.max() <= res.extra["step"] + 1e-9
        certify_path(scene, res.path.waypoints)
        retried += res.extra["retried_steps"]
    assert retried > 0  # blocked long steps next to the walls were retried
    off = plan(scene, "rrt-connect", seed=0, budget=60.0, max_iterations=5000)
    assert "retried_steps" not in off.extra


def test_bench_key_names_planner_parameters(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from trajopt.bench import vs_ompl as V
    from trajopt.bench.records import RunLog

    runner = V.Runner(RunLog(tmp_path / "r.jsonl"), 1)
    bench = V.Bench(_open_scene(), "two walls")
    a = runner._key(bench, "trajopt", "rrt-connect", "first", 1.0, False, "", 0)
    b = runner._key(bench, "trajopt", "rrt-connect", "first", 1.0, False, "", 0, (("step", 7.0),))
    assert a != b and "params=step=7.0" in b


def test_grown_trees_give_fresh_results() -> None:
    """After a run that grew the trees (another grid resolution), a seed gives the fresh
    problem's path: nearest-node ties go to the lowest index in the grid scan as in the
    linear one (sat-rrt seed 19 after seed 0 in the corridor used to differ)."""
    from sampling.api import Problem
    from trajopt.scenes import load_builtin

    scene = load_builtin("paper001-3d-corridor")
    reused = Problem.from_scene(scene)
    for seed in (0, 19):
        a = plan(scene, "sat-rrt", seed=seed, budget=60.0, problem=reused, max_iterations=20000)
    b = plan(scene, "sat-rrt", seed=19, budget=60.0, max_iterations=20000)
    assert a.status == b.status == Status.OK
    np.testing.assert_array_equal(a.path.waypoints, b.path.waypoints)
    assert (a.iterations, a.nodes) == (b.iterations, b.nodes)


def test_a_copied_problem_plans_its_own_query() -> None:
    """A run binds its problem's start, goal and checker: a replaced or copied problem never
    plans the original's query (it used to return the original's path, even another scene's)."""
    import copy
    import dataclasses

    from sampling.api import Problem

    scene = _open_scene()
    p1 = Problem.from_scene(scene)
    plan(scene, "rrt-connect", seed=0, budget=60.0, problem=p1, max_iterations=5000)
    moved = dataclasses.replace(p1, start=p1.start + np.array([10.0, 0.0]))
    assert moved.workspace == {} and moved.workspace is not p1.workspace
    res = plan(scene, "rrt-connect", seed=0, budget=60.0, problem=moved, max_iterations=5000)
    np.testing.assert_array_equal(res.path.waypoints[0], moved.start)
    twin = copy.copy(p1)  # shares the workspace dict: the run is rebuilt for it
    twin_res = plan(scene, "rrt-connect", seed=1, budget=60.0, problem=twin, max_iterations=5000)
    fresh = plan(scene, "rrt-connect", seed=1, budget=60.0, max_iterations=5000)
    np.testing.assert_array_equal(twin_res.path.waypoints, fresh.path.waypoints)


def test_small_room_draws_the_stream_once() -> None:
    """With a numpy Generator (the planner function's own rng argument), a max_nodes small
    enough for the reserving loop gives the same path as a large one (the stream's words
    were drawn twice there)."""
    from sampling.api import Problem

    scene = _open_scene()
    spec = get_planner("rrt-connect")
    paths = []
    for max_nodes in (200_000, 400):
        problem = Problem.from_scene(scene)
        params = spec.resolve({"max_iterations": 5000, "max_nodes": max_nodes})
        out = spec.fn(problem, np.random.default_rng(3), 60.0, "first", params)
        assert out.waypoints is not None and out.nodes < 400
        paths.append(out.waypoints)
    np.testing.assert_array_equal(paths[0], paths[1])
