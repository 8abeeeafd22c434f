"""A leader trajectory from a polyline: corner fillets flown at cruise speed.

A stop-gap until the pipeline's own smoothing and retiming
(``trajopt.smooth`` + ``trajopt.retime``) give the leader: every interior
corner of the polyline is replaced by a circular arc of radius ``radius``
tangent to both segments (the tangent length ``radius tan(theta / 2)``
shortened, and the radius with it, when two fillets would overlap), and the
path is flown at the constant speed ``speed``: samples every ``speed * dt``
metres on each line and arc, with exact positions, velocities (``speed``
times the unit tangent) and accelerations (``speed^2 / r`` towards the
centre on an arc, 0 on a line; at a line/arc junction the mean of the two).

The arc of a corner of angle ``theta`` lies at most ``radius (1 / cos(theta
/ 2) - 1)`` inside the corner, so a polyline planned with that much extra
margin keeps the scene's clearance (:func:`max_corner_cut`).  The caller
certifies the result; nothing here is trusted.
"""

from __future__ import annotations

import math

import numpy as np

from trajopt.core.errors import InvalidParameterError
from trajopt.core.trajectory import SampledTrajectory

__all__ = ["fillet_trajectory", "max_corner_cut"]


def _corners(w: np.ndarray) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
    out = []
    for i in range(1, len(w) - 1):
        a = w[i] - w[i - 1]
        b = w[i + 1] - w[i]
        na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
        da, db = a / na, b / nb
        th = math.atan2(float(np.linalg.norm(np.cross(da, db))), float(da @ db))
        out.append((i, da, db, th))
    return out


def _clean(waypoints: np.ndarray) -> np.ndarray:
    w = np.asarray(waypoints, float)
    if w.ndim != 2 or w.shape[1] != 3 or w.shape[0] < 2:
        raise InvalidParameterError(f"waypoints: expected shape (n >= 2, 3), got {w.shape}")
    keep = [0]
    for i in range(1, len(w)):
        if np.linalg.norm(w[i] - w[keep[-1]]) > 1e-9:
            keep.append(i)
    return w[keep]


def max_corner_cut(waypoints: np.ndarray, radius: float) -> float:
    """Largest distance (m) by which a fillet of ``radius`` moves inside a corner."""
    w = _clean(waypoints)
    cuts = [radius * (1.0 / math.cos(th / 2.0) - 1.0) for _, _, _, th in _corners(w) if th > 1e-12]
    return max(cuts, default=0.0)


def fillet_trajectory(
    waypoints: np.ndarray, radius: float, speed: float, dt: float = 0.5
) -> SampledTrajectory:
    """The polyline with filleted corners, flown at ``speed``.

    Parameters
    ----------
    waypoints : numpy.ndarray, shape (n, 3)
        m.
    radius : float
        Fillet radius, m (> 0).
    speed : float
        m/s (> 0).
    dt : float
        Target sample step, s.

    Returns
    -------
    SampledTrajectory
        Starts at ``waypoints[0]`` at t = 0 and ends at ``waypoints[-1]``.
    """
    if not (radius > 0 and speed > 0 and dt > 0):
        raise InvalidParameterError("radius, speed, dt: must be > 0")
    w = _clean(waypoints)
    seg_len = np.linalg.norm(np.diff(w, axis=0), axis=1)
    corners = _corners(w)
    tl = np.zeros(len(w))  # tangent length at each waypoint
    for i, _, _, th in corners:
        if th > 1e-12:
            tl[i] = radius * math.tan(th / 2.0)
    # fillets must not overlap: shrink both ends of a segment proportionally
    for s in range(len(seg_len)):
        need = tl[s] + tl[s + 1]
        if need > seg_len[s]:
            f = seg_len[s] / need * (1.0 - 1e-9)
            tl[s] *= f
            tl[s + 1] *= f
    pieces: list[tuple[str, tuple]] = []  # ("line", (p0, p1)) or ("arc", (A, d_in, n, r, theta))
    cur = w[0]
    for i, da, db, th in corners:
        A = w[i] - tl[i] * da
        if np.linalg.norm(A - cur) > 1e-9:
            pieces.append(("line", (cur, A)))
        if th > 1e-12 and tl[i] > 0:
            r = tl[i] / math.tan(th / 2.0)
            nvec = db - (db @ da) * da
            nvec /= np.linalg.norm(nvec)
            pieces.append(("arc", (A, da, nvec, r, th)))
            cur = w[i] + tl[i] * db
        else:
            cur = w[i]
    if np.linalg.norm(w[-1] - cur) > 1e-9:
        pieces.append(("line", (cur, w[-1])))
    ds = speed * dt
    P: list[np.ndarray] = []
    Vs: list[np.ndarray] = []
    As: list[np.ndarray] = []
    S: list[float] = []
    s_acc = 0.0
    for kind, data in pieces:
        if kind == "line":
            p0, p1 = data
            length = float(np.linalg.norm(p1 - p0))
            n = max(1, math.ceil(length / ds))
            u = np.linspace(0.0, 1.0, n + 1)
            d = (p1 - p0) / length
            pts = p0[None] + u[:, None] * (p1 - p0)[None]
            vel = np.repeat((speed * d)[None], n + 1, axis=0)
            acc = np.zeros((n + 1, 3))
            ss = s_acc + u * length
        else:
            A, da, nvec, r, th = data
            length = r * th
            n = max(2, math.ceil(length / ds))
            phi = np.linspace(0.0, th, n + 1)
            pts = A[None] + r * (
                np.sin(phi)[:, None] * da[None] + (1 - np.cos(phi))[:, None] * nvec[None]
            )
            tang = np.cos(phi)[:, None] * da[None] + np.sin(phi)[:, None] * nvec[None]
            vel = speed * tang
            inward = -np.sin(phi)[:, None] * da[None] + np.cos(phi)[:, None] * nvec[None]
            acc = (speed * speed / r) * inward
            ss = s_acc + phi * r
        if P:  # the junction sample: shared, acceleration the mean of both sides
            As[-1] = 0.5 * (As[-1] + acc[0])
            pts, vel, acc, ss = pts[1:], vel[1:], acc[1:], ss[1:]
        P.extend(pts)
        Vs.extend(vel)
        As.extend(acc)
        S.extend(ss.tolist())
        s_acc += length
    t = np.asarray(S) / speed
    return SampledTrajectory(t, np.asarray(P), np.asarray(Vs), np.asarray(As))
