"""The on-disk hull cache: a hit is bit for bit the built faces, anything wrong is a miss."""

from __future__ import annotations

import itertools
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
    (path,) = cache.rglob("*.f8")
    return path


def _craft(points: np.ndarray, normals, offsets, loops, vertices, tol: float) -> HullFaces | None:
    """Store a hand-made entry for ``points`` and load it back."""
    faces = HullFaces(
        np.asarray(normals, dtype=float),
        np.asarray(offsets, dtype=float),
        tuple(np.asarray(lp, dtype=np.int64) for lp in loops),
        np.asarray(vertices, dtype=float),
        tol,
    )
    hull_cache.store(points, faces)
    return hull_cache.load(points)


def _cube(lo: float, hi: float) -> np.ndarray:
    return np.array(list(itertools.product([lo, hi], repeat=3)), dtype=float)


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


def test_damaged_files_are_misses(cache: Path) -> None:
    built = convex_hull_faces(CUBE)
    hull_cache.store(CUBE, built)
    path = _entry(cache)
    good = path.read_bytes()
    for bad in (good[: len(good) // 2], good[:-8], b"not an entry", b"", good + good[-8:]):
        path.write_bytes(bad)
        assert hull_cache.load(CUBE) is None
    raw = np.frombuffer(good, dtype="<f8").copy()
    for word, value in ((0, 1.0), (1, 2.0), (2, 1e12), (4, 2.5), (5, np.nan), (5, -1.0)):
        damaged = raw.copy()
        damaged[word] = value  # magic, dimension, a count, the tolerance
        path.write_bytes(damaged.tobytes())
        assert hull_cache.load(CUBE) is None, word
    damaged = raw.copy()
    damaged[-1] = 0.5  # a corner index that is not an integer
    path.write_bytes(damaged.tobytes())
    assert hull_cache.load(CUBE) is None
    path.write_bytes(good)
    _same(hull_cache.load(CUBE), built)


def test_wrong_faces_are_misses(cache: Path) -> None:
    """Entries that pass the self-check alone (the review's cases) are refused."""
    built = convex_hull_faces(CUBE)
    lens = [len(lp) for lp in built.loops]
    # a face dropped: the surface is open
    assert (
        _craft(
            CUBE, built.normals[1:], built.offsets[1:], built.loops[1:], built.vertices, built.tol
        )
        is None
    )
    # every face pushed outwards, the tolerance raised to match
    assert (
        _craft(CUBE, built.normals, built.offsets + 0.5, built.loops, built.vertices, 0.5) is None
    )
    # the loops of a small interior cube with the planes of the outer one, a huge tolerance
    outer, inner = _cube(0.0, 2.0), _cube(0.9, 1.1)
    pts = np.vstack([outer, inner])
    hi = convex_hull_faces(inner)
    assert (
        _craft(pts, hi.normals, (pts @ hi.normals.T).max(axis=0), hi.loops, hi.vertices, 1.0)
        is None
    )
    # a flat square closed by two triangulations, one per side
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    up, dn = [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]
    loops = [[0, 1, 2], [0, 2, 3], [1, 0, 3], [1, 3, 2]]
    assert _craft(sq, [up, up, dn, dn], [0.0] * 4, loops, sq, 0.0) is None
    # a double cover: the six squares plus a second sheet of triangles on the same planes
    g = np.array(list(itertools.product([0.0, 1.0, 2.0], repeat=3)))
    pts = g[np.any(g != 1.0, axis=1)]
    h = convex_hull_faces(pts)
    idx = {tuple(r): k for k, r in enumerate(pts)}
    loops2, nrm = [], []
    for n, lp in zip(h.normals, h.loops, strict=True):
        loops2.append([idx[tuple(h.vertices[i])] for i in lp])
        nrm.append(n)
        ring = [h.vertices[i] for i in lp]
        rim = [q for a, b in zip(ring, ring[1:] + ring[:1], strict=True) for q in (a, (a + b) / 2)]
        centre = idx[tuple(np.ones(3) + n)]
        for a, b in zip(rim, rim[1:] + rim[:1], strict=True):
            loops2.append([centre, idx[tuple(a)], idx[tuple(b)]])
            nrm.append(n)
    nrm_a = np.array(nrm)
    assert _craft(pts, nrm_a, (pts @ nrm_a.T).max(axis=0), loops2, pts, h.tol) is None
    # a corner that is not one of the points
    grown = built.vertices.copy()
    grown[grown[:, 2] == 5.0, 2] = 6.0
    assert _craft(CUBE, built.normals, built.offsets, built.loops, grown, built.tol) is None
    assert sum(lens) == sum(len(lp) for lp in built.loops)
    # and the builder's own entry loads
    hull_cache.store(CUBE, built)
    _same(hull_cache.load(CUBE), built)


def test_no_home_directory(monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("TRAJOPT_CACHE_DIR", "XDG_CACHE_HOME"):
        monkeypatch.delenv(var, raising=False)

    def no_home() -> Path:
        raise RuntimeError("Could not determine home directory.")

    monkeypatch.setattr(Path, "home", staticmethod(no_home))
    assert hull_cache.cache_dir() is None
    hull_cache.store(CUBE, convex_hull_faces(CUBE))  # no error: no cache
    assert hull_cache.load(CUBE) is None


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
    entries = sorted(cache.rglob("*.f8"))
    assert len(entries) == (3 if dim == 3 else 2)
    stamp = [p.stat().st_mtime_ns for p in entries]
    second = load_scene(path)
    b = pack_obstacles(second.obstacles, dim)
    assert [p.stat().st_mtime_ns for p in sorted(cache.rglob("*.f8"))] == stamp  # read, not rebuilt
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
