"""Compiled tree storage and primitives shared by every sampling planner.

Everything that runs per iteration is ``numba.njit(cache=True)``; Python only
allocates, grows and packs.  Planners follow one pattern:

1. **Storage** — :class:`Tree` owns preallocated arrays (a
   :class:`TreeArrays` named tuple, passed as one argument to compiled code):

   ========== ============== ===============================================
   field      shape / dtype  meaning
   ========== ============== ===============================================
   pos        (cap, d) f8    node positions (m)
   parent     (cap,) i8      parent index, ``-1`` for the root
   cost       (cap,) f8      cost-to-come: path length from the root (m)
   time       (cap,) f8      arrival time ``cost / speed`` (s); 0 when static
   first_child, next_sibling  (cap,) i8   child lists (for cost propagation)
   in_grid    (cap,) bool    node is indexed by the nearest-neighbour grid
   cell_next  (cap,) i8      next node in the same grid cell (``-1`` ends)
   grid_head  (cells,) i8    first node of each grid cell
   glo, ginv  (d,) f8        grid origin and inverse cell size (1/m)
   gres, gstride (d,) i8     cells per axis and flat-index strides
   meta       (4,) i8        ``[n, n_in_grid, cap, visited]``
   ========== ============== ===============================================

   Compiled code never allocates nodes beyond ``cap``: before every chunk the
   planner calls :meth:`Tree.reserve` with the most nodes the chunk can add;
   it doubles the capacity (and rebuilds the grid for the new size) when
   needed.

2. **Primitives** (compiled, take ``tr: TreeArrays``): :func:`add_node`,
   :func:`nearest`, :func:`near`, :func:`steer`, :func:`set_parent`,
   :func:`propagate`, :func:`subtree_size`, :func:`path_to`, :func:`dist`.

3. **Nearest neighbour** — a uniform bucket grid over the sampling box,
   maintained incrementally (O(1) insertion).  The grid has about ``cap / 2``
   cells (rebuilt when the capacity doubles), so a cell holds O(1) nodes.  A
   query visits shells of cells of growing Chebyshev radius around the query
   cell and stops as soon as the best distance is at most the distance to the
   unvisited region (exact, not approximate).  When the visited cells
   outnumber the nodes (a young tree, or a query far from the tree) it falls
   back to a linear scan, so one query costs O(min(n, cells visited)).

4. **Time budget** — numba cannot read the clock, so the compiled loop runs
   in chunks of K iterations (:class:`ChunkClock` picks K so a chunk takes
   about 2 ms, capped by the remaining budget) and returns to Python, which
   checks :func:`time.perf_counter` against the budget.  All state lives in
   the arrays between chunks.

5. **Randomness** — :class:`RandomStream` pre-draws uniforms from the
   planner's :class:`numpy.random.Generator` in Python, one row of ``m``
   numbers per iteration.  A chunk reads rows from the cursor and reports how
   many it used; unused rows stay for the next chunk.  Row ``i`` is always the
   ``i``-th row of the stream, whatever the chunk sizes, so the same seed gives
   the same iterations (and the same path for ``stop="first"``).

Example (the skeleton of a planner)::

    tree = Tree(dim, lo, hi)
    tree.add_root(start)
    stream = RandomStream(rng, dim + 2)
    clock = ChunkClock(budget)
    while not clock.expired():
        k = clock.next_chunk()
        tree.reserve(k + 1)
        u = stream.block(k)
        used, done = my_compiled_chunk(tree.arrays, u, k, ...)
        stream.consume(used)
        clock.record(used)
        if done:
            break
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np
from numba import njit

#: Indices into :attr:`TreeArrays.meta`.
META_N, META_NGRID, META_CAP, META_VISITED = 0, 1, 2, 3


class TreeArrays(NamedTuple):
    """The arrays of a tree, as passed to compiled code (see module docstring)."""

    pos: np.ndarray
    parent: np.ndarray
    cost: np.ndarray
    time: np.ndarray
    first_child: np.ndarray
    next_sibling: np.ndarray
    in_grid: np.ndarray
    cell_next: np.ndarray
    grid_head: np.ndarray
    glo: np.ndarray
    ginv: np.ndarray
    gres: np.ndarray
    gstride: np.ndarray
    meta: np.ndarray


# ----------------------------------------------------------------------------
# compiled primitives
# ----------------------------------------------------------------------------


@njit(cache=True, inline="always")
def dist(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance ``|a - b|`` (m) of two (d,) vectors."""
    s = 0.0
    for i in range(a.shape[0]):
        e = a[i] - b[i]
        s += e * e
    return math.sqrt(s)


@njit(cache=True)
def steer(a: np.ndarray, b: np.ndarray, step: float, out: np.ndarray) -> float:
    """Move from ``a`` towards ``b`` by at most ``step``.

    ``out = a + min(1, step / |b - a|) (b - a)``.

    Parameters
    ----------
    a, b : ndarray, shape (d,)
    step : float
        Maximum edge length (m), > 0.
    out : ndarray, shape (d,)
        Written with the new point (may not alias ``a``).

    Returns
    -------
    float
        ``|out - a|`` (m): ``min(step, |b - a|)``.
    """
    d = dist(a, b)
    if d <= step:
        for i in range(a.shape[0]):
            out[i] = b[i]
        return d
    s = step / d
    for i in range(a.shape[0]):
        out[i] = a[i] + s * (b[i] - a[i])
    return step


@njit(cache=True, inline="always")
def _cell_of(tr: TreeArrays, p: np.ndarray) -> int:
    c = 0
    for i in range(p.shape[0]):
        k = math.floor((p[i] - tr.glo[i]) * tr.ginv[i])
        if k < 0:
            k = 0
        elif k >= tr.gres[i]:
            k = tr.gres[i] - 1
        c += k * tr.gstride[i]
    return c


@njit(cache=True)
def _grid_insert(tr: TreeArrays, i: int) -> None:
    c = _cell_of(tr, tr.pos[i])
    tr.cell_next[i] = tr.grid_head[c]
    tr.grid_head[c] = i
    tr.in_grid[i] = True
    tr.meta[META_NGRID] += 1


@njit(cache=True)
def rebuild_grid(tr: TreeArrays) -> None:
    """Re-index every node flagged ``in_grid`` (after the grid was resized)."""
    tr.grid_head[:] = -1
    n = tr.meta[META_N]
    tr.meta[META_NGRID] = 0
    for i in range(n):
        if tr.in_grid[i]:
            _grid_insert(tr, i)


@njit(cache=True)
def add_node(
    tr: TreeArrays, p: np.ndarray, parent: int, cost: float, t: float, index: bool = True
) -> int:
    """Append a node and return its index.

    Parameters
    ----------
    tr : TreeArrays
    p : ndarray, shape (d,)
        Position (m).
    parent : int
        Parent index, ``-1`` for a root.
    cost : float
        Cost-to-come (m).
    t : float
        Arrival time (s).
    index : bool
        Insert into the nearest-neighbour grid.  ``False`` keeps the node out
        of :func:`nearest` / :func:`near` (e.g. the goal node, which must stay
        a leaf).

    Notes
    -----
    Precondition: ``meta[META_N] < meta[META_CAP]`` (the caller reserved room);
    violating it is an index error in compiled code, so reserve first.
    """
    i = tr.meta[META_N]
    for k in range(p.shape[0]):
        tr.pos[i, k] = p[k]
    tr.parent[i] = parent
    tr.cost[i] = cost
    tr.time[i] = t
    tr.first_child[i] = -1
    tr.next_sibling[i] = -1
    tr.in_grid[i] = False
    tr.cell_next[i] = -1
    if parent >= 0:
        tr.next_sibling[i] = tr.first_child[parent]
        tr.first_child[parent] = i
    tr.meta[META_N] = i + 1
    if index:
        _grid_insert(tr, i)
    return i


@njit(cache=True)
def set_parent(tr: TreeArrays, i: int, new_parent: int) -> None:
    """Re-attach node ``i`` under ``new_parent`` (child lists updated).

    Costs are not touched: set ``tr.cost[i]`` / ``tr.time[i]`` and call
    :func:`propagate` afterwards.  O(number of children of the old parent).
    """
    old = tr.parent[i]
    if old == new_parent:
        return
    if old >= 0:
        c = tr.first_child[old]
        if c == i:
            tr.first_child[old] = tr.next_sibling[i]
        else:
            while c >= 0:
                nxt = tr.next_sibling[c]
                if nxt == i:
                    tr.next_sibling[c] = tr.next_sibling[i]
                    break
                c = nxt
    tr.parent[i] = new_parent
    tr.next_sibling[i] = -1
    if new_parent >= 0:
        tr.next_sibling[i] = tr.first_child[new_parent]
        tr.first_child[new_parent] = i


@njit(cache=True)
def propagate(tr: TreeArrays, i: int, speed: float, stack: np.ndarray) -> int:
    """Recompute cost and time of every descendant of ``i`` from its own.

    ``cost[c] = cost[parent[c]] + |pos[c] - pos[parent[c]]|`` and
    ``time[c] = cost[c] / speed`` (0 when ``speed`` is infinite), depth-first.

    Parameters
    ----------
    stack : ndarray, shape (>= n,), int64
        Work space.

    Returns
    -------
    int
        Number of descendants updated.
    """
    top = 0
    count = 0
    c = tr.first_child[i]
    while c >= 0:
        stack[top] = c
        top += 1
        c = tr.next_sibling[c]
    while top > 0:
        top -= 1
        c = stack[top]
        p = tr.parent[c]
        tr.cost[c] = tr.cost[p] + dist(tr.pos[c], tr.pos[p])
        tr.time[c] = tr.cost[c] / speed if math.isfinite(speed) else 0.0
        count += 1
        g = tr.first_child[c]
        while g >= 0:
            stack[top] = g
            top += 1
            g = tr.next_sibling[g]
    return count


@njit(cache=True)
def subtree_size(tr: TreeArrays, i: int, limit: int, stack: np.ndarray) -> int:
    """Number of descendants of ``i`` (excluding ``i``), counting up to ``limit``."""
    top = 0
    count = 0
    c = tr.first_child[i]
    while c >= 0:
        stack[top] = c
        top += 1
        c = tr.next_sibling[c]
    while top > 0 and count < limit:
        top -= 1
        c = stack[top]
        count += 1
        g = tr.first_child[c]
        while g >= 0:
            stack[top] = g
            top += 1
            g = tr.next_sibling[g]
    return count


@njit(cache=True)
def _linear_nearest(tr: TreeArrays, q: np.ndarray) -> int:
    best = -1
    bd = np.inf
    n = tr.meta[META_N]
    d = q.shape[0]
    for i in range(n):
        if not tr.in_grid[i]:
            continue
        s = 0.0
        for k in range(d):
            e = tr.pos[i, k] - q[k]
            s += e * e
        if s < bd:
            bd = s
            best = i
    tr.meta[META_VISITED] += n
    return best


@njit(cache=True, inline="always")
def _scan_cell(tr: TreeArrays, c: int, q: np.ndarray, best: int, bd: float) -> tuple[int, float]:
    d = q.shape[0]
    i = tr.grid_head[c]
    while i >= 0:
        s = 0.0
        for k in range(d):
            e = tr.pos[i, k] - q[k]
            s += e * e
        if s < bd:
            bd = s
            best = i
        i = tr.cell_next[i]
    return best, bd


@njit(cache=True)
def nearest(tr: TreeArrays, q: np.ndarray) -> int:
    """Index of the grid-indexed node nearest to ``q`` (exact), ``-1`` if none.

    Shell search over the bucket grid with an exact stopping rule, falling
    back to a linear scan once more cells than nodes would be visited.
    """
    ng = tr.meta[META_NGRID]
    if ng == 0:
        return -1
    d = q.shape[0]
    if ng <= 32:
        return _linear_nearest(tr, q)
    ci = np.empty(3, np.int64)
    res = np.ones(3, np.int64)
    stride = np.zeros(3, np.int64)
    cs = np.ones(3)
    for i in range(d):
        k = math.floor((q[i] - tr.glo[i]) * tr.ginv[i])
        k = min(max(k, 0), tr.gres[i] - 1)
        ci[i] = k
        res[i] = tr.gres[i]
        stride[i] = tr.gstride[i]
        cs[i] = 1.0 / tr.ginv[i]
    if d == 2:
        ci[2] = 0
    best = -1
    bd = np.inf
    visited = 0
    maxshell = 0
    for i in range(d):
        maxshell = max(maxshell, ci[i], res[i] - 1 - ci[i])
    for k in range(maxshell + 1):
        lo0, hi0 = ci[0] - k, ci[0] + k
        lo1, hi1 = ci[1] - k, ci[1] + k
        lo2, hi2 = ci[2] - k, ci[2] + k
        if d == 2:
            lo2 = 0
            hi2 = 0
        # enumerate the cells of Chebyshev distance exactly k, clipped to the grid
        for a in range(max(lo0, 0), min(hi0, res[0] - 1) + 1):
            face_a = a == lo0 or a == hi0
            for b in range(max(lo1, 0), min(hi1, res[1] - 1) + 1):
                face_b = face_a or b == lo1 or b == hi1
                if d == 2:
                    if face_b:
                        best, bd = _scan_cell(tr, a * stride[0] + b * stride[1], q, best, bd)
                        visited += 1
                    continue
                if face_b:
                    for c in range(max(lo2, 0), min(hi2, res[2] - 1) + 1):
                        best, bd = _scan_cell(
                            tr, a * stride[0] + b * stride[1] + c * stride[2], q, best, bd
                        )
                        visited += 1
                else:
                    if lo2 >= 0:
                        best, bd = _scan_cell(
                            tr, a * stride[0] + b * stride[1] + lo2 * stride[2], q, best, bd
                        )
                        visited += 1
                    if hi2 <= res[2] - 1 and hi2 != lo2:
                        best, bd = _scan_cell(
                            tr, a * stride[0] + b * stride[1] + hi2 * stride[2], q, best, bd
                        )
                        visited += 1
        # distance from q to the unvisited region (cells beyond shell k)
        bound = np.inf
        for i in range(d):
            lo_i = ci[i] - k
            hi_i = ci[i] + k
            if lo_i > 0:
                bound = min(bound, q[i] - (tr.glo[i] + lo_i * cs[i]))
            if hi_i < res[i] - 1:
                bound = min(bound, tr.glo[i] + (hi_i + 1) * cs[i] - q[i])
        if best >= 0 and bd <= bound * bound:
            break
        if visited > ng:
            tr.meta[META_VISITED] += visited
            return _linear_nearest(tr, q)
    tr.meta[META_VISITED] += visited
    return best


@njit(cache=True)
def near(tr: TreeArrays, q: np.ndarray, r: float, out: np.ndarray) -> int:
    """Grid-indexed nodes within distance ``r`` of ``q`` (``|p - q| <= r``).

    Parameters
    ----------
    out : ndarray, shape (>= n,), int64
        Receives the indices (unordered).

    Returns
    -------
    int
        How many were written to ``out``.
    """
    d = q.shape[0]
    ng = tr.meta[META_NGRID]
    r2 = r * r
    m = 0
    lo = np.zeros(3, np.int64)
    hi = np.zeros(3, np.int64)
    cells = 1
    for i in range(d):
        a = math.floor((q[i] - r - tr.glo[i]) * tr.ginv[i])
        b = math.floor((q[i] + r - tr.glo[i]) * tr.ginv[i])
        lo[i] = min(max(a, 0), tr.gres[i] - 1)
        hi[i] = min(max(b, 0), tr.gres[i] - 1)
        cells *= hi[i] - lo[i] + 1
    if cells > ng:
        n = tr.meta[META_N]
        for i in range(n):
            if tr.in_grid[i]:
                s = 0.0
                for k in range(d):
                    e = tr.pos[i, k] - q[k]
                    s += e * e
                if s <= r2:
                    out[m] = i
                    m += 1
        tr.meta[META_VISITED] += n
        return m
    if d == 2:
        lo[2] = 0
        hi[2] = 0
    s0, s1 = tr.gstride[0], tr.gstride[1]
    s2 = tr.gstride[2] if d == 3 else 0
    for a in range(lo[0], hi[0] + 1):
        for b in range(lo[1], hi[1] + 1):
            for c in range(lo[2], hi[2] + 1):
                j = tr.grid_head[a * s0 + b * s1 + c * s2]
                while j >= 0:
                    s = 0.0
                    for k in range(d):
                        e = tr.pos[j, k] - q[k]
                        s += e * e
                    if s <= r2:
                        out[m] = j
                        m += 1
                    j = tr.cell_next[j]
    tr.meta[META_VISITED] += cells
    return m


@njit(cache=True)
def path_to(tr: TreeArrays, i: int) -> np.ndarray:
    """Positions from the root to node ``i``, shape (k, d)."""
    k = 0
    j = i
    while j >= 0:
        k += 1
        j = tr.parent[j]
    d = tr.pos.shape[1]
    out = np.empty((k, d))
    j = i
    for r in range(k - 1, -1, -1):
        for c in range(d):
            out[r, c] = tr.pos[j, c]
        j = tr.parent[j]
    return out


@njit(cache=True)
def _copy_into(src: TreeArrays, dst: TreeArrays) -> None:
    n = src.meta[META_N]
    dst.pos[:n] = src.pos[:n]
    dst.parent[:n] = src.parent[:n]
    dst.cost[:n] = src.cost[:n]
    dst.time[:n] = src.time[:n]
    dst.first_child[:n] = src.first_child[:n]
    dst.next_sibling[:n] = src.next_sibling[:n]
    dst.in_grid[:n] = src.in_grid[:n]
    dst.meta[META_N] = n
    dst.meta[META_VISITED] = src.meta[META_VISITED]
    rebuild_grid(dst)


# ----------------------------------------------------------------------------
# Python side: allocation, growth, randomness, time budget
# ----------------------------------------------------------------------------


def _allocate(dim: int, cap: int, lo: np.ndarray, hi: np.ndarray) -> TreeArrays:
    ext = np.maximum(np.asarray(hi, float) - np.asarray(lo, float), 1e-12)
    target = max(1, cap // 2)
    h = (float(np.prod(ext)) / target) ** (1.0 / dim)
    gres = np.maximum(1, np.floor(ext / h)).astype(np.int64)
    # keep the product near the target even for very thin boxes
    while int(np.prod(gres)) > 2 * target:
        gres = np.maximum(1, gres // 2)
    gstride = np.zeros(3, np.int64)
    gs = np.ones(3, np.int64)
    gs[:dim] = gres
    gstride[2] = 1 if dim == 3 else 0
    if dim == 3:
        gstride[1] = gs[2]
        gstride[0] = gs[1] * gs[2]
    else:
        gstride[1] = 1
        gstride[0] = gs[1]
    ncell = int(np.prod(gres))
    meta = np.zeros(4, np.int64)
    meta[META_CAP] = cap
    return TreeArrays(
        pos=np.zeros((cap, dim)),
        parent=np.full(cap, -1, np.int64),
        cost=np.zeros(cap),
        time=np.zeros(cap),
        first_child=np.full(cap, -1, np.int64),
        next_sibling=np.full(cap, -1, np.int64),
        in_grid=np.zeros(cap, np.bool_),
        cell_next=np.full(cap, -1, np.int64),
        grid_head=np.full(ncell, -1, np.int64),
        glo=np.array(lo, float),
        ginv=(gres / ext).astype(float),
        gres=np.concatenate([gres, np.ones(3 - dim, np.int64)]) if dim < 3 else gres.copy(),
        gstride=gstride,
        meta=meta,
    )


class Tree:
    """A growable tree over the sampling box ``[lo, hi]``.

    Parameters
    ----------
    dim : int
        2 or 3.
    lo, hi : array_like, shape (d,)
        Sampling box (m); the nearest-neighbour grid covers it (points outside
        are clamped to the border cells, which stays exact).
    cap : int
        Initial capacity (nodes); doubles on demand in :meth:`reserve`.
    max_nodes : int or None
        Hard capacity limit; :meth:`reserve` never grows beyond it.

    Attributes
    ----------
    arrays : TreeArrays
        Pass this to compiled code.  It is replaced when the tree grows, so
        re-read it after :meth:`reserve`.
    work : ndarray, shape (cap,), int64
        Scratch space of capacity size (neighbour lists, DFS stacks).
    work2 : ndarray, shape (cap,), int64
        A second scratch array.
    """

    def __init__(
        self,
        dim: int,
        lo: np.ndarray,
        hi: np.ndarray,
        cap: int = 1024,
        max_nodes: int | None = None,
    ) -> None:
        if dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {dim}")
        self.dim = int(dim)
        self.lo = np.array(lo, dtype=float)
        self.hi = np.array(hi, dtype=float)
        self.max_nodes = None if max_nodes is None else int(max_nodes)
        cap = max(16, int(cap))
        if self.max_nodes is not None:
            cap = min(cap, self.max_nodes)
        self.arrays = _allocate(self.dim, cap, self.lo, self.hi)
        self.work = np.zeros(cap, np.int64)
        self.work2 = np.zeros(cap, np.int64)

    @property
    def n(self) -> int:
        """Number of nodes."""
        return int(self.arrays.meta[META_N])

    @property
    def cap(self) -> int:
        """Current capacity."""
        return int(self.arrays.meta[META_CAP])

    @property
    def room(self) -> int:
        """Nodes that can still be added without growing."""
        return self.cap - self.n

    def add_root(self, p: np.ndarray, t: float = 0.0) -> int:
        """Add a root node (parent ``-1``, cost 0) and return its index."""
        self.reserve(1)
        return int(
            add_node(self.arrays, np.ascontiguousarray(p, dtype=float), -1, 0.0, float(t), True)
        )

    def reserve(self, extra: int) -> int:
        """Make room for ``extra`` more nodes, doubling the capacity as needed.

        Returns the room available afterwards, which is less than ``extra``
        only when ``max_nodes`` caps the growth.
        """
        need = self.n + int(extra)
        if need > self.cap and (self.max_nodes is None or self.cap < self.max_nodes):
            cap = self.cap
            while cap < need:
                cap *= 2
            if self.max_nodes is not None:
                cap = min(cap, self.max_nodes)
            new = _allocate(self.dim, cap, self.lo, self.hi)
            _copy_into(self.arrays, new)
            self.arrays = new
            self.work = np.zeros(cap, np.int64)
            self.work2 = np.zeros(cap, np.int64)
        return self.room

    def path_to(self, i: int) -> np.ndarray:
        """Waypoints from the root to node ``i``, shape (k, d) (m)."""
        return path_to(self.arrays, int(i))

    def nbytes(self) -> int:
        """Bytes held by the tree arrays and scratch space."""
        return int(sum(a.nbytes for a in self.arrays) + self.work.nbytes + self.work2.nbytes)


class RandomStream:
    """Uniform [0, 1) numbers from a Generator, ``m`` per iteration, in blocks.

    Row ``i`` of the stream is the same whatever the block sizes requested,
    which keeps planners deterministic under the adaptive chunking of
    :class:`ChunkClock`.

    Parameters
    ----------
    rng : numpy.random.Generator
    m : int
        Numbers per iteration (columns).
    """

    def __init__(self, rng: np.random.Generator, m: int) -> None:
        self.rng = rng
        self.m = int(m)
        self._buf = np.zeros((0, self.m))
        self._pos = 0

    def block(self, k: int) -> np.ndarray:
        """The next ``k`` unused rows, shape (k, m), C-contiguous."""
        have = self._buf.shape[0] - self._pos
        if have < k:
            fresh = self.rng.random((k - have, self.m))
            self._buf = np.concatenate([self._buf[self._pos :], fresh])
            self._pos = 0
        return np.ascontiguousarray(self._buf[self._pos : self._pos + k])

    def consume(self, used: int) -> None:
        """Mark the first ``used`` rows of the last block as spent."""
        self._pos += int(used)


class ChunkClock:
    """Wall-clock budget for chunked compiled loops.

    Parameters
    ----------
    budget : float
        Seconds, counted from construction (create it after warm-up so JIT
        compilation is not charged).
    target : float
        Desired duration of one chunk (s); the chunk size K adapts to the
        measured time per iteration and never exceeds what fits in the
        remaining budget (at least ``kmin`` iterations).
    """

    def __init__(
        self, budget: float, target: float = 0.002, kmin: int = 8, kmax: int = 65536
    ) -> None:
        self.t0 = time.perf_counter()
        self.deadline = self.t0 + float(budget)
        self.target = float(target)
        self.kmin = int(kmin)
        self.kmax = int(kmax)
        self.iterations = 0
        self._per_iter = 2e-5
        self._last = self.t0

    def now(self) -> float:
        """Seconds since the start."""
        return time.perf_counter() - self.t0

    def expired(self) -> bool:
        """True when the budget is spent."""
        return time.perf_counter() >= self.deadline

    def next_chunk(self) -> int:
        """Iterations to run in the next chunk."""
        self._last = time.perf_counter()
        remaining = max(self.deadline - self._last, 0.0)
        k = min(self.target, remaining) / max(self._per_iter, 1e-9)
        return int(min(max(k, self.kmin), self.kmax))

    def record(self, used: int) -> float:
        """Account a finished chunk of ``used`` iterations; return its end time (s)."""
        t = time.perf_counter()
        if used > 0:
            per = (t - self._last) / used
            self._per_iter = 0.5 * self._per_iter + 0.5 * per
        self.iterations += int(used)
        return t - self.t0
