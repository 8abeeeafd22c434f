"""Broad phase of the reference distances: bounding balls in k-d trees (numpy + scipy only).

The independent distances of :mod:`trajopt.world.reference` are exact but
cost one numpy pass per obstacle.  :class:`ReferenceIndex` decides, for a
batch of query *elements* -- points, or short segments given by a centre
and a reach --, which obstacles can matter, so that the exact distance is
evaluated only there.  It shares nothing with the compiled kernels of
:mod:`trajopt.world.kernels` (no numba, no packed arrays): the certificate
and the scene loader use it so that one bug in the kernels' broad phase or
preprocessing cannot fool them.

Bounding balls
--------------
Every obstacle ``O`` gets a ball ``B(c, rho) ⊇ O`` from its own definition
(:func:`bounding_balls`): the ball itself for a sphere or circle,
``rho = hypot(r, (z1 - z0) / 2)`` around the axis midpoint for a
cylinder, the half diagonal ``|size| / 2`` for a box or rectangle (any
orientation), and ``max_k |v_k - c|`` around the box centre of the *raw*
vertices for a polyhedron or polygon (their hull is the obstacle).  The
radius is widened by ``1e-9 rho + 64 ulp(|c|)`` against rounding.  Since
``phi_O(y) >= |y - c| - rho`` for every point ``y``,

.. math:: \\phi_O(y, t) \\ge |x - (c + v t)| - \\rho - r
          \\quad \\text{for } |y - x| \\le r,

and a moving obstacle (velocity ``v``) over a time span ``[t_a, t_b]`` is
bounded by the distance from ``x`` to the segment its centre sweeps:
``lb = min_{t in [t_a, t_b]} |x - c - v t| - rho - r``
(:meth:`ReferenceIndex.candidates`).  That is the lower bound every pair
returned carries, and every pair *not* returned has ``lb >= threshold``.

Trees
-----
Static balls are grouped by radius (radii within a factor 2 in one group)
and each group gets a :class:`scipy.spatial.cKDTree` over its centres
(built on first use; scipy is imported only then); a query of radius
``threshold + r + rho_max(group)`` returns a superset of the pairs,
filtered by the exact ``lb`` above.  Moving obstacles are swept: the query
elements are cut into time windows (sorted by time, at most
:data:`MAX_WINDOWS`, each about ``median rho / max |v|`` long), and per
window each moving obstacle's swept ball -- centre at the window's mid
time, radius grown by ``|v| (T1 - T0) / 2`` -- goes into the trees.  A
group of at most :data:`BRUTE` balls, or a query of at most
:data:`BRUTE_PAIRS` point-ball pairs or :data:`BRUTE_POINTS` points (the
loader's start and goal), is searched by brute force in chunks instead.  Memory is linear in elements
+ obstacles + pairs returned; no element x obstacle array is formed.

Exact distances (:meth:`ReferenceIndex.nearest`, :meth:`~ReferenceIndex.global_min`,
:meth:`~ReferenceIndex.capped`) first take, per point, the exact distance
to the obstacle of nearest centre in every radius group as an upper bound
``U``, then evaluate :func:`~trajopt.world.reference.signed_distance`
exactly on every pair whose ball bound is at most ``U`` (one call per
obstacle): the result is the brute-force minimum, ties going to the lowest
index as in :func:`~trajopt.world.reference.min_signed_distance`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from trajopt.world.obstacles import Box, Cylinder, Obstacle, Polyhedron, Sphere
from trajopt.world.reference import signed_distance

if TYPE_CHECKING:  # pragma: no cover
    from scipy.spatial import cKDTree

__all__ = [
    "BRUTE",
    "BRUTE_PAIRS",
    "BRUTE_POINTS",
    "MAX_WINDOWS",
    "ReferenceIndex",
    "bounding_balls",
]

#: Ball sets up to this size are searched by brute force instead of a k-d tree.
BRUTE = 32
#: At most this many time windows for moving obstacles per query.
MAX_WINDOWS = 64
#: Brute force (no tree) when points x balls of a radius group is at most this ...
BRUTE_PAIRS = 1 << 16
#: ... or the query has at most this many points (the loader's start and goal).
BRUTE_POINTS = 8
#: Elements per tree query (bounds the temporary lists).
_CHUNK = 1 << 15
#: Point-ball distances formed at once by the brute force (bounds its temporary memory).
_BLOCK = 1 << 18
_EPS = float(np.finfo(float).eps)


def bounding_balls(obstacles: Sequence[Obstacle]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Balls ``B(c_j, rho_j)`` containing each obstacle at ``t = 0``, and the velocities.

    Parameters
    ----------
    obstacles : sequence of Obstacle, all of one dimension d

    Returns
    -------
    centers : numpy.ndarray, shape (n, d)
    radii : numpy.ndarray, shape (n,)
        Widened by ``1e-9 rho + 64 ulp(max |c|)`` against rounding.
    velocities : numpy.ndarray, shape (n, d)
        Zero for static obstacles.
    """
    n = len(obstacles)
    d = obstacles[0].dim if n else 3
    centers = np.empty((n, d))
    radii = np.empty(n)
    velocities = np.zeros((n, d))
    by_kind: dict[type, list[int]] = {}
    for j, ob in enumerate(obstacles):
        by_kind.setdefault(type(ob), []).append(j)
    for cls, ids in by_kind.items():
        obs = [obstacles[j] for j in ids]
        if issubclass(cls, Sphere):  # also Circle
            centers[ids] = [ob.center for ob in obs]
            radii[ids] = [ob.radius for ob in obs]
        elif issubclass(cls, Cylinder):
            z = np.array([ob.z for ob in obs], dtype=float).reshape(-1, 2)
            hz = 0.5 * (z[:, 1] - z[:, 0])
            centers[ids, :2] = [ob.center for ob in obs]
            centers[ids, 2] = z[:, 0] + hz
            radii[ids] = np.hypot([ob.radius for ob in obs], hz)
        elif issubclass(cls, Box):  # also Rectangle: the half diagonal, any orientation
            centers[ids] = [ob.center for ob in obs]
            radii[ids] = 0.5 * np.linalg.norm(np.array([ob.size for ob in obs], float), axis=1)
        elif issubclass(cls, Polyhedron):  # also Polygon: the hull of the raw points, all at once
            sets = [np.asarray(cast(Polyhedron, ob).points, dtype=np.float64) for ob in obs]
            lens = np.fromiter(map(len, sets), dtype=np.int64, count=len(sets))
            pts = np.concatenate(sets)
            starts = np.cumsum(lens) - lens
            c = 0.5 * (np.minimum.reduceat(pts, starts) + np.maximum.reduceat(pts, starts))
            dev = ((pts - np.repeat(c, lens, axis=0)) ** 2).sum(axis=1)
            centers[ids] = c
            radii[ids] = np.sqrt(np.maximum.reduceat(dev, starts))
        else:
            for j, ob in zip(ids, obs, strict=True):
                if isinstance(ob, Polyhedron):  # also Polygon: the hull of the raw points
                    pts = np.asarray(ob.points, dtype=float)
                    c = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
                    rho = float(np.sqrt(((pts - c) ** 2).sum(axis=1).max()))
                else:  # pragma: no cover - any other kind: the ball around its box
                    lo, hi = ob.aabb(0.0)
                    c, rho = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))
                centers[j], radii[j] = c, rho
    for j, ob in enumerate(obstacles):
        if ob.velocity is not None:
            velocities[j] = ob.velocity
    if n:
        radii += 1e-9 * radii + 64.0 * _EPS * np.abs(centers).max(axis=1)
    return centers, radii, velocities


class _BallSet:
    """Balls ``B(c_j, rho_j)``: which could come within ``r_i`` of point ``x_i``.

    Balls are grouped by radius (factor 2); a group is searched by brute force
    (chunked) when ``points x balls <= BRUTE_PAIRS``, the query has at most
    ``BRUTE_POINTS`` points or the group at most :data:`BRUTE` balls, else by a
    k-d tree built on first use.
    """

    def __init__(self, centers: np.ndarray, radii: np.ndarray, ids: np.ndarray) -> None:
        self.centers, self.radii, self.ids = centers, radii, ids
        self.groups: list[tuple[np.ndarray, float]] = []
        self._trees: dict[int, cKDTree] = {}
        if ids.size == 0:
            return
        if ids.size <= BRUTE:
            self.groups.append((np.arange(ids.size), float(radii.max())))
            return
        positive = radii[radii > 0.0]
        smallest = float(positive.min()) if positive.size else 1.0
        key = np.floor(np.log2(np.maximum(radii, smallest)))
        for k in np.unique(key):
            members = np.flatnonzero(key == k)
            self.groups.append((members, float(radii[members].max())))

    def _tree(self, g: int) -> cKDTree | None:
        members = self.groups[g][0]
        if members.size <= BRUTE:
            return None
        if g not in self._trees:
            from scipy.spatial import cKDTree

            self._trees[g] = cKDTree(self.centers[members])
        return self._trees[g]

    def _brute(self, n: int, members: np.ndarray) -> bool:
        return members.size <= BRUTE or n <= BRUTE_POINTS or n * members.size <= BRUTE_PAIRS

    def query(self, x: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pairs ``(i, j)`` (j a position in this set) with ``|x_i - c_j| <= r_i + rho_max(group)``.

        A superset of the pairs with ``|x_i - c_j| - rho_j <= r_i``.
        """
        out_i, out_j = [], []
        n = x.shape[0]
        for g, (members, rmax) in enumerate(self.groups):
            reach = r + rmax
            if self._brute(n, members):
                step = max(1, _BLOCK // members.size)
                c = self.centers[members]
                for a in range(0, n, step):
                    gap = np.linalg.norm(x[a : a + step, None, :] - c[None], axis=2)
                    ii, jj = np.nonzero(gap <= reach[a : a + step, None])
                    out_i.append(ii + a)
                    out_j.append(members[jj])
                continue
            tree = self._tree(g)
            assert tree is not None
            for a in range(0, n, _CHUNK):
                lists = tree.query_ball_point(x[a : a + _CHUNK], reach[a : a + _CHUNK])
                lens = np.fromiter(map(len, lists), dtype=np.int64, count=len(lists))
                total = int(lens.sum())
                if not total:
                    continue
                flat = np.fromiter(itertools.chain.from_iterable(lists), np.int64, count=total)
                out_i.append(np.repeat(np.arange(a, a + len(lists)), lens))
                out_j.append(members[flat])
        if not out_i:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return np.concatenate(out_i), np.concatenate(out_j)

    def nearest(self, x: np.ndarray) -> np.ndarray:
        """Per point and radius group, the ball with the nearest centre: shape (n, groups)."""
        cols = []
        n = x.shape[0]
        for g, (members, _) in enumerate(self.groups):
            if self._brute(n, members):
                best = np.empty(n, np.int64)
                step = max(1, _BLOCK // members.size)
                c = self.centers[members]
                for a in range(0, n, step):
                    gap = np.linalg.norm(x[a : a + step, None, :] - c[None], axis=2)
                    best[a : a + step] = members[np.argmin(gap, axis=1)]
                cols.append(best)
            else:
                tree = self._tree(g)
                assert tree is not None
                _, k = tree.query(x, k=1)
                cols.append(members[k])
        return np.stack(cols, axis=1) if cols else np.zeros((n, 0), np.int64)


class ReferenceIndex:
    """Broad phase over the bounding balls of a set of obstacles (see the module docstring).

    Parameters
    ----------
    obstacles : sequence of Obstacle
        All of one dimension.

    Notes
    -----
    Times ``None`` mean ``t = 0`` for every element (moving obstacles at
    their initial position), as in :func:`trajopt.world.reference.signed_distance`.
    """

    def __init__(self, obstacles: Sequence[Obstacle]) -> None:
        self.obstacles = tuple(obstacles)
        self.centers, self.radii, self.velocities = bounding_balls(self.obstacles)
        self.speed = np.linalg.norm(self.velocities, axis=1) if self.obstacles else np.zeros(0)
        self.moving = np.flatnonzero(self.speed > 0.0)
        self.static = np.flatnonzero(self.speed == 0.0)
        self._static_set: _BallSet | None = None

    def __len__(self) -> int:
        return len(self.obstacles)

    def subset(self, ids: np.ndarray) -> ReferenceIndex:
        """The index of ``obstacles[ids]`` (positions renumbered ``0 .. len(ids) - 1``)."""
        out = object.__new__(ReferenceIndex)
        out.obstacles = tuple(self.obstacles[int(j)] for j in ids)
        out.centers, out.radii = self.centers[ids], self.radii[ids]
        out.velocities, out.speed = self.velocities[ids], self.speed[ids]
        out.moving = np.flatnonzero(out.speed > 0.0)
        out.static = np.flatnonzero(out.speed == 0.0)
        out._static_set = None
        return out

    # -- pairs ------------------------------------------------------------------------------
    def _static(self) -> _BallSet:
        if self._static_set is None:
            s = self.static if self.moving.size else np.arange(len(self))
            self._static_set = _BallSet(self.centers[s], self.radii[s], s)
        return self._static_set

    def _windows(
        self, ta: np.ndarray | None, tb: np.ndarray | None, n: int
    ) -> Iterator[tuple[np.ndarray, _BallSet | None]]:
        """``(element indices, ball set of the moving obstacles swept over their window)``.

        Without moving obstacles (or without times) one window holds every
        element and no moving set: the static set covers every obstacle at ``t = 0``.
        """
        if not self.moving.size:
            yield np.arange(n), None
            return
        if ta is None or tb is None:
            m = self.moving
            yield np.arange(n), _BallSet(self.centers[m], self.radii[m], m)
            return
        order = np.argsort(ta, kind="stable")
        t0, t1 = float(ta.min()), float(tb.max())
        vmax = float(self.speed[self.moving].max())
        size = float(np.median(self.radii[self.moving]))
        width = max(size / vmax if vmax > 0 else math.inf, (t1 - t0) / MAX_WINDOWS)
        if not math.isfinite(width) or width <= 0.0:
            key = np.zeros(n, np.int64)
        else:
            key = np.minimum(np.floor((ta[order] - t0) / width), MAX_WINDOWS - 1).astype(np.int64)
        cuts = np.flatnonzero(np.diff(key)) + 1
        m = self.moving
        for grp in np.split(order, cuts):
            lo, hi = float(ta[grp].min()), float(tb[grp].max())
            mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
            c = self.centers[m] + mid * self.velocities[m]
            rho = self.radii[m] + half * self.speed[m] * (1.0 + 1e-9)
            yield grp, _BallSet(c, rho, m)

    def _lower(
        self,
        x: np.ndarray,
        reach: np.ndarray,
        ta: np.ndarray | None,
        tb: np.ndarray | None,
        i: np.ndarray,
        j: np.ndarray,
    ) -> np.ndarray:
        """Exact ball bound ``lb_ij`` of the module docstring for the pairs ``(i, j)``."""
        c = self.centers[j]
        if ta is None or tb is None or not self.moving.size:
            gap = np.linalg.norm(x[i] - c, axis=1)
        else:
            v = self.velocities[j]
            a = c + ta[i, None] * v
            e = (tb[i] - ta[i])[:, None] * v
            len2 = np.einsum("ij,ij->i", e, e)
            u = np.clip(np.einsum("ij,ij->i", x[i] - a, e) / np.where(len2 > 0.0, len2, 1.0), 0, 1)
            gap = np.linalg.norm(x[i] - a - u[:, None] * e, axis=1)
        slack = 64.0 * _EPS * np.maximum(np.abs(x[i]).max(axis=1), np.abs(c).max(axis=1))
        return gap - slack - self.radii[j] - reach[i]

    def candidates(
        self,
        x: np.ndarray,
        threshold: float | np.ndarray,
        *,
        reach: float | np.ndarray = 0.0,
        ta: np.ndarray | None = None,
        tb: np.ndarray | None = None,
        inclusive: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every pair (element, obstacle) whose ball bound is below ``threshold``.

        Parameters
        ----------
        x : numpy.ndarray, shape (n, d)
            Element centres (m).
        threshold : float or numpy.ndarray, shape (n,)
            Pairs with ``lb < threshold`` (``<=`` when ``inclusive``) are returned.
        reach : float or numpy.ndarray, shape (n,)
            Every point of element i is within ``reach_i`` of ``x_i`` (m).
        ta, tb : numpy.ndarray, shape (n,), optional
            Time span of each element (s); ``None``: ``t = 0``.
        inclusive : bool

        Returns
        -------
        elements, obstacles : numpy.ndarray of int64, shape (k,)
            Sorted by obstacle, then element.
        lower : numpy.ndarray, shape (k,)
            ``lb`` of each pair: ``phi_j >= lb`` over element i and its time span.
        """
        x = np.asarray(x, dtype=float)
        n = x.shape[0]
        thr = np.broadcast_to(np.asarray(threshold, dtype=float), (n,))
        rch = np.broadcast_to(np.asarray(reach, dtype=float), (n,))
        if tb is None:
            tb = ta
        out_i, out_j = [], []
        if n == 0 or not len(self):
            z = np.zeros(0, np.int64)
            return z, z, np.zeros(0)
        static = self._static()
        for grp, moving in self._windows(ta, tb, n):
            r = thr[grp] + rch[grp]
            for ball_set in (static, moving):
                if ball_set is None or not ball_set.ids.size:
                    continue
                ii, jj = ball_set.query(x[grp], r)
                out_i.append(grp[ii])
                out_j.append(ball_set.ids[jj])
        i = np.concatenate(out_i) if out_i else np.zeros(0, np.int64)
        j = np.concatenate(out_j) if out_j else np.zeros(0, np.int64)
        lb = self._lower(x, rch, ta, tb, i, j)
        keep = lb <= thr[i] if inclusive else lb < thr[i]
        i, j, lb = i[keep], j[keep], lb[keep]
        order = np.lexsort((i, j))
        return i[order], j[order], lb[order]

    # -- exact distances --------------------------------------------------------------------
    def evaluate(
        self, x: np.ndarray, t: np.ndarray | None, i: np.ndarray, j: np.ndarray
    ) -> np.ndarray:
        """Exact signed distances of the pairs ``(i, j)`` (sorted by ``j``): one call per obstacle."""
        out = np.empty(i.size)
        if not i.size:
            return out
        cuts = np.flatnonzero(np.diff(j)) + 1
        for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, i.size], strict=True):
            rows = i[lo:hi]
            tt: Any = 0.0 if t is None else t[rows]
            out[lo:hi] = signed_distance(self.obstacles[int(j[lo])], x[rows], tt)
        return out

    def _upper(self, x: np.ndarray, t: np.ndarray | None) -> np.ndarray:
        """Per point an upper bound of ``min_j phi_j``: exact phi of the obstacles of nearest centre."""
        n = x.shape[0]
        best = np.full(n, np.inf)
        static = self._static()
        for grp, moving in self._windows(t, t, n):
            for ball_set in (static, moving):
                if ball_set is None or not ball_set.ids.size:
                    continue
                near = ball_set.ids[ball_set.nearest(x[grp])]  # (len(grp), groups)
                ii = np.repeat(grp, near.shape[1])
                jj = near.ravel()
                order = np.argsort(jj, kind="stable")
                ii, jj = ii[order], jj[order]
                vals = self.evaluate(x, t, ii, jj)
                np.minimum.at(best, ii, vals)
        return best

    def nearest(
        self, x: np.ndarray, t: np.ndarray | float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Exact ``min_j phi_j(x_i, t_i)`` per point and the obstacle attaining it.

        The same values as :func:`trajopt.world.reference.min_signed_distance`
        (ties go to the lowest index), at the cost of the obstacles near each
        point only.

        Returns
        -------
        values : numpy.ndarray, shape (n,)
            ``+inf`` without obstacles.
        index : numpy.ndarray of int64, shape (n,)
            ``-1`` without obstacles.
        """
        x = np.atleast_2d(np.asarray(x, dtype=float))
        n = x.shape[0]
        tt = None if t is None else np.broadcast_to(np.asarray(t, dtype=float), (n,))
        values = np.full(n, np.inf)
        index = np.full(n, -1, dtype=np.int64)
        if not len(self) or n == 0:
            return values, index
        upper = self._upper(x, tt)
        i, j, _ = self.candidates(x, upper, ta=tt, inclusive=True)
        vals = self.evaluate(x, tt, i, j)
        # lowest obstacle index on a tie: pairs are sorted by obstacle, keep the first minimum
        order = np.lexsort((j, vals, i))
        first = np.r_[True, np.diff(i[order]) != 0]
        sel = order[first]
        values[i[sel]] = vals[sel]
        index[i[sel]] = j[sel]
        return values, index

    def global_min(self, x: np.ndarray, t: np.ndarray | None = None) -> tuple[float, int, int]:
        """Smallest signed distance over all points and obstacles: ``(value, point, obstacle)``.

        ``(inf, 0, -1)`` without obstacles.
        """
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if not len(self) or x.shape[0] == 0:
            return math.inf, 0, -1
        upper = float(self._upper(x, t).min())
        i, j, _ = self.candidates(x, upper, ta=t, inclusive=True)
        vals = self.evaluate(x, t, i, j)
        k = int(np.argmin(vals))
        return float(vals[k]), int(i[k]), int(j[k])

    def capped(
        self, x: np.ndarray, t: np.ndarray | None, cap: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per point ``psi <= phi`` (min over obstacles), exact wherever ``psi < cap``.

        ``psi = min(cap, exact phi over the obstacles whose ball bound is below cap)``:
        every other obstacle is at least ``cap`` away.

        Returns
        -------
        values : numpy.ndarray, shape (n,)
        obstacle : numpy.ndarray of int64, shape (n,)
            The obstacle attaining ``values`` where it is below ``cap``, else -1.
        """
        x = np.atleast_2d(np.asarray(x, dtype=float))
        n = x.shape[0]
        values = np.full(n, float(cap))
        which = np.full(n, -1, dtype=np.int64)
        i, j, _ = self.candidates(x, cap, ta=t)
        vals = self.evaluate(x, t, i, j)
        order = np.lexsort((j, vals, i))
        first = np.r_[True, np.diff(i[order]) != 0] if order.size else np.zeros(0, bool)
        sel = order[first]
        better = vals[sel] < values[i[sel]]
        values[i[sel][better]] = vals[sel][better]
        which[i[sel][better]] = j[sel][better]
        return values, which
