"""Warm speed of the collision kernels and the pruner, and a digest of their outputs.

Usage::

    PYTHONPATH=$PWD python tools/kernel_warm.py [--scene paper001-3d-simple] [--n 20000] [--rounds 15]

On one built-in scene (its checker, ``CollisionChecker.from_scene``): ``--n`` random points and
random segments (seed 0, uniform in the bounds; segment length up to 10 % of the bounds
diagonal), then per query the CPU time (``time.process_time``, best of ``--rounds``) of

* ``segment`` -- ``checker.segment_free(a, b)`` (the exact swept-sphere kernel);
* ``point`` -- ``checker.is_free(points)``;
* ``distance`` -- ``checker.distance(points, gradient=True)``;
* ``prune`` -- ``sampling.prune`` of the sat-rrt paths of seeds 0-9 (per path).

and a SHA-256 digest of every output (booleans, distances, gradients, pruned waypoints): two
trees (or two compile settings) compute bit-identical results when their digests agree.  The
first round of each is a warm-up (compile or cache load excluded).
"""

from __future__ import annotations

import argparse
import hashlib
import time

import numpy as np

import sampling
from trajopt.scenes import load_builtin
from trajopt.world import CollisionChecker


def _best(fn, rounds: int) -> float:
    fn()
    best = float("inf")
    for _ in range(rounds):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="paper001-3d-simple")
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--rounds", type=int, default=15)
    ns = ap.parse_args()
    scene = load_builtin(ns.scene)
    checker = CollisionChecker.from_scene(scene)
    lo = np.asarray(scene.bounds_min, dtype=float)
    hi = np.asarray(scene.bounds_max, dtype=float)
    rng = np.random.default_rng(0)
    d = lo.shape[0]
    pts = lo + (hi - lo) * rng.random((ns.n, d))
    step = (rng.random((ns.n, d)) - 0.5) * 0.2 * float(np.linalg.norm(hi - lo))
    ends = np.clip(pts + step, lo, hi)
    h = hashlib.sha256()
    h.update(np.asarray(checker.segment_free(pts, ends)).tobytes())
    h.update(np.asarray(checker.is_free(pts)).tobytes())
    dist, grad = checker.distance(pts, gradient=True)
    h.update(np.asarray(dist).tobytes())
    h.update(np.asarray(grad).tobytes())
    problem = sampling.Problem.from_scene(scene)
    paths = [sampling.plan(scene, "sat-rrt", seed=s, problem=problem).path for s in range(10)]
    speed = float(scene.vehicle.cruise_speed)
    pitch = scene.vehicle.max_pitch_deg
    for p in paths:
        h.update(np.asarray(sampling.prune(p, checker, speed=speed, max_pitch_deg=pitch)).tobytes())

    def prune_all() -> None:
        for p in paths:
            sampling.prune(p, checker, speed=speed, max_pitch_deg=pitch)

    seg = _best(lambda: checker.segment_free(pts, ends), ns.rounds) / ns.n
    pt = _best(lambda: checker.is_free(pts), ns.rounds) / ns.n
    di = _best(lambda: checker.distance(pts, gradient=True), ns.rounds) / ns.n
    pr = _best(prune_all, ns.rounds) / len(paths)
    print(
        f"{ns.scene}: segment {seg * 1e9:6.0f} ns  point {pt * 1e9:6.0f} ns  "
        f"distance {di * 1e9:6.0f} ns  prune {pr * 1e6:7.1f} us/path  digest {h.hexdigest()[:16]}"
    )


if __name__ == "__main__":
    main()
