"""Compiled tree storage and primitives shared by every sampling planner.

Everything that runs per iteration is compiled with numba (``nopython``,
cached on disk); Python only allocates, grows and packs.  Planners follow one pattern:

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
   it doubles the capacity (and rebuilds the grid for the new size, in
   numpy: :func:`index_grid`) when needed.

2. **Primitives** (take ``tr: TreeArrays``): :func:`add_node`,
   :func:`nearest`, :func:`near`, :func:`steer`, :func:`set_parent`,
   :func:`propagate`, :func:`subtree_size`, :func:`write_path`,
   :func:`dist`, :func:`rand_uniform`.  Each planner has **one compiled entry
   point**, its chunk, which also adds the roots and writes the solution
   path; Python calls no other compiled code during a solve (so a run
   compiles, or loads from numba's cache, one function per planner).
   :func:`nearest`, :func:`append_node`, :func:`grid_insert`, :func:`dist`,
   :func:`steer` and :func:`rand_uniform` are compiled functions of their own (shared by every planner); the other
   primitives are inlined into their callers at numba IR level
   (``inline="always"``: a separately compiled function has its callees'
   code emitted again inside it, which costs compile time), see
   :mod:`trajopt.world.kernels`.

3. **Nearest neighbour** — a uniform bucket grid over the sampling box,
   maintained incrementally (O(1) insertion).  The grid has about ``cap / 2``
   cells (rebuilt when the capacity doubles), so a cell holds O(1) nodes.  A
   query visits shells of cells of growing Chebyshev radius around the query
   cell and stops as soon as the best distance is at most the distance to the
   unvisited region (exact, not approximate).  When the visited cells
   outnumber the nodes (a young tree, or a query far from the tree) it falls
   back to a linear scan, so one query costs O(min(n, cells visited)).

4. **Time budget** — numba cannot read the clock, so the compiled loop runs
   in chunks of K iterations and returns to Python, which checks
   :func:`time.perf_counter` against the budget (:class:`ChunkClock`).  The
   first chunk is :data:`FIRST_CHUNK` iterations (fewer when the budget is
   tiny), enough for most queries to be solved in one compiled call; later
   chunks are sized from the measured time per iteration to take about 2 ms,
   capped by the remaining budget.  All state lives in arrays between chunks.
   The clock starts when the planner function starts (tree allocation, path
   extraction and every chunk are charged); :meth:`ChunkClock.paused`
   excludes the one-off JIT compilation / cache load (:func:`needs_warmup`:
   a first chunk call with nothing to do, before the clock resumes).

5. **Randomness** — the compiled loops draw their uniforms themselves from a
   xoshiro256** generator (:func:`rand_uniform`) whose 256-bit state is a
   ``uint64`` array of 4 seeded from the planner's
   :class:`numpy.random.Generator` (:func:`rng_state`).  The state lives in
   that array between chunks and every draw advances it, so the sequence of
   draws does not depend on the chunk sizes: the same seed gives the same
   iterations (and the same path for ``stop="first"``).

6. **No reference counting** — every compiled primitive here (and the
   planners' loops) is compiled with ``_nrt=False`` and allocates nothing
   (scratch vectors come from :func:`stack_vec`, a stack array of at most 3
   floats).  With numba's reference counting every use of a field of
   :class:`TreeArrays` or of the checker's ``data`` tuple in a called function
   costs atomic increments and decrements, which cost more than the
   arithmetic of a query (see :mod:`trajopt.world.kernels`).

Example (the skeleton of a planner)::

    clock = ChunkClock(budget)               # the solve starts here
    cold = needs_warmup(my_compiled_chunk)
    if cold:
        clock.pause()                        # JIT / cache load, not charged
    tree = Tree(dim, lo, hi)
    tree.add_root(start)
    rs = rng_state(rng)
    if cold:
        my_compiled_chunk(tree.arrays, rs, -1, ...)   # compiles, runs nothing
        clock.resume()
    while not clock.expired():
        k = clock.next_chunk()
        tree.reserve(k + 1)
        used, done = my_compiled_chunk(tree.arrays, rs, k, ...)
        clock.record(used)
        if done:
            break
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, NamedTuple

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

from sampling.seeding import SeededStream
from trajopt.world import numba_boot

numba_boot.ensure()  # before any of this module's functions can compile

#: Indices into :attr:`TreeArrays.meta`.
META_N, META_NGRID, META_CAP, META_VISITED = 0, 1, 2, 3

#: Iterations of the first compiled chunk of a run (see :class:`ChunkClock`).
FIRST_CHUNK = 512

#: Trees with at most this many grid-indexed nodes are searched linearly (measured
#: crossover with the grid search at the initial capacity of 1024: about 100 nodes).
LINEAR_NEAREST = 96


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
# compiled helpers: stack scratch, random numbers
# ----------------------------------------------------------------------------


@intrinsic
def stack_vec(typingctx: Any, n: Any) -> Any:
    """A float64 array of length ``n <= 3`` in the calling function's stack frame.

    No heap allocation and no reference counting, so loops compiled with
    ``_nrt=False`` can have scratch vectors.  The array must not outlive the
    calling function (do not return it or store it).
    """
    arrty = types.Array(types.float64, 1, "C")

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        ptr = cgutils.alloca_once(builder, context.get_value_type(types.float64), size=3)
        ary = make_array(arrty)(context, builder)
        itemsize = context.get_constant(types.intp, 8)
        populate_array(
            ary,
            data=ptr,
            shape=cgutils.pack_array(builder, [args[0]]),
            strides=cgutils.pack_array(builder, [itemsize]),
            itemsize=itemsize,
            meminfo=None,
        )
        return ary._getvalue()

    return arrty(types.intp), codegen


#: A compiled kernel: its own (cached) machine code, linked into its callers.
_kernel = njit(cache=True, _nrt=False)
#: A primitive inlined into its callers at numba IR level (no compilation of its
#: own; a compiled caller re-emits the code of every kernel it calls, so each
#: dispatcher boundary costs compile time).  Called from Python, it compiles
#: like any ``njit`` function, without numba's on-disk cache (only tests do
#: that; a cached dispatcher costs about twice as much to create at import).
_inline = njit(_nrt=False, inline="always")
# Loops over coordinates in the compiled code of ``sampling`` run to
# ``min(x.shape[0], 3)``, as in :mod:`trajopt.world.kernels`: a trip count LLVM can
# bound (the dimension is 2 or 3) is unrolled fully, not into an 8-way body plus
# remainder, which keeps the machine code (and its compile time) small.

_U7, _U9, _U5 = np.uint64(7), np.uint64(9), np.uint64(5)
_U11, _U17, _U45, _U64 = np.uint64(11), np.uint64(17), np.uint64(45), np.uint64(64)


@_inline
def _rotl(x: np.uint64, k: np.uint64) -> np.uint64:
    return (x << k) | (x >> (_U64 - k))


@_inline
def rand_u64(s: np.ndarray) -> np.uint64:
    """Next 64-bit output of xoshiro256** (Blackman & Vigna 2018); advances ``s``.

    Parameters
    ----------
    s : ndarray, shape (4,), uint64
        Generator state (not all zero), see :func:`rng_state`.
    """
    s0 = s[0]
    s1 = s[1]
    s2 = s[2]
    s3 = s[3]
    r = _rotl(s1 * _U5, _U7) * _U9
    t = s1 << _U17
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, _U45)
    s[0] = s0
    s[1] = s1
    s[2] = s2
    s[3] = s3
    return r


@_kernel
def rand_uniform(s: np.ndarray) -> float:
    """A uniform double in [0, 1) (53 random bits); advances the state ``s``."""
    return float(rand_u64(s) >> _U11) * (1.0 / 9007199254740992.0)


def rng_state(rng: np.random.Generator | SeededStream) -> np.ndarray:
    """A xoshiro256** state (uint64 array of 4) drawn from ``rng``.

    A :class:`sampling.seeding.SeededStream` (what :func:`sampling.plan`
    passes) gives SplitMix64 words of its seed; a numpy ``Generator`` four
    ``random_raw`` words.

    The planners' compiled loops draw from it with :func:`rand_uniform`;
    the same ``rng`` state gives the same stream.
    """
    if isinstance(rng, SeededStream):  # sampling.plan's seed: no numpy Generator needed
        s = rng.words(4)
    else:
        s = rng.bit_generator.random_raw(4)  # a fresh uint64 array
    if not s.any():  # the one state xoshiro cannot leave
        s[0] = 1
    return s


# ----------------------------------------------------------------------------
# compiled primitives
# ----------------------------------------------------------------------------


@_kernel
def dist(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance ``|a - b|`` (m) of two (d,) vectors."""
    s = 0.0
    for i in range(min(a.shape[0], 3)):
        e = a[i] - b[i]
        s += e * e
    return math.sqrt(s)


@_kernel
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
        for i in range(min(a.shape[0], 3)):
            out[i] = b[i]
        return d
    s = step / d
    for i in range(min(a.shape[0], 3)):
        out[i] = a[i] + s * (b[i] - a[i])
    return step


@_inline
def _cell_of(tr: TreeArrays, p: np.ndarray) -> int:
    c = 0
    for i in range(min(p.shape[0], 3)):
        k = math.floor((p[i] - tr.glo[i]) * tr.ginv[i])
        if k < 0:
            k = 0
        elif k >= tr.gres[i]:
            k = tr.gres[i] - 1
        c += k * tr.gstride[i]
    return c


@_kernel
def grid_insert(tr: TreeArrays, i: int) -> None:
    """Insert node ``i`` at the head of its nearest-neighbour grid cell."""
    c = _cell_of(tr, tr.pos[i])
    tr.cell_next[i] = tr.grid_head[c]
    tr.grid_head[c] = i
    tr.in_grid[i] = True
    tr.meta[META_NGRID] += 1


@_inline
def rebuild_grid(tr: TreeArrays) -> None:
    """Re-index every node flagged ``in_grid`` (after the grid was resized)."""
    for c in range(tr.grid_head.shape[0]):
        tr.grid_head[c] = -1
    n = tr.meta[META_N]
    tr.meta[META_NGRID] = 0
    for i in range(n):
        if tr.in_grid[i]:
            grid_insert(tr, i)


@_inline
def reset_nb(tr: TreeArrays) -> None:
    """Empty the tree in compiled code, keeping its arrays (what :meth:`Tree.reset` does).

    Only the grid cells that hold a node are cleared while the tree is small
    (a full clear of ``grid_head`` touches every cell: kilobytes a repeated
    easy query need not bring into the cache).
    """
    n = tr.meta[META_N]
    if 8 * tr.meta[META_NGRID] < tr.grid_head.shape[0]:
        for i in range(n):
            if tr.in_grid[i]:
                tr.grid_head[_cell_of(tr, tr.pos[i])] = -1
    else:
        for c in range(tr.grid_head.shape[0]):
            tr.grid_head[c] = -1
    tr.meta[META_N] = 0
    tr.meta[META_NGRID] = 0
    tr.meta[META_VISITED] = 0


@_inline
def seed_state_nb(seed: int, s: np.ndarray) -> None:
    """Set the xoshiro256** state ``s`` (uint64, 4) to SplitMix64 of ``seed`` (0 <= seed < 2**63).

    The words of :func:`sampling.seeding.splitmix64_words` (``x += 0x9E3779B97F4A7C15;
    z = (x ^ x >> 30) * 0xBF58476D1CE4E5B9; z = (z ^ z >> 27) * 0x94D049BB133111EB;
    z ^ z >> 31``), as :func:`rng_state` takes them from a fresh
    :class:`sampling.seeding.SeededStream` (all-zero words become ``s[0] = 1``).
    """
    x = np.uint64(seed)
    nz = False
    for i in range(4):
        x = x + np.uint64(0x9E3779B97F4A7C15)
        z = x
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
        s[i] = z
        if z != np.uint64(0):
            nz = True
    if not nz:
        s[0] = np.uint64(1)


@_kernel
def append_node(tr: TreeArrays, p: np.ndarray, parent: int, cost: float, t: float) -> int:
    """Append a node, not indexed in the grid, and return its index (see :func:`add_node`).

    ``parent`` must not be a literal constant at a compiled call site (one
    specialisation: pass ``np.int64(-1)``, not ``-1``).
    """
    i = tr.meta[META_N]
    for k in range(min(p.shape[0], 3)):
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
    return i


@_inline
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
        Parent index, ``-1`` for a root (at a compiled call site ``np.int64(-1)``:
        a literal constant would compile :func:`append_node` once more).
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
    i = append_node(tr, p, parent, cost, t)
    if index:
        grid_insert(tr, i)
    return i


@_inline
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


@_inline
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


@_inline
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


@_inline
def _linear_nearest(tr: TreeArrays, q: np.ndarray) -> int:
    best = -1
    bd = np.inf
    n = tr.meta[META_N]
    d = min(q.shape[0], 3)
    pos = tr.pos
    in_grid = tr.in_grid
    for i in range(n):
        if not in_grid[i]:
            continue
        s = 0.0
        for k in range(d):
            e = pos[i, k] - q[k]
            s += e * e
        if s < bd:
            bd = s
            best = i
    tr.meta[META_VISITED] += n
    return best


@_inline
def _scan_cell(tr: TreeArrays, c: int, q: np.ndarray, best: int, bd: float) -> tuple[int, float]:
    d = min(q.shape[0], 3)
    i = tr.grid_head[c]
    while i >= 0:
        s = 0.0
        for k in range(d):
            e = tr.pos[i, k] - q[k]
            s += e * e
        if s < bd or (s == bd and i < best):  # ties: the lowest index, as the linear scan
            bd = s
            best = i
        i = tr.cell_next[i]
    return best, bd


@_kernel
def nearest(tr: TreeArrays, q: np.ndarray) -> int:
    """Index of the grid-indexed node nearest to ``q`` (exact), ``-1`` if none.

    Shell search over the bucket grid with an exact stopping rule, falling
    back to a linear scan for small trees (at most :data:`LINEAR_NEAREST`
    indexed nodes) and once more cells than nodes would be visited.  (Each
    of the two scans has one call site, so that it is compiled once.)
    """
    ng = tr.meta[META_NGRID]
    if ng == 0:
        return -1
    d = min(q.shape[0], 3)
    best = -1
    bd = np.inf
    visited = 0
    linear = ng <= LINEAR_NEAREST
    if not linear:
        # query cell and grid shape, per axis (axis 2 is a single cell in 2D)
        c0 = min(max(math.floor((q[0] - tr.glo[0]) * tr.ginv[0]), 0), tr.gres[0] - 1)
        c1 = min(max(math.floor((q[1] - tr.glo[1]) * tr.ginv[1]), 0), tr.gres[1] - 1)
        c2 = 0
        r0 = tr.gres[0]
        r1 = tr.gres[1]
        r2 = 1
        st0 = tr.gstride[0]
        st1 = tr.gstride[1]
        st2 = 0
        if d == 3:
            c2 = min(max(math.floor((q[2] - tr.glo[2]) * tr.ginv[2]), 0), tr.gres[2] - 1)
            r2 = tr.gres[2]
            st2 = tr.gstride[2]
        maxshell = max(c0, r0 - 1 - c0, c1, r1 - 1 - c1, c2, r2 - 1 - c2)
        for k in range(maxshell + 1):
            lo0, hi0 = c0 - k, c0 + k
            lo1, hi1 = c1 - k, c1 + k
            lo2, hi2 = c2 - k, c2 + k
            if d == 2:
                lo2 = 0
                hi2 = 0
            # the cells of Chebyshev distance exactly k, clipped to the grid: on
            # a face of the shell in axis 0 or 1 the whole column in axis 2,
            # else (3D) its two ends lo2 and hi2 (k >= 1 there)
            for a in range(max(lo0, 0), min(hi0, r0 - 1) + 1):
                face_a = a == lo0 or a == hi0
                for b in range(max(lo1, 0), min(hi1, r1 - 1) + 1):
                    face_b = face_a or b == lo1 or b == hi1
                    if face_b:
                        cf = max(lo2, 0)
                        cl = min(hi2, r2 - 1)
                        cstep = 1
                    elif d == 2:
                        continue
                    else:
                        cf = lo2
                        cl = hi2
                        cstep = hi2 - lo2
                    for c in range(cf, cl + 1, cstep):
                        if c < 0 or c > r2 - 1:
                            continue
                        best, bd = _scan_cell(tr, a * st0 + b * st1 + c * st2, q, best, bd)
                        visited += 1
            # distance from q to the unvisited region (cells beyond shell k)
            bound = np.inf
            for i in range(d):
                ci = c0 if i == 0 else (c1 if i == 1 else c2)
                ri = r0 if i == 0 else (r1 if i == 1 else r2)
                cs = 1.0 / tr.ginv[i]
                if ci - k > 0:
                    bound = min(bound, q[i] - (tr.glo[i] + (ci - k) * cs))
                if ci + k < ri - 1:
                    bound = min(bound, tr.glo[i] + (ci + k + 1) * cs - q[i])
            if best >= 0 and bd < bound * bound:  # strict: a tie beyond could have a lower index
                break
            if visited > ng:
                linear = True
                break
        tr.meta[META_VISITED] += visited
    if linear:
        return _linear_nearest(tr, q)
    return best


@_inline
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
    d = min(q.shape[0], 3)
    ng = tr.meta[META_NGRID]
    r2 = r * r
    m = 0
    lo0 = lo1 = lo2 = 0
    hi0 = hi1 = hi2 = 0
    cells = 1
    for i in range(d):
        a = math.floor((q[i] - r - tr.glo[i]) * tr.ginv[i])
        b = math.floor((q[i] + r - tr.glo[i]) * tr.ginv[i])
        lo = min(max(a, 0), tr.gres[i] - 1)
        hi = min(max(b, 0), tr.gres[i] - 1)
        cells *= hi - lo + 1
        if i == 0:
            lo0, hi0 = lo, hi
        elif i == 1:
            lo1, hi1 = lo, hi
        else:
            lo2, hi2 = lo, hi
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
    s0, s1 = tr.gstride[0], tr.gstride[1]
    s2 = tr.gstride[2] if d == 3 else 0
    for a in range(lo0, hi0 + 1):
        for b in range(lo1, hi1 + 1):
            for c in range(lo2, hi2 + 1):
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


@_inline
def path_length(tr: TreeArrays, i: int) -> int:
    """Number of nodes on the path from the root to node ``i``."""
    k = 0
    j = i
    while j >= 0:
        k += 1
        j = tr.parent[j]
    return k


@_inline
def write_path(tr: TreeArrays, i: int, out: np.ndarray, reverse: bool) -> int:
    """Write the positions root .. ``i`` into ``out`` (``i`` .. root when ``reverse``).

    ``out`` has at least :func:`path_length` rows; returns that number.
    """
    k = path_length(tr, i)
    d = tr.pos.shape[1]
    j = i
    for r in range(k):
        row = r if reverse else k - 1 - r
        for c in range(d):
            out[row, c] = tr.pos[j, c]
        j = tr.parent[j]
    return k


# ----------------------------------------------------------------------------
# Python side: allocation, growth, time budget, warm-up
# ----------------------------------------------------------------------------


@functools.lru_cache(maxsize=64)
def _grid_template(
    dim: int, cap: int, lo_key: bytes, hi_key: bytes
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Grid arrays of a tree of capacity ``cap`` over ``[lo, hi]`` (cached).

    Returns ``(glo, ginv, gres, gstride, grid_head)``: the first four are
    shared by every tree of that geometry (compiled code never writes them),
    ``grid_head`` (all ``-1``) is a template that :func:`_allocate` copies.
    """
    lo = np.frombuffer(lo_key, dtype=float)
    hi = np.frombuffer(hi_key, dtype=float)
    ext = [max(float(h - v), 1e-12) for v, h in zip(lo, hi, strict=True)]
    target = max(1, cap // 2)
    h = (math.prod(ext) / target) ** (1.0 / dim)
    gres = [max(1, math.floor(e / h)) for e in ext]
    # keep the product near the target even for very thin boxes
    while math.prod(gres) > 2 * target:
        gres = [max(1, g // 2) for g in gres]
    gs = [*gres, 1, 1][:3]
    stride = (gs[1] * gs[2], gs[2], 1) if dim == 3 else (gs[1], 1, 0)
    return (
        lo.copy(),
        np.array([g / e for g, e in zip(gres, ext, strict=True)], float),
        np.array(gs, np.int64),
        np.array(stride, np.int64),
        np.full(math.prod(gres), -1, np.int64),
    )


def _allocate(dim: int, cap: int, lo: np.ndarray, hi: np.ndarray) -> TreeArrays:
    """Arrays of a tree of capacity ``cap``.

    Node arrays are left uninitialised: compiled code only reads nodes below
    ``meta[META_N]``, which :func:`add_node` writes completely.
    """
    glo, ginv, gres, gstride, head = _grid_template(dim, cap, lo.tobytes(), hi.tobytes())
    meta = np.zeros(4, np.int64)
    meta[META_CAP] = cap
    e = np.empty
    i8 = np.int64
    return TreeArrays(
        e((cap, dim)),  # pos
        e(cap, i8),  # parent
        e(cap),  # cost
        e(cap),  # time
        e(cap, i8),  # first_child
        e(cap, i8),  # next_sibling
        e(cap, np.bool_),  # in_grid
        e(cap, i8),  # cell_next
        head.copy(),  # grid_head
        glo,
        ginv,
        gres,
        gstride,
        meta,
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
        self.lo = np.ascontiguousarray(lo, dtype=float)
        self.hi = np.ascontiguousarray(hi, dtype=float)
        self.max_nodes = None if max_nodes is None else int(max_nodes)
        cap = max(16, int(cap))
        if self.max_nodes is not None:
            cap = min(cap, self.max_nodes)
        self.arrays = _allocate(self.dim, cap, self.lo, self.hi)
        self.work = np.empty(cap, np.int64)
        self.work2 = np.empty(cap, np.int64)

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
        """Add a root node (parent ``-1``, cost 0, indexed) and return its index.

        Plain numpy (what :func:`add_node` does), so a planner's set-up calls
        no compiled code besides its loop.
        """
        self.reserve(1)
        a = self.arrays
        i = int(a.meta[META_N])
        a.pos[i] = p
        a.parent[i] = -1
        a.cost[i] = 0.0
        a.time[i] = float(t)
        a.first_child[i] = -1
        a.next_sibling[i] = -1
        a.in_grid[i] = True
        c = int(_cells(a, a.pos[i : i + 1])[0])
        a.cell_next[i] = a.grid_head[c]
        a.grid_head[c] = i
        a.meta[META_N] = i + 1
        a.meta[META_NGRID] += 1
        return i

    def reset(self) -> None:
        """Empty the tree, keeping its arrays (capacity and grid) for reuse."""
        meta = self.arrays.meta
        meta[META_N] = 0
        meta[META_NGRID] = 0
        meta[META_VISITED] = 0
        self.arrays.grid_head.fill(-1)

    def reserve(self, extra: int) -> int:
        """Make room for ``extra`` more nodes, doubling the capacity as needed.

        Returns the room available afterwards, which is less than ``extra``
        only when ``max_nodes`` caps the growth.  Growth copies the nodes into
        new arrays and re-indexes the grid of the new size (numpy,
        :func:`index_grid`).
        """
        meta = self.arrays.meta
        n = int(meta[META_N])
        cap = int(meta[META_CAP])
        need = n + int(extra)
        if need > cap and (self.max_nodes is None or cap < self.max_nodes):
            while cap < need:
                cap *= 2
            if self.max_nodes is not None:
                cap = min(cap, self.max_nodes)
            old = self.arrays
            new = _allocate(self.dim, cap, self.lo, self.hi)
            for name in ("pos", "parent", "cost", "time", "first_child", "next_sibling", "in_grid"):
                getattr(new, name)[:n] = getattr(old, name)[:n]
            new.meta[META_N] = n
            new.meta[META_VISITED] = old.meta[META_VISITED]
            index_grid(new)
            self.arrays = new
            self.work = np.empty(cap, np.int64)
            self.work2 = np.empty(cap, np.int64)
        return cap - n

    def path_to(self, i: int) -> np.ndarray:
        """Waypoints from the root to node ``i``, shape (k, d) (m)."""
        return path_to(self.arrays, int(i))

    def nbytes(self) -> int:
        """Bytes held by the tree arrays and scratch space."""
        return int(sum(a.nbytes for a in self.arrays) + self.work.nbytes + self.work2.nbytes)


def _cells(tr: TreeArrays, p: np.ndarray) -> np.ndarray:
    """:func:`_cell_of` of each row of ``p`` (k, d): the same floating-point operations."""
    d = p.shape[1]
    u = p - tr.glo
    u *= tr.ginv
    np.floor(u, out=u)
    np.clip(u, 0.0, (tr.gres[:d] - 1).astype(float), out=u)
    return np.asarray(u.astype(np.int64) @ tr.gstride[:d], dtype=np.int64)


def index_grid(tr: TreeArrays) -> None:
    """Rebuild the nearest-neighbour grid of every node flagged ``in_grid`` (numpy).

    The result is exactly :func:`rebuild_grid`'s (nodes inserted at the head
    of their cell in increasing index order): each cell lists its nodes in
    decreasing index, ``cell_next`` of a node is the next smaller indexed
    node of its cell (``-1`` ends), so queries see the same order as after
    incremental insertion.
    """
    n = int(tr.meta[META_N])
    tr.grid_head.fill(-1)
    tr.cell_next[:n] = -1
    idx = np.flatnonzero(tr.in_grid[:n])
    tr.meta[META_NGRID] = idx.size
    if idx.size == 0:
        return
    cell = _cells(tr, tr.pos[idx])
    order = np.argsort(cell, kind="stable")  # by cell, then by index (idx is increasing)
    sc = cell[order]
    si = idx[order]
    del cell, order
    same = sc[1:] == sc[:-1]
    tr.cell_next[si[1:][same]] = si[:-1][same]
    np.logical_not(same, out=same)  # the last node of each cell but the final one
    tr.grid_head[sc[:-1][same]] = si[:-1][same]
    tr.grid_head[sc[-1]] = si[-1]


def path_to(tr: TreeArrays, i: int) -> np.ndarray:
    """Positions from the root to node ``i``, shape (k, d) (m) (Python; for inspection).

    The planners write their paths inside their compiled loops
    (:func:`write_path`).
    """
    chain = []
    j = int(i)
    while j >= 0:
        chain.append(j)
        j = int(tr.parent[j])
    return np.array(tr.pos[chain[::-1]], dtype=float)


_WARM: set[Any] = set()


def needs_warmup(*dispatchers: Any) -> bool:
    """True when one of the numba ``dispatchers`` has not been compiled (or loaded) yet.

    Once all of them have been, the answer is remembered for this tuple of
    dispatchers (the check runs at the start of every timed solve).  Each
    planner has one compiled entry point (its chunk), which writes its path
    itself: no other compiled code is called from Python during a solve.
    """
    if dispatchers in _WARM:
        return False
    for d in dispatchers:  # (``d.signatures`` would cost ~6 us each)
        if not d.overloads:
            return True
    _WARM.add(dispatchers)
    return False


class ChunkClock:
    """Wall-clock budget for chunked compiled loops.

    Parameters
    ----------
    budget : float
        Seconds, counted from construction: create it when the solve starts
        and wrap one-off JIT compilation in :meth:`paused`.
    target : float
        Desired duration of one chunk after the first (s); the chunk size K
        follows the measured time per iteration and never exceeds what fits
        in the remaining budget (at least ``kmin`` iterations).
    first : int
        Iterations of the first chunk (default :data:`FIRST_CHUNK`), before
        any time per iteration is known; fewer when the budget is below
        ``first`` times 20 us.
    """

    #: Pessimistic time per iteration (s) assumed to size the first chunk to tiny budgets.
    SLOW_ITERATION = 2e-5

    def __init__(
        self,
        budget: float,
        target: float = 0.002,
        kmin: int = 8,
        kmax: int = 65536,
        first: int = FIRST_CHUNK,
    ) -> None:
        self.t0 = time.perf_counter()
        self.deadline = self.t0 + float(budget)
        self.target = float(target)
        self.kmin = int(kmin)
        self.kmax = int(kmax)
        self.first = int(first)
        self.iterations = 0
        self._per_iter = -1.0
        self._last = self.t0
        self._paused_at: float | None = None

    def now(self) -> float:
        """Seconds since the start (paused time excluded)."""
        return time.perf_counter() - self.t0

    def expired(self) -> bool:
        """True when the budget is spent."""
        return time.perf_counter() >= self.deadline

    def pause(self) -> None:
        """Stop the clock (the budget stops too) until :meth:`resume`."""
        self._paused_at = time.perf_counter()

    def resume(self) -> None:
        """Restart the clock stopped by :meth:`pause`; the pause is not charged."""
        if self._paused_at is not None:
            dt = time.perf_counter() - self._paused_at
            self.t0 += dt
            self.deadline += dt
            self._last += dt
            self._paused_at = None

    @contextmanager
    def paused(self) -> Iterator[None]:
        """Exclude the time spent in the ``with`` block from the clock and the budget."""
        self.pause()
        try:
            yield
        finally:
            self.resume()

    def next_chunk(self) -> int:
        """Iterations to run in the next chunk."""
        self._last = time.perf_counter()
        remaining = max(self.deadline - self._last, 0.0)
        if self._per_iter < 0.0:  # first chunk: nothing measured yet
            k = min(float(self.first), remaining / self.SLOW_ITERATION)
        else:
            k = min(self.target, remaining) / max(self._per_iter, 1e-9)
        return int(min(max(k, self.kmin), self.kmax))

    def record(self, used: int) -> float:
        """Account a finished chunk of ``used`` iterations; return its end time (s)."""
        t = time.perf_counter()
        if used > 0:
            per = (t - self._last) / used
            self._per_iter = per if self._per_iter < 0.0 else 0.5 * self._per_iter + 0.5 * per
        self.iterations += int(used)
        return t - self.t0
