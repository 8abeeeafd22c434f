#!/usr/bin/env python
"""Figures of the heuristic smoothers (``bezier``, ``bspline``) on every built-in scene.

For each built-in scene and seed: plan with ``sat-rrt`` (ended by an iteration
limit, not by time), prune (``sampling.prune``, mode ``furthest``), then smooth
with each heuristic through :func:`trajopt.smooth`, which certifies the curve.
Printed as one Markdown table::

    PYTHONPATH=$PWD python tools/heuristics_table.py                  # seeds 0 1, 5 repeats
    PYTHONPATH=$PWD python tools/heuristics_table.py --seeds 0 --repeat 3 --json out.json

Columns: length of the curve / length of the pruned polyline, maximum
curvature (1/m) against ``1 / min_turn_radius``, maximum pitch (deg, 3D),
minimum clearance (m, the certificate's ``min_clearance``, to compare with the
scene's margin), the violated limits, the status, and the smoother's time:
median over ``--repeat`` runs of the CPU time (``time.process_time``) of the
whole :func:`trajopt.smooth` call -- the backend plus the
:func:`trajopt.certify` it runs on its own curve (the wrapper reuses that
certificate instead of certifying again).  One warm-up run on ``demo`` first
pays numba's compilation and is not counted.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from typing import Any

import numpy as np


def _pruned(scene: Any, seed: int, max_iterations: int) -> np.ndarray:
    import sampling

    res = sampling.plan(scene, "sat-rrt", seed=seed, budget=120.0, max_iterations=max_iterations)
    if res.path is None:
        raise SystemExit(f"{scene.name}: no path on seed {seed} ({res.status.value})")
    problem = sampling.Problem.from_scene(scene)
    return np.asarray(sampling.prune(res.path.waypoints, problem.checker, speed=problem.speed))


def _row(scene: Any, seed: int, method: str, w: np.ndarray, repeat: int) -> dict[str, Any]:
    import trajopt

    cpu = []
    res = None
    for _ in range(repeat):
        t0 = time.process_time()
        res = trajopt.smooth(w, scene, method)
        cpu.append(time.process_time() - t0)
    assert res is not None
    cert = res.certificate
    L0 = float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())
    r_min = scene.vehicle.min_turn_radius
    return {
        "scene": scene.name,
        "seed": seed,
        "method": method,
        "waypoints": len(w),
        "length_ratio": res.curve.length() / L0,
        "max_curvature": cert.max_curvature,
        "curvature_limit": None if r_min is None else 1.0 / r_min,
        "max_pitch_deg": cert.max_pitch_deg,
        "pitch_limit": scene.vehicle.max_pitch_deg if scene.dim == 3 else None,
        "min_clearance": cert.min_clearance,
        "margin": scene.margin,
        "violated": list(res.violated),
        "status": res.status.value,
        "backend_status": res.backend_status,
        "cpu_s_median": statistics.median(cpu),
        "wall_s_backend": res.time_s,
    }


def _fmt(x: Any, spec: str = ".4g") -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and not np.isfinite(x):
        return "inf"
    return format(x, spec)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--max-iterations", type=int, default=20_000)
    ap.add_argument("--scenes", nargs="*", default=None)
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    args = ap.parse_args(argv)

    import trajopt
    from trajopt.scenes import load_builtin, scene_names

    names = args.scenes or scene_names()
    rows = []
    warm = load_builtin("demo")
    wd = _pruned(warm, 0, args.max_iterations)
    for m in ("bezier", "bspline"):
        trajopt.smooth(wd, warm, m)
    for name in names:
        scene = load_builtin(name)
        for seed in args.seeds:
            w = _pruned(scene, seed, args.max_iterations)
            for method in ("bezier", "bspline"):
                rows.append(_row(scene, seed, method, w, args.repeat))
    head = (
        "| scene | seed | smoother | L / L_pruned | max curvature (limit) | max pitch (limit) "
        "| min clearance (margin) | violated | status | CPU s (median) |"
    )
    print(head)
    print("|" + "---|" * 10)
    for r in rows:
        print(
            f"| {r['scene']} | {r['seed']} | {r['method']} | {r['length_ratio']:.4f} "
            f"| {_fmt(r['max_curvature'])} ({_fmt(r['curvature_limit'])}) "
            f"| {_fmt(r['max_pitch_deg'], '.1f')} ({_fmt(r['pitch_limit'], 'g')}) "
            f"| {_fmt(r['min_clearance'])} ({_fmt(r['margin'], 'g')}) "
            f"| {', '.join(r['violated']) or '-'} | {r['status']} | {r['cpu_s_median']:.3f} |"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
