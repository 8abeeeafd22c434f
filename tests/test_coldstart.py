"""A first run's compile helper (``trajopt.coldstart``): same results, same specialisations.

Two cold runs of the same plan in fresh processes, each from its own empty numba cache: one
with the helper process (the default), one without (``TRAJOPT_COLD_HELPER=0``, the serial
compile).  No timing is asserted (the figures are ``tools/cold_wall.py``'s); what is asserted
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
    from trajopt.world import kernels
    import sampling

    scene = load_builtin(sys.argv[1])
    out = plan_and_prune(scene, planner=sys.argv[2], seed=3, budget=5.0)
    problem = sampling.Problem.from_scene(scene)
    data = problem.checker.data
    sigs = {}
    for name in kernels.INTERNAL_KERNELS:
        disp = getattr(kernels, name)
        if disp.overloads:
            want = kernels.internal_signature(name, data)
            sigs[name] = [list(map(str, k)) == list(map(str, want)) for k in disp.overloads]
    again = coldstart.begin(problem.checker, scene, sys.argv[2], problem.speed)
    print(json.dumps({
        "raw": out.raw.tolist(),
        "pruned": out.pruned.tolist(),
        "sigs": sigs,
        "warm_helper": again is not None,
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
    cold = coldstart.ColdStart(pid, rfd)
    assert cold._channel.wait_for(b"s", 60.0) is False
    cold.planned(pruning=True)
    assert cold._channel.eof  # it saw the end of the pipe, not the 60 s timeout
