#!/usr/bin/env python
"""Which QP rows needed slack, step by step, in a formation flight.

Reads a formation result (``trajopt formation SCENE --out FILE``), flies the
followers again around its leader with ``fly_formation`` (options as
``key=value``), and prints for every flagged step the soft rows the command
breaks -- separation (``sep``), clearance (``clear``), box and altitude
(``box``) -- with their gaps in metres, and each follower's certificate::

    python tools/formation_diagnose.py paper001-3d-corridor formation.json dt=0.5
"""

from __future__ import annotations

import json
import sys
import warnings

import numpy as np


def main() -> None:
    warnings.filterwarnings("ignore")
    from trajopt.core.trajectory import SampledTrajectory
    from trajopt.formation import fly_formation
    from trajopt.scenes import load_builtin

    scene, path, *opts = sys.argv[1:]
    kw = {}
    for o in opts:
        k, v = o.split("=", 1)
        kw[k] = json.loads(v)
    sc = load_builtin(scene)
    r = json.loads(open(path).read())
    if sc.formation is None:  # the CLI's default formation
        from trajopt.cli import _default_formation

        sc = _default_formation(sc)
    lead = SampledTrajectory.from_dict(r["trajectory"])
    fr = fly_formation(lead, sc, record_qp=True, **kw)
    print(fr.status.value, {k: fr.metrics[k] for k in ("slack_steps", "steps", "min_separation")})
    for i, tr in enumerate(fr.followers):
        print(
            f"follower {i}: certificate {'ok' if tr.certificate.ok else tr.certificate.violations}"
        )
        for k in np.flatnonzero(tr.status != "solved"):
            _q, A, lo, _hi = fr.qp_log[i][k]
            a = tr.trajectory.acceleration[k]
            gaps = lo - A[:, :3] @ a
            nf = len(fr.followers)
            n_hard = A.shape[0] - 1 - 3 * nf - 3 * fr.options.max_obstacles - 18
            blocks = [
                ("sep", n_hard, n_hard + 3 * nf),
                ("clear", n_hard + 3 * nf, n_hard + 3 * nf + 3 * fr.options.max_obstacles),
                ("box", A.shape[0] - 19, A.shape[0] - 1),
            ]
            rows = [
                (f"{b}{j - a0}", round(float(gaps[j]), 3))
                for b, a0, a1 in blocks
                for j in range(a0, a1)
                if np.isfinite(lo[j]) and gaps[j] > 1e-4
            ]
            print(
                f"  step {k} t={fr.times[k]:.2f} {tr.status[k]} slack {tr.slack[k]:.3g} "
                f"p={np.round(tr.trajectory.position[k], 2).tolist()} rows {rows[:6]}"
            )


if __name__ == "__main__":
    main()
