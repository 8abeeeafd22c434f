"""Exact collision and distance layer: references, invariants, broad phase vs brute force."""

from __future__ import annotations

import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize
from scipy.spatial import ConvexHull

from trajopt.core.errors import InvalidParameterError
from trajopt.world import kernels as K
from trajopt.world.collision import CollisionChecker, Hit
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

SETTINGS = settings(max_examples=100, deadline=None)
FEW = settings(max_examples=25, deadline=None)
seeds = st.integers(min_value=0, max_value=2**32 - 1)

KINDS_3D = ["ball", "box", "cylinder", "poly"]
KINDS_2D = ["ball", "box", "poly"]
KIND_DIM = [(k, 3) for k in KINDS_3D] + [(k, 2) for k in KINDS_2D]


# ---------------------------------------------------------------------------
# Random obstacles and independent reference distances.
# ---------------------------------------------------------------------------
def rand_obstacle(rng, kind, dim, center=None, scale=1.0, velocity=None):
    c = rng.uniform(-1.0, 1.0, dim) if center is None else np.asarray(center, float)
    kw = {} if velocity is None else {"velocity": velocity}
    if kind == "ball":
        cls = Sphere if dim == 3 else Circle
        return cls(c, rng.uniform(0.2, 1.0) * scale, **kw)
    if kind == "box":
        size = rng.uniform(0.2, 2.0, dim) * scale
        if dim == 3:
            return Box(c, size, rpy_deg=rng.uniform(-180, 180, 3), **kw)
        return Rectangle(c, size, angle_deg=rng.uniform(-180, 180), **kw)
    if kind == "cylinder":
        h = rng.uniform(0.1, 1.5) * scale
        return Cylinder(c[:2], rng.uniform(0.2, 1.0) * scale, [c[2] - h, c[2] + h], **kw)
    cls = Polyhedron if dim == 3 else Polygon
    for _ in range(100):
        k = rng.integers(dim + 1, 13)
        pts = c + scale * rng.normal(size=(k, dim)) * rng.uniform(0.3, 1.0, dim)
        try:
            return cls(pts, **kw)
        except ValueError:
            continue
    raise RuntimeError("no hull")  # pragma: no cover


def _seg_dist(P, a, b):
    w = b - a
    s = np.clip(((P - a) @ w) / (w @ w), 0.0, 1.0)
    return np.linalg.norm(P - a - s[:, None] * w, axis=1)


def _tri_dist(P, A, B, C):
    """Exact distance from each row of P to triangle ABC (3D)."""
    n = np.cross(B - A, C - A)
    n = n / np.linalg.norm(n)
    h = (P - A) @ n
    X = P - h[:, None] * n
    # barycentric inside test of the projection
    v0, v1 = B - A, C - A
    v2 = X - A
    d00, d01, d11 = v0 @ v0, v0 @ v1, v1 @ v1
    d20, d21 = v2 @ v0, v2 @ v1
    den = d00 * d11 - d01 * d01
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    u = 1.0 - v - w
    inside = (u >= 0) & (v >= 0) & (w >= 0)
    edge = np.minimum(np.minimum(_seg_dist(P, A, B), _seg_dist(P, B, C)), _seg_dist(P, C, A))
    return np.where(inside, np.abs(h), edge)


def ref_sdf(ob, P):
    """Signed distance from each row of P to obstacle ``ob`` at t = 0 (independent code)."""
    P = np.atleast_2d(np.asarray(P, float))
    if isinstance(ob, Sphere):
        return np.linalg.norm(P - ob.center, axis=1) - ob.radius
    if isinstance(ob, Cylinder):
        zc, hz = 0.5 * (ob.z[0] + ob.z[1]), 0.5 * (ob.z[1] - ob.z[0])
        v = np.stack(
            [np.linalg.norm(P[:, :2] - ob.center, axis=1) - ob.radius, np.abs(P[:, 2] - zc) - hz], 1
        )
        return np.linalg.norm(np.maximum(v, 0), axis=1) + np.minimum(v.max(1), 0)
    if isinstance(ob, Box):
        q = (P - ob.center) @ ob.rotation
        w = np.abs(q) - ob.size / 2
        return np.linalg.norm(np.maximum(w, 0), axis=1) + np.minimum(w.max(1), 0)
    hull = ConvexHull(ob.points)
    pts = hull.points
    if P.shape[1] == 2:
        dist = np.min([_seg_dist(P, pts[s[0]], pts[s[1]]) for s in hull.simplices], axis=0)
    else:
        dist = np.min([_tri_dist(P, *pts[s]) for s in hull.simplices], axis=0)
    inside = (P @ hull.equations[:, :-1].T + hull.equations[:, -1]).max(1) <= 0
    return np.where(inside, -dist, dist)


def qp_distance(vertices, p):
    """Distance from p to conv(vertices) by a QP over barycentric weights (scipy SLSQP)."""
    V = np.asarray(vertices, float)
    k = V.shape[0]

    def f(lam):
        r = lam @ V - p
        return r @ r, 2 * V @ r

    res = minimize(
        f,
        np.full(k, 1.0 / k),
        jac=True,
        method="SLSQP",
        bounds=[(0, 1)] * k,
        constraints=[
            {"type": "eq", "fun": lambda lam: lam.sum() - 1, "jac": lambda lam: np.ones(k)}
        ],
        options={"ftol": 1e-16, "maxiter": 1000},
    )
    return float(np.sqrt(max(res.fun, 0.0)))


def rand_scene(rng, dim, n, extent, moving_frac=0.0, kinds=None, vmax=1.0):
    kinds = kinds or (KINDS_3D if dim == 3 else KINDS_2D)
    obs = []
    for _ in range(n):
        kind = kinds[rng.integers(len(kinds))]
        vel = rng.uniform(-vmax, vmax, dim) if rng.random() < moving_frac else None
        obs.append(rand_obstacle(rng, kind, dim, center=rng.uniform(0, extent, dim), velocity=vel))
    return obs


def checker(obs, dim, radius=0.0, **kw):
    return CollisionChecker(pack_obstacles(obs, dim), radius=radius, **kw)


# ---------------------------------------------------------------------------
# Narrow phase: every kind's signed distance against an independent reference.
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(("kind", "dim"), KIND_DIM)
@SETTINGS
@given(seed=seeds)
def test_signed_distance_matches_reference(kind, dim, seed):
    rng = np.random.default_rng(seed)
    ob = rand_obstacle(rng, kind, dim)
    R = rng.uniform(0.0, 0.5)
    cc = checker([ob], dim, R)
    lo, hi = ob.aabb()
    # points around the obstacle, many inside, some on the AABB corners' far side
    P = np.concatenate(
        [
            rng.uniform(lo - 1.5, hi + 1.5, (30, dim)),
            rng.uniform(lo, hi, (30, dim)),
            (lo + hi)[None] / 2 + 0.01 * rng.normal(size=(5, dim)),  # near the centre
        ]
    )
    got = cc.distance(P)
    ref = ref_sdf(ob, P)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)
    # point test is exactly "signed distance >= R"
    free = cc.is_free(P)
    clear = np.abs(ref - R) > 1e-9
    np.testing.assert_array_equal(free[clear], (ref >= R)[clear])
    np.testing.assert_array_equal(free, got >= R)


@pytest.mark.parametrize("dim", [2, 3])
@settings(max_examples=30, deadline=None)
@given(seed=seeds)
def test_polytope_distance_matches_qp(dim, seed):
    rng = np.random.default_rng(seed)
    ob = rand_obstacle(rng, "poly", dim)
    cc = checker([ob], dim)
    P = ob.points.mean(0) + rng.normal(size=(6, dim)) * 2.0
    ref = ref_sdf(ob, P)
    got = cc.distance(P)
    for p, g, r in zip(P, got, ref, strict=True):
        if r > 0:
            assert abs(qp_distance(ob.points, p) - g) < 1e-5
        else:
            assert g <= 0.0


@pytest.mark.parametrize(("kind", "dim"), KIND_DIM)
@SETTINGS
@given(seed=seeds)
def test_gradient_matches_finite_differences(kind, dim, seed):
    rng = np.random.default_rng(seed)
    ob = rand_obstacle(rng, kind, dim)
    cc = checker([ob], dim)
    lo, hi = ob.aabb()
    P = rng.uniform(lo - 1.5, hi + 1.5, (40, dim))
    d, G = cc.distance(P, gradient=True)
    np.testing.assert_allclose(np.linalg.norm(G, axis=1), 1.0, atol=1e-12)
    # the distance to a convex set is C^1 outside it; inside boxes the SDF is
    # smooth where the nearest face is unique by a margin
    smooth = d > 0.05
    if kind == "box":
        q = (P - ob.center) @ ob.rotation
        w = np.sort(np.abs(q) - ob.size / 2, axis=1)
        smooth |= (d < -0.01) & (w[:, -1] - w[:, -2] > 0.01)
    h = 1e-6
    for p, g in zip(P[smooth], G[smooth], strict=True):
        fd = np.array(
            [(cc.distance(p + h * e) - cc.distance(p - h * e)) / (2 * h) for e in np.eye(dim)]
        )
        np.testing.assert_allclose(fd, g, atol=2e-5)


# ---------------------------------------------------------------------------
# Segments: exactness against dense sampling, tangency, space-time.
# ---------------------------------------------------------------------------
def _dense(cc, a, b, t0, t1, n=2000):
    s = np.linspace(0.0, 1.0, n)
    P = a + s[:, None] * (b - a)
    return s, cc.distance(P, t0 + s * (t1 - t0))


@pytest.mark.parametrize("dim", [2, 3])
@SETTINGS
@given(seed=seeds)
def test_segment_free_agrees_with_dense_sampling(dim, seed):
    rng = np.random.default_rng(seed)
    extent = 6.0
    obs = rand_scene(rng, dim, 8, extent, moving_frac=0.3)
    R = rng.uniform(0.0, 0.6)
    cc = checker(obs, dim, R)
    vel = cc.packed.velocity
    for _ in range(10):
        a, b = rng.uniform(-1, extent + 1, (2, dim))
        t0, t1 = sorted(rng.uniform(0, 3, 2))
        s, dist = _dense(cc, a, b, t0, t1)
        free = cc.segment_free(a, b, t0, t1)
        if np.any(dist < R):
            assert not free
        # Lipschitz bound: the true minimum is within L / (2 (n-1)) of the sampled one
        lip = np.max(np.linalg.norm((b - a) - vel * (t1 - t0), axis=1))
        if dist.min() - lip / (2 * (s.size - 1)) > R + 1e-9:
            assert free
        hit = cc.first_hit(a, b, t0, t1)
        assert (hit is None) == free


@pytest.mark.parametrize(("kind", "dim"), KIND_DIM)
@pytest.mark.parametrize("moving", [False, True])
@SETTINGS
@given(seed=seeds)
def test_segment_near_tangent(kind, dim, moving, seed):
    """A segment at distance R (1 +- 1e-7) from an obstacle, tangent to the offset surface."""
    rng = np.random.default_rng(seed)
    vel = rng.uniform(-2, 2, dim) if moving else None
    ob = rand_obstacle(rng, kind, dim, velocity=vel)
    R = rng.uniform(0.05, 1.0)
    cc = checker([ob], dim, R)
    # nearest point x* and outward direction u from a random outside point (relative frame)
    u0 = rng.normal(size=dim)
    p = np.asarray(ob.aabb()[0] + ob.aabb()[1]) / 2 + 4.0 * u0 / np.linalg.norm(u0)
    dist, g = cc.distance(p, gradient=True)
    xs = p - dist * g
    w = rng.normal(size=dim)
    w -= (w @ g) * g
    w /= np.linalg.norm(w)
    L = rng.uniform(0.1, 3.0)
    t0, t1 = (0.0, 0.0) if not moving else tuple(sorted(rng.uniform(0, 2, 2)))
    v = np.zeros(dim) if vel is None else vel
    for sign, want in [(+1, True), (-1, False)]:
        mid = xs + R * (1 + sign * 1e-7) * g
        a0, b0 = mid - L * w * rng.uniform(0.2, 1.0), mid + L * w
        a, b = a0 + v * t0, b0 + v * t1  # world frame: relative motion is a0 -> b0
        assert cc.segment_free(a, b, t0, t1) is want
        if not want:
            hit = cc.first_hit(a, b, t0, t1)
            assert hit is not None and hit.obstacle == 0


def test_moving_obstacle_crossing_detected_in_space_time():
    # a ball moving down the y axis crosses the x axis at t = 5 at x = 0
    ob = Sphere([0.0, 5.0, 0.0], 1.0, velocity=[0.0, -1.0, 0.0])
    cc = checker([ob], 3, 0.3)
    a, b = np.array([-10.0, 0, 0]), np.array([10.0, 0, 0])
    assert cc.segment_free(a, b)  # static: the ball stays at y = 5 at t = 0
    assert not cc.segment_free(a, b, 0.0, 10.0)  # the vehicle is at x = 0 at t = 5
    assert cc.segment_free(a, b, 20.0, 30.0)  # the ball has long passed
    hit = cc.first_hit(a, b, 0.0, 10.0)
    assert isinstance(hit, Hit) and hit.obstacle == 0
    # at the hit the vehicle sphere touches the moving ball; before it is free
    assert cc.clearance(hit.point, hit.time) < 1e-9
    s, dist = _dense(cc, a, b, 0.0, 10.0)
    assert s[np.argmax(dist < 0.3)] >= hit.s - 1e-9
    # every sampled point before the hit is free
    assert np.all(dist[s < hit.s - 1e-9] >= 0.3)


@pytest.mark.parametrize("dim", [2, 3])
@SETTINGS
@given(seed=seeds)
def test_first_hit_agrees_with_dense_sampling(dim, seed):
    rng = np.random.default_rng(seed)
    extent = 6.0
    obs = rand_scene(rng, dim, 8, extent, moving_frac=0.3)
    R = rng.uniform(0.0, 0.6)
    cc = checker(obs, dim, R)
    for _ in range(10):
        a, b = rng.uniform(-1, extent + 1, (2, dim))
        t0, t1 = sorted(rng.uniform(0, 3, 2))
        hit = cc.first_hit(a, b, t0, t1)
        if hit is None:
            continue
        s, dist = _dense(cc, a, b, t0, t1)
        bad = np.flatnonzero(dist < R)
        if bad.size:
            assert s[bad[0]] >= hit.s - 1e-9
        assert 0.0 <= hit.s <= 1.0
        assert np.isclose(hit.time, t0 + hit.s * (t1 - t0))
        np.testing.assert_allclose(hit.point, a + hit.s * (b - a))
        # the hit point collides (or is tangent within rounding) with the reported obstacle
        q = hit.point - cc.packed.velocity[hit.obstacle] * hit.time
        assert ref_sdf(obs[hit.obstacle], q)[0] < R + 1e-9


# ---------------------------------------------------------------------------
# Broad phase: the grid answers exactly what brute force answers.
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("dim", [2, 3])
@FEW
@given(seed=seeds)
def test_grid_matches_brute_force(dim, seed):
    rng = np.random.default_rng(seed)
    n = 220
    extent = 2.2 * n ** (1 / dim)
    obs = rand_scene(rng, dim, n, extent, moving_frac=0.04)
    R = rng.uniform(0.0, 0.8)
    cc = checker(obs, dim, R)
    data = cc.data
    P = np.concatenate(
        [
            rng.uniform(-3, extent + 3, (400, dim)),  # some outside the grid
            rng.uniform(-200, 200, (10, dim)),  # far outside
        ]
    )
    T = rng.uniform(0, 2, P.shape[0])
    np.testing.assert_array_equal(
        K.is_free_batch(data, P, T, False), K.is_free_batch(data, P, T, True)
    )
    G1, G2 = np.zeros_like(P), np.zeros_like(P)
    D1 = K.distance_batch(data, P, T, G1, False)
    D2 = K.distance_batch(data, P, T, G2, True)
    np.testing.assert_array_equal(D1, D2)
    np.testing.assert_allclose(G1, G2, atol=1e-12)
    for p, t in zip(P[:60], T[:60], strict=True):
        for r in (R, R + 1.5):
            i1, d1, _ = K.obstacles_near_batch(data, p, t, r, n, False)
            i2, d2, _ = K.obstacles_near_batch(data, p, t, r, n, True)
            assert len(set(i1.tolist())) == len(i1)  # each obstacle once
            np.testing.assert_array_equal(np.sort(i1), np.sort(i2))
            np.testing.assert_array_equal(d1[np.argsort(i1)], d2[np.argsort(i2)])
    # segments: short (planner steps) and long (across the field)
    A = rng.uniform(-2, extent + 2, (300, dim))
    step = rng.normal(size=(300, dim))
    step *= (rng.uniform(0.1, 3.0, 300) / np.linalg.norm(step, axis=1))[:, None]
    B = np.concatenate([A[:200] + step[:200], rng.uniform(-2, extent + 2, (100, dim))])
    T0 = rng.uniform(0, 1, 300)
    T1 = T0 + rng.uniform(0, 2, 300)
    np.testing.assert_array_equal(
        K.segment_free_batch(data, A, B, T0, T1, False),
        K.segment_free_batch(data, A, B, T0, T1, True),
    )
    S1, I1 = K.first_hit_batch(data, A, B, T0, T1, False)
    S2, I2 = K.first_hit_batch(data, A, B, T0, T1, True)
    np.testing.assert_array_equal(I1 == K.NO_HIT, I2 == K.NO_HIT)
    np.testing.assert_allclose(S1, S2, rtol=0, atol=1e-9)


def test_grid_size_is_linear_in_obstacles():
    rng = np.random.default_rng(0)
    for n in (30, 600):
        obs = rand_scene(rng, 3, n, 3.0 * n ** (1 / 3), kinds=["ball", "box"])
        info = checker(obs, 3, 0.3).grid_info
        cells = int(np.prod(info["shape"]))
        assert cells <= 8 * n + 8
        assert info["items"] <= 32 * n


# ---------------------------------------------------------------------------
# Bounds, altitude band, API.
# ---------------------------------------------------------------------------
def test_bounds_and_altitude_band():
    cc = checker([], 3, 0.5, bounds=([0, 0, 0], [10, 10, 10]), altitude=(1.0, 9.0))
    P = np.array(
        [
            [5, 5, 5],  # free
            [0, 0, 5],  # on the (closed) bounds
            [-0.1, 5, 5],  # outside x
            [5, 10.1, 5],  # outside y
            [5, 5, 1.0],  # on H_min: the band is open
            [5, 5, 0.5],  # below the band
            [5, 5, 9.5],  # above the band
        ],
        float,
    )
    np.testing.assert_array_equal(cc.is_free(P), [True, True, False, False, False, False, False])
    assert cc.segment_free([1, 1, 5], [9, 9, 5])
    assert not cc.segment_free([1, 1, 5], [1, 1, 9.5])
    hit = cc.first_hit([1, 1, 5], [1, 1, 13])
    assert hit.obstacle == -1 and np.isclose(hit.s, 0.5)
    hit = cc.first_hit([1, 1, 5], [12, 1, 5])
    assert hit.obstacle == -1 and np.isclose(hit.s, 9 / 11)
    # an obstacle before the exit is reported instead
    cc = checker([Sphere([5, 1, 5], 1.0)], 3, 0.5, bounds=([0, 0, 0], [10, 10, 10]))
    hit = cc.first_hit([1, 1, 5], [12, 1, 5])
    assert hit.obstacle == 0 and np.isclose(hit.s, 2.5 / 11)
    # 2D: bounds only
    cc2 = checker([], 2, bounds=([0, 0], [1, 1]))
    np.testing.assert_array_equal(cc2.is_free([[0.5, 0.5], [1.5, 0.5]]), [True, False])


def test_empty_scene_distance_is_infinite():
    cc = checker([], 3, 0.3)
    d, g = cc.distance([[1.0, 2.0, 3.0]], gradient=True)
    assert np.isinf(d[0]) and np.all(g == 0)
    assert cc.is_free([1.0, 2.0, 3.0]) is True
    assert cc.segment_free([0, 0, 0], [1, 1, 1]) is True
    assert cc.first_hit([0, 0, 0], [1, 1, 1]) is None


def test_times_scalar_and_array():
    ob = Circle([0.0, 0.0], 1.0, velocity=[1.0, 0.0])
    cc = checker([ob], 2)
    P = np.array([[3.0, 0.0], [3.0, 0.0]])
    np.testing.assert_array_equal(cc.is_free(P, t=np.array([0.0, 3.0])), [True, False])
    np.testing.assert_allclose(cc.distance(P, t=2.0), [0.0, 0.0])
    np.testing.assert_allclose(cc.clearance([3.0, 0.0]), 2.0)


def test_obstacles_near_reports_distances_and_capacity():
    obs = [Sphere([float(i), 0, 0], 0.25) for i in range(5)]
    cc = checker(obs, 3)
    idx, dist, grad = cc.obstacles_near([0.0, 0.0, 0.0], 1.0)
    assert sorted(idx.tolist()) == [0, 1]
    np.testing.assert_allclose(sorted(dist), [-0.25, 0.75])
    assert grad.shape == (2, 3)
    idx, _, _ = cc.obstacles_near([0.0, 0.0, 0.0], 10.0, max_count=3)
    assert len(idx) == 3


def test_input_validation_names_the_argument():
    cc = checker([Sphere([0, 0, 0], 1.0)], 3)
    with pytest.raises(InvalidParameterError, match="points"):
        cc.is_free([[1.0, 2.0]])
    with pytest.raises(ValueError, match=r"points.*\(3,\) or \(n, 3\)"):
        cc.distance(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        cc.is_free([np.nan, 0, 0])
    with pytest.raises(ValueError, match="t"):
        cc.is_free(np.zeros((3, 3)), t=np.zeros(2))
    with pytest.raises(ValueError, match="a, b"):
        cc.segment_free(np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="t0, t1"):
        cc.segment_free([0, 0, 0], [1, 1, 1], t0=0.0)
    with pytest.raises(ValueError, match="radius"):
        checker([], 3, -1.0)
    with pytest.raises(ValueError, match="bounds"):
        checker([], 3, bounds=([0, 0], [1, 1]))
    with pytest.raises(ValueError, match="bounds"):
        checker([], 3, bounds=([0, 0, 1], [1, 1, 0]))
    with pytest.raises(ValueError, match="altitude"):
        checker([], 2, altitude=(0, 1))
    with pytest.raises(ValueError, match="packed"):
        CollisionChecker([Sphere([0, 0, 0], 1.0)])  # type: ignore[arg-type]


def test_from_scene_uses_inflation_bounds_altitude():
    obs = (Sphere([5.0, 5.0, 5.0], 1.0),)
    scene = SimpleNamespace(
        packed=lambda: pack_obstacles(obs, 3),
        inflation=0.5,
        bounds_min=np.zeros(3),
        bounds_max=np.full(3, 10.0),
        altitude=(1.0, 9.0),
    )
    cc = CollisionChecker.from_scene(scene)
    assert cc.radius == 0.5 and cc.dim == 3 and cc.altitude == (1.0, 9.0)
    assert not cc.is_free([5.0, 5.0, 6.4]) and cc.is_free([5.0, 5.0, 6.6])
    assert not cc.is_free([5.0, 5.0, 9.5])
    assert CollisionChecker.from_scene(scene, radius=0.0).is_free([5.0, 5.0, 6.4])
    assert cc.nbytes >= cc.packed.nbytes
    assert "CollisionChecker" in repr(cc)


def test_kernels_are_numba_callable():
    from numba import njit

    @njit
    def use(data):
        p = np.array([1.1, 0.0, 0.0])
        g = np.zeros(3)
        idx = np.zeros(4, np.int64)
        dist = np.zeros(4)
        grad = np.zeros((4, 3))
        a = np.array([-2.0, 2.0, 0.0])
        b = np.array([5.0, 2.0, 0.0])
        return (
            K.point_free_nb(data, p, 0.0),
            K.distance_nb(data, p, 0.0, g),
            K.segment_free_nb(data, a, b, 0.0, 0.0),
            K.obstacles_near_nb(data, p, 0.0, 2.0, idx, dist, grad),
            K.first_hit_nb(data, np.array([-2.0, 0.0, 0.0]), b, 0.0, 0.0)[1],
        )

    cc = checker([Sphere([0.0, 0.0, 0.0], 1.0), Box([3.0, 0, 0], [1, 1, 1])], 3, 0.2)
    free, dist, seg, near, first = use(cc.data)
    assert free is False and np.isclose(dist, 0.1) and seg is True and near == 2 and first == 0


def test_import_does_not_load_numba():
    code = "import sys, trajopt.world.collision; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
