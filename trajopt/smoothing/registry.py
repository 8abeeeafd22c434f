"""Registry of smoothers: name -> backend module, entry point and what it needs installed.

A backend is a module with a function ``fn(problem, options) -> BackendOutput``
and a frozen dataclass of options (validated in its ``__post_init__``, one-line
:class:`~trajopt.core.errors.InvalidParameterError` naming ``<method>.<field>``,
the value and the rule).  Modules are imported only when their smoother is used,
so ``import trajopt`` never loads casadi, osqp or cvxpy.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from trajopt.core.errors import BackendUnavailableError, InvalidParameterError

__all__ = ["SMOOTHERS", "SmootherSpec", "available_smoothers", "get_smoother"]


@dataclass(frozen=True)
class SmootherSpec:
    """Declaration of one smoother.

    Attributes
    ----------
    name : str
        Registry name (``trajopt plan --smoother NAME``).
    module : str
        Module holding the backend.
    function : str
        Entry point ``fn(problem: SmoothProblem, options) -> BackendOutput``.
    options : str
        Name of the options dataclass in ``module``.
    requires : tuple of str
        Import names the backend needs (checked with ``importlib.util.find_spec``).
    extra : str
        What to install when one is missing.
    summary : str
        One line: what it does, with the paper section.
    """

    name: str
    module: str
    function: str
    options: str
    requires: tuple[str, ...] = ()
    extra: str = "pip install trajopt-uav"
    summary: str = ""

    def installed(self) -> bool:
        """True when every module of :attr:`requires` can be imported."""
        return all(importlib.util.find_spec(m) is not None for m in self.requires)

    def load(self) -> tuple[Callable[..., Any], type]:
        """The entry point and the options class (imports the backend module)."""
        mod = importlib.import_module(self.module)
        return getattr(mod, self.function), getattr(mod, self.options)

    def make_options(self, kwargs: dict[str, Any]) -> Any:
        """Options object from keyword arguments; unknown names are an error listing valid ones."""
        _, cls = self.load()
        valid = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(kwargs) - set(valid))
        if unknown:
            raise InvalidParameterError(
                f"{self.name}.{unknown[0]}: unknown option (valid: {', '.join(valid) or 'none'})"
            )
        return cls(**kwargs)


#: Every smoother trajopt knows, in the order of ``trajopt compare``'s table.
SMOOTHERS: dict[str, SmootherSpec] = {
    s.name: s
    for s in (
        SmootherSpec(
            "bezier",
            "trajopt.smoothing.bezier",
            "smooth_bezier",
            "BezierOptions",
            summary="paper 000 §2.3: cubic Bezier corner blends sized for the turn radius",
        ),
        SmootherSpec(
            "bspline",
            "trajopt.smoothing.bspline",
            "smooth_bspline",
            "BSplineOptions",
            summary="paper 001 §2.3: cubic B-spline with gradient-descent obstacle correction",
        ),
        SmootherSpec(
            "casadi",
            "trajopt.smoothing.casadi_nlp",
            "smooth_casadi",
            "CasadiOptions",
            requires=("casadi",),
            summary="NLP over the control points with hard limits, IPOPT (casadi)",
        ),
        SmootherSpec(
            "osqp",
            "trajopt.smoothing.osqp_sqp",
            "smooth_osqp",
            "OsqpOptions",
            requires=("qpsolvers", "osqp"),
            summary="safe corridors + sequential QP (qpsolvers, osqp by default)",
        ),
    )
}


def available_smoothers() -> list[str]:
    """Names of the smoothers whose backend module exists and whose requirements are installed."""
    out = []
    for name, spec in SMOOTHERS.items():
        if spec.installed() and importlib.util.find_spec(spec.module) is not None:
            out.append(name)
    return out


def get_smoother(name: str) -> SmootherSpec:
    """The spec of ``name``.

    Raises
    ------
    BackendUnavailableError
        Unknown name, or its backend is not installed (the message lists what
        is available and what to install).
    """
    spec = SMOOTHERS.get(name)
    if spec is None:
        raise BackendUnavailableError(
            f"smoother: unknown smoother {name!r} (available: {', '.join(available_smoothers())})"
        )
    if not spec.installed() or importlib.util.find_spec(spec.module) is None:
        missing = [m for m in spec.requires if importlib.util.find_spec(m) is None]
        raise BackendUnavailableError(
            f"smoother: {name!r} is not installed (missing: {', '.join(missing) or spec.module}; "
            f"{spec.extra}; available: {', '.join(available_smoothers())})"
        )
    return spec
