"""Sampling front end: planners and pruning.

Depends only on :mod:`trajopt.world` and :mod:`trajopt.core`.  Planners are
registered by name (``sampling.planners()``) and run through
:func:`sampling.plan`.
"""

from __future__ import annotations

import importlib

TYPE_CHECKING = False  # (``typing`` is not imported at run time: see trajopt/__init__.py)
if TYPE_CHECKING:  # pragma: no cover
    from typing import Any

_EXPORTS = {
    "plan": "sampling.api",
    "Problem": "sampling.api",
    "PlanResult": "sampling.api",
    "PlannerOutput": "sampling.api",
    "planners": "sampling.registry",
    "get_planner": "sampling.registry",
    "Param": "sampling.registry",
    "prune": "sampling.pruning",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'sampling' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
