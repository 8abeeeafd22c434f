"""What :func:`trajopt.retime` returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from trajopt.core.status import Status

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.core.trajectory import SampledTrajectory
    from trajopt.timing.trajectory import TimedTrajectory

__all__ = ["TimedResult"]


@dataclass(frozen=True)
class TimedResult:
    """A retiming result.

    Attributes
    ----------
    status : Status
        ``ok``: the profile keeps the limits at every grid point by
        construction, within ``grid_tol`` of them at ``check_factor`` times
        denser points (hence inside the vehicle's own limits), and the
        Hermite samples :attr:`sampled` keep them too.  ``infeasible``: no
        profile meets the boundary speeds (``v_end`` unreachable, ``v_start``
        above the limit...), named in :attr:`message`.  ``solver_error``:
        toppra failed, or the grid refinement did not converge within its
        caps.  ``invalid_input``: a curve of zero length.
    trajectory : TimedTrajectory or None
        ``None`` unless ``ok``.
    sampled : SampledTrajectory or None
        The samples for the result file (``spec/result.md`` ``trajectory``);
        ``None`` unless ``ok``.
    time_s : float
        Wall time of the whole retiming (s).
    backend_status : str
        toppra's outcome (``"Ok"``, ``"FailUncontrollable"``, ...).
    message : str
        Why, when not ok.
    grid_points : int
        Grid points of the final TOPPRA problem.
    refinements : int
        Grid refinement rounds used.
    timings : dict
        Seconds per phase (``geometry``, ``solve``, ``check``, ``sample``).
    info : dict
        Figures: ``length_m``, ``max_speed``/``max_accel`` found by the dense
        check (m/s, m/s^2), the limits the problem used, the model.
    """

    status: Status
    trajectory: TimedTrajectory | None
    sampled: SampledTrajectory | None
    time_s: float
    backend_status: str
    message: str = ""
    grid_points: int = 0
    refinements: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when the status is ``ok``."""
        return self.status is Status.OK

    @property
    def duration_s(self) -> float | None:
        """Duration of the trajectory (s), ``None`` without one."""
        return None if self.trajectory is None else self.trajectory.duration

    def to_stage_dict(self) -> dict[str, Any]:
        """The ``stages.retime`` entry of ``spec/result.md``."""
        d: dict[str, Any] = {
            "status": self.status.value,
            "time_s": round(self.time_s, 6),
            "duration_s": None if self.duration_s is None else float(self.duration_s),
            "backend_status": self.backend_status,
            "grid_points": int(self.grid_points),
            "refinements": int(self.refinements),
            "timings": {k: round(float(v), 6) for k, v in self.timings.items()},
        }
        for k in ("max_speed", "max_accel"):
            if self.info.get(k) is not None:
                d[k] = float(self.info[k])
        if self.message:
            d["message"] = self.message
        return d
