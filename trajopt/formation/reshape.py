"""Reshaping the formation where an ideal point is not free: falling into the leader's trail.

Paper 000 keeps every follower at its body-frame offset (eq. 3.1) and lets
the threat repulsion push it away from a threat.  In a tight scene -- a
1.5 m hole in a wall, a cluttered 20 m cube -- the ideal point itself lies
inside an obstacle or outside the workspace for seconds at a time, and a
follower pulled towards it has nowhere to go: its QP then needs slack.  A
formation that cannot fit has to change shape.

The goal each follower's APF pulls towards is therefore the ideal point
*projected into free space along the segment to its trail point*:

.. math::

    G_i(t) = C_i(t) + \\alpha_i(t)\\, (Tar_i(t) - C_i(t)), \\qquad
    C_i(t) = Path(t - \\ell_i),

where ``C_i`` is the leader's own position ``ell_i`` seconds earlier (its
trail: a certified track, clear of every static obstacle), and
``alpha_i(t)`` in [0, 1] the largest fraction of the segment ``C_i ->
Tar_i`` whose samples all keep ``(1 + buffer)`` times the required
clearance (``R + margin``) from every obstacle, moving ones at ``t``.  In
open space ``alpha = 1`` and the formation is the paper's; next to a wall
the follower slides towards the leader's track, and in a hole it flies it
in single file, ``ell_i`` behind the leader.  The lags are distinct
multiples of ``trail_spacing * separation / v_ref`` (``v_ref`` the leader's
median speed), so followers in single file stay apart along the track.

``alpha`` is rate limited in both directions (forward and backward in
time, at most ``1 / t_r`` per second with ``t_r = 2 |Delta_i| / v_ref``):
the goal moves continuously, and a follower starts to fall in before the
ideal point stops being free.

This only moves the point the APF attraction pulls towards; every limit
is still the QP's (clearance, separation, speed, acceleration, turn,
bounds), and the result is certified as before.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["reshaped_goals", "trail_lags"]

#: Samples along each segment from the trail point to the ideal point.
SEGMENT_SAMPLES = 9
#: Gradient steps moving a trail point into free space.
PROJECT_STEPS = 4


def trail_lags(
    offsets: list[np.ndarray], separation: float, v_ref: float, spacing: float
) -> np.ndarray:
    """Time lags ``ell_i`` (s) of the followers in single file behind the leader.

    Followers are ranked by ``|Delta_i|`` (then by index); the ``r``-th
    (from 1) gets ``r * spacing * separation / v_ref``.
    """
    n = len(offsets)
    order = sorted(range(n), key=lambda i: (float(np.linalg.norm(offsets[i])), i))
    unit = spacing * max(separation, 0.0) / max(v_ref, 1e-9)
    if unit <= 0.0:  # no separation: half a body-frame offset behind
        unit = (
            0.5 * max((float(np.linalg.norm(o)) for o in offsets), default=0.0) / max(v_ref, 1e-9)
        )
    lags = np.zeros(n)
    for r, i in enumerate(order):
        lags[i] = (r + 1) * unit
    return lags


def _into_free(
    x: np.ndarray, t: np.ndarray, checker: Any, need: float, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """Points moved up the distance field until they keep ``need`` (a few gradient steps).

    ``x + (need - phi(x)) grad phi(x)``, repeated ``PROJECT_STEPS`` times, each
    step kept only where it does not lower ``phi``; a leader's track that
    grazes a hole's rim moves towards the hole's centre.
    """
    x = np.array(x, float)
    d, g = checker.distance(x, t, gradient=True)
    d = np.asarray(d, float)
    for _ in range(PROJECT_STEPS):
        short = d < need
        if not np.any(short):
            break
        y = np.clip(x[short] + (need - d[short])[:, None] * g[short], lo, hi)
        dy, gy = checker.distance(y, t[short], gradient=True)
        better = dy > d[short]
        idx = np.flatnonzero(short)[better]
        x[idx], d[idx], g[idx] = y[better], dy[better], gy[better]
    return x


def _free_fraction(
    a: np.ndarray,
    b: np.ndarray,
    t: np.ndarray,
    checker: Any,
    need: float,
    lo: np.ndarray,
    hi: np.ndarray,
    skip_start: bool = False,
) -> np.ndarray:
    """Largest fraction of each segment ``a -> b`` whose samples from ``a`` on are all free."""
    beta = np.linspace(0.0, 1.0, SEGMENT_SAMPLES)
    X = a[:, None, :] + beta[None, :, None] * (b - a)[:, None, :]  # (K + 1, S, 3)
    n, s = X.shape[0], X.shape[1]
    d = np.asarray(checker.distance(X.reshape(-1, 3), np.repeat(t, s)), float).reshape(n, s)
    ok = (d >= need) & np.all((X >= lo) & (X <= hi), axis=2)
    if skip_start:  # the leader's own position: certified, tested with its own clearance
        ok[:, 0] = True
    first_bad = np.where(ok.all(axis=1), s, np.argmin(ok, axis=1))
    frac = np.where(first_bad >= s, 1.0, beta[np.maximum(first_bad - 1, 0)])
    frac[first_bad == 0] = 0.0
    return frac


def reshaped_goals(
    leader: Any,
    times: np.ndarray,
    target: np.ndarray,
    lag: float,
    checker: Any,
    need: float,
    rate: float,
    lo: np.ndarray,
    hi: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The goals ``G_i(t_k)`` of one follower and their ``alpha_i(t_k)``.

    Parameters
    ----------
    leader : trajectory
        ``__call__(t, 0)`` -> positions (m).
    times : numpy.ndarray, shape (K + 1,)
        Step times, s.
    target : numpy.ndarray, shape (K + 1, 3)
        Ideal points ``Tar_i(t_k)`` (m).
    lag : float
        ``ell_i``, s.
    checker : CollisionChecker
        Exact signed distances (radius 0).
    need : float
        Clearance a goal point must keep, m.
    rate : float
        Largest change of ``alpha`` per second.
    lo, hi : numpy.ndarray, shape (3,)
        Workspace box (a sample outside it is not free).

    Returns
    -------
    goals : numpy.ndarray, shape (K + 1, 3)
    alpha : numpy.ndarray, shape (K + 1,)
    """
    t = np.asarray(times, float)
    t0 = float(t[0])
    tl = np.maximum(t - lag, t0)
    trail = np.asarray(leader(tl, 0), float)
    # before the leader has flown ``lag`` the trail is its start: keep the ideal point there
    early = t - lag < t0
    trail = _into_free(trail, t, checker, need, lo, hi)
    seg = target - trail
    here = np.asarray(leader(t, 0), float)
    # the free fraction of the segment from the trail point to the ideal point, and of the one
    # from the leader to the ideal point (a formation the leader cannot "see" across a wall has
    # to fall in before the leader passes the hole, not when its ideal point meets the wall)
    alpha = np.minimum(
        _free_fraction(trail, target, t, checker, need, lo, hi),
        _free_fraction(here, target, t, checker, need, lo, hi, skip_start=True),
    )
    alpha[early] = 1.0
    n = t.shape[0]
    step = rate * np.diff(t)
    for k in range(n - 2, -1, -1):  # anticipate: fall in before the ideal point stops being free
        alpha[k] = min(alpha[k], alpha[k + 1] + step[k])
    for k in range(1, n):  # and come back out gradually
        alpha[k] = min(alpha[k], alpha[k - 1] + step[k - 1])
    return trail + alpha[:, None] * seg, alpha
