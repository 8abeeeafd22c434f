"""The loader's batched route for polyhedra (issue 6: a 200,000-obstacle file in at most 10 s).

The loader screens all 3D hulls at once for the flatness rule
(:func:`trajopt.world.hull.certainly_solid`) and builds the faces of those it
settles on first use (:meth:`Polyhedron.deferred`).  Properties checked here:

* the deferred faces, the packed arrays, the checker's distances and the
  reference distances are bit for bit those of the straightforward route
  (``Polyhedron(points)``, faces built in the constructor), on random noisy
  polyhedra (duplicates, interior points, lifted facet centres) at scales
  1e-3 .. 1e6 and offsets up to 1e6;
* the screen is sound: whenever it says "solid", the full construction does
  not refuse the hull as flat (slabs of relative thickness around the
  threshold, any orientation, scale and offset);
* a flat hull is still refused at load with the one-line message naming
  ``obstacles[i].polyhedron.vertices``, and errors keep their file order.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from trajopt.core.errors import SceneError
from trajopt.world import reference
from trajopt.world.collision import CollisionChecker
from trajopt.world.hull import FlatHullError, certainly_solid, convex_hull_faces
from trajopt.world.obstacles import Polyhedron, Sphere, pack_obstacles
from trajopt.world.scene import scene_from_dict

PROPS = settings(max_examples=25, deadline=None, derandomize=True)


def noisy_polyhedron(rng: np.random.Generator) -> np.ndarray:
    """Random convex points with noisy duplicates, interior points and lifted facet centres."""
    scale = 10.0 ** rng.uniform(-3, 6)
    offset = rng.uniform(-1, 1, 3) * 10.0 ** rng.uniform(0, 6) * (rng.random() < 0.5)
    base = rng.normal(size=(int(rng.integers(5, 14)), 3)) * rng.uniform(0.4, 1.0, 3)
    hull = ConvexHull(base)
    v = base[hull.vertices]
    dup = v[rng.integers(len(v), size=3)] + rng.normal(size=(3, 3)) * 10.0 ** rng.uniform(-15, -9)
    inner = 0.3 * rng.normal(size=(3, 3)) * 0.1
    tri = base[hull.simplices]
    lift = 10.0 ** rng.uniform(-14, -6) * rng.choice([-1.0, 1.0])
    centres = tri.mean(axis=1) + lift * hull.equations[:, :3]
    pts = np.vstack([v, dup, inner, centres[: int(rng.integers(1, len(centres) + 1))]])
    return pts * scale + offset


def _doc(polys: list[np.ndarray], extra: list[dict] | None = None) -> dict:
    allp = np.vstack(polys)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = float((hi - lo).max())
    lo, hi = lo - span, hi + span
    return {
        "version": 1,
        "name": "deferred",
        "bounds": {"min": lo.tolist(), "max": hi.tolist()},
        "start": (lo + 0.01 * span).tolist(),
        "goal": (hi - 0.01 * span).tolist(),
        "obstacles": [{"polyhedron": {"vertices": p.tolist()}} for p in polys] + (extra or []),
    }


def _same_faces(a: Polyhedron, b: Polyhedron) -> None:
    ha, hb = a.hull, b.hull
    for x, y in ((ha.normals, hb.normals), (ha.offsets, hb.offsets), (ha.vertices, hb.vertices)):
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
    assert ha.tol == hb.tol
    assert len(ha.loops) == len(hb.loops)
    for la, lb in zip(ha.loops, hb.loops, strict=True):
        np.testing.assert_array_equal(la, lb)


@PROPS
@given(st.integers(0, 2**32 - 1))
def test_deferred_faces_and_distances_equal_the_straightforward_route(seed: int) -> None:
    rng = np.random.default_rng(seed)
    polys = [noisy_polyhedron(rng) for _ in range(3)]
    scene = scene_from_dict(_doc(polys))
    eager = [Polyhedron(p) for p in polys]
    for ob in scene.obstacles:
        assert isinstance(ob, Polyhedron)
        assert ob.__dict__["_hull"] is None  # deferred: nothing built at load
    for ob, ref in zip(scene.obstacles, eager, strict=True):
        assert ob == ref
        _same_faces(ob, ref)
    got, want = pack_obstacles(scene.obstacles, 3), pack_obstacles(eager, 3)
    for x, y in zip(got, want, strict=True):
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
    # probe points around each polyhedron: identical checker and reference distances
    q = np.vstack(
        [
            p[rng.integers(len(p), size=60)] + rng.normal(size=(60, 3)) * np.ptp(p) * 0.2
            for p in polys
        ]
    )
    r = 0.05 * float(min(np.ptp(p) for p in polys))
    d_got = CollisionChecker(got, radius=r).distance(q)
    d_want = CollisionChecker(want, radius=r).distance(q)
    np.testing.assert_array_equal(np.asarray(d_got), np.asarray(d_want))
    np.testing.assert_array_equal(
        reference.min_signed_distance(scene.obstacles, q)[0],
        reference.min_signed_distance(eager, q)[0],
    )


@PROPS
@given(st.integers(0, 2**32 - 1))
def test_screen_never_passes_a_hull_the_construction_refuses(seed: int) -> None:
    rng = np.random.default_rng(seed)
    sets = []
    for _ in range(40):
        k = int(rng.integers(4, 21))
        p = rng.uniform(-1.0, 1.0, size=(k, 3))
        p[:, 2] *= 10.0 ** rng.uniform(-9, -3)  # relative thickness around the 1e-6 threshold
        rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        sets.append(
            (p @ rot.T) * 10.0 ** rng.uniform(-3, 6)
            + rng.uniform(-1, 1, 3) * 10.0 ** rng.uniform(0, 6)
        )
    solid = certainly_solid(sets)
    for ok, p in zip(solid.tolist(), sets, strict=True):
        if ok:
            convex_hull_faces(p)  # must not raise FlatHullError
        else:
            try:
                convex_hull_faces(p)
            except FlatHullError:
                pass


def test_screen_settles_ordinary_polyhedra() -> None:
    rng = np.random.default_rng(0)
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    sets = [
        rng.uniform(0, 2e4, 3) + cube * rng.uniform(2, 6, 3) + rng.uniform(-0.3, 0.3, (8, 3))
        for _ in range(200)
    ]
    sets += [noisy_polyhedron(rng) for _ in range(50)]
    assert certainly_solid(sets).all()
    flat = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 1e-9], [5, 5, 0]], float)
    assert not certainly_solid([flat, flat[:3], np.zeros((0, 3))]).any()


FLAT = [[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 1e-9], [5, 5, 0]]
CUBE = [[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)]


def _scene(obstacles: list[dict]) -> dict:
    return {
        "version": 1,
        "name": "order",
        "bounds": {"min": [-50, -50, -50], "max": [50, 50, 50]},
        "start": [-40, -40, -40],
        "goal": [40, 40, 40],
        "obstacles": obstacles,
    }


def test_flat_hull_refused_at_load_with_the_eager_message() -> None:
    with pytest.raises(FlatHullError) as eager:
        Polyhedron(np.array(FLAT, float))
    with pytest.raises(SceneError) as exc:
        scene_from_dict(
            _scene([{"polyhedron": {"vertices": CUBE}}, {"polyhedron": {"vertices": FLAT}}])
        )
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg == f"obstacles[1].polyhedron.vertices: {eager.value}"


def test_errors_keep_file_order() -> None:
    bad_cyl = {"cylinder": {"center": [0, 0], "radius": 1, "z": [5, 1]}}
    flat = {"polyhedron": {"vertices": FLAT}}
    with pytest.raises(SceneError, match=r"^obstacles\[1\]\.polyhedron\.vertices: flat"):
        scene_from_dict(_scene([{"sphere": {"center": [20, 20, 20], "radius": 1}}, flat, bad_cyl]))
    with pytest.raises(SceneError, match=r"^obstacles\[1\]\.cylinder\.z\[0\]"):
        scene_from_dict(_scene([{"polyhedron": {"vertices": CUBE}}, bad_cyl, flat]))


def test_start_inside_a_deferred_polyhedron_is_refused() -> None:
    doc = _scene(
        [{"polyhedron": {"vertices": CUBE}}, {"sphere": {"center": [20, 20, 20], "radius": 1}}]
    )
    doc["start"] = [0.5, 0.5, 1.0 + 1e-3]
    doc["vehicle"] = {"radius": 0.01}
    with pytest.raises(SceneError, match=r"^start: inside obstacles\[0\] \(polyhedron\)"):
        scene_from_dict(doc)
    scene = scene_from_dict({**doc, "start": [0.5, 0.5, 1.02]})
    assert isinstance(scene.obstacles[1], Sphere)


def test_a_deferred_self_check_failure_names_the_obstacle_when_packed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import trajopt.world.obstacles as obstacles_mod
    from trajopt.world.hull import HullSelfCheckError

    scene = scene_from_dict(
        _scene(
            [{"sphere": {"center": [20, 20, 20], "radius": 1}}, {"polyhedron": {"vertices": CUBE}}]
        )
    )

    def broken(points: np.ndarray) -> None:
        raise HullSelfCheckError("face 0: loop is not strictly convex")

    monkeypatch.setattr(obstacles_mod, "convex_hull_faces", broken)
    with pytest.raises(HullSelfCheckError, match=r"^obstacle 1 \(polyhedron\): face 0"):
        pack_obstacles(scene.obstacles, 3)
