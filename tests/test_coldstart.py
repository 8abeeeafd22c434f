"""A first run's compile helper (``trajopt.coldstart``): same results, same specialisations.

Two cold runs of the same plan in fresh processes, each from its own empty numba cache: one
with the helper process and numba's pipeline shortcuts (``trajopt.world.fastcompile``; both the
default), one without either (``TRAJOPT_COLD_HELPER=0 TRAJOPT_FAST_COMPILE=0``: numba's own
serial compile).  No timing is asserted (the figures are ``tools/cold_wall.py``'s); what is asserted
holds however fast or slow the helper is: the paths are bit for bit the same, every internal
kernel the planner uses has one specialisation and it is the one
``kernels.internal_signature`` names (so the helper compiles exactly what the planner looks
up), and a warm process starts no helper.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

PROBE = textwrap.dedent(
    """
    import json, sys
    from trajopt import coldstart
    from trajopt.pipeline import plan_and_prune
    from trajopt.scenes import load_builtin
    from trajopt.world import fastcompile, kernels
    import sampling

    scene = load_builtin(sys.argv[1])
    # an iteration limit decides the run; the budget only guards against a hang
    out = plan_and_prune(
        scene, planner=sys.argv[2], seed=3, budget=600.0, params={"max_iterations": 20000}
    )
    problem = sampling.Problem.from_scene(scene)
    data = problem.checker.data
    sigs = {}
    for name in kernels.INTERNAL_KERNELS:
        disp = getattr(kernels, name)
        if disp.overloads:
            want = kernels.internal_signature(name, data)
            sigs[name] = [list(map(str, k)) == list(map(str, want)) for k in disp.overloads]
    from sampling import tree
    small = {
        name: [list(map(str, k)) == list(map(str, want)) for k in getattr(tree, name).overloads]
        for name, want in coldstart.small_signatures(problem.checker).items()
    }
    again = coldstart.begin(problem.checker, scene, sys.argv[2], problem.speed)
    print(json.dumps({
        "raw": out.raw.tolist(),
        "pruned": out.pruned.tolist(),
        "sigs": sigs,
        "warm_helper": again is not None,
        "fast": [fastcompile.installed_count, fastcompile._installed],
        "small": small,
    }))
    """
)


def _cold(tmp_path_factory: pytest.TempPathFactory, helper: str) -> dict:
    cache = tmp_path_factory.mktemp(f"numba-cache-{helper}")
    log = cache / "cold.log"
    env = dict(
        os.environ,
        NUMBA_CACHE_DIR=str(cache),
        TRAJOPT_COLD_HELPER=helper,
        TRAJOPT_COLD_LOG=str(log),
        # the serial run is numba's own pipeline too (trajopt.world.fastcompile off): the paths
        # compiled with the helper and the shortcuts must be those of the plain serial compile
        TRAJOPT_FAST_COMPILE=helper,
    )
    out = subprocess.run(
        [sys.executable, "-c", PROBE, "paper001-3d-simple", "sat-rrt"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=1800,
    )
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["log"] = log.read_text() if log.exists() else ""
    res["cache"] = str(cache)
    return res


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return _cold(tmp_path_factory, "0")


@pytest.fixture(scope="module")
def parallel(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return _cold(tmp_path_factory, "1")


def test_the_helper_ran(parallel: dict, serial: dict) -> None:
    assert "helper s" in parallel["log"] and "main fork" in parallel["log"], parallel["log"]
    assert serial["log"] == "", serial["log"]


def test_the_shortcuts_were_on_in_the_parallel_run_only(parallel: dict, serial: dict) -> None:
    # the shortcuts were installed for the first run only, and removed after it
    assert parallel["fast"] == [1, False] and serial["fast"] == [0, False]


def test_same_paths_bit_for_bit(parallel: dict, serial: dict) -> None:
    for key in ("raw", "pruned"):
        a, b = np.asarray(parallel[key]), np.asarray(serial[key])
        assert a.shape == b.shape and np.array_equal(a, b), key


@pytest.mark.parametrize("run", ["parallel", "serial"])
def test_one_specialisation_each_the_named_one(run: str, request: pytest.FixtureRequest) -> None:
    sigs = request.getfixturevalue(run)["sigs"]
    # the point and segment kernels are used by every planner
    assert {"_sdf", "_point_free", "_segment_core"} <= set(sigs), sigs
    assert all(v == [True] for v in sigs.values()), sigs


@pytest.mark.parametrize("run", ["parallel", "serial"])
def test_the_helpers_small_functions_are_the_planners(
    run: str, request: pytest.FixtureRequest
) -> None:
    """The tree's small functions the helper compiles first for the single-tree planners
    (``small_signatures``) are the very specialisations the chunks use (one each; checked here on
    the bidirectional chunk, which calls all of them), so a planner loads them."""
    res = request.getfixturevalue(run)
    assert all(v == [True] for v in res["small"].values()), res["small"]
    assert "small functions skipped" not in res["log"], res["log"]


def test_a_warm_process_starts_no_helper(parallel: dict) -> None:
    assert parallel["warm_helper"] is False


def test_a_dead_helper_is_not_waited_for() -> None:
    """A helper that exits without a word: every wait returns at once, nothing raises."""
    from trajopt import coldstart

    rfd, wfd = os.pipe()
    pid = os.fork()
    if pid == 0:
        os._exit(3)
    os.close(wfd)
    cold = coldstart.ColdStart(rfd)
    assert cold._channel.wait_for(b"s", 60.0) is False
    cold.planned(pruning=True)
    assert cold._channel.eof  # it saw the end of the pipe, not the timeout
    os.waitpid(pid, 0)


WARM = textwrap.dedent(
    """
    import sys
    from trajopt import coldstart
    from trajopt.scenes import load_builtin
    import sampling

    scene = load_builtin(sys.argv[1])
    problem = sampling.Problem.from_scene(scene)
    print(coldstart.begin(problem.checker, scene, sys.argv[2], problem.speed) is None)
    """
)


def test_a_fresh_process_on_a_warm_cache_starts_no_helper(parallel: dict) -> None:
    """The on-disk probe (not the in-memory one): a new process on the filled cache forks nothing."""
    log = os.path.join(parallel["cache"], "warm.log")
    env = dict(os.environ, NUMBA_CACHE_DIR=parallel["cache"], TRAJOPT_COLD_LOG=log)
    out = subprocess.run(
        [sys.executable, "-c", WARM, "paper001-3d-simple", "sat-rrt"],
        env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "True"
    assert not os.path.exists(log) or "main fork" not in open(log).read()


def test_the_lookups_found_the_helpers_kernels(parallel: dict) -> None:
    """Every wait of the main process ended in a cache hit (the helper compiled the very
    specialisation the planner looked up), never in a second compile."""
    lines = [ln for ln in parallel["log"].splitlines() if "after the wait" in ln]
    assert all(ln.endswith("hit") for ln in lines), parallel["log"]


def test_a_channel_reads_descriptors_above_1023() -> None:
    """poll, not select: a caller with many files open gets a pipe numbered >= 1024."""
    import resource

    from trajopt import coldstart

    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    target = 1100 if hard == resource.RLIM_INFINITY or hard > 1101 else hard - 1
    if soft <= target:
        resource.setrlimit(resource.RLIMIT_NOFILE, (target + 1, hard))
    rfd, wfd = os.pipe()
    try:
        high = os.dup2(rfd, target)
        os.write(wfd, b"sd")
        ch = coldstart._Channel(high)
        assert ch.wait_for(b"d", 5.0) is True
        ch.close()
    finally:
        os.close(rfd)
        os.close(wfd)
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


def test_the_helper_is_detached() -> None:
    """In the helper: the caller's signal handlers are gone, its files point at /dev/null."""
    import signal

    from trajopt import coldstart

    old = signal.signal(signal.SIGUSR1, lambda *a: None)
    held = open(__file__)  # a file of the caller's
    rfd, wfd = os.pipe()
    try:
        pid = os.fork()
        if pid == 0:
            try:
                coldstart._detach((wfd,))
                signal.alarm(0)
                res = {
                    "usr1_default": signal.getsignal(signal.SIGUSR1) == signal.SIG_DFL,
                    "held": os.readlink(f"/proc/self/fd/{held.fileno()}"),
                    "stdout": os.readlink("/proc/self/fd/1"),
                }
                os.write(wfd, json.dumps(res).encode())
            finally:
                os._exit(0)
        os.close(wfd)
        wfd = -1
        got = b""
        while chunk := os.read(rfd, 4096):
            got += chunk
        os.waitpid(pid, 0)
    finally:
        signal.signal(signal.SIGUSR1, old)
        held.close()
        os.close(rfd)
        if wfd >= 0:
            os.close(wfd)
    res = json.loads(got)
    assert res == {"usr1_default": True, "held": os.devnull, "stdout": os.devnull}, res


def test_no_zombie_is_left(monkeypatch: pytest.MonkeyPatch) -> None:
    """The helper is a grandchild (double fork): the caller has no child left to reap."""
    from trajopt import coldstart
    from trajopt.scenes import load_builtin

    def quick(checker, scene, speed, steps, mine, wfd, rfd):  # type: ignore[no-untyped-def]
        os.write(wfd, b"p")
        os._exit(0)

    monkeypatch.setattr(coldstart, "_helper", quick)
    scene = load_builtin("demo")
    fds = coldstart._fork_helper(None, scene, 1.0, (), ())
    assert fds is not None
    rfd, wfd2 = fds
    os.close(wfd2)
    ch = coldstart._Channel(rfd)
    assert ch.wait_for(b"p", 30.0)
    ch.close()
    with pytest.raises(ChildProcessError):
        os.waitpid(-1, os.WNOHANG)


def test_every_split_is_complete_and_disjoint() -> None:
    """Each planner kind's split names every step once, on one side, the narrow phase first;
    every step has a token and a dispatcher with the one signature the planners ask for (no
    compile here: the types only)."""
    import sampling
    from trajopt import coldstart
    from trajopt.scenes import load_builtin

    checker = sampling.Problem.from_scene(load_builtin("demo")).checker
    for kind, (mine, helper) in coldstart.SPLITS.items():
        assert not set(mine) & set(helper), kind
        assert "_segment_core" in helper and "_sdf" in mine + helper, kind
        assert mine[:1] == ("_sdf",), kind  # the chain's first link, this process's first
        for name in mine + helper:
            assert name in coldstart.TOKENS, name
            if name == "small":
                assert set(coldstart.small_signatures(checker)) and name not in mine, kind
                continue
            disp, sig = coldstart._dispatcher_and_signature(name, checker)
            assert hasattr(disp, "compile") and len(sig) > 0, name
    assert coldstart.split_for("no-such-planner") == coldstart.SPLITS["single"]
    assert coldstart.split_for("sat-rrt") == coldstart.SPLITS["bidirectional"]
    assert len(set(coldstart.TOKENS.values())) == len(coldstart.TOKENS)


def test_fastcompile_uninstall_gives_numba_its_pipeline_back() -> None:
    from numba.core import codegen
    from numba.core import inline_closurecall as icc

    from trajopt.world import fastcompile

    def current() -> tuple:
        return (icc.copy, icc.InlineWorker.inline_ir, codegen.CPUCodeLibrary._optimize_functions)

    before = current()
    try:
        assert fastcompile.install()
        assert all(a is not b for a, b in zip(current(), before, strict=True))
    finally:
        fastcompile.uninstall()
    assert all(a is b for a, b in zip(current(), before, strict=True))
    fastcompile.uninstall()  # idempotent


@pytest.mark.parametrize("value", ["0", "false", "OFF", "no"])
def test_fastcompile_switch(monkeypatch: pytest.MonkeyPatch, value: str) -> None:
    from trajopt.world import fastcompile

    monkeypatch.setenv(fastcompile.ENV_SWITCH, value)
    assert fastcompile.install() is False
    assert not fastcompile._installed
