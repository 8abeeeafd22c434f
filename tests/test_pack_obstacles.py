"""``pack_obstacles``: bit-identical to the straightforward per-obstacle packing.

``_pack_reference`` is a stored copy of the original implementation (one
obstacle at a time through ``Box.rotation``, ``Box.vertices`` and
``Obstacle.aabb``); the vectorised packing must reproduce its arrays exactly
-- same dtype, shape and bytes -- on random mixed scenes, including signed
zeros, special angles, moving obstacles and subclasses of the kinds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from trajopt.bench.collision import random_boxes
from trajopt.world.obstacles import (
    BALL,
    BOX,
    CYLINDER,
    POLYTOPE,
    Box,
    Circle,
    Cylinder,
    Obstacle,
    PackedObstacles,
    Polygon,
    Polyhedron,
    Rectangle,
    Sphere,
    pack_obstacles,
)


def _pack_reference(obstacles: list[Obstacle] | tuple[Obstacle, ...], dim: int) -> PackedObstacles:
    """The per-obstacle packing as it was before vectorisation (verbatim)."""
    n = len(obstacles)
    kind = np.zeros(n, dtype=np.int64)
    center = np.zeros((n, dim))
    velocity = np.zeros((n, dim))
    radius = np.zeros(n)
    half = np.zeros((n, dim))
    rot = np.tile(np.eye(dim), (n, 1, 1))
    aabb_lo = np.zeros((n, dim))
    aabb_hi = np.zeros((n, dim))
    moving = np.zeros(n, dtype=np.bool_)
    face_ptr = np.zeros(n + 1, dtype=np.int64)
    vert_ptr = np.zeros(n + 1, dtype=np.int64)
    normals: list[np.ndarray] = []
    offsets: list[float] = []
    edge_counts: list[int] = []
    ea: list[np.ndarray] = []
    eb: list[np.ndarray] = []
    verts: list[np.ndarray] = []
    for i, ob in enumerate(obstacles):
        if ob.dim != dim:
            raise ValueError(f"obstacle {i} ({ob.kind}) is {ob.dim}D in a {dim}D scene")
        if ob.velocity is not None:
            velocity[i] = ob.velocity
        moving[i] = ob.moving
        aabb_lo[i], aabb_hi[i] = ob.aabb(0.0)
        if isinstance(ob, Sphere):
            kind[i] = BALL
            center[i] = ob.center
            radius[i] = ob.radius
        elif isinstance(ob, Cylinder):
            kind[i] = CYLINDER
            center[i] = [ob.center[0], ob.center[1], 0.5 * (ob.z[0] + ob.z[1])]
            radius[i] = ob.radius
            half[i] = [ob.radius, ob.radius, 0.5 * (ob.z[1] - ob.z[0])]
        elif isinstance(ob, Box):
            kind[i] = BOX
            center[i] = ob.center
            half[i] = ob.size / 2.0
            rot[i] = ob.rotation
            verts.append(ob.vertices())
        elif isinstance(ob, Polyhedron):
            kind[i] = POLYTOPE
            h = ob.hull
            center[i] = h.vertices.mean(axis=0)
            verts.append(h.vertices)
            for nrm, off, loop in zip(h.normals, h.offsets, h.loops, strict=True):
                normals.append(nrm)
                offsets.append(off)
                if dim == 2:
                    ea.append(h.vertices[loop[0]])
                    eb.append(h.vertices[loop[1]])
                    edge_counts.append(1)
                else:
                    m = len(loop)
                    for j in range(m):
                        ea.append(h.vertices[loop[j]])
                        eb.append(h.vertices[loop[(j + 1) % m]])
                    edge_counts.append(m)
        else:  # pragma: no cover - closed set of kinds
            raise TypeError(f"unknown obstacle type {type(ob).__name__}")
        face_ptr[i + 1] = len(normals)
        vert_ptr[i + 1] = vert_ptr[i] + (len(verts[-1]) if kind[i] in (BOX, POLYTOPE) else 0)
    edge_ptr = np.zeros(len(normals) + 1, dtype=np.int64)
    edge_ptr[1:] = (
        np.cumsum(edge_counts, dtype=np.int64) if edge_counts else np.zeros(0, dtype=np.int64)
    )
    return PackedObstacles(
        kind=kind,
        center=center,
        velocity=velocity,
        radius=radius,
        half=half,
        rot=rot,
        face_ptr=face_ptr,
        face_normal=np.array(normals, dtype=float).reshape(-1, dim),
        face_offset=np.array(offsets, dtype=float),
        edge_ptr=edge_ptr,
        edge_a=np.array(ea, dtype=float).reshape(-1, dim),
        edge_b=np.array(eb, dtype=float).reshape(-1, dim),
        vert_ptr=vert_ptr,
        vertices=(np.concatenate(verts) if verts else np.zeros((0, dim))),
        aabb_lo=aabb_lo,
        aabb_hi=aabb_hi,
        moving=moving,
    )


def assert_identical(got: PackedObstacles, want: PackedObstacles) -> None:
    for name, a, b in zip(want._fields, got, want, strict=True):
        assert a.dtype == b.dtype, name
        assert a.shape == b.shape, name
        assert a.flags.c_contiguous == b.flags.c_contiguous, name
        assert a.tobytes() == b.tobytes(), name  # bit for bit (signed zeros too)


SPECIAL_ANGLES = [0.0, -0.0, 90.0, -90.0, 180.0, -180.0, 270.0, 45.0, 30.0, 1e-300, 360.0]


def _poly(rng, cls, c, k, **kw):
    while True:
        try:
            return cls(c + rng.normal(size=(k, c.size)), **kw)
        except ValueError:  # flat draw: try again
            continue


def rand_scene(rng, dim, n, special=False):
    obs: list[Obstacle] = []
    for _ in range(n):
        c = rng.uniform(-50.0, 50.0, dim)
        if special:
            c[rng.random(dim) < 0.3] = -0.0
        u = rng.random()
        kw = {}
        if u < 0.2:
            kw["velocity"] = rng.uniform(-2.0, 2.0, dim)
        elif u < 0.3:  # a velocity of signed zeros: present but not moving
            kw["velocity"] = np.where(rng.random(dim) < 0.5, -0.0, 0.0)
        k = rng.integers(4 if dim == 3 else 3)
        if dim == 3:
            if k == 0:
                obs.append(Sphere(c, rng.uniform(0.1, 3.0), **kw))
            elif k == 1:
                z0 = rng.uniform(-5.0, 5.0)
                obs.append(
                    Cylinder(c[:2], rng.uniform(0.1, 3.0), [z0, z0 + rng.uniform(0.1, 5)], **kw)
                )
            elif k == 2:
                rpy = rng.uniform(-180.0, 180.0, 3)
                if special:
                    rpy = rng.choice(SPECIAL_ANGLES, 3)
                obs.append(Box(c, rng.uniform(0.1, 4.0, 3), rpy, **kw))
            else:
                obs.append(_poly(rng, Polyhedron, c, int(rng.integers(4, 14)), **kw))
        elif k == 0:
            obs.append(Circle(c, rng.uniform(0.1, 3.0), **kw))
        elif k == 1:
            a = float(rng.choice(SPECIAL_ANGLES)) if special else rng.uniform(-360.0, 360.0)
            obs.append(Rectangle(c, rng.uniform(0.1, 4.0, 2), angle_deg=a, **kw))
        else:
            obs.append(_poly(rng, Polygon, c, int(rng.integers(3, 10)), **kw))
    return obs


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("seed", range(40))
def test_mixed_scenes_identical_to_reference(dim, seed):
    rng = np.random.default_rng([dim, seed])
    obs = rand_scene(rng, dim, int(rng.integers(0, 80)), special=seed % 2 == 0)
    assert_identical(pack_obstacles(obs, dim), _pack_reference(obs, dim))


def test_many_boxes_identical_to_reference():
    obs, _ = random_boxes(3000, np.random.default_rng(7))
    assert_identical(pack_obstacles(obs, 3), _pack_reference(obs, 3))
    rng = np.random.default_rng(8)
    rects = [
        Rectangle(rng.uniform(0, 100, 2), rng.uniform(0.5, 3, 2), angle_deg=rng.uniform(-180, 180))
        for _ in range(3000)
    ]
    assert_identical(pack_obstacles(rects, 2), _pack_reference(rects, 2))


@dataclass(frozen=True, eq=False)
class TiltedBox(Box):
    """A subclass overriding the rotation: packed through its own methods."""

    @property
    def rotation(self) -> np.ndarray:
        return np.eye(3)[[1, 2, 0]]


@dataclass(frozen=True, eq=False)
class Balloon(Sphere):
    pass


@dataclass(frozen=True, eq=False)
class Silo(Cylinder):
    pass


def test_subclasses_identical_to_reference():
    rng = np.random.default_rng(3)
    obs = rand_scene(rng, 3, 30)
    obs[3:3] = [
        TiltedBox([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], velocity=[0.0, 1.0, 0.0]),
        Balloon([4.0, 5.0, 6.0], 0.5),
        Silo([1.0, 1.0], 0.3, [0.0, 4.0], velocity=[1.0, 0.0, 0.0]),
    ]
    obs.append(TiltedBox([-1.0, 0.0, 1.0], [2.0, 1.0, 0.5], rpy_deg=[10.0, 20.0, 30.0]))
    got = pack_obstacles(obs, 3)
    assert_identical(got, _pack_reference(obs, 3))
    assert got.kind[3] == BOX and np.array_equal(got.rot[3], np.eye(3)[[1, 2, 0]])


@pytest.mark.parametrize("dim", [2, 3])
def test_empty_and_single_kind_scenes(dim):
    assert_identical(pack_obstacles([], dim), _pack_reference([], dim))
    rng = np.random.default_rng(dim)
    for k in range(4 if dim == 3 else 3):
        obs = [
            o for o in rand_scene(rng, dim, 60) if [BALL, CYLINDER, BOX, POLYTOPE][k] == _code(o)
        ]
        assert_identical(pack_obstacles(obs, dim), _pack_reference(obs, dim))


def _code(ob: Obstacle) -> int:
    if isinstance(ob, Sphere):
        return BALL
    if isinstance(ob, Cylinder):
        return CYLINDER
    return BOX if isinstance(ob, Box) else POLYTOPE


def test_errors_name_the_first_bad_obstacle():
    good = Sphere([0.0, 0.0, 0.0], 1.0)
    with pytest.raises(ValueError, match=r"obstacle 1 \(circle\) is 2D in a 3D scene"):
        pack_obstacles([good, Circle([0.0, 0.0], 1.0), Circle([1.0, 0.0], 1.0)], 3)

    @dataclass(frozen=True, eq=False)
    class Blob(Obstacle):
        def aabb(self, t: float = 0.0):
            return np.zeros(3), np.ones(3)

    with pytest.raises(TypeError, match="unknown obstacle type Blob"):
        pack_obstacles([good, Blob()], 3)
    with pytest.raises(TypeError, match="unknown obstacle type Blob"):
        _pack_reference([good, Blob()], 3)
