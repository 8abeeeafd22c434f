"""Options of :func:`trajopt.retime` (validated at construction)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from numbers import Integral, Real
from typing import Any

from trajopt.core.errors import InvalidParameterError, format_value

__all__ = ["ACCEL_MODELS", "SOLVERS", "RetimeOptions"]

#: Polyhedral models of the acceleration ball (see :mod:`trajopt.timing.constraints`).
ACCEL_MODELS = ("plane", "ball")
#: Stage solvers: ``native`` (default), TOPP-RA's passes in numpy by Fourier-Motzkin
#: elimination (:mod:`trajopt.timing.reachability`, no toppra import: ~0.6-1.2 s less per
#: process), or ``seidel``, toppra's exact 2-variable LP (the independent reference of the
#: tests; its cvxpy wrapper was tried: its inexact LPs fail the exact forward pass; qpOASES
#: is not installed).
SOLVERS = ("native", "seidel")


def _bad(field: str, rule: str, value: Any) -> InvalidParameterError:
    return InvalidParameterError(f"retime.{field}: {rule}, got {format_value(value)}")


@dataclass(frozen=True)
class RetimeOptions:
    """Tuning of the norm-limited TOPPRA retiming; every default is the documented choice.

    Attributes
    ----------
    safety : float
        The TOPPRA problem uses the limits ``(1 - safety) v_max`` and
        ``(1 - safety) a_max``; the remaining ``safety`` is the room for what
        happens between grid points (``grid_tol``) and between the samples of
        the Hermite trajectory written to the result file.  In ``[0, 0.5)``,
        default 0.01.
    grid_tol : float
        Grid rule: at ``check_factor`` times denser points the speed and
        acceleration norms stay within ``(1 + grid_tol)`` of the limits the
        problem used; intervals where they do not are split and the problem
        is solved again.  ``(1 - safety)(1 + grid_tol) <= 1`` keeps the
        continuous trajectory inside the vehicle's own limits; the default
        0.005 (the issue asks for 1 %) leaves 0.5 % of them for the Hermite
        samples: ``0.99 * 1.005 = 0.995``.  > 0.
    check_factor : int
        Density of the between-grid-points check (>= 2, default 10).
    points_per_piece : int
        Initial grid intervals per polynomial piece of the curve (>= 1, default 2).
    min_points : int
        Initial grid intervals over the whole curve, distributed by arc
        length (>= 2, default 100).
    max_points : int
        Cap on the grid intervals during refinement (default 4000).
    max_refine : int
        Cap on refinement rounds (default 8).  Reaching it with the check
        still failing gives ``solver_error``.
    accel_model : {"plane", "ball"}
        Inner polytope of the acceleration ball: ``"plane"`` (default) a
        regular polygon inscribed in the disc where the ball meets the
        osculating plane ``span{T, N}`` (the acceleration ``T sddot + kappa N
        sdot^2`` always lies there); ``"ball"`` ``directions`` unit vectors
        of R^d with faces at ``a_max d_min`` (``d_min`` the inradius of their
        hull), inscribed in the ball itself.
    faces : int
        ``"plane"``: faces of the polygon on the half disc ``w >= 0``
        (>= 2, default 16: faces at ``a_max cos(pi / 32)``, 0.48 % inside).
    directions : int
        ``"ball"``: number of unit directions (>= 2 d, default 64; 2D: a
        regular polygon, 3D: a Fibonacci sphere).
    solver : str
        Stage solver (see :data:`SOLVERS`): ``"native"`` (default), the
        controllable sets by Fourier-Motzkin elimination of ``u`` and the
        greedy forward pass in numpy, without importing toppra; ``"seidel"``,
        toppra's seidel LP wrapper on the same constraints.
    discretization : {"interpolation", "collocation"}
        toppra's scheme: ``"interpolation"`` (default) constrains the
        acceleration of every interval at both of its ends (so the norm holds
        at every grid point on both sides by construction);
        ``"collocation"`` only at its start.
    samples_per_interval : int
        Hermite samples per grid interval of the trajectory written to the
        result file (:meth:`~trajopt.timing.TimedTrajectory.to_sampled`),
        >= 1, default 2; raised per interval (up to 128) until the Hermite
        cubics' own speed and acceleration keep the limits and the stored
        accelerations agree with theirs.
    pre_refine : bool
        Before the first solve, split the intervals where a profile on the
        maximum-velocity curve ``min(v_max^2, a_max / kappa)`` would break
        the grid rule (default True: usually no second solve), and those
        whose heading changes by more than ``max_turn``.
    max_turn : float
        Pre-refinement: largest heading change ``int kappa dsigma`` of one
        grid interval (rad, default 0.1); the discretisation error of TOPPRA
        and of the Hermite samples grows with it.
    speed_cap : callable or None
        An extra speed limit along the path, ``speed_cap(s) -> m/s`` for an
        array of the curve's parameters (``inf`` = none, 0 = stop there), held
        like ``max_speed``: ``(1 - safety) speed_cap`` at the grid points, within
        ``grid_tol`` of it between them -- for example to slow down or stop
        before a region a moving obstacle occupies (default None).
    sample : bool
        Build the result-file samples (:attr:`TimedResult.sampled`) and check
        their Hermite cubics (default True).  False skips it: the status then
        judges the continuous trajectory only.
    """

    safety: float = 0.01
    grid_tol: float = 0.005
    check_factor: int = 10
    points_per_piece: int = 2
    min_points: int = 100
    max_points: int = 4000
    max_refine: int = 8
    accel_model: str = "plane"
    faces: int = 16
    directions: int = 64
    solver: str = "native"
    discretization: str = "interpolation"
    samples_per_interval: int = 2
    pre_refine: bool = True
    max_turn: float = 0.1
    speed_cap: Any = None
    sample: bool = True

    def __post_init__(self) -> None:
        def num(name: str, lo: float, hi: float, lo_open: bool = False) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, Real) or not math.isfinite(v):
                raise _bad(name, "must be a finite number", v)
            if (v <= lo if lo_open else v < lo) or v >= hi:
                left = "(" if lo_open else "["
                raise _bad(name, f"must lie in {left}{lo}, {hi})", v)
            object.__setattr__(self, name, float(v))

        def integer(name: str, lo: int) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, Integral) or v < lo:
                raise _bad(name, f"must be an integer >= {lo}", v)

        num("safety", 0.0, 0.5)
        num("max_turn", 0.0, math.pi, lo_open=True)
        num("grid_tol", 0.0, 1.0, lo_open=True)
        if (1.0 - self.safety) * (1.0 + self.grid_tol) > 1.0 + 1e-12:
            raise _bad(
                "grid_tol",
                f"must keep (1 - safety) (1 + grid_tol) <= 1 (safety {self.safety:g}), so the "
                "limits hold between grid points",
                self.grid_tol,
            )
        integer("check_factor", 2)
        integer("points_per_piece", 1)
        integer("min_points", 2)
        integer("max_points", 2)
        integer("max_refine", 0)
        integer("faces", 2)
        integer("directions", 4)
        integer("samples_per_interval", 1)
        for flag in ("pre_refine", "sample"):
            if not isinstance(getattr(self, flag), bool):
                raise _bad(flag, "must be true or false", getattr(self, flag))
        if self.speed_cap is not None and not callable(self.speed_cap):
            raise _bad("speed_cap", "must be a callable s -> speed (m/s) or None", self.speed_cap)
        if self.max_points < self.min_points:
            raise _bad("max_points", f"must be >= min_points = {self.min_points}", self.max_points)
        if self.accel_model not in ACCEL_MODELS:
            raise _bad("accel_model", f"must be one of {list(ACCEL_MODELS)}", self.accel_model)
        if self.solver not in SOLVERS:
            raise _bad("solver", f"must be one of {list(SOLVERS)}", self.solver)
        if self.discretization not in ("interpolation", "collocation"):
            raise _bad(
                "discretization", "must be 'interpolation' or 'collocation'", self.discretization
            )

    @classmethod
    def from_kwargs(cls, kwargs: dict[str, Any]) -> RetimeOptions:
        """Options from keyword arguments; an unknown name is an error listing the valid ones."""
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(kwargs) - set(valid))
        if unknown:
            raise InvalidParameterError(
                f"retime.{unknown[0]}: unknown option (valid: {', '.join(valid)})"
            )
        return cls(**kwargs)
