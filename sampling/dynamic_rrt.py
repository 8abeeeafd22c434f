"""Dynamic RRT: DRRT (Ferguson, Kalra & Stentz 2006) for predictable moving obstacles.

Registered name: ``dynamic-rrt``.  Paper 001 compares against a "Dynamic RRT"
without defining it; we use the standard one: D. Ferguson, N. Kalra and
A. Stentz, "Replanning with RRTs", ICRA 2006 (DRRT).  DRRT grows a tree
*rooted at the goal* towards the vehicle (so the tree stays valid while the
vehicle moves), and when the world changes it does not replan from scratch:
it **trims** every node whose edge became invalid together with its whole
subtree, and **regrows** (repairs) the remaining tree.

Our obstacles move at known constant velocities, so what changes is not the
world but *when* the vehicle is where.  In a goal-rooted tree the arrival
time at a node depends on the start-side part of the path, which is not in
the tree; so each node is time-stamped against the current estimate
``T_hat`` of the total flight time:

.. math::

    \\tau(y) = \\max\\bigl(0,\\ \\hat T - g_y / v\\bigr),

with ``g_y`` the cost-to-go of ``y`` (path length to the goal along the tree,
m) and ``v = problem.speed`` (m/s); initially ``T_hat = |goal - start| / v``
(the straight line).  Every state and edge is checked at these stamps.

Iteration
---------
1. ``q`` = the start with probability ``bias``, else uniform in the sampling
   box; ``x_new = steer(nearest(q), q)``; added if free at ``tau``.
2. If ``|x_new - start| <= step`` and the segment ``start -> x_new`` is free at
   its true times ``[0, |start - x_new| / v]``, the candidate path
   ``start, x_new, parent(x_new), ..., goal`` (length ``L``) is validated at
   its **true** arrival times ``t(y) = (L - g_y) / v``.
3. Valid: done.  Invalid -- a moving obstacle crosses an edge at the time it
   would be flown -- **repair**: ``T_hat <- L / v`` (the candidate's flight
   time is the best estimate now; on the candidate the stamps then equal the
   true times), every node is re-stamped, every edge of the tree is
   re-checked at the new stamps, and each node whose edge is invalid is
   trimmed with its subtree (DRRT's invalidation + trimming).  The failing
   edge is among them, so the same candidate never returns.  Growth resumes
   from the trimmed tree.

In a static scene every time is 0, nothing is ever invalidated
(``extra["repairs"] == 0``) and the planner is a goal-rooted goal-biased RRT.
``extra`` reports ``repairs`` (invalid candidates repaired), ``trimmed``
(nodes removed), ``recheck_edges`` (edge checks spent in repairs),
``nodes_total`` (nodes ever added) and ``t_hat_s``.  ``nodes`` counts the live
tree.  Budget, chunks and determinism: as in :mod:`sampling.tree`.  Without a
valid path when the budget (or a limit) ends: ``timeout``, no path.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from sampling.api import PlannerOutput, Problem
from sampling.bidirectional import C_CHECKS, COMMON_PARAMS, extend_edge, node_time
from sampling.registry import Param, register_planner
from sampling.rrt import default_step
from sampling.tree import (
    META_CAP,
    META_N,
    ChunkClock,
    Tree,
    TreeArrays,
    _inline,
    dist,
    nearest,
    needs_warmup,
    rand_uniform,
    rebuild_grid,
    rng_state,
    stack_vec,
    steer,
    write_path,
)
from trajopt.core.status import Status
from trajopt.world import numba_boot
from trajopt.world.kernels import segment_free_nb

numba_boot.ensure()  # before any of this module's functions can compile

__all__ = ["plan_dynamic_rrt", "trim_invalid"]

# int64 loop state (``cnt``); C_CHECKS (1) is shared with sampling.bidirectional
D_ITER, D_FOUND, D_REPAIRS, D_TRIMMED, D_RECHECK, D_LIVE = 0, 2, 3, 4, 5, 6
# the start-root segment was tried (0: not yet); rows of the path written on FOUND
D_INIT, D_PATH = 7, 8
_N_CNT = 9

RUNNING, FOUND, NEED_ROOM = 0, 1, 2


@_inline
def trim_invalid(tr: TreeArrays, data: Any, speed: float, t_hat: float, cnt: np.ndarray) -> int:
    """Re-stamp every live node for ``t_hat`` and trim invalid edges with their subtrees.

    A node is *live* when it is in the nearest-neighbour grid (``in_grid``).
    Nodes are visited in index order, so a parent is settled before its
    children: a node dies when its parent is dead or its edge to the parent is
    blocked at the new stamps :func:`sampling.bidirectional.node_time`.  The
    grid is rebuilt over the survivors.  (A helper of this module because
    :mod:`sampling.tree` has no node removal.)

    Returns
    -------
    int
        Number of nodes trimmed.
    """
    n = tr.meta[META_N]
    trimmed = 0
    tr.time[0] = node_time(True, tr.cost[0], speed, t_hat)
    for i in range(1, n):
        if not tr.in_grid[i]:
            continue
        p = tr.parent[i]
        tr.time[i] = node_time(True, tr.cost[i], speed, t_hat)
        ok = tr.in_grid[p]
        if ok:
            cnt[D_RECHECK] += 1
            cnt[C_CHECKS] += 1
            ok = segment_free_nb(data, tr.pos[p], tr.pos[i], tr.time[p], tr.time[i])
        if not ok:
            tr.in_grid[i] = False
            trimmed += 1
    if trimmed:
        rebuild_grid(tr)
    return trimmed


@_inline
def _validate(
    tr: TreeArrays, data: Any, start: np.ndarray, i: int, speed: float, cnt: np.ndarray
) -> bool:
    """Candidate ``start -> i -> ... -> goal`` free at its true arrival times."""
    if not math.isfinite(speed):
        return True
    total = dist(start, tr.pos[i]) + tr.cost[i]
    y = i
    while tr.parent[y] >= 0:
        p = tr.parent[y]
        cnt[C_CHECKS] += 1
        if not segment_free_nb(
            data, tr.pos[y], tr.pos[p], (total - tr.cost[y]) / speed, (total - tr.cost[p]) / speed
        ):
            return False
        y = p
    return True


@_inline
def _write_found(
    tr: TreeArrays, start: np.ndarray, i: int, out: np.ndarray, cnt: np.ndarray
) -> None:
    """Write ``start, pos[i], parent(i), ..., goal`` to ``out`` (``start`` once if it is ``pos[i]``)."""
    k = 0
    same = True
    for c in range(min(start.shape[0], 3)):
        if start[c] != tr.pos[i, c]:
            same = False
    if not same:
        for c in range(min(start.shape[0], 3)):
            out[0, c] = start[c]
        k = 1
    k += write_path(tr, i, out[k:], True)
    cnt[D_PATH] = k


@njit(cache=True, _nrt=False)
def drrt_chunk(
    tr: TreeArrays,
    data: Any,
    rs: np.ndarray,
    k_iter: int,
    lo: np.ndarray,
    hi: np.ndarray,
    start: np.ndarray,
    step: float,
    speed: float,
    bias: float,
    t_hat: np.ndarray,
    cnt: np.ndarray,
    path: np.ndarray,
) -> tuple[int, int]:
    """Run up to ``k_iter`` iterations; return ``(used, status)``.

    The first call with ``k_iter >= 0`` first tries the straight segment from
    the start to the root (the goal) when it is at most one step long;
    ``k_iter < 0`` does nothing (it compiles or loads the function).  On
    ``FOUND`` the path ``start, ..., goal`` is written to ``path`` (room for
    every node plus one) and its number of rows to ``cnt[D_PATH]``.

    Every iteration draws from the xoshiro256** state ``rs`` the bias coin,
    then the ``d`` coordinates unless the sample is the start.
    ``t_hat`` is a 1-element array holding the current ``T_hat`` (s), updated
    by repairs.  ``status``: ``FOUND`` (the node joined to the start in
    ``cnt[D_FOUND]``), ``NEED_ROOM`` (fewer than 2 free slots) or ``RUNNING``.
    """
    d = min(lo.shape[0], 3)
    q = stack_vec(d)
    x = stack_vec(d)
    finite = math.isfinite(speed)
    if cnt[D_INIT] == 0 and k_iter >= 0:
        cnt[D_INIT] = 1
        # the goal may be in reach of the start already
        lj = dist(start, tr.pos[0])
        if lj <= step:
            cnt[C_CHECKS] += 1
            if segment_free_nb(data, start, tr.pos[0], 0.0, lj / speed if finite else 0.0):
                cnt[D_FOUND] = 0
                _write_found(tr, start, 0, path, cnt)
                return 0, FOUND
    for it in range(k_iter):
        if tr.meta[META_CAP] - tr.meta[META_N] < 2:
            return it, NEED_ROOM
        cnt[D_ITER] += 1
        if rand_uniform(rs) < bias:
            for j in range(d):
                q[j] = start[j]
        else:
            for j in range(d):
                q[j] = lo[j] + rand_uniform(rs) * (hi[j] - lo[j])
        inear = nearest(tr, q)
        if steer(tr.pos[inear], q, step, x) <= 0.0:
            continue
        inew = extend_edge(data, tr, True, inear, x, speed, t_hat[0], cnt, math.inf)
        if inew < 0:
            continue
        cnt[D_LIVE] += 1
        lj = dist(start, x)
        if lj > step:
            continue
        t1 = lj / speed if finite else 0.0
        cnt[C_CHECKS] += 1
        if lj > 0.0 and not segment_free_nb(data, start, x, 0.0, t1):
            continue
        if _validate(tr, data, start, inew, speed, cnt):
            cnt[D_FOUND] = inew
            _write_found(tr, start, inew, path, cnt)
            return it + 1, FOUND
        # repair (DRRT): re-estimate the flight time, invalidate, trim, regrow
        cnt[D_REPAIRS] += 1
        t_hat[0] = (lj + tr.cost[inew]) / speed
        trimmed = trim_invalid(tr, data, speed, t_hat[0], cnt)
        cnt[D_TRIMMED] += trimmed
        cnt[D_LIVE] -= trimmed
    return k_iter, RUNNING


DRRT_PARAMS = (
    *COMMON_PARAMS,
    Param(
        "bias",
        0.05,
        "1",
        lo=0.0,
        hi=1.0,
        doc="probability that the sample is the start (the tree is rooted at the goal)",
    ),
)


@register_planner(
    "dynamic-rrt",
    params=DRRT_PARAMS,
    summary="Dynamic RRT (DRRT, Ferguson et al. 2006): goal-rooted, trim + regrow",
)
def plan_dynamic_rrt(
    problem: Problem, rng: np.random.Generator, budget: float, stop: str, params: dict[str, Any]
) -> PlannerOutput:
    """DRRT (Ferguson, Kalra & Stentz 2006) with space-time repair (module docstring).

    Parameters
    ----------
    problem : Problem
    rng : numpy.random.Generator
    budget : float
        Seconds, from the start of the call (a first call's JIT compilation excluded).
    stop : {"first", "budget"}
        Ignored: the first valid path is returned.
    params : dict
        Resolved :data:`DRRT_PARAMS`.

    Returns
    -------
    PlannerOutput
        Waypoints ``start, ..., goal`` (shape (k, d), m) or ``timeout``.
    """
    clock = ChunkClock(budget)  # the solve starts here: everything below is charged
    cold = needs_warmup(drrt_chunk)
    if cold:  # first call in this process: compilation or cache load is not charged
        clock.pause()
    d = problem.dim
    lo = np.ascontiguousarray(problem.lo, dtype=float)
    hi = np.ascontiguousarray(problem.hi, dtype=float)
    start = np.ascontiguousarray(problem.start, dtype=float)
    goal = np.ascontiguousarray(problem.goal, dtype=float)
    step = float(params["step"]) if params["step"] is not None else default_step(problem)
    speed = float(problem.speed)
    finite = math.isfinite(speed)
    t_hat = np.array([float(np.linalg.norm(goal - start)) / speed if finite else 0.0])
    t_hat0 = float(t_hat[0])
    data = problem.checker.data
    max_iterations = int(params["max_iterations"])
    tree = Tree(d, lo, hi, cap=1024, max_nodes=int(params["max_nodes"]))
    tree.add_root(goal, t_hat0)
    cnt = np.zeros(_N_CNT, np.int64)
    cnt[D_FOUND] = -1
    cnt[D_LIVE] = 1
    rs = rng_state(rng)
    bias = float(params["bias"])
    path = np.empty((tree.cap + 1, d))

    def chunk(k: int) -> tuple[int, int]:
        return drrt_chunk(
            tree.arrays, data, rs, k, lo, hi, start, step, speed, bias, t_hat, cnt, path
        )

    if cold:
        chunk(-1)  # compiles (or loads) the loop, runs nothing
        clock.resume()
    found = -1
    t_first: float | None = None
    message = "time budget spent"
    # the goal may be in reach of the start already (the loop's first call tries it)
    lj = float(np.linalg.norm(goal - start))
    if lj <= step and chunk(0)[1] == FOUND:
        found = 0
        t_first = clock.now()
    while found < 0:
        if clock.expired():
            break
        if max_iterations and clock.iterations >= max_iterations:
            message = "max_iterations reached"
            break
        k = clock.next_chunk()
        if max_iterations:
            k = min(k, max_iterations - clock.iterations)
        if tree.reserve(min(k, 4096) + 2) < 2:
            message = "max_nodes reached"
            break
        if path.shape[0] < tree.cap + 1:
            path = np.empty((tree.cap + 1, d))
        used, status = chunk(k)
        clock.record(used)
        if status == FOUND:
            found = int(cnt[D_FOUND])
    extra: dict[str, Any] = {
        "step": step,
        "repairs": int(cnt[D_REPAIRS]),
        "trimmed": int(cnt[D_TRIMMED]),
        "recheck_edges": int(cnt[D_RECHECK]),
        "nodes_total": tree.n,
        "t_hat_s": float(t_hat[0]),
    }
    waypoints = None
    history: list[tuple[float, float]] = []
    if found >= 0:
        waypoints = path[: int(cnt[D_PATH])].copy()  # start, found, ..., goal
        # time to the first solution: the path is extracted, as OMPL's solve returns it
        t_first = clock.now()
        length = float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum())
        history.append((t_first, length))
    else:
        extra["message"] = f"no path: {message}"
    return PlannerOutput(
        status=Status.OK if found >= 0 else Status.TIMEOUT,
        waypoints=waypoints,
        iterations=int(cnt[D_ITER]),
        nodes=int(cnt[D_LIVE]),
        collision_checks=int(cnt[C_CHECKS]),
        time_to_first_s=t_first,
        cost_history=history,
        extra=extra,
    )
