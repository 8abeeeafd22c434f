"""Compiled row building of the follower step QP (the numbers of :class:`FollowerStep`).

A line-by-line port of the rows documented in :mod:`trajopt.formation.step`
(speed polytope, pitch wedge, brake and turn-radius rows, separation,
clearance and box half-spaces) into one compiled call per step, plus the
residual test of the APF command.  Row ``r`` of a block that is absent is
passed as ``-1``.  ``tests/test_formation_rows.py`` checks it against the
numpy reference :meth:`FollowerStep.build_reference`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from trajopt.world import numba_boot

numba_boot.ensure()  # before any of this module's functions can compile

__all__ = ["apf_command", "build_rows", "turn_rows", "worst_violation"]


@njit(cache=True)
def turn_rows(
    A: np.ndarray,
    hi: np.ndarray,
    v: np.ndarray,
    dt: float,
    r_brake: int,
    r_curv: int,
    octv: np.ndarray,
    min_turn_radius: float,
    amax: float,
    vmin: float,
    brake_fraction: float,
    turn_brake: float,
    hint: float,
) -> float:
    """Brake row and turn-radius rows for ``v``; returns the full brake level.

    ``hint < 0``: the full brake; else ``min(full, hint + turn_brake amax)``.
    ``r_curv < 0``: no turn-radius rows; ``amax < 0``: no acceleration limit.
    """
    sp = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    brake = np.inf
    full = np.inf
    if r_brake >= 0:
        if sp > 1e-9:
            brake = (sp - vmin) / dt if vmin > 0 else np.inf
            if r_curv >= 0:
                brake = min(brake, brake_fraction * sp / dt, amax)
            brake = max(brake, 0.0)
            full = brake
            if hint >= 0.0 and amax >= 0.0:
                brake = min(brake, hint + turn_brake * amax)
            for c in range(3):
                A[r_brake, c] = -v[c] / sp
            hi[r_brake] = brake
        else:
            for c in range(3):
                A[r_brake, c] = 0.0
            hi[r_brake] = np.inf
    if r_curv >= 0:
        n = octv.shape[0]
        if sp > 1e-9:
            x, y, z = v[0] / sp, v[1] / sp, v[2] / sp
            if abs(z) < 0.9:
                e1 = np.array([y, -x, 0.0])
            else:
                e1 = np.array([0.0, z, -y])
            ne = math.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2])
            e1 /= ne
            e2 = np.array([y * e1[2] - z * e1[1], z * e1[0] - x * e1[2], x * e1[1] - y * e1[0]])
            L = max(sp - min(brake, amax) * dt, 0.0)
            cmax = L**3 / (sp * min_turn_radius) * (1.0 - 1e-5) * math.cos(math.pi / n)
            for q in range(n):
                for c in range(3):
                    A[r_curv + q, c] = octv[q, 0] * e1[c] + octv[q, 1] * e2[c]
                hi[r_curv + q] = cmax
        else:
            for q in range(n):
                for c in range(3):
                    A[r_curv + q, c] = 0.0
                hi[r_curv + q] = np.inf
    return full


@njit(cache=True)
def build_rows(
    A: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    rows: np.ndarray,
    N: np.ndarray,
    octv: np.ndarray,
    coef: np.ndarray,
    box: np.ndarray,
    lim: np.ndarray,
    p: np.ndarray,
    v: np.ndarray,
    others_now: np.ndarray,
    others_cp: np.ndarray,
    obs_dist: np.ndarray,
    obs_grad: np.ndarray,
    obs_vel: np.ndarray,
    heading: np.ndarray,
    hint: float,
) -> float:
    """Fill this step's rows in place; returns the full brake level.

    ``rows``: first row of (speed, pitch, curv, brake, sep, clear, box), -1
    if absent, then ``n_others`` and ``max_obstacles``.  ``coef``: (3, 3),
    the ``v dt``, ``a dt^2`` and time coefficients of ``P_2, P_3, P_4``.
    ``box``: (2, 3) lower and upper bounds.  ``lim``: ``rho vmax``, ``tan
    pitch``, ``dt``, ``R_min``, ``amax``, ``vmin``, ``brake_fraction``,
    ``turn_brake``, ``separation``, ``clearance`` (-1 where absent).
    """
    r_speed, r_pitch, r_curv, r_brake = rows[0], rows[1], rows[2], rows[3]
    r_sep, r_clear, r_box, n_others, kmax = rows[4], rows[5], rows[6], rows[7], rows[8]
    dt = lim[2]
    if r_speed >= 0:
        for f in range(N.shape[0]):
            hi[r_speed + f] = lim[0] - (N[f, 0] * v[0] + N[f, 1] * v[1] + N[f, 2] * v[2])
    if r_pitch >= 0:
        T = lim[1]
        vxy = math.hypot(v[0], v[1])
        if vxy > 1e-9:
            u0, u1 = v[0] / vxy, v[1] / vxy
        else:
            u0, u1 = heading[0], heading[1]
        for s in range(2):
            sz = 1.0 if s == 0 else -1.0
            A[r_pitch + s, 0] = -T * u0 * dt
            A[r_pitch + s, 1] = -T * u1 * dt
            A[r_pitch + s, 2] = sz * dt
            hi[r_pitch + s] = -(-T * u0 * v[0] - T * u1 * v[1] + sz * v[2])
    full = turn_rows(
        A, hi, v, dt, r_brake, r_curv, octv, lim[3], lim[4], lim[5], lim[6], lim[7], hint
    )
    base = np.empty((3, 3))
    for m in range(3):
        for c in range(3):
            base[m, c] = p[c] + coef[0, m] * v[c]
    if r_sep >= 0:
        for j in range(n_others):
            d0 = p[0] - others_now[j, 0]
            d1 = p[1] - others_now[j, 1]
            d2 = p[2] - others_now[j, 2]
            nn = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            if nn > 0:
                n0, n1, n2 = d0 / nn, d1 / nn, d2 / nn
            else:
                n0, n1, n2 = 1.0, 0.0, 0.0
            for m in range(3):
                r = r_sep + 3 * j + m
                b = coef[1, m]
                A[r, 0], A[r, 1], A[r, 2] = n0 * b, n1 * b, n2 * b
                rel = (
                    n0 * (base[m, 0] - others_cp[j, m, 0])
                    + n1 * (base[m, 1] - others_cp[j, m, 1])
                    + n2 * (base[m, 2] - others_cp[j, m, 2])
                )
                lo[r] = lim[8] - rel
    for r in range(r_clear, r_clear + 3 * kmax):
        A[r, 0], A[r, 1], A[r, 2] = 0.0, 0.0, 0.0
        lo[r] = -np.inf
    for o in range(obs_dist.shape[0]):
        n0, n1, n2 = obs_grad[o, 0], obs_grad[o, 1], obs_grad[o, 2]
        nv = n0 * v[0] + n1 * v[1] + n2 * v[2]
        nvo = n0 * obs_vel[o, 0] + n1 * obs_vel[o, 1] + n2 * obs_vel[o, 2]
        for m in range(3):
            r = r_clear + 3 * o + m
            b = coef[1, m]
            A[r, 0], A[r, 1], A[r, 2] = n0 * b, n1 * b, n2 * b
            lo[r] = lim[9] - obs_dist[o] - coef[0, m] * nv + coef[2, m] * nvo
    for m in range(3):
        for c in range(3):
            lo[r_box + 3 * m + c] = box[0, c] - base[m, c]
            lo[r_box + 9 + 3 * m + c] = base[m, c] - box[1, c]
    return full


@njit(cache=True)
def worst_violation(A: np.ndarray, lo: np.ndarray, hi: np.ndarray, a: np.ndarray) -> float:
    """``max_r max(A_r a - hi_r, lo_r - A_r a)`` over the rows, with the slack at 0."""
    w = -np.inf
    for r in range(A.shape[0]):
        z = A[r, 0] * a[0] + A[r, 1] * a[1] + A[r, 2] * a[2]
        if z - hi[r] > w:
            w = z - hi[r]
        if lo[r] - z > w:
            w = lo[r] - z
    return w


@njit(cache=True)
def apf_command(
    p: np.ndarray,
    v: np.ndarray,
    goal: np.ndarray,
    leader: np.ndarray,
    desired: float,
    obs_dist: np.ndarray,
    obs_grad: np.ndarray,
    obs_vel: np.ndarray,
    gains: np.ndarray,
    decel: float,
    horizon: float,
    v_cap: float,
    tau: float,
) -> np.ndarray:
    """The APF acceleration command of one follower (one compiled call).

    ``F = F_k + F_c + F_p`` (:func:`~trajopt.formation.forces.attraction`,
    :func:`~trajopt.formation.forces.coupling`,
    :func:`~trajopt.formation.forces.repulsion`; the predictive band when
    ``decel > 0``, the paper's when ``decel <= 0``), the velocity command of
    :func:`~trajopt.formation.rollout.apf_velocity` (``v_cap < 0``: none) and
    the acceleration of :func:`~trajopt.formation.rollout.apf_acceleration`.
    ``gains``: ``k0, c, m, attract_threshold, dead_zone, influence``.
    """
    k0, cc, mm, thr, lam, dR = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5]
    f = np.zeros(3)
    e = goal - p
    d0 = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    if not (d0 <= thr or d0 == 0.0):
        f += k0 * e / d0
    el = leader - p
    dx = math.sqrt(el[0] * el[0] + el[1] * el[1] + el[2] * el[2])
    if not (dx == 0.0 or (desired - lam <= dx and dx < desired + lam)):
        sign = -1.0 if dx < desired - lam else 1.0
        f += sign * cc * el / dx
    fp = np.zeros(3)
    for o in range(obs_dist.shape[0]):
        phi = obs_dist[o]
        if decel > 0.0:
            rate = 0.0
            for c in range(3):
                rate += obs_grad[o, c] * (v[c] - obs_vel[o, c])
            closing = min(rate, 0.0)
            phi = phi - closing * closing / (2.0 * decel)
        if phi > dR:
            continue
        scale = 1.0 if phi > 0.0 else 1.0 + (-phi) / dR
        for c in range(3):
            fp[c] += mm * scale * obs_grad[o, c]
    f += fp
    # velocity command
    s = d0 / horizon
    if v_cap >= 0.0:
        s = min(s, v_cap)
    nf = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
    if nf == 0.0 or not math.isfinite(nf):
        vc = e / horizon
    else:
        vc = s * (f / nf)
    # acceleration in speed and heading
    sp = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    sc = math.sqrt(vc[0] * vc[0] + vc[1] * vc[1] + vc[2] * vc[2])
    if sp <= 1e-9 or sc <= 1e-9:
        return (vc - v) / tau
    vh = v / sp
    d = vc / sc
    cth = d[0] * vh[0] + d[1] * vh[1] + d[2] * vh[2]
    w = d - cth * vh
    nw = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    theta = math.atan2(nw, cth)
    if nw <= 1e-12:
        if cth > 0:
            return (sc - sp) / tau * vh
        w = np.array([-vh[1], vh[0], 0.0])
        nw = math.sqrt(w[0] * w[0] + w[1] * w[1])
        if nw == 0.0:
            nw = 1.0
    return (sc - sp) / tau * vh + sp * theta / tau * (w / nw)


@njit(cache=True)
def other_vehicles(
    P: np.ndarray,
    Vf: np.ndarray,
    cps: np.ndarray,
    leader: np.ndarray,
    leader_cp: np.ndarray,
    i: int,
    k: int,
    h: float,
    others_now: np.ndarray,
    others_cp: np.ndarray,
) -> None:
    """Fill the other vehicles' positions and control points for follower ``i`` at step ``k``.

    Row 0 is the leader (``leader`` (3,), ``leader_cp`` (3, 3)), then the
    other followers in order: those already solved this step (``j < i``)
    with their exact step's Bezier control points ``cps[j]``, the others
    predicted at constant velocity, ``P + (2/3, 1, 4/3) h V`` (shapes: ``P``,
    ``Vf`` (nf, K+1, 3), ``cps`` (nf, 3, 3); m, m/s, s).  Written in place.
    """
    nf = P.shape[0]
    for c in range(3):
        others_now[0, c] = leader[c]
        for r in range(3):
            others_cp[0, r, c] = leader_cp[r, c]
    r = 1
    for j in range(nf):
        if j == i:
            continue
        for c in range(3):
            pj = P[j, k, c]
            others_now[r, c] = pj
            if j < i:
                for q in range(3):
                    others_cp[r, q, c] = cps[j, q, c]
            else:
                vj = Vf[j, k, c]
                others_cp[r, 0, c] = pj + (2.0 / 3.0) * h * vj
                others_cp[r, 1, c] = pj + h * vj
                others_cp[r, 2, c] = pj + (4.0 / 3.0) * h * vj
        r += 1


@njit(cache=True)
def advance(
    P: np.ndarray,
    Vf: np.ndarray,
    Af: np.ndarray,
    cps: np.ndarray,
    i: int,
    k: int,
    a: np.ndarray,
    h: float,
) -> None:
    """One step of the double integrator for follower ``i``, in place.

    ``P[k+1] = P[k] + V h + a h^2 / 2``, ``V[k+1] = V[k] + a h``,
    ``Af[k] = a``, and the step's cubic Bezier control points after the
    first: ``p + 2/3 v h + a h^2 / 6``, ``P[k+1]``, ``P[k+1] + V[k+1] h / 3``
    (m, m/s, m/s^2, s).
    """
    for c in range(3):
        p = P[i, k, c]
        v = Vf[i, k, c]
        ac = a[c]
        Af[i, k, c] = ac
        p1 = p + v * h + 0.5 * ac * h * h
        v1 = v + ac * h
        P[i, k + 1, c] = p1
        Vf[i, k + 1, c] = v1
        cps[i, 0, c] = p + (2.0 / 3.0) * v * h + ac * h * h / 6.0
        cps[i, 1, c] = p1
        cps[i, 2, c] = p1 + v1 * h / 3.0
