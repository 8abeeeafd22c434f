"""CPU time and a digest of the reference's polytope distances on the built-in scenes.

Usage::

    PYTHONPATH=$PWD python tools/time_reference.py [--points 20000]

For each built-in scene with polytopes, ``--points`` uniform points in its bounds are queried
against every polytope with ``trajopt.world.reference.signed_distance`` in batches of 40 (as
the certificate's broad phase hands them over).  Prints the CPU seconds of the queries and a
SHA-256 digest of every distance (equal digests = the same distances bit for bit), then the
cost of building the reference's own hull (``_enumerated_hull``) for random clouds of 8, 12,
16 and 24 points.
"""

from __future__ import annotations

import argparse
import hashlib
import time

import numpy as np

from trajopt.scenes import load_builtin
from trajopt.world import reference
from trajopt.world.obstacles import Polyhedron

SCENES = ("demo", "paper001-3d-simple", "paper001-2d-complex", "paper001-3d-corridor")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=20000)
    args = ap.parse_args()
    digest = hashlib.sha256()
    cpu = 0.0
    for name in SCENES:
        sc = load_builtin(name)
        rng = np.random.default_rng(0)
        lo, hi = np.asarray(sc.bounds_min, float), np.asarray(sc.bounds_max, float)
        q = rng.uniform(lo, hi, (args.points, len(lo)))
        obs = [ob for ob in sc.obstacles if isinstance(ob, Polyhedron)]
        reference.signed_distance(obs[0], q[:10])  # hulls built outside the timing
        for ob in obs[1:]:
            reference.signed_distance(ob, q[:1])
        t0 = time.process_time()
        for ob in obs:
            for k in range(0, len(q), 40):
                digest.update(reference.signed_distance(ob, q[k : k + 40]).tobytes())
        cpu += time.process_time() - t0
    print(f"queries: {cpu:.2f} s CPU, digest {digest.hexdigest()[:16]}")
    rng = np.random.default_rng(1)
    for n in (8, 12, 16, 24):
        clouds = [rng.normal(size=(n, 3)) for _ in range(20)]
        t0 = time.process_time()
        for y in clouds:
            reference._enumerated_hull(y - y.mean(axis=0))
        print(f"enumerated hull of {n} points: {(time.process_time() - t0) / 20 * 1e3:.1f} ms CPU")


if __name__ == "__main__":
    main()
