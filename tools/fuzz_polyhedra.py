"""Fuzz the polytope preprocessing: the compiled checker and the reference against a from-scratch truth.

Issue 6, section 1.  Four campaigns, all seeded (deterministic):

``cubes``
    Cubes of edge 20 m, each with its six face centres lifted outward by
    ``10**U(-14, -6)`` x the edge (one exponent per cube), vehicle radius
    ``R = 0.5``: points 0 .. 2R above the faces and chords parallel to them.
``random``
    Random convex point sets (4-13 points, stretched Gaussian) at scale
    ``10**U(-3, 6)`` m, half of them offset ``10**U(0, 6)`` m from the origin,
    with noisy duplicates of vertices, interior points and every facet
    centre lifted by ``+-10**U(-14, -6)`` x scale; ``R = 0.1 x scale``;
    probe points within ``-R/2 .. 2R`` of the surface and chords between them.
``grids``
    Rotated cubes whose faces carry a 2x2 .. 6x6 grid of points with noise
    ``10**U(-17, -8)`` relative (many nearly coplanar facets), scale and
    offset as in ``random``.
``plate``
    The issue's plate: 30 points at z = 0 and z = 1e-9 over a 10 m square,
    20,000 points within 0.3 m of it, ``R = 1``.

``--city N`` (optional)
    Plans N seeds (``--planner``, default ``rrt-connect``) through a 3 x 3
    block of 20 x 20 x 40 m buildings whose face centres are lifted by
    1e-12 x 20 m and counts the paths that enter a building.

Truth: the hull of the *raw* points by this script's own qhull call and
closed-form point-triangle (2D: point-segment) distances.  A point is
*wrongly free* when the checker says free and the truth is ``< R - tol``; a
segment is *wrongly free* when ``segment_free`` says so and one of 201 samples
along it is ``< R - tol`` (a sampled minimum is an upper bound of the true
minimum, so this is never a false alarm).  ``tol = 1e-9 D + 1e3 eps max|x|``
(the documented merge tolerance plus rounding).

Runs on any checkout that has ``Polyhedron``, ``pack_obstacles``,
``CollisionChecker`` and ``trajopt.world.reference``, so the same script
measures before and after::

    cd /work/main && .venv/bin/python /path/to/tools/fuzz_polyhedra.py       # before
    PYTHONPATH=$PWD .venv/bin/python tools/fuzz_polyhedra.py                 # after
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull

from trajopt.world import reference
from trajopt.world.collision import CollisionChecker
from trajopt.world.obstacles import Polygon, Polyhedron, pack_obstacles

EPS = float(np.finfo(float).eps)


# --------------------------------------------------------------------------- #
# truth
# --------------------------------------------------------------------------- #
def _seg(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w = b - a
    s = np.clip(((p - a) @ w) / (w @ w), 0.0, 1.0)
    return np.linalg.norm(p - a - s[:, None] * w, axis=1)


def _tri(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Distance to triangle abc; ``h`` = distances to its plane (qhull's equation: exact for slivers too)."""
    n = np.cross(b - a, c - a)
    nn = float(n @ n)
    edges = np.minimum(np.minimum(_seg(p, a, b), _seg(p, b, c)), _seg(p, c, a))
    if nn == 0.0:
        return edges
    x = p - a
    wc = np.cross(b - a, x) @ n / nn  # barycentric weight of c, by sub-areas
    wb = np.cross(x, c - a) @ n / nn  # weight of b
    inside = (wc >= 0) & (wb >= 0) & (wc + wb <= 1)
    return np.where(inside, np.minimum(np.abs(h), edges), edges)


class Truth:
    """Signed distance to conv(raw) from this script's own qhull of the raw points."""

    def __init__(self, raw: np.ndarray) -> None:
        self.c = raw.mean(axis=0)
        self.hull = ConvexHull(raw - self.c)
        self.dim = raw.shape[1]

    def __call__(self, p: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(p) - self.c
        v, h = self.hull.points, self.hull
        out = np.full(len(q), np.inf)
        for lo in range(0, len(q), 4096):
            blk = q[lo : lo + 4096]
            if self.dim == 2:
                d = np.min([_seg(blk, v[s[0]], v[s[1]]) for s in h.simplices], axis=0)
            else:
                d = np.min(
                    [
                        _tri(blk, *v[s], blk @ e[:-1] + e[-1])
                        for s, e in zip(h.simplices, h.equations, strict=True)
                    ],
                    axis=0,
                )
            inside = (blk @ h.equations[:, :-1].T + h.equations[:, -1]).max(axis=1) <= 0
            out[lo : lo + 4096] = np.where(inside, -d, d)
        return out


# --------------------------------------------------------------------------- #
# one polytope
# --------------------------------------------------------------------------- #
def run_case(
    raw: np.ndarray, radius: float, pts: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray
) -> dict[str, Any]:
    dim = raw.shape[1]
    truth = Truth(raw)
    diam = float(np.linalg.norm(np.ptp(raw, axis=0)))
    tol = 1e-9 * diam + 1e3 * EPS * float(np.abs(raw).max())
    rec: dict[str, Any] = {"points": len(pts), "segments": len(seg_a), "tol": tol}
    try:
        ob = (Polyhedron if dim == 3 else Polygon)(raw)
    except ValueError as exc:  # refused (flat hull)
        rec.update(refused=True, reason=str(exc))
        return rec
    rec["refused"] = False
    cc = CollisionChecker(pack_obstacles([ob], dim), radius=radius)
    want = truth(pts)
    got = cc.distance(pts)
    ref = reference.signed_distance(ob, pts)
    free = cc.is_free(pts)
    rec["max_err"] = float(np.abs(got - want).max())
    rec["max_err_over_tol"] = rec["max_err"] / tol
    rec["max_over"] = float(max(0.0, (got - want).max()))  # unsafe direction: too far
    rec["max_ref_err"] = float(np.abs(ref - want).max())
    rec["wrong_free"] = int(np.sum(free & (want < radius - tol)))
    rec["wrong_blocked"] = int(np.sum(~free & (want > radius + tol)))
    rec["ref_wrong_free"] = int(np.sum((ref >= radius) & (want < radius - tol)))
    s = np.linspace(0.0, 1.0, 201)
    n_seg_wrong = n_hit_missing = n_colliding = 0
    for lo in range(0, len(seg_a), 256):
        a, b = seg_a[lo : lo + 256], seg_b[lo : lo + 256]
        samp = a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]
        dmin = truth(samp.reshape(-1, dim)).reshape(len(a), len(s)).min(axis=1)
        coll = dmin < radius - tol
        sf = cc.segment_free(a, b)
        n_colliding += int(coll.sum())
        n_seg_wrong += int(np.sum(sf & coll))
        for i in np.flatnonzero(coll):
            if cc.first_hit(a[i], b[i]) is None:
                n_hit_missing += 1
    rec.update(
        colliding_segments=n_colliding, seg_wrong_free=n_seg_wrong, first_hit_missing=n_hit_missing
    )
    return rec


# --------------------------------------------------------------------------- #
# campaigns
# --------------------------------------------------------------------------- #
CUBE = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
CENTRES = np.array(
    [[0.5, 0.5, 0], [0.5, 0.5, 1], [0.5, 0, 0.5], [0.5, 1, 0.5], [0, 0.5, 0.5], [1, 0.5, 0.5]]
)


def cubes(rng: np.random.Generator, n: int, npts: int, nseg: int) -> list[dict[str, Any]]:
    out = []
    edge, radius = 20.0, 0.5
    for k in range(n):
        expo = rng.uniform(-14.0, -6.0)
        origin = rng.uniform(-100.0, 100.0, 3).round(0)
        normal = np.sign(CENTRES - 0.5)
        raw = np.vstack([CUBE * edge, CENTRES * edge + normal * edge * 10.0**expo]) + origin
        # points 0 .. 2R above a random face, away from its edges
        f = rng.integers(6, size=npts)
        tang = rng.uniform(-0.45, 0.45, (npts, 3)) * edge * (normal[f] == 0)
        pts = (
            origin + CENTRES[f] * edge + tang + normal[f] * rng.uniform(0.0, 2 * radius, (npts, 1))
        )
        g = rng.integers(6, size=nseg)
        t1 = rng.uniform(-0.45, 0.45, (nseg, 3)) * edge * (normal[g] == 0)
        t2 = rng.uniform(-0.45, 0.45, (nseg, 3)) * edge * (normal[g] == 0)
        hgt = normal[g] * rng.uniform(0.0, 2 * radius, (nseg, 1))
        a = origin + CENTRES[g] * edge + t1 + hgt
        b = origin + CENTRES[g] * edge + t2 + hgt
        rec = run_case(raw, radius, pts, a, b)
        rec.update(case=f"cube{k}", lift_exponent=expo)
        out.append(rec)
    return out


def noisy_polytope(rng: np.random.Generator, dim: int) -> tuple[np.ndarray, float]:
    scale = 10.0 ** rng.uniform(-3.0, 6.0)
    offset = np.zeros(dim)
    if rng.random() < 0.5:
        u = rng.normal(size=dim)
        offset = u / np.linalg.norm(u) * 10.0 ** rng.uniform(0.0, 6.0)
    k = int(rng.integers(dim + 2, 14))
    base = rng.normal(size=(k, dim)) * rng.uniform(0.4, 1.0, dim)
    hull = ConvexHull(base)
    v = base[hull.vertices]
    dup = v[rng.integers(len(v), size=4)] + rng.normal(size=(4, dim)) * 10.0 ** rng.uniform(
        -16, -11
    )
    interior = rng.dirichlet(np.ones(len(v)), size=4) @ v
    cent = np.array([base[s].mean(axis=0) for s in hull.simplices])
    lift = 10.0 ** rng.uniform(-14.0, -6.0)
    lifted = cent + hull.equations[:, :dim] * lift * rng.choice([1.0, -1.0], size=(len(cent), 1))
    return offset + scale * np.vstack([base, dup, interior, lifted]), scale


def random_polytopes(
    rng: np.random.Generator, n: int, npts: int, nseg: int
) -> list[dict[str, Any]]:
    out = []
    for k in range(n):
        dim = 3 if k % 4 else 2
        raw, scale = noisy_polytope(rng, dim)
        radius = 0.1 * scale
        truth = Truth(raw)
        c = raw.mean(axis=0)
        dirs = rng.normal(size=(npts + 2 * nseg, dim))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        p = c + dirs * (rng.uniform(0.0, 1.0, len(dirs)) * np.ptp(raw, axis=0).max())[:, None]
        p = p + dirs * (rng.uniform(-0.5, 2.0, len(dirs)) * radius - truth(p))[:, None]
        # half the segments are chords between probe points, half graze: from a probe point
        # across its ray, over about the polytope's size
        a, b = p[npts : npts + nseg].copy(), p[npts + nseg :].copy()
        g = np.arange(nseg) % 2 == 1
        side = rng.normal(size=(int(g.sum()), dim))
        ray = dirs[npts : npts + nseg][g]
        side -= np.einsum("ij,ij->i", side, ray)[:, None] * ray
        side /= np.linalg.norm(side, axis=1, keepdims=True)
        span = np.ptp(raw, axis=0).max() * rng.uniform(0.2, 1.0, (len(side), 1))
        b[g] = a[g] + side * span
        a[g] = a[g] - side * span
        rec = run_case(raw, radius, p[:npts], a, b)
        rec.update(case=f"random{k}", dim=dim, scale=scale)
        out.append(rec)
    return out


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r))


def grids(rng: np.random.Generator, n: int, npts: int, nseg: int) -> list[dict[str, Any]]:
    """Rotated cubes whose faces are sampled on a grid (massively coplanar), with noise."""
    out = []
    for k in range(n):
        g = np.linspace(0.0, 1.0, int(rng.integers(2, 7)))
        gx, gy = np.meshgrid(g, g)
        f = np.column_stack([gx.ravel(), gy.ravel()])
        base = np.vstack([np.insert(f, ax, v, axis=1) for ax in range(3) for v in (0.0, 1.0)])
        base = base + rng.normal(size=base.shape) * 10.0 ** rng.uniform(-17, -8)
        scale = 10.0 ** rng.uniform(-3.0, 6.0)
        offset = rng.normal(size=3) * 10.0 ** rng.uniform(0.0, 6.0) if rng.random() < 0.5 else 0.0
        raw = offset + scale * (base - 0.5) @ _rotation(rng).T
        radius = 0.1 * scale
        truth = Truth(raw)
        c = raw.mean(axis=0)
        dirs = rng.normal(size=(npts + 2 * nseg, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        p = c + dirs * (rng.uniform(0.0, 1.0, len(dirs)) * scale)[:, None]
        p = p + dirs * (rng.uniform(-0.5, 2.0, len(dirs)) * radius - truth(p))[:, None]
        rec = run_case(raw, radius, p[:npts], p[npts : npts + nseg], p[npts + nseg :])
        rec.update(case=f"grid{k}", scale=scale)
        out.append(rec)
    return out


def plate(rng: np.random.Generator, npts: int) -> list[dict[str, Any]]:
    xy = rng.uniform(0.0, 10.0, (30, 2))
    raw = np.column_stack([xy, np.where(np.arange(30) % 2 == 0, 0.0, 1e-9)])
    # points within 0.3 m of the plate (R = 1): all truly in collision
    lo, hi = raw.min(axis=0) + np.array([1, 1, 0]), raw.max(axis=0) - np.array([1, 1, 0])
    pts = np.column_stack(
        [
            rng.uniform(lo[0], hi[0], npts),
            rng.uniform(lo[1], hi[1], npts),
            rng.uniform(-0.3, 0.3, npts),
        ]
    )
    rec = run_case(raw, 1.0, pts, pts[:0], pts[:0])
    rec.update(case="plate")
    return [rec]


def city(planner: str, seeds: int) -> dict[str, Any]:
    """Plan through a 3 x 3 block of 20 m buildings whose face centres are lifted by 1e-12 x 20 m.

    Every path is checked against the truth: a segment collides when one of
    201 samples along it is nearer than ``R - tol`` to a building.
    """
    from sampling import plan
    from trajopt.world.scene import scene_from_dict

    radius, edge, gap = 1.0, 20.0, 6.0
    obstacles, raws = [], []
    for i in range(3):
        for j in range(3):
            origin = np.array([30.0 + i * (edge + gap), 30.0 + j * (edge + gap), 0.0])
            size = np.array([edge, edge, 2 * edge])
            normal = np.sign(CENTRES - 0.5)
            raw = origin + np.vstack([CUBE, CENTRES + normal * 1e-12]) * size
            raws.append(raw)
            obstacles.append({"polyhedron": {"vertices": raw.tolist()}})
    doc = {
        "version": 1,
        "name": "lifted-city",
        "bounds": {"min": [0, 0, 0], "max": [140, 140, 30]},
        "start": [10, 10, 10],
        "goal": [130, 130, 10],
        "vehicle": {"radius": radius},
        "obstacles": obstacles,
    }
    scene = scene_from_dict(doc)
    truths = [Truth(r) for r in raws]
    s = np.linspace(0.0, 1.0, 201)
    colliding, solved = 0, 0
    worst = np.inf
    for seed in range(seeds):
        res = plan(scene, planner=planner, seed=seed, budget=5.0)
        if res.path is None:
            continue
        solved += 1
        w = res.path.waypoints
        samp = (w[:-1, None, :] + s[None, :, None] * (w[1:] - w[:-1])[:, None, :]).reshape(-1, 3)
        dmin = min(float(t(samp).min()) for t in truths)
        worst = min(worst, dmin)
        colliding += dmin < radius - 1e-6
    return {
        "planner": planner,
        "seeds": seeds,
        "solved": solved,
        "colliding_paths": colliding,
        "min_clearance_to_buildings": worst,
        "radius": radius,
    }


def summary(name: str, recs: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in recs if not r["refused"]]

    def tot(key: str) -> int:
        return int(sum(r.get(key, 0) for r in ok))

    def mx(key: str) -> float:
        return float(max((r[key] for r in ok), default=0.0))

    return {
        "campaign": name,
        "cases": len(recs),
        "refused": len(recs) - len(ok),
        "cases_failing": sum(
            1 for r in ok if r["wrong_free"] or r["seg_wrong_free"] or r["first_hit_missing"]
        ),
        "points": tot("points"),
        "points_wrongly_free": tot("wrong_free"),
        "points_wrongly_blocked": tot("wrong_blocked"),
        "ref_points_wrongly_free": tot("ref_wrong_free"),
        "max_distance_error": mx("max_err"),
        "max_error_over_tol": mx("max_err_over_tol"),
        "max_overestimate": mx("max_over"),
        "max_reference_error": mx("max_ref_err"),
        "segments": tot("segments"),
        "colliding_segments": tot("colliding_segments"),
        "segments_wrongly_free": tot("seg_wrong_free"),
        "first_hit_missing": tot("first_hit_missing"),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cubes", type=int, default=15)
    ap.add_argument("--random", type=int, default=200)
    ap.add_argument("--grids", type=int, default=50)
    ap.add_argument("--points", type=int, default=2000, help="probe points per polytope")
    ap.add_argument("--segments", type=int, default=300, help="segments per polytope")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--city",
        type=int,
        default=0,
        help="also plan through a lifted-face city with this many seeds",
    )
    ap.add_argument("--planner", default="rrt-connect", help="planner of --city")
    ap.add_argument("--json", help="write every case and the summaries here")
    args = ap.parse_args(argv)
    import trajopt

    t0 = time.process_time()
    rng = np.random.default_rng(args.seed)
    runs = {
        "cubes": cubes(rng, args.cubes, args.points, args.segments),
        "random": random_polytopes(rng, args.random, args.points // 4, args.segments // 3),
        "grids": grids(rng, args.grids, args.points // 4, args.segments // 3),
        "plate": plate(rng, 20000),
    }
    sums = [summary(k, v) for k, v in runs.items()]
    print(
        f"trajopt from {trajopt.__file__}; seed {args.seed}; CPU {time.process_time() - t0:.1f} s"
    )
    keys = list(sums[0])
    width = max(map(len, keys))
    print(" " * width + "".join(f"{s['campaign']:>14}" for s in sums))
    for k in keys[1:]:
        cells = "".join(
            f"{s[k]:>14.3g}" if isinstance(s[k], float) else f"{s[k]:>14}" for s in sums
        )
        print(f"{k:<{width}}{cells}")
    for r in runs["plate"]:
        if r["refused"]:
            print("plate refused:", r["reason"])
    city_rec = None
    if args.city:
        city_rec = city(args.planner, args.city)
        print("city:", json.dumps(city_rec))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {"summary": sums, "cases": runs, "city": city_rec}, fh, indent=1, default=float
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
