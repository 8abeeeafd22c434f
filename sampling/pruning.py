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

Pitch limit (paper 001, §1.1)
-----------------------------
With ``max_pitch_deg`` (3D) a shortcut ``i -> j`` must also respect the
climb/descent limit of paper 001,

.. math::

    \\tan\\gamma_{ij} = \\frac{|z_j - z_i|}{\\sqrt{(x_j - x_i)^2 + (y_j - y_i)^2}}
    \\le \\tan\\gamma_{max},

or, when the segments it replaces already break the limit, be no steeper
than the steepest of them, ``gamma_ij <= max_{i <= k < j} gamma_{k,k+1}``:
pruning never makes a violation worse.  ``j = i + 1`` passes both tests,
so the greedy still always advances; the pruned path's largest pitch is at
most ``max(gamma_max, largest input pitch)`` (a shortcut may be steeper than
the legs it replaces while within the limit), so every pruned segment is
within the limit whenever every input segment is.  The limit is inclusive (``<=``, no tolerance: a planner
edge exactly at the limit stays allowed).  Without ``max_pitch_deg``
(``None``, default) or in 2D the test is off (the old behaviour).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from sampling.tree import _inline
from trajopt.core.errors import InvalidParameterError
from trajopt.world import numba_boot
from trajopt.world.kernels import segment_free_nb

numba_boot.ensure()  # before any of this module's functions can compile

__all__ = ["prune"]


@_inline
def _t(t0: float, length: float, speed: float) -> float:
    return t0 + length / speed if math.isfinite(speed) else t0


@_inline
def _seg(w: np.ndarray, i: int, j: int) -> float:
    """``|w_j - w_i|`` (m)."""
    s = 0.0
    for k in range(min(w.shape[1], 3)):
        e = w[j, k] - w[i, k]
        s += e * e
    return math.sqrt(s)


@_inline
def _tan_pitch(w: np.ndarray, i: int, j: int) -> float:
    """``tan`` of the pitch of ``[w_i, w_j]``: ``|dz| / |dxy|`` (inf if vertical, 0 in 2D)."""
    if w.shape[1] < 3:
        return 0.0
    dz = abs(w[j, 2] - w[i, 2])
    h = math.hypot(w[j, 0] - w[i, 0], w[j, 1] - w[i, 1])
    if h > 0.0:
        return dz / h
    return math.inf if dz > 0.0 else 0.0


@_inline
def _pitch_ok(w: np.ndarray, i: int, j: int, tan_max: float) -> bool:
    """The shortcut ``i -> j`` keeps the limit, or is no steeper than the steepest replaced leg."""
    tp = _tan_pitch(w, i, j)
    if tp <= tan_max:
        return True
    for k in range(i, j):
        if tp <= _tan_pitch(w, k, k + 1):
            return True
    return False


@_inline
def _first_bad(data: Any, w: np.ndarray, t0: float, speed: float) -> int:
    """-1 if ``w`` is free at its own times, else ``2 i`` (waypoint i) or ``2 i + 1`` (segment i).

    A waypoint is tested as the segment from it to itself: the swept-sphere
    test of a zero-length segment is the point test (the bounds and altitude
    band at the point, then ``phi(0) = sdf(p) >= R`` for each obstacle of
    the point's grid cell), so the pruner compiles the segment kernel only.
    """
    n = w.shape[0]
    length = 0.0
    for i in range(n):
        if i > 0:
            length += _seg(w, i - 1, i)
        ti = _t(t0, length, speed)
        if not segment_free_nb(data, w[i], w[i], ti, ti):
            return 2 * i
    length = 0.0
    for i in range(n - 1):
        seg = _seg(w, i, i + 1)
        if not segment_free_nb(
            data, w[i], w[i + 1], _t(t0, length, speed), _t(t0, length + seg, speed)
        ):
            return 2 * i + 1
        length += seg
    return -1


@_inline
def _suffix_free(
    data: Any, w: np.ndarray, j: int, tj_len: float, t0: float, speed: float, counter: np.ndarray
) -> bool:
    length = tj_len
    for k in range(j, w.shape[0] - 1):
        seg = _seg(w, k, k + 1)
        counter[0] += 1
        if not segment_free_nb(
            data, w[k], w[k + 1], _t(t0, length, speed), _t(t0, length + seg, speed)
        ):
            return False
        length += seg
    return True


@_inline
def _ok(
    data: Any,
    w: np.ndarray,
    i: int,
    j: int,
    li: float,
    t0: float,
    speed: float,
    moving: bool,
    tan_max: float,
    counter: np.ndarray,
) -> bool:
    if not _pitch_ok(w, i, j, tan_max):
        return False
    seg = _seg(w, i, j)
    counter[0] += 1
    if not segment_free_nb(data, w[i], w[j], _t(t0, li, speed), _t(t0, li + seg, speed)):
        return False
    if moving:
        return _suffix_free(data, w, j, li + seg, t0, speed, counter)
    return True


@njit(cache=True, _nrt=False)
def _prune_into(
    data: Any,
    w: np.ndarray,
    t0: float,
    speed: float,
    moving: bool,
    furthest: bool,
    check: bool,
    tan_max: float,
    counter: np.ndarray,
    keep: np.ndarray,
) -> int:
    """The pruning loop (the module's one compiled entry point).

    With ``check``, first verifies that ``w`` is free at its own times and
    returns ``-1 - code`` (``code`` as in :func:`_first_bad`) when it is not.
    ``tan_max`` is ``tan(max_pitch_deg)`` (``inf``: no pitch test).
    Otherwise writes the indices of the kept waypoints to ``keep`` (room for
    ``n``) and returns how many.
    """
    if check:
        bad = _first_bad(data, w, t0, speed)
        if bad >= 0:
            return -1 - bad
    n = w.shape[0]
    keep[0] = 0
    m = 1
    i = 0
    li = 0.0  # length flown up to w_i along the pruned path
    while i < n - 1:
        nxt = i + 1  # always feasible (invariant: the suffix from i is free at li)
        # furthest: j = n-1 down to i+2, the first feasible one; paper: j = i+2 up,
        # the last feasible one before the first infeasible.  One loop, so the
        # shortcut test is inlined (and compiled) once.
        j = n - 1 if furthest else i + 2
        while i + 1 < j < n:
            if _ok(data, w, i, j, li, t0, speed, moving, tan_max, counter):
                nxt = j
                if furthest:
                    break
            elif not furthest:
                break
            j += -1 if furthest else 1
        li += _seg(w, i, nxt)
        keep[m] = nxt
        m += 1
        i = nxt
    return m


def _prune_nb(
    data: Any,
    w: np.ndarray,
    t0: float,
    speed: float,
    moving: bool,
    furthest: bool,
    counter: np.ndarray,
    tan_max: float = math.inf,
) -> np.ndarray:
    """Indices of the waypoints kept by the greedy pruning of a free path ``w``."""
    keep = np.empty(w.shape[0], np.int64)
    m = _prune_into(
        data, w, float(t0), float(speed), moving, furthest, False, float(tan_max), counter, keep
    )
    return keep[:m].copy()


def prune(
    path_or_waypoints: Any,
    checker: Any,
    t0: float = 0.0,
    speed: float | None = None,
    mode: str = "furthest",
    max_pitch_deg: float | None = None,
) -> np.ndarray:
    """Remove redundant waypoints greedily (paper 000, §2.2).

    Parameters
    ----------
    path_or_waypoints : Path or array_like, shape (n, d)
        A polyline (m) that is collision-free at its own times
        ``t_k = t0 + L_k / speed`` (``L_k`` the length up to waypoint ``k``).
        A :class:`trajopt.core.path.Path` is accepted (its ``waypoints``).
    checker : CollisionChecker
        Its ``data`` is passed to the compiled segment kernel
        (``segment_free_nb``); bounds and altitude band included.
    t0 : float
        Time (s) at the first waypoint.
    speed : float, optional
        Flight speed (m/s) timing the waypoints against moving obstacles
        (``vehicle.cruise_speed``, as the planners use).  Required when the
        checker has moving obstacles; without any, it is ignored and every
        check is at ``t0``.  ``inf`` explicitly evaluates everything at ``t0``.
    mode : {"furthest", "paper"}
        Choice of the next waypoint, see the module docstring.
    max_pitch_deg : float, optional
        Pitch limit ``gamma_max`` (degrees, ``0 < . <= 90``;
        ``vehicle.max_pitch_deg``): a shortcut steeper than it is accepted
        only if no steeper than the steepest segment it replaces (module
        docstring).  ``None`` (default), 90 or a 2D path: no pitch test.

    Returns
    -------
    numpy.ndarray, shape (k, d), k <= n
        A subsequence of the input containing its first and last waypoints;
        every segment is free (exact swept-sphere check) at the times of the
        pruned path, and its length is at most the input's.  With
        ``max_pitch_deg`` its largest pitch is at most
        ``max(max_pitch_deg, the input's)``: every segment is within the
        limit if every input segment is.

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
    # a C-contiguous, writable float64 copy: the kernels' one specialisation
    # (a read-only Path.waypoints view would compile another)
    w = np.array(w, dtype=float, order="C")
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
    tan_max = math.inf
    if max_pitch_deg is not None:
        g = float(max_pitch_deg)
        if not (0.0 < g <= 90.0):
            raise InvalidParameterError(
                f"prune.max_pitch_deg: must be in (0, 90], got {max_pitch_deg!r}"
            )
        if g < 90.0:
            tan_max = math.tan(math.radians(g))
    moving = bool(np.any(checker.packed.moving)) and math.isfinite(speed)
    counter = np.zeros(1, np.int64)
    keep = np.empty(w.shape[0], np.int64)
    m = int(
        _prune_into(
            checker.data,
            w,
            float(t0),
            speed,
            moving,
            mode == "furthest",
            True,
            tan_max,
            counter,
            keep,
        )
    )
    if m < 0:
        bad = -1 - m
        what = f"waypoint {bad // 2}" if bad % 2 == 0 else f"segment {bad // 2} -> {bad // 2 + 1}"
        raise InvalidParameterError(
            f"prune.path: {what} is not collision-free; only a free path can be pruned"
        )
    return w[keep[:m]].copy()
