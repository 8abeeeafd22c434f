"""A small QP of fixed structure, solved once per control step.

The follower's step problem (:mod:`trajopt.formation.step`) always has the
same variables and the same rows; only the numbers change.  This module holds
the structure and the solvers:

* ``osqp`` (default): one :class:`osqp.OSQP` object set up once; every step
  updates ``q``, ``l``, ``u`` and the values of ``A`` (same sparsity
  pattern, so the symbolic factorisation is reused and only the numeric one
  redone) and solves warm-started from the previous primal and dual
  solution.
* any other solver installed for ``qpsolvers`` (``clarabel``, ``daqp``,
  ``proxqp``, ``piqp``, ``highs``, ``scs``, ...) by its name: the same
  problem handed to :func:`qpsolvers.solve_qp` each step (the previous
  solution as ``initvals`` where the solver takes one).

A solver's "solved" is never trusted: :meth:`StepQP.solve` measures the
constraint residual of the returned point itself and reports the step
``inaccurate`` when it exceeds the tolerance (the caller then repairs the
command; see :mod:`trajopt.formation.step`).

Problem form (``z`` of length ``n``)::

    minimise   1/2 z' P z + q' z
    subject to l <= A z <= u

with ``P`` constant (diagonal) and ``A`` of a fixed pattern given as a
boolean mask.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from trajopt.core.errors import BackendUnavailableError, InvalidParameterError

__all__ = ["QpOutcome", "StepQP", "available_solvers"]

#: Infinity for bounds (what OSQP treats as none).
INF = 1e30


def available_solvers() -> list[str]:
    """Solver names :class:`StepQP` accepts here: ``osqp`` plus ``qpsolvers``' installed ones."""
    names = []
    try:
        import osqp  # noqa: F401

        names.append("osqp")
    except ImportError:  # pragma: no cover - osqp is a dependency
        pass
    try:
        import qpsolvers

        names += [f"qpsolvers:{s}" for s in sorted(qpsolvers.available_solvers)]
    except ImportError:  # pragma: no cover - qpsolvers is a dependency
        pass
    return names


@dataclass
class QpOutcome:
    """One solve: the point, what the solver said, what we measured.

    Attributes
    ----------
    z : numpy.ndarray, shape (n,) or None
        The solution (``None`` when the solver returned none).
    status : str
        ``"solved"`` (residual within tolerance), ``"inaccurate"`` (a
        point whose residual exceeds it), ``"failed"`` (no point).
    backend_status : str
        The solver's own status text.
    residual : float
        ``max(l - A z, A z - u, 0)`` over the rows (inf without a point).
    time_s : float
        Wall time of the update and solve, s.
    iterations : int
    cpu_s : float
        CPU time (``time.process_time``) of the update and solve, s: the
        figure that does not depend on the load of a shared machine.
    """

    z: np.ndarray | None
    status: str
    backend_status: str
    residual: float
    time_s: float
    iterations: int
    cpu_s: float = 0.0


class StepQP:
    """A QP of fixed structure solved repeatedly with changing numbers.

    Parameters
    ----------
    P_diag : numpy.ndarray, shape (n,)
        Diagonal of the (constant, positive semidefinite) Hessian.
    mask : numpy.ndarray of bool, shape (m, n)
        Sparsity pattern of ``A``; entries outside it must stay zero.
    solver : str
        ``"osqp"`` or ``"qpsolvers:<name>"`` (or just ``<name>`` of a
        qpsolvers solver).
    backup : str, optional
        A qpsolvers solver tried when the first one's point fails the
        residual check (counted in ``backups``); default none.
    tol : float
        Absolute tolerance of the residual check (the rows are scaled by the
        caller so that 1 means a metre or a m/s^2).
    settings : dict, optional
        Extra solver settings.

    Raises
    ------
    BackendUnavailableError
        An unknown or missing solver (the message lists the installed ones).
    """

    def __init__(
        self,
        P_diag: np.ndarray,
        mask: np.ndarray,
        solver: str = "osqp",
        tol: float = 1e-6,
        settings: dict[str, Any] | None = None,
        backup: str | None = None,
    ) -> None:
        self.P_diag = np.asarray(P_diag, float)
        self.mask = np.asarray(mask, bool)
        self.m, self.n = self.mask.shape
        if self.P_diag.shape != (self.n,):
            raise InvalidParameterError(f"P_diag: expected shape ({self.n},)")
        self.tol = float(tol)
        self.settings = dict(settings or {})
        name = solver
        if name.startswith("qpsolvers:"):
            name = name.split(":", 1)[1]
            self.kind = "qpsolvers"
        elif name == "osqp":
            self.kind = "osqp"
        else:
            self.kind = "qpsolvers"
        self.name = name
        # CSC layout of the mask: column by column, rows ascending (what scipy and osqp use)
        cols, rows = np.nonzero(self.mask.T)
        self._rows, self._cols = rows, cols
        self.backup: StepQP | None = None
        self.backups = 0
        if backup is not None and backup != solver:
            self.backup = StepQP(self.P_diag, self.mask, solver=backup, tol=tol)
        self._osqp: Any = None
        self._ext: Any = None
        self._x: np.ndarray | None = None
        self._y: np.ndarray | None = None
        if self.kind == "osqp":
            try:
                import osqp  # noqa: F401
            except ImportError:  # pragma: no cover
                raise BackendUnavailableError(
                    f"solver: osqp is not installed (available: {', '.join(available_solvers())})"
                ) from None
        else:
            try:
                import qpsolvers
            except ImportError:  # pragma: no cover
                raise BackendUnavailableError(
                    f"solver: qpsolvers is not installed (available: {', '.join(available_solvers())})"
                ) from None
            if name not in qpsolvers.available_solvers:
                raise BackendUnavailableError(
                    f"solver: unknown or missing solver {solver!r} "
                    f"(available: {', '.join(available_solvers())})"
                )

    # ------------------------------------------------------------------ solving
    def solve(
        self,
        q: np.ndarray,
        A: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        y0: np.ndarray | None = None,
    ) -> QpOutcome:
        """Solve with these numbers; ``A`` dense (m, n), zero outside the mask.

        ``lo``/``hi`` use ``-inf``/``inf`` (or beyond ``+-1e30``) for no bound.
        ``y0`` (osqp only, shape (m,)): the dual warm start to use instead of
        the previous solve's (a caller whose rows changed meaning maps its own
        duals onto them); the primal warm start is always the previous point.
        """
        t0, c0 = time.perf_counter(), time.process_time()
        lo = np.maximum(np.asarray(lo, float), -INF)
        hi = np.minimum(np.asarray(hi, float), INF)
        if self.kind == "osqp":
            if y0 is not None and self._y is not None:
                self._y = np.asarray(y0, float)
            z, backend, iters = self._solve_osqp(q, A, lo, hi)
        else:
            z, backend, iters = self._solve_qpsolvers(q, A, lo, hi)
        status, res = self._check(z, A, lo, hi)
        if status != "solved" and self.backup is not None:
            zb, bb, _ = self.backup._solve_qpsolvers(q, A, lo, hi)
            sb, rb = self._check(zb, A, lo, hi)
            if sb == "solved" or (sb == "inaccurate" and rb < res):
                z, status, res = zb, sb, rb
                backend = f"{backend}; backup {self.backup.name}: {bb}"
                self.backups += 1
        elapsed = time.perf_counter() - t0
        cpu = time.process_time() - c0
        return QpOutcome(
            z if status != "failed" else None, status, backend, res, elapsed, iters, cpu
        )

    def _check(
        self, z: np.ndarray | None, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[str, float]:
        """Our own verdict on a returned point: its largest row residual."""
        if z is None or not np.all(np.isfinite(z)):
            return "failed", np.inf
        Az = A @ z
        res = float(max(np.max(lo - Az, initial=0.0), np.max(Az - hi, initial=0.0)))
        return ("solved" if res <= self.tol else "inaccurate"), res

    def _solve_osqp(
        self, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray | None, str, int]:
        import osqp
        import scipy.sparse as sp

        data = A[self._rows, self._cols]
        if self._osqp is None:
            # built from the pattern itself, so explicit zeros stay in it
            indptr = np.concatenate([[0], np.cumsum(self.mask.sum(axis=0))])
            Acsc = sp.csc_matrix((data.copy(), self._rows.copy(), indptr), shape=(self.m, self.n))
            P = sp.csc_matrix(sp.diags(self.P_diag))
            P = sp.triu(P, format="csc")
            solver = osqp.OSQP()
            settings = {
                "verbose": False,
                "eps_abs": 1e-4,
                "eps_rel": 1e-4,
                "polishing": True,
                "max_iter": 400,
                "warm_starting": True,
                "adaptive_rho": True,
                "check_termination": 10,
            }
            settings.update(self.settings)
            solver.setup(P, np.asarray(q, float), Acsc, lo, hi, **settings)
            self._osqp = solver
            self._ext = getattr(solver, "_solver", None)
        elif self._ext is not None:
            # the extension object itself (osqp >= 1.0): the same calls the Python wrapper makes
            # (update_data_vec, update_data_mat, warm_start, solve), without its per-call
            # bookkeeping for derivatives (a third of the call's time on this 4-variable QP)
            self._ext.update_data_vec(q=np.asarray(q, float), l=lo, u=hi)
            self._ext.update_data_mat(P_x=None, P_i=None, A_x=data, A_i=None)
            if self._x is not None:
                self._ext.warm_start(self._x, self._y)
        else:  # pragma: no cover - an osqp without the extension attribute
            self._osqp.update(q=np.asarray(q, float), l=lo, u=hi, Ax=data)
            if self._x is not None:
                self._osqp.warm_start(x=self._x, y=self._y)
        if self._ext is not None:
            self._ext.solve()
            info = self._ext.info
            sol = self._ext.solution
            x, y = sol.x, sol.y
        else:  # pragma: no cover
            res = self._osqp.solve(raise_error=False)
            info, x, y = res.info, res.x, res.y
        backend = str(info.status)
        iters = int(info.iter)
        if x is None or backend.lower() not in (
            "solved",
            "solved inaccurate",
            "solved_inaccurate",
        ):
            return None, backend, iters
        self._x = np.array(x, float)
        self._y = np.array(y, float)
        return self._x.copy(), backend, iters

    def _solve_qpsolvers(
        self, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray | None, str, int]:
        import qpsolvers

        # l <= A z <= u as G z <= h (finite sides only)
        up = hi < INF
        dn = lo > -INF
        import scipy.sparse as sp

        G = sp.csc_matrix(np.vstack([A[up], -A[dn]]))
        h = np.concatenate([hi[up], -lo[dn]])
        P = sp.csc_matrix(sp.diags(self.P_diag))
        kwargs: dict[str, Any] = dict(self.settings)
        if self._x is not None and self.name in ("osqp", "proxqp", "piqp", "daqp", "qpoases"):
            kwargs["initvals"] = self._x
        try:
            z = qpsolvers.solve_qp(P, np.asarray(q, float), G, h, solver=self.name, **kwargs)
        except Exception as exc:  # a solver's own failure is a status, not a crash
            return None, f"error: {type(exc).__name__}", 0
        if z is None:
            return None, "no solution", 0
        self._x = np.array(z, float)
        return self._x.copy(), "returned", 0
