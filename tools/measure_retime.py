"""Time trajopt.retime on ~20-control-point curves (median CPU and wall of repeated runs).

    PYTHONPATH=$PWD python tools/measure_retime.py [--repeat 30]

Curves: cubic B-splines whose ~20 control points are the densified pruned
sat-rrt paths (seed 0) of the built-in scenes, as in tests/test_retime.py;
limits from each scene's vehicle.  Prints grid size, duration, the phases of
``TimedResult.timings`` and the totals with and without the result-file samples.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_retime import PRUNED, dense_polyline

import trajopt
from trajopt.core.curve import BSplineCurve
from trajopt.scenes import load_builtin


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument(
        "--points", type=int, default=17, help="polyline points -> about points + 3 control points"
    )
    args = ap.parse_args()
    print(
        "scene                 ctrl  grid  dur_s    cpu_ms  wall_ms  cpu_nosample_ms  geometry/solve/check/sample ms"
    )
    for name in sorted(PRUNED):
        scene = load_builtin(name)
        curve = BSplineCurve(dense_polyline(PRUNED[name], args.points), degree=3)
        trajopt.retime(curve, scene.vehicle)  # warm: imports, caches
        cpu, wall, cpu_ns, phases = [], [], [], []
        for _ in range(args.repeat):
            c0, w0 = time.process_time(), time.perf_counter()
            res = trajopt.retime(curve, scene.vehicle)
            cpu.append(time.process_time() - c0)
            wall.append(time.perf_counter() - w0)
            phases.append(res.timings)
            c0 = time.process_time()
            trajopt.retime(curve, scene.vehicle, sample=False)
            cpu_ns.append(time.process_time() - c0)
        ph = {k: 1e3 * statistics.median(p[k] for p in phases) for k in phases[0]}
        print(
            f"{name:21s} {curve.control_points.shape[0]:4d} {res.grid_points:5d} {res.duration_s:8.2f} "
            f"{1e3 * statistics.median(cpu):8.2f} {1e3 * statistics.median(wall):8.2f} "
            f"{1e3 * statistics.median(cpu_ns):15.2f}  "
            + "/".join(f"{ph[k]:.2f}" for k in ("geometry", "solve", "check", "sample"))
        )


if __name__ == "__main__":
    main()
