"""One planner configuration against OMPL RRTConnect (exact peer), interleaved, per suite scene.

Usage::

    PYTHONPATH=$PWD python tools/front_probe.py rrt-connect [-p step=...] [--seeds 20]
        [--scenes env1,simple,threat,cube,corridor,map,spheres,moving,corridor3d] [--no-ompl]

For each scene and seed: one OMPL RRTConnect run (exact whole-edge ``MotionValidator``,
as in ``trajopt bench vs-ompl``), then one ``sampling.plan`` call with the given planner and
parameters (the scene's prepared problem).  Prints per scene the medians of OMPL's time to first
solution, ours, the ratio, our fixed per-call cost (call wall time minus ``time_to_first_s``),
iterations and nodes, and the successes.  No records are written: a quick before/after probe
of a parameter or code change (the committed figures come from ``tools/vs_ompl_time.py``).
``--no-ompl`` runs ours back to back (warm caches).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import sampling
from trajopt.bench import vs_ompl as V
from trajopt.bench.ompl_peer import ompl_plan

KEYS = ["env1", "simple", "threat", "cube", "corridor", "map", "spheres", "moving"]


def _benches(names: list[str]) -> list[tuple[str, V.Bench]]:
    out = []
    for k in names:
        if k == "env1":
            out.append((k, V.Bench(*V._builtin("paper000-env1"))))
        elif k == "simple":
            out.append((k, V.Bench(*V._builtin("paper001-3d-simple"))))
        elif k == "corridor3d":
            out.append((k, V.Bench(*V._builtin("paper001-3d-corridor"))))
    suite = dict(zip(KEYS[2:], V.suite_benches(), strict=True))
    out += [(k, suite[k]) for k in names if k in suite]
    return out


def _value(text: str) -> object:
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return {"true": True, "false": False, "none": None}.get(text.lower(), text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("planner")
    ap.add_argument("-p", action="append", default=[], help="planner parameter key=value")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--budget", type=float, default=2.0)
    ap.add_argument("--scenes", default=",".join(KEYS))
    ap.add_argument("--no-ompl", action="store_true")
    a = ap.parse_args()
    params = {k: _value(v) for k, v in (p.split("=", 1) for p in a.p)}
    print(f"{a.planner} {params} load {os.getloadavg()[0]:.2f}")
    print(
        "scene | OMPL ms | ours ms | ratio | fixed us | iters | nodes | ok | ours max ms | iters max"
    )
    for key, bench in _benches(a.scenes.split(",")):
        prob = bench.problem
        ompl_t: list[float] = []
        ours_t: list[float] = []
        fixed: list[float] = []
        its: list[int] = []
        nodes: list[int] = []
        ok = 0
        for run in (-1, *range(a.seeds)):  # -1: warm-up
            seed = 10_000 if run < 0 else run
            if not a.no_ompl:
                o = ompl_plan(
                    bench.peer_scene,
                    "RRTConnect",
                    seed=seed,
                    budget=a.budget,
                    problem=bench.peer_problem,
                )
            t0 = time.perf_counter()
            r = sampling.plan(
                bench.scene, a.planner, seed=seed, budget=a.budget, problem=prob, **params
            )
            call = time.perf_counter() - t0
            if run < 0:
                continue
            if not a.no_ompl:
                ot = o.get("time_to_first_s")
                ompl_t.append(ot if ot is not None else float("inf"))
            good = str(r.status) == "ok"
            ok += good
            ttf = r.time_to_first_s if good and r.time_to_first_s is not None else float("inf")
            ours_t.append(ttf)
            if good:
                fixed.append(call - ttf)
            its.append(r.iterations)
            nodes.append(r.nodes)
        mo = statistics.median(ompl_t) if ompl_t else float("nan")
        mu = statistics.median(ours_t)
        print(
            f"{key} | {mo * 1e3:.3f} | {mu * 1e3:.3f} | {mu / mo:.2f} | "
            f"{statistics.median(fixed) * 1e6 if fixed else float('nan'):.0f} | "
            f"{statistics.median(its):.0f} | {statistics.median(nodes):.0f} | {ok}/{a.seeds} | "
            f"{max(ours_t) * 1e3:.1f} | {max(its)}",
            flush=True,
        )
    print(f"load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
