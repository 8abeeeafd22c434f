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
Convex polytope (polyhedron, polygon): the convex hull ``H`` of the raw ``points``
    This module does **not** read ``Polyhedron.hull`` (the merged faces the
    kernels read): it builds its own hull of the raw points (centred on their
    mean), once per obstacle (cached).  Up to :data:`ENUMERATE_MAX` points it
    enumerates the facets itself (:func:`_enumerated_hull`: every triple, in
    2D every pair, whose plane has all points on one side; the points on each
    such plane fanned over their own 2D hull), so that a start needs no scipy;
    above that, or when a triple is too ill-conditioned to classify, it runs
    ``scipy.spatial.ConvexHull`` and uses qhull's triangulated facets as they
    are.  With the facet planes
    ``a_t . y + c_t = 0`` (unit outward ``a_t``) and ``y = x - centre``:
    inside (``s = max_t (a_t . y + c_t) <= 0``): ``phi = s`` (the complement
    of an intersection of half-spaces is the union of their complements);
    outside: ``phi = max(min_t dist(y, T_t), s)`` over the hull's triangles
    ``T_t`` (2D: its edge segments), the closed-form point-triangle distance:
    the facet-plane distance (the facet's own plane) when the projection of
    ``y`` has non-negative barycentric coordinates, else the nearest of the
    three edge segments.  The nearest point of ``H`` to an outside point lies
    on its boundary, which the triangles cover, so the minimum is exact; ``s``
    (a lower bound of the distance) only guards sliver triangles.  Because the two routes share
    nothing but the input points, a preprocessing error on one side (a
    non-convex merged face, a lost vertex) shows up as a disagreement.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from itertools import combinations
from typing import NamedTuple, cast

import numpy as np

from trajopt.world.obstacles import Box, Cylinder, Obstacle, Polyhedron, Sphere

__all__ = ["min_signed_distance", "signed_distance"]

#: Point-facet pairs evaluated at once (bounds the temporary memory).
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


class _Seg(NamedTuple):
    """Segments ``a``-``a + ab`` (T, d) with ``den = |ab|^2`` (1 where 0), for :func:`_seg_dist`."""

    a: np.ndarray
    ab: np.ndarray
    den: np.ndarray


def _segs(a: np.ndarray, b: np.ndarray) -> _Seg:
    ab = b - a
    len2 = np.einsum("td,td->t", ab, ab)
    return _Seg(a, ab, np.where(len2 > 0.0, len2, 1.0))


class _TriPre(NamedTuple):
    """What :func:`_tri_dist` needs of the triangles alone, computed once per hull."""

    a: np.ndarray  # (T, 3) first corners
    ok: np.ndarray  # (T,) non-degenerate
    inv: np.ndarray  # (T,) 1 / |n|^2 (0 where degenerate), n = e0 x e1
    n_x_e0: np.ndarray  # (T, 3)
    e1_x_n: np.ndarray  # (T, 3)
    edges: tuple[_Seg, _Seg, _Seg]  # a-b, b-c, c-a


def _tri_pre(tri: np.ndarray) -> _TriPre:
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    e0, e1 = b - a, c - a
    nrm = np.cross(e0, e1)  # (T, 3)
    nn = np.einsum("td,td->t", nrm, nrm)
    ok = nn > 0.0
    inv = np.where(ok, 1.0 / np.where(ok, nn, 1.0), 0.0)
    # (e0 x w) . n = w . (n x e0);  (w x e1) . n = w . (e1 x n)
    return _TriPre(
        a, ok, inv, np.cross(nrm, e0), np.cross(e1, nrm), (_segs(a, b), _segs(b, c), _segs(c, a))
    )


class _RefHull(NamedTuple):
    """The reference's own hull of a polytope's raw points (see the module docstring)."""

    centre: np.ndarray  # (d,)
    normals: np.ndarray  # (T, d), unit outward
    offsets: np.ndarray  # (T,): a_t . y + c_t, c_t = offsets
    tri: np.ndarray  # (T, d, d): vertex rows of each facet (centred)
    pre: _TriPre | _Seg  # the triangles' (3D) or edges' (2D) own quantities


#: Reference hulls by ``id`` of the obstacle; an entry is dropped when its
#: obstacle is garbage collected (``weakref.finalize``), so ids are never reused stale.
_HULLS: dict[int, _RefHull] = {}


#: Largest point count whose hull :func:`_ref_hull` enumerates itself (``C(n, 3)``
#: triples against ``n`` points: 2.6 ms CPU at 8 points, 9.3 ms at 24); above it, qhull.
ENUMERATE_MAX = 24

#: Largest rounding bound ``delta`` of an accepted facet plane, relative to the
#: points' spread ``L`` (about 450 eps: triangles with an angle of at least ~2 deg): a
#: triple whose bound exceeds it, and that is not clearly separated from the
#: points, sends the obstacle to qhull.  The enumerated hull is within
#: ``2 _PLANE_TOL L`` of the exact hull of the points.
_PLANE_TOL = 1e-13

_EPS = float(np.finfo(float).eps)


def _fan_2d(uv: np.ndarray) -> np.ndarray:
    """Indices of the convex hull of ``uv`` (m, 2) counter-clockwise (Andrew's monotone chain)."""
    order = np.lexsort((uv[:, 1], uv[:, 0]))

    def chain(idx: np.ndarray) -> list[int]:
        out: list[int] = []
        for k in idx:
            while len(out) >= 2:
                o, a = uv[out[-2]], uv[out[-1]]
                if (a[0] - o[0]) * (uv[k, 1] - o[1]) - (a[1] - o[1]) * (uv[k, 0] - o[0]) > 0.0:
                    break
                out.pop()
            out.append(int(k))
        return out

    lower, upper = chain(order), chain(order[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=np.int64)


def _enumerated_hull(y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Facets of the hull of the centred points ``y`` (n, d) by enumeration, or ``None``.

    A facet plane of a convex hull passes through ``d`` of the points and has
    all others on one side; conversely every such plane supports the hull.
    For every ``d``-subset (3D: triples, 2D: pairs) the unit normal ``a`` and
    the values ``v_k = a . (y_k - y_i)`` are computed, with the rounding bound
    ``delta = 16 eps L (1 + |e_0| |e_1| / |n|)`` (3D; 2D: ``16 eps L``; ``n``
    the unnormalised normal ``e_0 x e_1``, ``L = 2 max_k |y_k|`` bounds every
    difference): a difference of floats is exact to ``eps`` of itself, so
    the normal's direction is exact to about ``eps / sin`` of the triangle's
    angle, and ``v_k`` to that times ``|y_k - y_i| <= L``.  A subset is *rejected*
    when points lie beyond ``delta`` on both sides, *accepted* when all
    ``v_k <= delta`` (``a`` outward; or all ``>= -delta``, flipped) and
    ``delta <= _PLANE_TOL L``.  A subset that is neither (too ill-conditioned
    to classify) must have all its points on the plane of one accepted face,
    whose polygon then covers it; otherwise, or for a flat point set, the
    function returns ``None`` and the caller uses qhull.  So every facet of the true hull is found
    (its vertex subsets are exactly supporting) and every accepted plane
    supports the hull to within ``_PLANE_TOL L``.  Each distinct on-plane set
    (``|v_k| <= delta``) becomes one face: 3D, its points projected on the
    plane, their 2D hull fanned into triangles; 2D, the segment between the
    two extreme points along the line.

    Returns
    -------
    normals : (T, d) unit outward; offsets : (T,) with ``a . y + c <= 0`` inside;
    tri : (T, d, d) vertex rows of each facet triangle (2D: segment).
    """
    n, d = y.shape
    if n < d + 1:
        return None
    L = 2.0 * float(np.abs(y).max())
    if L == 0.0:
        return None
    if d == 3:
        sub = np.array(list(combinations(range(n), 3)))
        i, j, k = sub.T
        e0, e1 = y[j] - y[i], y[k] - y[i]
        nrm = np.cross(e0, e1)
        cond = np.linalg.norm(e0, axis=1) * np.linalg.norm(e1, axis=1)
    else:
        sub = np.array(list(combinations(range(n), 2)))
        i, j = sub.T
        e = y[j] - y[i]
        nrm = np.stack([e[:, 1], -e[:, 0]], axis=1)
        cond = np.linalg.norm(nrm, axis=1)  # a perpendicular is exact: no amplification
    size = np.linalg.norm(nrm, axis=1)
    keep = size > 0.0  # an exactly degenerate subset spans no plane: every facet has another
    sub, i, nrm, size, cond = sub[keep], i[keep], nrm[keep], size[keep], cond[keep]
    a = nrm / size[:, None]
    v = (y[None, :, :] - y[i][:, None, :]) @ a[:, :, None]  # (S, n, 1): differences first
    v = v[:, :, 0]
    delta = 16.0 * _EPS * L * (1.0 + cond / size)
    vmax, vmin = v.max(axis=1), v.min(axis=1)
    rejected = (vmax > delta) & (vmin < -delta)
    outward = vmax <= delta
    inward = vmin >= -delta
    if np.any(outward & inward):
        return None  # all points on one plane: flat (the loader refuses these)
    good = delta <= _PLANE_TOL * L
    acc = np.flatnonzero(~rejected & good)
    sign = np.where(outward[acc], 1.0, -1.0)
    on = np.abs(v[acc]) <= delta[acc][:, None]
    normals_out: list[np.ndarray] = []
    offsets_out: list[float] = []
    tris: list[np.ndarray] = []
    seen: dict[bytes, int] = {}
    for r in np.argsort(delta[acc], kind="stable"):  # best-conditioned plane of each face first
        key = on[r].tobytes()
        if key in seen:
            continue
        seen[key] = int(r)
        s = acc[r]
        an = sign[r] * a[s]
        c = -float(an @ y[i[s]])
        idx = np.flatnonzero(on[r])
        if d == 2:
            t = y[idx] @ np.array([an[1], -an[0]])
            faces = [np.stack([y[idx[np.argmin(t)]], y[idx[np.argmax(t)]]])]
        else:
            rel = y[idx] - y[idx[0]]
            rel_in = rel - np.outer(rel @ an, an)  # in the plane
            far = np.linalg.norm(rel_in, axis=1)
            u = rel_in[int(np.argmax(far))] / far.max()  # far.max() > 0: the subset spans it
            w = np.cross(an, u)
            ring = idx[_fan_2d(np.stack([rel @ u, rel @ w], axis=1))]
            if ring.size < 3:
                return None
            faces = [
                np.stack([y[ring[0]], y[ring[q]], y[ring[q + 1]]]) for q in range(1, ring.size - 1)
            ]
        for f in faces:
            normals_out.append(an)
            offsets_out.append(c)
            tris.append(f)
    # An ill-conditioned subset that is not clearly rejected may be a facet the
    # accepted planes miss (a sliver face); it is harmless only when its points
    # all lie on one accepted face (then that face's polygon covers it).
    amb = np.flatnonzero(~rejected & ~good)
    if amb.size:
        if not seen:
            return None
        masks = on[np.fromiter(seen.values(), dtype=np.int64)]  # (F, n)
        covered = masks[:, sub[amb]].all(axis=2).any(axis=0)
        if not covered.all():
            return None  # qhull decides
    return np.array(normals_out), np.array(offsets_out), np.array(tris)


def _ref_hull(ob: Polyhedron) -> _RefHull:
    """The reference's own hull of ``ob.points``, computed once per obstacle object."""
    key = id(ob)
    h = _HULLS.get(key)
    if h is not None:
        return h
    pts = np.asarray(ob.points, dtype=float)
    centre = pts.mean(axis=0)
    y = pts - centre
    found = _enumerated_hull(y) if pts.shape[0] <= ENUMERATE_MAX else None
    if found is not None:
        normals, offsets, tri = found
    else:
        normals, offsets, tri = _qhull_facets(y)
    pre = _segs(tri[:, 0], tri[:, 1]) if pts.shape[1] == 2 else _tri_pre(tri)
    h = _RefHull(centre=centre, normals=normals, offsets=offsets, tri=tri, pre=pre)
    try:
        weakref.finalize(ob, _HULLS.pop, key, None)
    except TypeError:  # not weakly referenceable (a subclass with __slots__): no cache
        return h
    _HULLS[key] = h
    return h


def _qhull_facets(y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit outward normals, offsets and simplices of qhull's hull of ``y`` (n, d)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(y)
    eq = hull.equations
    d = y.shape[1]
    scale = np.linalg.norm(eq[:, :d], axis=1)
    return eq[:, :d] / scale[:, None], eq[:, d] / scale, hull.points[hull.simplices]


def _seg_dist(y: np.ndarray, seg: _Seg, w: np.ndarray | None = None) -> np.ndarray:
    """Distance from each point ``y`` (n, d) to each segment of ``seg`` (T), shape (n, T).

    ``w`` is ``y - seg.a`` (n, T, d) when the caller has it.
    """
    if w is None:
        w = y[:, None, :] - seg.a[None, :, :]
    s = np.einsum("ntd,td->nt", w, seg.ab) / seg.den
    s = np.clip(s, 0.0, 1.0)
    return np.linalg.norm(w - s[..., None] * seg.ab[None, :, :], axis=2)


def _tri_dist(y: np.ndarray, pre: _TriPre, plane: np.ndarray) -> np.ndarray:
    """Closed-form distance from each point ``y`` (n, 3) to each triangle (T), shape (n, T).

    ``pre`` holds the triangles' own quantities (:func:`_tri_pre`), ``plane``
    (n, T) the signed distances of the points to the facet planes (the hull's
    facet planes, accurate even for sliver triangles, whose own cross product
    is not).  The projection of ``y`` is inside the triangle when its
    barycentric coordinates, from the sub-areas ``(e0 x w) . n / |n|^2`` and
    ``(w x e1) . n / |n|^2`` with ``n = e0 x e1``, are non-negative; then the
    distance is ``|plane|``, else the nearest of the three edges.  A
    misclassified projection (a sliver of width ``h``) costs at most ``h``.
    """
    w = y[:, None, :] - pre.a[None, :, :]  # (n, T, 3)
    wc = np.einsum("ntd,td->nt", w, pre.n_x_e0) * pre.inv  # weight of c
    wb = np.einsum("ntd,td->nt", w, pre.e1_x_n) * pre.inv  # weight of b
    inside = pre.ok & (wb >= 0.0) & (wc >= 0.0) & (wb + wc <= 1.0)
    ab, bc, ca = pre.edges
    edge = np.minimum(np.minimum(_seg_dist(y, ab, w), _seg_dist(y, bc)), _seg_dist(y, ca))
    return np.where(inside, np.minimum(np.abs(plane), edge), edge)


def _polytope_signed(ob: Polyhedron, q: np.ndarray) -> np.ndarray:
    """Signed distance from points ``q`` to the hull of ``ob.points`` by the reference's own hull."""
    h = _ref_hull(ob)
    y = q - h.centre
    out = (y @ h.normals.T + h.offsets).max(axis=1)
    outside = np.flatnonzero(out > 0.0)
    if outside.size:
        yo = y[outside]
        lower = out[outside]  # every positive plane distance is a lower bound
        t = h.tri.shape[0]
        chunk = max(1, _CHUNK // max(1, 3 * t))
        best = np.empty(outside.size)
        for lo in range(0, outside.size, chunk):
            blk = yo[lo : lo + chunk]
            if y.shape[1] == 2:
                dist = _seg_dist(blk, cast(_Seg, h.pre))
            else:
                dist = _tri_dist(blk, cast(_TriPre, h.pre), blk @ h.normals.T + h.offsets)
            best[lo : lo + chunk] = dist.min(axis=1)
        out = out.copy()
        out[outside] = np.maximum(best, lower)
    return out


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
        return _polytope_signed(ob, q)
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
