"""``trajopt bench collision``: the compiled checker against its peers.

Measured in one run on the same points:

1. throughput of batch point queries (``is_free``) against 30 oriented boxes,
   against (a) the vectorised numpy implementation of the same exact test
   (:mod:`trajopt.world.reference`, the certificate's code path) and (b)
   python-fcl's ``DynamicAABBTreeCollisionManager`` queried once per point
   with a sphere object moved there, the way a Python user drives FCL (FCL
   timed on the first 20,000 points and scaled; targets: >= 5x numpy,
   >= 10x FCL);
2. per-query time at 10,000 obstacles divided by that at 30, with the
   workspace scaled so the obstacle density stays the same (target <= 3);
3. memory held for 100,000 obstacles: the checker's arrays (``nbytes``) and
   the growth of the process's resident set while building it (target
   < 500 MB).

Each timing is the best of several repeats (``time.perf_counter``), after a
warm-up call that also triggers numba compilation.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from trajopt.world.obstacles import Box, Obstacle, pack_obstacles

#: Vehicle radius used for every query (m).
RADIUS = 0.3


def random_boxes(
    n: int, rng: np.random.Generator, density_side: float = 20.0
) -> tuple[list[Obstacle], float]:
    """``n`` random oriented boxes at the density of 30 boxes in a ``density_side`` cube.

    Returns the boxes and the side length L of the cube they fill (m);
    ``L = density_side * (n / 30) ** (1/3)``.
    """
    side = density_side * (n / 30.0) ** (1.0 / 3.0)
    centers = rng.uniform(0.0, side, size=(n, 3))
    sizes = rng.uniform(0.5, 3.0, size=(n, 3))
    rpys = rng.uniform(-180.0, 180.0, size=(n, 3))
    return [Box(c, s, r) for c, s, r in zip(centers, sizes, rpys, strict=True)], side


def _best_time(fn: Callable[[], Any], repeats: int) -> float:
    fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _rss_bytes() -> int:
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[1])
        import os

        return pages * os.sysconf("SC_PAGE_SIZE")
    except OSError:  # pragma: no cover - non-Linux
        import resource

        return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def _fcl_free(boxes: list[Obstacle], points: np.ndarray) -> Callable[[], np.ndarray]:
    import fcl

    objs = []
    for b in boxes:
        assert isinstance(b, Box)
        tf = fcl.Transform(b.rotation, b.center)
        objs.append(fcl.CollisionObject(fcl.Box(*b.size), tf))
    manager = fcl.DynamicAABBTreeCollisionManager()
    manager.registerObjects(objs)
    manager.setup()
    sphere = fcl.CollisionObject(fcl.Sphere(RADIUS), fcl.Transform())

    def run() -> np.ndarray:
        out = np.empty(len(points), dtype=bool)
        for i, p in enumerate(points):
            sphere.setTranslation(p)
            data = fcl.CollisionData()
            manager.collide(sphere, data, fcl.defaultCollisionCallback)
            out[i] = not data.result.is_collision
        return out

    return run


def run(quick: bool = False) -> str:
    """Run the suite, print and return the Markdown report."""
    from rich.console import Console

    from trajopt.world.collision import CollisionChecker
    from trajopt.world.reference import min_signed_distance

    con = Console()
    rng = np.random.default_rng(0)
    n_points = 20_000 if quick else 200_000
    repeats = 3 if quick else 5
    rows: list[tuple[str, str, str, str]] = []

    # 1. throughput against 30 oriented boxes
    boxes, side = random_boxes(30, rng)
    checker = CollisionChecker(pack_obstacles(boxes, 3), radius=RADIUS)
    pts = rng.uniform(0.0, side, size=(n_points, 3))
    ours = checker.is_free(pts)
    t_ours = _best_time(lambda: checker.is_free(pts), repeats)

    def numpy_free() -> np.ndarray:
        return min_signed_distance(boxes, pts)[0] >= RADIUS

    ref = numpy_free()
    if not np.array_equal(ours, ref):
        raise RuntimeError(
            f"checker and numpy reference disagree on {int(np.sum(ours != ref))} points"
        )
    t_np = _best_time(numpy_free, repeats)
    rows.append(
        (
            "point queries vs 30 boxes: trajopt",
            f"{n_points / t_ours / 1e6:.2f} M/s",
            "",
            "agrees with numpy on all points",
        )
    )
    rows.append(
        (
            "  speed-up over numpy (vectorised exact)",
            f"{t_np / t_ours:.1f}x",
            ">= 5x",
            _verdict(t_np / t_ours >= 5),
        )
    )
    try:
        n_fcl = min(n_points, 20_000)
        fcl_run = _fcl_free(boxes, pts[:n_fcl])
        fcl_res = fcl_run()
        t_fcl = _best_time(fcl_run, max(1, repeats // 2)) * (n_points / n_fcl)
        agree = float(np.mean(fcl_res == ours[:n_fcl]))
        rows.append(
            (
                "  speed-up over python-fcl manager",
                f"{t_fcl / t_ours:.1f}x",
                ">= 10x",
                _verdict(t_fcl / t_ours >= 10) + f" (agreement {agree:.4%})",
            )
        )
    except ImportError:
        rows.append(
            (
                "  speed-up over python-fcl manager",
                "n/a",
                ">= 10x",
                "python-fcl missing: pip install 'trajopt-uav[bench]'",
            )
        )

    # 2. scaling at constant density
    per_query = {}
    for n in (30, 10_000):
        obs, side_n = random_boxes(n, np.random.default_rng(n))
        ch = CollisionChecker(pack_obstacles(obs, 3), radius=RADIUS)
        q = np.random.default_rng(n + 1).uniform(0.0, side_n, size=(n_points, 3))
        per_query[n] = _best_time(lambda ch=ch, q=q: ch.is_free(q), repeats) / n_points
    ratio = per_query[10_000] / per_query[30]
    rows.append(
        (
            "per-query time 10,000 / 30 obstacles (same density)",
            f"{ratio:.2f}",
            "<= 3",
            _verdict(ratio <= 3)
            + f" ({per_query[30] * 1e9:.0f} ns vs {per_query[10_000] * 1e9:.0f} ns)",
        )
    )

    # 3. memory at 100,000 obstacles
    n_big = 20_000 if quick else 100_000
    obs, _ = random_boxes(n_big, np.random.default_rng(7))
    rss0 = _rss_bytes()
    big = CollisionChecker(pack_obstacles(obs, 3), radius=RADIUS)
    rss1 = _rss_bytes()
    rows.append(
        (
            f"memory for {n_big:,} obstacles",
            f"{big.nbytes / 2**20:.1f} MB arrays, {max(rss1 - rss0, 0) / 2**20:.1f} MB RSS growth",
            "< 500 MB",
            _verdict(max(big.nbytes, rss1 - rss0) < 500 * 2**20),
        )
    )

    header = "| measure | value | target | verdict |\n|---|---|---|---|\n"
    text = "## trajopt bench collision" + (" (quick)" if quick else "") + "\n\n" + header
    text += "\n".join(f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows) + "\n"
    from rich.table import Table

    table = Table(title="trajopt bench collision" + (" (quick)" if quick else ""))
    for col in ("measure", "value", "target", "verdict"):
        table.add_column(col)
    for r in rows:
        table.add_row(*r)
    con.print(table)
    return text


def _verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"
