"""Cold first runs with and without the compile helper (``trajopt.coldstart``): wall, CPU, estimate.

Usage::

    PYTHONPATH=$PWD python tools/cold_wall.py [--repeat 2] [--modes 1 0] -- plan paper001-3d-simple --planner sat-rrt --smoother none --out /tmp/o.json
    PYTHONPATH=$PWD python tools/cold_wall.py -- demo --out-dir /tmp/demo-out

Each run is ``trajopt ARGS...`` in a fresh process (``trajopt.cli.main``, as the console script)
from its own empty ``NUMBA_CACHE_DIR`` (and hull cache, ``TRAJOPT_CACHE_DIR``), with ``TRAJOPT_COLD_HELPER`` set to each of ``--modes``
in turn (``1``: helper on, the default of the code; ``0``: off, the serial compile), the modes
alternating so that both see the same load.  Printed per run: **wall** (spawn to exit),
**main CPU** (user + system of the command's process alone, ``RUSAGE_SELF`` at its exit), **helper CPU** (its own
report, ``TRAJOPT_COLD_LOG``), the time the main process **waited** for the helper, the load
average, and an **estimate of the wall time on an otherwise idle 2-core machine**:

    est = main CPU + the waits replayed on CPU clocks,

where each wait of the main process for a helper step is replaced by
``max(0, fork + helper CPU at that step - main CPU at the request - waits so far)``: both
processes advance one CPU second per second on their own core, and the main process is not
otherwise idle (no I/O to speak of).  On a shared machine the measured wall is inflated by the
other jobs; the estimate and the CPU columns are the comparable figures.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time

#: The command's process; at exit it logs its own CPU time (``RUSAGE_SELF``: ``os.wait4``'s figure
#: would include the helper's once the command has reaped it).
CHILD = """
import atexit, os, resource, sys

def _self_cpu():
    ru = resource.getrusage(resource.RUSAGE_SELF)
    with open(os.environ["TRAJOPT_COLD_LOG"], "a") as f:
        f.write(f"{os.getpid()} self cpu {ru.ru_utime + ru.ru_stime:.3f}\\n")

atexit.register(_self_cpu)
from trajopt.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _estimate(log: str, main_cpu: float) -> tuple[float, float, float]:
    """(estimated idle 2-core wall, helper CPU, measured wait) from one run's log."""
    fork = 0.0
    main_pid = None
    helper: dict[str, float] = {}
    waits: list[tuple[str, float]] = []
    waited = 0.0
    for line in log.splitlines():
        pid, _, rest = line.partition(" ")
        if m := re.match(r"main fork at ([\d.]+)", rest):
            fork, main_pid = float(m.group(1)), pid
        elif m := re.match(r"helper (\w) at ([\d.]+)", rest):
            helper[m.group(1)] = float(m.group(2))
        elif (m := re.match(r"wait (\w) at ([\d.]+) s CPU: ([\d.]+) s", rest)) and pid == main_pid:
            waits.append((m.group(1), float(m.group(2))))
            waited += float(m.group(3))
    extra = 0.0
    for token, at in waits:
        if token in helper:
            extra += max(0.0, fork + helper[token] - (at + extra))
    return main_cpu + extra, max(helper.values(), default=0.0), waited


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--modes", nargs="+", default=["1", "0"], help="TRAJOPT_COLD_HELPER values")
    ap.add_argument("--logs", default=None, help="directory to keep each run's TRAJOPT_COLD_LOG in")
    ap.add_argument("args", nargs=argparse.REMAINDER, help="trajopt arguments after --")
    ns = ap.parse_args(argv)
    args = ns.args[1:] if ns.args[:1] == ["--"] else ns.args
    print(f"trajopt {' '.join(args)}")
    print(
        f"{'helper':>6s} {'wall':>7s} {'main CPU':>9s} {'helper CPU':>11s} {'waited':>7s} {'est. idle':>10s} {'load':>5s}"
    )
    for _ in range(ns.repeat):
        for mode in ns.modes:
            cache = tempfile.mkdtemp(prefix="numba-cold-")
            fd, log = tempfile.mkstemp(prefix="cold-log-")
            os.close(fd)
            env = dict(
                os.environ,
                NUMBA_CACHE_DIR=cache,
                TRAJOPT_CACHE_DIR=cache,  # the hull cache empty too: a first run builds them
                TRAJOPT_COLD_HELPER=mode,
                TRAJOPT_COLD_LOG=log,
            )
            load = os.getloadavg()[0]
            w0 = time.perf_counter()
            p = subprocess.Popen(
                [sys.executable, "-c", CHILD, *args],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            _, status, ru = os.wait4(p.pid, 0)
            wall = time.perf_counter() - w0
            with open(log) as f:
                text = f.read()
            m = re.search(r"self cpu ([\d.]+)", text)
            cpu = float(m.group(1)) if m else ru.ru_utime + ru.ru_stime
            if ns.logs:
                os.makedirs(ns.logs, exist_ok=True)
                with open(
                    os.path.join(ns.logs, f"run-{len(os.listdir(ns.logs))}-helper{mode}.log"), "w"
                ) as f:
                    f.write(text)
            os.unlink(log)
            est, hcpu, waited = _estimate(text, cpu)
            rc = os.waitstatus_to_exitcode(status)
            print(
                f"{mode:>6s} {wall:7.1f} {cpu:9.1f} {hcpu:11.1f} {waited:7.1f} {est:10.1f} {load:5.1f}"
                + ("" if rc == 0 else f"  rc {rc}"),
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
