#!/usr/bin/env python
"""Figures of the ``osqp`` smoother on every built-in scene: certified seeds, length, curvature, time.

For each scene and seed: ``sat-rrt`` ended by 20,000 iterations (as the tests'
``plan_fixed``), ``sampling.prune`` at cruise speed, then
``trajopt.smooth(w, scene, "osqp", **options)``.  Prints one row per scene:
certified seeds, median and largest length relative to the pruned polyline,
largest certified curvature over the limit, and the median CPU time of a warm
call (``time.process_time``; the middle of 3 repeats per seed) split into the
backend's phases (``info["cpu_s"]``: corridors, QP build, solve, certificate)::

    PYTHONPATH=$PWD python tools/measure_osqp.py                 # 20 seeds, default options
    PYTHONPATH=$PWD python tools/measure_osqp.py --seeds 5 --scenes demo paper000-env1
    PYTHONPATH=$PWD python tools/measure_osqp.py --option corner_pieces=2 --option solver=\\"clarabel\\"

Timings are CPU seconds of this process, so they are less sensitive to other
load than wall time, but not immune to it: repeat and compare medians.
"""

from __future__ import annotations

import argparse
import ast
import time
import warnings

import numpy as np


def main() -> None:
    import sampling
    import trajopt
    from sampling.api import plan
    from trajopt.scenes import load_builtin, scene_names

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--scenes", nargs="*", default=None)
    ap.add_argument("--option", action="append", default=[], help="NAME=PYTHON_LITERAL")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    opts = {}
    for o in args.option:
        k, v = o.split("=", 1)
        opts[k] = ast.literal_eval(v)
    warnings.filterwarnings("ignore")
    print(
        f"{'scene':22s} {'ok':>6s} {'cps':>4s} {'L/L0 med':>8s} {'L/L0 max':>8s} "
        f"{'k/kmax':>7s} {'cpu ms':>7s} {'corr':>6s} {'build':>6s} {'solve':>6s} {'cert':>6s}"
    )
    for name in args.scenes or scene_names():
        sc = load_builtin(name)
        prob = sampling.Problem.from_scene(sc)
        kmax = 1.0 / sc.vehicle.min_turn_radius if sc.vehicle.min_turn_radius else np.inf
        ok, rel, kap, cps, tot, phases = 0, [], [], [], [], []
        for seed in range(args.seeds):
            res = plan(sc, "sat-rrt", seed=seed, budget=120.0, max_iterations=20_000)
            if res.path is None:
                continue
            w = sampling.prune(
                np.asarray(res.path.waypoints),
                prob.checker,
                speed=prob.speed,
                max_pitch_deg=sc.vehicle.max_pitch_deg,  # as the pipeline prunes
            )
            r = trajopt.smooth(w, sc, "osqp", **opts)
            if not r.ok:
                continue
            ok += 1
            poly = float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())
            rel.append(r.curve.length() / poly)
            kap.append(r.certificate.max_curvature / kmax)
            reps = []
            for _ in range(args.repeat):
                t = time.process_time()
                r = trajopt.smooth(w, sc, "osqp", **opts)
                reps.append((time.process_time() - t, dict(r.info["cpu_s"])))
            reps.sort(key=lambda z: z[0])
            tot.append(reps[len(reps) // 2][0])
            phases.append(reps[len(reps) // 2][1])
            cps.append(r.info["control_points"])
        if not ok:
            print(f"{name:22s} {ok:>3d}/{args.seeds:<2d}")
            continue
        med = {k: 1e3 * float(np.median([p[k] for p in phases])) for k in phases[0]}
        print(
            f"{name:22s} {ok:>3d}/{args.seeds:<2d} {np.median(cps):4.0f} {np.median(rel):8.4f} "
            f"{np.max(rel):8.4f} {np.max(kap):7.3f} {1e3 * np.median(tot):7.1f} "
            f"{med['corridors']:6.1f} {med['qp_build']:6.1f} {med['solve']:6.1f} "
            f"{med['certificate']:6.1f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
