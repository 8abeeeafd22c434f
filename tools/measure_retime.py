"""Time trajopt.retime on ~20-control-point curves (median CPU and wall of repeated runs).

    PYTHONPATH=$PWD python tools/measure_retime.py [--repeat 30] [--solver native|seidel]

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


def per_axis_peer(curve, v_max: float, a_max: float) -> tuple[float, float, float]:
    """toppra as a user would call it: per-axis boxes |v_i| <= v_max, |a_i| <= a_max.

    Path: toppra's SplineInterpolator through 400 curve points over arc length;
    gridpoints toppra's default (1000 uniform ones where that fails; NaN when both do).  Returns (duration, max |v| / v_max, max |a| / a_max)
    over 20,000 samples of its trajectory.
    """
    import numpy as np
    import toppra
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    s = np.linspace(0.0, 1.0, 400)
    pts = curve(s)
    sig = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    path = toppra.SplineInterpolator(sig, pts)
    d = pts.shape[1]
    vel = constraint.JointVelocityConstraint(np.full(d, v_max))
    acc = constraint.JointAccelerationConstraint(np.full(d, a_max))
    traj = algo.TOPPRA([vel, acc], path, solver_wrapper="seidel").compute_trajectory(0, 0)
    if traj is None:  # toppra's automatic grid failed: a uniform one of 1000 points
        grid = np.linspace(0.0, sig[-1], 1000)
        inst = algo.TOPPRA([vel, acc], path, gridpoints=grid, solver_wrapper="seidel")
        traj = inst.compute_trajectory(0, 0)
    if traj is None:
        return float("nan"), float("nan"), float("nan")
    t = np.linspace(0.0, traj.duration, 20_000)
    v = np.linalg.norm(traj(t, 1), axis=1).max()
    a = np.linalg.norm(traj(t, 2), axis=1).max()
    return float(traj.duration), float(v / v_max), float(a / a_max)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument(
        "--points", type=int, default=17, help="polyline points -> about points + 3 control points"
    )
    ap.add_argument("--peer", action="store_true", help="also toppra with per-axis limits")
    ap.add_argument("--solver", default="native", help="stage solver: native (default), seidel")
    args = ap.parse_args()
    kw = {"solver": args.solver}
    if args.peer:
        print(
            "scene                 per-axis toppra: duration_s  max|v|/v_max  max|a|/a_max   ours: duration_s"
        )
        for name in sorted(PRUNED):
            scene = load_builtin(name)
            curve = BSplineCurve(dense_polyline(PRUNED[name], args.points), degree=3)
            v, a = scene.vehicle.max_speed, scene.vehicle.max_accel
            dur, rv, ra = per_axis_peer(curve, v, a)
            ours = trajopt.retime(curve, scene.vehicle).duration_s
            print(f"{name:21s} {dur:27.2f} {rv:13.3f} {ra:13.3f} {ours:17.2f}")
        return
    print(
        "scene                 ctrl  grid  dur_s    cpu_ms  wall_ms  cpu_nosample_ms  geometry/solve/check/sample ms"
    )
    for name in sorted(PRUNED):
        scene = load_builtin(name)
        curve = BSplineCurve(dense_polyline(PRUNED[name], args.points), degree=3)
        trajopt.retime(curve, scene.vehicle, **kw)  # warm: imports, caches
        cpu, wall, cpu_ns, phases = [], [], [], []
        for _ in range(args.repeat):
            c0, w0 = time.process_time(), time.perf_counter()
            res = trajopt.retime(curve, scene.vehicle, **kw)
            cpu.append(time.process_time() - c0)
            wall.append(time.perf_counter() - w0)
            phases.append(res.timings)
            c0 = time.process_time()
            trajopt.retime(curve, scene.vehicle, sample=False, **kw)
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
