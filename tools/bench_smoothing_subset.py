#!/usr/bin/env python
"""``trajopt bench smoothing`` on chosen scenes and smoothers (the same records, tables and targets).

The full suite runs every installed smoother on 8 scenes x 20 routes (15-25 minutes on 2
busy cores); this runs a subset through :func:`trajopt.bench.smoothing.run` with
:class:`~trajopt.bench.smoothing.Settings`, e.g. only ``osqp`` against Drake KTO::

    TRAJOPT_DRAKE_PYTHON=/path/to/.venv-drake/bin/python PYTHONPATH=$PWD \\
        python tools/bench_smoothing_subset.py --methods osqp --out /tmp/osqp-bench.md
    PYTHONPATH=$PWD python tools/bench_smoothing_subset.py --scenes demo paper001-3d-simple --seeds 5
"""

from __future__ import annotations

import argparse


def main() -> None:
    from trajopt.bench.smoothing import ALL_SCENES, Settings, run

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="*", default=list(ALL_SCENES))
    ap.add_argument("--methods", nargs="*", default=None)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--records", default=None, help="JSON-lines records (default: the suite's)")
    ap.add_argument("--out", default=None, help="also write the Markdown report here")
    args = ap.parse_args()
    st = Settings(
        scenes=tuple(args.scenes),
        seeds=args.seeds,
        methods=None if args.methods is None else tuple(args.methods),
    )
    text = run(records=args.records, settings=st)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(text)


if __name__ == "__main__":
    main()
