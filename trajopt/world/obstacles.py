"""Keep-out zones: the obstacle kinds of ``spec/scene.md`` and their packed form.

Every obstacle is a closed convex set that may translate at constant velocity
from ``t = 0``: its position at time ``t`` is its position at ``t = 0`` plus
``velocity * t``.  A query at time ``t`` against a moving obstacle is therefore
the same query at ``t = 0`` with the point shifted by ``-velocity * t``; the
collision kernels rely on this.

3D kinds: :class:`Sphere`, :class:`Cylinder` (vertical, capped),
:class:`Box` (oriented), :class:`Polyhedron` (convex hull of vertices).
2D kinds: :class:`Circle`, :class:`Rectangle` (oriented), :class:`Polygon`.

:func:`pack_obstacles` turns a sequence of obstacles into the flat arrays of
:class:`PackedObstacles` that the compiled kernels read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple, Self, cast

import numpy as np

from trajopt.world import hull_cache

# Re-exported: the hull construction lives in trajopt.world.hull.
from trajopt.world.hull import MERGE_TOL_REL as MERGE_TOL_REL
from trajopt.world.hull import MIN_RELATIVE_WIDTH as MIN_RELATIVE_WIDTH
from trajopt.world.hull import FlatHullError as FlatHullError
from trajopt.world.hull import HullFaces as HullFaces
from trajopt.world.hull import HullSelfCheckError as HullSelfCheckError
from trajopt.world.hull import convex_hull_faces as convex_hull_faces
from trajopt.world.hull import convex_hull_faces_many

#: Kind codes of the packed form.
BALL, CYLINDER, BOX, POLYTOPE = 0, 1, 2, 3


def _arr(x: Any, n: int | None = None) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    if n is not None and a.shape != (n,):
        raise ValueError(f"expected {n} numbers, got shape {a.shape}")
    return a


def rotation_from_rpy(rpy_deg: np.ndarray) -> np.ndarray:
    """Rotation matrix of roll, pitch, yaw in degrees.

    Convention: intrinsic Z-Y-X (yaw about z, then pitch about the new y, then
    roll about the new x), i.e. ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.  The
    columns of ``R`` are the box's local axes expressed in the world frame.

    Parameters
    ----------
    rpy_deg : array_like, shape (3,)
        Roll, pitch, yaw in degrees.

    Returns
    -------
    numpy.ndarray, shape (3, 3)
    """
    r, p, y = np.deg2rad(np.asarray(rpy_deg, dtype=float))
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def rotation_2d(angle_deg: float) -> np.ndarray:
    """Rotation matrix of a counter-clockwise angle in degrees, shape (2, 2)."""
    a = math.radians(angle_deg)
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


@dataclass(frozen=True, eq=False)
class Obstacle:
    """Base of the obstacle kinds.

    Attributes
    ----------
    velocity : numpy.ndarray or None, shape (d,)
        Constant velocity in m/s from ``t = 0``; ``None`` for a static obstacle.
    label : str or None
        Free-form name used in reports (``"radar-1"``).
    """

    kind: ClassVar[str] = ""
    dim: ClassVar[int] = 3
    velocity: np.ndarray | None = field(default=None, kw_only=True)
    label: str | None = field(default=None, kw_only=True)

    def __post_init__(self) -> None:
        if self.velocity is not None:
            object.__setattr__(self, "velocity", _arr(self.velocity, self.dim))

    @property
    def moving(self) -> bool:
        """True when the obstacle has a non-zero velocity."""
        return self.velocity is not None and bool(np.any(self.velocity != 0.0))

    def offset(self, t: float) -> np.ndarray:
        """Displacement at time ``t`` (s) relative to ``t = 0``, shape (d,)."""
        if self.velocity is None:
            return np.zeros(self.dim)
        return self.velocity * float(t)

    def vertices(self) -> np.ndarray:  # pragma: no cover - overridden
        """Vertices of a polytope at ``t = 0``; empty for round kinds."""
        return np.zeros((0, self.dim))

    def aabb(self, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
        """Axis-aligned bounding box ``(lo, hi)`` at time ``t``."""
        raise NotImplementedError

    def _params(self) -> dict[str, Any]:  # pragma: no cover - overridden
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """The obstacle in the form of ``spec/scene.md`` (``{kind: {...}}``)."""
        body = self._params()
        if self.velocity is not None:
            body["velocity"] = self.velocity.tolist()
        if self.label is not None:
            body["label"] = self.label
        return {self.kind: body}

    def __eq__(self, other: object) -> bool:
        return type(self) is type(other) and _deep_equal(self.to_dict(), other.to_dict())  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash(repr(self.to_dict()))


def _deep_equal(a: Any, b: Any) -> bool:
    return a == b


@dataclass(frozen=True, eq=False)
class Sphere(Obstacle):
    """Ball ``|x - center| <= radius`` in 3D (m)."""

    kind: ClassVar[str] = "sphere"
    dim: ClassVar[int] = 3
    center: np.ndarray
    radius: float

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "center", _arr(self.center, self.dim))
        object.__setattr__(self, "radius", float(self.radius))

    def aabb(self, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        c = self.center + self.offset(t)
        return c - self.radius, c + self.radius

    def _params(self) -> dict[str, Any]:
        return {"center": self.center.tolist(), "radius": self.radius}


@dataclass(frozen=True, eq=False)
class Circle(Sphere):
    """Disc ``|x - center| <= radius`` in 2D (m)."""

    kind: ClassVar[str] = "circle"
    dim: ClassVar[int] = 2


@dataclass(frozen=True, eq=False)
class Cylinder(Obstacle):
    """Vertical capped cylinder: ``|xy - center| <= radius`` and ``z[0] <= z <= z[1]``."""

    kind: ClassVar[str] = "cylinder"
    dim: ClassVar[int] = 3
    center: np.ndarray
    radius: float
    z: np.ndarray

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "center", _arr(self.center, 2))
        object.__setattr__(self, "radius", float(self.radius))
        object.__setattr__(self, "z", _arr(self.z, 2))

    def aabb(self, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        o = self.offset(t)
        lo = np.array([self.center[0] - self.radius, self.center[1] - self.radius, self.z[0]])
        hi = np.array([self.center[0] + self.radius, self.center[1] + self.radius, self.z[1]])
        return lo + o, hi + o

    def _params(self) -> dict[str, Any]:
        return {"center": self.center.tolist(), "radius": self.radius, "z": self.z.tolist()}


@dataclass(frozen=True, eq=False)
class Box(Obstacle):
    """Oriented box in 3D: ``size`` full edge lengths (m), ``rpy_deg`` orientation.

    See :func:`rotation_from_rpy` for the angle convention.
    """

    kind: ClassVar[str] = "box"
    dim: ClassVar[int] = 3
    center: np.ndarray
    size: np.ndarray
    rpy_deg: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "center", _arr(self.center, self.dim))
        object.__setattr__(self, "size", _arr(self.size, self.dim))
        object.__setattr__(self, "rpy_deg", _arr(self.rpy_deg, 3))

    @property
    def rotation(self) -> np.ndarray:
        """Columns are the box axes in the world frame, shape (d, d)."""
        return rotation_from_rpy(self.rpy_deg)

    def vertices(self) -> np.ndarray:
        d = self.dim
        signs = np.array(np.meshgrid(*([[-1.0, 1.0]] * d), indexing="ij")).reshape(d, -1).T
        return self.center + (signs * (self.size / 2.0)) @ self.rotation.T

    def aabb(self, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        ext = np.abs(self.rotation) @ (self.size / 2.0)
        c = self.center + self.offset(t)
        return c - ext, c + ext

    def _params(self) -> dict[str, Any]:
        return {
            "center": self.center.tolist(),
            "size": self.size.tolist(),
            "rpy_deg": self.rpy_deg.tolist(),
        }


@dataclass(frozen=True, eq=False)
class Rectangle(Box):
    """Oriented rectangle in 2D: ``size`` full side lengths (m), ``angle_deg`` CCW."""

    kind: ClassVar[str] = "rectangle"
    dim: ClassVar[int] = 2
    rpy_deg: np.ndarray = field(default_factory=lambda: np.zeros(3), repr=False)
    angle_deg: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "angle_deg", float(self.angle_deg))
        super().__post_init__()

    @property
    def rotation(self) -> np.ndarray:
        return rotation_2d(self.angle_deg)

    def _params(self) -> dict[str, Any]:
        return {
            "center": self.center.tolist(),
            "size": self.size.tolist(),
            "angle_deg": self.angle_deg,
        }


@dataclass(frozen=True, eq=False)
class Polyhedron(Obstacle):
    """Convex hull of ``vertices`` in 3D, shape (k, 3), k >= 4, full-dimensional.

    ``points`` are kept as given; :attr:`hull` holds the merged, strictly
    convex faces of :func:`~trajopt.world.hull.convex_hull_faces` (computed
    once, self-checked).  The constructor builds them at once (so it raises
    as below); :meth:`deferred` -- the scene loader's route for big scenes --
    builds them on first use of :attr:`hull`, after the caller has settled
    the flatness rule (:func:`~trajopt.world.hull.certainly_solid`).

    Raises
    ------
    ValueError
        Wrong shape or non-finite points.
    FlatHullError
        (a ``ValueError``) A flat hull, or one with ``minimum width /
        diameter < MIN_RELATIVE_WIDTH`` (``1e-6``).
    HullSelfCheckError
        The faces failed their self-check.
    """

    kind: ClassVar[str] = "polyhedron"
    dim: ClassVar[int] = 3
    points: np.ndarray

    def __post_init__(self) -> None:
        super().__post_init__()
        pts = np.array(self.points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != self.dim:
            raise ValueError(f"vertices must have shape (k, {self.dim})")
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "_hull", convex_hull_faces(pts))

    @classmethod
    def deferred(
        cls,
        points: Any,
        *,
        velocity: np.ndarray | None = None,
        label: str | None = None,
    ) -> Self:
        """The obstacle of ``points`` with its faces built on first use of :attr:`hull`.

        For callers that have already established that ``points`` pass the
        flatness rule (the loader, with
        :func:`~trajopt.world.hull.certainly_solid`): the faces are then the
        same :func:`~trajopt.world.hull.convex_hull_faces` builds in the
        constructor -- the same call on the same points --, built and
        self-checked later (a :class:`HullSelfCheckError` is then raised by
        the first :attr:`hull` access, e.g. packing for the checker).

        Raises
        ------
        ValueError
            Wrong shape.
        """
        ob = cls.__new__(cls)
        object.__setattr__(ob, "velocity", velocity)
        object.__setattr__(ob, "label", label)
        Obstacle.__post_init__(ob)
        pts = np.array(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != cls.dim:
            raise ValueError(f"vertices must have shape (k, {cls.dim})")
        pts.setflags(write=False)
        object.__setattr__(ob, "points", pts)
        object.__setattr__(ob, "_hull", None)
        return ob

    @property
    def hull(self) -> HullFaces:
        """Faces of the hull (merged, strictly convex, oriented); computed once."""
        h = self._hull  # type: ignore[attr-defined]
        if h is None:
            h = convex_hull_faces(self.points)
            object.__setattr__(self, "_hull", h)
        return h  # type: ignore[no-any-return]

    def vertices(self) -> np.ndarray:
        return self.hull.vertices

    def aabb(self, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        # all given points: those removed from the loops (within the merge
        # tolerance of a face) still belong to the set
        v = self.points + self.offset(t)
        return v.min(axis=0), v.max(axis=0)

    def _params(self) -> dict[str, Any]:
        return {"vertices": self.points.tolist()}


@dataclass(frozen=True, eq=False)
class Polygon(Polyhedron):
    """Convex hull of ``vertices`` in 2D, shape (k, 2), k >= 3, not collinear."""

    kind: ClassVar[str] = "polygon"
    dim: ClassVar[int] = 2


#: Obstacle classes by the YAML key of ``spec/scene.md``.
KINDS_3D: dict[str, type[Obstacle]] = {
    "sphere": Sphere,
    "cylinder": Cylinder,
    "box": Box,
    "polyhedron": Polyhedron,
}
KINDS_2D: dict[str, type[Obstacle]] = {"circle": Circle, "rectangle": Rectangle, "polygon": Polygon}


class PackedObstacles(NamedTuple):
    """Flat arrays read by the compiled kernels (all at ``t = 0``).

    ``n`` obstacles in ``d`` dimensions; ``F`` faces and ``E`` face edges of
    all polytopes together.  Unused fields of a kind hold zeros.

    Attributes
    ----------
    kind : int64 (n,)
        ``BALL`` (sphere, circle), ``CYLINDER``, ``BOX`` (box, rectangle),
        ``POLYTOPE`` (polyhedron, polygon).
    center : float64 (n, d)
        Ball centre; cylinder ``(x, y, (z0 + z1) / 2)``; box centre;
        polytope vertex mean.
    velocity : float64 (n, d)
        Zero for static obstacles.
    radius : float64 (n,)
        Ball or cylinder radius.
    half : float64 (n, d)
        Box half extents along its own axes; cylinder ``(r, r, (z1 - z0) / 2)``.
    rot : float64 (n, d, d)
        Box axes as columns (world from local); identity for other kinds.
    face_ptr : int64 (n + 1,)
        Faces of obstacle ``i`` are ``face_ptr[i]:face_ptr[i + 1]``.
    face_normal : float64 (F, d)
        Unit outward normals; inside is ``normal @ x <= offset`` for all faces.
    face_offset : float64 (F,)
    edge_ptr : int64 (F + 1,)
        Boundary edges of face ``f`` are ``edge_ptr[f]:edge_ptr[f + 1]``;
        in 3D ordered counter-clockwise seen from outside; in 2D a face is an
        edge and has exactly one entry, the edge itself.
    edge_a, edge_b : float64 (E, d)
        Edge endpoints.
    vert_ptr : int64 (n + 1,)
        Vertices of polytope ``i`` are ``vertices[vert_ptr[i]:vert_ptr[i + 1]]``
        (also filled for boxes, empty for round kinds).
    vertices : float64 (V, d)
    aabb_lo, aabb_hi : float64 (n, d)
        Bounding boxes at ``t = 0``.
    moving : bool (n,)
    """

    kind: np.ndarray
    center: np.ndarray
    velocity: np.ndarray
    radius: np.ndarray
    half: np.ndarray
    rot: np.ndarray
    face_ptr: np.ndarray
    face_normal: np.ndarray
    face_offset: np.ndarray
    edge_ptr: np.ndarray
    edge_a: np.ndarray
    edge_b: np.ndarray
    vert_ptr: np.ndarray
    vertices: np.ndarray
    aabb_lo: np.ndarray
    aabb_hi: np.ndarray
    moving: np.ndarray

    @property
    def n(self) -> int:
        """Number of obstacles."""
        return int(self.kind.shape[0])

    @property
    def dim(self) -> int:
        """Dimension d."""
        return int(self.center.shape[1])

    @property
    def nbytes(self) -> int:
        """Memory held by the arrays, bytes."""
        return int(sum(a.nbytes for a in self))


def _box_signs_t(d: int) -> np.ndarray:
    """Vertex sign patterns of a d-box, shape (d, 2**d): the transpose of :meth:`Box.vertices`' ``signs``."""
    return np.array(np.meshgrid(*([[-1.0, 1.0]] * d), indexing="ij")).reshape(d, -1)


def _cos_sin(angles_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``math.cos`` and ``math.sin`` elementwise (libm, as the scalar code uses; not numpy's SIMD)."""
    flat = angles_rad.ravel().tolist()
    cos = np.fromiter(map(math.cos, flat), dtype=float, count=len(flat))
    sin = np.fromiter(map(math.sin, flat), dtype=float, count=len(flat))
    return cos.reshape(angles_rad.shape), sin.reshape(angles_rad.shape)


def _rotations_rpy(rpy_deg: np.ndarray) -> np.ndarray:
    """:func:`rotation_from_rpy` of each row of ``rpy_deg`` (m, 3), bit for bit; shape (m, 3, 3).

    Same operations in the same order: ``np.deg2rad``, libm cos/sin, then the
    stacked products ``(Rz @ Ry) @ Rx`` (numpy's matmul runs the same per-matrix
    routine for a stack as for a single 3 x 3 product).
    """
    m = rpy_deg.shape[0]
    cos, sin = _cos_sin(np.deg2rad(rpy_deg))
    cr, cp, cy = cos[:, 0], cos[:, 1], cos[:, 2]
    sr, sp, sy = sin[:, 0], sin[:, 1], sin[:, 2]
    rz = np.zeros((m, 3, 3))
    rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = cy, -sy, sy, cy, 1.0
    ry = np.zeros((m, 3, 3))
    ry[:, 0, 0], ry[:, 0, 2], ry[:, 1, 1], ry[:, 2, 0], ry[:, 2, 2] = cp, sp, 1.0, -sp, cp
    rx = np.zeros((m, 3, 3))
    rx[:, 0, 0], rx[:, 1, 1], rx[:, 1, 2], rx[:, 2, 1], rx[:, 2, 2] = 1.0, cr, -sr, sr, cr
    return np.matmul(np.matmul(rz, ry), rx)


def _rotations_2d(angles_deg: list[float]) -> np.ndarray:
    """:func:`rotation_2d` of each angle, bit for bit; shape (m, 2, 2)."""
    m = len(angles_deg)
    rad = np.fromiter(map(math.radians, angles_deg), dtype=float, count=m)
    cos, sin = _cos_sin(rad)
    rot = np.empty((m, 2, 2))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1] = cos, -sin, sin, cos
    return rot


def _build_deferred(obstacles: list[Obstacle]) -> list[Polyhedron]:
    """Faces of the not yet built :meth:`Polyhedron.deferred` obstacles: cached, or at once.

    Up to :data:`~trajopt.world.hull_cache.MAX_ENTRIES_PER_SCENE` of them are
    first looked up in the on-disk cache (:mod:`trajopt.world.hull_cache`:
    an entry is used only when it verifies as the hull of the points).  The
    remaining 3D ones are built by
    :func:`~trajopt.world.hull.convex_hull_faces_many`, which gives, bit for
    bit, the faces each :attr:`Polyhedron.hull` would build (the loader
    screened them for flatness).  On a self-check failure nothing is stored
    here: the per-obstacle loop of :func:`pack_obstacles` then builds them one
    by one and raises naming the first failing obstacle.

    Returns
    -------
    list of Polyhedron
        The obstacles to store in the cache once their faces are built (the
        cache misses), empty when the cache is off or the scene too large.
    """
    todo = [
        ob for ob in obstacles if isinstance(ob, Polyhedron) and ob.__dict__.get("_hull", 0) is None
    ]
    missed: list[Polyhedron] = []
    if todo and len(todo) <= hull_cache.MAX_ENTRIES_PER_SCENE and hull_cache.enabled():
        for ob in todo:
            h = hull_cache.load(ob.points)
            if h is None:
                missed.append(ob)
            else:
                object.__setattr__(ob, "_hull", h)
        todo = missed
    todo3 = [ob for ob in todo if type(ob) is Polyhedron]
    if len(todo3) < 2:
        return missed
    try:
        faces = convex_hull_faces_many([ob.points for ob in todo3])
    except (HullSelfCheckError, ValueError):
        return missed
    for ob, h in zip(todo3, faces, strict=True):
        object.__setattr__(ob, "_hull", h)
    return missed


def pack_obstacles(obstacles: list[Obstacle] | tuple[Obstacle, ...], dim: int) -> PackedObstacles:
    """Pack ``obstacles`` into :class:`PackedObstacles`.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        All of dimension ``dim``.
    dim : int
        2 or 3.

    Raises
    ------
    ValueError
        An obstacle of another dimension (the first one is named).
    TypeError
        An object that is not one of the obstacle kinds.

    Notes
    -----
    Spheres, circles, cylinders, boxes and rectangles are packed a whole kind
    at a time (one stacked rotation product for all boxes, their vertices and
    bounding boxes in a few array operations); polytopes and subclasses of
    the kinds go one by one through their own ``hull``, ``vertices`` and
    ``aabb``.  The arrays are bit for bit those of packing each obstacle on
    its own with :meth:`Box.rotation`, :meth:`Box.vertices` and
    :meth:`Obstacle.aabb` (``tests/test_pack_obstacles.py`` keeps that
    reference).
    """
    n = len(obstacles)
    kind = np.zeros(n, dtype=np.int64)
    center = np.zeros((n, dim))
    velocity = np.zeros((n, dim))
    radius = np.zeros(n)
    half = np.zeros((n, dim))
    rot = np.tile(np.eye(dim), (n, 1, 1))
    aabb_lo = np.zeros((n, dim))
    aabb_hi = np.zeros((n, dim))
    n_faces = np.zeros(n, dtype=np.int64)
    n_verts = np.zeros(n, dtype=np.int64)

    # One pass in order: validation (first error wins) and grouping by exact type.
    balls: list[int] = []
    cyls: list[int] = []
    boxes: list[int] = []
    ball_obs: list[Sphere] = []
    cyl_obs: list[Cylinder] = []
    box_obs: list[Box] = []
    others: list[int] = []  # polytopes and subclasses: packed one by one
    with_vel: list[int] = []
    for i, ob in enumerate(obstacles):
        if ob.dim != dim:
            raise ValueError(f"obstacle {i} ({ob.kind}) is {ob.dim}D in a {dim}D scene")
        t = type(ob)
        if t is Sphere or t is Circle:
            balls.append(i)
            ball_obs.append(cast(Sphere, ob))
        elif t is Cylinder:
            cyls.append(i)
            cyl_obs.append(cast(Cylinder, ob))
        elif t is Box or t is Rectangle:
            boxes.append(i)
            box_obs.append(cast(Box, ob))
        elif isinstance(ob, (Sphere, Cylinder, Box, Polyhedron)):
            others.append(i)
        else:  # pragma: no cover - closed set of kinds
            ob.aabb(0.0)  # (what the per-obstacle packing evaluated before the kind)
            raise TypeError(f"unknown obstacle type {type(ob).__name__}")
        if ob.velocity is not None:
            with_vel.append(i)

    if with_vel:
        velocity[with_vel] = np.array([obstacles[i].velocity for i in with_vel])
    moving = np.any(velocity != 0.0, axis=1)
    off0 = velocity * 0.0  # Obstacle.offset(0.0) of every obstacle

    if balls:
        idx = np.array(balls)
        c = np.array([ob.center for ob in ball_obs])
        r = np.array([ob.radius for ob in ball_obs])
        kind[idx] = BALL
        center[idx] = c
        radius[idx] = r
        c0 = c + off0[idx]
        aabb_lo[idx] = c0 - r[:, None]
        aabb_hi[idx] = c0 + r[:, None]
    if cyls:
        idx = np.array(cyls)
        xy = np.array([ob.center for ob in cyl_obs])
        z = np.array([ob.z for ob in cyl_obs])
        r = np.array([ob.radius for ob in cyl_obs])
        kind[idx] = CYLINDER
        center[idx] = np.stack([xy[:, 0], xy[:, 1], 0.5 * (z[:, 0] + z[:, 1])], axis=1)
        radius[idx] = r
        half[idx] = np.stack([r, r, 0.5 * (z[:, 1] - z[:, 0])], axis=1)
        o = off0[idx]
        aabb_lo[idx] = np.stack([xy[:, 0] - r, xy[:, 1] - r, z[:, 0]], axis=1) + o
        aabb_hi[idx] = np.stack([xy[:, 0] + r, xy[:, 1] + r, z[:, 1]], axis=1) + o
    box_verts = None
    if boxes:
        idx = np.array(boxes)
        c = np.array([ob.center for ob in box_obs])
        hb = np.array([ob.size for ob in box_obs]) / 2.0
        if dim == 3:  # all Box
            rb = _rotations_rpy(np.array([ob.rpy_deg for ob in box_obs]))
        else:  # all Rectangle
            rb = _rotations_2d([cast(Rectangle, ob).angle_deg for ob in box_obs])
        kind[idx] = BOX
        center[idx] = c
        half[idx] = hb
        rot[idx] = rb
        # Box.vertices: center + (signs * half) @ R.T, with signs laid out as there
        # (column-major (2**d, d)) so that every per-box product is the same BLAS call.
        sg = (_box_signs_t(dim)[None, :, :] * hb[:, :, None]).transpose(0, 2, 1)
        box_verts = c[:, None, :] + np.matmul(sg, rb.transpose(0, 2, 1))
        n_verts[idx] = 2**dim
        # Box.aabb: |R| @ half about the centre
        ext = np.matmul(np.abs(rb), hb[:, :, None])[:, :, 0]
        c0 = c + off0[idx]
        aabb_lo[idx] = c0 - ext
        aabb_hi[idx] = c0 + ext

    to_cache = _build_deferred([obstacles[i] for i in others])
    # Polyhedron.aabb(0.0) of the static polyhedra at once: min / max of points + 0.0
    static = [
        i for i in others if type(obstacles[i]) is Polyhedron and obstacles[i].velocity is None
    ]
    if static:
        pts = [cast(Polyhedron, obstacles[i]).points for i in static]
        lens = np.fromiter(map(len, pts), dtype=np.int64, count=len(pts))
        cat = np.concatenate(pts) + np.zeros(dim)
        first = np.cumsum(lens) - lens
        aabb_lo[static] = np.minimum.reduceat(cat, first, axis=0)
        aabb_hi[static] = np.maximum.reduceat(cat, first, axis=0)
    done = set(static)
    other_verts: list[np.ndarray] = []
    hulls: list[HullFaces] = []
    for i in others:
        ob = obstacles[i]
        if i not in done:  # (static polyhedra: not moving, aabb above)
            moving[i] = ob.moving
            aabb_lo[i], aabb_hi[i] = ob.aabb(0.0)
        if isinstance(ob, Sphere):
            kind[i] = BALL
            center[i] = ob.center
            radius[i] = ob.radius
            other_verts.append(np.zeros((0, dim)))
        elif isinstance(ob, Cylinder):
            kind[i] = CYLINDER
            center[i] = [ob.center[0], ob.center[1], 0.5 * (ob.z[0] + ob.z[1])]
            radius[i] = ob.radius
            half[i] = [ob.radius, ob.radius, 0.5 * (ob.z[1] - ob.z[0])]
            other_verts.append(np.zeros((0, dim)))
        elif isinstance(ob, Box):
            kind[i] = BOX
            center[i] = ob.center
            half[i] = ob.size / 2.0
            rot[i] = ob.rotation
            other_verts.append(ob.vertices())
        else:
            assert isinstance(ob, Polyhedron)
            kind[i] = POLYTOPE
            try:
                h = ob.hull  # built here for a deferred obstacle (Polyhedron.deferred)
            except HullSelfCheckError as exc:
                raise HullSelfCheckError(f"obstacle {i} ({ob.kind}): {exc}") from exc
            center[i] = np.add.reduce(h.vertices, axis=0) / len(h.vertices)  # = mean, cheaper
            other_verts.append(h.vertices)
            hulls.append(h)
            n_faces[i] = len(h.normals)
        n_verts[i] = len(other_verts[-1])
    for ob in to_cache:
        hull_cache.store(ob.points, ob.hull)

    vert_ptr = np.zeros(n + 1, dtype=np.int64)
    vert_ptr[1:] = np.cumsum(n_verts)
    vertices = np.empty((int(vert_ptr[-1]), dim))
    if box_verts is not None:
        rows = vert_ptr[np.array(boxes)][:, None] + np.arange(2**dim)
        vertices[rows.ravel()] = box_verts.reshape(-1, dim)
    for i, v in zip(others, other_verts, strict=True):
        vertices[vert_ptr[i] : vert_ptr[i + 1]] = v

    face_ptr = np.zeros(n + 1, dtype=np.int64)
    face_ptr[1:] = np.cumsum(n_faces)
    n_f = int(face_ptr[-1])
    edge_ptr = np.zeros(n_f + 1, dtype=np.int64)
    if n_f:
        polys = [i for i in others if kind[i] == POLYTOPE]
        face_normal = np.concatenate([np.asarray(h.normals, dtype=float) for h in hulls])
        face_normal = face_normal.reshape(-1, dim)
        face_offset = np.concatenate([np.asarray(h.offsets, dtype=float) for h in hulls])
        loops = [loop for h in hulls for loop in h.loops]
        lens = np.fromiter(map(len, loops), dtype=np.int64, count=len(loops))
        # each face's loop indexes its polytope's block of ``vertices``
        base = np.repeat(vert_ptr[np.array(polys)], n_faces[np.array(polys)])
        cat = np.concatenate(loops).astype(np.int64) + np.repeat(base, lens)
        ends = np.cumsum(lens)
        starts = ends - lens
        if dim == 2:  # a face is one edge: (loop[0], loop[1])
            ia, ib = cat[starts], cat[starts + 1]
            edge_ptr[1:] = np.arange(1, n_f + 1)
        else:  # (loop[j], loop[(j + 1) % m]) for each face
            nxt = np.arange(1, cat.size + 1)
            nz = lens > 0
            nxt[ends[nz] - 1] = starts[nz]
            ia, ib = cat, cat[nxt]
            edge_ptr[1:] = ends
        edge_a, edge_b = vertices[ia], vertices[ib]
    else:
        face_normal = np.zeros((0, dim))
        face_offset = np.zeros(0)
        edge_a = np.zeros((0, dim))
        edge_b = np.zeros((0, dim))
    return PackedObstacles(
        kind=kind,
        center=center,
        velocity=velocity,
        radius=radius,
        half=half,
        rot=rot,
        face_ptr=face_ptr,
        face_normal=face_normal,
        face_offset=face_offset,
        edge_ptr=edge_ptr,
        edge_a=edge_a,
        edge_b=edge_b,
        vert_ptr=vert_ptr,
        vertices=vertices,
        aabb_lo=aabb_lo,
        aabb_hi=aabb_hi,
        moving=moving,
    )
