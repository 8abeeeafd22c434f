#!/usr/bin/env python
"""The effect of ``osqp`` options on length and certified seeds, route by route (no KTO needed).

Smooths every route of a ``trajopt bench smoothing`` records file twice with
``trajopt.smooth`` -- the defaults, then with ``--option NAME=PYTHON_LITERAL`` (repeatable)
-- and prints per scene the certified counts of both and the median, min and max of the
length ratio (options / defaults) over the routes certified both ways::

    PYTHONPATH=$PWD python tools/osqp_option_pairs.py --records R.jsonl --option corner_chords=0.5
"""

from __future__ import annotations

import argparse
import ast
import json
import warnings
from typing import Any

import numpy as np


def main() -> None:
    import trajopt
    from trajopt.bench.smoothing import load_bench

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", required=True)
    ap.add_argument("--scenes", nargs="*", default=None)
    ap.add_argument("--option", action="append", default=[], help="NAME=PYTHON_LITERAL")
    args = ap.parse_args()
    kw: dict[str, Any] = {}
    for o in args.option:
        k, v = o.split("=", 1)
        kw[k] = ast.literal_eval(v)
    warnings.filterwarnings("ignore")
    routes: dict[str, dict[int, np.ndarray]] = {}
    with open(args.records, encoding="utf-8") as fh:
        for line in fh:
            r = json.loads(line)
            if r.get("kind") == "route" and r.get("path") is not None:
                routes.setdefault(r["scene"], {})[int(r["seed"])] = np.asarray(r["path"], float)
    for sc in args.scenes or sorted(routes):
        bench = load_bench(sc)
        ratios, ok0, ok1 = [], 0, 0
        for _, path in sorted(routes.get(sc, {}).items()):
            r0 = trajopt.smooth(path, bench.scene, "osqp")
            r1 = trajopt.smooth(path, bench.scene, "osqp", **kw)
            ok0 += r0.ok
            ok1 += r1.ok
            if r0.ok and r1.ok:
                ratios.append(r1.curve.length() / r0.curve.length())
        a = np.array(ratios) if ratios else np.array([np.nan])
        print(
            f"{sc}: ok {ok0} -> {ok1}; L/L0 median {np.median(a):.4f} min {a.min():.4f} "
            f"max {a.max():.4f} (n={len(ratios)})",
            flush=True,
        )


if __name__ == "__main__":
    main()
