"""An on-disk cache of the hull faces of a scene's polytopes, so a start does not need qhull.

:func:`~trajopt.world.hull.convex_hull_faces` runs qhull through
``scipy.spatial``, whose import (``scipy.spatial`` pulls in ``scipy.linalg``,
``scipy.sparse`` and ``scipy.special``) costs 0.4-0.8 s on this machine kind:
more than everything else a warm ``trajopt plan`` does on a scene with
polyhedra or polygons.  The faces are a pure function of the points (and of
the construction's code and tolerances), so, like numba's compiled code, they
are built once and kept on disk: :func:`load` and :func:`store`, used by
:func:`~trajopt.world.obstacles.pack_obstacles` for the deferred polytopes of
a loaded scene (at most :data:`MAX_ENTRIES_PER_SCENE` of them; larger files
are built in batches as before and not cached).

Nothing loaded is trusted.  An entry is used only when it passes checks
that make a truncated, corrupted, stale or foreign file a miss (:func:`load`):
its vertices are rows of the points (bit for bit); its tolerance is the one
the builder derives from them; every loop corner lies on its face's plane and
every point inside every face (:func:`~trajopt.world.hull.check_hull_faces`),
with each offset the support value of the points; no two faces share a plane
(the builder merges them); the loops close up into one oriented surface
(every directed edge has its reverse in another face; 2D: one cycle through
every vertex); and the width across every face is at least the flatness
threshold.  Faces on supporting planes, one per plane, that close up are
the hull's facets.  Anything else is a miss, and the faces are built again.
(The checks are not a defence against someone who can write to the cache:
numba's cache of executable code lives beside it.)

Key: SHA-256 of the points' float64 bytes and shape, the default tolerances
(:data:`~trajopt.world.hull.MERGE_TOL_REL`,
:data:`~trajopt.world.hull.MIN_RELATIVE_WIDTH`), the source of
:mod:`trajopt.world.hull` and the numpy and scipy versions (qhull's
triangulation, hence the merged faces, may change with scipy).  A cached
entry is therefore bit for bit what the builder gives on this installation.

Location: ``$TRAJOPT_CACHE_DIR/hulls`` if set, else
``$XDG_CACHE_HOME/trajopt/hulls`` or ``~/.cache/trajopt/hulls``.
``TRAJOPT_HULL_CACHE=0`` turns the cache off.  An entry is one raw
little-endian float64 file (header, then the arrays; read with one
``numpy.fromfile``), written atomically (a temporary file renamed over the
entry); a directory that cannot be found or written (no home, read-only)
is silently a cache that always misses.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from trajopt.world import hull as _hull_mod
from trajopt.world.hull import (
    MERGE_TOL_REL,
    MIN_RELATIVE_WIDTH,
    ULP_FACTOR,
    WIDTH_OVER_TOL,
    HullFaces,
    _diameter,
    check_hull_faces,
)

__all__ = ["MAX_ENTRIES_PER_SCENE", "cache_dir", "enabled", "load", "store"]

#: A scene with more unbuilt polytopes than this is not cached (a 200,000-obstacle
#: file would write as many files; its batch build is fast on its own).
MAX_ENTRIES_PER_SCENE = 512

#: Layout version of an entry (bump when the stored arrays change).
_LAYOUT = b"hullfaces-2"

#: First word of an entry file.
_MAGIC = 7.0312019e9

_EPS = float(np.finfo(float).eps)

_salt: bytes | None = None


def enabled() -> bool:
    """Whether the cache is on (``TRAJOPT_HULL_CACHE`` is not ``0``)."""
    return os.environ.get("TRAJOPT_HULL_CACHE", "1") != "0"


def cache_dir() -> Path | None:
    """The directory of the entries (see the module docstring); ``None`` without a home."""
    root = os.environ.get("TRAJOPT_CACHE_DIR")
    if root:
        return Path(root) / "hulls"
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg:
        return Path(xdg) / "trajopt" / "hulls"
    try:
        return Path.home() / ".cache" / "trajopt" / "hulls"
    except (RuntimeError, KeyError, OSError):  # no HOME and no passwd entry (containers)
        return None


def _code_salt() -> bytes:
    """Everything an entry depends on besides the points (computed once per process)."""
    global _salt
    if _salt is None:
        import scipy  # the base package only (numba imports it too): its version

        h = hashlib.sha256(_LAYOUT)
        h.update(Path(_hull_mod.__file__).read_bytes())
        h.update(f"{MERGE_TOL_REL!r} {MIN_RELATIVE_WIDTH!r}".encode())
        h.update(f"numpy {np.__version__} scipy {scipy.__version__}".encode())
        _salt = h.digest()
    return _salt


def _key(points: np.ndarray) -> str:
    pts = np.ascontiguousarray(points, dtype=np.float64)
    h = hashlib.sha256(_code_salt())
    h.update(repr(pts.shape).encode())
    h.update(pts.tobytes())
    return h.hexdigest()


def _path(points: np.ndarray) -> Path | None:
    root = cache_dir()
    if root is None:
        return None
    k = _key(points)
    return root / k[:2] / f"{k}.f8"


def _closed(loops: tuple[np.ndarray, ...], n_vertices: int, d: int) -> bool:
    """Whether the loops close up: the faces tile a surface (3D), the edges one cycle (2D).

    3D: every directed edge ``a -> b`` of a loop occurs once, and ``b -> a``
    occurs in another loop (an oriented closed surface: faces on
    supporting planes that close up are the whole boundary of the hull; a
    dropped face would leave the half-space polytope open).  2D: the edges
    ``(a, b)`` chain into one cycle through every vertex.  Both: every vertex
    is a corner.
    """
    if not loops:
        return False
    if d == 2:
        succ = {int(lp[0]): int(lp[1]) for lp in loops if len(lp) == 2}
        if len(succ) != len(loops) or len(succ) != n_vertices:
            return False
        start = a = next(iter(succ))
        visited: set[int] = set()
        for _ in range(len(succ)):
            if a in visited or a not in succ:
                return False
            visited.add(a)
            a = succ[a]
        return a == start and len(visited) == n_vertices
    cat = np.concatenate(loops)
    lens = np.fromiter(map(len, loops), dtype=np.int64, count=len(loops))
    ends = np.cumsum(lens)
    nxt = np.arange(1, cat.size + 1)
    nxt[ends - 1] = ends - lens
    fwd = cat * n_vertices + cat[nxt]
    rev = cat[nxt] * n_vertices + cat
    fwd_sorted = np.sort(fwd)
    if np.any(fwd_sorted[1:] == fwd_sorted[:-1]) or np.any(cat == cat[nxt]):
        return False
    return bool(np.array_equal(fwd_sorted, np.sort(rev))) and np.unique(cat).size == n_vertices


def load(points: np.ndarray) -> HullFaces | None:
    """The cached faces of ``points`` (k, d), if an entry passes every check, else ``None``.

    Parameters
    ----------
    points : numpy.ndarray, shape (k, d)
        The polytope's raw points, m, as given to
        :func:`~trajopt.world.hull.convex_hull_faces`.

    Returns
    -------
    HullFaces or None
        ``None`` when the cache is off, the entry is missing, or it fails any
        check (see the module docstring).  Never raises.
    """
    if not enabled():
        return None
    try:
        pts = np.asarray(points, dtype=float)
        path = _path(pts)
        if path is None:
            return None
        faces = _decode(np.fromfile(path, dtype="<f8"), pts.shape[1])
        return faces if faces is not None and _verified(faces, pts) else None
    except Exception:  # an unreadable or malformed entry (any error) is a miss
        return None


def _decode(raw: np.ndarray, d: int) -> HullFaces | None:
    """The arrays of an entry file (see :func:`store`), or ``None`` if the layout is off."""
    if raw.size < 6 or raw[0] != _MAGIC or raw[1] != d:
        return None
    f, v, c, tol = raw[2], raw[3], raw[4], float(raw[5])
    if not all(x == int(x) and 0 <= x < 2**31 for x in (f, v, c)):
        return None
    f, v, c = int(f), int(v), int(c)
    sizes = [f * d, f, v * d, f, c]
    if raw.size != 6 + sum(sizes):
        return None
    parts = np.split(raw[6:], np.cumsum(sizes)[:-1])
    normals, offsets = parts[0].reshape(f, d), parts[1]
    vertices = parts[2].reshape(v, d)
    lens_f, cat_f = parts[3], parts[4]
    lens, cat = lens_f.astype(np.int64), cat_f.astype(np.int64)
    if not (np.array_equal(lens, lens_f) and np.array_equal(cat, cat_f)):
        return None
    if np.any(lens < 0) or int(lens.sum()) != c or (c and (cat.min() < 0 or cat.max() >= v)):
        return None
    if not (math.isfinite(tol) and tol >= 0.0) or f == 0:
        return None
    loops = tuple(np.split(cat, np.cumsum(lens)[:-1]))
    return HullFaces(normals.copy(), offsets.copy(), loops, vertices.copy(), tol)


def _verified(h: HullFaces, pts: np.ndarray) -> bool:
    """Whether ``h`` passes every check of the module docstring against ``pts``."""
    d = pts.shape[1]
    rows = {r.tobytes() for r in np.ascontiguousarray(pts)}
    if any(r.tobytes() not in rows for r in np.ascontiguousarray(h.vertices)):
        return False  # a corner that is not one of the points
    # the builder's tolerance, from the same points (its diameter is over qhull's vertices,
    # which may include points within tau of a kept corner: equal up to a relative 1e-6)
    mag = float(np.abs(pts).max())
    diam = _diameter(h.vertices - 0.5 * (pts.min(axis=0) + pts.max(axis=0)))
    tau = max(MERGE_TOL_REL * diam, ULP_FACTOR * _EPS * mag)
    if not abs(h.tol - tau) <= 1e-6 * tau:
        return False
    check_hull_faces(h, pts)  # raises HullSelfCheckError (a miss)
    slack = 64.0 * _EPS * max(mag, 1e-300)
    proj = pts @ h.normals.T  # (k, F)
    if np.any(h.offsets > proj.max(axis=0) + slack):
        return False  # a face above every point: not a support value
    width = float((h.offsets - proj.min(axis=0)).min())
    if not width >= max(MIN_RELATIVE_WIDTH * diam, WIDTH_OVER_TOL * tau):
        return False  # flat, or thinner than the flatness rule
    same = (h.normals @ h.normals.T > 1.0 - 1e-12) & (
        np.abs(h.offsets[:, None] - h.offsets[None, :]) <= 4.0 * tau + slack
    )
    np.fill_diagonal(same, False)
    if np.any(same):
        return False  # two faces on one plane (a double cover, an unmerged face)
    return _closed(h.loops, len(h.vertices), d)


def store(points: np.ndarray, faces: HullFaces) -> None:
    """Write ``faces`` as the entry of ``points``; any ``OSError`` is ignored (no cache).

    The file is one float64 array: ``[magic, d, F, V, C, tol]``, then the
    normals (F, d), the offsets (F,), the vertices (V, d), the loop lengths
    (F,) and the loops' corner indices (C,) (integers, exact in float64).
    """
    if not enabled():
        return
    try:
        path = _path(np.asarray(points, dtype=float))
    except Exception:  # e.g. no home directory: no cache
        return
    if path is None:
        return
    d = np.asarray(faces.vertices).shape[1]
    lens = np.fromiter(map(len, faces.loops), dtype=np.int64, count=len(faces.loops))
    cat = np.concatenate(faces.loops) if faces.loops else np.zeros(0, np.int64)
    raw = np.concatenate(
        [
            [_MAGIC, d, len(lens), len(faces.vertices), cat.size, float(faces.tol)],
            np.asarray(faces.normals, dtype=float).ravel(),
            np.asarray(faces.offsets, dtype=float).ravel(),
            np.asarray(faces.vertices, dtype=float).ravel(),
            lens.astype(float),
            cat.astype(float),
        ]
    ).astype("<f8")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".f8")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(raw.tobytes())
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError:
        return
