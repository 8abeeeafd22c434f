"""Polyhedra and polygons from ill-conditioned vertex sets (issue 6, section 1).

Regression cases of the issue (a point numerically inside a cube face, a
near-flat plate, a merge of tilted facets) and property tests on random
noisy polytopes at scales 1e-3 .. 1e6: the compiled checker and the
reference both agree with a distance computed here, from scratch, from the
raw points (qhull's triangles of the raw points, closed-form point-triangle
distances, cross-checked by a QP on a few points).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize
from scipy.spatial import ConvexHull

from trajopt.certificate import certify
from trajopt.core.errors import SceneError
from trajopt.world import reference
from trajopt.world.collision import CollisionChecker
from trajopt.world.hull import (
    MERGE_TOL_REL,
    MIN_RELATIVE_WIDTH,
    FlatHullError,
    HullFaces,
    HullSelfCheckError,
    check_hull_faces,
    convex_hull_faces,
)
from trajopt.world.obstacles import Polygon, Polyhedron, pack_obstacles
from trajopt.world.scene import scene_from_dict

PROPS = settings(max_examples=30, deadline=None, derandomize=True)

CUBE = np.array([[x, y, z] for x in (10, 20) for y in (10, 20) for z in (10, 20)], dtype=float)
FACE_POINT = np.vstack([CUBE, [15.0, 15.0, 20.0 + 1e-12]])


# --------------------------------------------------------------------------- #
# Independent geometry (this file's own): distances to the hull of raw points
# --------------------------------------------------------------------------- #
def _seg(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w = b - a
    s = np.clip(((p - a) @ w) / (w @ w), 0.0, 1.0)
    return np.linalg.norm(p - a - s[:, None] * w, axis=1)


def _tri(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Distance to triangle abc; ``h`` = distances to its plane (qhull's equation: exact for slivers too)."""
    n = np.cross(b - a, c - a)
    nn = float(n @ n)
    edges = np.minimum(np.minimum(_seg(p, a, b), _seg(p, b, c)), _seg(p, c, a))
    if nn == 0.0:
        return edges
    x = p - a
    wc = np.cross(b - a, x) @ n / nn  # barycentric weight of c, by sub-areas
    wb = np.cross(x, c - a) @ n / nn  # weight of b
    inside = (wc >= 0) & (wb >= 0) & (wc + wb <= 1)
    return np.where(inside, np.minimum(np.abs(h), edges), edges)


def true_sdf(raw: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Signed distance from rows of ``p`` to conv(raw), from qhull's triangles of the raw points."""
    p = np.atleast_2d(p)
    c = raw.mean(axis=0)
    hull = ConvexHull(raw - c)
    q = p - c
    v = hull.points
    if raw.shape[1] == 2:
        dist = np.min([_seg(q, v[s[0]], v[s[1]]) for s in hull.simplices], axis=0)
    else:
        eq = hull.equations
        dist = np.min(
            [_tri(q, *v[s], q @ e[:-1] + e[-1]) for s, e in zip(hull.simplices, eq, strict=True)],
            axis=0,
        )
    inside = (q @ hull.equations[:, :-1].T + hull.equations[:, -1]).max(axis=1) <= 0
    return np.where(inside, -dist, dist)


def qp_distance(raw: np.ndarray, p: np.ndarray) -> float:
    """Distance from ``p`` to conv(raw) by a QP over convex weights (SLSQP), for outside points."""
    c = raw.mean(axis=0)
    unit = float(
        np.ptp(raw, axis=0).max()
    )  # solve in units of the extent (SLSQP is not scale-free)
    v = (raw - c) / unit
    v = v[ConvexHull(v).vertices]  # the extreme points carry the same hull
    y = (p - c) / unit
    k = len(v)

    def f(lam: np.ndarray) -> tuple[float, np.ndarray]:
        r = lam @ v - y
        return float(r @ r), 2 * v @ r

    res = minimize(
        f,
        np.full(k, 1.0 / k),
        jac=True,
        method="SLSQP",
        bounds=[(0, 1)] * k,
        constraints=[
            {"type": "eq", "fun": lambda lam: lam.sum() - 1, "jac": lambda lam: np.ones(k)}
        ],
        options={"ftol": 1e-15, "maxiter": 300},
    )
    return float(np.sqrt(max(res.fun, 0.0))) * unit


def checker(ob: Polyhedron, radius: float) -> CollisionChecker:
    return CollisionChecker(pack_obstacles([ob], ob.dim), radius=radius)


def scene_doc(vertices: np.ndarray, start: list[float], goal: list[float], radius: float) -> dict:
    return {
        "version": 1,
        "name": "poly",
        "bounds": {"min": [0, 0, 0], "max": [40, 40, 40]},
        "start": start,
        "goal": goal,
        "vehicle": {"radius": radius},
        "obstacles": [{"polyhedron": {"vertices": vertices.tolist()}}],
    }


# --------------------------------------------------------------------------- #
# The cases
# --------------------------------------------------------------------------- #
def test_point_inside_a_face_is_no_loop_corner() -> None:
    h = Polyhedron(FACE_POINT).hull
    assert len(h.loops) == 6 and all(len(lp) == 4 for lp in h.loops)
    assert len(h.vertices) == 8
    assert not np.any(np.all(h.vertices == FACE_POINT[8], axis=1))
    # the top face still covers the lifted point
    top = int(np.argmax(h.normals[:, 2]))
    assert h.offsets[top] >= 20.0 + 1e-12


def test_cube_with_face_point_distance_and_free() -> None:
    ob = Polyhedron(FACE_POINT)
    cc = checker(ob, 0.5)
    p = np.array([12.0, 15.0, 20.2])
    assert cc.distance(p) == pytest.approx(0.2, abs=1e-9)
    assert not cc.is_free(p)
    assert reference.signed_distance(ob, p)[0] == pytest.approx(0.2, abs=1e-9)


def test_cube_with_face_point_segment() -> None:
    ob = Polyhedron(FACE_POINT)
    cc = checker(ob, 0.5)
    a, b = np.array([11.5, 19.5, 20.2]), np.array([18.5, 19.5, 20.2])
    assert not cc.segment_free(a, b)
    hit = cc.first_hit(a, b)
    assert hit is not None and hit.obstacle == 0
    scene = scene_from_dict(scene_doc(FACE_POINT, [1, 1, 1], [39, 39, 39], 0.5))
    c = certify(np.array([[1.0, 1.0, 1.0], a, b, [39.0, 39.0, 39.0]]), scene)
    assert not c.ok
    assert c.min_clearance < 0.0


def test_loader_refuses_start_and_goal_over_the_face_point() -> None:
    with pytest.raises(SceneError, match=r"^start: inside obstacles\[0\] \(polyhedron\)"):
        scene_from_dict(scene_doc(FACE_POINT, [12, 15, 20.2], [39, 39, 39], 0.5))
    with pytest.raises(SceneError, match=r"^goal: inside obstacles\[0\] \(polyhedron\)"):
        scene_from_dict(scene_doc(FACE_POINT, [1, 1, 1], [18.5, 19.5, 20.2], 0.5))


@pytest.mark.parametrize("exponent", [-14, -12, -10, -8, -6])
def test_cubes_with_lifted_face_centres(exponent: int) -> None:
    """Every face centre lifted by 10**exponent x the 20 m edge: kernel = reference = truth."""
    edge = 20.0
    cube = CUBE * 2.0 - 20.0  # [0, 20]^3
    centres = np.array(
        [[10, 10, 0], [10, 10, 20], [10, 0, 10], [10, 20, 10], [0, 10, 10], [20, 10, 10]]
    )
    outward = np.sign(centres - 10.0)
    lifted = centres + outward * edge * 10.0**exponent
    raw = np.vstack([cube, lifted])
    ob = Polyhedron(raw)
    rng = np.random.default_rng(7)
    # points 0.1 .. 1.0 m above each face, away from the edges
    p = []
    for c, n in zip(centres, outward, strict=True):
        tang = rng.uniform(-8.0, 8.0, (40, 3)) * (n == 0)
        p.append(c + tang + n * rng.uniform(0.1, 1.0, (40, 1)))
    pts = np.concatenate(p)
    want = true_sdf(raw, pts)
    cc = checker(ob, 0.5)
    tol = 1e-8
    assert np.abs(cc.distance(pts) - want).max() <= tol
    assert np.abs(reference.signed_distance(ob, pts) - want).max() <= tol
    free = cc.is_free(pts)
    assert not np.any(free & (want < 0.5 - tol))
    assert not np.any(~free & (want > 0.5 + tol))


def test_near_flat_plate_is_refused_at_load() -> None:
    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 10, size=(30, 2)) + 20
    z = np.where(np.arange(30) % 2 == 0, 5.0, 5.0 + 1e-9)
    plate = np.column_stack([xy, z])
    doc = scene_doc(plate, [1, 1, 1], [39, 39, 39], 1.0)
    doc["obstacles"] = [{"sphere": {"center": [1, 39, 1], "radius": 0.5}}] * 3 + doc["obstacles"]
    with pytest.raises(SceneError) as info:
        scene_from_dict(doc, source="plate.yaml")
    msg = str(info.value)
    assert msg.startswith("plate.yaml: obstacles[3].polyhedron.vertices: flat or near-flat hull")
    assert "\n" not in msg and "1e-06" in msg
    with pytest.raises(FlatHullError):
        Polyhedron(plate)


@pytest.mark.parametrize("factor", [0.1, 10.0])
def test_flatness_threshold_either_side(factor: float) -> None:
    """A 10 x 10 slab of thickness factor x 1e-6 x its diameter: refused below, accepted above."""
    sq = np.array([[0, 0], [10, 0], [0, 10], [10, 10]], dtype=float)
    diam = math.sqrt(200.0)
    for _ in range(3):  # the thickness barely changes the diameter
        thick = factor * MIN_RELATIVE_WIDTH * diam
        diam = math.sqrt(200.0 + thick**2)
    slab = np.vstack([np.column_stack([sq, np.zeros(4)]), np.column_stack([sq, np.full(4, thick)])])
    if factor < 1:
        with pytest.raises(FlatHullError):
            Polyhedron(slab)
    else:
        ob = Polyhedron(slab)
        assert len(ob.hull.loops) == 6
    # the exact (edge-pair) width is used when the cheap bounds do not decide: a thin needle
    needle = np.array([[0, 0, 0], [100, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float) * [
        1,
        factor,
        factor,
    ]
    needle[:, 1:] *= MIN_RELATIVE_WIDTH * 100
    if factor < 1:
        with pytest.raises(FlatHullError):
            Polyhedron(needle)
    else:
        Polyhedron(needle)


def test_polygon_flatness_and_collinear_points() -> None:
    with pytest.raises(FlatHullError):
        Polygon([[0, 0], [10, 0], [5, 1e-9], [10, 1e-10]])
    # collinear and duplicated points on the edges are no corners
    sq = [
        [0, 0],
        [10, 0],
        [10, 10],
        [0, 10],
        [5, -1e-13],
        [10, 5],
        [5, 10],
        [0, 0.0 + 1e-15],
        [3, 3],
    ]
    h = Polygon(sq).hull
    assert len(h.vertices) == 4 and len(h.loops) == 4


def test_tilted_facets_are_not_merged() -> None:
    """A roof of two planes 4e-5 rad apart: the old 1 - cos(angle) < 1e-9 rule merged them
    into one face of the first plane, 3.8e-4 m off over the other half."""
    s = 2e-5
    v = [[x, y, 0.0] for x in (-10, 10) for y in (-10, 10)]
    v += [[x, y, 10 - s * 10] for x in (-10, 10) for y in (-10, 10)]
    v += [[0, y, 10.0] for y in (-10, 10)]
    ob = Polyhedron(np.array(v))
    h = ob.hull
    assert len(h.loops) == 7
    for f, lp in enumerate(h.loops):  # every corner on its face's plane, within the tolerance
        depth = h.offsets[f] - h.vertices[lp] @ h.normals[f]
        assert depth.max() <= h.tol <= MERGE_TOL_REL * 30
    xs = np.linspace(-9.5, 9.5, 9)
    p = np.column_stack([xs, np.zeros_like(xs), 10 - s * np.abs(xs) + 0.5])
    want = 0.5 / math.sqrt(1 + s * s)
    assert np.abs(checker(ob, 0.5).distance(p) - want).max() <= 1e-9
    assert np.abs(reference.signed_distance(ob, p) - want).max() <= 1e-9


def test_self_check_raises_on_a_non_convex_loop() -> None:
    h = convex_hull_faces(CUBE)
    top = int(np.argmax(h.normals[:, 2]))
    verts = np.vstack([h.vertices, [15.0, 15.0, 20.0]])
    loop = h.loops[top]
    bad = np.concatenate([loop[:2], [len(verts) - 1], loop[2:]])  # a corner inside the square
    loops = tuple(bad if f == top else lp for f, lp in enumerate(h.loops))
    with pytest.raises(HullSelfCheckError, match="not strictly convex"):
        check_hull_faces(HullFaces(h.normals, h.offsets, loops, verts, h.tol))
    off = h.offsets.copy()
    off[top] -= 1e-3  # a vertex outside that face's plane
    with pytest.raises(HullSelfCheckError):
        check_hull_faces(HullFaces(h.normals, off, h.loops, h.vertices, h.tol))
    assert not isinstance(HullSelfCheckError("x"), AssertionError)


def test_reference_uses_its_own_hull_of_the_raw_points() -> None:
    ob = Polyhedron(FACE_POINT)
    p = np.array([[12.0, 15.0, 20.2], [25.0, 15.0, 15.0], [15.0, 15.0, 15.0]])
    before = reference.signed_distance(ob, p)
    # break the kernels' faces: the reference must not notice
    h = ob.hull
    bogus = HullFaces(h.normals[:4], h.offsets[:4] + 100.0, h.loops[:4], h.vertices, h.tol)
    object.__setattr__(ob, "_hull", bogus)
    after = reference.signed_distance(ob, p)
    np.testing.assert_allclose(after, before, atol=0, rtol=0)
    np.testing.assert_allclose(after, true_sdf(FACE_POINT, p), atol=1e-12)
    # cached once per obstacle
    cached = reference._HULLS[id(ob)]
    reference.signed_distance(ob, p)
    assert reference._HULLS[id(ob)] is cached


# --------------------------------------------------------------------------- #
# Property tests: random noisy polytopes at several scales and offsets
# --------------------------------------------------------------------------- #
def noisy_polytope(
    rng: np.random.Generator, dim: int, scale: float, offset: np.ndarray, lift: float
):
    """Random convex points plus noisy duplicates, interior points and lifted facet centres."""
    k = int(rng.integers(dim + 2, 14))
    base = rng.normal(size=(k, dim)) * rng.uniform(0.4, 1.0, dim)
    hull = ConvexHull(base)
    v = base[hull.vertices]
    dup = v[rng.integers(len(v), size=4)] + rng.normal(size=(4, dim)) * 10.0 ** rng.uniform(
        -16, -11
    )
    interior = rng.dirichlet(np.ones(len(v)), size=4) @ v
    cent = np.array([base[s].mean(axis=0) for s in hull.simplices])
    n = hull.equations[:, :dim]
    lifted = cent + n * lift * rng.choice([1.0, -1.0], size=(len(cent), 1))
    pts = np.vstack([base, dup, interior, lifted])
    return offset + scale * pts


def probe_points(rng: np.random.Generator, raw: np.ndarray, radius: float, m: int) -> np.ndarray:
    """Points near the hull surface: on the segments from the centroid through random boundary points."""
    c = raw.mean(axis=0)
    dirs = rng.normal(size=(m, raw.shape[1]))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    extent = np.ptp(raw, axis=0).max()
    t = rng.uniform(0.0, 1.0, m) * extent
    p = c + dirs * t[:, None]
    # pull each to a band of +-2R about the surface along its ray
    d = true_sdf(raw, p)
    p = p + dirs * (rng.uniform(-0.5, 2.0, m) * radius - d)[:, None]
    return p


@PROPS
@given(
    seed=st.integers(0, 2**32 - 1),
    log_scale=st.sampled_from([-3.0, 0.0, 2.0, 6.0]),
    log_offset=st.sampled_from([None, 0.0, 3.0, 6.0]),
    log_lift=st.floats(-14.0, -6.0),
    dim=st.sampled_from([2, 3]),
)
def test_random_noisy_polytopes_agree_with_independent_distance(
    seed: int, log_scale: float, log_offset: float | None, log_lift: float, dim: int
) -> None:
    rng = np.random.default_rng(seed)
    scale = 10.0**log_scale
    offset = np.zeros(dim)
    if log_offset is not None:
        u = rng.normal(size=dim)
        offset = u / np.linalg.norm(u) * 10.0**log_offset
    raw = noisy_polytope(rng, dim, scale, offset, 10.0**log_lift)
    ob = (Polyhedron if dim == 3 else Polygon)(raw)
    radius = 0.1 * scale
    cc = checker(ob, radius)
    p = probe_points(rng, raw, radius, 60)
    want = true_sdf(raw, p)
    # tolerance: the merge tolerance (1e-9 x diameter, floored at 8 eps |x|) plus rounding
    diam = float(np.ptp(raw, axis=0).max()) * math.sqrt(dim)
    tol = 4 * MERGE_TOL_REL * diam + 1e3 * np.finfo(float).eps * float(np.abs(raw).max())
    err = np.abs(cc.distance(p) - want)
    assert err.max() <= tol, (err.max(), tol)
    assert np.abs(reference.signed_distance(ob, p) - want).max() <= tol
    free = cc.is_free(p)
    assert not np.any(free & (want < radius - tol))
    assert not np.any(~free & (want > radius + tol))
    # an outside point against the QP
    out = np.flatnonzero(want > 0.2 * scale)[:1]
    for i in out:
        assert abs(qp_distance(raw, p[i]) - want[i]) <= 1e-5 * scale
    # segments between probe points: never free when a sample is inside the inflated hull
    a, b = p[:20], p[20:40]
    s = np.linspace(0.0, 1.0, 101)
    seg = a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]
    dmin = true_sdf(raw, seg.reshape(-1, dim)).reshape(len(a), len(s)).min(axis=1)
    step = np.linalg.norm(b - a, axis=1) / (len(s) - 1)
    sf = cc.segment_free(a, b)
    assert not np.any(sf & (dmin < radius - tol))
    # the distance is 1-Lipschitz: every sample spaced `step` is >= dmin, so the minimum >= dmin - step / 2
    assert not np.any(~sf & (dmin - step / 2 > radius + tol))
    for i in np.flatnonzero(~sf):
        assert cc.first_hit(a[i], b[i]) is not None


def grid_cube(rng: np.random.Generator, m: int, noise: float) -> np.ndarray:
    """A rotated unit cube whose faces carry an m x m grid of points, with relative noise."""
    g = np.linspace(0.0, 1.0, m)
    gx, gy = np.meshgrid(g, g)
    f = np.column_stack([gx.ravel(), gy.ravel()])
    base = np.vstack([np.insert(f, ax, v, axis=1) for ax in range(3) for v in (0.0, 1.0)])
    base = base + rng.normal(size=base.shape) * noise
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return (base - 0.5) @ (q * np.sign(np.diag(r))).T


@PROPS
@given(
    seed=st.integers(0, 2**32 - 1),
    m=st.integers(2, 6),
    log_noise=st.floats(-17.0, -8.0),
    log_scale=st.sampled_from([-3.0, 0.0, 3.0]),
    log_offset=st.sampled_from([None, 3.0, 6.0]),
)
def test_coplanar_grids_build_and_agree(
    seed: int, m: int, log_noise: float, log_scale: float, log_offset: float | None
) -> None:
    """Faces sampled on grids (hundreds of nearly coplanar facets): no self-check failure, exact."""
    rng = np.random.default_rng(seed)
    scale = 10.0**log_scale
    offset = 0.0 if log_offset is None else rng.normal(size=3) * 10.0**log_offset
    raw = offset + scale * grid_cube(rng, m, 10.0**log_noise)
    ob = Polyhedron(raw)
    assert len(ob.hull.vertices) >= 8
    radius = 0.1 * scale
    p = probe_points(rng, raw, radius, 60)
    want = true_sdf(raw, p)
    tol = 4 * MERGE_TOL_REL * scale * math.sqrt(3) + 1e3 * np.finfo(float).eps * float(
        np.abs(raw).max()
    )
    assert np.abs(checker(ob, radius).distance(p) - want).max() <= tol
    assert np.abs(reference.signed_distance(ob, p) - want).max() <= tol


@pytest.mark.parametrize("dense_max", [0, 10**6])
def test_large_hull_merge_paths_agree(monkeypatch: pytest.MonkeyPatch, dense_max: int) -> None:
    """The adjacency-grown merge (large hulls) and the tabulated one give the same faces."""
    import trajopt.world.hull as hull_mod

    rng = np.random.default_rng(3)
    raw = 50.0 * grid_cube(rng, 5, 1e-13) + 1e3
    ref = convex_hull_faces(raw)
    monkeypatch.setattr(hull_mod, "_DENSE_MAX_FACETS", dense_max)
    got = convex_hull_faces(raw)
    assert len(got.loops) == len(ref.loops) == 6
    np.testing.assert_array_equal(got.vertices, ref.vertices)
    key = lambda h: sorted(tuple(np.round(n, 9)) for n in h.normals)  # noqa: E731
    assert key(got) == key(ref)
    # a round hull well above the dense limit builds and is exact
    p = rng.normal(size=(800, 3))
    p = 10.0 * p / np.linalg.norm(p, axis=1, keepdims=True)
    ob = Polyhedron(p)
    q = probe_points(rng, p, 1.0, 40)
    assert np.abs(checker(ob, 1.0).distance(q) - true_sdf(p, q)).max() <= 1e-9
