"""TOPPRA's canonical linear constraints for norm limits on speed and acceleration.

Along the arc-length parameterised path (``|T| = 1``, ``K = kappa N``,
:mod:`trajopt.timing.geometry`) with ``x = sdot^2`` and ``u = sddot``:

.. math:: v = T \\dot s, \\qquad a = T u + K x .

Speed, through the tangent: ``|v| = |T| sqrt(x) <= v_max`` is the bound
``0 <= x <= v_max^2 / |T|^2`` on every grid point (toppra's ``xbound``).

Acceleration, through an *inner* polytope of the ball ``|a| <= a_max``: a
point inside it has norm at most ``a_max``, so at every grid point where the
constraint is imposed the norm cannot exceed the limit -- by construction,
not by tolerance.

``"plane"`` (default)
    ``a`` lies in the osculating plane ``span{T, N}``; in the orthonormal
    coordinates ``(T, N)`` it is ``w = (u, kappa x)`` with ``w_2 >= 0``.
    The polygon with ``m`` faces of normals at angles
    ``phi_j = (j + 1/2) pi / m``, ``j = 0 .. m - 1``, and offsets
    ``a_max cos(pi / (2 m))`` has its vertices on the circle
    (``(+-a_max, 0)`` and angles ``j pi / m``): inscribed in the half disc,
    at most ``1 - cos(pi / 2m)`` (0.48 % for m = 16) inside it.  Exact for
    any dimension: the ball's section by that plane is the disc.
``"ball"``
    ``k`` unit directions ``n_j`` of R^d (2D: a regular polygon, 3D: a
    Fibonacci sphere) and faces ``n_j . a <= a_max d_min``, ``d_min`` the
    smallest distance from the origin to a facet of ``conv{n_j}``: the
    polytope ``{n_j . a <= d_min}`` is the polar of that hull scaled by
    ``d_min``, its vertices have norm ``<= 1``, so it lies in the unit ball.

In toppra's notation (``a_i u + b_i x + c_i = v``, ``F v <= g``) both are a
constraint with ``F`` identical at every grid point.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["ball_directions", "plane_polygon", "stage_arrays"]


@lru_cache(maxsize=16)
def plane_polygon(m: int) -> tuple[np.ndarray, float]:
    """``(normals (m, 2), offset / radius)`` of the inscribed half-disc polygon."""
    phi = (np.arange(m) + 0.5) * math.pi / m
    normals = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    normals.setflags(write=False)
    return normals, math.cos(math.pi / (2 * m))


@lru_cache(maxsize=16)
def ball_directions(k: int, dim: int) -> tuple[np.ndarray, float]:
    """``(unit directions (k, dim), d_min)``: faces ``n . a <= d_min`` lie inside the unit ball."""
    if dim == 2:
        phi = 2.0 * math.pi * np.arange(k) / k
        n = np.stack([np.cos(phi), np.sin(phi)], axis=1)
        dmin = math.cos(math.pi / k)
    elif dim == 3:
        from scipy.spatial import ConvexHull

        i = np.arange(k) + 0.5
        z = 1.0 - 2.0 * i / k
        r = np.sqrt(1.0 - z * z)
        th = math.pi * (1.0 + math.sqrt(5.0)) * i
        n = np.stack([r * np.cos(th), r * np.sin(th), z], axis=1)
        hull = ConvexHull(n)
        dmin = float(np.min(-hull.equations[:, -1]))
    else:
        raise ValueError(f"the ball model needs a 2D or 3D path, got {dim}D")
    n.setflags(write=False)
    return n, dmin


def stage_arrays(
    T: np.ndarray,
    K: np.ndarray,
    kappa: np.ndarray,
    stop: np.ndarray,
    K_left: np.ndarray,
    kappa_left: np.ndarray,
    *,
    v_lim: float | None,
    a_lim: float | None,
    model: str,
    faces: int,
    directions: int,
) -> tuple[tuple[np.ndarray, ...] | None, np.ndarray]:
    """Constraint arrays at the grid points, in the scaled units of the caller.

    Parameters
    ----------
    T, K : numpy.ndarray, shape (N + 1, d)
        Unit tangent and (scaled) curvature vector at the grid points.
    kappa : numpy.ndarray, shape (N + 1,)
        ``|K|``.
    stop : numpy.ndarray of bool, shape (N + 1,)
        Points passed at rest (``x = 0``).
    K_left, kappa_left : numpy.ndarray
        Left limits of ``K`` and ``kappa`` (where the curvature jumps).
    v_lim, a_lim : float or None
        Limits in the scaled units; ``None`` = unconstrained.

    Returns
    -------
    accel : (a, b, b_left, F, g) or None
        toppra's canonical arrays of the acceleration constraint (``F`` (k, m)
        and ``g`` (k,) identical at every point, ``c = 0``) with ``b`` on the
        right of every point and ``b_left`` on its left (the end of the interval
        before it), ``None`` without ``a_lim``.
    xbound : numpy.ndarray, shape (N + 1, 2)
        Bounds on ``x``: ``[0, v_lim^2 / |T|^2]`` (``[0, 0]`` at stops).
    """
    n = T.shape[0]
    xbound = np.zeros((n, 2))
    if v_lim is None:
        xbound[:, 1] = 1e7  # toppra's seidel bounds every variable by 1e8; scaled x is O(1)
    else:
        tn2 = np.einsum("ij,ij->i", T, T)
        xbound[:, 1] = v_lim**2 / np.where(tn2 > 0.0, tn2, 1.0)
    xbound[stop, 1] = 0.0
    if a_lim is None:
        return None, xbound
    if model == "plane":
        F, ratio = plane_polygon(faces)
        a = np.zeros((n, 2))
        a[:, 0] = 1.0
        b = np.zeros((n, 2))
        b[:, 1] = np.where(stop, 0.0, kappa)  # a stop has x = 0: its curvature does not act
        bl = np.zeros((n, 2))
        bl[:, 1] = np.where(stop, 0.0, kappa_left)
    else:
        F, ratio = ball_directions(directions, T.shape[1])
        a = np.array(T, dtype=float)
        b = np.array(K, dtype=float)
        bl = np.array(K_left, dtype=float)
    g = np.full(F.shape[0], a_lim * ratio)
    return (a, b, bl, np.array(F), g), xbound
