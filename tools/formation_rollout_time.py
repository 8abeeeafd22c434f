#!/usr/bin/env python
"""Time the formation rollout on the benchmark flight (CPU and wall), nothing else.

The flight of ``trajopt bench formation`` (4 followers x 2,000 steps, dt
0.5 s), flown ``--repeat`` times after one warm-up run by
``fly_formation(..., certify=False)``; prints wall and CPU time of each run,
and the median CPU time of the steps that called osqp.  Run it from a
checkout to compare two versions in the same minutes::

    PYTHONPATH=. python tools/formation_rollout_time.py --repeat 2
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    from trajopt.bench.formation import DT, bench_scene
    from trajopt.formation import fly_formation

    sc, lead = bench_scene(args.steps)
    fly_formation(lead, sc, dt=DT, certify=False)  # imports, compiled code
    res = None
    for _ in range(args.repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        res = fly_formation(lead, sc, dt=DT, certify=False)
        print(
            f"wall {time.perf_counter() - w0:.2f} s  cpu {time.process_time() - c0:.2f} s  "
            f"slack steps {res.metrics['slack_steps']} of {res.metrics['steps']}"
        )
    assert res is not None
    m = res.metrics
    print(
        f"reduced QP solves {m.get('reduced_qp_solves')}, misses {m.get('reduced_qp_misses')}, "
        f"backup solves {m.get('backup_solves')}, repaired {m.get('repaired_steps')}, "
        f"fallback {m.get('fallback_steps')}"
    )
    called = np.concatenate([tr.iterations[1:] > 0 for tr in res.followers])
    cpu = getattr(res.followers[0], "solve_cpu_s", None)
    if cpu is not None:
        c = np.concatenate([tr.solve_cpu_s[1:] for tr in res.followers])[called]
        print(f"osqp steps {int(called.sum())}, CPU median {1e3 * np.median(c):.3f} ms")
    else:
        print(f"osqp steps {int(called.sum())}")


if __name__ == "__main__":
    main()
