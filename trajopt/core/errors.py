"""Exception hierarchy.

Every misuse or bad input raises a subclass of :class:`TrajoptError`; the
CLI turns any of them into one line on stderr and exit code 2.  Expected
outcomes (a planner that runs out of time, an infeasible problem) are
statuses, not exceptions.
"""

from __future__ import annotations

from typing import Any


def format_value(value: Any) -> str:
    """Render ``value`` compactly for an error message (numpy arrays as lists)."""
    try:
        import numpy as np

        if isinstance(value, np.ndarray):
            value = value.tolist()
    except ImportError:  # pragma: no cover - numpy is a hard dependency
        pass
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


class TrajoptError(Exception):
    """Base class of every error trajopt raises on misuse or bad input."""


class SceneError(TrajoptError, ValueError):
    """A scene file or scene dictionary breaks a rule of ``spec/scene.md``.

    Parameters
    ----------
    path : str
        Key path of the offending field, e.g. ``"obstacles[3].radius"``.
    rule : str
        The rule that is broken, e.g. ``"must be > 0"``.
    value : object, optional
        The offending value; rendered as ``", got <value>"``.
    source : str, optional
        File the scene came from; prefixed to the message.
    """

    _MISSING = object()

    def __init__(
        self, path: str, rule: str, value: Any = _MISSING, source: str | None = None
    ) -> None:
        self.path = path
        self.rule = rule
        self.value = value
        self.source = source
        msg = f"{path}: {rule}" if path else rule
        if value is not SceneError._MISSING:
            msg += f", got {format_value(value)}"
        if source:
            msg = f"{source}: {msg}"
        super().__init__(msg)


class InvalidParameterError(TrajoptError, ValueError):
    """An unknown or out-of-range parameter of a planner, backend or command."""


class BackendUnavailableError(TrajoptError, LookupError):
    """A backend (planner, smoother, solver) is unknown or not installed."""


class ResultFileError(TrajoptError, ValueError):
    """A result file breaks ``spec/result.md``."""
