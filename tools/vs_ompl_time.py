"""The time-to-first rows of ``trajopt bench vs-ompl`` alone (issue 9's ratio targets).

``rrt-connect`` and ``sat-rrt`` against OMPL RRTConnect (exact and discrete peers), run
interleaved seed by seed, on ``paper000-env1``, ``paper001-3d-simple`` and the generated
suite scenes -- the rows the full suite prints, without its other figures.

    PYTHONPATH=$PWD python tools/vs_ompl_time.py [--seeds 20] [--records FILE]

Prints the code fingerprint, the wall time, the load average before/after and the rows.
"""

from __future__ import annotations

import argparse
import os
import time

from trajopt.bench import vs_ompl as V
from trajopt.bench.ompl_peer import ompl_available
from trajopt.bench.records import RunLog


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--records", default="trajopt-out/bench/vs-ompl-time.jsonl")
    a = ap.parse_args()
    st = V.Settings(seeds=a.seeds)
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    runner = V.Runner(RunLog(a.records), st.seeds)
    have = ompl_available()
    benches = [V.Bench(*V._builtin("paper000-env1")), V.Bench(*V._builtin("paper001-3d-simple"))]
    rows: list[V.Row] = []
    for bench in [*benches, *V.suite_benches()]:
        rows += V._time_rows(runner, bench, st, have, full=False)[0]
    print(
        f"code fingerprint {V.code_fingerprint()}; {time.perf_counter() - t0:.0f} s; "
        f"load average before {load0[0]:.2f}, after {os.getloadavg()[0]:.2f}"
    )
    print("\n".join(V.markdown_table(rows)))


if __name__ == "__main__":
    main()
