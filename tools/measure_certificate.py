#!/usr/bin/env python
"""Time and peak memory of the certificate from 20 to 2,000 obstacles, and of a 200,000-obstacle load.

Deterministic (fixed seeds, no planner): every scene and object is built
here from ``numpy.random.default_rng(seed)`` and the public API only
(``scene_from_dict``, ``load_scene``, ``certify``, ``BSplineCurve``), so the
same script measures any checkout::

    PYTHONPATH=/work/main python tools/measure_certificate.py      # BEFORE (another tree)
    PYTHONPATH=$PWD      python tools/measure_certificate.py       # AFTER
    python tools/measure_certificate.py --sizes 20 200 2000 --load 200000 --repeat 3
    python tools/measure_certificate.py --sizes --load 0 --evaluation   # SampledTrajectory calls

Scenes
------
``field(n)``: a 3D threat field of ``n`` spheres (radius 10..40 m) at equal
density -- 20 spheres per km^2 over a 300 m high box, so the side is
``1000 sqrt(n / 20)`` m --, margin 5 m, vehicle radius 1 m.  Spheres that
would come within ``radius + 1 + 5 + 2`` m of the measured objects are
redrawn, so every object is free and its certificate ok: the certificate
does its full work.

Objects (``--objects``):

``polyline``
    4 waypoints over a fixed 1 km x 1 km corner of the field (1.9 km long,
    about 3,900 samples at the default spacing ``margin / 10 = 0.5`` m) --
    the case of issue 6 (BEFORE 3.9-6.1 s at 2,000 spheres).
``long``
    4 waypoints across the whole field (its samples grow with ``sqrt(n)``).
``curve``
    The clamped cubic B-spline whose control polygon is the ``polyline``.

For each size and object the script prints the CPU time (process time, the
best of ``--repeat`` runs: wall time is noisy on a shared machine), the wall
time, the peak traced memory (``tracemalloc``, which numpy reports its
arrays to) and the verdict.

Load
----
``--load N`` writes a JSON scene of ``N`` obstacles -- by default a quarter
each of spheres, vertical cylinders, rotated boxes and polyhedra (8 jittered
cube corners; ``--kinds`` picks others) of size 2..6 m scattered over a 20 km x 20 km x 500 m box, start
and goal in a cleared corner -- and times :func:`trajopt.load_scene` on it
(the time includes parsing, validation, building every obstacle and the
start/goal checks).  ``--profile`` prints the top of a cProfile of the load.

Evaluation
----------
``--evaluation`` times ``SampledTrajectory.__call__`` (2,000 samples) for one
time and for a batch of 10,000, per order, with ``timeit``.
"""

from __future__ import annotations

import argparse
import cProfile
import itertools
import json
import math
import os
import pstats
import sys
import tempfile
import time
import tracemalloc
from typing import Any

import numpy as np

from trajopt.certificate import certify
from trajopt.core.curve import BSplineCurve
from trajopt.world.scene import load_scene, scene_from_dict

DENSITY = 20  # spheres per km^2
HEIGHT = 300.0
MARGIN = 5.0
RADIUS = 1.0
SHORT = np.array([[100, 100, 150], [700, 250, 120], [300, 700, 180], [900, 900, 150]], float)


def _objects(n: int) -> dict[str, Any]:
    side = 1000.0 * math.sqrt(n / DENSITY)
    long = np.array(
        [
            [100, 100, 150],
            [0.6 * side, 0.2 * side, 120],
            [0.3 * side, 0.7 * side, 180],
            [side - 100, side - 100, 150],
        ],
        float,
    )
    return {"polyline": SHORT, "long": long, "curve": BSplineCurve(SHORT, 3)}


def _dense(obj: Any) -> np.ndarray:
    """Points on an object every <= 1 m (for clearing spheres off it)."""
    if isinstance(obj, BSplineCurve):
        return obj(np.linspace(0.0, 1.0, 20_001))
    out = []
    for a, b in itertools.pairwise(obj):
        k = int(np.ceil(np.linalg.norm(b - a))) + 1
        out.append(a + np.linspace(0.0, 1.0, k)[:, None] * (b - a))
    return np.concatenate(out)


def field(n: int, seed: int = 0) -> tuple[Any, dict[str, Any]]:
    """The threat field of ``n`` spheres and its objects (see the module docstring)."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    side = 1000.0 * math.sqrt(n / DENSITY)
    objects = _objects(n)
    tree = cKDTree(np.concatenate([_dense(o) for o in objects.values()]))
    spheres: list[dict[str, Any]] = []
    while len(spheres) < n:
        c = rng.uniform([0.0, 0.0, 0.0], [side, side, HEIGHT], size=(2 * n, 3))
        r = rng.uniform(10.0, 40.0, size=2 * n)
        d, _ = tree.query(c)
        for ci, ri in zip(
            c[d > r + RADIUS + MARGIN + 2.0], r[d > r + RADIUS + MARGIN + 2.0], strict=True
        ):
            if len(spheres) < n:
                spheres.append(
                    {
                        "sphere": {
                            "center": [round(float(x), 3) for x in ci],
                            "radius": round(float(ri), 3),
                        }
                    }
                )
    long = objects["long"]
    doc = {
        "version": 1,
        "name": f"field-{n}",
        "bounds": {"min": [0.0, 0.0, 0.0], "max": [side, side, HEIGHT]},
        "start": SHORT[0].tolist(),
        "goal": SHORT[-1].tolist(),
        "margin": MARGIN,
        "vehicle": {"radius": RADIUS},
        "obstacles": spheres,
    }
    scene = scene_from_dict(doc)
    scene_long = scene_from_dict({**doc, "goal": long[-1].tolist()})
    return {"short": scene, "long": scene_long}, objects


def _measure(fn: Any, repeat: int) -> tuple[float, float, float, Any]:
    """``(best cpu s, wall s of that run, peak traced MB, value)``.

    The timed runs go without ``tracemalloc`` (which slows allocation-heavy
    code several-fold); one more run measures the peak memory.
    """
    best = (math.inf, math.inf, None)
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        value = fn()
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        if cpu < best[0]:
            best = (cpu, wall, value)
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return best[0], best[1], peak / 2**20, best[2]


def certificate_table(sizes: list[int], objects: list[str], repeat: int) -> None:
    print(
        f"{'obstacles':>9} {'object':>8} {'samples':>8} {'cpu s':>8} {'wall s':>8} "
        f"{'peak MB':>8}  verdict"
    )
    for n in sizes:
        scenes, objs = field(n)
        certify(SHORT[:2], scenes["short"])  # warm imports (scipy) outside the figures
        for name in objects:
            scene = scenes["long" if name == "long" else "short"]
            try:
                cpu, wall, peak, cert = _measure(
                    lambda s=scene, o=objs[name]: certify(o, s), repeat
                )
            except MemoryError:
                print(f"{n:>9} {name:>8} {'-':>8} {'-':>8} {'-':>8} {'-':>8}  MemoryError")
                continue
            verdict = "ok" if cert.ok else "; ".join(cert.violations)[:60]
            print(
                f"{n:>9} {name:>8} {cert.n_samples:>8} {cpu:>8.3f} {wall:>8.3f} {peak:>8.1f}  "
                f"{verdict}"
            )
            sys.stdout.flush()


def evaluation_table(n: int = 2000, batch: int = 10_000) -> None:
    """``SampledTrajectory`` evaluation: one time and a batch, per order (best of 5 timeit runs)."""
    import timeit

    from trajopt.core.trajectory import SampledTrajectory

    t = np.linspace(0.0, 200.0, n)
    p = np.c_[100 * np.cos(t / 20), 100 * np.sin(t / 20), t]
    v = np.gradient(p, t, axis=0)
    tr = SampledTrajectory(t, p, v, np.gradient(v, t, axis=0))
    one, many = 137.3, np.random.default_rng(0).uniform(0.0, 200.0, batch)
    print(f"SampledTrajectory of {n} samples: evaluation per call (process time, best of 5)")
    for order in (0, 1, 2):
        single = (
            min(
                timeit.repeat(
                    lambda o=order: tr(one, o), timer=time.process_time, number=2000, repeat=5
                )
            )
            / 2000
        )
        vec = (
            min(
                timeit.repeat(
                    lambda o=order: tr(many, o), timer=time.process_time, number=20, repeat=5
                )
            )
            / 20
        )
        print(
            f"  order {order}: one time {single * 1e6:7.1f} us, {batch} times {vec * 1e3:6.2f} ms "
            f"({vec / batch * 1e6:.3f} us per time)"
        )


def load_file(n: int, path: str, kinds: list[str], seed: int = 1) -> None:
    """Write the ``n``-obstacle scene file of the module docstring to ``path``."""
    rng = np.random.default_rng(seed)
    side, top = 20_000.0, 500.0
    c = rng.uniform([500.0, 500.0, 20.0], [side, side, top - 20.0], size=(n, 3))
    s = rng.uniform(2.0, 6.0, size=(n, 3))
    obstacles: list[dict[str, Any]] = []
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    for i in range(n):
        ci = [round(float(x), 3) for x in c[i]]
        k = kinds[i % len(kinds)]
        if k == "sphere":
            obstacles.append({"sphere": {"center": ci, "radius": round(float(s[i, 0]), 3)}})
        elif k == "cylinder":
            obstacles.append(
                {
                    "cylinder": {
                        "center": ci[:2],
                        "radius": round(float(s[i, 0]), 3),
                        "z": [round(ci[2] - s[i, 2], 3), round(ci[2] + s[i, 2], 3)],
                    }
                }
            )
        elif k == "box":
            obstacles.append(
                {
                    "box": {
                        "center": ci,
                        "size": [round(float(x), 3) for x in 2 * s[i]],
                        "rpy_deg": [0.0, 0.0, round(float(37 * i % 90), 3)],
                    }
                }
            )
        else:
            v = c[i] + cube * s[i] + rng.uniform(-0.3, 0.3, size=(8, 3))
            obstacles.append(
                {"polyhedron": {"vertices": [[round(float(x), 3) for x in p] for p in v]}}
            )
    doc = {
        "version": 1,
        "name": f"load-{n}",
        "bounds": {"min": [0.0, 0.0, 0.0], "max": [side, side, top]},
        "start": [100.0, 100.0, 100.0],
        "goal": [400.0, 400.0, 100.0],
        "margin": 5.0,
        "vehicle": {"radius": 1.0},
        "obstacles": obstacles,
    }
    with open(path, "w") as f:
        json.dump(doc, f)


def load_table(n: int, kinds: list[str], repeat: int, profile: bool) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, f"load-{n}.json")
        load_file(n, path, kinds)
        mb = os.path.getsize(path) / 2**20
        if profile:
            prof = cProfile.Profile()
            prof.enable()
            load_scene(path)
            prof.disable()
            pstats.Stats(prof).sort_stats("cumulative").print_stats(25)
        cpu, wall, peak, scene = _measure(lambda: load_scene(path), repeat)
        print(
            f"load {n} obstacles ({'/'.join(kinds)}, {mb:.0f} MB JSON): cpu {cpu:.2f} s, wall {wall:.2f} s, "
            f"peak {peak:.0f} MB, {len(scene.obstacles)} obstacles"
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[20, 200, 2000])
    ap.add_argument("--objects", nargs="*", default=["polyline", "long", "curve"])
    ap.add_argument(
        "--load", type=int, default=200_000, help="obstacles of the load test (0: skip)"
    )
    ap.add_argument(
        "--kinds",
        nargs="*",
        default=["sphere", "cylinder", "box", "polyhedron"],
        help="obstacle kinds of the load test, used in turn",
    )
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", action="store_true", help="cProfile the load")
    ap.add_argument("--evaluation", action="store_true", help="time SampledTrajectory calls")
    args = ap.parse_args(argv)
    import trajopt

    print(f"trajopt from {os.path.dirname(trajopt.__file__)}")
    if args.evaluation:
        evaluation_table()
    if args.sizes:
        certificate_table(args.sizes, args.objects, args.repeat)
    if args.load:
        load_table(args.load, args.kinds, 1 if args.profile else args.repeat, args.profile)
    return 0


if __name__ == "__main__":
    sys.exit(main())
