"""Load a built-in scene and query the exact collision checker.

Run: python examples/01_scene_and_collision.py
"""

from __future__ import annotations

import numpy as np

import trajopt
from trajopt.scenes import load_builtin


def main() -> None:
    scene = load_builtin("paper001-3d-simple")
    print(
        f"{scene.name}: {scene.dim}D, {len(scene.obstacles)} obstacles, inflation {scene.inflation} m"
    )
    checker = trajopt.CollisionChecker.from_scene(scene)
    rng = np.random.default_rng(0)
    pts = rng.uniform(scene.bounds_min, scene.bounds_max, size=(10_000, scene.dim))
    free = checker.is_free(pts)
    d, _grad = checker.distance(pts[:3], gradient=True)
    print(f"free fraction of 10,000 random points: {free.mean():.3f}")
    print("signed distance of three points (m):", np.round(d, 3))
    print("straight start->goal segment free:", checker.segment_free(scene.start, scene.goal))
    hit = checker.first_hit(scene.start, scene.goal)
    if hit is not None:
        print(
            f"first hit at s = {hit.s:.4f} (point {np.round(hit.point, 3)}), obstacle {hit.obstacle}"
        )


if __name__ == "__main__":
    main()
