"""The reference's own facet enumeration against qhull, on clean and degenerate point sets."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajopt.world import reference
from trajopt.world.obstacles import Polygon, Polyhedron


def _both(ob: Polyhedron, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    reference._HULLS.pop(id(ob), None)
    mine = reference.signed_distance(ob, q)
    reference._HULLS.pop(id(ob), None)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(reference, "ENUMERATE_MAX", 0)  # qhull's route
        theirs = reference.signed_distance(ob, q)
    reference._HULLS.pop(id(ob), None)
    return mine, theirs


def _cloud(rng: np.random.Generator, dim: int, kind: int) -> np.ndarray:
    if kind == 0:  # general position
        return rng.normal(size=(int(rng.integers(dim + 2, 30)), dim))
    if kind == 1:  # a box or rectangle: coplanar (collinear) corners
        c = np.array(np.meshgrid(*[[0.0, 1.0]] * dim)).reshape(dim, -1).T
        return c * rng.uniform(0.5, 5.0, dim)
    # a prism (3D) / regular polygon (2D) with many coplanar (cocircular) points
    m = int(rng.integers(3, 12))
    th = np.sort(rng.uniform(0.0, 2.0 * np.pi, m))
    ring = np.stack([np.cos(th), np.sin(th)], axis=1) * 3.0
    if dim == 2:
        return np.vstack([ring, [[0.0, 0.0]]])  # plus an interior point
    return np.vstack([np.c_[ring, np.zeros(m)], np.c_[ring, np.full(m, 2.0)], [[0, 0, 1.0]]])


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    dim=st.sampled_from([2, 3]),
    kind=st.sampled_from([0, 1, 2]),
    log_scale=st.sampled_from([-3.0, 0.0, 3.0, 6.0]),
    log_offset=st.sampled_from([0.0, 3.0, 6.0]),
)
def test_enumeration_agrees_with_qhull(
    seed: int, dim: int, kind: int, log_scale: float, log_offset: float
) -> None:
    rng = np.random.default_rng(seed)
    raw = _cloud(rng, dim, kind)
    rot = np.linalg.qr(rng.normal(size=(dim, dim)))[0]
    pts = raw @ rot.T * 10.0**log_scale + rng.normal(size=dim) * 10.0**log_offset
    cls = Polyhedron if dim == 3 else Polygon
    ob = cls(points=pts)
    y = pts - pts.mean(axis=0)
    assert reference._enumerated_hull(y) is not None  # these sets take the own route
    ext = np.abs(y).max()
    q = pts.mean(axis=0) + rng.normal(size=(300, dim)) * ext * rng.uniform(0.2, 1.5, (300, 1))
    mine, theirs = _both(ob, q)
    # both exact: they agree to the ulps of the coordinates (the queries are centred) plus
    # the enumeration's stated bound, 2 _PLANE_TOL L
    tol = 64 * np.finfo(float).eps * np.abs(pts).max() + 4e-13 * ext
    np.testing.assert_allclose(mine, theirs, rtol=0, atol=tol)


@pytest.mark.parametrize("lift", [1e-13, 1e-9, 1e-6])
def test_near_degenerate_sets_fall_back_or_agree(lift: float) -> None:
    """Noisy duplicates and lifted face centres: qhull decides, or the enumeration agrees."""
    cube = np.array([[x, y, z] for x in (10, 20) for y in (10, 20) for z in (10, 20)], float)
    pts = np.vstack([cube, [15.0, 15.0, 20.0 + lift * 10], cube[0] + lift])
    ob = Polyhedron(points=pts)
    rng = np.random.default_rng(1)
    q = rng.uniform(8.0, 22.0, (400, 3))
    mine, theirs = _both(ob, q)
    np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-11)
    dup = np.vstack([cube, cube[:2] + 1e-13, cube[:2] - 1e-13])  # noisy duplicates
    mine, theirs = _both(Polyhedron(points=dup), q)
    np.testing.assert_allclose(mine, theirs, rtol=0, atol=4e-13 * 20.0)


def test_flat_sets_are_not_enumerated() -> None:
    plate = np.array([[x, y, 0.0] for x in range(3) for y in range(3)], float)
    assert reference._enumerated_hull(plate - plate.mean(axis=0)) is None
    line = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])
    assert reference._enumerated_hull(line - line.mean(axis=0)) is None


@pytest.mark.parametrize("bulge", [5e-10, 3e-9, 1e-6])
def test_a_thin_wall_with_a_bulging_vertex(bulge: float) -> None:
    """A 100 m x 5 cm x 10 m wall with a vertex bulging out of its end face (the review's case).

    The extra vertex is a point of the set, so its distance is at most 0 (to rounding);
    the old rounding bound (``L^2 / |n|``) took it for a point on the end face and
    reported it ``bulge`` outside.
    """
    box = np.array([[x, y, z] for x in (0, 100.0) for y in (0, 0.05) for z in (0, 10.0)])
    e = np.array([100.0 + bulge, 0.02, 3.0])
    ob = Polyhedron(points=np.vstack([box, e]))
    step = np.array([bulge, 0.0, 0.0])
    probe = np.array([e, e - 0.5 * step, e + step])
    mine, theirs = _both(ob, probe)
    u = 64 * np.finfo(float).eps * 100.0
    assert mine[0] <= u
    assert mine[1] < 0.0 or abs(mine[1]) <= u
    np.testing.assert_allclose(mine[2], bulge, rtol=0, atol=u)
    np.testing.assert_allclose(mine, theirs, rtol=0, atol=u)


def test_a_thin_plate_with_a_bulging_vertex() -> None:
    """A 100 m plate 1.2 mm thick, one vertex 1.8e-8 m beyond a side face (the review's case)."""
    s, w, b = 10.0, 1.2e-3, 1.8e-8
    box = np.array([[x, y, z] for x in (0, 10 * s) for y in (0, 10 * s) for z in (0, w)])
    e = np.array([3 * s, -b, w / 2])
    ob = Polyhedron(points=np.vstack([box, e]))
    mine, theirs = _both(ob, np.array([e, e + np.array([0.0, 0.5 * b, 0.0])]))
    u = 64 * np.finfo(float).eps * 100.0
    assert mine[0] <= u and mine[1] < 0.0
    np.testing.assert_allclose(mine, theirs, rtol=0, atol=u)


def test_polygon_with_points_along_its_edges() -> None:
    """2D: collinear points on the edges are no corners; the segments join the extremes."""
    sq = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]])
    mids = np.array([[1.0, 0.0], [2.5, 0.0], [4.0, 1.0], [2.0, 3.0], [0.0, 2.0]])
    ob = Polygon(points=np.vstack([sq, mids]))
    y = ob.points - ob.points.mean(axis=0)
    found = reference._enumerated_hull(y)
    assert found is not None
    assert found[0].shape == (4, 2)  # one segment per side
    rng = np.random.default_rng(3)
    q = rng.uniform(-2.0, 6.0, (500, 2))
    mine, theirs = _both(ob, q)
    np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-13)
    box = np.maximum(np.abs(q - [2.0, 1.5]) - [2.0, 1.5], 0.0)
    outside = np.linalg.norm(box, axis=1)
    inside = np.minimum(np.max(np.abs(q - [2.0, 1.5]) - [2.0, 1.5], axis=1), 0.0)
    np.testing.assert_allclose(mine, outside + inside, rtol=0, atol=1e-13)
