"""The TOPPRA solve: controllable sets, then an exact greedy forward pass.

TOPP-RA (Pham & Pham 2018) discretises the path at grid points ``s_0 < ... <
s_N`` with ``x_i = sdot_i^2`` and a constant ``u_i = sddot`` on every interval,
``x_{i+1} = x_i + 2 Delta_i u_i``.  Its backward pass computes the
*controllable sets* ``K_i`` (the ``x_i`` from which ``x_N = x_end`` can be
reached); the forward pass then picks, stage by stage, the largest
``x_{i+1}`` in ``K_{i+1}`` -- the time-optimal profile.

Two stage solvers, on the same constraint arrays (:mod:`trajopt.timing.constraints`,
toppra's interpolation scheme below):

``"native"`` (default)
    :mod:`trajopt.timing.reachability`: both ends of ``K_i`` by one
    Fourier-Motzkin elimination of ``u``, the forward step in closed form;
    numpy only, so a process that retimes never imports toppra (which
    imports ``scipy.interpolate`` and ``matplotlib.pyplot`` at module level,
    0.6-1.2 s and ~40 MB per process here).
``"seidel"``
    toppra's backward pass (``ReachabilityAlgorithm.compute_controllable_sets``,
    the same LPs per stage, written out here so that the seidel wrapper is
    built directly -- toppra's algorithm class probes every solver package
    with ``importlib`` on each construction, about 1 ms) and its seidel LP in
    the forward pass.  The tests use it as the independent reference.

Either way the forward pass keeps ``x_{i+1} = x_i + 2 Delta_i u_i`` exact:
toppra's own forward pass shaves ``1e-4 x`` off every step, which changes the
acceleration of the step by ``1e-4 x / (2 Delta)`` -- several percent on fine
grids, more than the tolerance of the norm limits.  Only when a stage fails
(numerically, the start of a stage just outside its feasible set) is
``x_i`` lowered, by ``1e-9`` relative at first.

toppra is imported only inside the functions of the ``"seidel"`` route.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["SolveOutcome", "solve_profile"]


@dataclass
class SolveOutcome:
    """Result of one TOPPRA solve in scaled units.

    ``status`` is ``"ok"``, ``"infeasible"`` or ``"solver_error"``; ``x``
    (N + 1) and ``u`` (N) are set when ok; ``K`` the controllable sets
    (N + 1, 2) when computed.
    """

    status: str
    backend_status: str
    message: str = ""
    x: np.ndarray | None = None
    u: np.ndarray | None = None
    K: np.ndarray | None = None
    index: int = -1


class _StubPath:
    """The least toppra needs of a path: its interval and dof (constraints carry the rest)."""

    def __init__(self, gridpoints: np.ndarray, dof: int) -> None:
        self.path_interval = np.array([gridpoints[0], gridpoints[-1]])
        self.dof = dof
        self.duration = float(gridpoints[-1] - gridpoints[0])


def _constraint_class() -> type:
    from toppra.constraint import LinearConstraint

    class ArrayConstraint(LinearConstraint):  # type: ignore[misc]
        """A canonical linear constraint whose arrays are given (no path evaluation)."""

        def __init__(self, params: tuple[Any, ...], identical: bool, dof: int) -> None:
            super().__init__()
            self._params = params
            self.identical = identical
            self.dof = dof

        def compute_constraint_params(self, path: Any, gridpoints: Any, *args: Any, **kw: Any):
            return self._params

    return ArrayConstraint


_CLASS: list[type] = []


def _interpolation(
    a: np.ndarray,
    b: np.ndarray,
    b_left: np.ndarray,
    F: np.ndarray,
    g: np.ndarray,
    deltas: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """toppra's interpolation scheme (``canlinear_colloc_to_interpolate``) with one-sided limits.

    Stage ``i`` constrains ``(u_i, x_i)`` at point ``i`` (its right-hand
    coefficients) and ``(u_i, x_i + 2 Delta_i u_i)`` at point ``i + 1`` with the
    *left*-hand coefficients there (toppra uses the point's one value), so a
    curvature that jumps at a joint is met on both sides.  ``F``, ``g`` identical.
    """
    n1, d = a.shape
    m = F.shape[0]
    a2 = np.zeros((n1, 2 * d))
    b2 = np.zeros((n1, 2 * d))
    a2[:, :d] = a
    b2[:, :d] = b
    a2[:-1, d:] = a[1:] + 2.0 * deltas[:, None] * b_left[1:]
    b2[:-1, d:] = b_left[1:]
    a2[-1, d:] = a2[-1, :d]
    b2[-1, d:] = b2[-1, :d]
    F2 = np.zeros((2 * m, 2 * d))
    F2[:m, :d] = F
    F2[m:, d:] = F
    return a2, b2, F2, np.concatenate([g, g])


def _solver_wrapper(cons: list[Any], grid: np.ndarray, solver: str) -> Any:
    """toppra's solver wrapper for the constraints (``seidel`` built directly: no solver probing)."""
    if solver == "seidel":
        from toppra.solverwrapper.cy_seidel_solverwrapper import seidelWrapper

        return seidelWrapper(cons, _StubPath(grid, 1), grid, solve_lp1d=True)
    from toppra.algorithm import TOPPRA

    return TOPPRA(cons, _StubPath(grid, 1), gridpoints=grid, solver_wrapper=solver).solver_wrapper


def _controllable_sets(sw: Any, n: int, x_end: float) -> np.ndarray:
    """toppra's backward pass (``ReachabilityAlgorithm.compute_controllable_sets``).

    ``K_N = {x_end}``; ``K_i = [min x, max x]`` over the stage-i feasible
    ``(u, x)`` with ``x + 2 Delta_i u in K_{i+1}`` (two LPs, toppra's
    objectives ``(+-1e-9, -+1)``; with ``x_end = 0`` the minimum is 0 at every
    stage -- rest is feasible -- and only the upper LP runs); NaN from the
    first empty set on.
    """
    K = np.full((n + 1, 2), np.nan)
    K[n] = x_end
    up = np.array([1e-9, -1.0])
    down = -up
    # with x_end = 0, rest (u = 0, x = 0) is feasible at every stage, so every
    # K_i is [0, max]: the lower LP is skipped (a third of the LP calls)
    rest = x_end == 0.0
    solve = sw.solve_stagewise_optim
    nan = np.nan
    sw.setup_solver()
    try:
        for i in range(n - 1, -1, -1):
            k0, k1 = K[i + 1, 0], K[i + 1, 1]
            hi = solve(i, None, up, nan, nan, k0, k1)[1]
            lo = 0.0 if rest else solve(i, None, down, nan, nan, k0, k1)[1]
            if not (np.isfinite(hi) and np.isfinite(lo)):
                break
            K[i, 0] = max(lo, 0.0)
            K[i, 1] = hi
    finally:
        sw.close_solver()
    return K


def _toppra_sets(
    grid: np.ndarray,
    accel: tuple[np.ndarray, ...] | None,
    xbound: np.ndarray,
    x_end: float,
    solver: str,
) -> tuple[np.ndarray, Any]:
    """toppra's controllable sets and its stage solver ``(i, x, lo, hi) -> u`` (NaN: infeasible)."""
    if not _CLASS:
        _CLASS.append(_constraint_class())
    cls = _CLASS[0]
    n = grid.shape[0] - 1
    cons = [cls((None, None, None, None, None, None, xbound), False, 1)]
    if accel is not None:
        a, b, F, g = accel
        cons.append(cls((a, b, np.zeros_like(a), F, g, None, None), True, 1))
    sw = _solver_wrapper(cons, grid, solver)
    K = _controllable_sets(sw, n, x_end)
    deltas = np.diff(grid)
    gvec = np.zeros(2)
    gvec[1] = -1.0

    def stage(i: int, x: float, lo: float, hi: float) -> float:
        gvec[0] = -2.0 * deltas[i]
        return float(sw.solve_stagewise_optim(i, None, gvec, x, x, lo, hi)[0])

    return K, stage


def _native_sets(
    grid: np.ndarray,
    accel: tuple[np.ndarray, ...] | None,
    xbound: np.ndarray,
    x_end: float,
) -> tuple[np.ndarray, Any]:
    """The same two passes without toppra (:mod:`trajopt.timing.reachability`)."""
    from trajopt.timing.reachability import Forward, backward, stage_rows

    n = grid.shape[0] - 1
    deltas = np.diff(grid)
    a, b, F, g = accel if accel is not None else (None, None, None, None)
    alpha, beta, gamma = stage_rows(a, b, F, g, n + 1)
    K = backward(alpha, beta, gamma, xbound, deltas, x_end)
    fw = Forward(alpha, beta, gamma, xbound, deltas)
    if not np.all(np.isfinite(K)):
        return K, fw.step
    ride = fw.on_upper(K).tolist()
    upper = K[:, 1].tolist()

    def stage(i: int, x: float, lo: float, hi: float) -> float:
        if x == upper[i]:  # on the upper end of K_i: the step computed for all stages at once
            return ride[i]
        return fw.step(i, x, lo, hi)

    return K, stage


def solve_profile(
    grid: np.ndarray,
    accel: tuple[np.ndarray, ...] | None,
    xbound: np.ndarray,
    x_start: float,
    x_end: float,
    *,
    solver: str = "native",
    interpolation: bool = True,
) -> SolveOutcome:
    """Solve the time-optimal profile on ``grid`` (scaled arc length).

    Parameters
    ----------
    grid : numpy.ndarray, shape (N + 1,)
        Strictly increasing path positions.
    accel : (a, b, c, F, g) or None
        Collocation arrays of the acceleration constraint (``F``, ``g`` identical).
    xbound : numpy.ndarray, shape (N + 1, 2)
    x_start, x_end : float
        Squared boundary speeds.
    solver : {"native", "seidel"}
        ``"native"``: the passes of :mod:`trajopt.timing.reachability` (no
        toppra import); ``"seidel"``: toppra's seidel wrapper.
    """
    n = grid.shape[0] - 1
    arrays = None
    if accel is not None:
        a, b, bl, F, g = accel
        if interpolation:
            a, b, F, g = _interpolation(a, b, bl, F, g, np.diff(grid))
        arrays = (a, b, F, g)
    try:
        if solver == "native":
            K, stage = _native_sets(grid, arrays, xbound, x_end)
        else:
            K, stage = _toppra_sets(grid, arrays, xbound, x_end, solver)
    except Exception as exc:  # toppra raises assorted types on bad numerics
        return SolveOutcome("solver_error", type(exc).__name__, f"{solver}: {exc}")
    bad = np.flatnonzero(~np.all(np.isfinite(K), axis=1))
    if bad.size:
        i = int(bad[-1])
        return SolveOutcome(
            "infeasible",
            "FailUncontrollable",
            "no speed profile reaches the end speed: the controllable set is empty "
            f"at grid point {i} of {n}",
            K=K,
            index=i,
        )
    tol = 1e-9 * max(1.0, float(K[0, 1]))
    if not (K[0, 0] - tol <= x_start <= K[0, 1] + tol):
        return SolveOutcome(
            "infeasible",
            "FailUncontrollable",
            f"the start speed is not controllable: sdot^2 = {x_start:.6g} outside "
            f"[{K[0, 0]:.6g}, {K[0, 1]:.6g}] (scaled)",
            K=K,
            index=0,
        )
    deltas = np.diff(grid)
    xs = np.empty(n + 1)
    us = np.empty(n)
    xs[0] = min(max(x_start, K[0, 0]), K[0, 1])
    for i in range(n):
        lo, hi = float(K[i + 1, 0]), float(K[i + 1, 1])
        u = stage(i, float(xs[i]), lo, hi)
        shave = 1e-9
        while not np.isfinite(u) and shave < 1e-3:
            xs[i] = xs[i] * (1.0 - shave)
            u = stage(i, float(xs[i]), lo, hi)
            shave *= 10.0
        if not np.isfinite(u):
            return SolveOutcome(
                "solver_error",
                "ErrForwardPassFail",
                f"the forward pass failed at grid point {i} of {n}",
                K=K,
                index=i,
            )
        x_next = min(max(xs[i] + 2.0 * deltas[i] * u, lo), hi)
        xs[i + 1] = max(x_next, 0.0)
    us[:] = (xs[1:] - xs[:-1]) / (2.0 * deltas)
    return SolveOutcome("ok", "Ok", x=xs, u=us, K=K)
