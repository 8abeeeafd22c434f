"""Plan with SAT-RRT, prune greedily, and certify the result independently.

Run: python examples/02_plan_prune_certify.py
"""

from __future__ import annotations

import sampling
import trajopt
from trajopt.scenes import load_builtin


def main() -> None:
    scene = load_builtin("paper000-env1")
    # max_iterations ends the run at the same point on every machine; the budget (s) is a cap
    result = sampling.plan(scene, planner="sat-rrt", seed=0, budget=30.0, max_iterations=20_000)
    print(f"status {result.status}, {result.nodes} nodes, {result.time_s * 1e3:.1f} ms")
    if result.path is None:
        return
    checker = trajopt.CollisionChecker.from_scene(scene)
    pruned = sampling.prune(result.path.waypoints, checker, speed=scene.vehicle.cruise_speed)
    print(f"length {result.path.length():.0f} m -> pruned {len(pruned)} waypoints")
    cert = trajopt.certify(pruned, scene)
    print(
        f"certificate ok={cert.ok}, min clearance {cert.min_clearance:.1f} m (margin {scene.margin} m)"
    )
    for v in cert.violations:
        print("  violation:", v)


if __name__ == "__main__":
    main()
