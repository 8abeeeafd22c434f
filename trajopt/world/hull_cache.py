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

Nothing loaded is trusted.  An entry is used only when it proves to be the
hull of exactly these points: its vertices are rows of the points (bit for
bit), and :func:`~trajopt.world.hull.check_hull_faces` passes against every
point (unit normals, strictly convex loops winding once, corners on their
planes within the construction's tolerance, every point inside every face):
a convex polytope spanned by a subset of the points and containing them all
is their hull.  Anything else (a missing, truncated, foreign or corrupted
file, another layout) is a miss, and the faces are built again.

Key: SHA-256 of the points' float64 bytes and shape, the default tolerances
(:data:`~trajopt.world.hull.MERGE_TOL_REL`,
:data:`~trajopt.world.hull.MIN_RELATIVE_WIDTH`), the source of
:mod:`trajopt.world.hull` and the numpy and scipy versions (qhull's
triangulation, hence the merged faces, may change with scipy).  A cached
entry is therefore bit for bit what the builder gives on this installation.

Location: ``$TRAJOPT_CACHE_DIR/hulls`` if set, else
``$XDG_CACHE_HOME/trajopt/hulls`` or ``~/.cache/trajopt/hulls``.
``TRAJOPT_HULL_CACHE=0`` turns the cache off.  Files are written atomically
(a temporary file renamed over the entry); a directory that cannot be
written (read-only home) is silently a cache that always misses.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from trajopt.world import hull as _hull_mod
from trajopt.world.hull import (
    MERGE_TOL_REL,
    MIN_RELATIVE_WIDTH,
    HullFaces,
    HullSelfCheckError,
    check_hull_faces,
)

__all__ = ["MAX_ENTRIES_PER_SCENE", "cache_dir", "enabled", "load", "store"]

#: A scene with more unbuilt polytopes than this is not cached (a 200,000-obstacle
#: file would write as many files; its batch build is fast on its own).
MAX_ENTRIES_PER_SCENE = 512

#: Layout version of an entry (bump when the stored arrays change).
_LAYOUT = b"hullfaces-1"

_salt: bytes | None = None


def enabled() -> bool:
    """Whether the cache is on (``TRAJOPT_HULL_CACHE`` is not ``0``)."""
    return os.environ.get("TRAJOPT_HULL_CACHE", "1") != "0"


def cache_dir() -> Path:
    """The directory of the entries (see the module docstring)."""
    root = os.environ.get("TRAJOPT_CACHE_DIR")
    if root:
        return Path(root) / "hulls"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "trajopt" / "hulls"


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


def _path(points: np.ndarray) -> Path:
    k = _key(points)
    return cache_dir() / k[:2] / f"{k}.npz"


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
    """The cached faces of ``points`` (k, d), verified as their hull, or ``None``.

    Parameters
    ----------
    points : numpy.ndarray, shape (k, d)
        The polytope's raw points, m, as given to
        :func:`~trajopt.world.hull.convex_hull_faces`.

    Returns
    -------
    HullFaces or None
        ``None`` when the cache is off, the entry is missing, or it fails any
        check (see the module docstring).
    """
    if not enabled():
        return None
    pts = np.asarray(points, dtype=float)
    try:
        with np.load(_path(pts), allow_pickle=False) as z:
            normals, offsets = z["normals"], z["offsets"]
            lens, cat = z["loop_lens"], z["loop_cat"]
            vertices, tol = z["vertices"], float(z["tol"])
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return None  # missing, truncated or not an entry: a miss
    d = pts.shape[1]
    if (
        normals.dtype != np.float64
        or normals.ndim != 2
        or normals.shape[1] != d
        or offsets.shape != (normals.shape[0],)
        or vertices.ndim != 2
        or vertices.shape[1] != d
        or lens.shape != (normals.shape[0],)
        or lens.dtype != np.int64
        or cat.dtype != np.int64
        or int(lens.sum()) != cat.size
        or np.any(lens < 0)
        or (cat.size and (cat.min() < 0 or cat.max() >= len(vertices)))
        or not np.isfinite(tol)
    ):
        return None
    rows = {r.tobytes() for r in np.ascontiguousarray(pts)}
    if any(v.tobytes() not in rows for v in np.ascontiguousarray(vertices)):
        return None  # a corner that is not one of the points
    loops = tuple(np.split(cat, np.cumsum(lens)[:-1])) if len(lens) else ()
    if not _closed(loops, len(vertices), d):
        return None
    faces = HullFaces(normals, offsets, loops, vertices, tol)
    try:
        check_hull_faces(faces, pts)
    except HullSelfCheckError:
        return None
    return faces


def store(points: np.ndarray, faces: HullFaces) -> None:
    """Write ``faces`` as the entry of ``points``; any ``OSError`` is ignored (no cache)."""
    if not enabled():
        return
    path = _path(np.asarray(points, dtype=float))
    lens = np.fromiter(map(len, faces.loops), dtype=np.int64, count=len(faces.loops))
    cat = np.concatenate(faces.loops).astype(np.int64) if faces.loops else np.zeros(0, np.int64)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(
                    f,
                    normals=np.asarray(faces.normals, dtype=np.float64),
                    offsets=np.asarray(faces.offsets, dtype=np.float64),
                    loop_lens=lens,
                    loop_cat=cat,
                    vertices=np.asarray(faces.vertices, dtype=np.float64),
                    tol=np.float64(faces.tol),
                )
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError:
        return
