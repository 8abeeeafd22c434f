"""``trajopt compare``: the papers' heuristics against the optimised smoothers, on the same paths.

For every seed the front end runs once (:func:`trajopt.pipeline.plan_and_prune`);
every smoother then gets the *same* pruned polyline and runs the rest of the
pipeline without fallback (:func:`trajopt.pipeline.finish`,
``fallback=False``), so each row is that smoother's own outcome.  The row
``none`` is the pruned polyline itself (the baseline for length).

Figures per run come from the run's final certificate (curve and trajectory
joined, what ``trajopt check`` recomputes): length (of the dense samples of
the final curve, m), maximum curvature (1/m), maximum pitch (deg, 3D),
minimum clearance (m), number of violated limits, duration after retiming
(and mover repair, s), smoothing solve time (the backend's wall time,
certification excluded, s) and retiming time (s).  The table shows the
medians over the seeds of the runs that have the figure, and how many runs
ended ``ok``.  Timings are wall times of one process on a shared machine:
read them as orders of magnitude; ``trajopt bench`` gives ratios.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.pipeline import PipelineResult
    from trajopt.world.scene import Scene

__all__ = ["CompareRow", "CompareRun", "compare", "format_table"]

#: Columns of the table: (key, header, format).
COLUMNS = (
    ("ok", "ok", "{}"),
    ("length", "length m", "{:.5g}"),
    ("max_curvature", "max curv 1/m", "{:.4g}"),
    ("max_pitch_deg", "max pitch deg", "{:.3g}"),
    ("min_clearance", "min clear m", "{:.4g}"),
    ("violations", "violations", "{:.3g}"),
    ("duration_s", "duration s", "{:.4g}"),
    ("solve_s", "solve ms", "{:.3g}"),
    ("retime_s", "retime ms", "{:.3g}"),
)


@dataclass(frozen=True)
class CompareRun:
    """One (seed, smoother) run."""

    seed: int
    smoother: str
    status: str
    length: float | None = None
    max_curvature: float | None = None
    max_pitch_deg: float | None = None
    min_clearance: float | None = None
    violations: int | None = None
    violated: tuple[str, ...] = ()
    duration_s: float | None = None
    solve_s: float | None = None
    retime_s: float | None = None
    message: str = ""

    @classmethod
    def of(cls, seed: int, smoother: str, res: PipelineResult) -> CompareRun:
        """Figures of a finished run (module docstring)."""
        from trajopt.core.verdict import limits_of

        cert = res.certificate
        if cert is None or res.samples is None:
            return cls(seed, smoother, res.status.value, message=_message(res))
        pts = np.asarray(res.samples, float)
        length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if len(pts) > 1 else 0.0
        smooth = res.smooth
        solve = None
        if smoother == "none":
            solve = 0.0
        elif smooth is not None and smooth.result is not None:
            solve = float(smooth.result.time_s)
        elif smooth is not None and smooth.attempts:
            solve = float(smooth.attempts[0].time_s)
        return cls(
            seed,
            smoother,
            res.status.value,
            length=length,
            max_curvature=cert.max_curvature,
            max_pitch_deg=cert.max_pitch_deg,
            min_clearance=cert.min_clearance,
            violations=len(cert.violation_details),
            violated=tuple(limits_of(cert.violation_details)),
            duration_s=None if res.trajectory is None else res.trajectory.duration,
            solve_s=solve,
            retime_s=None if res.retime is None else res.retime.time_s,
            message=_message(res),
        )


def _message(res: PipelineResult) -> str:
    for st in res.stages().values():
        if st.get("status", "ok") != "ok" and st.get("message"):
            return str(st["message"])
    return ""


@dataclass(frozen=True)
class CompareRow:
    """Medians over the seeds for one smoother (``None``: no run has the figure)."""

    smoother: str
    runs: int
    ok: int
    length: float | None
    max_curvature: float | None
    max_pitch_deg: float | None
    min_clearance: float | None
    violations: float | None
    duration_s: float | None
    solve_s: float | None
    retime_s: float | None


def _median(values: list[float | int | None]) -> float | None:
    xs = [float(v) for v in values if v is not None and not math.isnan(float(v))]
    return float(np.median(xs)) if xs else None


def compare(
    scene: Scene,
    *,
    seeds: int = 5,
    planner: str = "sat-rrt",
    budget: float = 1.0,
    stop: str = "first",
    smoothers: list[str] | None = None,
    params: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run every smoother on the same planned paths of ``seeds`` seeds.

    Parameters
    ----------
    scene : Scene
    seeds : int
        Seeds ``0 .. seeds - 1``, >= 1.
    planner, budget, stop, params :
        Passed to the planner (as ``trajopt plan``).
    smoothers : list of str, optional
        Default: ``none`` and every installed smoother
        (:func:`trajopt.pipeline.available_smoothers`).

    Returns
    -------
    dict
        ``{"scene", "planner", "seeds", "rows": [CompareRow...], "runs": [CompareRun...]}``
        as plain dictionaries (non-finite floats stay floats).

    Raises
    ------
    BackendUnavailableError, InvalidParameterError
        Unknown planner or smoother, bad parameters (before planning).
    """
    from trajopt.core.errors import InvalidParameterError
    from trajopt.pipeline import available_smoothers, check_smoother, finish, plan_and_prune

    if int(seeds) < 1:
        raise InvalidParameterError(f"compare.seeds: must be >= 1, got {seeds!r}")
    names = list(dict.fromkeys(smoothers or available_smoothers()))
    for name in names:
        check_smoother(name)
    runs: list[CompareRun] = []
    for seed in range(int(seeds)):
        planned = plan_and_prune(scene, planner, seed, budget, stop, params)
        for name in names:
            res = finish(scene, planned, planner=planner, seed=seed, smoother=name, fallback=False)
            runs.append(CompareRun.of(seed, name, res))
    rows = []
    for name in names:
        mine = [r for r in runs if r.smoother == name]
        rows.append(
            CompareRow(
                smoother=name,
                runs=len(mine),
                ok=sum(r.status == "ok" for r in mine),
                length=_median([r.length for r in mine]),
                max_curvature=_median([r.max_curvature for r in mine]),
                max_pitch_deg=_median([r.max_pitch_deg for r in mine]),
                min_clearance=_median([r.min_clearance for r in mine]),
                violations=_median([r.violations for r in mine]),
                duration_s=_median([r.duration_s for r in mine]),
                solve_s=_median([r.solve_s for r in mine]),
                retime_s=_median([r.retime_s for r in mine]),
            )
        )
    return {
        "scene": scene.name,
        "planner": planner,
        "seeds": int(seeds),
        "rows": [asdict(r) for r in rows],
        "runs": [asdict(r) for r in runs],
    }


def format_table(report: dict[str, Any]) -> str:
    """The report's rows as a Markdown table (medians; ``ok`` as ``count/runs``)."""
    head = ["smoother", *(h for _, h, _ in COLUMNS)]
    lines = [
        f"## trajopt compare {report['scene']} ({report['planner']}, {report['seeds']} seeds, "
        "medians)",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for row in report["rows"]:
        cells = [row["smoother"]]
        for key, _, fmt in COLUMNS:
            v = row[key]
            if key == "ok":
                cells.append(f"{v}/{row['runs']}")
            elif v is None:
                cells.append("-")
            else:
                x = float(v) * (1000.0 if key in ("solve_s", "retime_s") else 1.0)
                cells.append(fmt.format(x))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
