"""Partial shortcuts: shorten a pruned path through points inside its segments.

Greedy pruning (:func:`sampling.prune`, paper 000 §2.2) only drops
waypoints, so every corner of the result is a tree node.  The shortest path
in the same homotopy class bends at obstacle surfaces, usually *between*
the tree's nodes.  :func:`shorten` gets closer to it with the pruner itself:
each round densifies the polyline -- ``m`` equal pieces per segment, which
changes neither its shape nor its arc-length timing, so it is still free at
its own times ``t = t0 + L / speed`` -- and prunes it again (``furthest``
mode).  A shortcut now may start and end inside a segment, which is OMPL's
``PathSimplifier::shortcutPath`` made deterministic (a grid of candidate
points instead of random ones).  Rounds run at ``m`` = 4, 8, 16, 32, each
level repeated while it shortens the path by more than ``rtol``, at most
``max_rounds`` rounds in all.

Every returned segment passed the pruner's exact swept-sphere check (moving
obstacles at the shifted times included), the endpoints are kept and the
length never grows: a round that does not shorten is discarded.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from trajopt.core.errors import InvalidParameterError

__all__ = ["LEVELS", "densify", "shorten"]

#: Pieces per segment of the successive rounds.
LEVELS = (4, 8, 16, 32)


def densify(w: np.ndarray, m: int) -> np.ndarray:
    """``m`` equal pieces per segment of the polyline ``w`` (shape (n, d) -> ((n-1) m + 1, d))."""
    n, d = w.shape
    if n < 2 or m <= 1:
        return np.array(w, dtype=float)
    f = np.arange(m, dtype=float) / m  # (m,)
    a = w[:-1, None, :]
    seg = (w[1:] - w[:-1])[:, None, :]
    out = np.empty(((n - 1) * m + 1, d))
    out[:-1] = (a + f[None, :, None] * seg).reshape(-1, d)
    out[-1] = w[-1]
    return out


def _length(w: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())


def shorten(
    waypoints: np.ndarray,
    checker: Any,
    t0: float = 0.0,
    speed: float = math.inf,
    levels: tuple[int, ...] = LEVELS,
    max_rounds: int = 12,
    rtol: float = 1e-5,
) -> np.ndarray:
    """Shorten a free polyline by partial shortcuts (see the module docstring).

    Parameters
    ----------
    waypoints : numpy.ndarray, shape (n, d)
        Free at its own times (m), e.g. the output of :func:`sampling.prune`.
    checker : CollisionChecker
    t0 : float
        Time (s) at the first waypoint.
    speed : float
        m/s timing the waypoints against moving obstacles; ``inf`` = static.
    levels : tuple of int
        Pieces per segment of the successive rounds (each >= 2).
    max_rounds : int
        Upper bound on the number of rounds (each is one densify + prune).
    rtol : float
        A level is repeated while a round shortens the path by more than
        ``rtol`` times its length.

    Returns
    -------
    numpy.ndarray, shape (k, d)
        Same endpoints, length at most the input's, every segment free at
        the times of the returned path.
    """
    from sampling.pruning import prune

    x = np.array(waypoints, dtype=float, order="C")
    if x.shape[0] < 3:
        return x
    best = _length(x)
    rounds = 0
    for m in levels:
        while rounds < max_rounds:
            rounds += 1
            try:
                y = prune(densify(x, int(m)), checker, t0=t0, speed=speed, mode="furthest")
            except InvalidParameterError:  # a piece on a margin the kernel now rejects: stop
                return x
            ly = _length(y)
            if ly >= best:
                break
            gain = best - ly
            x, best = y, ly
            if gain <= rtol * best:
                break
        if rounds >= max_rounds:
            break
    return x
