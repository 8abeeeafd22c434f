"""``improved-rrt-star`` pruned length at a budget: two parameter sets, interleaved seed by seed.

Usage::

    PYTHONPATH=$PWD python tools/front_bias_length.py [--seeds 10] [--budget 0.2]
        [-a bias=uniform-p0] [-b bias=decaying]

On the static scenes of ``trajopt bench vs-ompl``'s length rows (``paper000-env1``,
``paper001-3d-simple`` and the generated suite scenes without the moving one), each seed runs
configuration A then B (``stop="budget"``, the planner's default pruning and shortcuts).  Prints
per scene the median lengths, the ratio of the medians B / A, the median of the per-seed ratios
and the successes.  Wall-clock budgets: run it on a quiet machine, and compare the two columns
(interleaved), not absolute lengths across runs.
"""

from __future__ import annotations

import argparse
import os
import statistics

import sampling
from trajopt.bench import vs_ompl as V


def _params(items: list[str]) -> dict[str, object]:
    out: dict[str, object] = {}
    for it in items:
        k, v = it.split("=", 1)
        out[k] = {"true": True, "false": False}.get(v.lower(), v)
        try:
            out[k] = float(v) if "." in v else int(v)
        except ValueError:
            pass
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--budget", type=float, default=0.2)
    ap.add_argument("-a", action="append", default=[])
    ap.add_argument("-b", action="append", default=["bias=decaying"])
    a = ap.parse_args()
    pa, pb = _params(a.a), _params(a.b)
    print(f"A {pa}  B {pb}  budget {a.budget:g} s  load {os.getloadavg()[0]:.2f}")
    print("scene | A median | B median | B/A (medians) | B/A (per seed, median) | ok A / B")
    benches = [V.Bench(*V._builtin("paper000-env1")), V.Bench(*V._builtin("paper001-3d-simple"))]
    benches += [b for b in V.suite_benches() if not b.scene_has_movers]
    for bench in benches:
        prob = bench.problem
        la: list[float] = []
        lb: list[float] = []
        for seed in range(a.seeds):
            for params, out in ((pa, la), (pb, lb)):
                r = sampling.plan(
                    bench.scene,
                    "improved-rrt-star",
                    seed=seed,
                    budget=a.budget,
                    stop="budget",
                    problem=prob,
                    **params,
                )
                out.append(r.length if r.length is not None else float("inf"))
        ratios = [y / x for x, y in zip(la, lb, strict=True)]
        ma, mb = statistics.median(la), statistics.median(lb)
        print(
            f"{bench.label} | {ma:.2f} | {mb:.2f} | {mb / ma:.4f} | "
            f"{statistics.median(ratios):.4f} | "
            f"{sum(x < float('inf') for x in la)} / {sum(x < float('inf') for x in lb)}",
            flush=True,
        )
    print(f"load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
