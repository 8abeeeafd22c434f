"""One follower's control step: the QP closest to the APF command.

Dynamics (the paper gives none)
-------------------------------
Each follower is a double integrator with a zero-order-hold acceleration:
over a step ``[t_k, t_k + dt]`` it applies a constant ``a``, so

.. math:: p(t_k + \\tau) = p_k + v_k \\tau + a \\tau^2 / 2, \\qquad v(t_k + \\tau) = v_k + a \\tau.

That motion is a quadratic, hence *exactly* the Hermite cubic a
:class:`~trajopt.core.trajectory.SampledTrajectory` draws through the
samples ``(t_k, p_k, v_k, a_k)``; its Bezier control points over the step
are ``P_0 = p_k``, ``P_1 = p_k + v_k dt / 3``, ``P_2 = p_k + 2/3 v_k dt + a
dt^2 / 6``, ``P_3 = p_{k+1} = p_k + v_k dt + a dt^2 / 2``, and the next
step's ``P_1`` is ``P_4 = p_k + 4/3 v_k dt + 5/6 a dt^2`` -- all affine in
``a``.  A convex constraint that holds at ``P_0 .. P_4`` holds for the whole
step (convex hull property), so the rows below are imposed on ``P_2, P_3,
P_4`` (``P_0, P_1`` were imposed one step earlier).

The QP (variables ``z = (a, s)``)
---------------------------------
.. math:: \\min_{a, s}\\ |a - a_{APF}|^2 + w_1 s + w_2 s^2

* ``a_APF = (v_APF - v_k) / max(tau, dt)``: the acceleration that turns the
  velocity into the APF command ``v_APF`` (:func:`apf_velocity`).
* hard rows, always feasible at ``a = 0`` (by induction from a feasible
  start): acceleration and speed norm limits as the polyhedral inner
  approximation ``N x <= rho`` of the ball (``N``: ``facets`` unit vectors
  of a Fibonacci sphere, ``rho`` chosen so every vertex of the polytope lies
  inside the ball: 94 % of the limit for 64 facets); the speed rows on
  ``v_{k+1}`` (``v`` is linear over the step, so both ends inside the convex
  polytope suffice); the pitch limit as the wedge ``|v_z| <= tan(gamma)
  u . v_xy`` with ``u`` the follower's current horizontal heading (convex,
  inside the cone ``|v_z| <= tan(gamma) |v_xy|``, contains ``v_k``); the
  turn radius as ``|a_perp| <= L^3 / (|v_k| R_min)``, ``L = |v_k| - a_max
  dt`` (then ``kappa = |v_k x a| / |v|^3 <= 1 / R_min`` over the step), an
  inscribed 16-gon in the plane normal to ``v_k``, with ``L = |v_k| - b
  dt`` where ``b`` bounds the deceleration by the row ``-v_hat_k . a <= b``,
  ``b = min(b_full, b_APF + TURN_BRAKE a_max)`` with ``b_full = min(a_max,
  BRAKE_FRACTION |v_k| / dt, (|v_k| - min_speed) / dt)`` and ``b_APF`` the
  deceleration the APF command asks for (``brake_hint``; a step that then
  needs slack is solved again with ``b_full``)
  (so ``|v(t)| >= v_hat_k . v(t) >= L`` over the step, the speed never drops
  below ``min(min_speed, |v_k|)`` -- a fixed-wing follower neither stops nor
  reverses, which would be a cusp of infinite curvature);
* soft rows ``g a + s >= b``: separation ``n . (P_m - Q_m) >= separation``
  from the leader and every other follower (``n`` the current unit
  direction between the two, ``Q_m`` the other vehicle's control points:
  exact for the leader and for followers already solved this step,
  constant-velocity for the others); clearance ``n_o . (P_m - v_o t_m -
  c_o) >= R + margin`` from the ``max_obstacles`` nearest obstacles (``c_o``
  the nearest surface point, ``n_o`` the unit gradient of the signed
  distance, both from :meth:`CollisionChecker.obstacles_near`; a supporting
  half-space of a convex obstacle, so ``phi >= n_o . (x - c_o)``; a moving
  obstacle in its own frame at the control point's time); the workspace box
  and the altitude band;
* ``s >= 0`` is one slack shared by the soft rows, with a heavy penalty: the
  QP is always feasible, and a step with ``s > slack_tol`` is *flagged*.

When the APF command itself meets every row it is the exact optimum (the
objective vanishes there) and no solver is called.  Otherwise the returned
point is checked (residual of every row); an inaccurate or
failed solve is repaired -- the command scaled towards 0 until every hard row
holds, the slack recomputed -- and flagged, never NaN, never a jump.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from trajopt.formation.qp import QpOutcome, StepQP

__all__ = ["FollowerStep", "StepResult", "ball_polytope"]

_ALPHA = np.array([2.0 / 3.0, 1.0, 4.0 / 3.0])  # v_k dt coefficients of P_2, P_3, P_4
_BETA = np.array([1.0 / 6.0, 0.5, 5.0 / 6.0])  # a dt^2 coefficients
_TAU = np.array([2.0 / 3.0, 1.0, 4.0 / 3.0])  # times of P_2, P_3, P_4 (units of dt)
_OCT = 16
#: Largest speed loss per step, as a fraction of the speed, when the turn radius is limited
#: (keeps ``L >= 0.8 |v_k|`` in the curvature rows, so they allow ~half the lateral acceleration
#: ``v^2 / R_min`` instead of vanishing at low speed).
BRAKE_FRACTION = 0.2
#: Deceleration allowed on a turning step (fraction of ``a_max``) beyond what the APF command
#: asks for; the step is solved again with the full brake when it needed slack.
TURN_BRAKE = 0.1


@lru_cache(maxsize=8)
def ball_polytope(facets: int) -> tuple[np.ndarray, float]:
    """Inner polyhedral approximation of the unit ball: ``N x <= rho``.

    Returns ``N`` (facets, 3) unit normals (a Fibonacci sphere) and ``rho``,
    the largest value with every vertex of the polytope in the closed unit
    ball (computed once from the vertices, ``scipy.spatial``), reduced by
    ``1e-5`` relative: a point violating the rows by at most ``1e-6 (1 +
    limit)`` (the repair's tolerance) still lies inside the ball for any
    limit >= 0.2.
    """
    from scipy.spatial import HalfspaceIntersection

    i = np.arange(facets) + 0.5
    phi = np.arccos(1.0 - 2.0 * i / facets)
    th = math.pi * (1.0 + 5.0**0.5) * i
    N = np.c_[np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)]
    hs = HalfspaceIntersection(np.hstack([N, -np.ones((facets, 1))]), np.zeros(3))
    rho = 1.0 / float(np.linalg.norm(hs.intersections, axis=1).max())
    N.setflags(write=False)
    return N, rho * (1.0 - 1e-5)


@dataclass
class StepResult:
    """Outcome of one follower step: the command, its slack, its status."""

    a: np.ndarray
    slack: float
    status: str  # "solved", "slack", "repaired", "fallback"
    outcome: QpOutcome


class FollowerStep:
    """The per-step QP of one follower, its structure built once.

    Parameters
    ----------
    dt : float
        Control step, s.
    n_others : int
        Vehicles to keep ``separation`` from (leader plus other followers).
    max_obstacles : int
        Obstacles with clearance rows per step (the nearest ones).
    max_speed, max_accel, max_pitch_deg, min_turn_radius : float or None
        Vehicle limits (``None``: no rows).
    box_lo, box_hi : numpy.ndarray, shape (3,)
        Bounds for the centre (workspace box intersected with the altitude
        band, already shrunk by the buffers).
    clearance : float
        Required signed distance to every obstacle surface, m (``R + margin``
        plus a buffer).
    separation : float
        Required distance between vehicles, m (0: no rows).
    facets : int
        Facets of the speed and acceleration polytopes.
    tau : float
        Velocity time constant of ``a_APF``, s.
    slack_weight, slack_tol : float
    solver : str
    active_rows : int
        osqp only: rows of the reduced QP solved first (see
        :meth:`_solve_reduced`; its point is checked against every row, the
        full QP solved when it misses one); 0: always the full QP.
    """

    def __init__(
        self,
        *,
        dt: float,
        n_others: int,
        max_obstacles: int,
        max_speed: float | None,
        max_accel: float | None,
        max_pitch_deg: float | None,
        min_turn_radius: float | None,
        box_lo: np.ndarray,
        box_hi: np.ndarray,
        clearance: float,
        separation: float,
        facets: int = 64,
        tau: float = 0.0,
        slack_weight: float = 1e4,
        slack_tol: float = 1e-6,
        slack_scale: float = 1.0,
        min_speed: float = 0.0,
        reserve: float = 0.0,
        solver: str = "osqp",
        solver_settings: dict | None = None,
        backup: str | None = None,
        active_rows: int = 16,
    ) -> None:
        self.dt = float(dt)
        self.tau = max(float(tau), self.dt)
        N, rho = ball_polytope(int(facets))
        self.N = N
        self.rho = rho
        self.max_speed, self.max_accel = max_speed, max_accel
        self.tan_pitch = (
            None if max_pitch_deg is None else math.tan(math.radians(max_pitch_deg)) * (1 - 1e-5)
        )
        self.min_turn_radius = min_turn_radius if max_accel is not None else None
        self.box_lo, self.box_hi = np.asarray(box_lo, float), np.asarray(box_hi, float)
        self.clearance = float(clearance)
        self.separation = float(separation)
        self.n_others = int(n_others) if separation > 0 else 0
        self.K = int(max_obstacles)
        self.slack_tol = float(slack_tol)
        self.htol = 1e-6 * (1.0 + max(max_speed or 0.0, max_accel or 0.0))
        blocks: list[tuple[str, int, bool]] = []
        if max_accel is not None:
            blocks.append(("accel", N.shape[0], False))
        if max_speed is not None:
            blocks.append(("speed", N.shape[0], False))
        if self.tan_pitch is not None:
            blocks.append(("pitch", 2, False))
        if self.min_turn_radius is not None:
            blocks.append(("curv", _OCT, False))
        self.min_speed = float(min_speed)
        #: the minimum speed of the current step (the rollout lowers it with the leader's speed)
        self.min_speed_now = self.min_speed
        #: deceleration the APF command asks for (set by the rollout before ``build``); None: full
        self.brake_hint: float | None = None
        self.brake_full = np.inf
        self._v = np.zeros(3)
        self.reserve = float(reserve)
        if self.min_speed > 0 or self.min_turn_radius is not None:
            blocks.append(("brake", 1, False))
        blocks += [
            ("sep", 3 * self.n_others, True),
            ("clear", 3 * self.K, True),
            ("box", 18, True),
            ("slack", 1, True),
        ]
        self.slices: dict[str, slice] = {}
        r = 0
        for name, n, _soft in blocks:
            self.slices[name] = slice(r, r + n)
            r += n
        self.m = r
        self.n_hard = self.slices["sep"].start
        mask = np.zeros((r, 4), bool)
        mask[: r - 1, :3] = True
        mask[self.n_hard :, 3] = True
        self._A = np.zeros((r, 4))
        self._lo = np.full(r, -np.inf)
        self._hi = np.full(r, np.inf)
        # the slack enters the rows scaled, z_3 = s / slack_scale: its bound's multiplier is
        # then slack_weight * slack_scale, which keeps ADMM's duals of one magnitude
        self.slack_scale = float(slack_scale)
        self._A[self.n_hard :, 3] = self.slack_scale
        self._A[-1, 3] = 1.0
        self._lo[self.slices["slack"]] = 0.0
        if max_accel is not None:
            self._A[self.slices["accel"], :3] = N
            self._hi[self.slices["accel"]] = rho * max_accel
        if max_speed is not None:
            self._A[self.slices["speed"], :3] = N * self.dt
        sl = self.slices["box"]
        gl = ((_BETA * self.dt * self.dt)[:, None, None] * np.eye(3)[None, :, :]).reshape(-1, 3)
        self._A[sl.start : sl.start + 9, :3] = gl
        self._A[sl.start + 9 : sl.stop, :3] = -gl
        self._bcoef = _BETA * self.dt * self.dt
        self._adt = _ALPHA * self.dt
        self._tdt = _TAU * self.dt
        ang = 2.0 * math.pi * np.arange(_OCT) / _OCT
        self._oct = np.c_[np.cos(ang), np.sin(ang)]
        self._P = np.array([2.0, 2.0, 2.0, 2.0 * self.slack_scale**2])
        self.w1 = float(slack_weight)
        #: solve a step with one violated row by its exact projection (no solver call)
        self.project_shortcut = True
        #: call the solver even when the APF command itself is feasible (benchmarks)
        self.always_solve = False
        #: when a list, every solved QP ``(q, A, lo, hi)`` is appended (benchmarks replay them)
        self.record: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] | None = None
        self.qp = StepQP(self._P, mask, solver=solver, settings=solver_settings, backup=backup)
        #: rows of the reduced QP (0: always the full QP; see ``_solve_reduced``)
        self.active_rows = int(active_rows) if solver == "osqp" else 0
        if self.active_rows >= r - 1:
            self.active_rows = 0
        self.qp_small: StepQP | None = None
        #: reduced solves whose point met every row of the full QP / that fell back to it
        self.reduced_hits = 0
        self.reduced_misses = 0
        if self.active_rows > 0:
            msk = np.ones((self.active_rows + 1, 4), bool)
            msk[-1, :3] = False  # the slack's own bound s >= 0
            self.qp_small = StepQP(self._P, msk, solver=solver, settings=solver_settings)
            self._y_full = np.zeros(r)
        self._spent = (0.0, 0.0, 0)
        from trajopt.formation._rows import build_rows, turn_rows, worst_violation

        self._build_rows, self._turn_rows_nb, self._worst = build_rows, turn_rows, worst_violation
        self._acap = np.inf if max_accel is None else self.rho * max_accel * (1.0 - self.reserve)
        # the compiled row builder's layout (see trajopt.formation._rows.build_rows)
        sl = self.slices
        self._rowidx = np.array(
            [
                sl["speed"].start if "speed" in sl else -1,
                sl["pitch"].start if "pitch" in sl else -1,
                sl["curv"].start if "curv" in sl else -1,
                sl["brake"].start if "brake" in sl else -1,
                sl["sep"].start,
                sl["clear"].start,
                sl["box"].start,
                self.n_others,
                self.K,
            ],
            dtype=np.int64,
        )
        self._coef = np.ascontiguousarray(np.stack([self._adt, self._bcoef, self._tdt]))
        self._box = np.ascontiguousarray(np.stack([self.box_lo, self.box_hi]))
        self._lim = np.array(
            [
                -1.0 if max_speed is None else self.rho * max_speed,
                -1.0 if self.tan_pitch is None else self.tan_pitch,
                self.dt,
                -1.0 if self.min_turn_radius is None else float(self.min_turn_radius),
                -1.0 if max_accel is None else float(max_accel),
                self.min_speed,
                BRAKE_FRACTION,
                TURN_BRAKE,
                self.separation,
                self.clearance,
            ]
        )
        self._oct = np.ascontiguousarray(self._oct)

    def build(
        self,
        t: float,
        p: np.ndarray,
        v: np.ndarray,
        others_now: np.ndarray,
        others_cp: np.ndarray,
        obs_dist: np.ndarray,
        obs_grad: np.ndarray,
        obs_vel: np.ndarray,
        heading: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The numbers of this step's rows: ``A`` (m, 4), ``lo``, ``hi`` (compiled).

        ``others_now`` (n_others, 3): the other vehicles now; ``others_cp``
        (n_others, 3, 3): their control points ``Q_2, Q_3, Q_4``;
        ``obs_*``: at most ``max_obstacles`` nearest obstacles (signed
        distance at ``(p, t)``, unit gradient, velocity); ``heading``: a
        horizontal unit vector used when the follower has no horizontal
        velocity.  The same numbers as :meth:`build_reference` (numpy).
        """
        self._v = v
        self._lim[5] = self.min_speed_now
        hint = -1.0 if self.brake_hint is None else max(float(self.brake_hint), 0.0)
        self.brake_full = self._build_rows(
            self._A,
            self._lo,
            self._hi,
            self._rowidx,
            self.N,
            self._oct,
            self._coef,
            self._box,
            self._lim,
            p,
            v,
            others_now,
            others_cp,
            obs_dist,
            obs_grad,
            obs_vel,
            heading,
            hint,
        )
        return self._A, self._lo, self._hi

    def _turn_rows(self, v: np.ndarray, hint: float | None) -> float:
        """Brake and turn-radius rows for ``v`` (compiled; see :meth:`_turn_rows_reference`)."""
        self._lim[5] = self.min_speed_now
        r = self._rowidx
        lim = self._lim
        return self._turn_rows_nb(
            self._A,
            self._hi,
            v,
            self.dt,
            int(r[3]),
            int(r[2]),
            self._oct,
            lim[3],
            lim[4],
            lim[5],
            BRAKE_FRACTION,
            TURN_BRAKE,
            -1.0 if hint is None else max(float(hint), 0.0),
        )

    # ------------------------------------------------------------------ rows (numpy reference)
    def build_reference(
        self,
        t: float,
        p: np.ndarray,
        v: np.ndarray,
        others_now: np.ndarray,
        others_cp: np.ndarray,
        obs_dist: np.ndarray,
        obs_grad: np.ndarray,
        obs_vel: np.ndarray,
        heading: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The numbers of this step's rows: ``A`` (m, 4), ``lo``, ``hi``.

        ``others_now`` (n_others, 3): the other vehicles now; ``others_cp``
        (n_others, 3, 3): their control points ``Q_2, Q_3, Q_4``;
        ``obs_*``: at most ``max_obstacles`` nearest obstacles (signed
        distance at ``(p, t)``, unit gradient, velocity); ``heading``: a
        horizontal unit vector used when the follower has no horizontal
        velocity.
        """
        A, lo, hi = self._A, self._lo, self._hi
        dt = self.dt
        if self.max_speed is not None:
            hi[self.slices["speed"]] = self.rho * self.max_speed - self.N @ v
        if self.tan_pitch is not None:
            sl = self.slices["pitch"]
            vxy = math.hypot(v[0], v[1])
            u = v[:2] / vxy if vxy > 1e-9 else heading
            T = self.tan_pitch
            rows = np.array([[-T * u[0], -T * u[1], 1.0], [-T * u[0], -T * u[1], -1.0]])
            A[sl, :3] = rows * dt
            hi[sl] = -(rows @ v)
        self._v = v
        self.brake_full = self._turn_rows_reference(v, self.brake_hint)
        base = p[None, :] + self._adt[:, None] * v[None, :]  # (3, 3): P_m at a = 0
        bcoef = self._bcoef
        # separation
        sl = self.slices["sep"]
        if self.n_others:
            d = p[None, :] - others_now
            nn = np.sqrt(np.sum(d * d, axis=1))
            n = d / np.where(nn > 0, nn, 1.0)[:, None]
            n[nn == 0] = (1.0, 0.0, 0.0)
            A[sl, :3] = (n[:, None, :] * bcoef[None, :, None]).reshape(-1, 3)
            rel = base[None, :, :] - others_cp  # (j, m, 3)
            lo[sl] = (self.separation - np.sum(rel * n[:, None, :], axis=2)).reshape(-1)
        # clearance
        sl = self.slices["clear"]
        k = obs_dist.shape[0]
        A[sl, :3] = 0.0
        lo[sl] = -np.inf
        if k:
            n = obs_grad
            g = (n[:, None, :] * bcoef[None, :, None]).reshape(-1, 3)
            nv = n @ v
            nvo = np.sum(n * obs_vel, axis=1)
            rhs = (
                self.clearance
                - obs_dist[:, None]
                - self._adt[None, :] * nv[:, None]
                + self._tdt[None, :] * nvo[:, None]
            )
            A[sl.start : sl.start + 3 * k, :3] = g
            lo[sl.start : sl.start + 3 * k] = rhs.reshape(-1)
        # box (lower rows then upper rows, per control point and axis); coefficients constant
        sl = self.slices["box"]
        lo[sl.start : sl.start + 9] = (self.box_lo[None, :] - base).reshape(-1)
        lo[sl.start + 9 : sl.stop] = (base - self.box_hi[None, :]).reshape(-1)
        return A, lo, hi

    def _turn_rows_reference(self, v: np.ndarray, hint: float | None) -> float:
        """Brake and turn-radius rows for the velocity ``v``; returns the full brake level.

        ``b`` (the largest deceleration along ``v_hat`` this step) trades
        braking for turning: the turn rows allow ``|a_perp| <= L^3 / (|v|
        R_min)`` with ``L = |v| - b dt``.  With ``hint`` (the deceleration the
        APF command asks for) ``b = min(b_full, hint + TURN_BRAKE a_max)``;
        without it ``b = b_full = min(a_max, BRAKE_FRACTION |v| / dt, (|v| -
        v_min) / dt)``.
        """
        A, hi = self._A, self._hi
        dt = self.dt
        sp = float(np.sqrt(v @ v))
        brake = np.inf  # largest deceleration along v_hat allowed this step (m/s^2)
        full = np.inf
        if "brake" in self.slices:
            sl = self.slices["brake"]
            if sp > 1e-9:
                vmin = self.min_speed_now
                brake = (sp - vmin) / dt if vmin > 0 else np.inf
                if self.min_turn_radius is not None:
                    brake = min(brake, BRAKE_FRACTION * sp / dt, float(self.max_accel))
                brake = max(brake, 0.0)
                full = brake
                if hint is not None and self.max_accel is not None:
                    brake = min(brake, max(hint, 0.0) + TURN_BRAKE * float(self.max_accel))
                A[sl, :3] = -(v / sp)
                hi[sl] = brake
            else:
                A[sl, :3] = 0.0
                hi[sl] = np.inf
        if self.min_turn_radius is not None:
            sl = self.slices["curv"]
            if sp > 1e-9:
                x, y, z = v[0] / sp, v[1] / sp, v[2] / sp
                if abs(z) < 0.9:  # e1 = vh x (0, 0, 1), e2 = vh x e1 (no np.cross: small vectors)
                    e1 = np.array([y, -x, 0.0])
                else:  # vh x (1, 0, 0)
                    e1 = np.array([0.0, z, -y])
                e1 /= math.sqrt(e1 @ e1)
                e2 = np.array([y * e1[2] - z * e1[1], z * e1[0] - x * e1[2], x * e1[1] - y * e1[0]])
                L = max(sp - min(brake, float(self.max_accel)) * dt, 0.0)
                cmax = L**3 / (sp * self.min_turn_radius) * (1.0 - 1e-5)
                A[sl, :3] = self._oct[:, :1] * e1 + self._oct[:, 1:] * e2
                hi[sl] = cmax * math.cos(math.pi / _OCT)
            else:
                A[sl, :3] = 0.0
                hi[sl] = np.inf
        return full

    # ------------------------------------------------------------------ solve
    def solve(self, a_apf: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> StepResult:
        """Solve this step's QP, check it, repair and flag it if needed.

        A step built with a turn brake (``brake_hint``) that needs slack or a
        repair is solved again with the full brake, and the better of the two
        (least slack) is kept.
        """
        rec, self.record = self.record, None  # one record per step: the rows of the result kept
        try:
            res = self._solve_once(a_apf, A, lo, hi)
            if (
                not (
                    res.status == "solved" or self.brake_hint is None or "brake" not in self.slices
                )
                and self.brake_full > float(hi[self.slices["brake"]][0]) + 1e-12
            ):
                self._turn_rows(self._v, None)
                res2 = self._solve_once(a_apf, A, lo, hi)
                res2.outcome.time_s += res.outcome.time_s
                res2.outcome.cpu_s += res.outcome.cpu_s
                rank = {"solved": 0, "slack": 1, "repaired": 2, "fallback": 3}
                if (rank[res2.status], res2.slack) <= (rank[res.status], res.slack):
                    res = res2
                else:
                    self._turn_rows(self._v, self.brake_hint)  # the rows of the result kept
        finally:
            self.record = rec
        if rec is not None:
            a = np.asarray(a_apf, float)
            na = math.sqrt(float(a @ a))
            if na > self._acap:
                a = a * (self._acap / na)
            rec.append((self._q(a), A.copy(), lo.copy(), hi.copy()))
        return res

    def _solve_once(
        self, a_apf: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> StepResult:
        a_apf = np.asarray(a_apf, float)
        if self.max_accel is not None:  # saturate, keeping the direction (see the module notes)
            na = math.sqrt(a_apf[0] * a_apf[0] + a_apf[1] * a_apf[1] + a_apf[2] * a_apf[2])
            cap = self._acap
            if na > cap:
                a_apf = a_apf * (cap / na)
        # The objective is >= 0 and is 0 at (a_APF, 0): when that point meets every row it is the
        # QP's exact solution, and no solver is called (straight, unconstrained flight).
        # a step without a solver call takes a few microseconds, less than a process_time()
        # call (about 1-5 us): its CPU time is recorded as its wall time
        t0 = time.perf_counter()
        if not self.always_solve:
            # the slack at 0: its column does not contribute
            worst = self._worst(A, lo, hi, a_apf)
            if worst <= self.qp.tol:
                z0 = np.array([a_apf[0], a_apf[1], a_apf[2], 0.0])
                elapsed = time.perf_counter() - t0
                out = QpOutcome(
                    z0,
                    "solved",
                    "unconstrained optimum",
                    max(worst, 0.0),
                    elapsed,
                    0,
                    elapsed,
                )
                if worst <= 0.0:  # every row met exactly: no repair, no slack
                    return StepResult(a_apf.copy(), 0.0, "solved", out)
                a = self._repair(a_apf, A, hi)
                slack = self._slack(a, A, lo)
                return StepResult(a, slack, "slack" if slack > self.slack_tol else "solved", out)
            if self.project_shortcut:
                hit = self._single_row_optimum(a_apf, A, lo, hi)
                if hit is not None:
                    elapsed = time.perf_counter() - t0
                    out = QpOutcome(
                        np.array([hit[0], hit[1], hit[2], 0.0]),
                        "solved",
                        "one active row (projection)",
                        0.0,
                        elapsed,
                        0,
                        elapsed,
                    )
                    return StepResult(hit, 0.0, "solved", out)
        q = self._q(a_apf)
        out = self._solve_reduced(q, a_apf, A, lo, hi) if self.qp_small is not None else None
        if out is None:
            out = self.qp.solve(q, A, lo, hi)
            if self.qp_small is not None:
                out.time_s += self._spent[0]
                out.cpu_s += self._spent[1]
                out.iterations += self._spent[2]
                self._spent = (0.0, 0.0, 0)
        if out.status == "solved" and out.z is not None:
            # within the residual tolerance; the hard rows are made exact (a scaling by
            # 1 - O(tol) at most) so that no limit is exceeded by the solver's rounding
            a = self._repair(out.z[:3], A, hi)
            slack = self._slack(a, A, lo)
            status = "slack" if slack > self.slack_tol else "solved"
            return StepResult(a, slack, status, out)
        cand = out.z[:3] if out.z is not None else np.asarray(a_apf, float)
        a = self._repair(cand, A, hi)
        return StepResult(
            a,
            self._slack(a, A, lo),
            "repaired" if out.z is not None else "fallback",
            out,
        )

    def _solve_reduced(
        self, q: np.ndarray, a_apf: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> QpOutcome | None:
        """The QP solved on the ``active_rows`` rows nearest to being active, or ``None``.

        Most of the step's rows (64 facets of each polytope, the box, unused
        obstacle slots) are far from active.  The rows are ranked by the
        signed distance of ``a_APF`` to their boundary, ``max(g a - u, l - g
        a) / |g|`` (largest first), and the QP is solved on the first
        ``active_rows`` of them plus the slack's bound: a relaxation of the
        step's QP.  Its point is then checked against EVERY row of the full
        QP with the same residual tolerance: a relaxation's optimum that meets
        all rows is the full QP's optimum.  A violated row is swapped in for
        the least near kept row and the relaxation solved again (up to two
        more times); failing that, ``None`` and the caller solves the full QP.
        The dual warm start is the follower's own last duals of the rows kept
        (zero for rows not in its last reduced QP).
        """
        small = self.qp_small
        assert small is not None
        R = self.active_rows
        m1 = self.m - 1
        G = A[:m1, :3]
        nrm = np.sqrt(np.einsum("ij,ij->i", G, G))
        lo_c = np.maximum(lo, -1e30)
        hi_c = np.minimum(hi, 1e30)
        Az = G @ a_apf
        gap = np.maximum(Az - hi_c[:m1], lo_c[:m1] - Az)
        zero = nrm == 0.0
        inv = 1.0 / np.where(zero, 1.0, nrm)
        close = gap * inv
        if zero.any():  # a row without the command: kept when only the slack can meet it
            close[zero] = np.where(gap[zero] > 0.0, np.inf, -np.inf)
        sel = np.argpartition(-close, R)[:R]
        elapsed = cpu = 0.0
        iters = 0
        for _ in range(3):
            idx = np.append(sel, m1)
            y0 = self._y_full[idx]
            out = small.solve(q, A[idx], lo_c[idx], hi_c[idx], y0=y0)
            elapsed += out.time_s
            cpu += out.cpu_s
            iters += out.iterations
            if out.z is None or out.backend_status != "solved":
                break  # "solved inaccurate" is left to the full QP (and its backup)
            status, res = self.qp._check(out.z, A, lo_c, hi_c)
            if status == "solved":
                self.reduced_hits += 1
                self._y_full[:] = 0.0
                if small._y is not None:
                    self._y_full[idx] = small._y
                return QpOutcome(
                    out.z,
                    "solved",
                    f"{out.backend_status} (reduced, {R} rows)",
                    res,
                    elapsed,
                    iters,
                    cpu,
                )
            Gz = A[:m1] @ out.z
            viol = np.maximum(Gz - hi_c[:m1], lo_c[:m1] - Gz)
            bad = np.flatnonzero(viol > self.qp.tol)
            bad = bad[~np.isin(bad, sel)][:R]
            keep = sel[np.argsort(-(viol[sel] * inv[sel]))][: R - bad.size]
            sel = np.concatenate([bad, keep])
        self.reduced_misses += 1
        self._y_full[:] = 0.0
        self._spent = (elapsed, cpu, iters)  # added to the full QP's outcome by the caller
        return None

    def _single_row_optimum(
        self, a_apf: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> np.ndarray | None:
        """The QP's exact optimum when one row alone is violated by ``a_APF``, else ``None``.

        With a single violated row ``g a <= h`` (or ``g a >= b``), the
        projection ``a* = a_APF - ((g a_APF - h) / |g|^2) g`` with ``s = 0``
        meets the KKT conditions of the QP when it meets every other row: one
        active row with multiplier ``lambda = 2 (g a_APF - h) / |g|^2 > 0``, and
        for a soft row ``lambda <= w_1`` (the slack's marginal cost), so that
        ``s = 0`` is optimal.  The point is checked against every row (the
        rows' own tolerance 0: no residual at all) before it is returned.
        """
        G = A[: self.m - 1, :3]
        Az = G @ a_apf
        up = Az - hi[: self.m - 1]
        dn = lo[: self.m - 1] - Az
        viol = np.maximum(up, dn)
        bad = np.flatnonzero(viol > 0.0)
        if bad.size != 1:
            return None
        r = int(bad[0])
        g = G[r]
        gg = float(g @ g)
        if gg == 0.0:
            return None
        v = float(viol[r])
        sign = 1.0 if up[r] > 0.0 else -1.0  # move against g for an upper row, along it for a lower
        lam = 2.0 * v / gg
        if r >= self.n_hard and lam > self.w1:
            return None
        a = a_apf - sign * (v * (1.0 + 1e-9) + 1e-12) / gg * g
        if self._worst(A, lo, hi, a) > 0.0:
            return None
        return a

    def _q(self, a_apf: np.ndarray) -> np.ndarray:
        """Linear term of ``|a - a_APF|^2 + w_1 s`` (the slack scaled)."""
        return np.array(
            [-2.0 * a_apf[0], -2.0 * a_apf[1], -2.0 * a_apf[2], self.w1 * self.slack_scale]
        )

    def _slack(self, a: np.ndarray, A: np.ndarray, lo: np.ndarray) -> float:
        """The smallest slack for which ``a`` meets every soft row."""
        soft = slice(self.n_hard, self.m - 1)
        gap = lo[soft] - A[soft, :3] @ a
        return float(max(np.max(gap, initial=0.0), 0.0))

    def _repair(self, a: np.ndarray, A: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """``a`` moved the least needed to meet every hard row (never NaN, never a jump).

        First a few projections onto the most violated row (what removes a
        solver's rounding without changing the command visibly); if rows are
        still violated, ``alpha a`` with the largest ``alpha`` in [0, 1] that
        meets them all -- ``a = 0`` meets them (their right-hand sides are
        >= 0 from a feasible state) and they are convex, so that is feasible.
        A row counts as met within ``htol`` (see ``ball_polytope``: the
        polytopes keep a relative reserve of 1e-5, which covers it).
        """
        H = A[: self.n_hard, :3]
        h = hi[: self.n_hard]
        tol = self.htol
        x = np.array(a, float)
        for _ in range(12):
            viol = H @ x - h
            j = int(np.argmax(viol)) if viol.size else 0
            if not viol.size or viol[j] <= tol:
                return x
            nj = float(H[j] @ H[j])
            if nj == 0.0:
                break
            x -= (viol[j] + 0.5 * tol) / nj * H[j]
        hpos = np.maximum(h, 0.0) + tol
        Ha = H @ a
        over = Ha > hpos
        alpha = 1.0
        if np.any(over):
            alpha = float(np.clip(np.min(hpos[over] / Ha[over]), 0.0, 1.0))
        return alpha * np.asarray(a, float)
