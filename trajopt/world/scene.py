"""The scene: workspace, start and goal, vehicle limits, obstacles, formation.

A scene file (``spec/scene.md``, version 1) is read by :func:`load_scene`
(YAML for ``.yaml``/``.yml``, JSON for ``.json``, otherwise YAML, which also
reads JSON) or a dictionary by :func:`scene_from_dict`, validated at this
boundary, and turned into the immutable :class:`Scene`.  :meth:`Scene.to_dict`
writes it back: ``scene_from_dict(s.to_dict()) == s``.

Validation happens in two layers.  Pydantic models (``extra='forbid'``) check
the structure -- unknown keys, missing keys, types, finite numbers, positive
radii, sizes and limits; then the rules that involve more than one key are
checked in file order (dimension, bounds, altitude band, start and goal,
vehicle, obstacles, formation, and finally start and goal against the
inflated obstacles).  The first broken rule raises one
:class:`~trajopt.core.errors.SceneError` whose one-line message names the key
path, the rule and the value as written in the file, e.g.
``scene.yaml: obstacles[2].sphere.radius: must be > 0, got -2``.

Defaults and choices where ``spec/scene.md`` is silent
-----------------------------------------------------
* An optional key given as ``null`` means the same as the key left out (a
  YAML ``obstacles:`` whose items are all commented out is an empty list).
* Defaults: ``margin`` 0; ``vehicle.radius`` 0; every other vehicle limit
  ``None`` (no limit); ``obstacles`` empty; box ``rpy_deg`` ``[0, 0, 0]``;
  rectangle ``angle_deg`` 0; obstacle ``velocity`` ``None`` (static);
  ``formation.separation`` ``None`` (no minimum); ``formation.gains``
  ``k0 = 5, c = 0.1, m = 1e10`` (paper 000), each key separately.
* :meth:`Scene.to_dict` leaves out every optional key whose value is its
  default, so a key absent from the file stays absent (an explicit default,
  e.g. ``margin: 0``, is dropped too: it carries no information).
* Numbers: integers are accepted where floats are expected (and stored as
  floats); booleans and numeric strings (``"5"``) are not.
* Polyhedron and polygon ``vertices`` are kept as written (not reduced to
  the hull's extreme points), so they round-trip unchanged.
* Flatness rule: a polyhedron or polygon whose hull has ``minimum width /
  diameter < 1e-6`` (:data:`trajopt.world.hull.MIN_RELATIVE_WIDTH`; the
  width must also be at least 1000 times the merge tolerance, which only
  matters for hulls far from the origin) is refused with one line naming
  ``obstacles[i].<kind>.vertices``, the width and the diameter.  The rule
  is decided at load for every hull; a polyhedron's faces themselves are
  built on first use (:meth:`~trajopt.world.obstacles.Polyhedron.deferred`,
  after the batch screen :func:`~trajopt.world.hull.certainly_solid`), so a
  big file loads without running qhull on each of them.
* ``name`` must be a non-empty string.  ``margin`` and ``vehicle.radius`` may
  be 0; every other radius, size, limit, gain and ``separation`` must be > 0.
* Angle ranges: ``0 < vehicle.max_pitch_deg <= 90`` (a climb angle is at most
  90 degrees) and ``0 < vehicle.max_turn_deg <= 180`` (a heading change is at
  most 180 degrees); ``rpy_deg`` and ``angle_deg`` may be any finite number
  (orientations are periodic).
* ``vehicle.cruise_speed <= vehicle.max_speed`` when both are given.
* The bounds are closed (a start on the boundary of the box is inside); the
  altitude band is open, ``H_min < z < H_max``, as the spec writes it.  The
  band need not lie inside ``bounds``.
* A start or goal is "inside" an obstacle inflated by
  ``r = vehicle.radius + margin`` when its signed distance to the obstacle
  (:func:`trajopt.world.reference.min_signed_distance`) is ``< r - tau``,
  with the explicit tolerance ``tau`` of :func:`boundary_tolerance`
  (``1e-9`` of the coordinate magnitude, the inflation and 1 m); within
  ``tau`` of the inflated surface a point touches it, which is allowed, as
  for the collision checker.  The start is checked against
  every obstacle at ``t = 0``.  The goal is checked against the *static*
  obstacles only: when the vehicle arrives there depends on the path and its
  timing, unknown at load time, so a moving obstacle that covers the goal at
  ``t = 0`` may have left by then (and one that is elsewhere may arrive);
  moving obstacles are the job of the planner and the certificate.  An
  obstacle whose velocity is all zeros counts as static.
* ``formation.followers`` is required in a formation and has at least one
  item.  The nominal formation must respect itself: the leader (offset 0)
  and every follower are at least ``separation`` apart, or distinct when
  no separation is given.
* YAML is read with the YAML 1.2 core schema (:func:`parse_yaml`), as JSON
  and YAML 1.2 readers read it, not with PyYAML's YAML 1.1 rules, which
  re-value plain scalars silently (``1:40`` is 100, ``0b101`` 5, ``1_000``
  1000, ``yes``/``on`` true; ``1e10`` a string).  Those forms are strings
  here, so where a number is expected they are refused naming the key and
  the value as written.  A plain integer with a leading zero (``010``: octal
  8 in YAML 1.1, decimal 10 in YAML 1.2) is refused wherever it appears.
  A duplicate key is an error in YAML and JSON (the second value would
  silently win).
* Nesting: at most :data:`~trajopt.core.nesting.MAX_NESTING_DEPTH` (64)
  levels of lists and mappings, checked before the parsers recurse (JSON:
  a scan of the text; YAML: while composing, plus the values when aliases
  are used), so a deep file is one line naming the file and the position,
  not a ``RecursionError``.
"""

from __future__ import annotations

import functools
import gc
import json
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any, TypeVar, cast

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from trajopt.core.errors import SceneError
from trajopt.core.nesting import MAX_NESTING_DEPTH, depth_rule, json_depth_violation, value_depth
from trajopt.world import hull_cache
from trajopt.world.hull import HullFaces, certainly_solid
from trajopt.world.obstacles import (
    KINDS_2D,
    KINDS_3D,
    Box,
    Cylinder,
    FlatHullError,
    HullSelfCheckError,
    Obstacle,
    PackedObstacles,
    Rectangle,
    pack_obstacles,
)
from trajopt.world.reference_index import ReferenceIndex

__all__ = [
    "BOUNDARY_RTOL",
    "Follower",
    "Formation",
    "FormationGains",
    "Scene",
    "Vehicle",
    "boundary_tolerance",
    "load_scene",
    "parse_yaml",
    "scene_from_dict",
]

# --------------------------------------------------------------------------- #
# Domain objects
# --------------------------------------------------------------------------- #


def _ro(x: Any) -> np.ndarray:
    a = np.array(x, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


def _opt_float(x: float | None) -> float | None:
    return None if x is None else float(x)


#: Vehicle limits in the order of ``spec/scene.md``.
_LIMITS = (
    "max_pitch_deg",
    "max_turn_deg",
    "min_turn_radius",
    "max_speed",
    "max_accel",
    "cruise_speed",
)


@dataclass(frozen=True)
class Vehicle:
    """Vehicle size and limits; ``None`` means no limit.

    Attributes
    ----------
    radius : float
        Radius R of the safety sphere around the vehicle (m), default 0.
    max_pitch_deg : float or None
        Bound on the climb/descent angle of the path, degrees, in (0, 90].
    max_turn_deg : float or None
        Bound on the heading change between successive path segments,
        degrees, in (0, 180].
    min_turn_radius : float or None
        Curvature bound ``kappa <= 1 / min_turn_radius`` (m).
    max_speed, max_accel : float or None
        Norms of velocity (m/s) and acceleration (m/s^2).
    cruise_speed : float or None
        Speed (m/s) used to time moving obstacles before retiming; at most
        ``max_speed``.
    """

    radius: float = 0.0
    max_pitch_deg: float | None = None
    max_turn_deg: float | None = None
    min_turn_radius: float | None = None
    max_speed: float | None = None
    max_accel: float | None = None
    cruise_speed: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", float(self.radius))
        for k in _LIMITS:
            object.__setattr__(self, k, _opt_float(getattr(self, k)))

    def to_dict(self) -> dict[str, float]:
        """The ``vehicle`` mapping of the spec; defaults (0, ``None``) left out."""
        d: dict[str, float] = {"radius": self.radius} if self.radius != 0.0 else {}
        for k in _LIMITS:
            v = getattr(self, k)
            if v is not None:
                d[k] = v
        return d


@dataclass(frozen=True)
class FormationGains:
    """Gains of the follower APF of paper 000 (its names): ``k0``, ``c``, ``m``."""

    k0: float = 5.0
    c: float = 0.1
    m: float = 1e10

    def __post_init__(self) -> None:
        for k in ("k0", "c", "m"):
            object.__setattr__(self, k, float(getattr(self, k)))

    def to_dict(self) -> dict[str, float]:
        """The ``gains`` mapping; keys equal to their default left out."""
        default = _DEFAULT_GAINS
        return {
            k: getattr(self, k) for k in ("k0", "c", "m") if getattr(self, k) != getattr(default, k)
        }


_DEFAULT_GAINS = FormationGains()


@dataclass(frozen=True, eq=False)
class Follower:
    """One follower: its ``offset`` (d,) from the leader in the leader's body
    frame (x forward, y left, z up), metres."""

    offset: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset", _ro(self.offset))

    def to_dict(self) -> dict[str, list[float]]:
        """The follower mapping of the spec."""
        return {"offset": self.offset.tolist()}

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Follower) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(tuple(self.offset.tolist()))


@dataclass(frozen=True)
class Formation:
    """Followers flying around the leader.

    Attributes
    ----------
    followers : tuple of Follower
    separation : float or None
        Minimum distance between any two vehicles (m); ``None`` for none.
    gains : FormationGains
    """

    followers: tuple[Follower, ...]
    separation: float | None = None
    gains: FormationGains = field(default_factory=FormationGains)

    def __post_init__(self) -> None:
        object.__setattr__(self, "followers", tuple(self.followers))
        object.__setattr__(self, "separation", _opt_float(self.separation))

    def to_dict(self) -> dict[str, Any]:
        """The ``formation`` mapping; ``separation`` and default gains left out."""
        d: dict[str, Any] = {"followers": [f.to_dict() for f in self.followers]}
        if self.separation is not None:
            d["separation"] = self.separation
        gains = self.gains.to_dict()
        if gains:
            d["gains"] = gains
        return d


def _obstacle_to_dict(ob: Obstacle) -> dict[str, Any]:
    """``ob.to_dict()`` without a default (zero) orientation."""
    d = ob.to_dict()
    body = d[ob.kind]
    if isinstance(ob, Rectangle):
        if ob.angle_deg == 0.0:
            body.pop("angle_deg", None)
    elif isinstance(ob, Box) and not np.any(ob.rpy_deg):
        body.pop("rpy_deg", None)
    return d


@dataclass(frozen=True, eq=False)
class Scene:
    """An immutable, validated scene (``spec/scene.md``).

    Build it with :func:`scene_from_dict` or :func:`load_scene`, which
    validate; the constructor itself only normalises its arguments (arrays
    become read-only float64 copies) and trusts them.

    Attributes
    ----------
    version : int
        Always 1.
    name : str
    bounds_min, bounds_max : numpy.ndarray, shape (d,)
        The workspace box (m), ``bounds_min < bounds_max``.
    start, goal : numpy.ndarray, shape (d,)
    altitude : tuple of float or None
        ``(H_min, H_max)``, 3D only: the open band ``H_min < z < H_max``.
    margin : float
        Extra clearance to every obstacle (m), default 0.
    vehicle : Vehicle
    obstacles : tuple of Obstacle
    formation : Formation or None
    source : str or None
        File the scene was read from; not part of the scene's value (it is
        ignored by ``==`` and :meth:`to_dict`).

    Notes
    -----
    Equality compares :meth:`to_dict`, so arrays compare by value.
    """

    version: int
    name: str
    bounds_min: np.ndarray
    bounds_max: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    altitude: tuple[float, float] | None = None
    margin: float = 0.0
    vehicle: Vehicle = field(default_factory=Vehicle)
    obstacles: tuple[Obstacle, ...] = ()
    formation: Formation | None = None
    source: str | None = None

    def __post_init__(self) -> None:
        for k in ("bounds_min", "bounds_max", "start", "goal"):
            object.__setattr__(self, k, _ro(getattr(self, k)))
        if self.altitude is not None:
            lo, hi = self.altitude
            object.__setattr__(self, "altitude", (float(lo), float(hi)))
        object.__setattr__(self, "version", int(self.version))
        object.__setattr__(self, "margin", float(self.margin))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))

    @property
    def dim(self) -> int:
        """Dimension d (2 or 3), the length of ``bounds_min``."""
        return int(self.bounds_min.shape[0])

    @property
    def inflation(self) -> float:
        """``vehicle.radius + margin`` (m): the radius the collision checker uses."""
        return self.vehicle.radius + self.margin

    def packed(self) -> PackedObstacles:
        """The obstacles packed for the compiled kernels (computed once).

        The arrays are shared by every caller: treat them as read-only.
        """
        cached = self.__dict__.get("_packed")
        if cached is None:
            cached = pack_obstacles(self.obstacles, self.dim)
            object.__setattr__(self, "_packed", cached)
        return cached  # type: ignore[no-any-return]

    def to_dict(self) -> dict[str, Any]:
        """The scene as a ``spec/scene.md`` dictionary of plain Python values.

        Keys in the order of the spec; optional keys at their default are
        left out (see the module docstring).  ``scene_from_dict(s.to_dict())
        == s``.
        """
        d: dict[str, Any] = {
            "version": self.version,
            "name": self.name,
            "bounds": {"min": self.bounds_min.tolist(), "max": self.bounds_max.tolist()},
        }
        if self.altitude is not None:
            d["altitude"] = list(self.altitude)
        d["start"] = self.start.tolist()
        d["goal"] = self.goal.tolist()
        if self.margin != 0.0:
            d["margin"] = self.margin
        vehicle = self.vehicle.to_dict()
        if vehicle:
            d["vehicle"] = vehicle
        if self.obstacles:
            d["obstacles"] = [_obstacle_to_dict(ob) for ob in self.obstacles]
        if self.formation is not None:
            d["formation"] = self.formation.to_dict()
        return d

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Scene) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(json.dumps(self.to_dict(), sort_keys=True))


# --------------------------------------------------------------------------- #
# Raw document (pydantic): structure, types, finiteness, signs
# --------------------------------------------------------------------------- #

_Num = Annotated[float, Field(strict=True, allow_inf_nan=False)]
_Pitch = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, le=90)]
_Turn = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, le=180)]
_Pos = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]
_NonNeg = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0)]
_Str = Annotated[str, Field(strict=True)]
_Vec = list[_Num]


class _Raw(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, defer_build=True)


class _Bounds(_Raw):
    min: _Vec
    max: _Vec


class _VehicleDoc(_Raw):
    radius: _NonNeg | None = None
    max_pitch_deg: _Pitch | None = None
    max_turn_deg: _Turn | None = None
    min_turn_radius: _Pos | None = None
    max_speed: _Pos | None = None
    max_accel: _Pos | None = None
    cruise_speed: _Pos | None = None


class _BodyDoc(_Raw):
    velocity: _Vec | None = None
    label: _Str | None = None


class _BallDoc(_BodyDoc):
    center: _Vec
    radius: _Pos


class _CylinderDoc(_BodyDoc):
    center: _Vec
    radius: _Pos
    z: _Vec


class _BoxDoc(_BodyDoc):
    center: _Vec
    size: list[_Pos]
    rpy_deg: _Vec | None = None


class _RectangleDoc(_BodyDoc):
    center: _Vec
    size: list[_Pos]
    angle_deg: _Num | None = None


class _HullDoc(_BodyDoc):
    vertices: list[_Vec]


class _ObstacleDoc(_Raw):
    sphere: _BallDoc | None = None
    cylinder: _CylinderDoc | None = None
    box: _BoxDoc | None = None
    polyhedron: _HullDoc | None = None
    circle: _BallDoc | None = None
    rectangle: _RectangleDoc | None = None
    polygon: _HullDoc | None = None


class _GainsDoc(_Raw):
    k0: _Pos | None = None
    c: _Pos | None = None
    m: _Pos | None = None


class _FollowerDoc(_Raw):
    offset: _Vec


class _FormationDoc(_Raw):
    followers: Annotated[list[_FollowerDoc], Field(min_length=1)]
    separation: _Pos | None = None
    gains: _GainsDoc | None = None


class _SceneDoc(_Raw):
    version: int
    name: Annotated[str, Field(strict=True, min_length=1)]
    bounds: _Bounds
    altitude: _Vec | None = None
    start: _Vec
    goal: _Vec
    margin: _NonNeg | None = None
    vehicle: _VehicleDoc | None = None
    obstacles: list[_ObstacleDoc] | None = None
    formation: _FormationDoc | None = None


# --------------------------------------------------------------------------- #
# Error messages
# --------------------------------------------------------------------------- #

_MISSING = SceneError._MISSING


def _loc(loc: Sequence[Any]) -> str:
    """``('obstacles', 2, 'sphere', 'radius')`` -> ``'obstacles[2].sphere.radius'``."""
    out = ""
    for part in loc:
        if isinstance(part, int) and not isinstance(part, bool):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def _plain(value: Any) -> Any:
    """Numpy scalars and arrays as Python values (for messages)."""
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _raw_at(raw: Any, loc: Sequence[Any]) -> Any:
    """The value at ``loc`` in the raw document, as written."""
    for part in loc:
        raw = raw[part]
    return _plain(raw)


def _fields_in_order(model: type[BaseModel]) -> list[str]:
    """Field names, the model's own first, inherited ones (velocity, label) last."""
    inherited: set[str] = set()
    for base in model.__mro__[1:]:
        if isinstance(base, type) and issubclass(base, BaseModel):
            inherited.update(base.model_fields)
    own = [k for k in model.model_fields if k not in inherited]
    return own + [k for k in model.model_fields if k in inherited]


def _model_at(loc: Sequence[Any]) -> type[BaseModel] | None:
    """The pydantic model validating the mapping at ``loc`` (None if not a model)."""
    model: type[BaseModel] = _SceneDoc
    i = 0
    while i < len(loc):
        info = model.model_fields.get(str(loc[i]))
        if info is None:
            return None
        tp: Any = info.annotation
        i += 1
        while True:  # unwrap Optional[...], Annotated[...], list[...]
            args = [a for a in getattr(tp, "__args__", ()) if a is not type(None)]
            origin = getattr(tp, "__origin__", None)
            if isinstance(tp, type) and issubclass(tp, BaseModel):
                break
            if origin is list and i < len(loc) and isinstance(loc[i], int):
                i += 1
            if not args:
                return None
            tp = args[0]
        model = tp
    return model


def _valid_keys(loc: Sequence[Any], raw: Any) -> list[str]:
    model = _model_at(loc)
    if model is None:  # pragma: no cover - extra keys only occur in models
        return []
    if model is _ObstacleDoc:
        d = _dim_of(raw)
        if d is not None:
            return list(KINDS_3D if d == 3 else KINDS_2D)
    return _fields_in_order(model)


def _dim_of(raw: Any) -> int | None:
    try:
        d = len(raw["bounds"]["min"])
    except (KeyError, TypeError, IndexError):
        return None
    return d if d in (2, 3) else None


_TYPE_RULES = {
    "float_type": "must be a number",
    "int_type": "must be an integer",
    "string_type": "must be a string",
    "list_type": "must be a list",
    "model_type": "must be a mapping",
    "dict_type": "must be a mapping",
    "model_attributes_type": "must be a mapping",
    "finite_number": "must be a finite number",
    "bool_type": "must be true or false",
}


def _from_validation_error(exc: ValidationError, raw: Any) -> SceneError:
    """One :class:`SceneError` for the first error pydantic found."""
    e = exc.errors(include_url=False)[0]
    loc, kind, ctx = tuple(e["loc"]), e["type"], e.get("ctx") or {}
    value = _plain(e.get("input", _MISSING))
    if kind == "missing":
        return SceneError(_loc(loc), "required key is missing")
    if kind == "extra_forbidden":
        valid = ", ".join(_valid_keys(loc[:-1], raw))
        return SceneError(_loc(loc), f"unknown key (valid: {valid})")
    if kind == "invalid_key":
        return SceneError(_loc(loc[:-1]), "keys must be strings", value)
    if kind in _TYPE_RULES:
        return SceneError(_loc(loc), _TYPE_RULES[kind], value)
    for name, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if name in ctx and kind.startswith(("greater", "less")):
            bound = ctx[name]
            if isinstance(bound, float) and bound.is_integer():
                bound = int(bound)  # pydantic gives the bound as the field type: 0.0
            return SceneError(_loc(loc), f"must be {op} {bound}", value)
    if kind == "too_short":
        n = ctx.get("min_length")
        return SceneError(_loc(loc), f"must have at least {n} item{'s' if n != 1 else ''}", value)
    if kind == "string_too_short":
        return SceneError(_loc(loc), "must be a non-empty string", value)
    msg = " ".join(str(e.get("msg", kind)).split())  # pragma: no cover - not produced here
    return SceneError(_loc(loc), msg[:1].lower() + msg[1:], value)  # pragma: no cover


#: Relative tolerance of the start/goal rule (see :func:`boundary_tolerance`).
BOUNDARY_RTOL = 1e-9


def boundary_tolerance(inflation: float, point: np.ndarray, obstacle: Obstacle) -> float:
    r"""Tolerance (m) of the loader's rule "start and goal not inside an inflated obstacle".

    A point is *inside* an obstacle inflated by ``r = vehicle.radius + margin``
    when its signed distance ``d`` to the obstacle (at t = 0) is

    .. math:: d < r - \tau, \qquad
              \tau = \mathrm{BOUNDARY\_RTOL} \cdot
              \max(1\,\mathrm{m},\ r,\ \lVert p \rVert_\infty,\ \lVert b \rVert_\infty)

    where ``b`` are the corners of the obstacle's bounding box: a point up to
    ``tau`` inside the inflated surface counts as touching it, which is
    allowed.  The rounding error of a computed distance is a few ulps of the
    coordinates involved (about ``1e-16`` of them); ``tau`` is ``1e-9`` of
    them, so whether a point touches never depends on the CPU or on the order
    of floating-point operations, and it stays far below any physical size
    (1 nm for coordinates of 1 m, 0.02 mm at 20 km).

    Parameters
    ----------
    inflation : float
        ``r`` (m), >= 0.
    point : numpy.ndarray, shape (d,)
        The start or the goal (m).
    obstacle : Obstacle
        The obstacle nearest to ``point``.

    Returns
    -------
    float
        ``tau`` (m), > 0.
    """
    lo, hi = obstacle.aabb(0.0)
    scale = max(
        1.0,
        float(inflation),
        float(np.max(np.abs(point))),
        float(np.max(np.abs(lo))),
        float(np.max(np.abs(hi))),
    )
    return BOUNDARY_RTOL * scale


_F = TypeVar("_F", bound=Callable[..., Any])

#: ``ulp(max |bound|)`` may be at most this fraction of ``vehicle.radius + margin``.
BOUNDS_PRECISION = 1e-3


# --------------------------------------------------------------------------- #
# Cross-key rules and conversion
# --------------------------------------------------------------------------- #


@dataclass
class _PendingHull:
    """A 3D hull whose points are read and whose construction waits for the batch screen."""

    index: int
    cls: type[Obstacle]
    loc: tuple[Any, ...]
    points: np.ndarray
    common: dict[str, Any]


class _Builder:
    """Checks the rules that span keys and builds the domain objects."""

    def __init__(self, doc: _SceneDoc, raw: Mapping[str, Any]) -> None:
        self.doc = doc
        self.raw = raw
        self.dim = 0
        self._index: ReferenceIndex | None = None  # broad phase of the start/goal checks

    def fail(self, loc: Sequence[Any], rule: str, *, show: bool = True) -> SceneError:
        """An error at ``loc``, showing the value there as written (unless ``show`` is false)."""
        if not show:
            return SceneError(_loc(loc), rule)
        return SceneError(_loc(loc), rule, _raw_at(self.raw, loc))

    def point(
        self, loc: Sequence[Any], v: Sequence[float], n: int | None = None, what: str = ""
    ) -> np.ndarray:
        n = self.dim if n is None else n
        if len(v) != n:
            raise self.fail(loc, f"must have {n} numbers ({what or 'the dimension of bounds.min'})")
        return np.array(v, dtype=float)

    def build(self, source: str | None) -> Scene:
        doc = self.doc
        d = len(doc.bounds.min)
        if d not in (2, 3):
            raise self.fail(
                ("bounds", "min"), "must have 2 or 3 numbers (the dimension of the scene)"
            )
        self.dim = d
        lo = np.array(doc.bounds.min)
        hi = self.point(("bounds", "max"), doc.bounds.max)
        for k in range(d):
            if not lo[k] < hi[k]:
                ref = _raw_at(self.raw, ("bounds", "max", k))
                raise self.fail(("bounds", "min", k), f"must be < bounds.max[{k}] ({ref})")
        self.bounds_precision(lo, hi)
        altitude = self.altitude()
        start = self.endpoint("start", doc.start, lo, hi, altitude)
        goal = self.endpoint("goal", doc.goal, lo, hi, altitude)
        vehicle = self.vehicle()
        obstacles = self.obstacles()
        formation = self.formation()
        margin = doc.margin or 0.0
        scene = Scene(
            version=doc.version,
            name=doc.name,
            bounds_min=lo,
            bounds_max=hi,
            start=start,
            goal=goal,
            altitude=altitude,
            margin=margin,
            vehicle=vehicle,
            obstacles=obstacles,
            formation=formation,
            source=source,
        )
        self.free("start", scene, list(range(len(obstacles))))  # every obstacle at t = 0
        self.free("goal", scene, [i for i, ob in enumerate(obstacles) if not ob.moving])
        return scene

    def bounds_precision(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """The box must be representable: finite squared diagonal, precision left for the vehicle.

        ``sum_k (max_k - min_k)^2`` must be finite (no overflow), and with
        ``r = vehicle.radius + margin > 0`` the spacing of doubles at the
        largest ``|bound|``, ``ulp(X)``, must be at most ``BOUNDS_PRECISION r``
        (``1e-3``): at least a thousand representable steps across the
        inflation radius at the edge of the workspace.
        """
        ext = hi - lo
        with np.errstate(over="ignore"):
            diag2 = float(np.dot(ext, ext))
        if not math.isfinite(diag2):
            raise self.fail(
                ("bounds",), "extent overflows (sum of (max - min)^2 must be a finite double)"
            )
        x = float(max(np.abs(lo).max(), np.abs(hi).max()))
        v = self.doc.vehicle
        r = float(self.doc.margin or 0.0) + float((v.radius if v is not None else None) or 0.0)
        ulp = float(np.spacing(x))
        if r > 0.0 and ulp > BOUNDS_PRECISION * r:
            raise self.fail(
                ("bounds",),
                f"coordinates up to {x:g} m leave a precision of {ulp:g} m, more than "
                f"{BOUNDS_PRECISION:g} of vehicle.radius + margin = {r:g}",
            )

    def nearest_obstacle(
        self, scene: Scene, indices: list[int], points: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``min_signed_distance(obstacles[indices], points, 0)`` through one shared broad phase."""
        if self._index is None:
            self._index = ReferenceIndex(scene.obstacles)
        index = self._index
        if len(indices) != len(scene.obstacles):
            index = index.subset(np.asarray(indices, dtype=np.int64))
        return index.nearest(points, 0.0)

    def altitude(self) -> tuple[float, float] | None:
        alt = self.doc.altitude
        if alt is None:
            return None
        if self.dim != 3:
            raise self.fail(("altitude",), "only allowed in a 3D scene (bounds.min has 2 numbers)")
        self.point(("altitude",), alt, 2, "H_min, H_max")
        if not alt[0] < alt[1]:
            raise self.fail(
                ("altitude", 0), f"must be < altitude[1] ({_raw_at(self.raw, ('altitude', 1))})"
            )
        return float(alt[0]), float(alt[1])

    def endpoint(
        self,
        key: str,
        v: list[float],
        lo: np.ndarray,
        hi: np.ndarray,
        altitude: tuple[float, float] | None,
    ) -> np.ndarray:
        p = self.point((key,), v)
        for k in range(self.dim):
            if not lo[k] <= p[k] <= hi[k]:
                a, b = (
                    _raw_at(self.raw, ("bounds", "min", k)),
                    _raw_at(self.raw, ("bounds", "max", k)),
                )
                raise self.fail(
                    (key, k), f"must be within bounds.min[{k}] .. bounds.max[{k}] ({a} .. {b})"
                )
        if altitude is not None and not altitude[0] < p[2] < altitude[1]:
            a, b = _raw_at(self.raw, ("altitude", 0)), _raw_at(self.raw, ("altitude", 1))
            raise self.fail((key, 2), f"must be strictly inside the altitude band ({a} < z < {b})")
        return p

    def vehicle(self) -> Vehicle:
        v = self.doc.vehicle
        if v is None:
            return Vehicle()
        if v.cruise_speed is not None and v.max_speed is not None and v.cruise_speed > v.max_speed:
            ref = _raw_at(self.raw, ("vehicle", "max_speed"))
            raise self.fail(("vehicle", "cruise_speed"), f"must be <= vehicle.max_speed ({ref})")
        return Vehicle(radius=v.radius or 0.0, **{k: getattr(v, k) for k in _LIMITS})

    def obstacles(self) -> tuple[Obstacle, ...]:
        """Every obstacle, in file order; the first broken rule in file order raises.

        3D hulls (polyhedra) are not built one by one: their points are
        collected, then :func:`~trajopt.world.hull.certainly_solid` screens
        them all at once for the flatness rule.  Those it settles become
        :meth:`Polyhedron.deferred` obstacles (faces built on first use);
        the others are built at once as before, so a flat or near-flat hull
        is refused here with its one-line message.  When another obstacle
        breaks a rule, the hulls before it are settled first, so the error
        reported is still the first one in file order.
        """
        items = self.doc.obstacles or ()
        built: list[Obstacle | None] = []
        pending: list[_PendingHull] = []
        try:
            for i, item in enumerate(items):
                built.append(self.obstacle(i, item, pending))
        except SceneError:
            self.settle(pending, built)
            raise
        self.settle(pending, built)
        return tuple(cast(list[Obstacle], built))

    def settle(self, pending: list[_PendingHull], built: list[Obstacle | None]) -> None:
        """Build the collected hulls in order (see :meth:`obstacles`)."""
        if not pending:
            return
        solid = certainly_solid([p.points for p in pending])
        for ok, p in zip(solid.tolist(), pending, strict=True):
            if ok:
                built[p.index] = cast(Any, p.cls).deferred(p.points, **p.common)
            else:
                built[p.index] = self.build_hull(p.cls, p.loc, p.points, p.common)
        pending.clear()

    def obstacle(
        self, i: int, item: _ObstacleDoc, pending: list[_PendingHull] | None = None
    ) -> Obstacle | None:
        """Obstacle ``i``; ``None`` for a 3D hull put on ``pending`` (see :meth:`obstacles`)."""
        loc: tuple[Any, ...] = ("obstacles", i)
        kinds, other = (KINDS_3D, KINDS_2D) if self.dim == 3 else (KINDS_2D, KINDS_3D)
        set_keys = item.model_fields_set
        given = [k for k in _OBSTACLE_KEYS if k in set_keys]
        if len(given) != 1:
            keys = ", ".join(kinds)
            raise self.fail(loc, f"must have exactly one key, one of: {keys}")
        kind = given[0]
        if kind in other:
            raise self.fail(
                loc, f"a {5 - self.dim}D obstacle ({kind}) in a {self.dim}D scene", show=False
            )
        body = getattr(item, kind)
        loc = (*loc, kind)
        if body is None:
            raise self.fail(loc, "must be a mapping")
        common: dict[str, Any] = {"label": body.label}
        if body.velocity is not None:
            common["velocity"] = self.point((*loc, "velocity"), body.velocity)
        cls = kinds[kind]
        if isinstance(body, _BallDoc):
            center = self.point((*loc, "center"), body.center)
            return cls(center=center, radius=body.radius, **common)  # type: ignore[call-arg]
        if isinstance(body, _CylinderDoc):
            center = self.point((*loc, "center"), body.center, 2, "x, y of the vertical axis")
            z = self.point((*loc, "z"), body.z, 2, "z_min, z_max")
            if not z[0] < z[1]:
                ref = _raw_at(self.raw, (*loc, "z", 1))
                raise self.fail((*loc, "z", 0), f"must be < z[1] ({ref})")
            return Cylinder(center=center, radius=body.radius, z=z, **common)
        if isinstance(body, _BoxDoc):
            center = self.point((*loc, "center"), body.center)
            size = self.point((*loc, "size"), body.size)
            rpy = np.zeros(3)
            if body.rpy_deg is not None:
                rpy = self.point((*loc, "rpy_deg"), body.rpy_deg, 3, "roll, pitch, yaw")
            return Box(center=center, size=size, rpy_deg=rpy, **common)
        if isinstance(body, _RectangleDoc):
            center = self.point((*loc, "center"), body.center)
            size = self.point((*loc, "size"), body.size)
            angle = body.angle_deg or 0.0
            return Rectangle(center=center, size=size, angle_deg=angle, **common)
        return self.hull(i, cls, loc, body, common, pending)

    def hull(
        self,
        i: int,
        cls: type[Obstacle],
        loc: tuple[Any, ...],
        body: _HullDoc,
        common: dict[str, Any],
        pending: list[_PendingHull] | None = None,
    ) -> Obstacle | None:
        d = self.dim
        vl = (*loc, "vertices")
        pts = np.array([self.point((*vl, j), v) for j, v in enumerate(body.vertices)]).reshape(
            -1, d
        )
        if len(pts) < d + 1:
            raise self.fail(vl, f"must have at least {d + 1} vertices")
        if pending is not None and d == 3:
            pending.append(_PendingHull(i, cls, loc, pts, common))
            return None
        return self.build_hull(cls, loc, pts, common)

    def _hull_cache_on(self) -> bool:
        """The on-disk hull cache serves scenes of at most its per-scene number of obstacles."""
        n = len(self.doc.obstacles or ())
        return n <= hull_cache.MAX_ENTRIES_PER_SCENE and hull_cache.enabled()

    def _cached_hull(self, pts: np.ndarray) -> HullFaces | None:
        return hull_cache.load(pts) if self._hull_cache_on() else None

    def build_hull(
        self, cls: type[Obstacle], loc: tuple[Any, ...], pts: np.ndarray, common: dict[str, Any]
    ) -> Obstacle:
        """The hull obstacle built at once; its construction errors as one line at ``loc``."""
        d = self.dim
        vl = (*loc, "vertices")
        cached = self._cached_hull(pts)
        if cached is not None:  # verified as the hull of pts, built before by the same code
            ob = cls.deferred(pts, **common)  # type: ignore[attr-defined]
            object.__setattr__(ob, "_hull", cached)
            return cast(Obstacle, ob)
        try:
            built = cls(points=pts, **common)  # type: ignore[call-arg]
            if self._hull_cache_on():
                hull_cache.store(pts, built.hull)  # type: ignore[attr-defined]
            return built
        except FlatHullError as exc:  # flat, or thinner than MIN_RELATIVE_WIDTH x diameter
            raise self.fail(vl, str(exc), show=False) from None
        except HullSelfCheckError as exc:
            raise self.fail(
                vl, f"hull preprocessing failed its self-check ({exc})", show=False
            ) from None
        except ValueError:
            rule = f"flat or degenerate hull (needs {d + 1} affinely independent points)"
            raise self.fail(vl, rule, show=False) from None

    def formation(self) -> Formation | None:
        f = self.doc.formation
        if f is None:
            return None
        offsets = [
            self.point(("formation", "followers", j, "offset"), fol.offset)
            for j, fol in enumerate(f.followers)
        ]
        nodes = [("the leader (offset 0)", np.zeros(self.dim))]
        nodes += [(f"formation.followers[{j}].offset", o) for j, o in enumerate(offsets)]
        for j, o in enumerate(offsets):
            loc = ("formation", "followers", j, "offset")
            for name, q in nodes[: j + 1]:
                gap = float(np.linalg.norm(o - q))
                if f.separation is not None and gap < f.separation:
                    sep = _raw_at(self.raw, ("formation", "separation"))
                    raise self.fail(
                        loc, f"must be at least formation.separation ({sep}) from {name}"
                    )
                if gap == 0.0:
                    raise self.fail(loc, f"must differ from {name}")
        g = f.gains or _GainsDoc()
        default = _DEFAULT_GAINS
        gains = FormationGains(
            k0=default.k0 if g.k0 is None else g.k0,
            c=default.c if g.c is None else g.c,
            m=default.m if g.m is None else g.m,
        )
        return Formation(
            followers=tuple(Follower(o) for o in offsets), separation=f.separation, gains=gains
        )

    def free(self, key: str, scene: Scene, indices: list[int]) -> None:
        """``scene.<key>`` must keep ``scene.inflation`` from ``obstacles[indices]`` at t = 0."""
        if not indices:
            return
        dist, nearest = self.nearest_obstacle(scene, indices, getattr(scene, key)[None, :])
        r = scene.inflation
        i = indices[int(nearest[0])]
        if dist[0] < r - boundary_tolerance(r, getattr(scene, key), scene.obstacles[i]):
            ob = scene.obstacles[i]
            what = ob.kind + (f" {ob.label!r}" if ob.label is not None else "")
            rule = f"inside obstacles[{i}] ({what}) inflated by vehicle.radius + margin = {r!r}"
            raise self.fail((key,), rule)


# --------------------------------------------------------------------------- #
# Public entry points
# --------------------------------------------------------------------------- #

_OBSTACLE_KEYS = tuple(_ObstacleDoc.model_fields)


def _gc_paused(fn: _F) -> _F:
    """Run ``fn`` with the cyclic garbage collector paused (re-enabled after, if it was on).

    Loading builds millions of small acyclic objects; the collector's repeated
    passes over them cost a third of the time of a 200,000-obstacle file.
    """

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        was_enabled = gc.isenabled()
        gc.disable()
        try:
            return fn(*args, **kwargs)
        finally:
            if was_enabled:
                gc.enable()

    return cast(_F, wrapper)


@_gc_paused
def scene_from_dict(d: Mapping[str, Any], source: str | None = None) -> Scene:
    """Validate a ``spec/scene.md`` dictionary and build the :class:`Scene`.

    Parameters
    ----------
    d : mapping
        The document, as read from YAML or JSON (lists may also be tuples or
        numpy arrays).
    source : str, optional
        File name prefixed to error messages and stored as ``Scene.source``.

    Returns
    -------
    Scene

    Raises
    ------
    SceneError
        On the first broken rule, with a one-line message
        ``[source: ]key.path: rule, got value``.
    """
    try:
        if not isinstance(d, Mapping):
            raise SceneError(
                "", "a scene must be a mapping of the keys of spec/scene.md", _plain(d)
            )
        if "version" not in d:
            raise SceneError("version", "required key is missing")
        if type(d["version"]) is not int or d["version"] != 1:
            raise SceneError("version", "must be 1", _plain(d["version"]))
        try:
            doc = _SceneDoc.model_validate(d)
        except ValidationError as exc:
            raise _from_validation_error(exc, d) from None
        return _Builder(doc, d).build(source)
    except SceneError as exc:
        if source and exc.source is None:
            raise SceneError(exc.path, exc.rule, exc.value, source) from None
        raise


class _Yaml12Resolver(yaml.resolver.BaseResolver):
    """Implicit tags of the YAML 1.2 core schema (YAML 1.2.2, section 10.3.2).

    PyYAML implements YAML 1.1, which re-values plain scalars a YAML 1.2 (or
    JSON) reader keeps: ``010`` is octal 8, ``1:40`` sexagesimal 100,
    ``0b101`` binary 5, ``1_000`` 1000, ``yes``/``no``/``on``/``off``
    booleans, ``2001-12-14`` a date.  Here a plain scalar is a bool only as
    ``true``/``false`` (three spellings each), an integer only as decimal
    digits, ``0o`` octal or ``0x`` hexadecimal, a float only as a decimal with
    an optional exponent or one of ``.inf``, ``-.inf``, ``.nan`` (three
    spellings each), null only as ``null``, ``~`` or nothing; everything else
    is a string.  The merge key ``<<`` is kept (it re-values nothing).
    """


_YAML12_IMPLICIT = (
    ("bool", r"true|True|TRUE|false|False|FALSE", "tTfF"),
    ("int", r"[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+", "-+0123456789"),
    (
        "float",
        r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
        r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN)",
        "-+.0123456789",
    ),
    ("null", r"~|null|Null|NULL|", ["~", "n", "N", ""]),
    ("merge", r"<<", "<"),
)
for _tag, _pattern, _first in _YAML12_IMPLICIT:
    _Yaml12Resolver.add_implicit_resolver(
        f"tag:yaml.org,2002:{_tag}", re.compile(rf"^(?:{_pattern})$"), list(_first)
    )

#: The implicit tags of :class:`_Yaml12Resolver` as one pattern (the fast reader's resolver).
_PLAIN12 = re.compile(
    "^(?:" + "|".join(f"(?P<{tag}>{pat})" for tag, pat, _ in _YAML12_IMPLICIT) + ")$"
)
_STR_TAG = yaml.resolver.BaseResolver.DEFAULT_SCALAR_TAG
#: Plain scalars already resolved by the fast reader (keys, small numbers).
_PLAIN_TAGS: dict[str, str] = {}

_INT12 = re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$")
_FLOAT12 = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$")
_SPECIAL12 = {
    f"{sign}.{word}": value
    for word in ("inf", "Inf", "INF")
    for sign, value in (("", float("inf")), ("+", float("inf")), ("-", float("-inf")))
} | {f".{word}": float("nan") for word in ("nan", "NaN", "NAN")}
_BOOL12 = {"true": True, "True": True, "TRUE": True, "false": False, "False": False, "FALSE": False}
#: A plain integer with a leading zero: octal in YAML 1.1, decimal in YAML 1.2.
_LEADING_ZERO = re.compile(r"^[-+]?0[0-9]+$")


class _AsWritten(str):
    """A scalar shown in messages as written in the file (no quotes)."""

    def __repr__(self) -> str:
        return str(self)


class _YamlInputError(yaml.YAMLError):
    """A rule of the scene reader (not a YAML syntax error): path, rule, value, line."""

    def __init__(self, path: Sequence[Any], rule: str, value: Any = _MISSING) -> None:
        super().__init__(rule)
        self.path, self.rule, self.value = list(path), rule, value


class _YamlLoader(
    yaml.reader.Reader,
    yaml.scanner.Scanner,
    yaml.parser.Parser,
    yaml.composer.Composer,
    yaml.constructor.SafeConstructor,
    _Yaml12Resolver,
):
    """Safe YAML reader of scene files: YAML 1.2 core schema, duplicate keys and
    ambiguous leading zeros refused, nesting limited to :data:`MAX_NESTING_DEPTH`.

    The depth is counted while the document is composed (PyYAML's composer
    recurses once per level), so a deep document is refused before Python's
    recursion limit is near.  ``aliased`` tells whether an alias was used (an
    alias can nest the values deeper than the text; :func:`_parse_yaml` then
    checks the values too).
    """

    def __init__(self, stream: str) -> None:
        yaml.reader.Reader.__init__(self, stream)
        yaml.scanner.Scanner.__init__(self)
        yaml.parser.Parser.__init__(self)
        yaml.composer.Composer.__init__(self)
        yaml.constructor.SafeConstructor.__init__(self)
        _Yaml12Resolver.__init__(self)
        self.key_path: list[Any] = []
        self.aliased = False

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.events.AliasEvent):
            self.aliased = True
            return super().compose_node(parent, index)
        event = self.peek_event()
        if index is not None:  # a mapping value (index: its key node) or a sequence item
            key = getattr(index, "value", index)
            self.key_path.append(key if isinstance(key, (int, str)) else "?")
        try:
            if isinstance(event, yaml.events.ScalarEvent):
                text = event.value
                if event.implicit[0] and event.style is None and _LEADING_ZERO.match(text):
                    sign = "-" if text.startswith("-") else ""
                    rule = (
                        "leading zeros are ambiguous (YAML 1.1 reads them as octal, "
                        f"YAML 1.2 as decimal): write {sign}{int(text.lstrip('+-'), 10)}"
                    )
                    raise _YamlInputError(self.key_path, rule, _AsWritten(text))
            elif len(self.key_path) >= MAX_NESTING_DEPTH:  # this list/mapping is one level more
                mark = event.start_mark
                where = f" at line {mark.line + 1}, column {mark.column + 1}"
                raise _YamlInputError([], depth_rule(where))
            return super().compose_node(parent, index)
        finally:
            if index is not None:
                self.key_path.pop()


def _construct_int(loader: yaml.constructor.SafeConstructor, node: yaml.ScalarNode) -> int:
    text = str(loader.construct_scalar(node))
    if not _INT12.match(text):
        raise yaml.constructor.ConstructorError(
            None, None, f"not a YAML 1.2 integer: {text!r}", node.start_mark
        )
    if text.startswith(("0o", "0x")):
        return int(text[2:], 8 if text[1] == "o" else 16)
    return int(text, 10)


def _construct_float(loader: yaml.constructor.SafeConstructor, node: yaml.ScalarNode) -> float:
    text = str(loader.construct_scalar(node))
    if text in _SPECIAL12:
        return _SPECIAL12[text]
    if _FLOAT12.match(text):
        return float(text)
    if _INT12.match(text):
        return float(_construct_int(loader, node))
    raise yaml.constructor.ConstructorError(
        None, None, f"not a YAML 1.2 float: {text!r}", node.start_mark
    )


def _construct_bool(loader: yaml.constructor.SafeConstructor, node: yaml.ScalarNode) -> bool:
    text = str(loader.construct_scalar(node))
    if text not in _BOOL12:
        raise yaml.constructor.ConstructorError(
            None, None, f"not a YAML 1.2 boolean: {text!r}", node.start_mark
        )
    return _BOOL12[text]


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False) -> Any:
    loader.flatten_mapping(node)
    seen: set[Any] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)  # type: ignore[no-untyped-call]
        try:
            dup = key in seen
            seen.add(key)
        except TypeError:  # unhashable key: let the base constructor report it
            break
        if dup:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark
            )
    return yaml.constructor.SafeConstructor.construct_mapping(loader, node, deep=deep)


_YamlLoader.add_constructor("tag:yaml.org,2002:int", _construct_int)
_YamlLoader.add_constructor("tag:yaml.org,2002:float", _construct_float)
_YamlLoader.add_constructor("tag:yaml.org,2002:bool", _construct_bool)
_YamlLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


#: Tag the fast reader gives a plain scalar with a leading zero (refused by the rules).
_LEADING_ZERO_TAG = "tag:trajopt,2026:leading-zero"


class _LeadingZero(str):
    """A plain scalar with a leading zero, marked by the fast reader for refusal."""


if getattr(yaml, "__with_libyaml__", False):

    class _Yaml12CResolver(_Yaml12Resolver):
        """:class:`_Yaml12Resolver` that marks plain leading-zero scalars (fast reader)."""

        def resolve(self, kind: Any, value: Any, implicit: Any) -> Any:
            if kind is not yaml.ScalarNode or not implicit[0]:
                return super().resolve(kind, value, implicit)
            tag = _PLAIN_TAGS.get(value)
            if tag is None:
                if _LEADING_ZERO.match(value):
                    return _LEADING_ZERO_TAG
                m = _PLAIN12.match(value)
                tag = f"tag:yaml.org,2002:{m.lastgroup}" if m else _STR_TAG
                if len(_PLAIN_TAGS) < 4096:
                    _PLAIN_TAGS[value] = tag
            return tag

    class _CYamlLoader(  # type: ignore[misc]
        yaml.cyaml.CParser, yaml.constructor.SafeConstructor, _Yaml12CResolver
    ):
        """The fast reader: libyaml's parser and composer, the same resolver and constructors."""

        def __init__(self, stream: str) -> None:
            yaml.cyaml.CParser.__init__(self, stream)
            yaml.constructor.SafeConstructor.__init__(self)
            _Yaml12CResolver.__init__(self)

    for _tag, _fn in _YamlLoader.yaml_constructors.items():
        _CYamlLoader.add_constructor(_tag, _fn)
    _CYamlLoader.add_constructor(
        _LEADING_ZERO_TAG, lambda loader, node: _LeadingZero(loader.construct_scalar(node))
    )
else:  # pragma: no cover - PyYAML without libyaml
    _CYamlLoader = None


def _clean(value: Any, limit: int = MAX_NESTING_DEPTH) -> bool:
    """True when the parsed ``value`` nests at most ``limit`` levels and holds no leading zero.

    Iterative (no recursion); a document that contains itself (an alias loop)
    is not clean.
    """
    stack: list[tuple[Any, int]] = [(value, 0)]
    seen: set[int] = set()
    while stack:
        v, depth = stack.pop()
        if isinstance(v, _LeadingZero):
            return False
        if isinstance(v, (list, dict)):
            if depth >= limit or id(v) in seen:
                return False
            seen.add(id(v))
            items = v if isinstance(v, list) else [*v.keys(), *v.values()]
            stack.extend((x, depth + 1) for x in items if isinstance(x, (list, dict, str)))
    return True


def _parse_yaml_fast(text: str) -> Any:
    """libyaml's reading of ``text`` when it is clean, else ``_NOT_CLEAN``.

    Anything out of the ordinary -- a syntax error, a duplicate key, a leading
    zero, too deep a nesting, an alias -- is left to the pure-Python reader,
    which gives the one canonical message; so both readers accept exactly the
    same documents with the same values (``tests/test_input_limits.py``).
    """
    if _CYamlLoader is None or ("*" in text and "&" in text):
        return _NOT_CLEAN
    loader = _CYamlLoader(text)
    try:
        data = loader.get_single_data()
    except (yaml.YAMLError, RecursionError, ValueError, TypeError):
        return _NOT_CLEAN
    finally:
        loader.dispose()
    return data if _clean(data) else _NOT_CLEAN


_NOT_CLEAN = object()


def parse_yaml(text: str) -> Any:
    """Parse YAML ``text`` as scene files are read.

    YAML 1.2 core schema (see :class:`_Yaml12Resolver`), duplicate keys and
    plain integers with a leading zero refused, at most
    :data:`~trajopt.core.nesting.MAX_NESTING_DEPTH` levels of lists and
    mappings.

    Two readers share the resolver and the constructors: libyaml's compiled
    parser reads a clean document (about 4x faster than PyYAML's Python
    parser: big scenes); anything it does not accept as clean is read again
    by the pure-Python reader, whose composer tracks the key path and the
    line, for the message.

    Raises
    ------
    SceneError
        One line without the file name: the key path, the rule and the value
        as written, or ``YAML syntax error at line N: ...``.
    """
    data = _parse_yaml_fast(text)
    if data is not _NOT_CLEAN:
        return data
    return _parse_yaml_python(text)


def _parse_yaml_python(text: str) -> Any:
    """The pure-Python reader of :func:`parse_yaml` (canonical messages)."""
    loader = _YamlLoader(text)
    try:
        data = loader.get_single_data()
        if loader.aliased and value_depth(data) > MAX_NESTING_DEPTH:
            raise _YamlInputError([], depth_rule(" through aliases"))
        return data
    except _YamlInputError as exc:
        raise SceneError(_loc(exc.path), exc.rule, exc.value) from None
    except RecursionError:  # a last guard: e.g. a long chain of merge keys
        raise SceneError("", depth_rule()) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        problem = " ".join(str(problem).split())
        raise SceneError("", f"YAML syntax error{where}: {problem}") from None
    finally:
        loader.dispose()


def _parse_yaml(text: str, source: str) -> Any:
    try:
        return parse_yaml(text)
    except SceneError as exc:
        raise SceneError(exc.path, exc.rule, exc.value, source) from None


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise ValueError(f"duplicate key {k!r}")
        out[k] = v
    return out


def _parse_json(text: str, source: str) -> Any:
    deep = json_depth_violation(text)
    if deep is not None:
        where = f" at line {deep[0]}, column {deep[1]}"
        raise SceneError("", depth_rule(where), source=source)
    try:
        return json.loads(text, object_pairs_hook=_no_duplicates)
    except RecursionError:  # pragma: no cover - the scan above refuses such text first
        raise SceneError("", depth_rule(), source=source) from None
    except json.JSONDecodeError as exc:
        raise SceneError(
            "", f"JSON syntax error at line {exc.lineno}: {exc.msg}", source=source
        ) from None
    except ValueError as exc:
        raise SceneError("", f"JSON error: {exc}", source=source) from None


@_gc_paused
def load_scene(path: str | os.PathLike[str]) -> Scene:
    """Read and validate a scene file.

    Parameters
    ----------
    path : str or path-like
        ``.yaml``/``.yml`` is read as YAML, ``.json`` as JSON, anything else
        as YAML (which also reads JSON).

    Returns
    -------
    Scene
        With ``source`` set to ``str(path)``.

    Raises
    ------
    SceneError
        If the file cannot be read, is not valid YAML/JSON (the message gives
        the line), or breaks a rule of ``spec/scene.md``; every message starts
        with the file name.
    """
    source = os.fspath(path)
    try:
        with open(source, encoding="utf-8") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise SceneError("", "scene file not found", source=source) from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise SceneError("", f"cannot read scene file ({reason})", source=source) from None
    ext = os.path.splitext(source)[1].lower()
    data = _parse_json(text, source) if ext == ".json" else _parse_yaml(text, source)
    return scene_from_dict(data, source=source)
