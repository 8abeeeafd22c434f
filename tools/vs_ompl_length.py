"""Issue 9's length and corridor figures of ``trajopt bench vs-ompl``, alone.

The full suite runs them too (the rows "path length: ... BITstar 10 s" and
"successes within 0.2 s"); this script runs only those rows, so they can be
re-measured without the rest of the suite.

    PYTHONPATH=$PWD python tools/vs_ompl_length.py [--bit-seeds 5] [--bit-budget 10]
        [--seeds 20] [--records FILE] [--no-suite-scenes]

Records go to ``./trajopt-out/bench/vs-ompl-length.jsonl`` (resumable, keyed
like the suite's).  Prints the Markdown rows and the load average before/after.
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
    ap.add_argument("--bit-seeds", type=int, default=5)
    ap.add_argument("--bit-budget", type=float, default=10.0)
    ap.add_argument("--ours-budget", type=float, default=0.2)
    ap.add_argument("--records", default="trajopt-out/bench/vs-ompl-length.jsonl")
    ap.add_argument("--no-suite-scenes", action="store_true")
    ap.add_argument("--no-corridor", action="store_true")
    a = ap.parse_args()
    st = V.Settings(
        seeds=a.seeds,
        bit_seeds=a.bit_seeds,
        bit_budget=a.bit_budget,
        ours_length_budget=a.ours_budget,
        suite_scenes=not a.no_suite_scenes,
    )
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    log = RunLog(a.records)
    threat = V.Bench(*V._builtin("paper000-env1"))
    cube = V.Bench(*V._builtin("paper001-3d-simple"))
    corr = V.Bench(*V._builtin("paper001-3d-corridor"))
    suite = V.suite_benches() if st.suite_scenes else []
    rows: list[V.Row] = []
    if not a.no_corridor:
        gen_corr = [b for b in V.suite_benches() if b.label.startswith("gen: narrow corridor")]
        rows += V._corridor_first_rows(V.Runner(log, st.seeds), [*gen_corr, corr], st)
    benches = [threat, cube] + [b for b in suite if not b.scene_has_movers]
    rows += V._bit_rows(log, benches, st, ompl_available(), None)[0]
    print(
        f"code fingerprint {V.code_fingerprint()}; {time.perf_counter() - t0:.0f} s; "
        f"load average before {load0[0]:.2f}, after {os.getloadavg()[0]:.2f}"
    )
    print("\n".join(V.markdown_table(rows)))


if __name__ == "__main__":
    main()
