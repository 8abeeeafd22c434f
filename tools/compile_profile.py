"""Which numba functions a ``trajopt`` command compiles, and where the compile time goes.

Usage::

    python tools/compile_profile.py [--cache DIR] -- plan paper001-3d-simple --planner sat-rrt --smoother none
    python tools/compile_profile.py -- demo --out-dir /tmp/demo-out

Runs ``trajopt ARGS...`` in this process (``trajopt.cli.main``, as the console script does) with
``NUMBA_CACHE_DIR`` set to ``--cache`` (default: a fresh empty temporary directory, so everything
compiles) and prints, per compiled function (one row per specialisation):

* ``incl`` -- CPU time (this thread's) of its ``numba:compile`` event, nested compiles included;
* ``excl`` -- the same minus the nested compiles it triggered (its own cost);
* ``typing`` / ``lower`` -- numba's pass times (wall) of that compile: ``nopython_type_inference``
  minus the nested compiles it triggered; ``native_lowering``, which contains the LLVM
  optimisation and machine-code emission of the function's library (its callees' code, linked in,
  is optimised and emitted again there);
* ``llvm`` -- CPU time inside llvmlite's C library (parsing, optimisation, machine code) during
  this compile, nested compiles excluded; ``excl - llvm`` is numba's own Python work (typing,
  inlining, lowering to LLVM IR text);
* with ``--passes N``, for the N costliest: every numba pass of at least 20 ms (wall; e.g.
  ``inline_inlinables``, numba's IR inliner, and ``reconstruct_ssa``).

Then the process totals: CPU time, compile time (outermost events), number of compiles.  The
figures are the cold cost of one command; the process itself adds ``import numba`` and the
pipeline's own work.  The command's first run uses ``trajopt.world.fastcompile``'s shortcuts as
``trajopt`` does; ``TRAJOPT_FAST_COMPILE=0`` profiles numba's own pipeline.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", default=None, help="NUMBA_CACHE_DIR (default: a fresh empty one)")
    ap.add_argument("--top", type=int, default=40, help="rows printed")
    ap.add_argument(
        "--tree",
        action="store_true",
        help="also print the compiles in start order, nested, with their start (process CPU s)",
    )
    ap.add_argument(
        "--passes",
        type=int,
        default=0,
        metavar="N",
        help="also print numba's pass times (wall s, nested compiles included) of the N costliest",
    )
    ap.add_argument("args", nargs=argparse.REMAINDER, help="trajopt arguments after --")
    ns = ap.parse_args(argv)
    args = ns.args[1:] if ns.args[:1] == ["--"] else ns.args
    cache = ns.cache or tempfile.mkdtemp(prefix="numba-cold-")
    os.environ["NUMBA_CACHE_DIR"] = cache
    os.environ["TRAJOPT_CACHE_DIR"] = cache  # the hull cache empty too

    from numba.core import event

    stack: list[list] = []
    rows: list[dict] = []
    totals = {"compile": 0.0, "n": 0}
    order: list[tuple[int, float, int]] = []  # (depth, start CPU, index into rows once ended)
    pc0 = time.process_time()

    class _Compile(event.Listener):  # type: ignore[misc]
        def on_start(self, ev):
            order.append((len(stack), time.process_time() - pc0, -1))
            stack.append([time.thread_time(), 0.0, time.perf_counter(), 0.0, 0.0, len(order) - 1])

        def on_end(self, ev):
            t0, child, w0, child_wall, own_llvm, k = stack.pop()
            order[k] = (order[k][0], order[k][1], len(rows))
            dt = time.thread_time() - t0
            dw = time.perf_counter() - w0
            if stack:
                stack[-1][1] += dt
                stack[-1][3] += dw
            else:
                totals["compile"] += dt
            totals["n"] += 1
            disp = ev.data["dispatcher"]
            name = f"{disp.py_func.__module__}.{disp.py_func.__qualname__}"
            typing = lower = 0.0
            llvm = own_llvm
            passes: dict[str, float] = {}
            try:
                cres = disp.overloads[tuple(ev.data["args"])]
                md = cres.metadata or {}
                for key, times in md.get("pipeline_times", {}).get("nopython", {}).items():
                    passes[key.split("_", 1)[-1]] = times.run
                    if "nopython_type_inference" in key:
                        typing += times.run
                    elif "native_lowering" in key:
                        lower += times.run
                typing = max(0.0, typing - child_wall)  # nested compiles run inside typing
            except Exception:
                pass
            rows.append(
                {
                    "name": name,
                    "incl": dt,
                    "excl": dt - child,
                    "typing": typing,
                    "lower": lower,
                    "llvm": llvm,
                    "passes": passes,
                }
            )

    llvm_t = [0.0]

    class _Llvm(event.Listener):  # type: ignore[misc]
        def on_start(self, ev):
            llvm_t[0] = time.thread_time()

        def on_end(self, ev):
            if stack:
                stack[-1][4] += time.thread_time() - llvm_t[0]

    event.register("numba:compile", _Compile())
    event.register("numba:llvm_lock", _Llvm())
    from trajopt.cli import main as cli_main

    c0 = time.process_time()
    w0 = time.perf_counter()
    try:
        rc = cli_main(args)
    except SystemExit as exc:  # typer may exit
        rc = exc.code if isinstance(exc.code, int) else 1
    wall = time.perf_counter() - w0
    cpu = time.process_time() - c0
    if ns.tree:
        print(f"\n{'start':>7s}  {'compile (nested)':60s} {'incl':>7s} {'excl':>7s}")
        for depth, start, k in order:
            if k >= 0:
                r = rows[k]
                label = "  " * depth + r["name"].rsplit(".", 1)[-1]
                print(f"{start:7.2f}  {label[:60]:60s} {r['incl']:7.2f} {r['excl']:7.2f}")
    rows.sort(key=lambda r: -r["excl"])
    print(f"\n{'function':60s} {'incl':>7s} {'excl':>7s} {'typing':>7s} {'lower':>7s} {'llvm':>7s}")
    for r in rows[: ns.top]:
        print(
            f"{r['name'][-60:]:60s} {r['incl']:7.2f} {r['excl']:7.2f} {r['typing']:7.2f} "
            f"{r['lower']:7.2f} {r['llvm']:7.2f}"
        )
    for r in rows[: ns.passes]:
        print(f"\nnumba passes of {r['name']} (wall s, nested compiles included):")
        for key, t in r["passes"].items():
            if t >= 0.02:
                print(f"  {key:50s} {t:7.2f}")
    ru = resource.getrusage(resource.RUSAGE_SELF)
    print(
        f"\nrc {rc}; command wall {wall:.1f} s, CPU {cpu:.1f} s; compile CPU {totals['compile']:.1f} s "
        f"over {totals['n']} compiles; peak RSS {ru.ru_maxrss / 1024:.0f} MB; "
        f"load average {os.getloadavg()[0]:.2f}; cache {cache}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
