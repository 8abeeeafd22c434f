"""Bidirectional planners: B-RRT (paper 001, §1.2) and RRT-Connect (Kuffner & LaValle 2000).

Registered names: ``birrt``, ``rrt-connect``.  Both -- and ``sat-rrt``
(:mod:`sampling.sat_rrt`) -- are one compiled growth loop
(:func:`bidir_chunk`) over two :class:`sampling.tree.Tree` s, ``T_s`` rooted at
the start and ``T_g`` rooted at the goal, with two pluggable pieces: how the
active tree extends (straight towards a uniform sample, or along the APF
sampling direction of SAT-RRT) and how the other tree answers (one step, or
CONNECT).

Iteration
---------
The trees swap roles every iteration: ``T_a`` is ``T_s`` on odd iterations
(1st, 3rd, ...) and ``T_g`` on even ones; ``T_b`` is the other.

1. Sample ``q`` uniformly in the sampling box ``[lo, hi]`` (the bounds,
   narrowed in z to the altitude band).
2. EXTEND ``T_a``: ``x_near = nearest(T_a, q)``,
   ``x_new = x_near + min(1, step/|q - x_near|)(q - x_near)`` (``sat-rrt``:
   mostly the APF step instead, :func:`apf_extend` and
   :mod:`sampling.sat_rrt`); ``x_new`` joins ``T_a`` when the state and the
   edge are free (below).
3. ``T_b`` is extended towards ``a``, the newest node of ``T_a``:

   * ``birrt`` (B-RRT, paper 001 §1.2): one step
     ``b_new = steer(nearest(T_b, a), a)``, also when step 2 failed (then
     towards the previous newest node).  The trees are *connected* when
     ``|b_new - a| <= step`` and the joining segment is free.
   * ``rrt-connect`` (Kuffner & LaValle 2000, "RRT-Connect: an efficient
     approach to single-query path planning", ICRA): only when step 2 was not
     *Trapped*, CONNECT -- repeated EXTEND of ``T_b`` towards ``a`` until it is
     *Reached* (connected) or *Trapped* (an edge is blocked).  Repeated
     nearest-neighbour queries are not needed: each new node is closer to
     ``a`` than the first nearest node, hence the nearest itself.

4. Swap ``T_a`` and ``T_b``.

Space-time validity (moving obstacles)
--------------------------------------
A state of ``T_s`` is checked at its arrival time ``t = cost / problem.speed``
(``speed = inf`` in static scenes, every ``t = 0``) and every edge with
``segment_free_nb(data, a, b, t_a, t_b)``.  For ``T_g`` the arrival times are
unknown until the trees connect (they depend on the length of the start-side
branch), so ``T_g`` is grown against an *estimate*: a node at cost-to-go
``g`` (path length to the goal along ``T_g``) is timed
``tau = max(0, T_hat - g / speed)`` with ``T_hat = |goal - start| / speed``,
the straight-line flight time -- exact when the joined path is the straight
line, and consistent along each branch (consecutive nodes differ by the
edge's flight time).  When the trees meet, at ``s`` in ``T_s`` and ``g`` in
``T_g``, the joined path is **re-validated in space-time** with its true
times: the joining segment from ``time(s)``, and every goal-side edge from
``y`` to its parent at ``(cost(s) + |s - g| + g_g - g_y) / speed``.  If an
edge fails, the connection is rejected (``extra["st_rejections"]``) and the
validated prefix of the goal branch -- the nodes the vehicle does reach
safely at those times -- is *grafted* onto ``T_s`` with its true costs
(``extra["grafted"]``, at most ``max_chain`` nodes), so ``T_s`` advances along
it and the failing edge, now a start-side edge with true times, is never
proposed again through that branch.  Growth continues.  The returned path is
therefore free at its own arrival times, always.

Time budget and statistics
--------------------------
As in :mod:`sampling.tree`: compiled chunks; the clock and the budget start
when the planner function starts (tree allocation, seeding, every chunk and
the extraction of the path are charged: ``time_to_first_s`` ends when the
joined path's waypoints are written, as OMPL's ``solve`` returns its path),
only the one-off JIT compilation / cache load of a process's first call is
not.  Random numbers are drawn inside the compiled loop (``d + 1`` uniforms
per iteration: the sample and SAT-RRT's step choice), so the same seed gives
the same path whatever the chunk sizes.  When the start and the goal are within one step and the
segment between them is free (at its true times) the straight segment is
returned after 0 iterations.  ``stop="budget"`` is the same as ``"first"``
(these planners do not improve a solution).  ``iterations`` counts samples,
``nodes`` the nodes of both trees (grafted nodes included),
``collision_checks`` the calls of the point and segment kernels.  Without a
connection when the budget (or ``max_nodes`` / ``max_iterations``) ends:
status ``timeout``, no path.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from sampling.apf import amplify_nb, apf_direction_nb, blocking_obstacle_nb
from sampling.api import PlannerOutput, Problem
from sampling.fastcall import BoundChunk, NativeArgs, load_native, native_size
from sampling.registry import Param, register_planner
from sampling.rrt import default_step
from sampling.seeding import _I63, SeededStream
from sampling.tree import (
    FIRST_CHUNK,
    META_CAP,
    META_N,
    ChunkClock,
    Tree,
    TreeArrays,
    _inline,
    add_node,
    dist,
    nearest,
    needs_warmup,
    rand_uniform,
    reset_nb,
    rng_state,
    seed_state_nb,
    stack_vec,
    steer,
    write_path,
)
from trajopt.core.status import Status
from trajopt.world import numba_boot
from trajopt.world.kernels import NO_HIT, point_free_nb, segment_free_nb

numba_boot.ensure()  # before any of this module's functions can compile

__all__ = ["BidirConfig", "BidirRun", "reusable_run", "run_bidirectional"]

# modes of the compiled loop
MODE_BRRT, MODE_CONNECT, MODE_SAT = 0, 1, 2

# int64 loop state (``cnt``)
C_ITER, C_CHECKS, C_SWAP, C_JOINS, C_REJECT, C_GRAFT, C_AMP, C_APF, C_NEW_S, C_NEW_G = range(10)
C_S, C_G = 10, 11  # the connection found (node of T_s, node of T_g)
C_FALLBACK = 12
C_PATH = 13  # waypoints written to the path buffer when FOUND
C_NODES_S = 14  # output: nodes of T_s when the chunk returned
C_NODES_G = 15  # output: nodes of T_g when the chunk returned
C_RETRY = 17  # blocked steps retried at the short length (P_RETRY)
_N_CNT = 18

# the chunk's ``init`` argument: continue the run / start one with ``rs`` as given / start one
# seeded from the ``seed`` argument
INIT_NONE, INIT_STATE, INIT_SEED = 0, 1, 2

# float64 parameters (``prm``)
P_STEP, P_SPEED, P_THAT, P_ALPHA, P_D0, P_KS, P_KD, P_RHO, P_LAM, P_CAP, P_GAMMA = range(11)
P_LENGTH = 11  # output: length of the path written when FOUND (m)
P_TAN_PITCH = 12  # tan(max_pitch_deg) of the pitch-limited extension (inf: off)
P_RETRY = 13  # a blocked step longer than this is retried once at this length (0: off)
_N_PRM = 14

# int64 parameters (``iprm``)
I_MODE, I_CONNECT, I_ATTRACT_NEWEST, I_MAX_CHAIN, I_FROM_NEWEST, I_COMBINE, I_FALLBACK = range(7)
_N_IPRM = 7

# SAT-RRT direction combination
COMBINE_SUM, COMBINE_MIXTURE = 0, 1

# chunk status
RUNNING, FOUND, NEED_ROOM = 0, 1, 2
#: Chunk status: the argument blob does not have the size of its type (a misuse).
BAD_ARGS = 3

#: Empty amplification state and APF scratch of the modes without APF (never written).
_NO_APF = {
    d: (np.ones(0), np.zeros(0, np.int64), np.empty(1, np.int64), np.empty(1), np.empty((1, d)))
    for d in (2, 3)
}


# ----------------------------------------------------------------------------
# compiled loop
# ----------------------------------------------------------------------------


@_inline
def node_time(is_goal: bool, cost: float, speed: float, t_hat: float) -> float:
    """Time stamp of a node: ``cost / speed`` in ``T_s``; ``max(0, T_hat - cost / speed)`` in ``T_g``.

    ``cost`` is the cost-to-come in ``T_s`` and the cost-to-go in ``T_g`` (m);
    0 when ``speed`` is infinite (static scene).
    """
    if not math.isfinite(speed):
        return 0.0
    if is_goal:
        t = t_hat - cost / speed
        return t if t > 0.0 else 0.0
    return cost / speed


@_inline
def pitch_ok(a: np.ndarray, b: np.ndarray, tan_max: float) -> bool:
    """Edge ``a -> b`` within the pitch limit of paper 001 §1.1: ``|dz| <= tan_max |dxy|``.

    Always true in 2D and with ``tan_max = inf`` (no limit).
    """
    if a.shape[0] < 3 or not math.isfinite(tan_max):
        return True
    return abs(b[2] - a[2]) <= tan_max * math.hypot(b[0] - a[0], b[1] - a[1])


@_inline
def extend_edge(
    data: Any,
    tr: TreeArrays,
    is_goal: bool,
    i: int,
    x: np.ndarray,
    speed: float,
    t_hat: float,
    cnt: np.ndarray,
    tan_max: float,
) -> int:
    """Add ``x`` under node ``i`` if the state and the edge are free; return its index or -1.

    The state is checked at its time stamp (:func:`node_time`), the edge
    ``pos[i] -> x`` with the times of both ends; an edge steeper than
    ``atan(tan_max)`` is rejected first (:func:`pitch_ok`).
    """
    if not pitch_ok(tr.pos[i], x, tan_max):
        return -1
    c = tr.cost[i] + dist(tr.pos[i], x)
    t = node_time(is_goal, c, speed, t_hat)
    # the point test first: it costs a fifth of the edge test and rejects most
    # blocked extensions (their end is inside an obstacle)
    cnt[C_CHECKS] += 1
    if not point_free_nb(data, x, t):
        return -1
    cnt[C_CHECKS] += 1
    if not segment_free_nb(data, tr.pos[i], x, tr.time[i], t):
        return -1
    return add_node(tr, x, i, c, t, True)


@_inline
def join_trees(
    data: Any,
    ts: TreeArrays,
    tg: TreeArrays,
    s: int,
    g: int,
    speed: float,
    max_chain: int,
    cnt: np.ndarray,
    tan_max: float,
) -> int:
    """Try to connect ``s`` (in ``T_s``) to ``g`` (in ``T_g``), validated at the true times.

    A joining segment steeper than ``atan(tan_max)`` counts as blocked.

    Returns
    -------
    int
        1: connected (``cnt[C_S], cnt[C_G]`` set); 0: the joining segment is
        free but a goal-side edge is not at its true time (rejected, the
        validated prefix grafted onto ``T_s``); -1: the joining segment is
        blocked.
    """
    cnt[C_JOINS] += 1
    ps = ts.pos[s]
    pg = tg.pos[g]
    lj = dist(ps, pg)
    finite = math.isfinite(speed)
    t0 = ts.time[s]
    t1 = t0 + lj / speed if finite else 0.0
    if lj > 0.0 and not pitch_ok(ps, pg, tan_max):
        return -1
    # one call site of the segment test (numba inlines it at each): first the
    # joining segment (y = -1, skipped when of zero length), then with finite
    # speed every goal-side edge y -> parent(y) from g to the root
    bad = -1
    base = ts.cost[s] + lj + tg.cost[g]  # total path length
    y = -1
    while True:
        if y < 0:
            a, b, ta, tb = ps, pg, t0, t1
            test = lj > 0.0
        else:
            p = tg.parent[y]
            if not finite or p < 0:
                break
            a, b = tg.pos[y], tg.pos[p]
            ta, tb = (base - tg.cost[y]) / speed, (base - tg.cost[p]) / speed
            test = True
        if test:
            cnt[C_CHECKS] += 1
            if not segment_free_nb(data, a, b, ta, tb):
                if y < 0:
                    return -1
                bad = y
                break
        y = g if y < 0 else tg.parent[y]
    if bad < 0:
        cnt[C_S] = s
        cnt[C_G] = g
        return 1
    cnt[C_REJECT] += 1
    if lj > 0.0:  # graft (a zero-length join means this branch was grafted already)
        prev = s
        y = g
        n = 0
        while n < max_chain:
            c = ts.cost[prev] + dist(ts.pos[prev], tg.pos[y])
            prev = add_node(ts, tg.pos[y], prev, c, c / speed, True)
            n += 1
            if y == bad:
                break
            y = tg.parent[y]
        cnt[C_GRAFT] += n
        cnt[C_NEW_S] = prev
    return 0


#: :func:`apf_extend`'s answer "take the random step instead".
RANDOM_STEP = -2


@_inline
def apf_extend(
    data: Any,
    ts: TreeArrays,
    ta: TreeArrays,
    a_goal: bool,
    inear: int,
    q: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    prm: np.ndarray,
    iprm: np.ndarray,
    cnt: np.ndarray,
    amp: np.ndarray,
    amp_iter: np.ndarray,
    ibuf: np.ndarray,
    dbuf: np.ndarray,
    gbuf: np.ndarray,
    x: np.ndarray,
    fdir: np.ndarray,
) -> int:
    """SAT-RRT's APF step of ``T_a`` (see :mod:`sampling.sat_rrt`): new node index, -1 or :data:`RANDOM_STEP`.

    The step ``p_current + delta F/|F|`` (``combine="mixture"``), or along
    ``alpha d_random + (1 - alpha) F/|F|`` (``combine="sum"``; ``d_random``
    towards ``q``).  A blocked step amplifies the obstacle that blocks it
    (:func:`sampling.apf.blocking_obstacle_nb`, the same single test) and,
    with ``fallback``, answers :data:`RANDOM_STEP` (take the random step
    instead); so does a point without a force (e.g. at the attractor).
    """
    d = min(q.shape[0], 3)
    step = prm[P_STEP]
    speed = prm[P_SPEED]
    t_hat = prm[P_THAT]
    alpha = prm[P_ALPHA]
    ic = inear
    if iprm[I_FROM_NEWEST] != 0:
        ic = cnt[C_NEW_G] if a_goal else cnt[C_NEW_S]
    pc = ta.pos[ic]
    target = goal
    if a_goal:
        target = ts.pos[cnt[C_NEW_S]] if iprm[I_ATTRACT_NEWEST] != 0 else start
    cnt[C_APF] += 1
    apf_direction_nb(
        data,
        pc,
        ta.time[ic],
        target,
        prm[P_D0],
        prm[P_KS],
        prm[P_KD],
        prm[P_RHO],
        amp,
        amp_iter,
        prm[P_GAMMA],
        cnt[C_ITER],
        ibuf,
        dbuf,
        gbuf,
        fdir,
    )
    if iprm[I_COMBINE] != COMBINE_MIXTURE:  # the paper's vector sum
        nr = dist(q, pc)
        for j in range(d):
            dr = (q[j] - pc[j]) / nr if nr > 0.0 else 0.0
            fdir[j] = alpha * dr + (1.0 - alpha) * fdir[j]
    nd = 0.0
    for j in range(d):
        nd += fdir[j] * fdir[j]
    nd = math.sqrt(nd)
    if not nd > 1e-12:  # no force (e.g. at the attractor): no guided direction
        return RANDOM_STEP
    anew = -1
    for j in range(d):
        x[j] = min(max(pc[j] + step * fdir[j] / nd, lo[j]), hi[j])
    lx = dist(pc, x)
    if lx > 0.0 and pitch_ok(pc, x, prm[P_TAN_PITCH]):  # too steep: like a blocked step
        c = ta.cost[ic] + lx
        tx = node_time(a_goal, c, speed, t_hat)
        cnt[C_CHECKS] += 1
        j = blocking_obstacle_nb(data, pc, x, ta.time[ic], tx)
        if j == NO_HIT:
            anew = add_node(ta, x, ic, c, tx, True)
        elif j >= 0 and amp.shape[0] > 0:  # amplification (paper 001 §2.2)
            amplify_nb(amp, amp_iter, j, prm[P_LAM], prm[P_CAP], prm[P_GAMMA], cnt[C_ITER])
            cnt[C_AMP] += 1
    if anew < 0 and iprm[I_FALLBACK] != 0:
        cnt[C_FALLBACK] += 1
        return RANDOM_STEP
    return anew


@_inline
def write_joined(
    ts: TreeArrays, tg: TreeArrays, s: int, g: int, out: np.ndarray
) -> tuple[int, float]:
    """Write the waypoints ``start .. s`` (in ``T_s``) then ``g .. goal`` (in ``T_g``) to ``out``.

    A zero-length join (``pos[s] == pos[g]``) keeps one copy of the point.
    ``out`` has at least ``n_s + n_g`` rows.  Returns the number of rows
    written and the polyline's length (m).
    """
    n1 = write_path(ts, s, out, False)
    same = True
    for c in range(min(ts.pos.shape[1], 3)):
        if ts.pos[s, c] != tg.pos[g, c]:
            same = False
    k = n1
    g0 = g if not same else tg.parent[g]
    if g0 >= 0:  # (one call site: each is inlined)
        k += write_path(tg, g0, out[n1:], True)
    length = 0.0
    for r in range(1, k):
        length += dist(out[r - 1], out[r])
    return k, length


@_inline
def _found(
    ts: TreeArrays, tg: TreeArrays, cnt: np.ndarray, prm: np.ndarray, out: np.ndarray
) -> None:
    k, length = write_joined(ts, tg, cnt[C_S], cnt[C_G], out)
    cnt[C_PATH] = k
    prm[P_LENGTH] = length


@njit(cache=True, _nrt=False, no_cfunc_wrapper=True)  # (called from Python only)
def bidir_chunk(blob: np.ndarray, tref: Any, k_iter: int, init: int, seed: int) -> tuple[int, int]:
    """Run up to ``k_iter`` iterations; return ``(used, status)``.

    The arguments -- ``(ts, tg, data, rs, lo, hi, start, goal, prm, iprm,
    cnt, amp, amp_iter, ibuf, dbuf, gbuf, path)``: the two trees
    (:class:`sampling.tree.TreeArrays`), the checker's data, the xoshiro
    state, the sampling box, the roots, the parameter and counter arrays, the
    amplification state, the APF scratch and the path buffer -- come
    pre-unboxed in ``blob`` (:class:`sampling.fastcall.NativeArgs`, type
    ``tref``): a call unboxes one array instead of 71 (issue 9).  Status
    :data:`BAD_ARGS` when ``blob`` is not of ``tref``'s size.

    With ``init != INIT_NONE`` the call starts a run: it empties both
    trees (:func:`sampling.tree.reset_nb`), zeroes ``cnt`` and the
    amplification state (``amp = 1``, ``amp_iter = 0``) and, with
    ``INIT_SEED``, sets ``rs`` to the SplitMix64 words of ``seed`` (< 2**63)
    (:func:`sampling.tree.seed_state_nb`, the words
    :class:`sampling.seeding.SeededStream` gives), so a repeated query costs
    one call and no Python set-up.  The first call of a run (both trees
    empty) then adds the roots, ``start`` to
    ``T_s`` and ``goal`` to ``T_g`` (time ``T_hat``), and joins them when they
    are within one step.  ``status`` is ``FOUND`` (connection in
    ``cnt[C_S], cnt[C_G]``; its ``cnt[C_PATH]`` waypoints written to ``path``,
    which has room for both trees, and its length to ``prm[P_LENGTH]``),
    ``NEED_ROOM`` (a tree has less than ``2 max_chain + 4`` free slots: reserve
    and call again; ``used`` iterations were run) or ``RUNNING``.  Every
    iteration draws ``d + 1`` uniforms from the xoshiro256** state ``rs``
    (the sample, SAT-RRT's step choice), in every mode, so ``sat-rrt`` with
    ``alpha = 1`` is ``birrt`` draw for draw.  All loop
    state is in ``cnt``, ``rs`` and the amplification arrays, so chunks
    compose.  Preconditions: both trees have a root; ``cnt[C_NEW_S]``,
    ``cnt[C_NEW_G]`` index nodes of them.
    """
    if blob.shape[0] != native_size(tref):
        return 0, BAD_ARGS
    (
        ts,
        tg,
        data,
        rs,
        lo,
        hi,
        start,
        goal,
        prm,
        iprm,
        cnt,
        amp,
        amp_iter,
        ibuf,
        dbuf,
        gbuf,
        path,
    ) = load_native(blob, tref)
    d = min(lo.shape[0], 3)
    if init != INIT_NONE:  # a new run on reused arrays
        if init == INIT_SEED:
            seed_state_nb(seed, rs)
        for j in range(cnt.shape[0]):
            cnt[j] = 0
        for r in range(2):  # (one call site: inlined once)
            reset_nb(ts if r == 0 else tg)
        for j in range(amp.shape[0]):
            amp[j] = 1.0
            amp_iter[j] = 0
    step = prm[P_STEP]
    speed = prm[P_SPEED]
    t_hat = prm[P_THAT]
    tan_pitch = prm[P_TAN_PITCH]
    retry = prm[P_RETRY]
    connect = iprm[I_CONNECT] != 0
    max_chain = iprm[I_MAX_CHAIN]
    sat = iprm[I_MODE] == MODE_SAT
    mixture = iprm[I_COMBINE] == COMBINE_MIXTURE
    alpha = prm[P_ALPHA]
    need = 2 * max_chain + 4
    q = stack_vec(d)
    x = stack_vec(d)
    fdir = stack_vec(d)
    tv = stack_vec(d)  # the target of T_b: T_a's newest node
    # a join of ``T_s`` node ``js`` and ``T_g`` node ``jg`` to try before the next
    # iteration (-1: none); one call site of the join and of the path writer,
    # so that each is compiled once
    js = -1
    jg = -1
    if ts.meta[META_N] == 0:  # the roots
        for r in range(2):  # (one call site of add_node: each is inlined)
            add_node(  # (the parent is not a literal: see add_node)
                ts if r == 0 else tg,
                start if r == 0 else goal,
                np.int64(-1),
                0.0,
                0.0 if r == 0 else t_hat,
                True,
            )
        if dist(start, goal) <= step:  # the roots see each other
            js = 0
            jg = 0
    used = 0
    found = False
    while True:
        if js >= 0:
            found = join_trees(data, ts, tg, js, jg, speed, max_chain, cnt, tan_pitch) == 1
            js = -1
            if found:
                break
        if used >= k_iter:
            break
        if ts.meta[META_CAP] - ts.meta[META_N] < need or tg.meta[META_CAP] - tg.meta[META_N] < need:
            cnt[C_NODES_S] = ts.meta[META_N]
            cnt[C_NODES_G] = tg.meta[META_N]
            return used, NEED_ROOM
        used += 1
        cnt[C_ITER] += 1
        a_goal = cnt[C_SWAP] == 1
        cnt[C_SWAP] = 1 - cnt[C_SWAP]
        ta = tg if a_goal else ts
        tb = ts if a_goal else tg
        for j in range(d):
            q[j] = lo[j] + rand_uniform(rs) * (hi[j] - lo[j])
        coin = rand_uniform(rs)  # drawn in every mode: the same stream for every planner
        # --- 2. extend T_a: RRT's EXTEND towards q (birrt, rrt-connect, and
        # sat-rrt's random step with probability alpha, combine="mixture") or
        # sat-rrt's APF step, replaced by the random step when blocked
        # (fallback) or without a force
        inear = nearest(ta, q)
        anew = RANDOM_STEP
        if sat and not (mixture and coin < alpha):
            anew = apf_extend(
                data,
                ts,
                ta,
                a_goal,
                inear,
                q,
                lo,
                hi,
                start,
                goal,
                prm,
                iprm,
                cnt,
                amp,
                amp_iter,
                ibuf,
                dbuf,
                gbuf,
                x,
                fdir,
            )
        # --- 2. (random step) and 3. extend T_b towards the newest node of T_a:
        # one loop with ONE call site of steer + extend_edge, the tree chosen by
        # ``stage`` (numba inlines a helper again at every call site, and the
        # collision kernels' calls with it): stage 0 is T_a's random step, 2 are
        # T_b's steps (one, or CONNECT's up to max_chain), 1 the switch between.
        stage = 0 if anew == RANDOM_STEP else 1
        tr = ta
        side = a_goal
        i = inear
        tgt = q
        b = inear
        an = inear
        steps = max_chain if connect else 1
        while True:
            if stage == 1:  # T_a is done: anew is its new node or -1
                stage = 2
                if anew >= 0:
                    if a_goal:
                        cnt[C_NEW_G] = anew
                    else:
                        cnt[C_NEW_S] = anew
                elif connect:
                    break  # trapped: no CONNECT
                an = cnt[C_NEW_G] if a_goal else cnt[C_NEW_S]
                for j in range(d):
                    tv[j] = ta.pos[an, j]
                tr = tb
                side = not a_goal
                tgt = tv
                b = nearest(tb, tv)
            if stage == 2:
                if dist(tb.pos[b], tv) <= step:
                    js = b if a_goal else an
                    jg = an if a_goal else b
                    break
                if steps == 0:
                    break
                i = b
            nw = -1
            sl = step
            while True:  # a blocked step is retried once at the short length P_RETRY
                moved = steer(tr.pos[i], tgt, sl, x)
                if moved > 0.0:
                    nw = extend_edge(data, tr, side, i, x, speed, t_hat, cnt, tan_pitch)
                if nw >= 0 or not (retry > 0.0 and sl > retry and moved > retry):
                    break
                cnt[C_RETRY] += 1
                sl = retry
            if stage == 0:
                anew = nw
                stage = 1
                continue
            if nw < 0:
                break
            if a_goal:
                cnt[C_NEW_S] = nw
            else:
                cnt[C_NEW_G] = nw
            b = nw
            steps -= 1
    cnt[C_NODES_S] = ts.meta[META_N]
    cnt[C_NODES_G] = tg.meta[META_N]
    if found:
        _found(ts, tg, cnt, prm, path)
        return used, FOUND
    return k_iter, RUNNING


# ----------------------------------------------------------------------------
# Python driver
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class BidirConfig:
    """Settings of one run of :func:`bidir_chunk` (built by the planners).

    Attributes
    ----------
    mode : int
        ``MODE_BRRT``, ``MODE_CONNECT`` or ``MODE_SAT``.
    connect : bool
        ``T_b`` answers with CONNECT (and not after a trapped ``T_a``) instead
        of one step.
    step : float or None
        Edge length (m); ``None`` -> :func:`sampling.rrt.default_step`.
    max_nodes : int
        Size limit of each tree.
    max_iterations : int
        Iteration limit, 0 = none.
    sat : dict
        SAT-RRT settings, ``MODE_SAT`` only (built by
        :func:`sampling.sat_rrt.sat_config`): ``alpha, d0, kappa_sparse,
        kappa_dense, rho_threshold, lam, cap, gamma`` (floats) and
        ``attract_newest, from_newest, mixture, fallback`` (bools).
    max_pitch_deg : float or None
        Pitch limit of every new edge and join (paper 001 §1.1, 3D only):
        an edge with ``|dz| > tan(max_pitch_deg) |dxy|`` is rejected like a
        blocked one (not projected into the cone); ``None``: no limit.
    retry_step : float
        A blocked random or CONNECT step longer than this is tried once more
        at this length (m) in the same direction (0: off).
    """

    mode: int
    connect: bool
    step: float | None
    max_nodes: int
    max_iterations: int = 0
    sat: dict[str, Any] = field(default_factory=dict)
    max_pitch_deg: float | None = None
    retry_step: float = 0.0


class BidirRun:
    """The arrays of :func:`bidir_chunk` for one problem and configuration, kept between runs.

    Everything that does not change from query to query on one problem is
    built once here -- the parameter arrays, the two trees, the path buffer,
    the APF state and the argument tuple of the compiled chunk -- so a
    repeated query (:meth:`solve`) costs a few lines of Python and, when it
    ends in the first chunk (most easy queries), one compiled call that also
    empties the trees and seeds the random state (its ``init`` argument).  Issue 9:
    on a query of 10-100 iterations, interleaved with other work (cold
    caches), every Python statement and every freshly allocated array of
    the set-up costs 1-4 us.

    Parameters
    ----------
    problem : Problem
    cfg : BidirConfig
    bound : bool
        Call the chunk through :class:`sampling.fastcall.BoundChunk` (the
        types resolved once: worth it only for an instance that is reused).
    """

    def __init__(self, problem: Problem, cfg: BidirConfig, bound: bool = True) -> None:
        d = problem.dim
        lo, hi = problem.lo, problem.hi
        start, goal = problem.start, problem.goal
        lo_l, hi_l = lo.tolist(), hi.tolist()
        step = float(cfg.step) if cfg.step is not None else default_step(problem)
        speed = float(problem.speed)
        t_hat = math.dist(start.tolist(), goal.tolist()) / speed if math.isfinite(speed) else 0.0
        retry = float(cfg.retry_step) if 0.0 < cfg.retry_step < step else 0.0
        # (CONNECT's steps, which may all be retried ones)
        max_chain = math.ceil(math.dist(lo_l, hi_l) / (retry or step)) + 2
        fp = [0.0] * _N_PRM
        fp[P_RETRY] = retry
        ip = [0] * _N_IPRM
        fp[P_STEP], fp[P_SPEED], fp[P_THAT] = step, speed, t_hat
        g = cfg.max_pitch_deg
        fp[P_TAN_PITCH] = (
            math.tan(math.radians(g)) if d == 3 and g is not None and g < 90 else math.inf
        )
        ip[I_MODE], ip[I_CONNECT], ip[I_MAX_CHAIN] = cfg.mode, int(cfg.connect), max_chain
        n_obs = 0
        if cfg.mode == MODE_SAT:
            sat = cfg.sat
            for key, idx in (
                ("alpha", P_ALPHA),
                ("d0", P_D0),
                ("kappa_sparse", P_KS),
                ("kappa_dense", P_KD),
                ("rho_threshold", P_RHO),
                ("lam", P_LAM),
                ("cap", P_CAP),
                ("gamma", P_GAMMA),
            ):
                fp[idx] = float(sat[key])
            ip[I_ATTRACT_NEWEST] = int(bool(sat["attract_newest"]))
            ip[I_FROM_NEWEST] = int(bool(sat["from_newest"]))
            ip[I_COMBINE] = COMBINE_MIXTURE if sat["mixture"] else COMBINE_SUM
            ip[I_FALLBACK] = int(bool(sat["fallback"]))
            n_obs = int(problem.checker.packed.n)
        if n_obs:
            m = min(n_obs, 64)
            apf: tuple[np.ndarray, ...] = (
                np.ones(n_obs),
                np.zeros(n_obs, np.int64),
                np.empty(m, np.int64),
                np.empty(m),
                np.empty((m, d)),
            )
        else:  # no APF: the compiled loop never touches these (amp has length 0)
            apf = _NO_APF[d]
        self.cfg = cfg
        self.problem = problem
        self.step = step
        self.retry = retry
        self.sat = cfg.mode == MODE_SAT
        self.d0 = fp[P_D0]
        self.t_hat = t_hat
        self.need = 2 * max_chain + 4
        self.prm = np.array(fp)
        self.iprm = np.array(ip, np.int64)
        self.cnt = np.zeros(_N_CNT, np.int64)
        self.rs = np.ones(4, np.uint64)
        self.apf = apf
        self.ts = Tree(d, lo, hi, cap=1024, max_nodes=cfg.max_nodes)
        self.tg = Tree(d, lo, hi, cap=1024, max_nodes=cfg.max_nodes)
        self.path = np.empty((self.ts.cap + self.tg.cap, d))
        self.call: Any = BoundChunk(bidir_chunk) if bound else bidir_chunk
        #: The chunk's entry point once resolved (``bound`` only), called without type checks:
        #: :meth:`_bind` builds every argument with fixed types (see sampling.fastcall).
        self.fn: Any = None
        self._k_budget = -1.0
        self._k = 0
        #: The resolved planner parameters this run was built for (see :func:`reusable_run`).
        self.params: dict[str, Any] | None = None
        self._bind()

    def _bind(self) -> None:
        """(Re)build the argument tuple (after a tree grew or the path buffer was replaced)."""
        p = self.problem
        self.args = (
            self.ts.arrays,
            self.tg.arrays,
            p.checker.data,
            self.rs,
            p.lo,
            p.hi,
            p.start,
            p.goal,
            self.prm,
            self.iprm,
            self.cnt,
            *self.apf,
            self.path,
        )
        #: The chunk's two arguments: ``args`` pre-unboxed (sampling.fastcall.NativeArgs).
        native = NativeArgs(self.args)
        self.cargs = (native.blob, native.tref)
        self._native = native
        # the smallest capacity of the two trees (both empty at the start of a run)
        self.room0 = min(self.ts.cap, self.tg.cap)

    def solve(self, rng: Any, budget: float, t0: float | None = None) -> PlannerOutput:
        """One run: grow ``T_s`` and ``T_g`` until they connect or the budget / limits end.

        See :func:`run_bidirectional`; the trees of the previous run are
        emptied (their capacity kept) and the path is the same as with
        freshly allocated arrays.  ``t0``: when the solve started
        (``time.perf_counter()``; default now), e.g. before this run was
        looked up or built (:func:`reusable_run`), so that is charged too.
        """
        if t0 is None:
            t0 = time.perf_counter()  # the solve starts here: everything below is charged
        cnt = self.cnt
        cfg = self.cfg
        seed = 0
        if type(rng) is SeededStream and rng._state == rng.seed < _I63:
            seed = rng.seed  # seeded inside the chunk (sampling.tree.seed_state_nb)
            init = INIT_SEED
        else:
            self.rs[:] = rng_state(rng)
            init = INIT_STATE
        if budget == self._k_budget:  # the first chunk's size (ChunkClock's), per budget
            k = self._k
        else:
            k = int(min(max(min(FIRST_CHUNK, budget / ChunkClock.SLOW_ITERATION), 8), 65536))
            if cfg.max_iterations:
                k = min(k, cfg.max_iterations)
            self._k_budget, self._k = budget, k
        found = False
        used = 0
        if self.fn is None and needs_warmup(bidir_chunk):  # first call in this process:
            tp = time.perf_counter()  # (compilation or cache load is not charged)
            found = self.call(*self.cargs, 0, init, seed)[1] == FOUND  # empties, seeds, roots
            t0 += time.perf_counter() - tp
        elif self.room0 >= min(k, 4096) + self.need:
            # the usual case: the first chunk without any further Python
            fn = self.fn
            if fn is not None:  # the argument tuple is built here: its types never change
                used, status = fn(*self.cargs, k, init, seed)
            else:
                used, status = self.call(*self.cargs, k, init, seed)
                self.fn = getattr(self.call, "entry", None)
            found = status == FOUND
        else:  # small max_nodes: the general loop below reserves first, as before
            if init != INIT_STATE:  # the stream's words are not drawn yet: draw them once
                self.rs[:] = rng_state(rng)
            self.ts.reset()
            self.tg.reset()
            cnt.fill(0)
            if self.apf[0].shape[0]:
                self.apf[0].fill(1.0)
                self.apf[1].fill(0)
        t_first: float | None = None
        message = "time budget spent"
        if found:
            waypoints = self.path[: cnt.item(C_PATH)].copy()
            t_first = time.perf_counter() - t0
        else:
            clock = ChunkClock(budget)
            clock.t0, clock.deadline = t0, t0 + float(budget)
            if used:
                clock._last = t0
                clock.record(used)
            found, message = self._grow(clock, used > 0)
            waypoints = self.path[: cnt.item(C_PATH)].copy() if found else None
            if found:
                t_first = clock.now()
        return self._output(waypoints, t_first, message)

    def _grow(self, clock: ChunkClock, started: bool) -> tuple[bool, str]:
        """The chunks after the first: ``(found, message)``."""
        cfg = self.cfg
        ts, tg = self.ts, self.tg
        need = self.need
        while True:
            if started and clock.expired():  # (a first chunk adds the roots: it always runs)
                return False, "time budget spent"
            if cfg.max_iterations and clock.iterations >= cfg.max_iterations:
                return False, "max_iterations reached"
            k = clock.next_chunk()
            if cfg.max_iterations:
                k = min(k, cfg.max_iterations - clock.iterations)
            caps = (ts.cap, tg.cap)
            if ts.reserve(min(k, 4096) + need) < need or tg.reserve(min(k, 4096) + need) < need:
                if caps != (ts.cap, tg.cap):
                    self._bind()
                return False, "max_nodes reached"
            if self.path.shape[0] < ts.cap + tg.cap:
                self.path = np.empty((ts.cap + tg.cap, self.path.shape[1]))
            if caps != (ts.cap, tg.cap) or self.args[-1] is not self.path:
                self._bind()
            used, status = self.call(*self.cargs, k, INIT_NONE, 0)
            if status == BAD_ARGS:
                raise RuntimeError("bidir_chunk: the argument blob does not match its type")
            started = True
            clock.record(used)
            if status == FOUND:
                return True, ""

    def _output(
        self, waypoints: np.ndarray | None, t_first: float | None, message: str
    ) -> PlannerOutput:
        # one conversion, no numpy scalar (each costs microseconds with cold caches, issue 9)
        c = self.cnt.tolist()
        n_s = c[C_NODES_S]
        n_g = c[C_NODES_G]
        extra: dict[str, Any] = {
            "step": self.step,
            "nodes_start": n_s,
            "nodes_goal": n_g,
            "joins_tried": c[C_JOINS],
            "st_rejections": c[C_REJECT],
            "grafted": c[C_GRAFT],
            "t_hat_s": self.t_hat,
        }
        if self.retry > 0.0:
            extra["retry_step"] = self.retry
            extra["retried_steps"] = c[C_RETRY]
        if self.sat:
            extra["apf_evaluations"] = c[C_APF]
            extra["amplifications"] = c[C_AMP]
            extra["fallback_steps"] = c[C_FALLBACK]
            extra["d0"] = self.d0
        if t_first is not None:
            cost_history: Any = np.array([[t_first, self.prm.item(P_LENGTH)]])
        else:
            cost_history = []
            extra["message"] = f"no path: {message}"
        return PlannerOutput(
            Status.OK if t_first is not None else Status.TIMEOUT,
            waypoints,
            c[C_ITER],
            n_s + n_g,
            c[C_CHECKS],
            t_first,
            cost_history,
            extra,
        )


def run_bidirectional(
    problem: Problem,
    rng: np.random.Generator,
    budget: float,
    cfg: BidirConfig,
    reuse: bool = False,
    key: str = "bidir",
) -> tuple[PlannerOutput, Tree, Tree]:
    """Grow ``T_s`` and ``T_g`` until they connect or the budget / limits end.

    Parameters
    ----------
    problem : Problem
    rng : numpy.random.Generator or sampling.seeding.SeededStream
    budget : float
        Seconds, from the start of the call (a first call's JIT compilation excluded).
    cfg : BidirConfig
    reuse : bool
        Take the run's arrays (:class:`BidirRun`: trees, path buffer,
        parameters, APF state) from ``problem.workspace[key]`` when they were
        built for an equal ``cfg``, and leave them there for the next call,
        instead of allocating them (the registered planners do; the trees
        returned are then overwritten by the next reusing call).
    key : str
        Workspace entry of ``reuse`` (one per planner).

    Returns
    -------
    (PlannerOutput, Tree, Tree)
        The output -- ``ok`` with the waypoints ``start, ..., goal`` (shape
        (k, d), m), or ``timeout`` without a path -- and the trees ``T_s``,
        ``T_g`` for inspection.
    """
    t0 = time.perf_counter()  # (building the run's arrays is charged)
    run: BidirRun | None = problem.workspace.get(key) if reuse else None
    if run is None or run.problem is not problem or run.cfg != cfg:  # (a copied Problem)
        run = BidirRun(problem, cfg, bound=reuse)
        if reuse:
            problem.workspace[key] = run
    out = run.solve(rng, budget, t0)
    return out, run.ts, run.tg


def reusable_run(
    problem: Problem,
    key: str,
    params: dict[str, Any],
    make_cfg: Any,
) -> BidirRun:
    """The :class:`BidirRun` of planner ``key`` on ``problem`` for resolved ``params``.

    Built with ``make_cfg(problem, params) -> BidirConfig`` and kept in
    ``problem.workspace[key]`` when none was built for equal ``params``
    (compared as dicts: the configuration is not rebuilt per call).
    """
    run: BidirRun | None = problem.workspace.get(key)
    # a run binds its problem's start, goal, bounds and checker: never another problem's
    # (``copy.copy`` of a Problem shares the workspace dict)
    if run is None or run.problem is not problem or run.params != params:
        run = BidirRun(problem, make_cfg(problem, params))
        run.params = dict(params)
        problem.workspace[key] = run
    return run


# ----------------------------------------------------------------------------
# registered planners
# ----------------------------------------------------------------------------

#: Parameters shared by the bidirectional planners.
COMMON_PARAMS = (
    Param(
        "step",
        None,
        "m",
        lo=0.0,
        lo_open=True,
        doc="edge length delta; default 1/20 of the sampling-box diagonal",
    ),
    Param("max_nodes", 200_000, "1", lo=2, doc="size limit of each tree"),
    Param("max_iterations", 0, "1", lo=0, doc="iteration limit, 0 = none (budget only)"),
)

#: Default edge length of ``rrt-connect`` as a fraction of the sampling-box diagonal D:
#: OMPL RRTConnect's default range (0.2 x the space's maximum extent, which is D for a box).
CONNECT_RANGE = 0.2

#: ``rrt-connect``'s parameters: :data:`COMMON_PARAMS` with OMPL's range as the default step.
CONNECT_PARAMS = (
    Param(
        "step",
        None,
        "m",
        lo=0.0,
        lo_open=True,
        doc="edge length (range) delta; default 0.2 x the sampling-box diagonal (OMPL's range)",
    ),
    Param(
        "retry_step",
        0.0,
        "m",
        lo=0.0,
        doc="a blocked step longer than this is retried once at this length (e.g. 1/20 of the "
        "sampling-box diagonal for narrow passages); 0 = off",
    ),
    *COMMON_PARAMS[1:],
)


def connect_step(problem: Problem) -> float:
    """Default edge length of ``rrt-connect``: ``CONNECT_RANGE`` x the sampling-box diagonal (m).

    OMPL RRTConnect's default range.  Measured against the former default
    D/20 (``tools/front_probe.py``, 20 seeds interleaved with OMPL; see
    docs/benchmarks.md, issue 9 third round): 4-9x fewer nodes and 1.3-2x
    less time to the first solution on the easy scenes, unchanged on the
    narrow corridors (60 / 30 seeds: 25.7 vs 24.2 ms, 22.3 vs 23.6 ms).
    """
    return CONNECT_RANGE * math.dist(problem.lo.tolist(), problem.hi.tolist())


@register_planner(
    "birrt",
    params=COMMON_PARAMS,
    summary="B-RRT (paper 001 §1.2): two trees, one step each per iteration",
)
def plan_birrt(
    problem: Problem, rng: np.random.Generator, budget: float, stop: str, params: dict[str, Any]
) -> PlannerOutput:
    """B-RRT as paper 001 §1.2 describes it (see the module docstring).

    Each iteration extends one tree a step towards a uniform sample and the
    other a step towards the first tree's newest node; the trees swap roles.
    ``stop`` is ignored (the first connection is returned).
    """
    t0 = time.perf_counter()  # the solve starts: looking up / building the run is charged
    return reusable_run(problem, "birrt", params, _brrt_config).solve(rng, budget, t0)


def _brrt_config(problem: Problem, params: dict[str, Any]) -> BidirConfig:
    return BidirConfig(
        MODE_BRRT, False, params["step"], params["max_nodes"], params["max_iterations"]
    )


@register_planner(
    "rrt-connect",
    params=CONNECT_PARAMS,
    summary="RRT-Connect (Kuffner & LaValle 2000): EXTEND + greedy CONNECT",
)
def plan_rrt_connect(
    problem: Problem, rng: np.random.Generator, budget: float, stop: str, params: dict[str, Any]
) -> PlannerOutput:
    """RRT-Connect (Kuffner & LaValle 2000), see the module docstring.

    EXTEND one tree towards a uniform sample; unless trapped, CONNECT the
    other greedily (repeated steps) to the new node; swap.  ``stop`` is
    ignored (the first connection is returned).  The default step (range)
    is OMPL RRTConnect's, 0.2 x the sampling-box diagonal
    (:func:`connect_step`); ``birrt`` and ``sat-rrt`` keep D/20.
    """
    t0 = time.perf_counter()  # the solve starts: looking up / building the run is charged
    return reusable_run(problem, "rrt-connect", params, _connect_config).solve(rng, budget, t0)


def _connect_config(problem: Problem, params: dict[str, Any]) -> BidirConfig:
    step = params["step"] if params["step"] is not None else connect_step(problem)
    return BidirConfig(
        MODE_CONNECT,
        True,
        step,
        params["max_nodes"],
        params["max_iterations"],
        retry_step=float(params["retry_step"]),
    )
