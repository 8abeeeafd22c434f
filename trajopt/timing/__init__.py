"""Timing back end: a curve in, a time-optimal trajectory under norm limits out.

``trajopt.retime(curve, vehicle)`` runs TOPPRA (the ``toppra`` package,
imported only when used) with speed and acceleration *norm* limits; see
:mod:`trajopt.timing.api` and ``docs/timing.md``.
"""

from trajopt.timing.api import retime
from trajopt.timing.options import RetimeOptions
from trajopt.timing.result import TimedResult
from trajopt.timing.trajectory import TimedTrajectory

__all__ = ["RetimeOptions", "TimedResult", "TimedTrajectory", "retime"]
