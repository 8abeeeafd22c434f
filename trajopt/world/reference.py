"""Reference signed distances to the obstacle kinds, in plain numpy.

This module is the *independent* reference of the distance computations: it
shares no code with the compiled kernels of :mod:`trajopt.world.kernels` (and
must never import them or numba).  The certificate, the scene loader's
start/goal check and the numpy peer of the benchmarks use it.  It is
vectorised over points and loops over obstacles in Python, so it is exact but
not fast.

Sign convention: the signed distance ``phi(x)`` of a closed convex set ``O``
is the Euclidean distance from ``x`` to ``O`` when ``x`` is outside, and minus
the distance from ``x`` to the boundary ``dO`` when ``x`` is inside; it is
zero on the boundary.  Units are metres.

Moving obstacles translate at constant velocity from ``t = 0``, so
``phi(O(t), x) = phi(O(0), x - velocity * t)``.

Formulas
--------
Ball (sphere, circle)
    ``|x - c| - r``.
Vertical capped cylinder
    with ``u = |x_xy - c| - r`` and ``w = |z - (z0 + z1)/2| - (z1 - z0)/2``:
    ``phi = min(max(u, w), 0) + |(max(u, 0), max(w, 0))|``.
Oriented box (box, rectangle)
    with local coordinates ``q = R^T (x - c)`` and ``e = |q| - h`` (``h`` the
    half extents): ``phi = min(max_i e_i, 0) + |max(e, 0)|``.
Convex polytope ``{x : n_f . x <= b_f}`` (unit outward normals ``n_f``)
    inside (``s = max_f (n_f . x - b_f) <= 0``): ``phi = s`` -- the
    complement of an intersection of half-spaces is the union of their
    complements, so the distance to it is the smallest plane distance;
    outside: ``phi`` is the smallest distance to a face polygon, i.e. the
    minimum over (a) the plane distance ``|n_f . x - b_f|`` of every face
    whose plane projection of ``x`` falls inside the face polygon and
    (b) the distance to every boundary edge segment.  Every candidate is the
    distance to a point of the polytope, and the nearest point lies either
    in the relative interior of a face (a) or on an edge (b), so the minimum
    is exact.  In 2D the faces are the edges and (b) alone is used.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from trajopt.world.obstacles import Box, Cylinder, Obstacle, Polyhedron, Sphere

__all__ = ["min_signed_distance", "signed_distance"]

#: Point-edge pairs evaluated at once (bounds the temporary memory).
_CHUNK = 1 << 18


def _points(points: np.ndarray, dim: int) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != dim:
        raise ValueError(f"points must have shape (n, {dim}), got {np.shape(points)}")
    return p


def _times(t: float | np.ndarray | None, n: int) -> np.ndarray:
    tt = np.asarray(0.0 if t is None else t, dtype=float)
    if tt.ndim == 0:
        return np.full(n, float(tt))
    if tt.shape != (n,):
        raise ValueError(f"t must be a scalar or have shape ({n},), got {tt.shape}")
    return tt


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each point to each segment, shape (n, E)."""
    ab = b - a  # (E, d)
    w = p[:, None, :] - a[None, :, :]  # (n, E, d)
    len2 = np.einsum("ed,ed->e", ab, ab)
    s = np.einsum("ned,ed->ne", w, ab) / np.where(len2 > 0.0, len2, 1.0)
    s = np.clip(s, 0.0, 1.0)
    return np.linalg.norm(w - s[..., None] * ab[None, :, :], axis=2)


def _polytope_outside(ob: Polyhedron, p: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Exact distance from points ``p`` (all outside) to the polytope.

    ``s`` holds the plane distances ``n_f . p - b_f``, shape (n, F).
    """
    h = ob.hull
    v = h.vertices
    dim = p.shape[1]
    best = np.full(p.shape[0], np.inf)
    starts, ends = [], []
    for f, loop in enumerate(h.loops):
        if dim == 2:  # a face is one edge
            starts.append(v[loop[:1]])
            ends.append(v[loop[1:2]])
            continue
        a, b = v[loop], v[np.roll(loop, -1)]
        starts.append(a)
        ends.append(b)
        nrm = h.normals[f]
        proj = p - s[:, f, None] * nrm  # (n, 3), in the face plane
        rel = proj[:, None, :] - a[None, :, :]  # (n, m, 3)
        side = np.cross(b - a, rel) @ nrm  # (n, m): >= 0 on the inner side of each edge
        inside = np.all(side >= 0.0, axis=1)
        best = np.where(inside, np.minimum(best, np.abs(s[:, f])), best)
    a_all, b_all = np.concatenate(starts), np.concatenate(ends)
    chunk = max(1, _CHUNK // max(1, a_all.shape[0]))
    for lo in range(0, p.shape[0], chunk):
        seg = _segment_distance(p[lo : lo + chunk], a_all, b_all)
        best[lo : lo + chunk] = np.minimum(best[lo : lo + chunk], seg.min(axis=1))
    return best


def _static_signed_distance(ob: Obstacle, q: np.ndarray) -> np.ndarray:
    if isinstance(ob, Sphere):  # also Circle
        return np.linalg.norm(q - ob.center, axis=1) - ob.radius
    if isinstance(ob, Cylinder):
        u = np.linalg.norm(q[:, :2] - ob.center, axis=1) - ob.radius
        zc, hz = 0.5 * (ob.z[0] + ob.z[1]), 0.5 * (ob.z[1] - ob.z[0])
        w = np.abs(q[:, 2] - zc) - hz
        return np.minimum(np.maximum(u, w), 0.0) + np.hypot(np.maximum(u, 0.0), np.maximum(w, 0.0))
    if isinstance(ob, Box):  # also Rectangle
        local = (q - ob.center) @ ob.rotation  # coordinates along the box axes
        e = np.abs(local) - ob.size / 2.0
        return np.minimum(e.max(axis=1), 0.0) + np.linalg.norm(np.maximum(e, 0.0), axis=1)
    if isinstance(ob, Polyhedron):  # also Polygon
        h = ob.hull
        s = q @ h.normals.T - h.offsets  # (n, F)
        out = s.max(axis=1)
        outside = out > 0.0
        if np.any(outside):
            out = out.copy()
            out[outside] = _polytope_outside(ob, q[outside], s[outside])
        return out
    raise TypeError(f"unknown obstacle type {type(ob).__name__}")


def signed_distance(
    obstacle: Obstacle, points: np.ndarray, t: float | np.ndarray | None = 0.0
) -> np.ndarray:
    """Exact signed distance from ``points`` to one obstacle at time ``t``.

    Parameters
    ----------
    obstacle : Obstacle
        Any kind of :mod:`trajopt.world.obstacles`.
    points : array_like, shape (n, d) or (d,)
        Query points in metres; a single point is treated as ``n = 1``.
    t : float or array_like of shape (n,), optional
        Query time(s) in seconds (``None`` means 0).  A moving obstacle is
        translated by ``velocity * t``; static obstacles ignore ``t``.

    Returns
    -------
    numpy.ndarray, shape (n,)
        Signed distance in metres, negative inside (see the module docstring
        for the formula of every kind).

    Raises
    ------
    ValueError
        If ``points`` is not (n, d) with d the obstacle's dimension, or ``t``
        is neither a scalar nor of shape (n,).
    """
    q = _points(points, obstacle.dim)
    if obstacle.velocity is not None:
        q = q - _times(t, q.shape[0])[:, None] * obstacle.velocity
    else:
        _times(t, q.shape[0])  # validate the shape all the same
    return _static_signed_distance(obstacle, q)


def min_signed_distance(
    obstacles: Sequence[Obstacle], points: np.ndarray, t: float | np.ndarray | None = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance from ``points`` to the nearest of ``obstacles``.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        All of the dimension d of the points.
    points : array_like, shape (n, d) or (d,)
    t : float or array_like of shape (n,), optional
        As in :func:`signed_distance`.

    Returns
    -------
    values : numpy.ndarray, shape (n,)
        ``min_i signed_distance(obstacles[i], points, t)``; ``+inf`` where
        there are no obstacles.
    index : numpy.ndarray of int64, shape (n,)
        Index of the obstacle attaining the minimum (the lowest index on a
        tie); ``-1`` where there are no obstacles.
    """
    n = np.atleast_2d(np.asarray(points, dtype=float)).shape[0]
    values = np.full(n, np.inf)
    index = np.full(n, -1, dtype=np.int64)
    for i, ob in enumerate(obstacles):
        d = signed_distance(ob, points, t)
        better = d < values
        values = np.where(better, d, values)
        index[better] = i
    return values, index
