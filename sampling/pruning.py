"""Greedy redundant-node pruning of a waypoint path (paper 000, §2.2).

From the current waypoint ``i`` the path is connected straight to a later
waypoint ``j`` whose segment ``[w_i, w_j]`` is collision-free; the waypoints
in between are dropped and the procedure repeats from ``j`` until the goal.
Paper 000 words the choice of ``j`` two ways, which differ when visibility is
not monotone along the path (``w_{j+2}`` visible from ``w_i`` although
``w_{j+1}`` is not):

``mode="paper"`` -- the procedure as the paper spells it out: test
    ``j = i+1, i+2, ...`` in order, stop at the *first blocked* ``j`` and
    connect to ``j - 1`` (``O(n)`` segment checks in total).
``mode="furthest"`` (default) -- "the furthest subsequent node that can be
    connected directly", the paper's first sentence: test ``j`` from the
    goal backwards and take the first (largest) free one (``O(n^2)`` checks
    at worst).  Each step reaches at least as far as ``"paper"``, and the
    extra checks are cheap next to planning, hence the default.

Both keep the endpoints, never lengthen the path (each shortcut replaces a
sub-polyline by the straight segment between its ends) and return a path
whose every segment passed the exact swept-sphere check of the collision
kernels.

Moving obstacles
----------------
A waypoint is reached at ``t = t0 + L / speed`` with ``L`` the path length
flown so far, so a shortcut makes every later waypoint *earlier*.  A shortcut
``i -> j`` is therefore accepted only if ``[w_i, w_j]`` is free at its times
**and** the rest of the input path from ``w_j`` is still free at the shifted
times; the input being free at its own times, ``j = i + 1`` always passes, so
the greedy never gets stuck.  With static obstacles (or ``speed = inf``) the
suffix test is skipped.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from trajopt.core.errors import InvalidParameterError
from trajopt.world.kernels import point_free_nb, segment_free_nb

__all__ = ["prune"]


@njit(cache=True)
def _t(t0: float, length: float, speed: float) -> float:
    return t0 + length / speed if math.isfinite(speed) else t0


@njit(cache=True)
def _first_bad(data: Any, w: np.ndarray, t0: float, speed: float) -> int:
    """-1 if ``w`` is free at its own times, else ``2 i`` (waypoint i) or ``2 i + 1`` (segment i)."""
    n = w.shape[0]
    length = 0.0
    for i in range(n):
        if i > 0:
            length += np.sqrt(np.sum((w[i] - w[i - 1]) ** 2))
        if not point_free_nb(data, w[i], _t(t0, length, speed)):
            return 2 * i
    length = 0.0
    for i in range(n - 1):
        seg = np.sqrt(np.sum((w[i + 1] - w[i]) ** 2))
        if not segment_free_nb(
            data, w[i], w[i + 1], _t(t0, length, speed), _t(t0, length + seg, speed)
        ):
            return 2 * i + 1
        length += seg
    return -1


@njit(cache=True)
def _suffix_free(
    data: Any, w: np.ndarray, j: int, tj_len: float, t0: float, speed: float, counter: np.ndarray
) -> bool:
    length = tj_len
    for k in range(j, w.shape[0] - 1):
        seg = np.sqrt(np.sum((w[k + 1] - w[k]) ** 2))
        counter[0] += 1
        if not segment_free_nb(
            data, w[k], w[k + 1], _t(t0, length, speed), _t(t0, length + seg, speed)
        ):
            return False
        length += seg
    return True


@njit(cache=True)
def _ok(
    data: Any,
    w: np.ndarray,
    i: int,
    j: int,
    li: float,
    t0: float,
    speed: float,
    moving: bool,
    counter: np.ndarray,
) -> bool:
    seg = np.sqrt(np.sum((w[j] - w[i]) ** 2))
    counter[0] += 1
    if not segment_free_nb(data, w[i], w[j], _t(t0, li, speed), _t(t0, li + seg, speed)):
        return False
    if moving:
        return _suffix_free(data, w, j, li + seg, t0, speed, counter)
    return True


@njit(cache=True)
def _prune_nb(
    data: Any,
    w: np.ndarray,
    t0: float,
    speed: float,
    moving: bool,
    furthest: bool,
    counter: np.ndarray,
) -> np.ndarray:
    n = w.shape[0]
    keep = np.empty(n, np.int64)
    keep[0] = 0
    m = 1
    i = 0
    li = 0.0  # length flown up to w_i along the pruned path
    while i < n - 1:
        nxt = i + 1  # always feasible (invariant: the suffix from i is free at li)
        if furthest:
            for j in range(n - 1, i + 1, -1):
                if _ok(data, w, i, j, li, t0, speed, moving, counter):
                    nxt = j
                    break
        else:
            for j in range(i + 2, n):
                if _ok(data, w, i, j, li, t0, speed, moving, counter):
                    nxt = j
                else:
                    break
        li += np.sqrt(np.sum((w[nxt] - w[i]) ** 2))
        keep[m] = nxt
        m += 1
        i = nxt
    return keep[:m].copy()


def prune(
    path_or_waypoints: Any,
    checker: Any,
    t0: float = 0.0,
    speed: float | None = None,
    mode: str = "furthest",
) -> np.ndarray:
    """Remove redundant waypoints greedily (paper 000, §2.2).

    Parameters
    ----------
    path_or_waypoints : Path or array_like, shape (n, d)
        A polyline (m) that is collision-free at its own times
        ``t_k = t0 + L_k / speed`` (``L_k`` the length up to waypoint ``k``).
        A :class:`trajopt.core.path.Path` is accepted (its ``waypoints``).
    checker : CollisionChecker
        Its ``data`` is passed to the compiled kernels (``point_free_nb``,
        ``segment_free_nb``); bounds and altitude band included.
    t0 : float
        Time (s) at the first waypoint.
    speed : float, optional
        Flight speed (m/s) timing the waypoints against moving obstacles
        (``vehicle.cruise_speed``, as the planners use).  Required when the
        checker has moving obstacles; without any, it is ignored and every
        check is at ``t0``.  ``inf`` explicitly evaluates everything at ``t0``.
    mode : {"furthest", "paper"}
        Choice of the next waypoint, see the module docstring.

    Returns
    -------
    numpy.ndarray, shape (k, d), k <= n
        A subsequence of the input containing its first and last waypoints;
        every segment is free (exact swept-sphere check) at the times of the
        pruned path, and its length is at most the input's.

    Raises
    ------
    InvalidParameterError
        Bad ``mode``, ``speed <= 0``, no ``speed`` with moving obstacles, a non-finite or wrongly shaped input, or
        an input that is itself not collision-free (the message names the
        first offending waypoint or segment).
    """
    if mode not in ("furthest", "paper"):
        raise InvalidParameterError(
            f"prune.mode: must be one of ['furthest', 'paper'], got {mode!r}"
        )
    w = getattr(path_or_waypoints, "waypoints", path_or_waypoints)
    w = np.ascontiguousarray(np.asarray(w, dtype=float))
    dim = int(checker.packed.dim) if hasattr(checker.packed, "dim") else w.shape[-1]
    if w.ndim != 2 or w.shape[0] < 1 or w.shape[1] != dim:
        raise InvalidParameterError(f"prune.path: must have shape (n, {dim}), got {w.shape}")
    if not np.all(np.isfinite(w)):
        raise InvalidParameterError("prune.path: waypoints must be finite")
    if speed is None:
        if bool(np.any(checker.packed.moving)):
            raise InvalidParameterError(
                "prune.speed: required when obstacles move (pass vehicle.cruise_speed), got None"
            )
        speed = math.inf
    speed = float(speed)
    if not (speed > 0.0):
        raise InvalidParameterError(f"prune.speed: must be > 0, got {speed!r}")
    if not math.isfinite(float(t0)):
        raise InvalidParameterError(f"prune.t0: must be finite, got {t0!r}")
    bad = int(_first_bad(checker.data, w, float(t0), speed))
    if bad >= 0:
        what = f"waypoint {bad // 2}" if bad % 2 == 0 else f"segment {bad // 2} -> {bad // 2 + 1}"
        raise InvalidParameterError(
            f"prune.path: {what} is not collision-free; only a free path can be pruned"
        )
    if w.shape[0] <= 2:
        return w.copy()
    moving = bool(np.any(checker.packed.moving)) and math.isfinite(speed)
    counter = np.zeros(1, np.int64)
    keep = _prune_nb(checker.data, w, float(t0), speed, moving, mode == "furthest", counter)
    return w[keep].copy()
