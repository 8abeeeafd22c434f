"""Statuses of every stage's result (``spec/result.md``)."""

from __future__ import annotations

from enum import StrEnum


class Status(StrEnum):
    """Outcome of a stage, ordered from best to worst by :meth:`severity`."""

    OK = "ok"
    APPROXIMATE = "approximate"
    TIMEOUT = "timeout"
    INFEASIBLE = "infeasible"
    SOLVER_ERROR = "solver_error"
    INVALID_INPUT = "invalid_input"

    @property
    def severity(self) -> int:
        """Rank used to pick the worst status of a run (0 is best)."""
        return _ORDER.index(self)

    @staticmethod
    def worst(*statuses: Status | str) -> Status:
        """Return the worst of ``statuses`` (``ok`` when none are given)."""
        parsed = [Status(s) for s in statuses]
        return max(parsed, key=lambda s: s.severity, default=Status.OK)


_ORDER = [
    Status.OK,
    Status.APPROXIMATE,
    Status.TIMEOUT,
    Status.INFEASIBLE,
    Status.SOLVER_ERROR,
    Status.INVALID_INPUT,
]
