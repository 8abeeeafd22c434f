"""Structured verdicts of the certificate: one :class:`Violation` per broken limit.

A :class:`~trajopt.certificate.Certificate` carries its verdict twice: as the
human-readable lines of ``violations`` (the ``certificate.violations`` list of
``spec/result.md``) and as values, ``violation_details``, one
:class:`Violation` per line, in the same order.  Code that decides something
from a certificate (the pipeline's stage statuses, the command line's exit
codes and messages) reads the values, never the text.

The limit vocabulary
--------------------
``Violation.limit`` is one of :data:`LIMITS`, a stable vocabulary:

=================  =========================================  ======================================
limit              ``value``                                  ``bound``
=================  =========================================  ======================================
``clearance``      smallest clearance found (m); when no      the scene's ``margin`` (m)
                   point breaks it, the certified lower
                   bound that failed
``bounds``         smallest distance to the faces of the      ``0``
                   workspace box (m, negative outside), or
                   its certified lower bound
``altitude``       smallest distance to the altitude band     ``0`` (the band is open)
                   (m, must be > 0), or its lower bound
``start``          distance of the first point from the       the endpoint tolerance (m)
                   scene's start (m)
``goal``           distance of the last point from the        the endpoint tolerance (m)
                   scene's goal (m)
``timing``         ``None``                                   ``None``
``stored_accel``   largest gap (m/s^2) between a trajectory's   its tolerance (m/s^2, see
                   stored accelerations and its Hermite         ``trajopt.certificate``)
                   interpolant's
``max_pitch_deg``  largest climb/descent angle (deg)          ``vehicle.max_pitch_deg``
``max_turn_deg``   largest heading change (deg)               ``vehicle.max_turn_deg``
``max_curvature``  largest curvature (1/m; ``inf`` at a       ``1 / vehicle.min_turn_radius``
                   corner)
``max_speed``      largest speed (m/s), ``None`` without a    ``vehicle.max_speed``
                   trajectory
``max_accel``      largest acceleration (m/s^2), ``None``     ``vehicle.max_accel``
                   without a trajectory
=================  =========================================  ======================================

``bound`` is the scene's limit; the tolerance the figure was judged with is in
``Certificate.limits`` (``tol_clearance``, ``tol_bounds``, ``tol_endpoint``;
``LIMIT_RTOL`` for the ``max_*`` figures).

``certified`` says whether the violation itself is established:

- ``True``: a point of the object (a sample, a minimiser, a subdivision
  point) breaks the limit -- the limit is *violated*;
- ``False``: no point was found breaking it, yet the limit could not be
  certified either -- a lower bound still fails after ``max_refine``
  refinements, obstacles move and a path has no timing (``timing``), or the
  scene limits speed or acceleration and the result has no trajectory to
  check them against.  The limit is *not certified*.

Both kinds make the certificate not ok.

:data:`FLYABILITY` lists the limits a collision-free path may break and still
be a usable, if rough, result: the pipeline reports a run breaking only these
``approximate``; any other violation (clearance, bounds, altitude, endpoints,
timing, stored accelerations that disagree with the positions) makes it ``solver_error`` (:func:`certificate_status`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from trajopt.core.errors import InvalidParameterError
from trajopt.core.status import Status

__all__ = ["FLYABILITY", "KEYS", "LIMITS", "SAFETY", "Violation", "certificate_status", "limits_of"]

#: Limits that make a path wrong, not merely rough, when broken.
SAFETY = ("clearance", "bounds", "altitude", "start", "goal", "timing", "stored_accel")
#: Limits a collision-free path may break and still be an ``approximate`` result.
FLYABILITY = ("max_pitch_deg", "max_turn_deg", "max_curvature", "max_speed", "max_accel")
#: The stable vocabulary of :attr:`Violation.limit`.
LIMITS = SAFETY + FLYABILITY
#: Keys of :meth:`Violation.to_dict` (``message`` is optional on reading).
KEYS = ("limit", "value", "bound", "where", "certified", "message")


@dataclass(frozen=True)
class Violation:
    """One broken (or uncertifiable) limit of a certificate.

    Attributes
    ----------
    limit : str
        One of :data:`LIMITS` (see the module docstring for what ``value``
        and ``bound`` are for each).
    value : float or None
        The figure that breaks the limit, in the limit's unit; ``None`` when
        there is none (``timing``; speed of an object without a trajectory).
    bound : float or None
        The scene's limit ``value`` was judged against (tolerances excluded).
    where : dict or None
        Where ``value`` is attained, as in ``Certificate.worst``: ``point``
        (m), ``param`` (the object's parameter), ``time`` (s or ``None``) and,
        for clearance, ``obstacle`` (index) and ``label``; ``None`` when the
        violation has no single location.
    certified : bool
        ``True`` when a point of the object is shown to break the limit;
        ``False`` when the limit merely could not be certified.
    message : str
        The human-readable line, also in ``Certificate.violations``.

    Raises
    ------
    InvalidParameterError
        For a ``limit`` outside :data:`LIMITS`, a non-boolean ``certified`` or
        a non-string ``message``.
    """

    limit: str
    value: float | None
    bound: float | None
    where: dict[str, Any] | None
    certified: bool
    message: str

    def __post_init__(self) -> None:
        if self.limit not in LIMITS:
            raise InvalidParameterError(
                f"Violation.limit: must be one of {list(LIMITS)}, got {self.limit!r}"
            )
        if not isinstance(self.certified, bool):
            raise InvalidParameterError(
                f"Violation.certified: must be true or false, got {self.certified!r}"
            )
        if not isinstance(self.message, str):
            raise InvalidParameterError(
                f"Violation.message: must be a string, got {self.message!r}"
            )

    @property
    def flyability(self) -> bool:
        """True for a limit of :data:`FLYABILITY` (pitch, turn, curvature, speed, acceleration)."""
        return self.limit in FLYABILITY

    @property
    def verdict(self) -> str:
        """``"violated"`` when :attr:`certified`, else ``"not certified"``."""
        return "violated" if self.certified else "not certified"

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary of :data:`KEYS` (non-finite floats stay floats)."""
        return {
            "limit": self.limit,
            "value": self.value,
            "bound": self.bound,
            "where": None if self.where is None else dict(self.where),
            "certified": self.certified,
            "message": self.message,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Violation:
        """Inverse of :meth:`to_dict`; ``message`` may be absent (empty).

        Raises
        ------
        InvalidParameterError
            For a missing key or a value of the wrong type.
        """
        for key in KEYS[:-1]:
            if key not in d:
                raise InvalidParameterError(f"Violation.{key}: required key is missing")
        where = d["where"]
        if where is not None and not isinstance(where, Mapping):
            raise InvalidParameterError(
                f"Violation.where: must be an object or null, got {where!r}"
            )
        return cls(
            limit=d["limit"],
            value=_number("value", d["value"]),
            bound=_number("bound", d["bound"]),
            where=None if where is None else dict(where),
            certified=d["certified"],
            message=d.get("message", ""),
        )

    def detail(self) -> str:
        """The message without its own ``"<limit>: "`` prefix, plus where it happens.

        The location (``at [x, y, z]``, and the obstacle for clearance) is
        added when the message does not give one.
        """
        text = self.message or f"{_fmt(self.value)} against {_fmt(self.bound)}"
        prefix = f"{self.limit}: "
        if text.startswith(prefix):
            text = text[len(prefix) :]
        where = self.where or {}
        point = where.get("point")
        if point is not None and " at [" not in text:
            text += " at [" + ", ".join(_fmt(float(x)) for x in point) + "]"
            if where.get("obstacle") is not None:
                label = where.get("label")
                text += f" (obstacle {where['obstacle']}" + (f" {label!r})" if label else ")")
        return text

    def describe(self) -> str:
        """One line for a terminal: ``"<verdict> <limit>: <detail>"``.

        Example: ``violated clearance: min_clearance -8.9 < margin 1 at [50, 30, 10]
        (obstacle 0 'dome')``.
        """
        return f"{self.verdict} {self.limit}: {self.detail()}"


def _number(key: str, x: Any) -> float | None:
    if x is None:
        return None
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise InvalidParameterError(f"Violation.{key}: must be a number or null, got {x!r}")
    return float(x)


def _fmt(x: float | None) -> str:
    if x is None:
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.6g}"


def limits_of(violations: Sequence[Violation]) -> list[str]:
    """The distinct limits of ``violations``, in order of first appearance."""
    return list(dict.fromkeys(v.limit for v in violations))


def certificate_status(violations: Sequence[Violation]) -> Status:
    """Status of the certify stage from the certificate's structured violations.

    Decided by :attr:`Violation.limit` alone (never by the text):

    - ``ok`` without violations;
    - ``approximate`` when every violated limit is a flyability limit
      (:data:`~trajopt.core.verdict.FLYABILITY`: pitch, turn, curvature,
      speed, acceleration), violated or merely not certified -- a
      collision-free path a smoother and a retiming stage are to make flyable;
    - ``solver_error`` as soon as any other limit (clearance, bounds,
      altitude band, start, goal, timing) is violated or not certified, which
      a correct planner and pruner never produce: the result is then wrong,
      not merely rough.

    Parameters
    ----------
    violations : sequence of Violation
        ``Certificate.violation_details``.

    Raises
    ------
    InvalidParameterError
        If an item is not a :class:`~trajopt.core.verdict.Violation` (for
        instance one of the message strings of ``Certificate.violations``).
    """
    for v in violations:
        if not isinstance(v, Violation):
            raise InvalidParameterError(
                "certificate_status: expects Violation objects (Certificate.violation_details), "
                f"got {type(v).__name__}"
            )
    if not violations:
        return Status.OK
    if all(v.limit in FLYABILITY for v in violations):
        return Status.APPROXIMATE
    return Status.SOLVER_ERROR
