"""The follower forces of paper 000, section 3: ideal point, F_k, F_c, F_p.

Every force here is what the paper writes -- a gain times a unit vector --
with the paper's inconsistencies resolved as its *text* says (see each
function).  They are plain numpy on small arrays (a follower sees a handful
of threats per step); the obstacle distances come from
:class:`trajopt.world.collision.CollisionChecker` (exact signed distance to
each obstacle's surface, with its gradient), never from ``sampling``.

Frames: inertial ENU (x east, y north, z up), metres; the leader's body frame
has x forward (along its velocity), y left, z up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from trajopt.core.errors import InvalidParameterError

__all__ = [
    "ApfParams",
    "attraction",
    "body_rotation",
    "coupling",
    "ideal_points",
    "repulsion",
]


@dataclass(frozen=True)
class ApfParams:
    """Gains and thresholds of the follower APF (paper 000, eqs. of 3.2--3.4).

    Attributes
    ----------
    k0 : float
        Formation attraction gain ``k_0`` (paper: 5).
    c : float
        Leader coupling gain ``c`` (paper: 0.1).
    m : float
        Threat repulsion gain ``m`` (paper: 1e10).  Every force is a gain
        times a unit vector, so with ``m = 1e10`` the repulsion decides the
        direction of the summed force wherever it is active.
    attract_threshold : float
        ``F_k`` is active when the distance ``d_0`` from the follower to its
        ideal point one step ahead exceeds this (m).  The paper says "a
        certain threshold" only; default 1 m (the ideal point moves about
        ``speed * dt`` per step, so in flight ``F_k`` is nearly always on).
    dead_zone : float
        Half-width ``lambda`` of the coupling's dead zone around the desired
        leader distance ``d = |Delta|`` (m); paper: unstated; default 25 m.
    influence : float
        Width ``Delta R`` of the repulsion band beyond the threat surface
        (m); paper: unstated.  :class:`~trajopt.formation.FormationOptions`
        defaults it to 1.5 times the clearance the scene requires
        (``vehicle.radius + margin``): 315 m in the paper 000 scenes, whose
        Table 2 followers keep at least 200 m from every threat boundary.
    """

    k0: float = 5.0
    c: float = 0.1
    m: float = 1e10
    attract_threshold: float = 1.0
    dead_zone: float = 25.0
    influence: float = 315.0

    def __post_init__(self) -> None:
        for name in ("k0", "c", "m", "influence"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0.0):
                raise InvalidParameterError(f"formation.{name}: must be > 0, got {v!r}")
            object.__setattr__(self, name, v)
        for name in ("attract_threshold", "dead_zone"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0.0):
                raise InvalidParameterError(f"formation.{name}: must be >= 0, got {v!r}")
            object.__setattr__(self, name, v)


def body_rotation(velocity: np.ndarray, fallback_yaw: float = 0.0) -> np.ndarray:
    """Rotation matrices from the leader's body frame to the inertial frame.

    ``R = R_yaw(psi) R_pitch(theta)`` with ``psi = atan2(v_y, v_x)`` and the
    climb angle ``theta = atan2(v_z, |v_xy|)``: body x is the velocity
    direction, body y is horizontal, to the left.

    Paper 000 writes ``Tar_i = Path_i + R_pitch,i R_yaw,i Delta``.  Read
    literally (yaw first, then a pitch about the *inertial* y axis) the
    formation would roll sideways whenever the leader does not fly east; we
    apply the pitch in the body frame, i.e. the composition above, which is
    what "the leader's pitch and yaw" mean for a body-frame offset.

    Parameters
    ----------
    velocity : numpy.ndarray, shape (n, 3)
        Leader velocities (m/s).
    fallback_yaw : float
        Heading (rad) used when the leader never moves horizontally.  Samples
        at rest before the first motion take the first heading, later ones
        keep the previous heading.

    Returns
    -------
    numpy.ndarray, shape (n, 3, 3)
    """
    v = np.asarray(velocity, dtype=float)
    vxy = np.hypot(v[:, 0], v[:, 1])
    yaw = np.arctan2(v[:, 1], v[:, 0])
    still = vxy <= 1e-9 * max(float(np.abs(v).max(initial=0.0)), 1e-300)
    moving = np.flatnonzero(~still)
    last = float(yaw[moving[0]]) if moving.size else fallback_yaw  # a leader starting at rest
    for i in range(v.shape[0]):  # keep the last heading where the leader has none
        if still[i]:
            yaw[i] = last
        last = yaw[i]
    pitch = np.arctan2(v[:, 2], vxy)
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    R = np.empty((v.shape[0], 3, 3))
    # R_yaw @ R_pitch with R_pitch = [[cp, 0, -sp], [0, 1, 0], [sp, 0, cp]] (x towards +z)
    R[:, 0, 0] = cy * cp
    R[:, 0, 1] = -sy
    R[:, 0, 2] = -cy * sp
    R[:, 1, 0] = sy * cp
    R[:, 1, 1] = cy
    R[:, 1, 2] = -sy * sp
    R[:, 2, 0] = sp
    R[:, 2, 1] = 0.0
    R[:, 2, 2] = cp
    return R


def ideal_points(position: np.ndarray, velocity: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Paper 000 eq. (3.1): ``Tar_i = Path_i + R_i Delta``.

    Parameters
    ----------
    position, velocity : numpy.ndarray, shape (n, 3)
        Leader positions (m) and velocities (m/s) at the step times.
    offset : numpy.ndarray, shape (3,)
        ``Delta`` in the leader's body frame (x forward, y left, z up), m.

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        The ideal points (m).
    """
    R = body_rotation(velocity)
    return np.asarray(position, float) + R @ np.asarray(offset, float)


def attraction(x: np.ndarray, target_next: np.ndarray, params: ApfParams) -> np.ndarray:
    """Formation attraction ``F_k`` (paper 000, 3.2).

    .. math:: F_k = k_0 \\frac{x_k(t+1) - x_c(t)}{d_0}, \\quad d_0 = |x_k(t+1) - x_c(t)|,

    active when ``d_0 > attract_threshold``, else zero.

    Parameters
    ----------
    x : numpy.ndarray, shape (3,)
        Follower position x_c(t), m.
    target_next : numpy.ndarray, shape (3,)
        Its ideal point one step ahead, x_k(t+1), m.
    """
    e = target_next - x
    d0 = float(np.sqrt(e @ e))
    if d0 <= params.attract_threshold or d0 == 0.0:
        return np.zeros(3)
    return params.k0 * e / d0


def coupling(x: np.ndarray, leader: np.ndarray, desired: float, params: ApfParams) -> np.ndarray:
    """Leader-follower coupling ``F_c`` with its dead zone (paper 000, 3.3).

    With ``d_x = |x_t - x_c|``, ``d`` the desired distance and ``lambda`` the
    dead zone,

    * ``d_x < d - lambda`` (too close): ``F_c = -c (x_t - x_c) / d_x``,
      *repulsive* (away from the leader);
    * ``d - lambda <= d_x < d + lambda``: ``F_c = 0``;
    * ``d + lambda <= d_x`` (too far): ``F_c = +c (x_t - x_c) / d_x``,
      attractive.

    The paper's equation has the signs the other way round (attractive when
    too close, repulsive when too far), which contradicts its own text
    ("attractive when the follower is too far from the leader and repulsive
    when it is too close") and would push a distant follower further away;
    we follow the text.  At ``d_x = 0`` the force is zero (no direction).

    Parameters
    ----------
    x, leader : numpy.ndarray, shape (3,)
        Follower position x_c and leader position x_t, m.
    desired : float
        Desired leader distance ``d`` (m), here ``|Delta|``.
    """
    e = leader - x
    dx = float(np.sqrt(e @ e))
    lam = params.dead_zone
    if dx == 0.0 or desired - lam <= dx < desired + lam:
        return np.zeros(3)
    sign = -1.0 if dx < desired - lam else 1.0
    return sign * params.c * e / dx


def repulsion(
    distance: np.ndarray,
    gradient: np.ndarray,
    params: ApfParams,
    rate: np.ndarray | None = None,
    decel: float | None = None,
) -> np.ndarray:
    """Threat repulsion ``F_p`` summed over the threats (paper 000, 3.4).

    The paper writes ``F_p = m (x_c - x_oi) / d_i`` for ``R_r < d_i <= R_r +
    Delta R`` and zero beyond, with ``d_i`` the distance to the threat's
    centre and ``R_r`` its radius -- a sphere.  For every obstacle kind we use
    the exact signed distance ``phi_i = d_i - R_r`` to its surface and the
    unit gradient ``n_i`` of ``phi_i`` (for a sphere exactly the paper's
    ``(x_c - x_oi) / d_i``):

    * ``phi_i > Delta R``: 0;
    * ``0 < phi_i <= Delta R`` (the paper's band): ``m n_i``;
    * ``phi_i <= 0`` (inside the threat, where the paper is silent): the
      repulsion must be strongest there and never zero, so
      ``m (1 + |phi_i| / Delta R) n_i`` -- at least the band's value,
      growing with the depth.

    Predictive band (``rate`` and ``decel`` given): the branch is chosen on
    the distance the follower would reach before it can stop approaching,
    ``phi_i - max(0, -dphi_i/dt)^2 / (2 decel)`` instead of ``phi_i`` (the
    paper applies the band to the position only; a follower closing in at
    tens of m/s then crosses most of the band before its turn radius lets it
    turn away, and the distance it keeps depends on how steeply it met the
    threat).  Without them: the paper's test on ``phi_i``.

    Parameters
    ----------
    distance : numpy.ndarray, shape (k,)
        Signed distances ``phi_i`` to the surfaces of the nearby threats, m.
    gradient : numpy.ndarray, shape (k, 3)
        Their unit gradients ``n_i``.
    rate : numpy.ndarray, shape (k,), optional
        ``dphi_i / dt = n_i . (v - v_obstacle)``, m/s.
    decel : float, optional
        Acceleration available to stop approaching, m/s^2 (> 0).

    Returns
    -------
    numpy.ndarray, shape (3,)
    """
    f = np.zeros(3)
    dR = params.influence
    phis = np.asarray(distance, float)
    if rate is not None and decel is not None and decel > 0:
        closing = np.minimum(np.asarray(rate, float), 0.0)
        phis = phis - closing * closing / (2.0 * decel)
    for phi, n in zip(phis, np.asarray(gradient, float), strict=True):
        if phi > dR:
            continue
        scale = 1.0 if phi > 0.0 else 1.0 + (-phi) / dR
        f += params.m * scale * n
    return f
