"""The reference signed distances against closed forms and an independent solver."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial import ConvexHull

from trajopt.world.obstacles import (
    Box,
    Circle,
    Cylinder,
    Polygon,
    Polyhedron,
    Rectangle,
    Sphere,
    rotation_2d,
    rotation_from_rpy,
)
from trajopt.world.reference import min_signed_distance, signed_distance

RNG_SEED = 20240611


def _rng() -> np.random.Generator:
    return np.random.default_rng(RNG_SEED)


# --------------------------------------------------------------------------- closed forms


def test_sphere_and_circle_closed_form() -> None:
    rng = _rng()
    p = rng.uniform(-5, 5, (200, 3))
    s = Sphere(center=[1.0, -2.0, 0.5], radius=1.5)
    np.testing.assert_allclose(signed_distance(s, p), np.linalg.norm(p - s.center, axis=1) - 1.5)
    c = Circle(center=[1.0, 2.0], radius=0.5)
    q = rng.uniform(-5, 5, (200, 2))
    np.testing.assert_allclose(signed_distance(c, q), np.linalg.norm(q - c.center, axis=1) - 0.5)
    assert signed_distance(s, s.center)[0] == pytest.approx(-1.5)


def test_cylinder_regions() -> None:
    cyl = Cylinder(center=[0.0, 0.0], radius=2.0, z=[1.0, 5.0])
    pts = np.array(
        [
            [5.0, 0.0, 3.0],  # beside the mantle: rho - r
            [0.5, 0.5, 9.0],  # above the top cap: z - z1
            [0.0, 1.0, -1.0],  # below the bottom cap: z0 - z
            [5.0, 0.0, 9.0],  # beyond the top rim: hypot
            [0.0, 0.0, 3.0],  # axis centre: -min(r, half height)
            [1.5, 0.0, 4.9],  # inside near the top: -(z1 - z)
            [1.9, 0.0, 3.0],  # inside near the mantle: -(r - rho)
            [2.0, 0.0, 5.0],  # on the rim
        ]
    )
    want = [3.0, 4.0, 2.0, np.hypot(3.0, 4.0), -2.0, -0.1, -0.1, 0.0]
    np.testing.assert_allclose(signed_distance(cyl, pts), want, atol=1e-12)


def _box_axis_aligned(q: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Brute force: outside, distance to the clamped point; inside, nearest face."""
    clamped = np.clip(q, -half, half)
    out = np.linalg.norm(q - clamped, axis=1)
    inside = np.all(np.abs(q) <= half, axis=1)
    depth = np.min(half - np.abs(q), axis=1)
    return np.where(inside, -depth, out)


def test_box_matches_clamp_formula_under_rotation() -> None:
    rng = _rng()
    size = np.array([2.0, 1.0, 3.0])
    rpy = np.array([10.0, -20.0, 35.0])
    box = Box(center=[1.0, 2.0, 3.0], size=size, rpy_deg=rpy)
    local = rng.uniform(-3, 3, (500, 3))
    world = box.center + local @ rotation_from_rpy(rpy).T
    np.testing.assert_allclose(
        signed_distance(box, world), _box_axis_aligned(local, size / 2), atol=1e-12
    )


def test_rectangle_matches_clamp_formula_under_rotation() -> None:
    rng = _rng()
    size = np.array([4.0, 1.0])
    rect = Rectangle(center=[-1.0, 2.0], size=size, angle_deg=-40.0)
    local = rng.uniform(-4, 4, (500, 2))
    world = rect.center + local @ rotation_2d(-40.0).T
    np.testing.assert_allclose(
        signed_distance(rect, world), _box_axis_aligned(local, size / 2), atol=1e-12
    )


@pytest.mark.parametrize(
    "box",
    [
        Box(center=[0.5, -1.0, 2.0], size=[2.0, 1.0, 3.0], rpy_deg=[15.0, 25.0, -60.0]),
        Rectangle(center=[0.5, -1.0], size=[2.0, 0.5], angle_deg=70.0),
    ],
    ids=["box", "rectangle"],
)
def test_polytope_of_box_vertices_equals_box(box: Box) -> None:
    rng = _rng()
    poly = (Polyhedron if box.dim == 3 else Polygon)(points=box.vertices())
    p = box.center + rng.uniform(-4, 4, (3000, box.dim))
    np.testing.assert_allclose(signed_distance(poly, p), signed_distance(box, p), atol=1e-12)


# --------------------------------------------------------------------------- random polytopes


def _random_polytope(rng: np.random.Generator, dim: int) -> Polyhedron:
    pts = rng.normal(size=(rng.integers(dim + 1, 12), dim)) * rng.uniform(0.5, 3.0, dim)
    cls = Polyhedron if dim == 3 else Polygon
    return cls(points=pts + rng.uniform(-2, 2, dim))


def _projection_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray, x0: np.ndarray) -> float:
    """``min |x - p|`` subject to ``a x <= b`` by SLSQP (independent of the hull faces)."""
    res = minimize(
        lambda x: 0.5 * float((x - p) @ (x - p)),
        x0,
        jac=lambda x: x - p,
        constraints=[{"type": "ineq", "fun": lambda x: b - a @ x, "jac": lambda x: -a}],
        method="SLSQP",
        options={"ftol": 1e-12, "maxiter": 500},
    )
    assert res.success, res.message
    return float(np.linalg.norm(res.x - p))


@pytest.mark.parametrize("dim", [2, 3])
def test_random_polytopes_outside_match_slsqp_projection(dim: int) -> None:
    rng = _rng()
    checked = 0
    for _ in range(8):
        poly = _random_polytope(rng, dim)
        hull = ConvexHull(poly.points)
        a, b = hull.equations[:, :-1], -hull.equations[:, -1]
        centroid = poly.points[hull.vertices].mean(axis=0)
        p = centroid + rng.normal(size=(12, dim)) * 4.0
        sd = signed_distance(poly, p)
        for pi, si in zip(p, sd, strict=True):
            if si <= 1e-6:
                continue
            ref = _projection_distance(a, b, pi, centroid)
            assert si == pytest.approx(ref, rel=1e-8, abs=1e-9)
            checked += 1
    assert checked > 40


@pytest.mark.parametrize("dim", [2, 3])
def test_random_polytopes_inside_is_depth(dim: int) -> None:
    rng = _rng()
    for _ in range(8):
        poly = _random_polytope(rng, dim)
        hull = ConvexHull(poly.points)
        a, b = hull.equations[:, :-1], -hull.equations[:, -1]
        # random convex combinations of the vertices are inside
        w = rng.dirichlet(np.ones(len(poly.points)), size=50)
        p = w @ poly.points
        sd = signed_distance(poly, p)
        depth = np.min(b - p @ a.T, axis=1)  # distance to the nearest facet plane
        assert np.all(sd <= 0.0)
        np.testing.assert_allclose(sd, -depth, atol=1e-12)
        # certificate: the nearest plane point is on the boundary, and a ball of
        # radius |sd| around p stays inside
        f = np.argmin(b - p @ a.T, axis=1)
        foot = p + (-sd)[:, None] * a[f]
        assert np.max(np.abs(np.max(foot @ a.T - b, axis=1))) < 1e-9
        dirs = rng.normal(size=(64, dim))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        for pi, si in zip(p, sd, strict=True):
            ring = pi + 0.999999 * (-si) * dirs
            assert np.all(ring @ a.T - b <= 1e-12)


def test_boundary_points_are_zero() -> None:
    poly = Polyhedron(points=[[0, 0, 0], [2, 0, 0], [0, 2, 0], [0, 0, 2]])
    on = np.array([[0.5, 0.5, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [2 / 3, 2 / 3, 2 / 3]])
    np.testing.assert_allclose(signed_distance(poly, on), 0.0, atol=1e-12)
    # closest to an edge and to a vertex
    assert signed_distance(poly, [1.0, -1.0, -1.0])[0] == pytest.approx(np.sqrt(2.0))
    assert signed_distance(poly, [-1.0, -1.0, -1.0])[0] == pytest.approx(np.sqrt(3.0))


# --------------------------------------------------------------------------- invariants


def _every_kind() -> list:
    return [
        Sphere(center=[0.0, 0.0, 0.0], radius=1.0),
        Cylinder(center=[0.5, 0.0], radius=1.0, z=[-1.0, 2.0]),
        Box(center=[0.0, 0.0, 0.0], size=[1.0, 2.0, 3.0], rpy_deg=[5.0, 10.0, 15.0]),
        Polyhedron(points=[[0, 0, 0], [2, 0, 0], [0, 2, 0], [0, 0, 2], [1, 1, 1.5]]),
        Circle(center=[0.0, 0.0], radius=1.0),
        Rectangle(center=[0.0, 0.0], size=[1.0, 2.0], angle_deg=20.0),
        Polygon(points=[[0, 0], [2, 0], [2, 1], [0.5, 2]]),
    ]


@pytest.mark.parametrize("ob", _every_kind(), ids=lambda o: o.kind)
def test_lipschitz_one(ob) -> None:
    rng = _rng()
    x = rng.uniform(-4, 4, (2000, ob.dim))
    y = x + rng.normal(size=x.shape) * rng.uniform(0.01, 2.0, (len(x), 1))
    gap = np.abs(signed_distance(ob, x) - signed_distance(ob, y))
    assert np.all(gap <= np.linalg.norm(x - y, axis=1) + 1e-12)


@pytest.mark.parametrize("ob", _every_kind(), ids=lambda o: o.kind)
def test_moving_obstacle_translates(ob) -> None:
    rng = _rng()
    v = rng.normal(size=ob.dim)
    moving = type(ob)(**{**_fields(ob), "velocity": v})
    p = rng.uniform(-4, 4, (100, ob.dim))
    t = rng.uniform(0, 3, 100)
    np.testing.assert_allclose(
        signed_distance(moving, p, t), signed_distance(ob, p - t[:, None] * v)
    )
    np.testing.assert_allclose(signed_distance(moving, p, 2.0), signed_distance(ob, p - 2.0 * v))
    np.testing.assert_allclose(signed_distance(moving, p), signed_distance(ob, p))
    np.testing.assert_allclose(signed_distance(ob, p, t), signed_distance(ob, p))


def _fields(ob) -> dict:
    body = dict(ob.to_dict()[ob.kind])
    if "vertices" in body:
        body["points"] = body.pop("vertices")
    return body


def test_min_signed_distance_argmin_and_empty() -> None:
    obs = [
        Sphere(center=[0.0, 0.0, 0.0], radius=1.0),
        Sphere(center=[5.0, 0.0, 0.0], radius=1.0),
        Sphere(center=[5.0, 0.0, 0.0], radius=1.0),  # duplicate: ties go to the lowest index
    ]
    p = np.array([[0.0, 0.0, 2.0], [5.0, 0.0, 3.0], [2.5, 0.0, 0.0]])
    val, idx = min_signed_distance(obs, p)
    np.testing.assert_allclose(val, [1.0, 2.0, 1.5])
    assert idx.tolist() == [0, 1, 0]
    val, idx = min_signed_distance([], p)
    assert np.all(np.isinf(val)) and idx.tolist() == [-1, -1, -1]
    moving = [Sphere(center=[0.0, 0.0, 0.0], radius=1.0, velocity=[1.0, 0.0, 0.0])]
    val, _ = min_signed_distance(moving, [[3.0, 0.0, 0.0]], t=[3.0])
    assert val[0] == pytest.approx(-1.0)


def test_bad_shapes_raise() -> None:
    s = Sphere(center=[0.0, 0.0, 0.0], radius=1.0)
    with pytest.raises(ValueError, match="shape"):
        signed_distance(s, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="t must be"):
        signed_distance(s, np.zeros((4, 3)), t=np.zeros(3))
