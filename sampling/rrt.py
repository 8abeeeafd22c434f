"""Single-tree planners: RRT, goal-biased RRT, RRT* and the improved RRT* of paper 000.

Registered names: ``rrt``, ``goal-rrt``, ``rrt-star``, ``improved-rrt-star``.
They are one compiled growth loop (:func:`_grow_chunk`) with pluggable
sampling (goal bias) and an optional optimising step (choose-parent + rewire),
composed rather than subclassed; the improved RRT* adds greedy pruning
(:func:`sampling.pruning.prune`) as a post-process.

Iteration (all compiled, :mod:`sampling.tree` storage)
-------------------------------------------------------
1. Sample ``q``: the goal with probability ``p0`` (see *Goal bias*), else
   uniform in the sampling box ``[lo, hi]`` (the bounds, narrowed in z to the
   altitude band).
2. ``x_near = nearest(q)``; ``x_new = x_near + min(1, step/|q - x_near|)(q - x_near)``.
   For a goal sample ``x_near`` is the node nearest to the goal, which the
   loop keeps up to date as nodes are added (no query), and in a static
   scene a goal sample whose step is the one already found to end in an
   obstacle is skipped without a test (the same node, the same ``x_new``).
3. RRT: keep ``x_new`` if the state is free at its arrival time and the edge
   is free (below).  RRT*: in a static scene one point test of ``x_new``
   comes first (a blocked ``x_new`` costs no neighbour query and no edge
   test); then among the nodes within ``r_n`` of ``x_new`` (plus
   ``x_near``) choose the parent minimising ``cost(x) + |x - x_new|`` whose
   edge is free (candidates tried in increasing cost, the first free one
   wins), then rewire every neighbour ``x`` with
   ``cost(x_new) + |x_new - x| < cost(x)`` through ``x_new`` when that edge is
   free; the cost change is propagated to all descendants of ``x``.
4. Goal connection: when ``|x_new - goal| <= goal_tolerance`` and the straight
   edge to the goal is free, the goal joins the tree (or, if it already has,
   is re-attached when that is cheaper).  The goal node is a leaf: it is not
   offered as a nearest neighbour or rewiring neighbour, and the returned path
   always ends exactly at ``scene.goal``.

RRT* radius (Karaman & Frazzoli 2011, Thm. 38)
----------------------------------------------
.. math::

    r_n = \\min\\Bigl(\\gamma \\bigl(\\tfrac{\\log n}{n}\\bigr)^{1/d},\\ \\eta\\,\\mathrm{step}\\Bigr),
    \\qquad
    \\gamma = f_\\gamma \\cdot 2\\bigl(1 + \\tfrac1d\\bigr)^{1/d}
              \\Bigl(\\frac{\\mu(X_{free})}{\\zeta_d}\\Bigr)^{1/d},

with ``n`` the number of (grid-indexed) tree nodes, ``zeta_d`` the volume of
the unit d-ball (pi in 2D, 4 pi / 3 in 3D) and ``mu(X_free)`` taken as the
volume of the sampling box (an upper bound, so the radius errs large, which
keeps the guarantee).  ``f_gamma = gamma_factor`` (default 1.1; asymptotic
optimality needs ``f_gamma > 1``), ``eta`` default 2 (so the neighbourhood
reaches two steps early on; OMPL uses 1).

Goal bias ``p0`` (paper 000, §2.1)
----------------------------------
``p(Q_rand = Q_goal) = p0``.

* ``rrt``: ``p0 = 0`` (pure uniform sampling).
* ``goal-rrt``: ``p0 = goal_bias``, default 0.05 (LaValle's usual 5 %).
* ``rrt-star``: ``p0 = goal_bias``, default 0 (plain RRT*).
* ``improved-rrt-star``, ``bias=``

  - ``"uniform-p0"`` (the paper's, read literally): a fresh ``p0 ~ U(0, 1)`` every
    iteration, then the sample is the goal with probability ``p0``.  Note
    that, the draws being independent, the marginal probability of a goal
    sample is ``E[p0] = 1/2``: read literally, the paper's "dynamic" bias is
    statistically the same as a fixed bias of 0.5.  We implement it literally
    (two uniforms per iteration) so the random stream is the paper's.
  - ``"fixed"``: ``p0 = goal_bias`` (default 0.5, the same marginal rate).
  - ``"decaying"`` (default since issue 9's third round): ``p0_k = goal_bias *
    2^(-k / bias_half_life)`` at iteration ``k`` (0.5 halving every 500) --
    goal-greedy early (fast first solution), uniform later (goal samples no
    longer help RRT* improve a path once the goal is connected, and in a
    narrow passage they pile the tree against the wall).  A bias that really
    changes during the run, as the paper's "dynamic" suggests.  Measured
    (``tools/front_bias_length.py``, ``tools/front_probe.py``): the pruned
    length at 0.2 s within -0.2 .. +0.12 % of ``uniform-p0`` on the seven
    static ``vs-ompl`` scenes (20 seeds), and the slowest of 40 seeds on the
    narrow corridors 74-86 ms (at most 10,410 iterations) instead of
    430-560 ms (26,000-34,000).

Moving obstacles
----------------
Every state is checked at its arrival time ``t = cost / problem.speed``
(``speed = inf`` for static scenes, so ``t = 0``), every edge with
``segment_free_nb(data, a, b, t_a, t_b)`` (times linear along the edge).
Rewiring changes the arrival times of the whole subtree below the rewired
node (all by the same ``-delta / speed``), so in a scene with moving
obstacles a rewire is accepted only if every edge of that subtree is still
free at the shifted times; subtrees larger than ``_MAX_SUBTREE`` nodes are not
rewired (a loss of optimality, never of safety).

Time budget and statistics
--------------------------
Growth runs in compiled chunks (:class:`sampling.tree.ChunkClock`).  The
clock and the budget start when the planner function starts: tree
allocation, seeding, every chunk and the extraction of the path are
charged; only the one-off JIT compilation / cache load of the first call in
a process is not.  ``stop="first"`` returns at the first solution, and
``time_to_first_s`` is then the time until its waypoints are extracted (as
OMPL's ``solve`` returns its path); the improved RRT*'s pruning runs after
that, a post-process like OMPL's ``PathSimplifier`` (its time is
``extra["prune_time_s"]``).  ``stop="budget"`` keeps improving until the
budget, the node limit or ``max_iterations`` is reached, recording
``cost_history`` (time of an improvement inside a chunk is interpolated
linearly over the chunk, error below one chunk, ~2 ms).
``collision_checks`` counts calls of the point and segment kernels.  Random
numbers are drawn inside the compiled loop (:func:`sampling.tree.rand_uniform`,
seeded from the planner's generator), so the same seed gives the same
iterations whatever the chunk sizes; with ``stop="first"`` (or ``max_iterations``)
the path is identical run to run.  Without a path when the budget (or node or
iteration limit) ends: status ``timeout``, no path.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numba import njit

from sampling.api import PlannerOutput, Problem
from sampling.registry import Param, register_planner
from sampling.tree import (
    META_NGRID,
    ChunkClock,
    Tree,
    TreeArrays,
    _inline,
    add_node,
    dist,
    near,
    nearest,
    needs_warmup,
    propagate,
    rand_uniform,
    rng_state,
    set_parent,
    stack_vec,
    steer,
    write_path,
)
from trajopt.core.status import Status
from trajopt.world import numba_boot
from trajopt.world.kernels import point_free_nb, segment_free_nb

numba_boot.ensure()  # before any of this module's functions can compile

__all__ = ["default_step", "gamma_rrt_star", "run_single_tree"]

#: Largest subtree whose edges are re-verified for a rewire when obstacles move.
_MAX_SUBTREE = 4096

# bias modes of the compiled loop
_BIAS_FIXED, _BIAS_UNIFORM, _BIAS_DECAY = 0, 1, 2
_BIAS_CODES = {"fixed": _BIAS_FIXED, "uniform-p0": _BIAS_UNIFORM, "decaying": _BIAS_DECAY}

# indices of the int64 loop state
_S_ITER, _S_GOAL, _S_CHECKS, _S_NHIST, _S_REWIRES = 0, 1, 2, 3, 4
# the node nearest to the goal (-1: not known yet), the node whose step towards
# the goal is known to end in an obstacle (-1: none)
_S_GNEAR, _S_GBLOCK = 5, 6
# the root-goal edge was tried (0: not yet); rows of the path written on return
_S_INIT, _S_PATH = 7, 8
_N_STATE = 9
# indices of the float64 loop state
_F_BEST, _F_GDIST2 = 0, 1  # best cost; squared distance of node _S_GNEAR to the goal


def default_step(problem: Problem) -> float:
    """Default edge length: 1/20 of the sampling-box diagonal (m).

    ``|hi - lo| / 20`` -- 14.1 m on a 200 m x 200 m map, 1.7 m in a
    20 m cube.
    """
    return math.dist(problem.lo.tolist(), problem.hi.tolist()) / 20.0


def unit_ball_volume(d: int) -> float:
    """``zeta_d = pi^(d/2) / Gamma(d/2 + 1)``: pi in 2D, 4 pi / 3 in 3D."""
    return math.pi ** (d / 2.0) / math.gamma(d / 2.0 + 1.0)


def gamma_rrt_star(lo: np.ndarray, hi: np.ndarray, factor: float = 1.1) -> float:
    """RRT* radius constant of Karaman & Frazzoli (2011) for the box ``[lo, hi]``.

    ``gamma = factor * 2 (1 + 1/d)^(1/d) (mu / zeta_d)^(1/d)`` with ``mu`` the
    box volume (m^d); returns metres.
    """
    d = len(lo)
    mu = float(np.prod(np.asarray(hi, float) - np.asarray(lo, float)))
    return factor * 2.0 * (1.0 + 1.0 / d) ** (1.0 / d) * (mu / unit_ball_volume(d)) ** (1.0 / d)


# ----------------------------------------------------------------------------
# compiled loop
# ----------------------------------------------------------------------------


@_inline
def _dist2(a: np.ndarray, b: np.ndarray) -> float:
    s = 0.0
    for i in range(min(a.shape[0], 3)):
        e = a[i] - b[i]
        s += e * e
    return s


@_inline
def _tof(c: float, speed: float) -> float:
    return c / speed if math.isfinite(speed) else 0.0


@_inline
def _better(c: float, best: float) -> bool:
    """``c`` improves on ``best`` by more than a relative 1e-9 (any finite c beats inf)."""
    if not math.isfinite(best):
        return True
    return c < best - 1e-9 * (1.0 + best)


@_inline
def _subtree_free(
    tr: TreeArrays,
    data: Any,
    i: int,
    delta: float,
    speed: float,
    stack: np.ndarray,
    state: np.ndarray,
    limit: int,
) -> bool:
    """All edges strictly below ``i`` free with every time shifted by ``-delta/speed``."""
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
        count += 1
        if count > limit:
            return False
        p = tr.parent[c]
        tp = _tof(tr.cost[p] - delta, speed)
        tc = _tof(tr.cost[c] - delta, speed)
        state[_S_CHECKS] += 1
        if not segment_free_nb(data, tr.pos[p], tr.pos[c], tp, tc):
            return False
        g = tr.first_child[c]
        while g >= 0:
            stack[top] = g
            top += 1
            g = tr.next_sibling[g]
    return True


@njit(cache=True, _nrt=False)
def _grow_chunk(
    tr: TreeArrays,
    data: Any,
    rs: np.ndarray,
    k_iter: int,
    state: np.ndarray,
    fstate: np.ndarray,
    goal: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    step: float,
    speed: float,
    goal_tol: float,
    star: bool,
    gamma: float,
    eta: float,
    bias_mode: int,
    goal_bias: float,
    half_life: float,
    stop_first: bool,
    moving: bool,
    nbuf: np.ndarray,
    cbuf: np.ndarray,
    stack: np.ndarray,
    hist_it: np.ndarray,
    hist_cost: np.ndarray,
    path: np.ndarray,
) -> tuple[int, bool]:
    """Run up to ``k_iter`` iterations; return ``(used, solved_and_stop)``.

    The first call with ``k_iter >= 0`` first tries the straight edge from the
    root to the goal when they are within ``goal_tol`` (the goal joins the
    tree as the root's child when it is free); ``k_iter < 0`` does nothing
    (it compiles or loads the function).  Whenever the goal is in the tree on
    return, its path root .. goal is written to ``path`` (room for every node)
    and its number of rows to ``state[_S_PATH]``.

    Preconditions: room for ``k_iter`` nodes, plus the goal node while it is
    not in the tree; ``hist_it`` / ``hist_cost`` hold ``k_iter + 1`` entries.
    Every iteration draws, from the xoshiro256** state ``rs``
    (:func:`sampling.tree.rand_uniform`): the ``p0`` draw (``uniform-p0``
    only), the goal test, then the ``d`` coordinates unless the sample is the
    goal.
    """
    d = min(goal.shape[0], 3)
    q = stack_vec(d)
    xnew = stack_vec(d)
    n_hist = 0
    eps = 1e-9
    used = max(k_iter, 0)
    done = False
    if state[_S_INIT] == 0 and k_iter >= 0:
        state[_S_INIT] = 1
        # the start may already see the goal
        d0 = dist(tr.pos[0], goal)
        if d0 <= goal_tol:
            t_g = _tof(d0, speed)
            state[_S_CHECKS] += 1
            if segment_free_nb(data, tr.pos[0], goal, 0.0, t_g):
                state[_S_GOAL] = add_node(tr, goal, np.int64(0), d0, t_g, False)  # (see add_node)
                fstate[_F_BEST] = d0
    for it in range(k_iter):
        k = state[_S_ITER]
        state[_S_ITER] = k + 1
        # --- sample (paper 000 §2.1: p(Q_rand = Q_goal) = p0)
        if bias_mode == _BIAS_UNIFORM:
            p0 = rand_uniform(rs)
        elif bias_mode == _BIAS_DECAY:
            p0 = goal_bias * 2.0 ** (-k / half_life)
        else:
            p0 = goal_bias
        to_goal = p0 > 0.0 and rand_uniform(rs) < p0
        if to_goal:
            for i in range(d):
                q[i] = goal[i]
            # the nearest node to the goal is kept up to date as nodes are
            # added (nodes never move), so a goal sample needs no query
            if state[_S_GNEAR] < 0:
                g = nearest(tr, goal)
                state[_S_GNEAR] = g
                fstate[_F_GDIST2] = _dist2(tr.pos[g], goal)
            inear = state[_S_GNEAR]
            if inear == state[_S_GBLOCK]:
                continue  # the same step as before, whose end is in an obstacle
        else:
            for i in range(d):
                q[i] = lo[i] + rand_uniform(rs) * (hi[i] - lo[i])
            inear = nearest(tr, q)
        dn = steer(tr.pos[inear], q, step, xnew)
        if dn <= 1e-12:
            continue
        # --- choose parent
        parent = -1
        cnew = 0.0
        tnew = 0.0
        m = 0
        if not star:
            c = tr.cost[inear] + dn
            t = _tof(c, speed)
            state[_S_CHECKS] += 1
            if point_free_nb(data, xnew, t):  # a fifth of the edge test; rejects most
                state[_S_CHECKS] += 1
                if segment_free_nb(data, tr.pos[inear], xnew, tr.time[inear], t):
                    parent = inear
                    cnew = c
                    tnew = t
            elif to_goal and not moving:
                state[_S_GBLOCK] = inear
        else:
            if not moving:
                # one point test rejects a blocked x_new before the neighbour
                # query and any segment test
                state[_S_CHECKS] += 1
                if not point_free_nb(data, xnew, 0.0):
                    if to_goal:
                        state[_S_GBLOCK] = inear
                    continue
            ng = tr.meta[META_NGRID]
            r = eta * step
            if ng > 1:
                r = min(r, gamma * (math.log(ng) / ng) ** (1.0 / d))
            m = near(tr, xnew, r, nbuf)
            has_near = False
            for j in range(m):
                if nbuf[j] == inear:
                    has_near = True
                    break
            if not has_near:
                nbuf[m] = inear
                m += 1
            for j in range(m):
                cbuf[j] = tr.cost[nbuf[j]] + dist(tr.pos[nbuf[j]], xnew)
            # candidates in increasing cost (ties: lower index first), the
            # first free edge wins: a lazy selection sort, as the first or
            # second candidate usually wins
            for _try in range(m):
                jm = -1
                cm = np.inf
                for j in range(m):
                    if cbuf[j] < cm:
                        cm = cbuf[j]
                        jm = j
                if jm < 0:
                    break
                cbuf[jm] = np.inf
                j = nbuf[jm]
                t = _tof(cm, speed)
                state[_S_CHECKS] += 1
                if segment_free_nb(data, tr.pos[j], xnew, tr.time[j], t):
                    parent = j
                    cnew = cm
                    tnew = t
                    break
        if parent < 0:
            continue
        inew = add_node(tr, xnew, parent, cnew, tnew, True)
        if state[_S_GNEAR] >= 0:
            dg2 = _dist2(xnew, goal)
            if dg2 < fstate[_F_GDIST2]:
                state[_S_GNEAR] = inew
                fstate[_F_GDIST2] = dg2
        gidx = state[_S_GOAL]
        # --- rewire (RRT*)
        if star:
            for jj in range(m):
                j = nbuf[jj]
                if j == parent:
                    continue
                c = cnew + dist(xnew, tr.pos[j])
                if c >= tr.cost[j] - eps * (1.0 + tr.cost[j]):
                    continue
                t = _tof(c, speed)
                state[_S_CHECKS] += 1
                if not segment_free_nb(data, xnew, tr.pos[j], tnew, t):
                    continue
                if moving:
                    delta = tr.cost[j] - c
                    if not _subtree_free(tr, data, j, delta, speed, stack, state, _MAX_SUBTREE):
                        continue
                set_parent(tr, j, inew)
                tr.cost[j] = c
                tr.time[j] = t
                propagate(tr, j, speed, stack)
                state[_S_REWIRES] += 1
            if gidx >= 0 and _better(tr.cost[gidx], fstate[_F_BEST]):
                fstate[_F_BEST] = tr.cost[gidx]
                hist_it[n_hist] = k
                hist_cost[n_hist] = tr.cost[gidx]
                n_hist += 1
        # --- goal connection
        dg = dist(xnew, goal)
        if dg <= goal_tol:
            c = cnew + dg
            if _better(c, fstate[_F_BEST]):
                t = _tof(c, speed)
                ok = True
                if dg > 0.0:
                    state[_S_CHECKS] += 1
                    ok = segment_free_nb(data, xnew, goal, tnew, t)
                if ok:
                    if gidx < 0:
                        gidx = add_node(tr, goal, inew, c, t, False)
                        state[_S_GOAL] = gidx
                    else:
                        set_parent(tr, gidx, inew)
                        tr.cost[gidx] = c
                        tr.time[gidx] = t
                    fstate[_F_BEST] = c
                    if n_hist > 0 and hist_it[n_hist - 1] == k:
                        hist_cost[n_hist - 1] = c
                    else:
                        hist_it[n_hist] = k
                        hist_cost[n_hist] = c
                        n_hist += 1
        if stop_first and state[_S_GOAL] >= 0:
            used = it + 1
            done = True
            break
    state[_S_NHIST] = n_hist
    if state[_S_GOAL] >= 0:  # (one call site of the path writer)
        state[_S_PATH] = write_path(tr, state[_S_GOAL], path, False)
    return used, done


# ----------------------------------------------------------------------------
# Python driver
# ----------------------------------------------------------------------------


def run_single_tree(
    problem: Problem,
    rng: np.random.Generator,
    budget: float,
    stop: str,
    *,
    step: float | None,
    goal_tolerance: float | None,
    max_nodes: int,
    max_iterations: int = 0,
    star: bool = False,
    bias: str = "fixed",
    goal_bias: float = 0.0,
    bias_half_life: float = 500.0,
    gamma_factor: float = 1.1,
    eta: float = 2.0,
) -> tuple[PlannerOutput, Tree]:
    """Grow one tree from ``problem.start`` until solved / budget / limits.

    Parameters
    ----------
    problem : Problem
    rng : numpy.random.Generator
    budget : float
        Seconds, from the start of the call (a first call's JIT compilation excluded).
    stop : {"first", "budget"}
    step : float or None
        Edge length (m); ``None`` -> :func:`default_step`.
    goal_tolerance : float or None
        Connection radius to the goal (m); ``None`` -> ``step``.
    max_nodes : int
        Tree size limit (including root and goal).
    max_iterations : int
        Iteration limit, 0 = none.
    star : bool
        Choose-parent + rewire (RRT*).
    bias : {"fixed", "uniform-p0", "decaying"}
    goal_bias, bias_half_life, gamma_factor, eta : float
        See the module docstring.

    Returns
    -------
    (PlannerOutput, Tree)
        The output (unpruned path) and the tree, for inspection.
    """
    clock = ChunkClock(budget)  # the solve starts here: everything below is charged
    cold = needs_warmup(_grow_chunk)
    if cold:  # first call in this process: compilation or cache load is not charged
        clock.pause()
    d = problem.dim
    lo = np.ascontiguousarray(problem.lo, dtype=float)
    hi = np.ascontiguousarray(problem.hi, dtype=float)
    goal = np.ascontiguousarray(problem.goal, dtype=float)
    start = np.ascontiguousarray(problem.start, dtype=float)
    step_v = float(step) if step is not None else default_step(problem)
    tol = float(goal_tolerance) if goal_tolerance is not None else step_v
    speed = float(problem.speed)
    moving = bool(problem.has_moving)
    data = problem.checker.data
    gamma = gamma_rrt_star(lo, hi, gamma_factor)
    tree = Tree(d, lo, hi, cap=1024, max_nodes=max_nodes)
    tree.add_root(start, 0.0)
    state = np.zeros(_N_STATE, np.int64)
    state[_S_GOAL] = -1
    state[_S_GNEAR] = -1
    state[_S_GBLOCK] = -1
    fstate = np.array([np.inf, np.inf])
    bias_code = _BIAS_CODES[bias]
    rs = rng_state(rng)
    stop_first = stop == "first"
    cbuf = np.empty(tree.cap)
    hist_it = np.empty(1, np.int64)
    hist_cost = np.empty(1)
    path = np.empty((tree.cap, d))

    def chunk(k: int) -> tuple[int, bool]:
        return _grow_chunk(
            tree.arrays,
            data,
            rs,
            k,
            state,
            fstate,
            goal,
            lo,
            hi,
            step_v,
            speed,
            tol,
            star,
            gamma,
            eta,
            bias_code,
            float(goal_bias),
            float(bias_half_life),
            stop_first,
            moving,
            tree.work,
            cbuf,
            tree.work2,
            hist_it,
            hist_cost,
            path,
        )

    if cold:
        chunk(-1)  # compiles (or loads) the loop, runs nothing
        clock.resume()
    extra: dict[str, Any] = {"step": step_v, "goal_tolerance": tol}
    if star:
        extra["gamma"] = gamma
    history: list[tuple[float, float]] = []
    t_first: float | None = None
    message = ""
    # the start may already see the goal (the loop's first call tries that edge)
    d0 = float(np.linalg.norm(goal - start))
    if d0 <= tol:
        tree.reserve(1)
        chunk(0)
        if state[_S_GOAL] >= 0:
            t_first = clock.now()
            history.append((t_first, d0))
    while state[_S_GOAL] < 0 or stop == "budget":
        if clock.expired():
            message = "time budget spent"
            break
        if max_iterations and clock.iterations >= max_iterations:
            message = "max_iterations reached"
            break
        k = clock.next_chunk()
        if max_iterations:
            k = min(k, max_iterations - clock.iterations)
        goal_slot = 1 if state[_S_GOAL] < 0 else 0  # keep room for the goal node
        room = tree.reserve(k + goal_slot)
        k = min(k, room - goal_slot)
        if k <= 0:
            message = "max_nodes reached"
            break
        if cbuf.shape[0] < tree.cap:
            cbuf = np.empty(tree.cap)
            path = np.empty((tree.cap, d))
        if hist_it.shape[0] < k + 1:
            hist_it = np.empty(k + 1, np.int64)
            hist_cost = np.empty(k + 1)
        it0 = int(state[_S_ITER])
        t_start = clock.now()
        used, done = chunk(k)
        t_end = clock.record(used)
        for h in range(int(state[_S_NHIST])):
            frac = (int(hist_it[h]) - it0 + 1) / max(used, 1)
            th = t_end if done else t_start + frac * (t_end - t_start)
            history.append((th, float(hist_cost[h])))
            if t_first is None:
                t_first = th
        if done:
            break
    gidx = int(state[_S_GOAL])
    waypoints = None
    if gidx >= 0:
        waypoints = path[: int(state[_S_PATH])].copy()  # written by the last chunk
        if stop_first:
            # time to the first solution: the path is extracted, as OMPL's solve returns it
            t_first = clock.now()
            history = [(t_first, float(tree.arrays.cost[gidx]))]
    extra["rewires"] = int(state[_S_REWIRES])
    extra["tree_bytes"] = tree.nbytes()
    extra["nn_visited"] = int(tree.arrays.meta[3])
    if waypoints is None:
        extra["message"] = f"no path: {message}"
    out = PlannerOutput(
        status=Status.OK if waypoints is not None else Status.TIMEOUT,
        waypoints=waypoints,
        iterations=clock.iterations,
        nodes=tree.n,
        collision_checks=int(state[_S_CHECKS]),
        time_to_first_s=t_first,
        cost_history=history,
        extra=extra,
    )
    return out, tree


# ----------------------------------------------------------------------------
# registered planners
# ----------------------------------------------------------------------------

_COMMON = (
    Param(
        "step",
        None,
        "m",
        lo=0.0,
        lo_open=True,
        doc="edge length; default 1/20 of the sampling-box diagonal",
    ),
    Param(
        "goal_tolerance",
        None,
        "m",
        lo=0.0,
        lo_open=True,
        doc="a node this close to the goal tries a straight edge to it; default step",
    ),
    Param("max_nodes", 200_000, "1", lo=2, doc="tree size limit (root and goal included)"),
    Param("max_iterations", 0, "1", lo=0, doc="iteration limit, 0 = none (budget only)"),
)
_STAR = (
    Param(
        "gamma_factor",
        1.1,
        "1",
        lo=0.0,
        lo_open=True,
        doc="r_n = min(f*gamma*(log n/n)^(1/d), eta*step), gamma of Karaman-Frazzoli; f > 1",
    ),
    Param("eta", 2.0, "1", lo=0.0, lo_open=True, doc="neighbourhood cap in steps"),
)


def _out_only(
    problem: Problem, rng: np.random.Generator, budget: float, stop: str, **kw: Any
) -> PlannerOutput:
    return run_single_tree(problem, rng, budget, stop, **kw)[0]


@register_planner("rrt", params=_COMMON, summary="RRT (LaValle 1998), uniform sampling")
def plan_rrt(
    problem: Problem, rng: np.random.Generator, budget: float, stop: str, params: dict[str, Any]
) -> PlannerOutput:
    """RRT (LaValle 1998): uniform sampling, no goal bias, nearest + steer."""
    return _out_only(problem, rng, budget, stop, **params, bias="fixed", goal_bias=0.0)


@register_planner(
    "goal-rrt",
    params=(
        *_COMMON,
        Param(
            "goal_bias",
            0.05,
            "1",
            lo=0.0,
            hi=1.0,
            doc="p0: probability that the sample is the goal",
        ),
    ),
    summary="goal-biased RRT (fixed p0, default 0.05)",
)
def plan_goal_rrt(
    problem: Problem, rng: np.random.Generator, budget: float, stop: str, params: dict[str, Any]
) -> PlannerOutput:
    """Goal-biased RRT: the sample is the goal with fixed probability ``goal_bias``."""
    return _out_only(problem, rng, budget, stop, **params, bias="fixed")


@register_planner(
    "rrt-star",
    params=(
        *_COMMON,
        *_STAR,
        Param(
            "goal_bias", 0.0, "1", lo=0.0, hi=1.0, doc="p0: probability that the sample is the goal"
        ),
    ),
    summary="RRT* (Karaman & Frazzoli 2011)",
)
def plan_rrt_star(
    problem: Problem, rng: np.random.Generator, budget: float, stop: str, params: dict[str, Any]
) -> PlannerOutput:
    """RRT* (Karaman & Frazzoli 2011): choose-parent + rewire within ``r_n``."""
    return _out_only(problem, rng, budget, stop, **params, star=True, bias="fixed")


@register_planner(
    "improved-rrt-star",
    params=(
        *_COMMON,
        *_STAR,
        Param(
            "bias",
            "decaying",
            "",
            choices=("uniform-p0", "fixed", "decaying"),
            doc="p0 halving every bias_half_life iterations from goal_bias (default), "
            "p0 ~ U(0,1) per iteration (paper 000 §2.1 read literally), or fixed goal_bias",
        ),
        Param(
            "goal_bias", 0.5, "1", lo=0.0, hi=1.0, doc="p0 for bias=fixed, p0 at k=0 for decaying"
        ),
        Param(
            "bias_half_life",
            500.0,
            "1",
            lo=0.0,
            lo_open=True,
            doc="iterations to halve p0 for bias=decaying",
        ),
        Param("prune", True, "", doc="greedy redundant-node pruning of the path (paper 000 §2.2)"),
        Param(
            "prune_mode",
            "furthest",
            "",
            choices=("furthest", "paper"),
            doc="furthest free later waypoint, or the one before the first blocked",
        ),
        Param(
            "shortcut",
            True,
            "",
            doc="after pruning, partial shortcuts through points inside segments "
            "(sampling.shortcut; not in paper 000)",
        ),
    ),
    summary="improved RRT* (paper 000): goal bias (default decaying) + greedy pruning",
)
def plan_improved_rrt_star(
    problem: Problem, rng: np.random.Generator, budget: float, stop: str, params: dict[str, Any]
) -> PlannerOutput:
    """Improved RRT* of paper 000: RRT* + dynamic goal bias (§2.1) + greedy pruning (§2.2).

    The default goal bias is ``bias="decaying"`` (goal-greedy early, uniform later), this
    project's choice, not the paper's literal reading: the paper's per-iteration
    ``p0 ~ U(0, 1)`` (``bias="uniform-p0"``) makes half of all samples the goal, which in a
    narrow corridor piles extensions against the wall (20 seeds there: slowest 427-562 ms
    against 74-86 ms, with the same pruned lengths at 0.2 s; ``docs/planners.md``).
    The Bezier smoothing of §2.3 belongs to the back end, not here.  With
    ``prune=True`` the returned waypoints are the pruned path; the tree's
    (unpruned) cost stays in ``cost_history`` and ``extra["unpruned_length"]``.
    """
    from sampling.pruning import prune

    p = dict(params)
    do_prune = bool(p.pop("prune"))
    mode = str(p.pop("prune_mode"))
    do_shortcut = bool(p.pop("shortcut"))
    out = _out_only(problem, rng, budget, stop, **p, star=True)
    if do_prune and out.waypoints is not None:
        w = out.waypoints
        out.extra["unpruned_length"] = float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())
        out.extra["unpruned_waypoints"] = int(w.shape[0])
        t_prune = time.perf_counter()
        pruned = prune(w, problem.checker, t0=0.0, speed=problem.speed, mode=mode)
        if do_shortcut:
            from sampling.shortcut import shorten

            pruned = shorten(pruned, problem.checker, t0=0.0, speed=problem.speed)
        # post-processing of the first (tree) solution, like OMPL's PathSimplifier
        # after solve: not part of time_to_first_s
        out.extra["prune_time_s"] = time.perf_counter() - t_prune
        out.waypoints = pruned
        out.extra["pruned_length"] = float(np.linalg.norm(np.diff(pruned, axis=0), axis=1).sum())
    return out
