#!/usr/bin/env python
"""``osqp`` + retime on the routes of a ``trajopt bench smoothing`` records file, against its KTO runs.

Reads the route and KTO records a bench run wrote (``--records``, JSON lines), then for
each route measures our side exactly as the bench does -- the registered backend called
directly (no certificate; CPU of the median of ``--repeat`` calls) plus ``trajopt.retime`` --
and judges it with the bench's own ``ours_record`` (certificate of the retimed trajectory).
Prints per scene: ok, median CPU ms (backend, retime, total), the backend's phases
(``info["cpu_s"]``), fallback rounds, and the median duration / length ratios against the
recorded KTO runs on the same route (the bench's same-route rule).  No Drake needed::

    PYTHONPATH=$PWD python tools/osqp_vs_kto_records.py --records trajopt-out/bench/smoothing.jsonl \\
        --scenes paper001-3d-simple paper001-3d-corridor paper001-2d-complex

``--option NAME=PYTHON_LITERAL`` passes smoother options (e.g. ``--option max_iterations=4``).
"""

from __future__ import annotations

import argparse
import ast
import json
import re
import time
import warnings
from typing import Any

import numpy as np


def main() -> None:
    from trajopt.bench.smoothing import hausdorff, load_bench, ours_record
    from trajopt.smoothing.problem import SmoothProblem
    from trajopt.smoothing.registry import get_smoother

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", required=True)
    ap.add_argument("--scenes", nargs="*", default=None)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--option", action="append", default=[], help="NAME=PYTHON_LITERAL")
    ap.add_argument("--verbose", action="store_true", help="one line per route")
    args = ap.parse_args()
    opts_kw: dict[str, Any] = {}
    for o in args.option:
        k, v = o.split("=", 1)
        opts_kw[k] = ast.literal_eval(v)
    warnings.filterwarnings("ignore")
    routes: dict[tuple[str, int], np.ndarray] = {}
    kto: dict[tuple[str, int], dict[str, Any]] = {}
    with open(args.records, encoding="utf-8") as fh:
        for line in fh:
            r = json.loads(line)
            seed = r.get("seed")
            if seed is None:  # KTO records carry the seed in their key only
                m = re.search(r"\|seed=(\d+)", str(r.get("key", "")))
                seed = int(m.group(1)) if m else None
            key = (r.get("scene"), seed)
            if r.get("kind") == "route" and r.get("path") is not None:
                routes[key] = np.asarray(r["path"], dtype=float)
            elif r.get("kind") == "kto":
                kto[key] = r
    scenes = args.scenes or sorted({s for s, _ in routes})
    spec = get_smoother("osqp")
    opts = spec.make_options(opts_kw)
    fn, _ = spec.load()
    import trajopt

    for name in scenes:
        bench = load_bench(name)
        sg = float(np.linalg.norm(np.subtract(bench.scene.goal, bench.scene.start)))
        tol = max(5.0 * bench.clearance, 0.05 * sg)
        seeds = [s for s in range(args.seeds) if (name, s) in routes]
        if not seeds:
            continue
        warm = SmoothProblem.from_path(routes[(name, seeds[0])], bench.scene)
        fn(warm, opts)  # warm-up (JIT), as the bench
        ok = 0
        cpu, back, ret, phases, fb, dr, lr = [], [], [], [], [], [], []
        for s in seeds:
            path = routes[(name, s)]
            prob = SmoothProblem.from_path(path, bench.scene)
            reps = []
            for _ in range(args.repeat):
                c0 = time.process_time()
                out = fn(prob, opts)
                reps.append((time.process_time() - c0, out))
            reps.sort(key=lambda z: z[0])
            bc, out = reps[len(reps) // 2]
            if opts_kw:
                res = trajopt.smooth(path, bench.scene, "osqp", **opts_kw)
                rec: dict[str, Any] = {"ok": False}
                if res.curve is not None:
                    c0 = time.process_time()
                    timed = trajopt.retime(res.curve, bench.scene.vehicle)
                    rec["retime_cpu_s"] = time.process_time() - c0
                    from trajopt.bench.smoothing import as_sampled, curve_samples, judge

                    rec["length"] = float(res.curve.length())
                    rec["route"] = curve_samples(res.curve)
                    if timed.trajectory is not None:
                        rec["duration"] = float(timed.trajectory.duration)
                        rec.update(judge(as_sampled(timed.trajectory), bench.scene))
            else:
                rec = ours_record(bench, "osqp", path)
            rc = float(rec.get("retime_cpu_s", 0.0))
            back.append(bc)
            ret.append(rc)
            cpu.append(bc + rc)
            phases.append(dict(out.info.get("cpu_s", {})))
            fb.append(int(out.info.get("fallback_rounds", 0)))
            ok += bool(rec.get("ok"))
            k = kto.get((name, s))
            pair = ""
            if (
                k
                and k.get("is_success")
                and rec.get("ok")
                and rec.get("route")
                and k.get("route")
                and hausdorff(rec["route"], k["route"]) <= tol
            ):
                dr.append(rec["duration"] / k["duration"])
                lr.append(rec["length"] / k["length"])
                pair = f" dur/KTO {dr[-1]:.3f} len/KTO {lr[-1]:.3f}"
            if args.verbose:
                print(
                    f"  {name} seed {s}: {out.status.value} ok={rec.get('ok')} "
                    f"cpu {1e3 * bc:.1f}+{1e3 * rc:.1f} ms rounds {out.iterations} "
                    f"fallback {fb[-1]} cps {out.info.get('control_points')}"
                    f" {out.info.get('rounds')}{pair}",
                    flush=True,
                )
        med = {
            key: round(1e3 * float(np.median([p.get(key, 0.0) for p in phases])), 1)
            for key in phases[0]
        }
        kc = [kto[(name, s)]["cpu_s"] for s in seeds if (name, s) in kto]
        kmed = float(np.median(kc)) if kc else float("nan")
        tot = float(np.median(cpu))
        print(
            f"{name}: ok {ok}/{len(seeds)}; CPU ms median total {1e3 * tot:.1f} "
            f"(backend {1e3 * np.median(back):.1f}, retime {1e3 * np.median(ret):.1f}); "
            f"KTO {1e3 * kmed:.0f} -> {kmed / tot:.2f}x; phases {med}; "
            f"fallback rounds {sum(fb)}; duration/KTO "
            f"{np.median(dr) if dr else float('nan'):.3f} length/KTO "
            f"{np.median(lr) if lr else float('nan'):.3f} (n={len(lr)})",
            flush=True,
        )


if __name__ == "__main__":
    main()
