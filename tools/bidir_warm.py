"""Warm CPU per plan of the bidirectional planners, and a digest of their paths.

Usage::

    PYTHONPATH=$PWD python tools/bidir_warm.py [--rounds 3] [--paths 20]

For ``sat-rrt`` and ``rrt-connect`` on ``demo`` and ``paper001-3d-simple``: the CPU time
(process time) per ``sampling.plan(scene, planner, seed=s)`` over seeds 0-9, best of
``--rounds`` rounds (after one warm-up round, so the JIT compile / cache load is excluded), and
a SHA-256 digest of the waypoints (float64 bytes) of seeds ``0 .. --paths - 1``: two trees give
bit-identical paths when their digests agree.
"""

from __future__ import annotations

import argparse
import hashlib
import time

import numpy as np

import sampling
from trajopt.scenes import load_builtin

CASES = [(s, p) for s in ("demo", "paper001-3d-simple") for p in ("sat-rrt", "rrt-connect")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--paths", type=int, default=20)
    ns = ap.parse_args()
    for scene_name, planner in CASES:
        scene = load_builtin(scene_name)
        problem = sampling.Problem.from_scene(scene)
        h = hashlib.sha256()
        for s in range(ns.paths):
            r = sampling.plan(scene, planner, seed=s, problem=problem)
            h.update(np.ascontiguousarray(r.path.waypoints, dtype=np.float64).tobytes())
        best = float("inf")
        for _ in range(ns.rounds):
            t0 = time.process_time()
            for s in range(10):
                sampling.plan(scene, planner, seed=s, problem=problem)
            best = min(best, (time.process_time() - t0) / 10)
        print(
            f"{scene_name:20s} {planner:12s} {best * 1e3:7.3f} ms/plan  paths {h.hexdigest()[:16]}"
        )


if __name__ == "__main__":
    main()
