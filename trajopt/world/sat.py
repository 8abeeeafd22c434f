"""Separating-Axis test of a sphere against a convex polytope (paper 001, Sec. 2.2).

Paper 001 (SAT-RRT) models the vehicle as a sphere of centre ``c`` and radius
``R`` and each obstacle as a convex polyhedron, and states:

    "two convex shapes are disjoint if and only if there exists an axis onto
    which their projections are separated.  For a sphere and a convex
    polyhedron, the set of potential separating axes includes: the face
    normals of the polyhedron; the axis from the sphere center c_uav to the
    polyhedron center c_obs; the axes resulting from the cross product of
    each polyhedron edge vector with [that] axis.  [...] I_uav = [c . a - R,
    c . a + R], I_obs = [min v_i . a, max v_i . a] [...] early exit upon
    finding a single separating axis."

**That axis set is incomplete.**  The theorem guarantees *some* separating
axis, not one from this list.  When the sphere is nearest to an edge or a
vertex of the polytope, the only separating directions are close to ``c - x*``
(``x*`` the nearest point of the polytope), which in general is neither a face
normal, nor the centre-to-centre axis, nor perpendicular to an edge and to
that axis.  The paper's test then finds no separating axis and reports a
collision where the distance is larger than ``R`` (a false positive: it is
still *sound* -- an axis it finds does separate -- but it rejects free space;
see ``tests/test_sat.py`` for an explicit example next to an edge of a flat
box).

**What we do.**  The complete axis set is: the face normals plus the single
axis ``c - x_e`` from the nearest point ``x_e`` of the nearest *edge or
vertex* to the centre.  It is complete because the nearest point ``x*`` of a
convex polytope lies in the relative interior of a face (then that face's
normal separates whenever ``|c - x*| >= R``), or on an edge or a vertex (then
``x_e = x*`` and ``c - x*`` separates: the polytope's projection onto it ends
at ``x* . a``).  So the test reports a collision iff the exact distance from
``c`` to the polytope is ``< R`` -- identical to the exact checker.  Touching
(gap exactly 0) counts as separated, matching ``is_free`` (free iff
``distance >= R``).  The paper's set is kept as ``paper_axes=True`` for
comparison.

Kernels are numba-compiled (``nopython``, ``cache=True``); the Python
wrappers import numba on first use through this module.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from trajopt.world import kernels as K
from trajopt.world import numba_boot
from trajopt.world.obstacles import (
    BALL,
    BOX,
    CYLINDER,
    Box,
    Obstacle,
    Polyhedron,
    Sphere,
    convex_hull_faces,
)

numba_boot.ensure()  # before any of this module's functions can compile

__all__ = [
    "sat_is_free",
    "sat_obstacle_overlap_nb",
    "sat_point_free_nb",
    "sphere_convex_overlap_nb",
    "sphere_obstacle_overlap",
    "sphere_polytope_overlap",
]


@njit(cache=True, _nrt=False)
def _separates(c, R, verts, x, y, z):
    """Does the unit axis ``(x, y[, z])`` separate the sphere from ``conv(verts)``?

    Separated means the gap between ``[c . a - R, c . a + R]`` and
    ``[min v . a, max v . a]`` is ``>= 0`` (touching is not a collision).
    """
    d = c.shape[0]
    cd = c[0] * x + c[1] * y
    if d == 3:
        cd += c[2] * z
    pmin = np.inf
    pmax = -np.inf
    for v in range(verts.shape[0]):
        pv = verts[v, 0] * x + verts[v, 1] * y
        if d == 3:
            pv += verts[v, 2] * z
        if pv < pmin:
            pmin = pv
        if pv > pmax:
            pmax = pv
    return cd - R >= pmax or cd + R <= pmin


@njit(cache=True, _nrt=False)
def _cross_axis_separates(c, R, verts, wx, wy, wz, ux, uy, uz):
    """Paper axis ``w x u`` (edge direction times centre axis), skipped when degenerate."""
    ax = wy * uz - wz * uy
    ay = wz * ux - wx * uz
    az = wx * uy - wy * ux
    na = math.sqrt(ax * ax + ay * ay + az * az)
    if na <= 1e-12 * math.sqrt(wx * wx + wy * wy + wz * wz):
        return False  # edge parallel to the centre axis
    return _separates(c, R, verts, ax / na, ay / na, az / na)


@njit(cache=True, _nrt=False)
def _closest_axis_separates(c, R, verts, x, y, z, dist):
    """The complete set's last axis ``c - x_e`` (``x_e`` nearest edge/vertex point)."""
    if not (dist > 0.0):
        return False  # centre on the boundary: no separating axis
    d = c.shape[0]
    ax = (c[0] - x) / dist
    ay = (c[1] - y) / dist
    az = (c[2] - z) / dist if d == 3 else 0.0
    return _separates(c, R, verts, ax, ay, az)


@njit(cache=True, _nrt=False)
def _edge_point(c, ax, ay, az, bx, by, bz):
    """Nearest point of segment ``a b`` to ``c`` and the squared distance."""
    d = c.shape[0]
    wx = bx - ax
    wy = by - ay
    wz = bz - az
    rx = c[0] - ax
    ry = c[1] - ay
    rz = c[2] - az if d == 3 else 0.0
    den = wx * wx + wy * wy + wz * wz
    s = 0.0
    if den > 0.0:
        s = min(max((rx * wx + ry * wy + rz * wz) / den, 0.0), 1.0)
    x = ax + s * wx
    y = ay + s * wy
    z = az + s * wz
    ex = rx - s * wx
    ey = ry - s * wy
    ez = rz - s * wz
    return x, y, z, ex * ex + ey * ey + ez * ez


@njit(cache=True, _nrt=False)
def sphere_convex_overlap_nb(c, R, verts, normals, edge_a, edge_b, obs_center, paper_axes):
    """SAT overlap test of the sphere ``(c, R)`` and the convex polytope ``conv(verts)``.

    Parameters
    ----------
    c : float64 (d,)
        Sphere centre, m.
    R : float
        Sphere radius, m.
    verts : float64 (V, d)
        Polytope vertices (projection interval ``[min v . a, max v . a]``).
    normals : float64 (F, d)
        Unit outward face normals.
    edge_a, edge_b : float64 (E, d)
        Edge endpoints (duplicates allowed); in 2D the edges are the faces.
    obs_center : float64 (d,)
        Polytope centre (only for ``paper_axes``).
    paper_axes : bool
        False: the complete axis set (face normals + nearest edge/vertex
        axis), exact.  True: the paper's incomplete set (face normals,
        centre-to-centre axis, edge x that axis in 3D).

    Returns
    -------
    bool
        True when no tested axis separates (a collision); False as soon as
        one does (early exit).
    """
    d = c.shape[0]
    for f in range(normals.shape[0]):
        z = normals[f, 2] if d == 3 else 0.0
        if _separates(c, R, verts, normals[f, 0], normals[f, 1], z):
            return False
    if paper_axes:
        ux = obs_center[0] - c[0]
        uy = obs_center[1] - c[1]
        uz = obs_center[2] - c[2] if d == 3 else 0.0
        nu = math.sqrt(ux * ux + uy * uy + uz * uz)
        if nu == 0.0:
            return True
        ux /= nu
        uy /= nu
        uz /= nu
        if _separates(c, R, verts, ux, uy, uz):
            return False
        if d == 3:
            for e in range(edge_a.shape[0]):
                if _cross_axis_separates(
                    c,
                    R,
                    verts,
                    edge_b[e, 0] - edge_a[e, 0],
                    edge_b[e, 1] - edge_a[e, 1],
                    edge_b[e, 2] - edge_a[e, 2],
                    ux,
                    uy,
                    uz,
                ):
                    return False
        return True
    best = np.inf
    bx = by = bz = 0.0
    for e in range(edge_a.shape[0]):
        az = edge_a[e, 2] if d == 3 else 0.0
        ez = edge_b[e, 2] if d == 3 else 0.0
        x, y, z, dd = _edge_point(c, edge_a[e, 0], edge_a[e, 1], az, edge_b[e, 0], edge_b[e, 1], ez)
        if dd < best:
            best = dd
            bx, by, bz = x, y, z
    return not _closest_axis_separates(c, R, verts, bx, by, bz, math.sqrt(best))


@njit(cache=True, _nrt=False)
def _sat_box(data, i, c, R, paper_axes):
    """SAT of the sphere against packed box ``i`` (faces: its axes; edges: vertex pairs)."""
    d = c.shape[0]
    rot = data[K.D_ROT]
    v0 = data[K.D_VERT_PTR][i]
    v1 = data[K.D_VERT_PTR][i + 1]
    verts = data[K.D_VERTS][v0:v1]
    nv = v1 - v0
    for k in range(d):  # the axis n and -n give the same test
        z = rot[i, 2, k] if d == 3 else 0.0
        if _separates(c, R, verts, rot[i, 0, k], rot[i, 1, k], z):
            return False
    if paper_axes:
        ctr = data[K.D_CENTER]
        ux = ctr[i, 0] - c[0]
        uy = ctr[i, 1] - c[1]
        uz = ctr[i, 2] - c[2] if d == 3 else 0.0
        nu = math.sqrt(ux * ux + uy * uy + uz * uz)
        if nu == 0.0:
            return True
        ux /= nu
        uy /= nu
        uz /= nu
        if _separates(c, R, verts, ux, uy, uz):
            return False
        if d == 3:
            for k in range(3):  # the box's edges have three directions
                if _cross_axis_separates(
                    c, R, verts, rot[i, 0, k], rot[i, 1, k], rot[i, 2, k], ux, uy, uz
                ):
                    return False
        return True
    best = np.inf
    bx = by = bz = 0.0
    for a in range(nv):
        for k in range(d):
            bit = 1 << k
            if a & bit:
                continue
            b = a | bit  # vertices differing in one sign: an edge
            az = verts[a, 2] if d == 3 else 0.0
            ez = verts[b, 2] if d == 3 else 0.0
            x, y, z, dd = _edge_point(c, verts[a, 0], verts[a, 1], az, verts[b, 0], verts[b, 1], ez)
            if dd < best:
                best = dd
                bx, by, bz = x, y, z
    return not _closest_axis_separates(c, R, verts, bx, by, bz, math.sqrt(best))


@njit(cache=True, _nrt=False)
def sat_obstacle_overlap_nb(data, i, c, R, paper_axes):
    """Overlap of the sphere ``(c, R)`` with packed obstacle ``i`` at t = 0.

    Boxes and polytopes use the SAT; balls and cylinders (curved, no finite
    axis set) use the exact distance.  ``c`` is in the obstacle's frame at
    t = 0 (shift a moving obstacle's query by ``-velocity * t`` first).
    """
    kind = data[K.D_KIND][i]
    if kind == BALL or kind == CYLINDER:
        return K._sdf_val(data, i, c, 0.0) < R
    if kind == BOX:
        return _sat_box(data, i, c, R, paper_axes)
    f0 = data[K.D_FACE_PTR][i]
    f1 = data[K.D_FACE_PTR][i + 1]
    e0 = data[K.D_EDGE_PTR][f0]
    e1 = data[K.D_EDGE_PTR][f1]
    v0 = data[K.D_VERT_PTR][i]
    v1 = data[K.D_VERT_PTR][i + 1]
    return sphere_convex_overlap_nb(
        c,
        R,
        data[K.D_VERTS][v0:v1],
        data[K.D_FACE_N][f0:f1],
        data[K.D_EDGE_A][e0:e1],
        data[K.D_EDGE_B][e0:e1],
        data[K.D_CENTER][i],
        paper_axes,
    )


@njit(cache=True, _nrt=False)
def _sat_point_free(data, p, t, paper_axes, q):
    if not K._inside_bounds(data, p):
        return False
    R = data[K.D_SCAL][0]
    d = p.shape[0]
    vel = data[K.D_VEL]
    mov = data[K.D_MOVING]
    for jj in range(mov.shape[0]):
        j = mov[jj]
        if K._in_ibox(data, j, p, t):
            for k in range(d):
                q[k] = p[k] - vel[j, k] * t
            if sat_obstacle_overlap_nb(data, j, q, R, paper_axes):
                return False
    st = data[K.D_STATIC]
    if st.shape[0] == 0:
        return True
    glo = data[K.D_GLO]
    ghi = data[K.D_GHI]
    gs = data[K.D_GSHAPE]
    inv = data[K.D_SCAL][2]
    lin = 0
    for k in range(3):
        ck = 0
        if k < d:
            if p[k] < glo[k] or p[k] > ghi[k]:
                return True
            ck = K._cidx(p[k], glo[k], inv, gs[k])
        lin = lin * gs[k] + ck
    ptr = data[K.D_CELL_PTR]
    items = data[K.D_CELL_ITEMS]
    for it in range(ptr[lin], ptr[lin + 1]):
        j = items[it]
        if K._in_ibox(data, j, p, 0.0) and sat_obstacle_overlap_nb(data, j, p, R, paper_axes):
            return False
    return True


@njit(cache=True, _nrt=False)
def sat_point_free_nb(data, p, t, paper_axes):
    """Like :func:`trajopt.world.kernels.point_free_nb`, narrow phase by SAT.

    With ``paper_axes=False`` the result equals ``point_free_nb`` (up to
    rounding at exact tangency); with ``paper_axes=True`` it may report
    collisions near edges and vertices that are not there.
    """
    return _sat_point_free(data, p, t, paper_axes, K._scratch(p.shape[0]))


@njit(cache=True)
def _sat_batch(data, P, T, paper_axes):
    n = P.shape[0]
    out = np.empty(n, np.bool_)
    q = np.empty(P.shape[1])
    for r in range(n):
        out[r] = _sat_point_free(data, P[r], T[r], paper_axes, q)
    return out


def _faces_arrays(vertices: np.ndarray) -> tuple[np.ndarray, ...]:
    h = convex_hull_faces(np.asarray(vertices, dtype=float))
    d = h.vertices.shape[1]
    ea, eb = [], []
    for loop in h.loops:
        m = len(loop)
        if d == 2:
            ea.append(h.vertices[loop[0]])
            eb.append(h.vertices[loop[1]])
        else:
            for j in range(m):
                ea.append(h.vertices[loop[j]])
                eb.append(h.vertices[loop[(j + 1) % m]])
    return (
        np.ascontiguousarray(h.vertices),
        np.ascontiguousarray(h.normals, dtype=float),
        np.array(ea, dtype=float),
        np.array(eb, dtype=float),
        h.vertices.mean(axis=0),
    )


def sphere_polytope_overlap(
    center: Any, radius: float, vertices: Any, *, paper_axes: bool = False
) -> bool:
    """Does the sphere ``(center, radius)`` overlap the convex hull of ``vertices``?

    Parameters
    ----------
    center : array_like, shape (d,)
        Sphere centre, m (d = 2 or 3).
    radius : float
        Sphere radius ``R`` >= 0, m.
    vertices : array_like, shape (k, d)
        Points whose convex hull is the polytope (full-dimensional).
    paper_axes : bool, default False
        Use paper 001's (incomplete) axis set instead of the complete one.

    Returns
    -------
    bool
        With the complete set: True iff the distance from ``center`` to the
        polytope is ``< radius``.  With ``paper_axes``: True whenever that
        holds, and also in some free configurations near edges/vertices.

    Raises
    ------
    ValueError
        Wrong shapes or a degenerate hull.
    """
    c = np.asarray(center, dtype=float)
    v = np.asarray(vertices, dtype=float)
    if c.ndim != 1 or c.shape[0] not in (2, 3):
        raise ValueError(f"center: expected shape (2,) or (3,), got {c.shape}")
    if v.ndim != 2 or v.shape[1] != c.shape[0]:
        raise ValueError(f"vertices: expected shape (k, {c.shape[0]}), got {v.shape}")
    r = float(radius)
    if not (np.isfinite(r) and r >= 0):
        raise ValueError(f"radius: must be finite and >= 0, got {radius!r}")
    verts, normals, ea, eb, oc = _faces_arrays(v)
    return bool(sphere_convex_overlap_nb(c, r, verts, normals, ea, eb, oc, bool(paper_axes)))


def sphere_obstacle_overlap(
    center: Any, radius: float, obstacle: Obstacle, t: float = 0.0, *, paper_axes: bool = False
) -> bool:
    """SAT overlap test of a sphere with one :class:`~trajopt.world.obstacles.Obstacle` at time ``t``.

    Boxes, rectangles, polyhedra and polygons use the SAT; spheres, circles
    and cylinders (curved) the exact distance.
    """
    c = np.asarray(center, dtype=float) - obstacle.offset(t)
    if isinstance(obstacle, (Box, Polyhedron)):
        return sphere_polytope_overlap(c, radius, obstacle.vertices(), paper_axes=paper_axes)
    if isinstance(obstacle, Sphere):
        return bool(np.linalg.norm(c - obstacle.center) < obstacle.radius + float(radius))
    from trajopt.world.collision import CollisionChecker
    from trajopt.world.obstacles import pack_obstacles

    cc = CollisionChecker(pack_obstacles([obstacle], obstacle.dim), radius=float(radius))
    return not bool(cc.is_free(c))


def sat_is_free(checker: Any, points: Any, t: Any = None, *, paper_axes: bool = False) -> Any:
    """``checker.is_free`` with the SAT as the narrow phase for boxes and polytopes.

    Parameters
    ----------
    checker : CollisionChecker
    points : array_like, shape (d,) or (n, d)
    t : None, float or array_like (n,)
    paper_axes : bool
        Use paper 001's incomplete axis set (more rejections near edges).

    Returns
    -------
    bool or numpy.ndarray of bool, shape (n,)
    """
    P, single = checker._points(points, "points")
    T = checker._times(t, P.shape[0], "t")
    out = _sat_batch(checker.data, P, T, bool(paper_axes))
    return bool(out[0]) if single else out
