"""Planner registry and parameter declarations.

Each planner is a function registered under its name with the parameters it
accepts.  :func:`sampling.plan` validates the user's parameters against the
declaration before anything runs, so an unknown or out-of-range parameter is
an :class:`~trajopt.core.errors.InvalidParameterError` that lists the valid
ones.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from trajopt.core.errors import BackendUnavailableError, InvalidParameterError


@dataclass(frozen=True)
class Param:
    """Declaration of one planner parameter.

    Attributes
    ----------
    name : str
    default : float, int, str or bool
        Value used when the caller does not give one.  ``None`` means "derived
        from the scene" (the planner documents how).
    unit : str
        Unit shown in help (``"m"``, ``"1"``, ``"s"``).
    lo, hi : float or None
        Valid closed range (``None`` = unbounded).  ``lo_open``/``hi_open``
        make an end open.
    choices : tuple or None
        Valid values for a string parameter.
    doc : str
        One-line meaning, with the paper's symbol where it has one.
    """

    name: str
    default: Any
    unit: str = "1"
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[Any, ...] | None = None
    doc: str = ""

    def range_text(self) -> str:
        """The valid values, e.g. ``in (0, 1)`` or ``one of first, budget``."""
        if self.choices is not None:
            return "one of " + ", ".join(map(str, self.choices))
        if isinstance(self.default, bool):
            return "true or false"
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        left = "(" if self.lo_open or self.lo is None else "["
        right = ")" if self.hi_open or self.hi is None else "]"
        return f"in {left}{lo}, {hi}{right}"

    def describe(self) -> str:
        """Human-readable declaration, e.g. ``step (m) in (0, inf), default None``."""
        unit = f" ({self.unit})" if self.unit else ""
        return f"{self.name}{unit} {self.range_text()}, default {self.default!r}"

    def validate(self, value: Any, planner: str) -> Any:
        """Return ``value`` converted, or raise :class:`InvalidParameterError`."""
        if value is None and self.default is None:
            return None
        if self.choices is not None:
            if value not in self.choices:
                raise InvalidParameterError(
                    f"{planner}.{self.name}: must be one of {list(self.choices)}, got {value!r}"
                )
            return value
        if isinstance(self.default, bool):
            if not isinstance(value, (bool, np.bool_)):
                raise InvalidParameterError(
                    f"{planner}.{self.name}: must be true or false, got {value!r}"
                )
            return bool(value)
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise InvalidParameterError(
                f"{planner}.{self.name}: must be a number, got {value!r}"
            ) from None
        if not np.isfinite(v):
            raise InvalidParameterError(f"{planner}.{self.name}: must be finite, got {value!r}")
        bad_lo = self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo)
        bad_hi = self.hi is not None and (v >= self.hi if self.hi_open else v > self.hi)
        if bad_lo or bad_hi:
            raise InvalidParameterError(
                f"{planner}.{self.name}: must be {self.range_text()}, got {value!r}"
            )
        if isinstance(self.default, int) and not isinstance(self.default, bool):
            if v != int(v):
                raise InvalidParameterError(
                    f"{planner}.{self.name}: must be an integer, got {value!r}"
                )
            return int(v)
        return v


@dataclass(frozen=True)
class PlannerSpec:
    """A registered planner: its function, parameters and documentation."""

    name: str
    fn: Callable[..., Any]
    params: tuple[Param, ...] = field(default_factory=tuple)
    summary: str = ""

    def resolve(self, given: dict[str, Any]) -> dict[str, Any]:
        """Validate ``given`` against the declaration and fill defaults.

        Returns a new dict every call.  The result for a given set of
        (hashable) values is cached (:data:`_RESOLVED`): validation costs
        5-15 us per call, most of :func:`sampling.plan`'s fixed cost on an easy
        query (issue 9); a failing set is never cached, so it raises every time.
        """
        if not given:  # the defaults (the common call): no key to build
            hit = _DEFAULTS.get(self.name)
            if hit is None or hit[0] is not self:
                hit = _DEFAULTS[self.name] = (self, self._resolve({}))
            return dict(hit[1])
        try:
            # (the type is part of the key: 1 == 1.0 == True, but they validate differently)
            key = (self.name, id(self), tuple(sorted((k, type(v), v) for k, v in given.items())))
            hit = _RESOLVED.get(key)
        except TypeError:  # an unhashable value: validate it every time
            return self._resolve(given)
        if hit is None:
            hit = self._resolve(given)
            if len(_RESOLVED) >= 1024:
                _RESOLVED.clear()
            _RESOLVED[key] = hit
        return dict(hit)

    def _resolve(self, given: dict[str, Any]) -> dict[str, Any]:
        known = {p.name: p for p in self.params}
        unknown = sorted(set(given) - set(known))
        if unknown:
            valid = "; ".join(p.describe() for p in self.params) or "none"
            raise InvalidParameterError(
                f"{self.name}: unknown parameter {unknown[0]!r} (valid: {valid})"
            )
        out = {}
        for name, p in known.items():
            out[name] = p.validate(given[name], self.name) if name in given else p.default
        return out


_PLANNERS: dict[str, PlannerSpec] = {}
#: ``(planner, id(spec), sorted (name, type, value))`` -> resolved parameters (see ``resolve``).
_RESOLVED: dict[tuple[Any, ...], dict[str, Any]] = {}
#: planner name -> (its spec, its default parameters) (``resolve({})``).
_DEFAULTS: dict[str, tuple[PlannerSpec, dict[str, Any]]] = {}


def register_planner(
    name: str, params: tuple[Param, ...] = (), summary: str = ""
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator registering a planner function under ``name``."""

    def deco(fn: Callable[..., Any]) -> Callable[..., Any]:
        _PLANNERS[name] = PlannerSpec(
            name, fn, tuple(params), summary or (fn.__doc__ or "").strip().split("\n")[0]
        )
        return fn

    return deco


def get_planner(name: str) -> PlannerSpec:
    """Return the planner registered as ``name``.

    A built-in planner's module is imported on first use, and only that
    module (:data:`BUILTIN_PLANNERS`): a run compiles and loads only what its
    planner needs.

    Raises
    ------
    BackendUnavailableError
        With the list of registered planners when ``name`` is unknown.
    """
    if name not in _PLANNERS:
        module = BUILTIN_PLANNERS.get(name)
        if module is not None:
            importlib.import_module(module)
        else:
            _load_builtin()  # all of them, for the list in the message
    try:
        return _PLANNERS[name]
    except KeyError:
        raise BackendUnavailableError(
            f"planner: unknown planner {name!r} (available: {', '.join(sorted(_PLANNERS))})"
        ) from None


def planners() -> dict[str, PlannerSpec]:
    """All registered planners by name (imports every built-in planner module)."""
    _load_builtin()
    return dict(sorted(_PLANNERS.items()))


def _load_builtin() -> None:
    for mod in dict.fromkeys(BUILTIN_PLANNERS.values()):
        importlib.import_module(mod)


#: Built-in planner name -> the module whose import registers it.
BUILTIN_PLANNERS: dict[str, str] = {
    "rrt": "sampling.rrt",
    "goal-rrt": "sampling.rrt",
    "rrt-star": "sampling.rrt",
    "improved-rrt-star": "sampling.rrt",
    "birrt": "sampling.bidirectional",
    "rrt-connect": "sampling.bidirectional",
    "sat-rrt": "sampling.sat_rrt",
    "dynamic-rrt": "sampling.dynamic_rrt",
}
