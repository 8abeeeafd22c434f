"""Robust faces of the convex hull of a point set: the polytope preprocessing of the kernels.

:func:`convex_hull_faces` turns the vertex list of a polyhedron (3D) or a
polygon (2D) into :class:`HullFaces` -- unit outward normals ``n_f``,
offsets ``b_f`` (the polytope is ``{x : n_f . x <= b_f}``), and for each face
a loop of indices into the hull's extreme points -- that the compiled
kernels of :mod:`trajopt.world.kernels` read through
:func:`trajopt.world.obstacles.pack_obstacles`.

Construction (3D)
-----------------
1. The points are centred on their bounding-box centre ``c`` and handed to
   qhull (``scipy.spatial.ConvexHull``; triangulated facets, their planes and
   adjacency).  The hull diameter ``D`` (largest distance between two hull
   vertices; exact up to 4,096 of them, see :func:`_diameter`) and the magnitude ``M = max |x_i|`` of the coordinates fix the
   distance tolerance

   .. math:: \\tau = \\max(\\mathrm{tol} \\cdot D,\\; 8 \\varepsilon M),
             \\qquad \\mathrm{tol} = 10^{-9}\\ (:data:`MERGE_TOL_REL`),

   the second term being the rounding floor of coordinates of magnitude
   ``M`` (``eps = 2**-52``).
2. Flatness: the minimum width ``w`` of the hull (the smallest distance
   between two parallel supporting planes) must be at least
   ``max(MIN_RELATIVE_WIDTH * D, 1000 * tau)``, i.e. ``w / D >= 1e-6`` at the
   default tolerance; otherwise :class:`FlatHullError` (a ``ValueError``).
   ``w`` is bracketed by the facet-normal width ``w_f`` (an upper bound)
   and ``4 V / (pi L^2)`` (a lower bound, ``L >= D`` the bounding-box
   diagonal: a convex body of width ``w`` lies in a slab of that width and
   its projection onto the slab's plane is a set of diameter ``<= D``, whose
   area is at most ``pi D^2 / 4``); only when
   the threshold falls between the two is ``w`` computed exactly, as the
   minimum over the facet normals and the normals ``e_i x e_j`` of all pairs
   of edges (the minimum width of a polytope is attained at one of them).
3. Hull vertices closer than ``tau`` to an earlier one are dropped.
4. Merging: facets are visited by decreasing area; each unassigned facet
   seeds a face, and every unassigned facet whose three vertices lie within
   ``tau / 2`` of the seed's plane (and whose normal points the same way)
   joins it.  The face normal is the area-weighted mean of its facets'
   normals (the seed's normal if that puts a member vertex more than ``tau``
   off the plane), computed as the normalised sum of the facets' outward
   cross products ``(x_j - x_i) x (x_l - x_i)`` over their corners in
   ascending index order (qhull's planes only decide the merge and the
   orientation, so the normals do not depend on qhull's vertex order), and
   the faces are listed in a canonical order (by their sorted corners).  A merge therefore never admits a vertex more than
   ``tau`` from its face's plane, whatever the tilt angle, unlike a test on
   ``1 - cos(angle)``.
5. The face polygon is the 2D convex hull of the member vertices projected
   onto the face plane, by a monotone chain that drops every vertex within
   ``tau`` of the chord of its neighbours (collinear, interior or lifted by
   less than ``tau``) and every vertex within ``tau`` of its predecessor;
   faces with fewer than three corners (slivers) are dropped.  The loop is
   thus strictly convex by construction, made of extreme points only, and
   counter-clockwise seen from outside.
6. Vertices that are a corner of no face (a point lifted less than ``tau``
   above a face, say) are removed and steps 4-5 are repeated on the hull of
   the remaining points until nothing changes.
7. The offset of each face is the support value ``b_f = max_i n_f . x_i``
   over **all** given points, so the polytope of the faces contains every
   input point (the removed ones included): ``{x : n_f . x <= b_f}``
   contains the exact hull and lies within about ``tau`` of it.

2D: the same with qhull's counter-clockwise vertex cycle as the loop; a face
is an edge.

Self-check
----------
:func:`check_hull_faces` runs after every construction and raises
:class:`HullSelfCheckError` (never an ``assert``) if a loop is not strictly
convex or does not wind once, if a loop vertex lies more than ``4 tau``
inside its face's plane (:data:`DEPTH_OVER_TOL`), or if an input point lies
outside a face plane by more than rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "MERGE_TOL_REL",
    "MIN_RELATIVE_WIDTH",
    "FlatHullError",
    "HullFaces",
    "HullSelfCheckError",
    "certainly_solid",
    "check_hull_faces",
    "convex_hull_faces",
]

#: Relative distance tolerance of the facet merge: ``tau = MERGE_TOL_REL * D``
#: (``D`` the hull diameter), floored at the rounding of the coordinates.
MERGE_TOL_REL = 1e-9

#: Smallest accepted ``minimum width / diameter`` of a hull (the flatness rule
#: of ``spec/scene.md``): thinner hulls raise :class:`FlatHullError`.
MIN_RELATIVE_WIDTH = 1e-6

#: The width must also be this many merge tolerances (matters only where the
#: rounding floor ``8 eps M`` exceeds ``MERGE_TOL_REL * D``).
WIDTH_OVER_TOL = 1000.0

#: A loop corner may lie up to this many ``tau`` below its face's plane: ``tau``
#: from the merge itself, and up to about ``1.5 tau`` more where the plane is
#: raised to a point removed in steps 3 or 6 (within ``tau`` of a kept point,
#: or of the chord of two kept corners); the self-check allows 4.
DEPTH_OVER_TOL = 4.0

#: Rounding floor of the merge tolerance, in units of ``eps * max |x|``.
ULP_FACTOR = 8.0

#: Above this many qhull edges the exact edge-pair width is not computed
#: (the facet-normal width, an upper bound, decides instead).
_MAX_EDGES_EXACT_WIDTH = 1000

_EPS = float(np.finfo(float).eps)


class FlatHullError(ValueError):
    """The points span no hull, or one thinner than the flatness rule allows.

    Attributes
    ----------
    width, diameter, threshold : float
        Minimum width, diameter and the smallest accepted width, m (``nan``
        when qhull found no full-dimensional hull at all).
    """

    def __init__(
        self,
        message: str,
        width: float = math.nan,
        diameter: float = math.nan,
        threshold: float = math.nan,
    ) -> None:
        super().__init__(message)
        self.width = width
        self.diameter = diameter
        self.threshold = threshold


class HullSelfCheckError(RuntimeError):
    """The hull faces failed their self-check (a bug, or input beyond the method's reach)."""


@dataclass(frozen=True, eq=False)
class HullFaces:
    """Faces of a convex hull.

    Attributes
    ----------
    normals : numpy.ndarray, shape (F, d)
        Unit outward normals; the hull is ``{x : normals @ x <= offsets}``.
    offsets : numpy.ndarray, shape (F,)
        Support values ``b_f = max_i n_f . x_i`` over all input points, m.
    loops : tuple of numpy.ndarray
        For each face the indices into ``vertices`` of its boundary, a
        strictly convex polygon ordered counter-clockwise seen from outside
        (3D), or the two endpoints of the edge (2D).
    vertices : numpy.ndarray, shape (V, d)
        The hull's extreme points (the corners of the loops), in input order.
    tol : float
        The distance tolerance ``tau`` of the construction, m: the merge puts
        no loop vertex more than ``tau`` off its face's plane (the self-check
        allows ``DEPTH_OVER_TOL * tau``, see there).
    """

    normals: np.ndarray
    offsets: np.ndarray
    loops: tuple[np.ndarray, ...]
    vertices: np.ndarray
    tol: float = 0.0


# --------------------------------------------------------------------------- #
# helpers
# --------------------------------------------------------------------------- #


def _qhull(x: np.ndarray) -> Any:
    from scipy.spatial import ConvexHull, QhullError

    d = x.shape[1]
    try:
        return ConvexHull(x)
    except (QhullError, ValueError) as exc:
        raise FlatHullError(
            f"flat or degenerate hull (needs {d + 1} affinely independent points)"
        ) from exc


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (m, 3) arrays (``np.cross`` costs more than the arithmetic here)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


def _pairwise_max(p: np.ndarray) -> float:
    best = 0.0
    step = max(1, (1 << 21) // max(1, p.shape[0]))
    for lo in range(0, p.shape[0], step):
        blk = p[lo : lo + step]
        d2 = ((blk[:, None, :] - p[None, :, :]) ** 2).sum(axis=2)
        best = max(best, float(d2.max()))
    return math.sqrt(best)


def _diameter(p: np.ndarray) -> float:
    """Largest distance between two rows of ``p``.

    Exact up to :data:`_DIAMETER_EXACT_MAX` rows; above, the exact diameter of
    the extreme points along 256 directions spread over the sphere (the
    endpoints of the diameter are extreme along it, so this is within a
    fraction of a percent below the true value).
    """
    if p.shape[0] <= _DIAMETER_EXACT_MAX:
        return _pairwise_max(p)
    d = p.shape[1]
    k = np.arange(256) + 0.5
    if d == 2:
        a = np.pi * k / 256
        u = np.stack([np.cos(a), np.sin(a)], axis=1)
    else:  # Fibonacci sphere
        z = 1.0 - 2.0 * k / 256
        r = np.sqrt(1.0 - z * z)
        a = np.pi * (3.0 - math.sqrt(5.0)) * k
        u = np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)
    pr = p @ u.T
    idx = np.union1d(pr.argmax(axis=0), pr.argmin(axis=0))
    return _pairwise_max(p[idx])


#: Hull vertices up to which the diameter is computed exactly (all pairs).
_DIAMETER_EXACT_MAX = 4096


def _dedupe(x: np.ndarray, idx: np.ndarray, tau: float) -> np.ndarray:
    """``idx`` without the points closer than ``tau`` to an earlier kept one."""
    p = x[idx]
    m = p.shape[0]
    if m <= 512:
        d2 = ((p[:, None, :] - p[None, :, :]) ** 2).sum(axis=2)
        close = np.triu(d2 <= tau * tau, 1)
        pairs = np.argwhere(close)
    else:
        from scipy.spatial import cKDTree

        pairs = cKDTree(p).query_pairs(tau, output_type="ndarray")
        if pairs.size:
            pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    if pairs.size == 0:
        return idx
    alive = np.ones(m, dtype=bool)
    for i, j in pairs.tolist():  # sorted by i: i is decided before it can drop j
        if alive[i]:
            alive[j] = False
    return idx[alive]


def _cross2(ax: float, ay: float, bx: float, by: float) -> float:
    return ax * by - ay * bx


def _clean_cycle(q: list[tuple[float, float]], loop: list[int], tau: float) -> list[int]:
    """Drop from a CCW cycle every vertex within ``tau`` of its predecessor or of its neighbours' chord.

    What is left turns strictly left at every vertex, by more than ``tau``
    measured as the distance of the vertex outside the chord of its neighbours.
    """
    loop = list(loop)
    changed = True
    while changed and len(loop) >= 3:
        changed = False
        m = len(loop)
        for j in range(m):
            a = q[loop[j - 1]]
            b = q[loop[j]]
            c = q[loop[(j + 1) % m]]
            abx, aby = b[0] - a[0], b[1] - a[1]
            acx, acy = c[0] - a[0], c[1] - a[1]
            lac = math.hypot(acx, acy)
            if math.hypot(abx, aby) <= tau or _cross2(abx, aby, acx, acy) <= tau * lac:
                del loop[j]
                changed = True
                break
    return loop


def _chain(q: list[tuple[float, float]], tau: float) -> list[int]:
    """Convex hull (CCW) of 2D points with a tolerance ``tau``: Andrew's monotone chain."""
    order = sorted(range(len(q)), key=lambda i: (q[i][0], q[i][1]))

    def half(seq: list[int]) -> list[int]:
        out: list[int] = []
        for i in seq:
            px, py = q[i]
            while len(out) >= 2:
                ax, ay = q[out[-2]]
                bx, by = q[out[-1]]
                cr = _cross2(bx - ax, by - ay, px - ax, py - ay)
                if cr <= tau * math.hypot(px - ax, py - ay):
                    out.pop()
                else:
                    break
            out.append(i)
        return out

    lower = half(order)
    upper = half(order[::-1])
    loop = lower[:-1] + upper[:-1]
    seen: set[int] = set()
    uniq = [i for i in loop if not (i in seen or seen.add(i))]  # type: ignore[func-returns-value]
    return _clean_cycle(q, uniq, tau)


def _plane_bases(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit ``u``, ``w`` (rows) with ``(u, w, n)`` right-handed orthonormal for each row of ``n``."""
    k = np.argmin(np.abs(n), axis=1)
    e = np.zeros_like(n)
    e[np.arange(len(n)), k] = 1.0
    u = _cross(n, e)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, _cross(n, u)


def _group_dense(
    x: np.ndarray,
    simplices: np.ndarray,
    nrm: np.ndarray,
    off: np.ndarray,
    order: list[int],
    tau: float,
) -> np.ndarray:
    """Seed grouping with the (T, V) vertex-plane table: fast for small hulls."""
    verts, local = np.unique(simplices, return_inverse=True)
    local = local.reshape(simplices.shape)
    near = np.abs(off[:, None] - nrm @ x[verts].T) <= 0.5 * tau  # (T, V)
    joins = near[:, local].all(axis=2) & (nrm @ nrm.T > 0.0)  # joins[s, t]: t may join seed s
    n_t = len(simplices)
    joins[np.arange(n_t), np.arange(n_t)] = True
    group = np.full(n_t, -1, dtype=np.int64)
    if int(joins.sum()) == n_t:  # nothing to merge: every triangle is a face
        group[:] = np.arange(n_t)
        return group
    for s in order:
        if group[s] < 0:
            group[joins[s] & (group < 0)] = s
    return group


def _group_adjacent(
    x: np.ndarray,
    simplices: np.ndarray,
    neighbors: np.ndarray,
    nrm: np.ndarray,
    off: np.ndarray,
    order: list[int],
    tau: float,
) -> np.ndarray:
    """Seed grouping grown over qhull's facet adjacency: O(T) memory for large hulls."""
    group = np.full(len(simplices), -1, dtype=np.int64)
    for s in order:
        if group[s] >= 0:
            continue
        group[s] = s
        frontier = np.array([s])
        while frontier.size:
            cand = np.unique(neighbors[frontier].ravel())
            cand = cand[group[cand] < 0]
            if not cand.size:
                break
            dev = np.abs(x[simplices[cand]] @ nrm[s] - off[s]).max(axis=1)
            frontier = cand[(dev <= 0.5 * tau) & (nrm[cand] @ nrm[s] > 0.0)]
            group[frontier] = s
    return group


#: Above this many triangles the merge grows faces over the adjacency instead
#: of tabulating every vertex against every plane.
_DENSE_MAX_FACETS = 1024


def _merge_3d(
    x: np.ndarray,
    simplices: np.ndarray,
    equations: np.ndarray,
    neighbors: np.ndarray,
    tau: float,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Group qhull's triangles into faces: ``[(unit normal, loop of indices into x)]``."""
    nrm = equations[:, :3] / np.linalg.norm(equations[:, :3], axis=1, keepdims=True)
    off = -equations[:, 3]
    # each triangle's outward cross product from its vertices in ascending order (so
    # that it does not depend on qhull's vertex order or normal; ``|cr|`` is twice the area)
    a = x[np.sort(simplices, axis=1)]  # (T, 3, 3)
    cr = _cross(a[:, 1] - a[:, 0], a[:, 2] - a[:, 0])
    cr[np.einsum("ij,ij->i", cr, nrm) < 0.0] *= -1.0
    area = np.linalg.norm(cr, axis=1)
    order = np.argsort(-area, kind="stable").tolist()
    if len(simplices) <= _DENSE_MAX_FACETS:
        group = _group_dense(x, simplices, nrm, off, order, tau)
    else:
        group = _group_adjacent(x, simplices, neighbors, nrm, off, order, tau)
    seeds, gid = np.unique(group, return_inverse=True)
    n_g = len(seeds)
    # face normal: the area-weighted mean of its triangles' normals (sum of cross products)
    nf = np.stack([np.bincount(gid, cr[:, k], minlength=n_g) for k in range(3)], axis=1)
    nf /= np.linalg.norm(nf, axis=1, keepdims=True)
    # (face, vertex) pairs, sorted by face then vertex
    key = np.unique(np.repeat(gid, 3) * len(x) + simplices.ravel())
    pf, pv = key // len(x), key % len(x)
    starts = np.flatnonzero(np.r_[True, pf[1:] != pf[:-1]])
    h = np.einsum("ij,ij->i", x[pv], nf[pf])
    spread = np.maximum.reduceat(h, starts) - np.minimum.reduceat(h, starts)
    wide = spread > tau
    if np.any(wide):  # the mean tilts too much: the seed's plane (all within tau / 2)
        nf[wide] = cr[seeds[wide]] / area[seeds[wide], None]
    u, w = _plane_bases(nf)
    rel = x[pv] - x[pv[starts]][pf]
    qu = np.einsum("ij,ij->i", rel, u[pf]).tolist()
    qw = np.einsum("ij,ij->i", rel, w[pf]).tolist()
    bounds = [*starts.tolist(), len(pv)]
    faces: list[tuple[np.ndarray, np.ndarray]] = []
    for g in range(n_g):
        lo, hi = bounds[g], bounds[g + 1]
        q = list(zip(qu[lo:hi], qw[lo:hi], strict=True))
        loop = _chain(q, tau)
        if len(loop) >= 3:
            faces.append((nf[g], pv[lo:hi][np.array(loop, dtype=np.int64)]))
    # a canonical order (by the sorted corner indices), not qhull's
    faces.sort(key=lambda f: tuple(np.sort(f[1]).tolist()))
    return faces


def _width_3d(
    hull: Any, x: np.ndarray, verts: np.ndarray, diam: float, threshold: float
) -> tuple[float, bool]:
    """Minimum width of the hull, or an upper bound when that settles the flatness rule.

    Returns ``(width, exact)``; ``width < threshold`` iff the rule is broken.
    """
    p = x[verts]
    # lower bound first (cheap); the bounding-box diagonal bounds the diameter from above
    box = float(np.linalg.norm(np.ptp(p, axis=0)))
    lower = 4.0 * float(hull.volume) / (math.pi * box * box)
    nrm = hull.equations[:, :3]
    step = max(1, (1 << 22) // max(1, len(p)))
    wf = math.inf
    for lo in range(0, len(nrm), step):
        proj = p @ nrm[lo : lo + step].T
        wf = min(wf, float((proj.max(axis=0) - proj.min(axis=0)).min()))
        if lower >= threshold:  # accepted whatever wf is: one block gives a value to report
            return wf, False
    if wf < threshold or lower >= threshold:
        return wf, False
    s = hull.simplices
    edges = np.unique(
        np.sort(np.concatenate([s[:, [0, 1]], s[:, [1, 2]], s[:, [2, 0]]]), axis=1), axis=0
    )
    if len(edges) > _MAX_EDGES_EXACT_WIDTH:
        return wf, False
    e = x[edges[:, 1]] - x[edges[:, 0]]
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    best = wf
    for i in range(len(e) - 1):
        c = np.cross(e[i], e[i + 1 :])
        cn = np.linalg.norm(c, axis=1)
        ok = cn > 1e-12
        if not np.any(ok):
            continue
        c = c[ok] / cn[ok, None]
        pr = p @ c.T
        best = min(best, float((pr.max(axis=0) - pr.min(axis=0)).min()))
    return best, True


def _flat_error(d: int, width: float, diam: float, threshold: float) -> FlatHullError:
    return FlatHullError(
        f"flat or near-flat hull: minimum width {width:.3g} is {width / diam:.3g} of the "
        f"diameter {diam:.6g} (must be >= {threshold / diam:.3g}; needs {d + 1} affinely "
        "independent points spanning a solid)",
        width,
        diam,
        threshold,
    )


# --------------------------------------------------------------------------- #
# public
# --------------------------------------------------------------------------- #


def convex_hull_faces(
    points: Any, tol: float = MERGE_TOL_REL, *, min_width: float = MIN_RELATIVE_WIDTH
) -> HullFaces:
    """Convex hull of ``points`` as strictly convex merged faces (see the module docstring).

    Parameters
    ----------
    points : array_like, shape (k, d), d in {2, 3}
        Finite points, m; duplicates, interior and near-coplanar points are
        allowed (they are not loop corners).
    tol : float, default :data:`MERGE_TOL_REL`
        Relative merge tolerance: ``tau = max(tol * D, 8 eps max|x|)`` with
        ``D`` the hull diameter.
    min_width : float, default :data:`MIN_RELATIVE_WIDTH`
        Smallest accepted ``minimum width / D``; the width must also be at
        least ``1000 tau``.

    Returns
    -------
    HullFaces
        Checked by :func:`check_hull_faces`.

    Raises
    ------
    ValueError
        Wrong shape, fewer than ``d + 1`` points, or a non-finite coordinate.
    FlatHullError
        (a ``ValueError``) The hull is flat, degenerate or thinner than the
        flatness rule.
    HullSelfCheckError
        The constructed faces failed the self-check.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise ValueError(f"points must have shape (k, 2) or (k, 3), got {pts.shape}")
    k, d = pts.shape
    if k < d + 1:
        raise ValueError(f"needs at least {d + 1} vertices")
    if not np.all(np.isfinite(pts)):
        raise ValueError("vertices must be finite")
    c = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    x = pts - c
    mag = float(np.abs(pts).max())
    hull = _qhull(x)
    verts = np.unique(hull.simplices)
    diam = _diameter(x[verts])
    tau = max(float(tol) * diam, ULP_FACTOR * _EPS * mag)
    threshold = max(float(min_width) * diam, WIDTH_OVER_TOL * tau)
    if d == 2:
        proj = x[verts] @ hull.equations[:, :2].T
        width = float((proj.max(axis=0) - proj.min(axis=0)).min())
    else:
        width, _ = _width_3d(hull, x, verts, diam, threshold)
    if not width >= threshold:
        raise _flat_error(d, width, diam, threshold)

    if d == 2:
        cyc = _dedupe(x, np.asarray(hull.vertices, dtype=np.int64), tau)  # CCW
        q = [(float(a), float(b)) for a, b in x[cyc]]
        loop2 = cyc[np.array(_clean_cycle(q, list(range(len(cyc))), tau), dtype=np.int64)]
        if len(loop2) < 3:  # pragma: no cover - excluded by the width rule
            raise _flat_error(d, width, diam, threshold)
        ends = np.roll(loop2, -1)
        e = x[ends] - x[loop2]
        normals = np.stack([e[:, 1], -e[:, 0]], axis=1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        raw_loops = [np.array([a, b], dtype=np.int64) for a, b in zip(loop2, ends, strict=True)]
    else:
        keep = _dedupe(x, verts, tau)
        simplices, equations, neighbors = hull.simplices, hull.equations, hull.neighbors
        if len(keep) < len(verts):
            h2 = _qhull(x[keep])
            simplices, equations, neighbors = keep[h2.simplices], h2.equations, h2.neighbors
        for _ in range(16):
            faces = _merge_3d(x, simplices, equations, neighbors, tau)
            if len(faces) < 4:
                raise HullSelfCheckError(f"only {len(faces)} faces left after merging")
            used = np.unique(np.concatenate([lp for _, lp in faces]))
            if len(used) == len(keep):
                break
            keep = used
            h2 = _qhull(x[keep])
            simplices, equations, neighbors = keep[h2.simplices], h2.equations, h2.neighbors
        normals = np.array([n for n, _ in faces], dtype=float).reshape(-1, 3)
        raw_loops = [lp for _, lp in faces]
    used = np.unique(np.concatenate(raw_loops))
    loops = tuple(np.searchsorted(used, lp).astype(np.int64) for lp in raw_loops)
    # the support values over all points: attained at qhull's vertices or coplanar points
    cand = pts[np.union1d(verts, np.asarray(hull.coplanar, dtype=np.int64).reshape(-1, 3)[:, 0])]
    step = max(1, (1 << 22) // len(cand))
    offsets = np.concatenate(
        [(cand @ normals[lo : lo + step].T).max(axis=0) for lo in range(0, len(normals), step)]
    )
    faces_out = HullFaces(normals, offsets, loops, pts[used].copy(), tau)
    check_hull_faces(faces_out, cand)
    return faces_out


#: Margin of :func:`certainly_solid`: the width lower bound must be this many
#: times an upper bound of the flatness threshold.
SCREEN_MARGIN = 4.0


def _seg_argext(vals: np.ndarray, owner: np.ndarray, starts: np.ndarray, top: bool) -> np.ndarray:
    """Per segment the first index of its maximum (``top``) or minimum of ``vals``."""
    red = np.maximum if top else np.minimum
    ext = red.reduceat(vals, starts)
    pos = np.where(vals == ext[owner], np.arange(vals.size), vals.size)
    return np.minimum.reduceat(pos, starts)


def certainly_solid(
    point_sets: list[np.ndarray],
    tol: float = MERGE_TOL_REL,
    *,
    min_width: float = MIN_RELATIVE_WIDTH,
) -> np.ndarray:
    """Which 3D point sets certainly pass the flatness rule of :func:`convex_hull_faces`.

    A vectorised screen over many point sets at once (the loader's, for big
    scenes), without qhull: ``True`` means that :func:`convex_hull_faces`
    would *not* raise :class:`FlatHullError` for this set; ``False`` means
    only "not settled here" (the full construction decides).

    Method: in the centred coordinates of :func:`convex_hull_faces`, four of
    the points span a tetrahedron ``T`` (``a``, ``b`` the extremes along the
    longest bounding-box axis, ``c`` the farthest from the line ``ab``,
    ``d`` the farthest from the plane ``abc``).  Since ``T`` lies in the hull,
    the hull's minimum width is at least ``T``'s, which is exactly

    .. math:: w_T = \\frac{|\\det(b - a, c - a, d - a)|}{C_{\\max}},

    ``C_max`` the largest of the norms of the four face cross products and of
    the three cross products of opposite edges (the minimum width of a
    polytope is attained along a facet normal or the cross product of two
    edges; for ``T`` those are the four heights and the three distances
    between opposite edge lines, each ``|det|`` over the cross product's
    norm).  The threshold is bounded above with the bounding-box diagonal
    ``L >= D``: ``t = max(min_width L', 1000 max(tol L', 8 eps M))``,
    ``L' = (1 + 1e-9) L``.  A set passes when ``w_T >= SCREEN_MARGIN t``
    (``4 t``) and ``C_max >= 1e-6 L^2`` (the determinant's rounding,
    ``~20 eps L^3``, is then below ``1e-8 L``, far below the margin).

    Parameters
    ----------
    point_sets : list of numpy.ndarray, each shape (k, 3)
    tol, min_width : float
        As in :func:`convex_hull_faces`.

    Returns
    -------
    numpy.ndarray of bool, shape (len(point_sets),)
    """
    m = len(point_sets)
    out = np.zeros(m, dtype=bool)
    sets = [np.asarray(p, dtype=float) for p in point_sets]
    good = [j for j, p in enumerate(sets) if p.ndim == 2 and p.shape[0] >= 4 and p.shape[1] == 3]
    if not good:
        return out
    lens = np.fromiter((sets[j].shape[0] for j in good), dtype=np.int64, count=len(good))
    pts = np.concatenate([sets[j] for j in good])
    starts = np.cumsum(lens) - lens
    owner = np.repeat(np.arange(len(good)), lens)
    with np.errstate(all="ignore"):
        lo = np.minimum.reduceat(pts, starts, axis=0)
        hi = np.maximum.reduceat(pts, starts, axis=0)
        x = pts - (0.5 * (lo + hi))[owner]
        mag = np.maximum.reduceat(np.abs(pts).max(axis=1), starts)
        ext = hi - lo
        diag = np.sqrt((ext * ext).sum(axis=1))
        dub = (1.0 + 1e-9) * diag
        tau = np.maximum(float(tol) * dub, ULP_FACTOR * _EPS * mag)
        thr = np.maximum(float(min_width) * dub, WIDTH_OVER_TOL * tau)
        rows = np.arange(pts.shape[0])
        along = x[rows, np.argmax(ext, axis=1)[owner]]
        ia = _seg_argext(along, owner, starts, top=False)
        ib = _seg_argext(along, owner, starts, top=True)
        xa, xb = x[ia], x[ib]
        u = xb - xa
        u /= np.sqrt((u * u).sum(axis=1))[:, None]
        w = x - xa[owner]
        wu = (w * u[owner]).sum(axis=1)
        ic = _seg_argext((w * w).sum(axis=1) - wu * wu, owner, starts, top=True)
        xc = x[ic]
        nrm = _cross(xb - xa, xc - xa)
        idd = _seg_argext(np.abs((w * nrm[owner]).sum(axis=1)), owner, starts, top=True)
        xd = x[idd]
        e1, e2, e3 = xb - xa, xc - xa, xd - xa
        det = np.abs((e1 * _cross(e2, e3)).sum(axis=1))
        crosses = [
            _cross(e1, e2),
            _cross(e2, e3),
            _cross(e3, e1),
            _cross(xc - xb, xd - xb),
            _cross(e1, xd - xc),
            _cross(e2, xd - xb),
            _cross(e3, xc - xb),
        ]
        cmax = np.max([np.sqrt((c * c).sum(axis=1)) for c in crosses], axis=0)
        width = det / cmax
        solid = (diag > 0.0) & (cmax >= 1e-6 * diag * diag) & (width >= SCREEN_MARGIN * thr)
        finite = np.logical_and.reduceat(np.isfinite(pts).all(axis=1), starts)
    out[np.array(good, dtype=np.int64)] = solid & finite & np.isfinite(width)
    return out


def check_hull_faces(h: HullFaces, points: np.ndarray | None = None) -> None:
    """Self-check of :class:`HullFaces`; raises :class:`HullSelfCheckError` on the first failure.

    Checks, with ``tau = h.tol`` and the rounding slack ``s = 64 eps max|x|``:

    * every normal is finite and of unit length;
    * 3D: every loop has at least 3 corners, turns strictly left at each one
      seen from outside, ``n . ((v1 - v0) x (v2 - v1)) > 0``, and its turning
      angles (edges projected on the face plane, as the kernels' inside test
      sees them) add up to ``2 pi`` (it winds once: a simple convex polygon);
      2D: every edge turns left into the next one;
    * every loop corner lies on or below its face's plane by at most
      ``4 tau + s``: ``-s <= b_f - n_f . v <= DEPTH_OVER_TOL tau + s``;
    * every input point lies inside every face's half-space up to ``s``.

    Parameters
    ----------
    h : HullFaces
    points : numpy.ndarray, shape (k, d), optional
        The input points (default: ``h.vertices``).

    Raises
    ------
    HullSelfCheckError
        Naming the face and the broken property.
    """
    v = np.asarray(h.vertices, dtype=float)
    pts = v if points is None else np.asarray(points, dtype=float)
    d = v.shape[1]
    nrm = np.asarray(h.normals, dtype=float).reshape(-1, d)
    off = np.asarray(h.offsets, dtype=float)
    mag = float(np.abs(pts).max()) if pts.size else 0.0
    slack = 64.0 * _EPS * max(mag, 1e-300)
    tau = float(h.tol)
    if len(h.loops) != len(nrm) or off.shape != (len(nrm),) or len(nrm) < d + 1:
        raise HullSelfCheckError(f"inconsistent faces: {len(nrm)} normals, {len(h.loops)} loops")
    if not (np.all(np.isfinite(nrm)) and np.all(np.isfinite(off))):
        raise HullSelfCheckError("a face normal or offset is not finite")
    if np.any(np.abs(np.linalg.norm(nrm, axis=1) - 1.0) > 1e-12):
        raise HullSelfCheckError("a face normal is not of unit length")
    loops = [np.asarray(lp, dtype=np.int64) for lp in h.loops]
    lens = np.fromiter(map(len, loops), dtype=np.int64, count=len(loops))
    if d == 3 and lens.min() < 3:
        raise HullSelfCheckError(f"face {int(np.argmin(lens))}: loop has {int(lens.min())} corners")
    if d == 2 and np.any(lens != 2):
        raise HullSelfCheckError("a 2D face must be one edge")
    cat = np.concatenate(loops)
    face = np.repeat(np.arange(len(loops)), lens)
    depth = off[face] - np.einsum("ij,ij->i", v[cat], nrm[face])
    bad = (depth < -slack) | (depth > DEPTH_OVER_TOL * tau + slack)
    if np.any(bad):
        f = int(face[np.argmax(bad)])
        raise HullSelfCheckError(
            f"face {f}: a corner lies {float(depth[face == f].max()):.3g} below its plane "
            f"(tolerance {DEPTH_OVER_TOL:g} x {tau:.3g})"
        )
    if d == 3:
        ends = np.cumsum(lens)
        starts = ends - lens
        nxt = np.arange(1, cat.size + 1)
        nxt[ends - 1] = starts
        e = v[cat[nxt]] - v[cat]  # edge leaving each corner
        e -= np.einsum("ij,ij->i", e, nrm[face])[:, None] * nrm[face]  # projected on the plane
        e2 = e[nxt]  # the next edge
        turn = np.einsum("ij,ij->i", _cross(e, e2), nrm[face])
        if not np.all(turn > 0.0):
            f = int(face[np.argmin(turn > 0.0)])
            raise HullSelfCheckError(f"face {f}: loop is not strictly convex")
        ang = np.add.reduceat(np.arctan2(turn, np.einsum("ij,ij->i", e, e2)), starts)
        if np.any(np.abs(ang - 2.0 * math.pi) > 1e-6):
            f = int(np.argmax(np.abs(ang - 2.0 * math.pi)))
            raise HullSelfCheckError(f"face {f}: loop does not wind once")
    else:
        succ = {int(lp[0]): int(lp[1]) for lp in loops}
        if len(succ) != len(loops):
            raise HullSelfCheckError("polygon edges do not form one cycle")
        for lp in loops:
            a, b = v[int(lp[0])], v[int(lp[1])]
            c = v[succ.get(int(lp[1]), int(lp[0]))]
            if _cross2(b[0] - a[0], b[1] - a[1], c[0] - b[0], c[1] - b[1]) <= 0.0:
                raise HullSelfCheckError("polygon is not strictly convex counter-clockwise")
    step = max(1, (1 << 22) // max(1, len(pts)))
    out = max(
        float((pts @ nrm[lo : lo + step].T - off[lo : lo + step]).max())
        for lo in range(0, len(nrm), step)
    )
    if out > slack:
        raise HullSelfCheckError(f"an input point lies {float(out):.3g} outside a face plane")


# --------------------------------------------------------------------------- #
# many small hulls at once (the first packing of a big scene)
# --------------------------------------------------------------------------- #

#: Groups of at least this many point sets of one shape go through the batch.
_BATCH_MIN = 16

#: Safety factor of the batch's decisions: a decision of :func:`convex_hull_faces`
#: is replayed only when its quantity is this far (relative to ``tau``) from the
#: threshold, so rounding-order differences cannot flip it; else the set falls back.
_BATCH_MARGIN = 4.0


def convex_hull_faces_many(point_sets: list[np.ndarray]) -> list[HullFaces]:
    """:func:`convex_hull_faces` of many 3D point sets, bit for bit, fast for small simplicial hulls.

    For point sets that already passed the flatness rule (the loader's
    :func:`certainly_solid` screen): the flatness test is therefore not
    repeated, and every result is *identical* (same normals, offsets, loops
    in the same order, vertices and ``tol``, bit for bit) to
    ``convex_hull_faces(points)``.

    Sets of 4 to :data:`_BATCH_MAX_POINTS` points are grouped by size and
    handled without qhull when they take the shortest route of
    :func:`convex_hull_faces`: every point is a hull vertex and in general
    position (no point within ``tau`` of another, none within a margin of the
    plane of any three others), so the hull is simplicial and its facets are
    exactly the triples of points with all other points strictly on one side
    (:func:`_facets_brute_force`, vectorised over the group: what qhull would
    find, there being no choice); no two facets merge, no facet is a sliver.
    Every decision of that route is replayed with a margin of
    :data:`_BATCH_MARGIN` ``tau`` (or a relative margin on the sort keys);
    every set not clearly on it, and every group smaller than
    :data:`_BATCH_MIN`, goes through :func:`convex_hull_faces` itself.  The
    float outputs are computed by the same elementwise operations as there
    (face normals from the cross products of the ascending corners, offsets
    by the same matrix product per set), so they agree bit for bit
    (``tests/test_hull_batch.py`` compares every field).

    Parameters
    ----------
    point_sets : list of numpy.ndarray, each shape (k, 3)

    Returns
    -------
    list of HullFaces, in the order of ``point_sets``

    Raises
    ------
    As :func:`convex_hull_faces` (from the sets that fall back to it).
    """
    out: list[HullFaces | None] = [None] * len(point_sets)
    by_size: dict[int, list[int]] = {}
    arrays = [np.asarray(p, dtype=float) for p in point_sets]
    for j, pts in enumerate(arrays):
        if pts.ndim == 2 and pts.shape[1] == 3 and 4 <= pts.shape[0] <= _BATCH_MAX_POINTS:
            by_size.setdefault(pts.shape[0], []).append(j)
        else:
            out[j] = convex_hull_faces(pts)
    for idx in by_size.values():
        done: list[HullFaces | None] = [None] * len(idx)
        if len(idx) >= _BATCH_MIN:
            pp = np.stack([arrays[j] for j in idx])
            done = []
            for lo in range(0, len(idx), _BATCH_CHUNK):  # chunks: the temporaries stay in cache
                done.extend(_batch_simplicial(pp[lo : lo + _BATCH_CHUNK]))
        for j, h in zip(idx, done, strict=True):
            out[j] = convex_hull_faces(arrays[j]) if h is None else h
    return out  # type: ignore[return-value]


#: Point sets per vectorised call (bounds the temporaries, ``~C(k, 3) k`` floats per set).
_BATCH_CHUNK = 1024

#: Largest point set handled by the batch (``C(k, 3)`` candidate facets each).
_BATCH_MAX_POINTS = 12


def _facets_brute_force(
    xx: np.ndarray, tau: np.ndarray, noise: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Facets of simplicial hulls in general position, for a group ``xx`` (N, k, 3).

    A triple ``i < j < l`` is a facet when every other point lies clearly on
    one side of its plane (signed distance beyond ``(0.5 + _BATCH_MARGIN) tau
    + noise``); a set is *clear* when no point lies within that margin of the
    plane of any triple, and it has the ``2k - 4`` facets of a simplicial
    polytope whose vertices are all its points.

    Returns
    -------
    clear : (N,) bool
    tri : (N, 2k - 4, 3) the facet triples of each set, ascending, in lexicographic
        order (meaningful only where ``clear``)
    cr : (N, 2k - 4, 3) outward cross products ``(x_j - x_i) x (x_l - x_i)``
    """
    n, k = xx.shape[0], xx.shape[1]
    comb = np.array(
        [(i, j, m) for i in range(k) for j in range(i + 1, k) for m in range(j + 1, k)],
        dtype=np.int64,
    )  # (C, 3), lexicographic
    a = xx[:, comb]  # (N, C, 3, 3)
    cr = _cross(
        (a[:, :, 1] - a[:, :, 0]).reshape(-1, 3), (a[:, :, 2] - a[:, :, 0]).reshape(-1, 3)
    ).reshape(n, -1, 3)
    ncr = np.sqrt((cr * cr).sum(axis=2))  # (N, C)
    with np.errstate(divide="ignore", invalid="ignore"):
        unit = cr / ncr[:, :, None]
        sd = np.matmul(xx, unit.transpose(0, 2, 1)).transpose(0, 2, 1)  # (N, C, k): u . x_m
        sd = sd - np.einsum("ncd,ncd->nc", unit, a[:, :, 0])[:, :, None]
    member = np.zeros((comb.shape[0], k), dtype=bool)
    member[np.arange(comb.shape[0])[:, None], comb] = True
    margin = ((0.5 + _BATCH_MARGIN) * tau + noise)[:, None, None]
    others = np.where(member[None], 0.0, sd)
    near = (np.abs(sd) <= margin) & ~member[None]
    below = ((others < -margin) | member[None]).all(axis=2)
    above = ((others > margin) | member[None]).all(axis=2)
    clear = np.isfinite(ncr).all(axis=1) & (ncr > 0.0).all(axis=1) & ~near.any(axis=(1, 2))
    facet = below | above
    nt = 2 * k - 4
    clear &= facet.sum(axis=1) == nt
    # every point a vertex of some facet
    cover = np.zeros((n, k), dtype=bool)
    for m in range(k):
        cover[:, m] = (facet & member[None, :, m]).any(axis=1)
    clear &= cover.all(axis=1)
    sel = np.argsort(~facet, axis=1, kind="stable")[:, :nt]  # the facets, in lexicographic order
    tri = comb[sel]  # (N, T, 3)
    crf = np.take_along_axis(cr, sel[:, :, None], axis=1)
    flip = np.take_along_axis(above, sel, axis=1)  # all points above: outward is -cr
    crf = np.where(flip[:, :, None], -crf, crf)
    return clear, tri, crf


def _batch_simplicial(pp: np.ndarray) -> list[HullFaces | None]:
    """The shortest route of :func:`convex_hull_faces` for a group (N, k, 3); ``None``: fall back."""
    n, k = pp.shape[0], pp.shape[1]
    rows = np.arange(n)[:, None, None]
    with np.errstate(all="ignore"):
        finite = np.isfinite(pp).all(axis=(1, 2))
        xx = pp - 0.5 * (pp.min(axis=1) + pp.max(axis=1))[:, None, :]  # as there
        mag = np.abs(pp).max(axis=(1, 2))
        # _diameter (all pairs, as _pairwise_max) and tau
        d2 = ((xx[:, :, None, :] - xx[:, None, :, :]) ** 2).sum(axis=3)  # (N, k, k)
        diam = np.sqrt(d2.max(axis=(1, 2)))
        tau = np.maximum(MERGE_TOL_REL * diam, ULP_FACTOR * _EPS * mag)
        mt = _BATCH_MARGIN * tau
        noise = 64.0 * _EPS * mag  # rounding of a product n . x
        ok = finite & (diam > 0.0) & np.isfinite(tau)
        # _dedupe: no pair within tau
        iu = np.triu_indices(k, 1)
        ok &= d2[:, iu[0], iu[1]].min(axis=1) > mt**2
        clear, ss, cr = _facets_brute_force(xx, tau, noise)
    ok &= clear
    t = ss.shape[1]
    area = np.sqrt((cr * cr).sum(axis=2))
    nrm = cr / np.where(area > 0.0, area, 1.0)[:, :, None]
    off = np.einsum("ntd,ntd->nt", nrm, xx[np.arange(n)[:, None], ss[:, :, 0]])
    # _group_dense: no triangle may join another: for every pair (s, t) a vertex of t is
    # clearly more than tau / 2 off the plane of s, or the normals clearly point apart
    dev = np.abs(off[:, :, None] - np.matmul(nrm, xx.transpose(0, 2, 1)))  # (N, T, k)
    far = dev > (0.5 * tau + mt + noise)[:, None, None]
    far_t = np.take_along_axis(
        far[:, :, None, :], np.broadcast_to(ss.reshape(n, 1, 1, 3 * t), (n, t, 1, 3 * t)), axis=3
    ).reshape(n, t, t, 3)  # far_t[n, s, t', j] = far[n, s, ss[n, t', j]]
    dots = np.matmul(nrm, nrm.transpose(0, 2, 1))
    sep = far_t.any(axis=3) | (dots < -1e-6)
    sep[:, np.arange(t), np.arange(t)] = True
    ok &= sep.all(axis=(1, 2))
    # _merge_3d with one triangle per face: nf = (0.0 + cr) normalised (bincount), cr the
    # outward cross product of the ascending corners
    wn = 0.0 + cr
    with np.errstate(all="ignore"):  # degenerate sets (not ok) may divide by 0
        nf = wn / np.linalg.norm(wn, axis=2, keepdims=True)
    sv = ss  # ascending already: np.unique's (face, vertex) order
    v3 = xx[rows, sv]  # (N, T, 3, 3)
    h = np.einsum("ntjd,ntd->ntj", v3, nf)
    ok &= (h.max(axis=2) - h.min(axis=2)).max(axis=1) < tau / _BATCH_MARGIN
    # _plane_bases and the projected coordinates, as there
    u, w = _plane_bases(nf.reshape(-1, 3))
    rel = v3 - v3[:, :, :1]
    qu = np.einsum("ntjd,ntd->ntj", rel, u.reshape(n, t, 3))
    qw = np.einsum("ntjd,ntd->ntj", rel, w.reshape(n, t, 3))
    # _chain of three points: the one with the smallest qu first, then counter-clockwise;
    # the qu clearly apart (else the sort would depend on rounding or on qw), no sliver
    scale = np.maximum(np.abs(qu).max(axis=2), np.abs(qw).max(axis=2))
    gap = (1e-9 * scale + mt[:, None])[:, :, None]
    du = np.abs(qu - np.roll(qu, 1, axis=2))
    ok &= (du > gap).all(axis=(1, 2))
    first = np.argmin(qu, axis=2)
    nxt, lst = (first + 1) % 3, (first + 2) % 3

    def at(q: np.ndarray, i: np.ndarray) -> np.ndarray:
        return np.take_along_axis(q, i[..., None], axis=2)[..., 0]

    bu, bw = at(qu, nxt) - at(qu, first), at(qw, nxt) - at(qw, first)
    cu, cw = at(qu, lst) - at(qu, first), at(qw, lst) - at(qw, first)
    cr = bu * cw - bw * cu  # twice the signed area in the face plane
    e2 = np.stack(
        [d2[rows[:, :, 0], sv[:, :, i], sv[:, :, j]] for i, j in ((0, 1), (1, 2), (0, 2))]
    )
    lmax = np.sqrt(e2.max(axis=0))
    ok &= (np.sqrt(e2.min(axis=0)) > mt[:, None]).all(axis=1)
    ok &= (np.abs(cr) > 2.0 * mt[:, None] * lmax).all(axis=1)
    ccw = cr > 0.0
    second, third = np.where(ccw, nxt, lst), np.where(ccw, lst, nxt)
    loops = np.stack([at(sv, first), at(sv, second), at(sv, third)], axis=2)  # (N, T, 3)
    # check_hull_faces, replayed: unit normals, each loop turns left about its normal
    ok &= (np.abs(np.linalg.norm(nf, axis=2) - 1.0) <= 1e-13).all(axis=1)
    lv = xx[rows, loops]
    turn = np.einsum(
        "ntd,ntd->nt",
        _cross(
            (lv[:, :, 1] - lv[:, :, 0]).reshape(-1, 3), (lv[:, :, 2] - lv[:, :, 1]).reshape(-1, 3)
        ).reshape(n, t, 3),
        nf,
    )
    ok &= (turn > 0.0).all(axis=1)
    res: list[HullFaces | None] = [None] * n
    sel = np.flatnonzero(ok)
    if not sel.size:
        return res
    normals = nf[sel].copy()
    cand = pp[sel].copy()
    # the offsets: the same product per set as convex_hull_faces (one block there)
    prod = np.stack([cand[r] @ normals[r].T for r in range(sel.size)])  # (M, k, T)
    offsets = prod.max(axis=1)
    # the rest of check_hull_faces: corners on their planes (within 4 tau), all points inside
    slack = 64.0 * _EPS * np.maximum(mag[sel], 1e-300)
    lp = loops[sel]
    corner = cand[np.arange(sel.size)[:, None, None], lp]  # (M, T, 3, 3)
    depth = offsets[:, :, None] - np.einsum("mtjd,mtd->mtj", corner, normals)
    inside = (prod - offsets[:, None, :]).max(axis=(1, 2)) <= slack
    good = (
        inside
        & (depth.min(axis=(1, 2)) >= -slack / _BATCH_MARGIN)
        & (depth.max(axis=(1, 2)) <= (DEPTH_OVER_TOL * tau[sel] + slack) / _BATCH_MARGIN)
    )
    for r in np.flatnonzero(good).tolist():
        res[int(sel[r])] = HullFaces(
            normals[r], offsets[r], tuple(lp[r]), cand[r], float(tau[sel[r]])
        )
    return res
