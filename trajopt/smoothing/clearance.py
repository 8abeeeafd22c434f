"""Sampled clearance with a Lipschitz bound between samples, for the heuristic smoothers.

Shared by :mod:`trajopt.smoothing.bezier` and :mod:`trajopt.smoothing.bspline`
(their own collision test; the wrapper's :func:`trajopt.certify` judges the
result independently).

The signed distance ``phi`` to the nearest obstacle surface
(:meth:`CollisionChecker.distance`) is 1-Lipschitz in space and
``v_obs``-Lipschitz in time (``v_obs`` the fastest obstacle).  Between two
samples ``q_l, q_r`` of a curve whose arc between them is at most ``h`` and
whose times differ by ``tau``, every point is within the *reach*
``H = h + v_obs tau`` of both, so

.. math:: \\phi \\ge \\max_{\\sigma \\in [0, H]} \\min(\\phi_l - \\sigma, \\phi_r - (H - \\sigma))
          = \\frac{\\phi_l + \\phi_r - H}{2}

on the whole interval.  An interval is *clear* when this bound is ``>= R``
(``R`` = vehicle radius + margin, the checker's radius): the test never calls
a colliding interval clear, and it is conservative by about ``H / 2``.

Timing against moving obstacles follows the certificate: a geometric curve is
flown at ``vehicle.cruise_speed`` from ``t = 0``, ``t`` = arc length / speed.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.core.errors import InvalidParameterError

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.world.collision import CollisionChecker
    from trajopt.world.scene import Scene

__all__ = [
    "REPAIRABLE",
    "check_int",
    "check_real",
    "cruise_timing",
    "interval_bounds",
    "obstacle_speed",
]

#: Certificate limits a heuristic repairs by shrinking its curve toward the (safe) polyline.
REPAIRABLE = ("clearance", "bounds", "altitude")


def obstacle_speed(scene: Scene) -> float:
    """Speed of the fastest moving obstacle, m/s (0 when all are static)."""
    return max(
        (
            float(np.linalg.norm(np.asarray(ob.velocity, float)))
            for ob in scene.obstacles
            if ob.moving
        ),
        default=0.0,
    )


def cruise_timing(scene: Scene) -> float:
    """``1 / cruise_speed`` (s/m) when some obstacle moves, else 0 (time plays no part).

    Without ``vehicle.cruise_speed`` a geometric curve has no timing: 0 is
    returned too (moving obstacles are then checked at ``t = 0``, and the
    certificate reports the clearance against them as not certified).
    """
    if not any(ob.moving for ob in scene.obstacles) or not scene.vehicle.cruise_speed:
        return 0.0
    return 1.0 / float(scene.vehicle.cruise_speed)


def interval_bounds(
    checker: CollisionChecker,
    points: np.ndarray,
    arc_bound: np.ndarray,
    times: np.ndarray | None,
    v_obs: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distances at the samples and a lower bound of ``phi`` on every interval between them.

    Parameters
    ----------
    checker : CollisionChecker
    points : numpy.ndarray, shape (m, d)
        Successive samples of a curve (m >= 2).
    arc_bound : numpy.ndarray, shape (m - 1,)
        Upper bound of the arc length between successive samples, m.
    times : numpy.ndarray, shape (m,), or None
        Times of the samples (s); ``None`` for a static scene.
    v_obs : float
        Speed of the fastest obstacle, m/s.

    Returns
    -------
    dist : numpy.ndarray, shape (m,)
        Signed distance at the samples (m).
    grad : numpy.ndarray, shape (m, d)
        Its unit gradient.
    lower : numpy.ndarray, shape (m - 1,)
        ``(phi_l + phi_r - H) / 2`` per interval (module doc), m.
    """
    dist, grad = checker.distance(points, times, gradient=True)
    reach = np.asarray(arc_bound, float)
    if times is not None and v_obs > 0.0:
        reach = reach + v_obs * np.abs(np.diff(times))
    lower = 0.5 * (dist[:-1] + dist[1:] - reach)
    return np.asarray(dist), np.asarray(grad), lower


def check_real(
    method: str,
    name: str,
    value: Any,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    allow_none: bool = False,
) -> None:
    """Raise a one-line :class:`InvalidParameterError` unless ``value`` is a real in the range.

    The message reads ``<method>.<name>: must be <rule>, got <value>``.
    """
    if value is None and allow_none:
        return
    lo_s = "" if lo is None else (f"> {lo:g}" if lo_open else f">= {lo:g}")
    hi_s = "" if hi is None else (f"< {hi:g}" if hi_open else f"<= {hi:g}")
    rule = " and ".join(s for s in (lo_s, hi_s) if s) or "finite"
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if ok:
        v = float(value)
        ok = math.isfinite(v)
        if ok and lo is not None:
            ok = v > lo if lo_open else v >= lo
        if ok and hi is not None:
            ok = v < hi if hi_open else v <= hi
    if not ok:
        none = " (or None)" if allow_none else ""
        raise InvalidParameterError(
            f"{method}.{name}: must be a number {rule}{none}, got {value!r}"
        )


def check_int(method: str, name: str, value: Any, *, lo: int = 0) -> None:
    """Raise a one-line :class:`InvalidParameterError` unless ``value`` is an integer ``>= lo``."""
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool) and int(value) >= lo
    if not ok:
        raise InvalidParameterError(f"{method}.{name}: must be an integer >= {lo}, got {value!r}")
