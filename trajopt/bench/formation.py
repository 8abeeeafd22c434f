"""``trajopt bench formation``: the follower QP, per step and for a whole formation.

Measured in one run, on one deterministic flight:

1. a leader flying 2,000 control steps (dt = 0.5 s, 50 m/s, a gentle zigzag
   filleted at 500 m) through a 50 km corridor with 16 threat zones placed
   on the followers' lines, and 4 followers (paper 000's offset and three
   more, separation 100 m, the paper's gains) flown by
   :func:`trajopt.fly_formation` with osqp kept warm: total wall and CPU
   time of the rollout (target <= 3 s), the median and p99 of one follower
   step (QP update + solve + residual check, excluding each follower's
   first, cold step; target median <= 0.3 ms), over all steps and over the
   steps that called osqp (when the APF command meets every row it is the
   exact optimum and no solver is called);
2. every QP of that flight (recorded, in order) replayed by each installed
   solver: ``osqp`` warm (a fresh :class:`~trajopt.formation.qp.StepQP`
   per follower, as the rollout uses it) and every ``qpsolvers`` solver,
   cold, through :func:`qpsolvers.solve_qp` (its conversions included):
   median and p99 per solve, failures (a point failing the residual check,
   or none), and the largest difference of the command from osqp's.

Timings are ``time.perf_counter`` per call on a shared machine, and the
CPU time (``time.process_time``) beside them, which does not depend on the
load; the rollout is repeated (3 times, 1 with ``--quick``) and its median
reported.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from trajopt.core.trajectory import SampledTrajectory

#: Control steps of the flight (``--quick``: 500).
STEPS = 2000
DT = 0.5
SPEED = 50.0
OFFSETS = [
    [-150.0, -150.0, -150.0],
    [-150.0, 150.0, -150.0],
    [-300.0, 0.0, 0.0],
    [-150.0, 0.0, 150.0],
]


def bench_scene(steps: int = STEPS) -> tuple[Any, SampledTrajectory]:
    """The corridor scene and its leader (deterministic)."""
    from trajopt.formation.leader import fillet_trajectory
    from trajopt.world.scene import scene_from_dict

    length = steps * DT * SPEED * 1.02 + 2000.0
    n = max(2, int(length // 2500))
    xs = np.linspace(1000.0, length - 1000.0, n + 1)
    ys = np.where(np.arange(n + 1) % 2 == 0, -150.0, 150.0)
    ys[0] = ys[-1] = 0.0
    way = np.c_[xs, ys, np.full(n + 1, 700.0)]
    obstacles = []
    for i, x in enumerate(np.linspace(3000.0, length - 3000.0, 16)):
        side = 1.0 if i % 2 == 0 else -1.0
        r = 600.0
        obstacles.append(
            {
                "cylinder": {
                    "center": [float(x), float(side * (150 + 210 + r + 60))],
                    "radius": r,
                    "z": [0, 2000],
                }
            }
        )
    sc = scene_from_dict(
        {
            "version": 1,
            "name": "bench-formation",
            "bounds": {"min": [0, -4000, 0], "max": [float(length + 1000), 4000, 2000]},
            "altitude": [100, 1500],
            "start": way[0].tolist(),
            "goal": way[-1].tolist(),
            "margin": 200,
            "vehicle": {
                "radius": 10,
                "max_pitch_deg": 20,
                "min_turn_radius": 400,
                "max_speed": 60,
                "max_accel": 8,
                "cruise_speed": 50,
            },
            "obstacles": obstacles,
            "formation": {"followers": [{"offset": o} for o in OFFSETS], "separation": 100},
        }
    )
    lead = fillet_trajectory(way, 500.0, SPEED, DT)
    # cut to the number of steps asked for
    t_end = min(float(lead.t[-1]), steps * DT)
    keep = lead.t <= t_end + 1e-9
    lead = SampledTrajectory(
        lead.t[keep], lead.position[keep], lead.velocity[keep], lead.acceleration[keep]
    )
    return sc, lead


def _replay(
    solver: str, log: list[list[tuple[np.ndarray, ...]]], mask: np.ndarray, P: np.ndarray
) -> dict[str, Any]:
    from trajopt.formation.qp import StepQP

    times: list[float] = []
    fails = 0
    sols: list[np.ndarray | None] = []
    for follower in log:
        qp = StepQP(P, mask, solver=solver)
        for j, (q, A, lo, hi) in enumerate(follower):
            out = qp.solve(q, A, lo, hi)
            if j > 0:
                times.append(out.time_s)
            if out.status != "solved":
                fails += 1
            sols.append(None if out.z is None else out.z[:3])
    t = np.asarray(times)
    return {
        "median": float(np.median(t)),
        "p99": float(np.percentile(t, 99)),
        "fails": fails,
        "sols": sols,
    }


def run(quick: bool = False) -> str:
    """Run the suite, print and return the Markdown report."""
    from rich.console import Console

    from trajopt.formation import fly_formation
    from trajopt.formation.qp import available_solvers

    con = Console()
    steps = 500 if quick else STEPS
    sc, lead = bench_scene(steps)
    repeats = 1 if quick else 3
    walls, cpus = [], []
    res = None
    for r in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        res = fly_formation(lead, sc, dt=DT, certify=False, record_qp=(r == 0))
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
        if r == 0:
            first = res
    assert res is not None
    st = np.concatenate([tr.solve_time_s[1:] for tr in first.followers])
    called = np.concatenate([tr.iterations[1:] > 0 for tr in first.followers])
    sq = st[called]
    sc_ = np.concatenate([tr.solve_cpu_s[1:] for tr in first.followers])
    cq = sc_[called]
    m = first.metrics
    n_steps = int(first.times.size - 1)
    lines = [
        f"# trajopt bench formation ({len(OFFSETS)} followers x {n_steps} steps, dt {DT} s)",
        "",
        "| figure | value | target |",
        "|---|---|---|",
        f"| rollout wall time, median of {repeats} | {np.median(walls):.2f} s | <= 3 s |",
        f"| rollout CPU time, median of {repeats} | {np.median(cpus):.2f} s | |",
        f"| one follower step, median (all steps) | {1e3 * np.median(st):.3f} ms | <= 0.3 ms |",
        f"| one follower step, p99 (all steps) | {1e3 * np.percentile(st, 99):.3f} ms | |",
        f"| steps that called osqp (the APF command infeasible) | {int(called.sum())} of {called.size} | |",
        f"| one osqp step (warm), median | {1e3 * np.median(sq):.3f} ms | <= 0.3 ms |"
        if sq.size
        else "| one osqp step (warm), median | - | |",
        f"| one osqp step (warm), p99 | {1e3 * np.percentile(sq, 99):.3f} ms | |"
        if sq.size
        else "| one osqp step (warm), p99 | - | |",
        f"| one osqp step (warm), CPU time, median / p99 | {1e3 * np.median(cq):.3f} / "
        f"{1e3 * np.percentile(cq, 99):.3f} ms | <= 0.3 ms |"
        if cq.size
        else "| one osqp step (warm), CPU time | - | |",
        f"| steps solved / slack / repaired / fallback | {m['steps'] - m['slack_steps'] - m['repaired_steps'] - m['fallback_steps']} / {m['slack_steps']} / {m['repaired_steps']} / {m['fallback_steps']} | |",
        f"| backup solves (clarabel) | {m['backup_solves']} | |",
        f"| osqp steps answered by the reduced QP / full QP needed | "
        f"{m.get('reduced_qp_solves', 0)} / {m.get('reduced_qp_misses', 0)} | |",
        f"| min distance to threats before / after APF | {m['min_distance_before']:.1f} / {m['min_distance_after']:.1f} m | |",
        f"| min separation | {m['min_separation']:.1f} m | >= 100 m |",
        "",
        "Every recorded QP of the first rollout replayed by each installed solver (per solve; "
        "qpsolvers backends are called cold through `qpsolvers.solve_qp`, conversions included):",
        "",
        "| solver | median | p99 | failures | max |a - a_osqp| |",
        "|---|---|---|---|---|",
    ]
    step0 = first.qp_log
    assert step0 is not None
    from trajopt.formation.step import FollowerStep

    probe = FollowerStep(
        dt=first.dt,
        n_others=len(OFFSETS),
        max_obstacles=first.options.max_obstacles,
        max_speed=sc.vehicle.max_speed,
        max_accel=sc.vehicle.max_accel,
        max_pitch_deg=sc.vehicle.max_pitch_deg,
        min_turn_radius=sc.vehicle.min_turn_radius,
        box_lo=np.zeros(3),
        box_hi=np.ones(3),
        clearance=1.0,
        separation=1.0,
        facets=first.options.facets,
        slack_scale=first.options.slack_scale,
        min_speed=1.0,
    )
    mask, P = probe.qp.mask, probe.qp.P_diag
    ref = None
    for solver in available_solvers():
        name = solver.split(":", 1)[-1] if solver != "osqp" else "osqp"
        label = "osqp (warm)" if solver == "osqp" else f"{name} (qpsolvers, cold)"
        try:
            out = _replay(name if solver != "osqp" else "osqp", step0, mask, P)
        except Exception as exc:  # a solver that cannot take the problem at all
            lines.append(f"| {label} | - | - | all ({type(exc).__name__}) | - |")
            continue
        if ref is None:
            ref = out["sols"]
        diffs = [
            float(np.max(np.abs(a - b)))
            for a, b in zip(out["sols"], ref, strict=True)
            if a is not None and b is not None
        ]
        lines.append(
            f"| {label} | {1e3 * out['median']:.3f} ms | {1e3 * out['p99']:.3f} ms | "
            f"{out['fails']} of {len(out['sols'])} | {max(diffs, default=0.0):.2e} m/s^2 |"
        )
    text = "\n".join(lines) + "\n"
    con.print(text)
    return text
