"""Separating-Axis test of a sphere against convex polytopes (paper 001) vs the exact distance."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajopt.world.collision import CollisionChecker
from trajopt.world.obstacles import (
    Box,
    Circle,
    Cylinder,
    Polygon,
    Polyhedron,
    Rectangle,
    Sphere,
    pack_obstacles,
)
from trajopt.world.sat import sat_is_free, sphere_obstacle_overlap, sphere_polytope_overlap

SETTINGS = settings(max_examples=100, deadline=None)
seeds = st.integers(min_value=0, max_value=2**32 - 1)


def rand_convex(rng, kind, dim):
    c = rng.uniform(-1, 1, dim)
    if kind == "box":
        size = rng.uniform(0.2, 2.0, dim)
        if dim == 3:
            return Box(c, size, rpy_deg=rng.uniform(-180, 180, 3))
        return Rectangle(c, size, angle_deg=rng.uniform(-180, 180))
    cls = Polyhedron if dim == 3 else Polygon
    while True:
        pts = c + rng.normal(size=(rng.integers(dim + 1, 13), dim)) * rng.uniform(0.3, 1.0, dim)
        try:
            return cls(pts)
        except ValueError:
            continue


CASES = [("box", 3), ("poly", 3), ("box", 2), ("poly", 2)]


@pytest.mark.parametrize(("kind", "dim"), CASES)
@SETTINGS
@given(seed=seeds)
def test_complete_axes_equal_exact_distance(kind, dim, seed):
    rng = np.random.default_rng(seed)
    ob = rand_convex(rng, kind, dim)
    R = rng.uniform(0.0, 1.0)
    cc = CollisionChecker(pack_obstacles([ob], dim), radius=R)
    lo, hi = ob.aabb()
    C = rng.uniform(lo - R - 0.5, hi + R + 0.5, (40, dim))
    dist = cc.distance(C)
    clear = np.abs(dist - R) > 1e-9
    for c, dd, ok in zip(C, dist, clear, strict=True):
        got = sphere_obstacle_overlap(c, R, ob)
        if ok:
            assert got == (dd < R)
    # the packed (numba) path agrees, boxes included
    np.testing.assert_array_equal(sat_is_free(cc, C)[clear], cc.is_free(C)[clear])


@pytest.mark.parametrize(("kind", "dim"), CASES)
@pytest.mark.parametrize("sign", [+1, -1])
@SETTINGS
@given(seed=seeds)
def test_complete_axes_near_tangent(kind, dim, sign, seed):
    """Centre at distance R (1 +- 1e-7) from the surface, along the outward nearest direction."""
    rng = np.random.default_rng(seed)
    ob = rand_convex(rng, kind, dim)
    R = rng.uniform(0.05, 1.0)
    cc = CollisionChecker(pack_obstacles([ob], dim), radius=R)
    lo, hi = ob.aabb()
    u = rng.normal(size=dim)
    p = (lo + hi) / 2 + 3.0 * u / np.linalg.norm(u)  # outside: faces, edges and vertices
    d, g = cc.distance(p, gradient=True)
    xs = p - d * g  # nearest surface point; g is the outward nearest direction there
    c = xs + R * (1 + sign * 1e-7) * g
    want = sign < 0
    assert sphere_obstacle_overlap(c, R, ob) is want
    assert sat_is_free(cc, c) is (not want)
    assert cc.is_free(c) is (not want)


def test_paper_axes_report_a_false_collision_near_an_edge():
    # a flat 10 x 10 x 0.1 plate; the sphere sits off its edge x = 10, z = 0.1
    plate = np.array(list(itertools.product([0.0, 10.0], [0.0, 10.0], [0.0, 0.1])))
    c, R = np.array([10.8, 5.0, 0.9]), 1.0
    dist = np.hypot(0.8, 0.8)  # to the edge point (10, 5, 0.1): 1.131 > R
    cc = CollisionChecker(pack_obstacles([Polyhedron(plate)], 3), radius=R)
    assert np.isclose(cc.distance(c), dist) and cc.is_free(c)
    assert sphere_polytope_overlap(c, R, plate) is False  # complete axes: free (true)
    # paper: face normals, centre axis (almost +x) and edge x centre axis all overlap
    assert sphere_polytope_overlap(c, R, plate, paper_axes=True) is True
    # the same plate as a packed box, through the numba checker path
    box = Box([5.0, 5.0, 0.05], [10.0, 10.0, 0.1])
    cc = CollisionChecker(pack_obstacles([box], 3), radius=R)
    assert sat_is_free(cc, c) and not sat_is_free(cc, c, paper_axes=True)


@pytest.mark.parametrize(("kind", "dim"), CASES)
@settings(max_examples=50, deadline=None)
@given(seed=seeds)
def test_paper_axes_are_sound_but_incomplete(kind, dim, seed):
    """Any axis the paper's set finds separates: 'free' is never wrong, 'collision' may be."""
    rng = np.random.default_rng(seed)
    ob = rand_convex(rng, kind, dim)
    R = rng.uniform(0.1, 1.0)
    cc = CollisionChecker(pack_obstacles([ob], dim), radius=R)
    lo, hi = ob.aabb()
    C = rng.uniform(lo - R - 0.5, hi + R + 0.5, (200, dim))
    paper = sat_is_free(cc, C, paper_axes=True)
    exact = cc.is_free(C)
    assert not np.any(paper & ~exact)


def test_sat_checker_matches_exact_on_a_mixed_scene():
    rng = np.random.default_rng(7)
    obs = []
    for _ in range(40):
        shift = rng.uniform(0, 12, 3)
        ob = rand_convex(rng, ["box", "poly"][rng.integers(2)], 3)
        if isinstance(ob, Box):
            obs.append(Box(ob.center + shift, ob.size, rpy_deg=ob.rpy_deg))
        else:
            obs.append(Polyhedron(ob.points + shift))
    obs += [Sphere(rng.uniform(0, 12, 3), 0.7), Cylinder(rng.uniform(0, 12, 2), 0.5, [0, 5])]
    obs.append(Box([3.0, 3.0, 3.0], [1.0, 1.0, 1.0], velocity=[0.5, 0, 0]))
    cc = CollisionChecker(pack_obstacles(obs, 3), radius=0.4, bounds=([0] * 3, [12] * 3))
    P = rng.uniform(-1, 13, (5000, 3))
    T = rng.uniform(0, 3, 5000)
    d = cc.distance(P, T)
    clear = np.abs(d - 0.4) > 1e-9
    np.testing.assert_array_equal(sat_is_free(cc, P, T)[clear], cc.is_free(P, T)[clear])


def test_round_obstacles_use_exact_distance():
    assert sphere_obstacle_overlap([1.4, 0, 0], 0.5, Sphere([0, 0, 0], 1.0))
    assert not sphere_obstacle_overlap([1.6, 0, 0], 0.5, Sphere([0, 0, 0], 1.0))
    assert not sphere_obstacle_overlap([0, 1.6], 0.5, Circle([0, 0], 1.0))
    cyl = Cylinder([0, 0], 1.0, [0, 2])
    assert sphere_obstacle_overlap([0, 0, 2.4], 0.5, cyl)
    assert not sphere_obstacle_overlap([0, 0, 2.6], 0.5, cyl)
    # moving: the query is shifted by -velocity * t
    mov = Box([0, 0, 0], [1, 1, 1], velocity=[1, 0, 0])
    assert not sphere_obstacle_overlap([2, 0, 0], 0.4, mov)
    assert sphere_obstacle_overlap([2, 0, 0], 0.4, mov, t=1.5)


def test_input_validation():
    with pytest.raises(ValueError, match="center"):
        sphere_polytope_overlap([0, 0, 0, 0], 1.0, np.eye(4))
    with pytest.raises(ValueError, match="vertices"):
        sphere_polytope_overlap([0, 0, 0], 1.0, np.eye(2))
    with pytest.raises(ValueError, match="radius"):
        sphere_polytope_overlap([0, 0, 0], -1.0, np.eye(3))
