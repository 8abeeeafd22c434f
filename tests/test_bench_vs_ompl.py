"""The OMPL peer, the resumable run records and the ``vs-ompl`` suite.

OMPL is installed by ``make test`` (the ``bench`` extra): its tests fail, never skip, without it.
OMPL runs end at their first solution or on an iteration limit (``max_iterations``); the wall
budget is only a cap against hangs, and no test asserts a wall-clock figure.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from trajopt.bench import records as rec_mod
from trajopt.bench.records import RunLog, json_safe
from trajopt.core.errors import BackendUnavailableError, InvalidParameterError

#: Wall-time cap (s) of one OMPL solve in these tests: a guard against hangs, never reached.
HANG_CAP_S = 60.0


def _tiny_scene():
    from trajopt.world.scene import scene_from_dict

    return scene_from_dict(
        {
            "version": 1,
            "name": "tiny-wall",
            "bounds": {"min": [0, 0, 0], "max": [10, 10, 10]},
            "start": [1, 1, 1],
            "goal": [9, 9, 9],
            "vehicle": {"radius": 0.3},
            "obstacles": [{"box": {"center": [5, 5, 5], "size": [1, 8, 8]}}],
        }
    )


# --------------------------------------------------------------------------- #
# ompl_plan
# --------------------------------------------------------------------------- #


@pytest.fixture(scope="module")
def tiny():
    from sampling.api import Problem

    scene = _tiny_scene()
    return scene, Problem.from_scene(scene)


def test_ompl_plan_rrtconnect_smoke(tiny):
    from trajopt.bench.ompl_peer import exact_check, ompl_plan

    scene, problem = tiny
    out = ompl_plan(
        scene, "RRTConnect", seed=0, budget=HANG_CAP_S, problem=problem, motion="discrete"
    )
    assert out["status"] == "ok"
    path = out["path"]
    assert path.shape[1] == 3 and len(path) >= 2
    np.testing.assert_allclose(path[0], scene.start)
    np.testing.assert_allclose(path[-1], scene.goal)
    straight = float(np.linalg.norm(scene.goal - scene.start))
    assert out["length"] >= straight - 1e-9
    assert out["time_to_first_s"] is not None and out["time_to_first_s"] > 0
    assert out["nodes"] >= 2 and out["validity_calls"] > 0
    assert out["step_m"] == pytest.approx(scene.inflation)
    assert out["exact_valid"] == (exact_check(problem.checker, path) == 0)
    # OMPL's discrete motion checks at step = rho bound the entry into the margin by the sagitta
    rho = scene.inflation
    assert out["min_clearance_m"] >= -(rho - math.sqrt(rho**2 - rho**2 / 4)) - 1e-9
    # the same seed gives the same path
    again = ompl_plan(
        scene, "RRTConnect", seed=0, budget=HANG_CAP_S, problem=problem, motion="discrete"
    )
    np.testing.assert_allclose(again["path"], path)
    # the two callbacks are the same test: the same decisions, the same path
    slow = ompl_plan(
        scene,
        "RRTConnect",
        seed=0,
        budget=HANG_CAP_S,
        problem=problem,
        callback="is_free",
        motion="discrete",
    )
    np.testing.assert_allclose(slow["path"], path)


def test_exact_peer_paths_pass_our_exact_check(tiny):
    """The strongest peer checks every edge with our exact segment test: its paths are exact."""
    from trajopt.bench.ompl_peer import exact_check, ompl_plan

    scene, problem = tiny
    for planner in ("RRTConnect", "RRTstar"):
        out = ompl_plan(scene, planner, seed=2, budget=HANG_CAP_S, problem=problem, motion="exact")
        assert out["status"] == "ok" and out["motion"] == "exact"
        assert out["motion_calls"] > 0
        assert out["exact_valid"] is True
        assert exact_check(problem.checker, out["path"]) == 0
    again = ompl_plan(scene, "RRTConnect", seed=2, budget=HANG_CAP_S, problem=problem)
    first = ompl_plan(scene, "RRTConnect", seed=2, budget=HANG_CAP_S, problem=problem)
    np.testing.assert_array_equal(again["path"], first["path"])
    with pytest.raises(InvalidParameterError, match="motion"):
        ompl_plan(scene, "RRTConnect", problem=problem, motion="sampled")


def test_ompl_plan_optimal_first_and_budget(tiny):
    from trajopt.bench.ompl_peer import ompl_plan

    scene, problem = tiny
    first = ompl_plan(scene, "RRTstar", seed=1, budget=HANG_CAP_S, stop="first", problem=problem)
    assert first["status"] == "ok"
    assert first["time_to_first_s"] is not None and first["time_to_first_s"] > 0
    # "budget" mode ended by the iteration limit: the same run on any machine (a solution
    # appears after about 200 iterations here)
    kw = {"stop": "budget", "simplify": True, "problem": problem, "max_iterations": 1000}
    full = ompl_plan(scene, "BITstar", seed=1, budget=HANG_CAP_S, **kw)
    assert full["status"] == "ok"
    assert full["time_to_first_s"] is None  # not observable through the bindings
    again = ompl_plan(scene, "BITstar", seed=1, budget=HANG_CAP_S, **kw)
    assert again["nodes"] == full["nodes"] and again["length"] == full["length"]
    assert full["length"] <= full["length_raw"] + 1e-9
    assert full["simplify_time_s"] is not None
    rho = scene.inflation
    assert full["min_clearance_m"] >= -(rho - math.sqrt(rho**2 - rho**2 / 4)) - 1e-9


def test_ompl_plan_rejects_bad_input(tiny):
    from trajopt.bench.ompl_peer import ompl_plan

    scene, problem = tiny
    with pytest.raises(InvalidParameterError, match="budget"):
        ompl_plan(scene, "RRTConnect", budget=-1.0, problem=problem)
    with pytest.raises(InvalidParameterError, match="stop"):
        ompl_plan(scene, "RRTConnect", stop="never", problem=problem)
    with pytest.raises(InvalidParameterError, match="step"):
        ompl_plan(scene, "RRTConnect", step=0.0, problem=problem)
    for bad in (0, -3, 2.5, True):
        with pytest.raises(InvalidParameterError, match="max_iterations"):
            ompl_plan(scene, "RRTConnect", problem=problem, max_iterations=bad)
    with pytest.raises(InvalidParameterError, match="callback"):
        ompl_plan(scene, "RRTConnect", callback="numpy", problem=problem)
    with pytest.raises(BackendUnavailableError, match="NoSuchPlanner"):
        ompl_plan(scene, "NoSuchPlanner", problem=problem)


def test_ompl_missing_says_how_to_install(monkeypatch):
    from trajopt.bench import ompl_peer

    monkeypatch.setitem(sys.modules, "ompl", None)  # makes `from ompl import ...` fail
    assert not ompl_peer.ompl_available()
    with pytest.raises(BackendUnavailableError, match=r"pip install 'trajopt-uav\[bench\]'"):
        ompl_peer.ompl_plan(_tiny_scene())


def test_sampled_clearance(tiny):
    from trajopt.bench.ompl_peer import sampled_clearance

    _, problem = tiny
    through = np.array([[1.0, 1.0, 1.0], [9.0, 9.0, 9.0]])  # straight through the wall
    assert sampled_clearance(problem.checker, through, 0.01) < -0.4
    around = np.array([[1.0, 1.0, 1.0], [1.0, 9.7, 9.7], [9.0, 9.0, 9.0]])  # over the wall edge
    # nearest approach to the wall's top edge (x = 5.5, y = z = 9) at t = 73.96 / 129.96 of
    # the last segment: distance sqrt((8t - 4.5)^2 + 2 (0.7 (1 - t))^2) = 0.4298, minus R = 0.3
    c = sampled_clearance(problem.checker, around, 0.01)
    assert c == pytest.approx(0.1298, abs=2e-3)


def test_motion_step_is_the_inflation_by_default():
    from trajopt.bench.ompl_peer import motion_step

    scene = _tiny_scene()
    extent = float(np.linalg.norm(scene.bounds_max - scene.bounds_min))
    step, frac = motion_step(scene, extent)
    assert step == pytest.approx(0.3)
    assert frac == pytest.approx(0.3 / extent)
    assert motion_step(scene, extent, step=0.1)[0] == pytest.approx(0.1)


# --------------------------------------------------------------------------- #
# RunLog: resumable JSON lines
# --------------------------------------------------------------------------- #


def _lines(path):
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def test_runlog_interrupt_and_resume_loses_nothing(tmp_path):
    path = tmp_path / "sub" / "runs.jsonl"
    keys = [f"k{i}" for i in range(6)]
    calls: list[str] = []

    def work(key, interrupt_at=None):
        def fn():
            if key == interrupt_at:
                raise KeyboardInterrupt
            calls.append(key)
            return {"value": int(key[1:]) ** 2}

        return fn

    log = RunLog(path)
    with pytest.raises(KeyboardInterrupt):
        for k in keys:
            log.run(k, work(k, interrupt_at="k3"))
    assert calls == ["k0", "k1", "k2"]
    assert [r["key"] for r in _lines(path)] == ["k0", "k1", "k2"]

    resumed = RunLog(path)
    assert len(resumed) == 3
    got = [resumed.run(k, work(k)) for k in keys]
    assert calls == ["k0", "k1", "k2", "k3", "k4", "k5"]  # nothing ran twice
    assert [g["value"] for g in got] == [i * i for i in range(6)]
    stored = _lines(path)
    assert sorted(r["key"] for r in stored) == keys  # no duplicates, none lost

    # a third pass runs nothing at all
    again = RunLog(path)
    for k in keys:
        again.run(k, work(k, interrupt_at=k))  # would raise if called
    assert len(_lines(path)) == 6


def test_runlog_deferred_sync_writes_at_once_and_syncs_once(tmp_path, monkeypatch):
    """Inside deferred_sync every record is in the file at once (a killed process loses
    nothing); the fsync comes once, at the end of the outermost block."""
    path = tmp_path / "runs.jsonl"
    synced: list[int] = []
    real = rec_mod.os.fsync
    monkeypatch.setattr(rec_mod.os, "fsync", lambda fd: (synced.append(fd), real(fd)))
    log = RunLog(path)
    with pytest.raises(KeyboardInterrupt), log.deferred_sync():
        with log.deferred_sync():  # nested: still deferred
            log.run("a", lambda: {"v": 1})
        log.run("b", lambda: {"v": 2})
        assert [r["key"] for r in _lines(path)] == ["a", "b"] and not synced
        assert len(RunLog(path)) == 2  # what a resumed run would read
        raise KeyboardInterrupt
    assert len(synced) == 1  # at the end, also when interrupted
    log.run("c", lambda: {"v": 3})  # outside: synced at once, as before
    assert len(synced) == 2 and len(RunLog(path)) == 3


def test_runlog_torn_last_line_and_duplicates(tmp_path):
    path = tmp_path / "runs.jsonl"
    log = RunLog(path)
    log.append({"key": "a", "x": 1})
    with open(path, "a") as fh:
        fh.write('{"key": "b", "x"')  # a writer killed mid-line
    log2 = RunLog(path)
    assert log2.skipped_lines == 1 and "a" in log2 and "b" not in log2
    log2.append({"key": "b", "x": 2})
    log2.append({"key": "b", "x": 3})  # duplicate: not written
    log3 = RunLog(path)
    assert log3.get("b")["x"] == 2 and len(log3) == 2
    assert log3.skipped_lines == 1
    with pytest.raises(ValueError, match="key"):
        log3.append({"x": 1})
    fresh = RunLog(path, fresh=True)
    assert len(fresh) == 0 and not path.exists()


def test_json_safe():
    out = json_safe(
        {
            "a": np.float64(1.5),
            "b": np.int64(2),
            "c": np.array([1, 2]),
            "d": math.inf,
            "e": np.bool_(True),
            "f": (np.nan, None, "s"),
        }
    )
    assert out == {"a": 1.5, "b": 2, "c": [1, 2], "d": None, "e": True, "f": [None, None, "s"]}
    json.dumps(out, allow_nan=False)


def test_default_path():
    p = rec_mod.default_path("vs-ompl", quick=True, root="/x")
    assert str(p) == "/x/trajopt-out/bench/vs-ompl-quick.jsonl"


# --------------------------------------------------------------------------- #
# The suite's runner and statistics
# --------------------------------------------------------------------------- #


def test_runner_resumes_per_seed(tmp_path, monkeypatch):
    from trajopt.bench import vs_ompl

    calls: list[int] = []

    def fake(bench, planner, seed, budget, stop):
        if seed == 2 and not calls.count(-1):
            calls.append(-1)
            raise KeyboardInterrupt
        calls.append(seed)
        return {"status": "ok", "time_to_first_s": 0.01 * (seed + 1), "nodes": 10 + seed}

    monkeypatch.setattr(vs_ompl, "ours_record", fake)
    monkeypatch.setattr(vs_ompl.Runner, "_warmup", lambda *a: None)
    bench = vs_ompl.Bench(_tiny_scene(), "tiny")
    path = tmp_path / "r.jsonl"
    with pytest.raises(KeyboardInterrupt):
        vs_ompl.Runner(RunLog(path), seeds=5).seeds_of(bench, "trajopt", "rrt", "first", 1.0)
    runner = vs_ompl.Runner(RunLog(path), seeds=5)
    recs = runner.seeds_of(bench, "trajopt", "rrt", "first", 1.0)
    assert [c for c in calls if c >= 0] == [0, 1, 2, 3, 4]
    assert runner.ran == 3 and runner.recalled == 2
    assert [r["nodes"] for r in recs] == [10, 11, 12, 13, 14]
    keys = [r["key"] for r in _lines(path)]
    assert len(keys) == len(set(keys)) == 5
    assert all(f"@{bench.fp}|" in k for k in keys)
    # another budget is another configuration
    other = vs_ompl.run_key(bench, "trajopt", "rrt", "first", 2.0, 0)
    assert other not in keys


def test_statistics_count_failures_as_inf():
    from trajopt.bench.vs_ompl import median_of, median_time, successes

    recs = [
        {"status": "ok", "time_to_first_s": 0.1, "nodes": 5},
        {"status": "timeout", "time_to_first_s": None, "nodes": 900},
        {"status": "ok", "time_to_first_s": 0.3, "nodes": 7},
    ]
    assert successes(recs) == 2
    assert median_time(recs) == pytest.approx(0.3)
    assert median_time(recs[1:2]) == math.inf
    assert median_of(recs, "nodes") == pytest.approx(6.0)


def test_generated_scenes_are_valid():
    from trajopt.bench import vs_ompl
    from trajopt.world.collision import CollisionChecker

    for scene in (
        vs_ompl.threat_field(),
        vs_ompl.box_clutter(),
        vs_ompl.corridor(),
        vs_ompl.scale_scene(200),
        vs_ompl.box_clutter(sealed_goal=True),
        vs_ompl.mixed_2d(),
        vs_ompl.sphere_field(),
        vs_ompl.moving_scene(),
        vs_ompl.frozen(vs_ompl.moving_scene())[0],
    ):
        ch = CollisionChecker.from_scene(scene)
        assert ch.is_free(scene.start) and ch.is_free(scene.goal), scene.name
    assert vs_ompl.frozen(vs_ompl.moving_scene())[1] > 0
    assert not any(ob.moving for ob in vs_ompl.frozen(vs_ompl.moving_scene())[0].obstacles)
    kinds = {type(ob).__name__ for ob in vs_ompl.mixed_2d().obstacles}
    assert kinds == {"Circle", "Rectangle", "Polygon"}
    sealed = vs_ompl.box_clutter(sealed_goal=True)
    ch = CollisionChecker.from_scene(sealed)
    # the goal is enclosed: no straight escape along any axis
    for axis in range(3):
        for sign in (-1.0, 1.0):
            far = np.array(sealed.goal, dtype=float)
            far[axis] += sign * 1.5
            far = np.clip(far, sealed.bounds_min, sealed.bounds_max)
            assert not ch.segment_free(sealed.goal, far)


def test_tiny_suite_end_to_end(tmp_path):
    """The whole suite at toy sizes: a table with every figure, then a full resume."""
    from trajopt.bench import vs_ompl

    st = vs_ompl.Settings(
        seeds=1,
        first_budget=0.5,
        ours_length_budget=0.1,
        ompl_length_budget=0.1,
        corridor_budget=0.3,
        scale_counts=(5, 40),
        memory_nodes=3000,
        suite_scenes=False,
        bit_budget=0.1,
        bit_seeds=1,
        corridor_first_budget=0.3,
    )
    path = tmp_path / "suite.jsonl"
    text = vs_ompl.run(records=path, settings=st)
    assert "| scene | measure |" in text
    for word in (
        "time to first solution",
        "path length",
        "successes within",
        "nodes at first",
        "scale:",
        "memory of",
        "exact edge MotionValidator",
        "discrete motion check, former peer",
        "OMPL BITstar 0.1 s + simplifyMax (exact peer, 1 seeds)",
        "improved-rrt-star (stop at first solution)",
    ):
        assert word in text, word
    n = len(_lines(path))
    assert n > 10
    text2 = vs_ompl.run(records=path, settings=st)
    assert len(_lines(path)) == n  # everything recalled, nothing added
    assert "0 runs measured now" in text2


@pytest.mark.slow
def test_quick_suite(tmp_path):
    from trajopt.bench import vs_ompl

    text = vs_ompl.run(quick=True, records=tmp_path / "q.jsonl")
    assert "trajopt bench vs-ompl (quick)" in text


@pytest.mark.parametrize("broken", ["paper000-env1", "paper001-3d-simple", "paper001-3d-corridor"])
def test_suite_fails_instead_of_measuring_a_stand_in(tmp_path, monkeypatch, capsys, broken):
    """A built-in scene that fails to load ends the suite with one line naming it (exit 2),
    before anything runs: no generated stand-in is measured in its place."""
    import trajopt.scenes
    from trajopt.bench import vs_ompl
    from trajopt.cli import main
    from trajopt.core.errors import SceneError, TrajoptError

    real = trajopt.scenes.load_builtin

    def load(name):
        if name == broken:
            raise SceneError("obstacles[3].box.size[0]", "must be > 0", -1, f"{name}.yaml")
        return real(name)

    def no_runs(*args, **kwargs):  # pragma: no cover - must not be reached
        raise AssertionError("a run was measured")

    monkeypatch.setattr(trajopt.scenes, "load_builtin", load)
    monkeypatch.setattr(vs_ompl, "ours_record", no_runs)
    monkeypatch.setattr(vs_ompl, "ompl_record", no_runs)
    for stand_in in ("threat_field", "box_clutter", "corridor"):
        monkeypatch.setattr(vs_ompl, stand_in, no_runs)
    path = tmp_path / "r.jsonl"
    with pytest.raises(TrajoptError) as info:
        vs_ompl.run(records=path, settings=vs_ompl.Settings(seeds=1))
    assert str(info.value) == (
        f"bench vs-ompl: built-in scene {broken!r} failed to load, nothing measured: "
        f"{broken}.yaml: obstacles[3].box.size[0]: must be > 0, got -1"
    )
    assert not path.exists() or not _lines(path)
    capsys.readouterr()
    monkeypatch.chdir(tmp_path)  # the default records file would go to ./trajopt-out
    assert main(["bench", "vs-ompl", "--quick"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert err == [f"trajopt: {info.value}"]
