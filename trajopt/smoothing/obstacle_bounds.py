"""Smooth lower bounds of the signed distance to every obstacle kind, as plain data.

An optimiser needs the clearance ``phi(x) - R`` of a point to an obstacle as
a smooth function with derivatives.  The exact signed distance is only
piecewise smooth (edges and corners of boxes and polytopes, the rims of a
capped cylinder), so this module writes every kind as one *generic convex
shape*, the intersection of a (possibly degenerate) ball and half-spaces,

.. math:: O = \\{x : |W (x - c)| \\le r\\} \\cap \\{x : n_f \\cdot x \\le b_f,\\ f = 1..F\\},

with ``W = diag(w)``, ``w_i in {0, 1}``:

========================  ==================  ====================================
kind                      ball term           planes
========================  ==================  ====================================
sphere, circle            ``w = 1``, ``r``    none
vertical cylinder         ``w = (1, 1, 0)``   the two caps ``z <= z1``, ``-z <= -z0``
box, rectangle            none                the ``2 d`` faces ``+-R_i . x <= R_i . c + h_i``
polyhedron, polygon       none                the merged hull faces (``Polyhedron.hull``)
========================  ==================  ====================================

The signed distance of an intersection is at least the largest signed
distance of its members (the intersection lies inside each), so

.. math:: \\phi(x) \\;\\ge\\; \\ell(x) = \\max\\big(|W(x - c)| - r,\\ \\max_f (n_f \\cdot x - b_f)\\big),

exact for spheres and circles, exact inside every kind and outside wherever
the nearest feature is a face (or the cylinder's side or cap); near edges and
corners it is smaller than ``phi`` (conservative).  An optimiser uses the
smooth lower bound

.. math:: \\ell_\\beta(x) = \\frac{1}{\\beta}\\log\\sum_j e^{\\beta t_j(x)} - \\frac{\\log J}{\\beta}
          \\;\\le\\; \\ell(x) \\le \\phi(x)

over the ``J`` terms ``t_j``, which loses at most ``log(J) / beta``.
Constraining ``ell_beta >= R + margin`` therefore implies the true clearance
at that point.

A moving obstacle at time ``t`` is the same shape shifted by ``v t``
(``c + v t``, ``b_f + n_f . v t``).

The data of one shape is a *slot* row of :func:`slot_width` numbers
``[c (d), w (d), r, off, n_1 (d), b_1, ..., n_F (d), b_F]``; unused planes
and the ball term of a pure polytope are set to ``-BIG`` terms, so one
symbolic expression serves every kind (:mod:`trajopt.smoothing._casadi_build`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from trajopt.world.obstacles import Box, Cylinder, Polyhedron, Sphere

if TYPE_CHECKING:  # pragma: no cover
    from collections.abc import Sequence

    from trajopt.world.obstacles import Obstacle

__all__ = ["BIG", "ConvexShape", "lower_bound", "shape_of", "slot_row", "slot_width"]

#: Value of an unused term (in the units of the slot; the caller scales it).
BIG = 1e3


@dataclass(frozen=True)
class ConvexShape:
    """One obstacle as a ball-and-planes intersection at ``t = 0`` (see the module doc).

    Attributes
    ----------
    center : numpy.ndarray (d,)
        Ball centre ``c`` (m); zeros without a ball term.
    weights : numpy.ndarray (d,)
        ``w``: 1 for the axes the ball term measures, 0 for the others.
    radius : float
        ``r`` (m); unused (``ball`` false) for boxes and polytopes.
    ball : bool
        Whether the ball term exists.
    normals : numpy.ndarray (F, d)
        Unit outward normals ``n_f``.
    offsets : numpy.ndarray (F,)
        ``b_f`` (m): inside is ``n_f . x <= b_f``.
    velocity : numpy.ndarray (d,)
        Constant velocity (m/s), zeros for a static obstacle.
    """

    center: np.ndarray
    weights: np.ndarray
    radius: float
    ball: bool
    normals: np.ndarray
    offsets: np.ndarray
    velocity: np.ndarray

    @property
    def n_terms(self) -> int:
        """Number of terms ``J`` of the max (ball term plus planes)."""
        return int(self.ball) + int(self.offsets.shape[0])

    @property
    def n_planes(self) -> int:
        """``F``."""
        return int(self.offsets.shape[0])


def shape_of(ob: Obstacle) -> ConvexShape:
    """The :class:`ConvexShape` of an obstacle of any kind.

    Raises
    ------
    TypeError
        For an object that is not one of the kinds of :mod:`trajopt.world.obstacles`.
    """
    d = ob.dim
    vel = np.zeros(d) if ob.velocity is None else np.asarray(ob.velocity, float)
    if isinstance(ob, Sphere):  # also Circle
        return ConvexShape(
            np.asarray(ob.center, float), np.ones(d), float(ob.radius), True,
            np.zeros((0, d)), np.zeros(0), vel,
        )  # fmt: skip
    if isinstance(ob, Cylinder):
        c = np.array([ob.center[0], ob.center[1], 0.0])
        normals = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
        offsets = np.array([float(ob.z[1]), -float(ob.z[0])])
        return ConvexShape(
            c, np.array([1.0, 1.0, 0.0]), float(ob.radius), True, normals, offsets, vel
        )
    if isinstance(ob, Box):  # also Rectangle
        rot = np.asarray(ob.rotation, float)
        half = np.asarray(ob.size, float) / 2.0
        c = np.asarray(ob.center, float)
        axes = rot.T  # rows: the box axes in the world frame
        normals = np.concatenate([axes, -axes])
        proj = axes @ c
        offsets = np.concatenate([proj + half, -proj + half])
        return ConvexShape(np.zeros(d), np.zeros(d), 0.0, False, normals, offsets, vel)
    if isinstance(ob, Polyhedron):  # also Polygon
        h = ob.hull
        normals = np.asarray(h.normals, float).reshape(-1, d)
        offsets = np.asarray(h.offsets, float).reshape(-1)
        return ConvexShape(np.zeros(d), np.zeros(d), 0.0, False, normals, offsets, vel)
    raise TypeError(f"unknown obstacle type {type(ob).__name__}")


def lower_bound(shape: ConvexShape, points: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
    """The non-smooth lower bound ``ell(x) <= phi(x)`` (m) at ``points`` (n, d), times ``t`` (n,)."""
    x = np.asarray(points, float)
    if t is not None and np.any(shape.velocity != 0.0):
        x = x - np.asarray(t, float)[:, None] * shape.velocity
    out = np.full(x.shape[0], -np.inf)
    if shape.ball:
        diff = (x - shape.center) * shape.weights
        out = np.linalg.norm(diff, axis=1) - shape.radius
    if shape.n_planes:
        out = np.maximum(out, (x @ shape.normals.T - shape.offsets).max(axis=1))
    return out


def slot_width(dim: int, n_planes: int) -> int:
    """Numbers in one slot row: ``2 d + 2 + F (d + 1)``."""
    return 2 * dim + 2 + n_planes * (dim + 1)


def slot_row(
    shape: ConvexShape | None,
    time: float,
    origin: np.ndarray,
    scale: float,
    beta: float,
    n_planes: int,
    point: np.ndarray | None = None,
) -> np.ndarray:
    """One slot row in normalised coordinates ``(x - origin) / scale`` at time ``time``.

    ``off = log(J) / beta`` (``beta`` in the normalised unit), unused terms
    ``-BIG``; ``shape=None`` gives an all-unused row (value ``-BIG``).  A
    shape with more planes than the slot keeps the ``n_planes`` planes of
    largest ``n_f . x - b_f`` at ``point`` (m): the max over a subset of the
    terms is still a lower bound of the signed distance (a looser one away
    from ``point``).

    Raises
    ------
    ValueError
        When the shape has more planes than the slot and no ``point`` is given.
    """
    d = origin.shape[0]
    row = np.zeros(slot_width(d, n_planes))
    planes = row[2 * d + 2 :].reshape(n_planes, d + 1)
    planes[:, d] = BIG  # unused plane: 0 . x - BIG
    row[2 * d] = BIG  # unused ball: |0| - BIG
    if shape is None:
        return row
    shift = shape.velocity * float(time)
    normals, offsets = shape.normals, shape.offsets + shape.normals @ shift
    if shape.n_planes > n_planes:
        if point is None:
            raise ValueError(f"slot has {n_planes} planes, shape needs {shape.n_planes}")
        keep = np.argsort(-(normals @ np.asarray(point, float) - offsets), kind="stable")[:n_planes]
        normals, offsets = normals[keep], offsets[keep]
    if shape.ball:
        row[:d] = (shape.center + shift - origin) / scale
        row[d : 2 * d] = shape.weights
        row[2 * d] = shape.radius / scale
    k = normals.shape[0]
    row[2 * d + 1] = np.log(max(int(shape.ball) + k, 1)) / beta
    if k:
        planes[:k, :d] = normals
        planes[:k, d] = (offsets - normals @ origin) / scale
    return row


def select_near(
    shapes: Sequence[ConvexShape],
    points: np.ndarray,
    times: np.ndarray | None,
    reach: float,
    k: int,
) -> np.ndarray:
    """Indices (n, k) of the ``k`` shapes of smallest ``ell`` within ``reach`` of each point; -1 = none.

    The broad phase of the optimiser: only obstacles whose lower bound at a
    constraint point is below ``reach`` (m) get a constraint there.
    """
    n = points.shape[0]
    out = np.full((n, k), -1, dtype=np.int64)
    if not shapes or k == 0:
        return out
    vals = np.stack([lower_bound(s, points, times) for s in shapes], axis=1)  # (n, m)
    order = np.argsort(vals, axis=1, kind="stable")[:, :k]
    best = np.take_along_axis(vals, order, axis=1)
    out[:, : order.shape[1]] = np.where(best < reach, order, -1)
    return out
