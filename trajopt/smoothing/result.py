"""What a smoother returns: the backend's raw output and the certified :class:`SmoothResult`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from trajopt.core.status import Status

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.certificate import Certificate
    from trajopt.core.curve import BSplineCurve, PiecewiseBezier

__all__ = ["BackendOutput", "SmoothResult"]


@dataclass
class BackendOutput:
    """What a backend function hands back to :func:`trajopt.smooth` (not the user).

    Attributes
    ----------
    curve : BSplineCurve or PiecewiseBezier or None
        The curve the backend settled on; ``None`` when it has none (failed
        solve, infeasible problem).
    status : Status
        The backend's own claim: ``ok`` when it believes every limit holds,
        ``infeasible`` when it proved (or believes) the problem has no
        solution, ``solver_error``, ``timeout`` (iteration cap), or
        ``approximate`` for a heuristic that does not aim at every limit.
        :func:`trajopt.smooth` never trusts ``ok``: it certifies the curve.
    backend_status : str
        The solver's raw status text (``"Solve_Succeeded"``, ``"solved"``...).
    iterations : int
        Outer iterations (SQP rounds, gradient steps, refinement rounds).
    timings : dict
        Seconds per phase, e.g. ``{"build": ..., "solve": ...}``.
    message : str
        Why, when not ok (names the limit where it can).
    info : dict
        Backend-specific extras (JSON-serialisable).
    certificate : Certificate or None
        A certificate the backend already computed with :func:`trajopt.certify`
        on exactly this ``curve`` object (saves recomputing it); ``None``
        otherwise.
    """

    curve: BSplineCurve | PiecewiseBezier | None
    status: Status
    backend_status: str = ""
    iterations: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    message: str = ""
    info: dict[str, Any] = field(default_factory=dict)
    certificate: Certificate | None = None


@dataclass(frozen=True)
class SmoothResult:
    """A certified smoothing result.

    Attributes
    ----------
    method : str
        The smoother's registry name.
    status : Status
        ``ok`` only when ``certificate.ok``; otherwise the worst of the
        backend's claim and the certificate's verdict
        (:func:`~trajopt.core.verdict.certificate_status`: flyability limits
        broken -> ``approximate``, a safety limit -> ``solver_error``), or the
        backend's status when there is no curve.
    curve : BSplineCurve or PiecewiseBezier or None
    certificate : Certificate or None
        :func:`trajopt.certify` of ``curve`` against the scene (``None`` without a curve).
    time_s : float
        Wall time of the backend (s), certification excluded.
    timings : dict
        The backend's phases plus ``"certify"``.
    iterations : int
    backend_status : str
    message : str
    violated : tuple of str
        Limits the certificate found broken or could not certify (its
        ``Violation.limit`` values, in order, without repeats).
    info : dict
    """

    method: str
    status: Status
    curve: BSplineCurve | PiecewiseBezier | None
    certificate: Certificate | None
    time_s: float
    timings: dict[str, float]
    iterations: int
    backend_status: str
    message: str
    violated: tuple[str, ...]
    info: dict[str, Any]

    @property
    def ok(self) -> bool:
        """True when the status is ``ok`` (the certificate holds)."""
        return self.status is Status.OK

    def to_stage_dict(self) -> dict[str, Any]:
        """The ``stages.smooth`` entry of ``spec/result.md``."""
        return {
            "status": self.status.value,
            "method": self.method,
            "time_s": round(self.time_s, 6),
            "backend_status": self.backend_status,
            "iterations": int(self.iterations),
            "timings": {k: round(float(v), 6) for k, v in self.timings.items()},
            "violated": list(self.violated),
            **({"message": self.message} if self.message else {}),
        }
