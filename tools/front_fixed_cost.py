"""Where the fixed per-call cost of ``sampling.plan`` goes, with cold caches (issue 9).

Usage::

    PYTHONPATH=$PWD python tools/front_fixed_cost.py [planner] [--calls 60] [--fsync]

On the suite's 20 m cube (``trajopt.bench.vs_ompl.box_clutter(30)``), each measured call comes
right after an OMPL RRTConnect run (which evicts the caches, as in the interleaved suite), in
turn: a whole ``sampling.plan`` call (its ``time_to_first_s`` and the rest, "fixed"), the
planner function alone (its time to first and what it does after), and nothing (the timer).
Prints the medians in microseconds.  ``--fsync`` also writes and ``fsync`` s a line to a
temporary file after each OMPL run, as the suite did before every timed run until issue 9's
fourth round (the sync puts the process to sleep: a colder start).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import sampling
from sampling.registry import get_planner
from sampling.seeding import SeededStream
from trajopt.bench import vs_ompl as V
from trajopt.bench.ompl_peer import ompl_plan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("planner", nargs="?", default="rrt-connect")
    ap.add_argument("--calls", type=int, default=60)
    ap.add_argument("--fsync", action="store_true", help="an fsync'd write before each call")
    a = ap.parse_args()
    bench = V.Bench(V.box_clutter(30), "cube")
    prob = bench.problem
    spec = get_planner(a.planner)
    params = spec.resolve({})
    for s in (1, 2):  # compile / load, resolve the entry point
        sampling.plan(bench.scene, a.planner, seed=s, problem=prob)
    res: dict[str, list[float]] = {
        k: []
        for k in (
            "plan: time to first",
            "plan: fixed",
            "function: time to first",
            "function: after the first solution",
            "timer only",
        )
    }
    sync = tempfile.TemporaryFile() if a.fsync else None
    for seed in range(a.calls):
        ompl_plan(bench.peer_scene, "RRTConnect", seed=seed, budget=1, problem=bench.peer_problem)
        if sync is not None:
            sync.write(b"%d\n" % seed)
            sync.flush()
            os.fsync(sync.fileno())
        w = seed % 3
        if w == 0:
            t0 = time.perf_counter()
            r = sampling.plan(bench.scene, a.planner, seed=seed, problem=prob)
            c = time.perf_counter() - t0
            res["plan: time to first"].append(r.time_to_first_s)
            res["plan: fixed"].append(c - r.time_to_first_s)
        elif w == 1:
            rng = SeededStream(seed)
            t0 = time.perf_counter()
            out = spec.fn(prob, rng, 2.0, "first", params)
            c = time.perf_counter() - t0
            res["function: time to first"].append(out.time_to_first_s)
            res["function: after the first solution"].append(c - out.time_to_first_s)
        else:
            t0 = time.perf_counter()
            res["timer only"].append(time.perf_counter() - t0)
    for k, v in res.items():
        print(f"{k:38s} {statistics.median(v) * 1e6:7.1f} us")


if __name__ == "__main__":
    main()
