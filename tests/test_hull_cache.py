"""The on-disk hull cache: a hit is bit for bit the built faces, anything wrong is a miss."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from trajopt.world import hull_cache
from trajopt.world.hull import HullFaces, convex_hull_faces
from trajopt.world.obstacles import pack_obstacles
from trajopt.world.scene import load_scene

CUBE = np.array([[x, y, z] for x in (0.0, 2.0) for y in (0.0, 3.0) for z in (1.0, 5.0)])
PENTAGON = np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 6)[:-1]]) * 4.0


@pytest.fixture()
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("TRAJOPT_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("TRAJOPT_HULL_CACHE", raising=False)
    return tmp_path / "hulls"


def _same(a: HullFaces, b: HullFaces) -> None:
    for f in ("normals", "offsets", "vertices"):
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), f
    assert a.tol == b.tol
    assert len(a.loops) == len(b.loops)
    assert all(np.array_equal(p, q) for p, q in zip(a.loops, b.loops, strict=True))


def _entry(cache: Path) -> Path:
    (path,) = cache.rglob("*.npz")
    return path


def _rewrite(path: Path, **change: np.ndarray) -> None:
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    data.update(change)
    with path.open("wb") as f:
        np.savez(f, **data)


@pytest.mark.parametrize("points", [CUBE, PENTAGON], ids=["cube", "pentagon"])
def test_round_trip_is_bit_for_bit(cache: Path, points: np.ndarray) -> None:
    built = convex_hull_faces(points)
    assert hull_cache.load(points) is None  # empty cache: a miss
    hull_cache.store(points, built)
    _same(hull_cache.load(points), built)
    # another point set (one coordinate moved by one ulp) has another entry
    other = points.copy()
    other[0, 0] = np.nextafter(other[0, 0], 10.0)
    assert hull_cache.load(other) is None


def test_corrupted_or_foreign_entries_are_misses(cache: Path) -> None:
    built = convex_hull_faces(CUBE)
    hull_cache.store(CUBE, built)
    path = _entry(cache)
    good = path.read_bytes()

    path.write_bytes(good[: len(good) // 2])  # truncated
    assert hull_cache.load(CUBE) is None
    path.write_bytes(b"not an npz")
    assert hull_cache.load(CUBE) is None

    lens = np.fromiter(map(len, built.loops), dtype=np.int64)
    cat = np.concatenate(built.loops)
    # a face dropped: every remaining check passes, but the surface is open
    path.write_bytes(good)
    _rewrite(
        path,
        normals=built.normals[1:],
        offsets=built.offsets[1:],
        loop_lens=lens[1:],
        loop_cat=cat[lens[0] :],
    )
    assert hull_cache.load(CUBE) is None
    # a corner that is not one of the points (the box grown by 1 m upwards)
    path.write_bytes(good)
    grown = built.vertices.copy()
    grown[grown[:, 2] == 5.0, 2] = 6.0
    off = built.offsets.copy()
    off[built.normals[:, 2] > 0.5] += 1.0
    _rewrite(path, vertices=grown, offsets=off)
    assert hull_cache.load(CUBE) is None
    # a face pushed outwards (corners no longer on their plane)
    path.write_bytes(good)
    _rewrite(path, offsets=built.offsets + 0.5)
    assert hull_cache.load(CUBE) is None
    # wrong dtype
    path.write_bytes(good)
    _rewrite(path, loop_cat=cat.astype(np.int32))
    assert hull_cache.load(CUBE) is None
    # and the intact entry loads again
    path.write_bytes(good)
    _same(hull_cache.load(CUBE), built)


def test_switched_off_and_unwritable(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TRAJOPT_HULL_CACHE", "0")
    hull_cache.store(CUBE, convex_hull_faces(CUBE))
    assert not cache.exists()
    assert hull_cache.load(CUBE) is None
    monkeypatch.delenv("TRAJOPT_HULL_CACHE")
    blocker = cache.parent / "file"
    blocker.write_text("x")
    monkeypatch.setenv("TRAJOPT_CACHE_DIR", str(blocker))  # a file, not a directory
    hull_cache.store(CUBE, convex_hull_faces(CUBE))  # no error: no cache
    assert hull_cache.load(CUBE) is None


SCENE = """
version: 1
name: hull-cache
bounds: {{min: {lo}, max: {hi}}}
start: {start}
goal: {goal}
vehicle: {{radius: 0.2}}
obstacles:
{obstacles}
"""


def _scene_text(dim: int) -> str:
    if dim == 3:
        obs = "\n".join(
            f"  - polyhedron: {{vertices: {(CUBE + np.array([4.0 * k, 0.0, 0.0])).tolist()}}}"
            for k in range(3)
        )
        return SCENE.format(
            lo="[-5, -5, 0]",
            hi="[20, 10, 10]",
            start="[-4, -4, 0.5]",
            goal="[19, 9, 9]",
            obstacles=obs,
        )
    obs = "\n".join(
        f"  - polygon: {{vertices: {(PENTAGON + np.array([12.0 * k, 0.0])).tolist()}}}"
        for k in range(2)
    )
    return SCENE.format(
        lo="[-10, -10]", hi="[30, 10]", start="[-9, -9]", goal="[29, 9]", obstacles=obs
    )


@pytest.mark.parametrize("dim", [2, 3])
def test_a_loaded_scene_packs_the_same_from_the_cache(
    cache: Path, tmp_path: Path, dim: int
) -> None:
    path = tmp_path / f"scene{dim}.yaml"
    path.write_text(_scene_text(dim))
    first = load_scene(path)
    a = pack_obstacles(first.obstacles, dim)
    entries = sorted(cache.rglob("*.npz"))
    assert len(entries) == (3 if dim == 3 else 2)
    stamp = [p.stat().st_mtime_ns for p in entries]
    second = load_scene(path)
    b = pack_obstacles(second.obstacles, dim)
    assert [
        p.stat().st_mtime_ns for p in sorted(cache.rglob("*.npz"))
    ] == stamp  # read, not rebuilt
    for f in a._fields:
        x, y = getattr(a, f), getattr(b, f)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), f


def test_a_warm_start_imports_neither_qhull_nor_scipy_linalg(tmp_path: Path) -> None:
    """`trajopt plan` on a scene with polyhedra: the second run needs neither (see numba_boot)."""
    env = dict(os.environ, TRAJOPT_CACHE_DIR=str(tmp_path))
    code = (
        "import sys\n"
        "from trajopt.cli import main\n"
        "sys.argv = ['trajopt', 'plan', 'paper001-3d-simple', '--smoother', 'none',\n"
        f"            '--out', {str(tmp_path / 'o.json')!r}]\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        "print('MODULES', 'scipy.spatial' in sys.modules, 'scipy.linalg' in sys.modules)\n"
    )
    runs = [
        subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
        for _ in range(2)
    ]
    last = [ln for ln in runs[1].stdout.splitlines() if ln.startswith("MODULES")]
    assert last == ["MODULES False False"], runs[1].stdout[-2000:] + runs[1].stderr[-2000:]
