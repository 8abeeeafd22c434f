#!/usr/bin/env python
"""The ``casadi`` smoother alone on the bench's routes: ok count, CPU per path, IPOPT iterations.

Routes are those of ``trajopt bench smoothing`` (:func:`trajopt.bench.smoothing.route_record`:
sat-rrt, 2 s budget, first solution, pruned with the pitch limit), planned once and kept in
``--routes`` (JSON, one file for every scene).  Each route is smoothed once unrecorded (the
cached build, as the bench's warm-up) and then timed: process CPU and wall of
``trajopt.smooth(path, scene, "casadi")`` (backend + the wrapper's certificate, which reuses the
backend's), IPOPT iterations, rounds, ok.  Medians per scene.  No KTO here (see
``tools/bench_smoothing_subset.py`` for the ratios)::

    PYTHONPATH=$PWD python tools/casadi_scene_times.py --scenes demo paper001-3d-simple --seeds 20
    PYTHONPATH=$PWD python tools/casadi_scene_times.py --options '{"init": "osqp"}'

The summary line counts the initial guesses used (``info["init"]``: ``osqp``, ``polyline (osqp:
infeasible)``, ``osqp, then polyline``...).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time


def _routes(path: str, scenes: list[str], seeds: int) -> dict[str, dict[str, list]]:
    from trajopt.bench.smoothing import load_bench, route_record

    data: dict[str, dict[str, list]] = {}
    if os.path.exists(path):
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    changed = False
    for name in scenes:
        per = data.setdefault(name, {})
        bench = None
        for seed in range(seeds):
            if str(seed) in per:
                continue
            bench = bench or load_bench(name)
            rec = route_record(bench, "sat-rrt", seed, 2.0)
            per[str(seed)] = rec["path"]
            changed = True
    if changed:
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(data, fh)
    return data


def main() -> None:
    import numpy as np

    import trajopt
    from trajopt.bench.smoothing import ALL_SCENES, load_bench

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="*", default=list(ALL_SCENES))
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--routes", default="trajopt-out/casadi-routes.json")
    ap.add_argument("--options", default="{}", help="CasadiOptions as JSON")
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args()
    os.makedirs(os.path.dirname(args.routes) or ".", exist_ok=True)
    routes = _routes(args.routes, args.scenes, args.first_seed + args.seeds)
    options = json.loads(args.options)
    print(f"uptime: {os.popen('uptime').read().strip()}")
    for name in args.scenes:
        scene = load_bench(name).scene
        cpu, wall, its, oks, bad = [], [], [], 0, []
        inits: dict[str, int] = {}
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            path = routes[name].get(str(seed))
            if path is None:
                continue
            path = np.asarray(path, float)
            trajopt.smooth(path, scene, "casadi", **options)  # cached build
            c0, w0 = time.process_time(), time.perf_counter()
            res = trajopt.smooth(path, scene, "casadi", **options)
            cpu.append(time.process_time() - c0)
            wall.append(time.perf_counter() - w0)
            its.append(res.iterations)
            oks += bool(res.ok)
            init = str(res.info.get("init", "polyline"))
            inits[init] = inits.get(init, 0) + 1
            if not res.ok:
                bad.append((seed, str(res.status), res.message[:80]))
            if args.verbose:
                rounds = res.info.get("rounds", [])
                print(
                    f"  {name} seed {seed}: ok={res.ok} cpu={cpu[-1] * 1e3:.0f} ms "
                    f"it={res.iterations} rounds={[r['iterations'] for r in rounds]}"
                )
        print(
            f"{name}: ok {oks}/{len(cpu)}  CPU median {statistics.median(cpu) * 1e3:.0f} ms "
            f"(range {min(cpu) * 1e3:.0f}-{max(cpu) * 1e3:.0f})  wall median "
            f"{statistics.median(wall) * 1e3:.0f} ms  iterations median {statistics.median(its)}"
            f" (max {max(its)})  init {inits}"
        )
        for b in bad:
            print("   not ok:", *b)


if __name__ == "__main__":
    main()
