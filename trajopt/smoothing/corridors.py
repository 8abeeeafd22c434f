"""Safe corridors: convex polytopes around the segments of a polyline, free of every inflated obstacle.

A corridor of the segment ``[a, b]`` is

.. math:: C = \\{x : A x \\le c\\} = B_{loc} \\cap W \\cap Z \\cap
          \\bigcap_{O \\text{ near}} \\{x : n_O \\cdot x \\ge h_{\\hat O}(n_O) + r\\}

with ``B_loc`` the segment's bounding box padded by ``pad``, ``W`` the
workspace box, ``Z`` the altitude band (closed and shrunk by a relative
``1e-9``: the band is open), ``r`` the clearance (vehicle radius + margin) and
``h_K(n) = max_{y in K} n . y`` the exact support function of the obstacle
``K`` (:func:`support`).

Soundness (why a point of ``C`` keeps clearance ``r`` from every obstacle)
    For any unit ``n`` and any ``x`` with ``n . x >= h_K(n) + r``:
    ``dist(x, K) >= min_{y in K} n . (x - y) = n . x - h_K(n) >= r`` -- the
    half-space misses ``K`` inflated by ``r``, whatever ``n`` is.  Obstacles
    whose inflated bounding box misses ``B_loc`` are disjoint from ``C`` because
    ``C`` lies in ``B_loc``.  Every obstacle is therefore excluded, and as ``C``
    is convex, a curve piece whose control points lie in ``C`` lies in ``C``
    (convex-hull property) for every s.  Nothing here is sampled: only the
    support function must be exact, and it is a closed form for every kind
    (ball, capped vertical cylinder, oriented box, hull of points).

Moving obstacles
    A mover seen over the time window ``[t0, t1]`` sweeps
    ``K + {v t : t in [t0, t1]}``, convex, with support
    ``h_K(n) + max(n . v t0, n . v t1)``: its half-space is built from that
    swept set.  A curve piece in the corridor, flown (at cruise speed) while
    the clock is inside the window, keeps clearance from the mover;
    :mod:`trajopt.smoothing.osqp_sqp` checks the curve's own times against the
    windows and rebuilds the corridors when they leave them.

Choice of the normals (a heuristic: soundness does not depend on it)
    ``n_O`` maximises ``g(n) = min(n . a, n . b) - h_K(n)`` over a set of
    candidate directions that contains the optimal separating direction of a
    polytope and a segment -- face normals, edge x segment cross products (3D)
    or the segment normal (2D), vertex-endpoint differences, vertex-to-segment
    and endpoint-to-edge perpendiculars -- so that for balls, boxes and
    polytopes ``max g`` is the exact segment-obstacle distance and a segment
    with clearance ``r`` stays in its corridor; cylinders use a 16-gon prism as
    the candidate proxy (their support stays exact).  ``g(n) - r`` is the
    corridor's *room* at that obstacle (negative: the segment pokes out).
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.world.obstacles import Box, Cylinder, Obstacle, Polyhedron, Sphere

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.world.scene import Scene

__all__ = [
    "Corridor",
    "ObstacleShape",
    "build_corridor",
    "build_corridors",
    "chebyshev_center",
    "irredundant",
    "irredundant_many",
    "shapes_of",
    "support",
]

#: Rows of a corridor that are not obstacles.
ROW_LOCAL, ROW_BOUNDS, ROW_ALTITUDE = -1, -2, -3


@dataclass(frozen=True)
class ObstacleShape:
    """An obstacle's exact support data and its candidate-direction proxy (at t = 0).

    Attributes
    ----------
    kind : str
        ``"ball"``, ``"cylinder"``, ``"box"`` or ``"poly"``.
    center : numpy.ndarray (d,)
    radius : float
        Ball or cylinder radius (m); 0 otherwise.
    rot, half : numpy.ndarray
        Box axes (columns) and half extents; cylinder ``half = (r, r, hz)``.
    points : numpy.ndarray (k, d)
        Support points of a polytope (all its given points).
    verts, edges, normals : numpy.ndarray
        Candidate proxy: vertices (V, d), edges (E, 2, d), unit outward face normals (F, d).
    velocity : numpy.ndarray (d,) or None
    lo, hi : numpy.ndarray (d,)
        Bounding box at t = 0.
    """

    kind: str
    center: np.ndarray
    radius: float
    rot: np.ndarray
    half: np.ndarray
    points: np.ndarray
    verts: np.ndarray
    edges: np.ndarray
    normals: np.ndarray
    velocity: np.ndarray | None
    lo: np.ndarray
    hi: np.ndarray


def _box_features(center: np.ndarray, rot: np.ndarray, half: np.ndarray) -> tuple[Any, Any, Any]:
    d = center.shape[0]
    signs = np.array(np.meshgrid(*([[-1.0, 1.0]] * d), indexing="ij")).reshape(d, -1).T
    verts = center + (signs * half) @ rot.T
    edges = []
    for i in range(len(signs)):
        for j in range(i + 1, len(signs)):
            if np.sum(signs[i] != signs[j]) == 1:
                edges.append((verts[i], verts[j]))
    normals = np.concatenate([rot.T, -rot.T])
    return verts, np.array(edges), normals


def _shape(ob: Obstacle) -> ObstacleShape:
    d = ob.dim
    vel = ob.velocity if ob.moving else None
    lo, hi = ob.aabb(0.0)
    eye = np.eye(d)
    none = np.zeros((0, d))
    if isinstance(ob, Sphere):
        c = np.asarray(ob.center, float)
        return ObstacleShape(
            "ball", c, float(ob.radius), eye, np.zeros(d), c[None], c[None],
            np.zeros((0, 2, d)), none, vel, lo, hi,
        )  # fmt: skip
    if isinstance(ob, Cylinder):
        zc, hz = 0.5 * (ob.z[0] + ob.z[1]), 0.5 * (ob.z[1] - ob.z[0])
        c = np.array([ob.center[0], ob.center[1], zc])
        ang = np.linspace(0.0, 2.0 * math.pi, 16, endpoint=False)
        ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        rim = c[:2] + ob.radius * ring
        bottom = np.column_stack([rim, np.full(16, ob.z[0])])
        top = np.column_stack([rim, np.full(16, ob.z[1])])
        verts = np.concatenate([bottom, top])
        nxt = np.roll(np.arange(16), -1)
        edges = np.concatenate(
            [
                np.stack([bottom, bottom[nxt]], axis=1),
                np.stack([top, top[nxt]], axis=1),
                np.stack([bottom, top], axis=1),
            ]
        )
        mid = 0.5 * (ring + ring[nxt])
        mid /= np.linalg.norm(mid, axis=1)[:, None]
        normals = np.concatenate(
            [np.column_stack([mid, np.zeros(16)]), [[0, 0, 1.0], [0, 0, -1.0]]]
        )
        half = np.array([ob.radius, ob.radius, hz])
        return ObstacleShape(
            "cylinder",
            c,
            float(ob.radius),
            np.eye(3),
            half,
            none,
            verts,
            edges,
            normals,
            vel,
            lo,
            hi,
        )
    if isinstance(ob, Box):
        c = np.asarray(ob.center, float)
        rot = np.asarray(ob.rotation, float)
        half = np.asarray(ob.size, float) / 2.0
        verts, edges, normals = _box_features(c, rot, half)
        return ObstacleShape("box", c, 0.0, rot, half, verts, verts, edges, normals, vel, lo, hi)
    if isinstance(ob, Polyhedron):
        h = ob.hull
        verts = np.asarray(h.vertices, float)
        edges = []
        for loop in h.loops:
            loop = np.asarray(loop)
            if d == 2:
                edges.append((verts[loop[0]], verts[loop[1]]))
            else:
                for i in range(len(loop)):
                    edges.append((verts[loop[i]], verts[loop[(i + 1) % len(loop)]]))
        pts = np.asarray(ob.points, float)
        return ObstacleShape(
            "poly", pts.mean(axis=0), 0.0, eye, np.zeros(d), pts, verts,
            np.array(edges).reshape(-1, 2, d), np.asarray(h.normals, float), vel, lo, hi,
        )  # fmt: skip
    raise TypeError(f"unknown obstacle type {type(ob).__name__}")


@dataclass(frozen=True)
class _Boxes:
    """Bounding boxes of all obstacles at t = 0 and their velocities, stacked (n, d)."""

    lo: np.ndarray
    hi: np.ndarray
    vel: np.ndarray


@dataclass(frozen=True)
class _Group:
    """The static obstacles of one kind, their candidate proxies stacked and padded.

    Padding repeats a vertex, an edge or a support point already there (its candidates
    are duplicates, which never change the arg max: the first maximum is kept) or adds
    zero normals (dropped like any zero-length candidate), so the batched
    :func:`_planes_static` picks exactly the normal :func:`separating_plane` picks.
    """

    kind: str
    ids: np.ndarray  # obstacle indices (K,)
    center: np.ndarray  # (K, d)
    radius: np.ndarray  # (K,)
    rot: np.ndarray  # (K, d, d)
    half: np.ndarray  # (K, d)
    points: np.ndarray  # (K, P, d)
    verts: np.ndarray  # (K, V, d)
    edges: np.ndarray  # (K, E, 2, d)
    normals: np.ndarray  # (K, F, d)


def _pad_rows(arrs: list[np.ndarray], zero: bool = False) -> np.ndarray:
    """Stack (k_i, ...) arrays to (K, max k_i, ...), padding by the first row (or zeros)."""
    m = max(len(a) for a in arrs)
    out = []
    for a in arrs:
        if len(a) < m:
            fill = np.zeros_like(a[:1]) if zero else a[:1]
            a = np.concatenate([a, np.repeat(fill, m - len(a), axis=0)])
        out.append(a)
    return np.stack(out)


def _groups(shapes: list[ObstacleShape]) -> tuple[list[_Group], np.ndarray]:
    """Groups of the static obstacles by kind (polytopes also by size), and each obstacle's
    group (-1: moving or without edges, left to the per-obstacle path)."""
    of = np.full(len(shapes), -1, dtype=np.int64)
    groups: list[_Group] = []
    buckets: dict[tuple[str, int], list[int]] = {}
    for i, sh in enumerate(shapes):
        if sh.velocity is None and (sh.kind == "ball" or len(sh.edges)):
            # polytopes by size (powers of two), so that padding at most doubles the work
            size = max(len(sh.points), len(sh.edges), len(sh.normals), 1)
            key = (sh.kind, math.ceil(math.log2(size)) if sh.kind == "poly" else 0)
            buckets.setdefault(key, []).append(i)
    order = {"ball": 0, "box": 1, "poly": 2, "cylinder": 3}
    for (kind, _), ids in sorted(buckets.items(), key=lambda kv: (order[kv[0][0]], kv[0][1])):
        sel = [shapes[i] for i in ids]
        g = _Group(
            kind,
            np.array(ids, dtype=np.int64),
            np.stack([sh.center for sh in sel]),
            np.array([sh.radius for sh in sel]),
            np.stack([sh.rot for sh in sel]),
            np.stack([sh.half for sh in sel]),
            _pad_rows([sh.points for sh in sel]),
            _pad_rows([sh.verts for sh in sel]),
            _pad_rows([sh.edges for sh in sel]),
            _pad_rows([sh.normals for sh in sel], zero=True),
        )
        of[g.ids] = len(groups)
        groups.append(g)
    return groups, of


_SHAPE_CACHE: dict[int, tuple[Any, list[ObstacleShape], _Boxes, Any]] = {}


def _cached(scene: Scene) -> tuple[list[ObstacleShape], _Boxes]:
    hit = _cached_all(scene)
    return hit[0], hit[1]


def _cached_all(scene: Scene) -> tuple[list[ObstacleShape], _Boxes, tuple[list[_Group], Any]]:
    key = id(scene)
    hit = _SHAPE_CACHE.get(key)
    if hit is not None and hit[0] is scene:
        return hit[1], hit[2], hit[3]
    shapes = [_shape(ob) for ob in scene.obstacles]
    d = scene.dim
    boxes = _Boxes(
        np.array([sh.lo for sh in shapes]).reshape(-1, d),
        np.array([sh.hi for sh in shapes]).reshape(-1, d),
        np.array([np.zeros(d) if sh.velocity is None else sh.velocity for sh in shapes]).reshape(
            -1, d
        ),
    )
    groups = _groups(shapes)
    if len(_SHAPE_CACHE) > 16:
        _SHAPE_CACHE.clear()
    _SHAPE_CACHE[key] = (scene, shapes, boxes, groups)
    return shapes, boxes, groups


def shapes_of(scene: Scene) -> list[ObstacleShape]:
    """The :class:`ObstacleShape` of every obstacle of ``scene`` (cached per scene object)."""
    return _cached(scene)[0]


def support(
    shape: ObstacleShape, normals: np.ndarray, window: tuple[float, float] | None = None
) -> np.ndarray:
    """Exact support function ``h(n) = max_{y in K} n . y`` of an obstacle, swept over a window.

    Parameters
    ----------
    shape : ObstacleShape
    normals : numpy.ndarray, shape (m, d)
        Unit directions.
    window : (t0, t1) or None
        Time window (s) of a moving obstacle: the support of the swept set
        ``K + {v t : t0 <= t <= t1}`` is ``h_K(n) + max(n . v t0, n . v t1)``.
        Ignored for static obstacles.

    Returns
    -------
    numpy.ndarray, shape (m,)
        Closed forms: ball ``n . c + rho``; box ``n . c + sum_j |n . R_j| h_j``;
        vertical cylinder ``n_xy . c_xy + rho |n_xy| + n_z z_c + |n_z| h_z``;
        polytope ``max_i n . p_i`` over all its given points.
    """
    n = np.atleast_2d(normals)
    k = shape.kind
    if k == "ball":
        h = n @ shape.center + shape.radius * np.linalg.norm(n, axis=1)
    elif k == "box":
        h = n @ shape.center + np.abs(n @ shape.rot) @ shape.half
    elif k == "cylinder":
        c = shape.center
        h = (
            n[:, :2] @ c[:2]
            + shape.radius * np.linalg.norm(n[:, :2], axis=1)
            + n[:, 2] * c[2]
            + np.abs(n[:, 2]) * shape.half[2]
        )
    else:
        h = np.max(n @ shape.points.T, axis=1)
    if window is not None and shape.velocity is not None:
        nv = n @ shape.velocity
        h = h + np.maximum(nv * window[0], nv * window[1])
    return np.asarray(h, dtype=float)


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise 3D cross product of (k, 3) arrays (either may be (3,)); cheaper than np.cross."""
    u = np.atleast_2d(u)
    v = np.atleast_2d(v)
    return np.stack(
        [
            u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1],
            u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
            u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0],
        ],
        axis=1,
    )


def _closest_on_segments(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Closest points of segments ``[a_i, b_i]`` (k, d) to points ``p`` (k, d) or (d,)."""
    e = b - a
    ee = np.einsum("ij,ij->i", e, e)
    t = np.einsum("ij,ij->i", p - a, e) / np.where(ee > 0.0, ee, 1.0)
    return a + np.clip(t, 0.0, 1.0)[:, None] * e


def _candidates(
    shape: ObstacleShape, a: np.ndarray, b: np.ndarray, window: tuple[float, float] | None
) -> np.ndarray:
    """Candidate separating directions (unnormalised, pointing from the obstacle to the segment)."""
    d = a.shape[0]
    verts, edges, normals = shape.verts, shape.edges, shape.normals
    if window is not None and shape.velocity is not None:
        v = shape.velocity
        o0, o1 = v * window[0], v * window[1]
        dv = o1 - o0
        v0, v1 = verts + o0, verts + o1
        e_all = [edges + o0, edges + o1, np.stack([v0, v1], axis=1)]
        edges = np.concatenate(e_all)
        verts = np.concatenate([v0, v1])
        extra = []
        if np.linalg.norm(dv) > 0.0:
            if d == 3:
                ed = shape.edges[:, 1] - shape.edges[:, 0] if len(shape.edges) else np.zeros((0, 3))
                cr = _cross(ed, dv) if len(ed) else np.zeros((0, 3))
                extra = [cr, -cr]
            else:
                perp = np.array([-dv[1], dv[0]])
                extra = [perp[None], -perp[None]]
        normals = np.concatenate([normals, *extra]) if extra else normals
    seg = b - a
    cands = [normals, a - verts, b - verts]
    if len(verts):
        aa = np.broadcast_to(a, verts.shape)
        bb = np.broadcast_to(b, verts.shape)
        cands.append(_closest_on_segments(verts, aa, bb) - verts)
    if len(edges):
        ea, eb = edges[:, 0], edges[:, 1]
        cands.append(a - _closest_on_segments(a, ea, eb))
        cands.append(b - _closest_on_segments(b, ea, eb))
        if d == 3:
            cr = _cross(eb - ea, seg)
            cands += [cr, -cr]
    if d == 2:
        perp = np.array([-seg[1], seg[0]])
        cands += [perp[None], -perp[None]]
    else:
        cands.append(-_cross(_cross(seg, a - shape.center), seg))
    c = np.concatenate(cands)
    nrm = np.linalg.norm(c, axis=1)
    scale = max(float(np.max(nrm)) if len(nrm) else 0.0, 1e-300)
    keep = nrm > 1e-12 * scale
    if not np.any(keep):
        # no direction at all (a point segment at a ball's centre): the coordinate axes,
        # sound like any unit normal (the corridor then reports the segment outside)
        eye = np.eye(d)
        return np.concatenate([eye, -eye])
    return np.asarray(c[keep] / nrm[keep][:, None])


def separating_plane(
    shape: ObstacleShape,
    a: np.ndarray,
    b: np.ndarray,
    clearance: float,
    window: tuple[float, float] | None = None,
) -> tuple[np.ndarray, float, float]:
    """A half-space ``{x : n . x >= c}`` missing the inflated (swept) obstacle, best for ``[a, b]``.

    Returns
    -------
    n : numpy.ndarray (d,)
        Unit normal (from the obstacle towards the segment).
    c : float
        ``support(shape, n, window) + clearance`` -- the half-space is sound by construction.
    room : float
        ``min(n . a, n . b) - c``: >= 0 when the segment lies in the half-space.
    """
    if shape.kind == "ball" and (window is None or shape.velocity is None):
        # closed form: the closest point of the segment to the centre gives the optimal normal
        p = _closest_on_segments(shape.center, a[None], b[None])[0]
        n = p - shape.center
        nn = float(np.linalg.norm(n))
        if nn > 0.0:
            n = n / nn
            c = float(support(shape, n[None])[0]) + clearance
            return n, c, float(min(n @ a, n @ b)) - c
    cand = _candidates(shape, a, b, window)
    h = support(shape, cand, window)
    g = np.minimum(cand @ a, cand @ b) - h
    k = int(np.argmax(g))
    n = cand[k]
    c = float(h[k]) + clearance
    return n, c, float(g[k]) - clearance


def _closest_batch(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`_closest_on_segments` on stacked arrays (..., d), broadcasting."""
    e = b - a
    ee = np.sum(e * e, axis=-1)
    t = np.sum((p - a) * e, axis=-1) / np.where(ee > 0.0, ee, 1.0)
    return np.asarray(a + np.clip(t, 0.0, 1.0)[..., None] * e)


def _cross_batch(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (3) of broadcast arrays."""
    u, v = np.broadcast_arrays(u, v)
    return np.stack(
        [
            u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
            u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
            u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0],
        ],
        axis=-1,
    )


def _support_batch(g: _Group, sel: np.ndarray, n: np.ndarray) -> np.ndarray:
    """:func:`support` of the static obstacles ``g.ids[sel]`` at their own normals ``n`` (K, C, d)."""
    c = g.center[sel]
    if g.kind == "box":
        nr = np.einsum("kcd,kdj->kcj", n, g.rot[sel])
        return np.asarray(
            np.einsum("kcd,kd->kc", n, c) + np.einsum("kcj,kj->kc", np.abs(nr), g.half[sel])
        )
    if g.kind == "cylinder":
        return np.asarray(
            np.einsum("kcd,kd->kc", n[..., :2], c[:, :2])
            + g.radius[sel][:, None] * np.linalg.norm(n[..., :2], axis=2)
            + n[..., 2] * c[:, None, 2]
            + np.abs(n[..., 2]) * g.half[sel][:, None, 2]
        )
    return np.asarray(np.max(np.einsum("kcd,kpd->kcp", n, g.points[sel]), axis=2))


def _planes_static(
    g: _Group, sel: np.ndarray, a: np.ndarray, b: np.ndarray, clearance: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`separating_plane` of the static obstacles ``g.ids[sel]`` at once.

    The same candidates in the same order (per obstacle, padded by duplicates, see
    :class:`_Group`), the same support and the same first arg max, vectorised over
    the obstacles.  ``a``, ``b``: one segment (d,) for all, or one per obstacle (K, d).
    Returns ``n`` (K, d), ``c`` (K,) and a mask (K,) of the obstacles that need the
    per-obstacle path (a ball whose centre lies on the segment).
    """
    K = len(sel)
    d = a.shape[-1]
    a = np.broadcast_to(a, (K, d))
    b = np.broadcast_to(b, (K, d))
    seg = b - a
    if g.kind == "ball":
        cen = g.center[sel]
        p = _closest_batch(cen, a, b)
        n = p - cen
        nn = np.linalg.norm(n, axis=1)
        fall = ~(nn > 0.0)
        n = n / np.where(fall, 1.0, nn)[:, None]
        c = np.einsum("kd,kd->k", n, cen) + g.radius[sel] * np.linalg.norm(n, axis=1) + clearance
        return n, c, fall
    V, E, N = g.verts[sel], g.edges[sel], g.normals[sel]
    ea, eb = E[:, :, 0], E[:, :, 1]
    a1, b1 = a[:, None, :], b[:, None, :]
    cands = [
        N,
        a1 - V,
        b1 - V,
        _closest_batch(V, a1, b1) - V,
        a1 - _closest_batch(a1, ea, eb),
        b1 - _closest_batch(b1, ea, eb),
    ]
    if d == 3:
        cr = _cross_batch(eb - ea, seg[:, None, :])
        ax = _cross_batch(_cross_batch(seg, a - g.center[sel]), seg)
        cands += [cr, -cr, -ax[:, None, :]]
    else:
        perp = np.stack([-seg[:, 1], seg[:, 0]], axis=1)[:, None, :]
        cands += [perp, -perp]
    C = np.concatenate(cands, axis=1)
    nrm = np.linalg.norm(C, axis=2)
    scale = np.maximum(np.max(nrm, axis=1), 1e-300)
    keep = nrm > 1e-12 * scale[:, None]
    Cn = C / np.where(keep, nrm, 1.0)[..., None]
    h = _support_batch(g, sel, Cn)
    gap = np.minimum(np.einsum("kcd,kd->kc", Cn, a), np.einsum("kcd,kd->kc", Cn, b)) - h
    gap = np.where(keep, gap, -np.inf)
    k = np.argmax(gap, axis=1)
    rows = np.arange(K)
    return Cn[rows, k], h[rows, k] + clearance, np.zeros(K, dtype=bool)


@dataclass(frozen=True)
class Corridor:
    """A convex polytope ``{x : A x <= c}`` around the segment ``[a, b]`` (see the module doc).

    Attributes
    ----------
    A : numpy.ndarray, shape (m, d)
        Unit row normals.
    c : numpy.ndarray, shape (m,)
    a, b : numpy.ndarray, shape (d,)
        The segment.
    window : (t0, t1) or None
        Time window (s) the moving obstacles were swept over; ``None`` when no
        mover was near.
    rows : numpy.ndarray of int, shape (m,)
        Obstacle index of each row, or :data:`ROW_LOCAL`, :data:`ROW_BOUNDS`,
        :data:`ROW_ALTITUDE`.
    room : float
        ``min_rows (c - A x)`` over ``a`` and ``b`` (m): >= 0 when the segment
        lies in the corridor.
    movers : bool
        True when a moving obstacle contributed a row.
    """

    A: np.ndarray
    c: np.ndarray
    a: np.ndarray
    b: np.ndarray
    window: tuple[float, float] | None
    rows: np.ndarray
    room: float
    movers: bool

    def slack(self, x: np.ndarray) -> np.ndarray:
        """``c - A x`` for points ``x`` (k, d): shape (k, m), >= 0 inside."""
        return np.asarray(self.c[None, :] - np.atleast_2d(x) @ self.A.T)

    def contains(self, x: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """True for the points ``x`` (k, d) with ``A x <= c + tol``."""
        return np.asarray(np.all(self.slack(x) >= -tol, axis=1))

    def worst_row(self) -> int:
        """Row of the smallest room at the segment endpoints."""
        s = self.slack(np.stack([self.a, self.b])).min(axis=0)
        return int(np.argmin(s))


def build_corridor(
    scene: Scene,
    a: np.ndarray,
    b: np.ndarray,
    clearance: float,
    pad: float,
    window: tuple[float, float] | None = None,
) -> Corridor:
    """The safe corridor of the segment ``[a, b]`` (module doc).

    Parameters
    ----------
    scene : Scene
    a, b : numpy.ndarray, shape (d,)
        Segment endpoints (m).
    clearance : float
        ``r``: vehicle radius + margin (m).
    pad : float
        The local box is the segment's bounding box grown by ``pad`` (m) on
        every side, cut to the workspace and the altitude band.
    window : (t0, t1) or None
        Time window (s) over which moving obstacles are swept.

    Returns
    -------
    Corridor
    """
    a = np.asarray(a, float).reshape(1, -1)
    b = np.asarray(b, float).reshape(1, -1)
    return build_corridors(scene, a, b, clearance, np.array([float(pad)]), [window])[0]


def _box_rows_batch(
    scene: Scene, a: np.ndarray, b: np.ndarray, pad: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rows of ``B_loc ∩ W ∩ Z`` of segments (S, d) at once: ``A`` (2 d, d) (rows ``+e_j``,
    ``-e_j``), their right-hand sides (S, 2 d) and kinds (S, 2 d), and the boxes
    ``B_loc ∩ W`` lo, hi (S, d)."""
    d = scene.dim
    lo = np.minimum(a, b) - pad[:, None]
    hi = np.maximum(a, b) + pad[:, None]
    blo = np.asarray(scene.bounds_min, float)
    bhi = np.asarray(scene.bounds_max, float)
    m_up = bhi[None, :] <= hi
    up = np.where(m_up, bhi[None, :], hi)
    k_up = np.where(m_up, ROW_BOUNDS, ROW_LOCAL)
    m_dn = blo[None, :] >= lo
    dn = np.where(m_dn, blo[None, :], lo)
    k_dn = np.where(m_dn, ROW_BOUNDS, ROW_LOCAL)
    if d >= 3 and scene.altitude is not None:
        h0, h1 = scene.altitude
        eps = 1e-9 * max(abs(h0), abs(h1), 1.0)
        m = (h1 - eps) <= up[:, 2]
        up[:, 2] = np.where(m, h1 - eps, up[:, 2])
        k_up[:, 2] = np.where(m, ROW_ALTITUDE, k_up[:, 2])
        m = (h0 + eps) >= dn[:, 2]
        dn[:, 2] = np.where(m, h0 + eps, dn[:, 2])
        k_dn[:, 2] = np.where(m, ROW_ALTITUDE, k_dn[:, 2])
    eye = np.eye(d)
    A = np.stack([eye, -eye], axis=1).reshape(2 * d, d)  # rows +e_j, -e_j for j = 0..d-1
    c = np.stack([up, -dn], axis=2).reshape(-1, 2 * d)
    kinds = np.stack([k_up, k_dn], axis=2).reshape(-1, 2 * d)
    return A, c, kinds, np.maximum(lo, blo), np.minimum(hi, bhi)


def build_corridors(
    scene: Scene,
    a: np.ndarray,
    b: np.ndarray,
    clearance: float,
    pad: np.ndarray,
    windows: list[tuple[float, float] | None] | None = None,
) -> list[Corridor]:
    """:func:`build_corridor` of the segments ``[a_s, b_s]`` (S, d) with pads (S,) and windows.

    The same corridors (rows, order and values) as ``S`` calls of :func:`build_corridor`:
    the separating planes of all (segment, static obstacle) pairs are computed at once
    per obstacle kind (:func:`_planes_static`), which saves numpy's per-call overhead;
    moving obstacles get theirs one by one, swept over each segment's window.

    Raises
    ------
    ValueError
        ``scene`` has moving obstacles and a segment has no window.
    """
    d = scene.dim
    a = np.asarray(a, float).reshape(-1, d)
    b = np.asarray(b, float).reshape(-1, d)
    pad = np.broadcast_to(np.asarray(pad, float), (len(a),))
    wins: list[tuple[float, float] | None] = (
        list(windows) if windows is not None else [None] * len(a)
    )
    shapes, boxes, (groups, group_of) = _cached_all(scene)
    moving = bool(len(shapes)) and bool(np.any(boxes.vel != 0.0))
    if moving and any(w is None for w in wins):
        raise ValueError("build_corridors: moving obstacles need a time window")
    if not len(a):
        return []
    A_box, c_box, k_box, lo_box, hi_box = _box_rows_batch(scene, a, b, pad)
    slo = np.broadcast_to(boxes.lo - clearance, (len(a), *boxes.lo.shape))
    shi = np.broadcast_to(boxes.hi + clearance, (len(a), *boxes.hi.shape))
    if moving:
        t = np.array([w for w in wins], dtype=float)  # (S, 2)
        o0 = boxes.vel[None] * t[:, 0, None, None]
        o1 = boxes.vel[None] * t[:, 1, None, None]
        slo = slo + np.minimum(o0, o1)
        shi = shi + np.maximum(o0, o1)
    near = np.all(shi >= lo_box[:, None], axis=2) & np.all(slo <= hi_box[:, None], axis=2)
    si, oi = np.nonzero(near)  # by segment, then obstacle index: each corridor's row order
    ob_n = np.zeros((len(si), d))
    ob_c = np.zeros(len(si))
    done = np.zeros(len(si), dtype=bool)
    gp = group_of[oi] if len(oi) else oi
    for gi, g in enumerate(groups):
        pos_all = np.flatnonzero(gp == gi)
        # pairs per call: its arrays (pairs x candidates x support points) stay ~ 2e6 floats
        cands = g.normals.shape[1] + 3 * g.verts.shape[1] + 2 * g.edges.shape[1] + 3
        step = max(1, 2_000_000 // (cands * max(g.points.shape[1], 1)))
        for k0 in range(0, len(pos_all), step):
            pos = pos_all[k0 : k0 + step]
            sel = np.searchsorted(g.ids, oi[pos])
            n_g, c_g, fall = _planes_static(g, sel, a[si[pos]], b[si[pos]], clearance)
            ob_n[pos], ob_c[pos] = n_g, c_g
            done[pos] = ~fall
    mov = np.zeros(len(si), dtype=bool)
    for j in np.flatnonzero(~done).tolist():
        sh = shapes[int(oi[j])]
        n, c, _ = separating_plane(sh, a[si[j]], b[si[j]], clearance, wins[int(si[j])])
        ob_n[j], ob_c[j] = n, c
        mov[j] = sh.velocity is not None
    starts = np.searchsorted(si, np.arange(len(a) + 1))
    out = []
    for k in range(len(a)):
        j0, j1 = starts[k], starts[k + 1]
        A = np.concatenate([A_box, -ob_n[j0:j1]])
        cc = np.concatenate([c_box[k], -ob_c[j0:j1]])
        rows_i = k_box[k].tolist()
        ends = np.stack([a[k], b[k]])
        room = float(np.min(cc[None, :] - ends @ A.T))
        out.append(
            Corridor(
                A=A,
                c=cc,
                a=a[k].copy(),
                b=b[k].copy(),
                window=wins[k],
                rows=np.array(rows_i + oi[j0:j1].tolist(), dtype=np.int64),
                room=room,
                movers=bool(np.any(mov[j0:j1])),
            )
        )
    return out


@functools.lru_cache(maxsize=64)
def _triples(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Index arrays ``i < j < k`` of all triples of ``m`` rows."""
    t = np.array(list(itertools.combinations(range(m), 3)), dtype=np.intp).reshape(-1, 3)
    for a in (t[:, 0], t[:, 1], t[:, 2]):
        a.setflags(write=False)
    return t[:, 0], t[:, 1], t[:, 2]


def irredundant(A: np.ndarray, c: np.ndarray, tol: float) -> np.ndarray:
    """Rows of a corridor ``{x : A x <= c}`` (d = 2 or 3) that may bound it.

    Two exact steps, each dropping only rows whose removal leaves the polytope unchanged:

    1. *Pairs with the box.*  The corridor's first ``2 d`` rows are its box
       ``lo <= x <= hi`` (:func:`build_corridors`).  Row ``r`` is dropped when the box cut
       by one other row ``q`` lies inside it: by LP duality, for any ``lambda >= 0``,
       ``max {a_r x : x in box, a_q x <= c_q} <= lambda c_q + max_{x in box} (a_r -
       lambda a_q) . x``, evaluated at ``lambda = 0`` and at the breakpoints
       ``a_rj / a_qj``; dropped when some value is ``<= c_r - tol``.  (Rows that drop
       each other this way both contain the box, so dropping all such rows is safe.)
    2. *Vertices.*  Among the remaining rows, every ``d`` rows with independent normals
       meet in a point; the points inside the polytope (within ``tol``) are its vertices,
       and a row on whose plane no vertex lies (within ``tol``) defines no facet, so it is
       dropped (a facet of a full-dimensional polytope carries at least ``d`` vertices).

    Every tolerance errs on the side of keeping a row.

    Parameters
    ----------
    A : numpy.ndarray, shape (m, d)
        Unit row normals; rows ``0 .. 2d-1`` the box rows ``+e_0, -e_0, +e_1, ...``
        (else only step 2 is applied).
    c : numpy.ndarray, shape (m,)
    tol : float
        Length tolerance (the units of ``c``), e.g. ``1e-9`` of the polytope's size.

    Returns
    -------
    numpy.ndarray of bool, shape (m,)
        True for the rows to keep; all True for another dimension, or when the rows
        have no vertex (an empty polytope: nothing is dropped).
    """
    return irredundant_many([A], [c], tol)[0]


def irredundant_many(As: list[np.ndarray], cs: list[np.ndarray], tol: float) -> list[np.ndarray]:
    """:func:`irredundant` of several polytopes of one dimension at once (the same masks).

    Each step runs once over all of them, padded to the largest row count with copies
    of a row already there (a copy drops nothing -- the pair bound of a row with its
    copy is the row itself, not below it -- and adds no vertex, only repeats), which
    saves numpy's per-call overhead: the corridors of a route cost one pass.
    """
    out = [np.ones(len(c), dtype=bool) for c in cs]
    if not As:
        return out
    d = np.asarray(As[0]).shape[1]
    if d not in (2, 3):
        return out
    eye = np.eye(d)
    box = np.stack([eye, -eye], axis=1).reshape(2 * d, d)
    # step 1 over the polytopes with their box rows first
    sel = [
        q
        for q, (A, c) in enumerate(zip(As, cs, strict=True))
        if len(c) > 2 * d
        and np.array_equal(np.asarray(A)[: 2 * d], box)
        and np.all(-np.asarray(c)[1 : 2 * d : 2] <= np.asarray(c)[0 : 2 * d : 2])
    ]
    if sel:
        M = max(len(cs[q]) for q in sel)
        Ap, cp = _padded([As[q] for q in sel], [cs[q] for q in sel], M)
        keep1 = _pairwise_keep(Ap, cp, tol)
        for r, q in enumerate(sel):
            out[q] = keep1[r, : len(cs[q])]
            out[q][: 2 * d] = True
    # step 2 over the remaining rows of every polytope with more than d + 1 of them
    idx = [np.flatnonzero(k) for k in out]
    sel2 = [q for q in range(len(As)) if len(idx[q]) > d + 1]
    if sel2:
        M2 = max(len(idx[q]) for q in sel2)
        Ap, cp = _padded(
            [np.asarray(As[q])[idx[q]] for q in sel2], [np.asarray(cs[q])[idx[q]] for q in sel2], M2
        )
        keep2 = _vertex_keep(Ap, cp, tol)
        for r, q in enumerate(sel2):
            k2 = keep2[r, : len(idx[q])]
            out[q][idx[q][~k2]] = False
    return out


def _padded(As: list[np.ndarray], cs: list[np.ndarray], M: int) -> tuple[np.ndarray, np.ndarray]:
    """Stack polytopes to (K, M, d), (K, M), padding each with copies of its first row."""
    d = np.asarray(As[0]).shape[1]
    A = np.empty((len(As), M, d))
    c = np.empty((len(As), M))
    for r, (Ai, ci) in enumerate(zip(As, cs, strict=True)):
        m = len(ci)
        A[r, :m], c[r, :m] = Ai, ci
        A[r, m:], c[r, m:] = Ai[0], ci[0]
    return A, c


def _pairwise_keep(A: np.ndarray, c: np.ndarray, tol: float) -> np.ndarray:
    """Step 1 of :func:`irredundant` for (K, M, d) polytopes whose rows ``0 .. 2d-1`` are
    their boxes: False for the rows the box and one other row cut off, (K, M)."""
    K, M, d = A.shape
    hi = c[:, 0 : 2 * d : 2]  # (K, d)
    lo = -c[:, 1 : 2 * d : 2]
    # lambda candidates for each ordered pair (r, q): 0 and a_rj / a_qj > 0, (K, M, M, d + 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = A[:, :, None, :] / A[:, None, :, :]
    pos = np.isfinite(ratio) & (ratio > 0.0)
    lam = np.concatenate([np.zeros((K, M, M, 1)), np.where(pos, ratio, 0.0)], axis=3)
    g = A[:, :, None, None, :] - lam[..., None] * A[:, None, :, None, :]  # (K, M, M, d+1, d)
    sup = np.sum(np.maximum(g * hi[:, None, None, None, :], g * lo[:, None, None, None, :]), axis=4)
    f = lam * c[:, None, :, None] + sup
    best = np.min(f, axis=3)  # (K, M, M): an upper bound of max a_r x over box ∩ {q}
    best[:, np.arange(M), np.arange(M)] = np.inf
    return np.asarray(~np.any(best <= (c - tol)[:, :, None], axis=2))


def _vertex_keep(A: np.ndarray, c: np.ndarray, tol: float) -> np.ndarray:
    """Step 2 of :func:`irredundant` for (K, M, d) polytopes: True for the rows some vertex
    lies on (every row of a polytope without a vertex), (K, M)."""
    K, M, d = A.shape
    if d == 2:
        i, j = _pairs(M)
        Ai, Aj, ci, cj = A[:, i], A[:, j], c[:, i], c[:, j]
        det = Ai[..., 0] * Aj[..., 1] - Ai[..., 1] * Aj[..., 0]  # (K, T)
        ok = np.abs(det) > 1e-12
        den = np.where(ok, det, 1.0)
        x = np.empty((K, len(i), 2))
        x[..., 0] = (ci * Aj[..., 1] - cj * Ai[..., 1]) / den
        x[..., 1] = (Ai[..., 0] * cj - Aj[..., 0] * ci) / den
    else:
        i, j, k = _triples(M)
        a0, a1, a2 = A[..., 0], A[..., 1], A[..., 2]
        C = np.empty((K, M, M, 3))  # C[:, p, q] = A_p x A_q
        C[..., 0] = a1[:, :, None] * a2[:, None, :] - a2[:, :, None] * a1[:, None, :]
        C[..., 1] = a2[:, :, None] * a0[:, None, :] - a0[:, :, None] * a2[:, None, :]
        C[..., 2] = a0[:, :, None] * a1[:, None, :] - a1[:, :, None] * a0[:, None, :]
        jk = C[:, j, k]  # (K, T, 3)
        det = np.einsum("ktd,ktd->kt", A[:, i], jk)
        ok = np.abs(det) > 1e-12
        den = np.where(ok, det, 1.0)
        # Cramer: x = (c_i A_j x A_k + c_j A_k x A_i + c_k A_i x A_j) / det
        num = c[:, i, None] * jk + c[:, j, None] * C[:, k, i] + c[:, k, None] * C[:, i, j]
        x = num / den[..., None]
    ax = np.einsum("ktd,kmd->ktm", x, A)  # (K, T, M)
    vert = ok & np.all(ax <= c[:, None, :] + tol, axis=2)  # (K, T)
    keep = np.any((ax >= c[:, None, :] - tol) & vert[..., None], axis=1)  # (K, M)
    keep[~np.any(vert, axis=1)] = True  # no vertex: nothing is dropped
    return np.asarray(keep)


@functools.lru_cache(maxsize=64)
def _pairs(m: int) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays ``i < j`` of all pairs of ``m`` rows."""
    i, j = np.triu_indices(m, 1)
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


def chebyshev_center(corridor: Corridor) -> tuple[np.ndarray, float]:
    """Centre and radius of the largest ball in the corridor (LP; for checks, not the hot path).

    Raises
    ------
    ValueError
        When the LP fails (an empty corridor).
    """
    from scipy.optimize import linprog

    A, c = corridor.A, corridor.c
    d = A.shape[1]
    norms = np.linalg.norm(A, axis=1)
    res = linprog(
        np.concatenate([np.zeros(d), [-1.0]]),
        A_ub=np.column_stack([A, norms]),
        b_ub=c,
        bounds=[(None, None)] * d + [(0.0, None)],
        method="highs",
    )
    if res.status != 0:
        raise ValueError(f"chebyshev_center: LP failed ({res.message})")
    return np.asarray(res.x[:d]), float(res.x[d])
