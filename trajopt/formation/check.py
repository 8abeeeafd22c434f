"""Independent checks of a formation: each follower's certificate, and separation over time.

Separation is certified for every time, not only at samples: all vehicles
are evaluated on one time grid of step ``h``; between two grid times the
distance ``|q(t)|`` between two vehicles changes at most at their relative
speed ``w`` (the largest ``|v_i(t) - v_j(t)|`` bound, ``<= |v_i| + |v_j|``
maxima), so on an interval with end distances ``q_a``, ``q_b``

.. math:: \\min |q| \\ge (q_a + q_b - w h) / 2,

which gives the certified lower bound.  Trajectories are evaluated through
their own ``__call__`` (for a :class:`~trajopt.core.trajectory.SampledTrajectory`,
its Hermite cubics), not through the code that made them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.certificate import Certificate
    from trajopt.core.trajectory import SampledTrajectory
    from trajopt.world.scene import Scene

__all__ = ["SeparationReport", "certify_follower", "check_separation"]


@dataclass(frozen=True)
class SeparationReport:
    """Minimum distance between any two vehicles over the whole flight.

    Attributes
    ----------
    ok : bool
        ``lower_bound >= separation (1 - 1e-9)`` (always true without a
        separation).
    separation : float or None
        The scene's ``formation.separation``, m.
    min_distance : float
        Smallest distance found on the grid, m.
    lower_bound : float
        Certified lower bound for every time, m.
    pair : tuple of int
        The closest pair (0 = leader, i = follower i - 1).
    time : float
        Time of the closest sample, s.
    samples : int
        Grid times evaluated.
    """

    ok: bool
    separation: float | None
    min_distance: float
    lower_bound: float
    pair: tuple[int, int]
    time: float
    samples: int

    @property
    def verdict(self) -> str:
        """``ok``, ``violated`` (a sample below the separation) or ``not certified``."""
        if self.ok:
            return "ok"
        if self.separation is not None and self.min_distance < self.separation:
            return "violated"
        return "not certified"

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["pair"] = list(self.pair)
        d["verdict"] = self.verdict
        return d


def check_separation(
    trajectories: Sequence[Any], separation: float | None, spacing: float = 1.0
) -> SeparationReport:
    """Certify the distance between every pair of vehicles over time.

    Parameters
    ----------
    trajectories : sequence of trajectories
        Leader first, then the followers; each has ``__call__(t, order)``
        and a time span (``.t`` of a SampledTrajectory, else ``[0,
        duration]``).  They are compared over the common span.
    separation : float or None
    spacing : float
        Target relative motion between grid times, m (the bound loses at
        most half of it).
    """
    spans = [_span(tr) for tr in trajectories]
    t0 = max(s[0] for s in spans)
    t1 = min(s[1] for s in spans)
    n = len(trajectories)
    if n < 2 or t1 <= t0:
        return SeparationReport(True, separation, math.inf, math.inf, (0, 0), t0, 0)
    # speed bound of each vehicle from a first coarse grid plus its Hermite control points
    vmax = [_speed_bound(tr, t0, t1) for tr in trajectories]
    w = 2.0 * max(vmax)
    h = spacing / w if w > 0 else (t1 - t0)
    m = max(2, math.ceil((t1 - t0) / h) + 1)
    ts = np.linspace(t0, t1, m)
    h = float(ts[1] - ts[0])
    P = np.stack([np.asarray(tr(ts, 0), float) for tr in trajectories])  # (n, m, d)
    best = (math.inf, math.inf, (0, 0), t0)
    for i in range(n):
        for j in range(i + 1, n):
            q = np.linalg.norm(P[i] - P[j], axis=1)
            wij = vmax[i] + vmax[j]
            lower = float(np.min((q[:-1] + q[1:] - wij * h) / 2.0))
            lower = min(lower, float(q.min()))
            k = int(np.argmin(q))
            if lower < best[1] or (lower == best[1] and q[k] < best[0]):
                best = (float(q[k]), lower, (i, j), float(ts[k]))
    found, lower, pair, tk = best
    ok = separation is None or lower >= separation * (1.0 - 1e-9)
    return SeparationReport(ok, separation, found, lower, pair, tk, m)


def _span(tr: Any) -> tuple[float, float]:
    t = getattr(tr, "t", None)
    if t is not None:
        return float(t[0]), float(t[-1])
    return 0.0, float(tr.duration)


def _speed_bound(tr: Any, t0: float, t1: float) -> float:
    """An upper bound of ``|p'(t)|`` on ``[t0, t1]``."""
    ctrl = getattr(tr, "hermite_control", None)
    if callable(ctrl):
        c = ctrl()  # (n - 1, 4, d): the derivative's control points bound the speed
        h = np.diff(np.asarray(tr.t, float))
        d = 3.0 * np.diff(c, axis=1) / h[:, None, None]
        return float(np.linalg.norm(d, axis=2).max())
    ts = np.linspace(t0, t1, 2001)  # pragma: no cover - other trajectory types
    return 1.5 * float(np.linalg.norm(np.asarray(tr(ts, 1)), axis=1).max())


def certify_follower(traj: SampledTrajectory, scene: Scene, **kwargs: Any) -> Certificate:
    """:func:`trajopt.certify` of a follower's trajectory against ``scene``.

    A follower does not fly from the scene's start to its goal: its start
    and goal are its own first and last points (the ``start``/``goal``
    figures are then trivially met); every other limit -- clearance to every
    obstacle (moving ones at the trajectory's own times), bounds, altitude,
    pitch, curvature, speed, acceleration -- is the scene's.
    """
    from trajopt.certificate import certify

    own = dataclasses.replace(scene, start=traj.position[0], goal=traj.position[-1])
    return certify(traj, own, **kwargs)
