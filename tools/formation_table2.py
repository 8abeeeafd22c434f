#!/usr/bin/env python
"""Reproduce paper 000's Table 2 (follower distance to threats before/after APF).

Runs ``trajopt formation paper000-envN --seed SEED --out DIR/envN.json`` for
N = 1, 2, 3 (or reads the files with ``--reuse``) and prints the Markdown
table of ``docs/formation.md``: minimum distance to the threat surfaces
before APF (the follower flying its ideal points) and after (the QP
rollout), the improvement, and the sample standard deviation of the three
minima -- the statistic behind the paper's 70.24 -> 11.55 m (its Table 2
minima 180, 100, 40 and 220, 200, 200 m give exactly those: sample standard
deviations with n - 1 = 2).  The per-flight standard deviation of the
distance is printed too.

Usage (from the repository root)::

    python tools/formation_table2.py [--seed 0] [--dir formation-table2] [--reuse]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

PAPER = {1: (180.0, 220.0), 2: (100.0, 200.0), 3: (40.0, 200.0)}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dir", default="formation-table2")
    ap.add_argument("--reuse", action="store_true", help="read existing result files")
    args = ap.parse_args()
    out = Path(args.dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for n in (1, 2, 3):
        path = out / f"env{n}.json"
        if not (args.reuse and path.exists()):
            cmd = [
                sys.executable,
                "-m",
                "trajopt.cli",
                "formation",
                f"paper000-env{n}",
                "--seed",
                str(args.seed),
                "--out",
                str(path),
            ]
            subprocess.run(cmd, check=False)
        r = json.loads(path.read_text())
        st = r["stages"]["formation"]
        m = st["metrics"]
        f = r["followers"]
        rows.append((n, m, r["status"], all(x["certificate"]["ok"] for x in f), st["separation"]))
    print(
        "| environment | before APF (paper) | after APF (paper) | improvement (paper) | "
        "std over the flight before / after | slack steps | separation | certificates |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for n, m, status, certs, sep in rows:
        pb, pa = PAPER[n]
        print(
            f"| {n} | {m['min_distance_before']:.1f} m ({pb:.0f}) | {m['min_distance_after']:.1f} m "
            f"({pa:.0f}) | {m['improvement_pct']:.1f} % ({100 * (pa - pb) / pb:.1f} %) | "
            f"{m['distance_std_before']:.1f} / {m['distance_std_after']:.1f} m | {m['slack_steps']} | "
            f">= {sep['lower_bound']:.1f} m ({sep['verdict']}) | {'ok' if certs else 'NOT ok'} ({status}) |"
        )
    b = np.array([m["min_distance_before"] for _, m, *_ in rows])
    a = np.array([m["min_distance_after"] for _, m, *_ in rows])
    imp = 100 * (a - b) / b
    print()
    print(
        f"sample std of the three minima: before {b.std(ddof=1):.2f} m (paper 70.24), "
        f"after {a.std(ddof=1):.2f} m (paper 11.55); mean improvement {imp.mean():.2f} % (paper 174.07)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
