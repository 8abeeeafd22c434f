"""Plot the retimed speed and acceleration norms of a built-in scene's curve (docs figure).

PYTHONPATH=$PWD python tools/plot_retime.py [--scene demo] [--out docs/img/retime-demo.png]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_retime import PRUNED, dense_polyline

import trajopt
from trajopt.core.curve import BSplineCurve
from trajopt.scenes import load_builtin


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default="demo")
    ap.add_argument("--out", default="docs/img/retime-demo.png")
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scene = load_builtin(args.scene)
    curve = BSplineCurve(dense_polyline(PRUNED[args.scene], 17), degree=3)
    res = trajopt.retime(curve, scene.vehicle)
    tr = res.trajectory
    t = np.linspace(0.0, tr.duration, 4000)
    v = np.linalg.norm(tr(t, 1), axis=1)
    a = np.linalg.norm(tr(t, 2), axis=1)
    sm = res.sampled
    fig, ax = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    ax[0].plot(t, v, lw=1.2, label="|v(t)|")
    ax[0].axhline(scene.vehicle.max_speed, color="k", ls="--", lw=0.8, label="max_speed")
    ax[0].plot(tr.grid_times, tr.grid_speed, ".", ms=2.5, label="grid points")
    ax[0].set_ylabel("m/s")
    ax[0].legend(loc="lower center", fontsize=8)
    ax[1].plot(t, a, lw=1.2, label="|a(t)|")
    ax[1].plot(sm.t, np.linalg.norm(sm.acceleration, axis=1), ".", ms=2, label="stored in samples")
    ax[1].axhline(scene.vehicle.max_accel, color="k", ls="--", lw=0.8, label="max_accel")
    ax[1].set_ylabel("m/s²")
    ax[1].set_xlabel("t (s)")
    ax[1].legend(loc="lower center", fontsize=8)
    fig.suptitle(
        f"{args.scene}: {curve.control_points.shape[0]} control points, {res.grid_points} grid points, "
        f"{tr.duration:.2f} s"
    )
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(args.out)


if __name__ == "__main__":
    main()
