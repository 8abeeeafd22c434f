"""The batched face build of the first packing (issue 6 follow-up: the 200,000-obstacle file).

:func:`trajopt.world.hull.convex_hull_faces_many` must give, bit for bit, the
faces of :func:`trajopt.world.hull.convex_hull_faces` for every point set:
those it vectorises (small simplicial hulls, decisions replayed with a margin)
and those it hands back to the single builder.  ``Scene.packed()`` of a
loaded scene (deferred polyhedra, built in one batch) must equal, array for
array, the packing of the same obstacles built one by one.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import trajopt.world.hull as hull_mod
from trajopt.world.hull import HullFaces, convex_hull_faces, convex_hull_faces_many
from trajopt.world.obstacles import Polyhedron, pack_obstacles
from trajopt.world.scene import scene_from_dict

CUBE = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)


def same(a: HullFaces, b: HullFaces) -> bool:
    return (
        a.normals.tobytes() == b.normals.tobytes()
        and a.offsets.tobytes() == b.offsets.tobytes()
        and a.vertices.tobytes() == b.vertices.tobytes()
        and a.tol == b.tol
        and len(a.loops) == len(b.loops)
        and all(
            x.dtype == y.dtype and x.tobytes() == y.tobytes()
            for x, y in zip(a.loops, b.loops, strict=True)
        )
    )


def point_sets(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    """Jittered cubes (the batch's case) at scales 1e-3 .. 1e5 and offsets up to 1e6, mixed with
    exact boxes (coplanar: merged faces), lifted face centres, duplicates and random clouds."""
    out = []
    for _ in range(n):
        scale = 10.0 ** rng.uniform(-3, 5)
        offset = rng.uniform(-1, 1, 3) * 10.0 ** rng.uniform(0, 6)
        kind = rng.integers(6)
        v = CUBE * rng.uniform(1, 3, 3)
        if kind <= 2:  # jittered cube
            v = v + rng.uniform(-0.3, 0.3, (8, 3))
        elif kind == 3:  # a face-centre point lifted by a hair
            v = np.vstack([v, [0, 0, v[:, 2].max() + 10.0 ** rng.uniform(-14, -7)]])
        elif kind == 4:  # a noisy duplicate
            v = v + rng.uniform(-0.3, 0.3, (8, 3))
            v = np.vstack([v, v[0] + 10.0 ** rng.uniform(-15, -9)])
        else:  # a random cloud
            v = rng.normal(size=(int(rng.integers(4, 20)), 3))
        out.append(v * scale + offset)
    return out


@settings(max_examples=12, deadline=None, derandomize=True)
@given(st.integers(0, 2**32 - 1))
def test_batch_equals_the_single_builder_bit_for_bit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    sets = point_sets(rng, 120)
    calls = {"single": 0}
    single = hull_mod.convex_hull_faces

    def counted(p: np.ndarray, *a: object, **k: object) -> HullFaces:
        calls["single"] += 1
        return single(p, *a, **k)

    hull_mod.convex_hull_faces = counted  # type: ignore[assignment]
    try:
        many = convex_hull_faces_many(sets)
    finally:
        hull_mod.convex_hull_faces = single
    assert len(many) == len(sets)
    for p, h in zip(sets, many, strict=True):
        assert same(h, convex_hull_faces(p))
    assert calls["single"] < len(sets)  # the batch did build some


def test_jittered_cubes_go_through_the_batch() -> None:
    """The common case of the big scene file: all of them vectorised, none handed back."""
    rng = np.random.default_rng(7)
    sets = [
        np.round(c + CUBE * rng.uniform(2, 6, 3) + rng.uniform(-0.3, 0.3, (8, 3)), 3)
        for c in rng.uniform([500, 500, 20], [20000, 20000, 480], (200, 3))
    ]
    done = hull_mod._batch_simplicial(np.stack(sets))
    assert all(h is not None for h in done)
    for p, h in zip(sets, done, strict=True):
        assert h is not None and same(h, convex_hull_faces(p))


def test_packed_scene_equals_one_by_one() -> None:
    rng = np.random.default_rng(3)
    polys = [
        c + CUBE * rng.uniform(2, 6, 3) + rng.uniform(-0.3, 0.3, (8, 3))
        for c in rng.uniform([50, 50, 20], [950, 950, 80], (60, 3))
    ] + [c + CUBE * 3 for c in rng.uniform([50, 50, 20], [950, 950, 80], (5, 3))]
    doc = {
        "version": 1,
        "name": "batch",
        "bounds": {"min": [0, 0, 0], "max": [1000, 1000, 100]},
        "start": [1, 1, 1],
        "goal": [999, 999, 99],
        "obstacles": [{"polyhedron": {"vertices": p.tolist()}} for p in polys]
        + [{"sphere": {"center": [500, 500, 50], "radius": 1}}],
    }
    scene = scene_from_dict(doc)
    packed = scene.packed()
    ref = pack_obstacles([Polyhedron(p) for p in polys] + [scene.obstacles[-1]], 3)
    for name in packed._fields:
        a, b = getattr(packed, name), getattr(ref, name)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
