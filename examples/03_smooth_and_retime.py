"""Smooth a pruned path with every available smoother, retime each curve, certify the trajectory.

Plan with SAT-RRT (ended by an iteration limit, fixed seed), prune greedily, then for every
smoother of ``trajopt.smoothing.available_smoothers()``:

1. ``trajopt.smooth`` -> status, length against the pruned polyline, maximum curvature against
   ``1 / min_turn_radius``, maximum pitch, minimum clearance (all from the curve's certificate,
   which bounds them for every s, not only at samples);
2. ``trajopt.retime`` of the curve (norm-limited TOPPRA, rest to rest) -> duration;
3. ``trajopt.certify(res.sampled, scene)`` of the retimed samples -> the verdict.

Run: python examples/03_smooth_and_retime.py [SCENE]   (default: demo)
"""

from __future__ import annotations

import sys

import numpy as np

import sampling
import trajopt
from trajopt.core.verdict import certificate_status
from trajopt.scenes import load_builtin
from trajopt.smoothing import available_smoothers


def _fmt(x: float | None, spec: str = ".4g") -> str:
    if x is None:
        return "-"
    return "inf" if not np.isfinite(x) else format(x, spec)


def main(scene_name: str = "demo") -> None:
    scene = load_builtin(scene_name)
    vehicle = scene.vehicle
    # max_iterations ends the run at the same point on every machine; the budget (s) is a cap
    plan = sampling.plan(scene, planner="sat-rrt", seed=0, budget=30.0, max_iterations=20_000)
    print(f"{scene.name}: plan status {plan.status}, {plan.nodes} nodes")
    if plan.path is None:
        return
    checker = trajopt.CollisionChecker.from_scene(scene)
    pruned = sampling.prune(plan.path.waypoints, checker, speed=vehicle.cruise_speed)
    poly_len = float(np.linalg.norm(np.diff(pruned, axis=0), axis=1).sum())
    print(f"pruned to {len(pruned)} waypoints, polyline length {poly_len:.1f} m")
    r_min = vehicle.min_turn_radius
    kappa_lim = None if r_min is None else 1.0 / r_min
    pitch_lim = vehicle.max_pitch_deg if scene.dim == 3 else None
    print(
        f"limits: curvature <= {_fmt(kappa_lim)} 1/m, pitch <= {_fmt(pitch_lim, 'g')} deg, "
        f"clearance >= {scene.margin} m, speed <= {vehicle.max_speed} m/s, "
        f"accel <= {vehicle.max_accel} m/s^2"
    )

    smoothers = available_smoothers()
    print("smoothers:", ", ".join(smoothers))
    rows = []
    for method in smoothers:
        res = trajopt.smooth(pruned, scene, method)
        print(f"\n[{method}] smooth: status {res.status} ({res.time_s * 1e3:.0f} ms)")
        if res.curve is None:
            print(f"  no curve: {res.message}")
            continue
        cert = res.certificate
        length = res.curve.length()
        print(
            f"  length {length:.1f} m = {length / poly_len:.4f} x polyline, "
            f"max_curvature {_fmt(cert.max_curvature)} (limit {_fmt(kappa_lim)}), "
            f"max_pitch_deg {_fmt(cert.max_pitch_deg, '.1f')} (limit {_fmt(pitch_lim, 'g')}), "
            f"min_clearance {cert.min_clearance:.3f} m (margin {scene.margin})"
        )
        if res.violated:
            print("  violated:", ", ".join(res.violated))
        timed = trajopt.retime(res.curve, vehicle)
        print(f"  retime: status {timed.status}, duration {_fmt(timed.duration_s, '.2f')} s")
        if timed.sampled is None:
            print(f"  no trajectory: {timed.message}")
            continue
        tcert = trajopt.certify(timed.sampled, scene)
        verdict = certificate_status(tcert.violation_details)
        print(
            f"  trajectory certificate: status {verdict}, max_speed {tcert.max_speed:.3f} m/s, "
            f"max_accel {tcert.max_accel:.3f} m/s^2, min_clearance {tcert.min_clearance:.3f} m"
        )
        for v in tcert.violations:
            print("    violation:", v)
        rows.append((method, res.status, length / poly_len, timed.duration_s, verdict))

    print("\nsmoother  smooth       L/L_poly  duration s  trajectory")
    for method, status, ratio, duration, verdict in rows:
        print(f"{method:9s} {status!s:12s} {ratio:8.4f}  {duration:10.2f}  {verdict}")


if __name__ == "__main__":
    main(*sys.argv[1:2])
