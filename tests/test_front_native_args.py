"""Pre-unboxed arguments of the bidirectional chunk (``sampling.fastcall.NativeArgs``, issue 9).

The chunk reads its 71 arrays from one byte array instead of unboxing them per call; these
tests check that the compiled side sees exactly the arrays (shapes, strides, contents, writes
visible to Python), that a blob of the wrong size is refused, and that reused runs (grown
trees, rebuilt blobs) give the paths of fresh ones.  No timing is asserted.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from sampling import bidirectional as B
from sampling.api import Problem, plan
from sampling.fastcall import NativeArgs, load_native, native_size
from trajopt.core.status import Status
from trajopt.world.scene import scene_from_dict


@njit(_nrt=False)
def _probe(blob, tref):  # type: ignore[no-untyped-def]
    if blob.shape[0] != native_size(tref):
        return -1.0
    a, (b, c), d, e = load_native(blob, tref)
    a[1] += 10.0  # a write through the loaded array reaches the caller's
    c[0, 1, 1] = 5
    s = 0.0
    for i in range(b.shape[0]):
        s += b[i]
    return s + a.sum() + c.shape[2] + d.shape[0] + e.strides[0] + (1.0 if d.size == 0 else 0.0)


def test_load_native_sees_the_arrays() -> None:
    a = np.arange(4.0)
    base = np.arange(20.0)
    b = base[::3]  # strided view (layout "A")
    c = np.zeros((2, 3, 4), np.int64)
    d = np.empty(0)
    e = np.zeros(3, np.bool_)
    args = (a, (b, c), d, e)
    na = NativeArgs(args)
    got = _probe(na.blob, na.tref)
    assert got == pytest.approx(b.sum() + (0 + 11 + 2 + 3) + 4 + 0 + 1 + 1)
    assert a[1] == 11.0 and c[0, 1, 1] == 5
    assert _probe(na.blob[:-8], na.tref) == -1.0  # wrong size: refused
    with pytest.raises(TypeError, match="only tuples of numpy arrays"):
        NativeArgs((a, 1.0))


def _walls():  # type: ignore[no-untyped-def]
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


def test_chunk_refuses_a_blob_of_the_wrong_size() -> None:
    scene = _walls()
    problem = Problem.from_scene(scene)
    plan(scene, "rrt-connect", seed=0, budget=60.0, problem=problem, max_iterations=5000)
    run = problem.workspace["rrt-connect"]
    blob, tref = run.cargs
    assert B.bidir_chunk(blob[:-8], tref, 0, B.INIT_NONE, 0) == (0, B.BAD_ARGS)


def test_rebuilt_blob_after_growth_gives_fresh_paths() -> None:
    """A small first capacity makes the trees grow (new arrays, a new blob) within a run and
    between runs; each seed's path is the one of a fresh problem, run after run."""
    scene = _walls()
    problem = Problem.from_scene(scene)
    for seed in (3, 4, 3):
        a = plan(scene, "sat-rrt", seed=seed, budget=60.0, problem=problem, step=0.5)
        b = plan(scene, "sat-rrt", seed=seed, budget=60.0, step=0.5)
        assert a.status == b.status == Status.OK
        np.testing.assert_array_equal(a.path.waypoints, b.path.waypoints)
        assert (a.iterations, a.nodes) == (b.iterations, b.nodes)
    run = problem.workspace["sat-rrt"]
    assert run.ts.cap > 1024 or run.tg.cap > 1024  # the trees did grow
    assert run._native.args is run.args  # the blob describes the current arrays


def test_bidirectional_result_fields() -> None:
    """The counters the chunk reports (node counts, the path length as cost history) agree
    with the trees and the returned path."""
    scene = _walls()
    problem = Problem.from_scene(scene)
    for planner in ("rrt-connect", "sat-rrt", "birrt"):
        res = plan(scene, planner, seed=2, budget=60.0, problem=problem, max_iterations=5000)
        run = problem.workspace[planner]
        assert res.status == Status.OK
        assert res.nodes == run.ts.n + run.tg.n
        assert res.extra["nodes_start"] == run.ts.n and res.extra["nodes_goal"] == run.tg.n
        assert res.cost_history.shape == (1, 2) and res.cost_history.dtype == np.float64
        assert res.cost_history[0, 0] == res.time_to_first_s
        assert res.cost_history[0, 1] == pytest.approx(res.length, rel=1e-12)
        assert not res.path.waypoints.flags.writeable


def test_node_counts_when_a_run_ends_on_max_nodes() -> None:
    """No path exists: every run ends on ``max_nodes`` (right after the trees asked for room);
    the reported counts are the trees' own, for a reused problem as for a fresh one."""
    s = scene_from_dict(
        {
            "version": 1,
            "name": "blocked",
            "bounds": {"min": [0, 0], "max": [100, 100]},
            "start": [5, 5],
            "goal": [95, 95],
            "vehicle": {"radius": 0.5},
            "obstacles": [{"rectangle": {"center": [50, 50], "size": [6, 300]}}],
        }
    )
    for planner in ("rrt-connect", "sat-rrt"):
        problem = Problem.from_scene(s)
        for seed in (0, 1, 0):
            res = plan(s, planner, seed=seed, budget=60, problem=problem, step=1.0, max_nodes=2500)
            run = problem.workspace[planner]
            fresh = plan(s, planner, seed=seed, budget=60, step=1.0, max_nodes=2500)
            assert res.status != Status.OK
            assert res.nodes == run.ts.n + run.tg.n
            assert (res.nodes, res.iterations, res.message) == (
                fresh.nodes,
                fresh.iterations,
                fresh.message,
            )


def test_cached_types_are_numbas() -> None:
    """The type cache is keyed finely enough: each tuple gets exactly ``numba.typeof``'s type,
    also right after a tuple of the same shapes with other flags."""
    from numba import typeof

    base = np.arange(24.0).reshape(4, 6)
    ro = base.copy()
    ro.setflags(write=False)
    variants = [
        (base, np.zeros(3)),
        (np.asfortranarray(base), np.zeros(3)),
        (base[:, ::2], np.zeros(3)),
        (base[::-1], np.zeros(3)),
        (ro, np.zeros(3)),
        (base, np.zeros((0, 3))[:, 0]),
        (base, np.zeros(3, np.int32)),
    ]
    for args in variants + variants[::-1]:
        assert NativeArgs(args).tref == typeof(args)


def test_native_args_refuse_copies() -> None:
    import copy
    import pickle

    na = NativeArgs((np.arange(3.0),))
    with pytest.raises(TypeError, match="raw pointers"):
        copy.deepcopy(na)
    with pytest.raises(TypeError, match="raw pointers"):
        pickle.dumps(na)
