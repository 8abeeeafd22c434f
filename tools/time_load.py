#!/usr/bin/env python
"""Median CPU and wall time of ``load_scene`` on a big scene file, each run in a fresh process.

The file is the one of ``tools/measure_certificate.py --load N`` (same
generator, same seed: a quarter each of spheres, vertical cylinders, rotated
boxes and polyhedra of 8 jittered cube corners over 20 km x 20 km x 500 m;
``--kinds`` picks others), written once to ``--file``.  Each of ``--repeat``
child processes imports trajopt, loads a two-obstacle scene (so imports and
first-use costs of scipy and numpy stay out of the figure), then times one
``load_scene`` of the file with ``time.process_time`` (CPU, all threads) and
``time.perf_counter`` (wall).  The medians are printed last.  Runs on any
checkout (``PYTHONPATH`` picks the tree)::

    PYTHONPATH=/work/main python tools/time_load.py --n 200000 --repeat 3     # before
    PYTHONPATH=$PWD      python tools/time_load.py --n 200000 --repeat 3     # after
    PYTHONPATH=$PWD      python tools/time_load.py --n 200000 --kinds sphere cylinder box

``--pack`` also times the first ``Scene.packed()`` (where the faces of the
loader's deferred polyhedra are built).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

_CHILD = r"""
import json, os, sys, time
import trajopt
from trajopt.world.scene import load_scene, scene_from_dict
cube = [[x, y, z] for x in (4, 5) for y in (4, 5) for z in (4, 5)]
scene_from_dict({"version": 1, "name": "w", "bounds": {"min": [0, 0, 0], "max": [10, 10, 10]},
    "start": [1, 1, 1], "goal": [9, 9, 9],
    "obstacles": [{"polyhedron": {"vertices": cube}}, {"sphere": {"center": [7, 2, 2], "radius": 1}}]})
c0, w0 = time.process_time(), time.perf_counter()
s = load_scene(sys.argv[1])
out = {"tree": os.path.dirname(trajopt.__file__), "cpu": time.process_time() - c0,
       "wall": time.perf_counter() - w0, "n": len(s.obstacles)}
if sys.argv[2] == "1":
    c0, w0 = time.process_time(), time.perf_counter()
    s.packed()
    out["pack_cpu"], out["pack_wall"] = time.process_time() - c0, time.perf_counter() - w0
print(json.dumps(out), flush=True)
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200_000, help="obstacles in the file")
    ap.add_argument("--kinds", nargs="*", default=["sphere", "cylinder", "box", "polyhedron"])
    ap.add_argument("--file", help="scene file (default: /tmp/trajopt-load-N-KINDS.json)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--pack", action="store_true", help="also time the first Scene.packed()")
    args = ap.parse_args(argv)
    path = args.file or os.path.join("/tmp", f"trajopt-load-{args.n}-{'-'.join(args.kinds)}.json")
    if not os.path.exists(path):
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from measure_certificate import load_file

        load_file(args.n, path, args.kinds)
    runs = []
    for _ in range(args.repeat):
        out = subprocess.run(
            [sys.executable, "-c", _CHILD, path, "1" if args.pack else "0"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        runs.append(json.loads(out.strip().splitlines()[-1]))
        print(json.dumps(runs[-1]), flush=True)
    keys = ["cpu", "wall"] + (["pack_cpu", "pack_wall"] if args.pack else [])
    med = {k: round(statistics.median(r[k] for r in runs), 2) for k in keys}
    print(f"{path}: {runs[0]['n']} obstacles, {runs[0]['tree']}: median of {len(runs)}: {med}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
