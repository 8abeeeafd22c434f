"""Exact collision and distance queries for a vehicle sphere among obstacles.

:class:`CollisionChecker` answers, for a sphere of radius ``R`` (vehicle
radius plus margin) among the obstacles of :mod:`trajopt.world.obstacles`:

* ``is_free(points, t)`` -- signed distance ``>= R`` to every obstacle, inside
  the closed workspace bounds and strictly inside the altitude band;
* ``distance(points, t, gradient)`` -- exact signed distance to the nearest
  obstacle surface (negative inside) and its unit (sub)gradient;
* ``segment_free(a, b, t0, t1)`` / ``first_hit(a, b, t0, t1)`` -- the exact
  swept-sphere test of a straight segment, with time running linearly from
  ``t0`` at ``a`` to ``t1`` at ``b`` (moving obstacles are tested in
  space-time).

Everything runs in compiled kernels (:mod:`trajopt.world.kernels`, loaded on
first construction so that importing this module stays cheap) behind a
uniform-grid broad phase; the narrow phase is exact for every kind (closed
forms for balls, boxes and cylinders, face/edge enumeration for polytopes).
Exactness is up to floating-point rounding of the distance itself; where a
segment's minimum distance is within a few ulps of ``R`` the answer is
"not free" (conservative).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.core.errors import InvalidParameterError
from trajopt.world.obstacles import PackedObstacles

if TYPE_CHECKING:  # pragma: no cover
    from types import ModuleType

__all__ = ["CollisionChecker", "Hit"]

_NO_HIT = -2


def _kernels() -> ModuleType:
    return importlib.import_module("trajopt.world.kernels")


def _writable(a: np.ndarray) -> np.ndarray:
    """``a`` as a C-contiguous, writable float64 array (a copy only when needed).

    numba compiles one specialisation per argument type, and read-only or
    non-contiguous arrays are other types: normalising here keeps every
    kernel at one specialisation whatever the caller passes.
    """
    if a.flags.c_contiguous and a.flags.writeable and a.dtype == np.float64:
        return a
    return np.array(a, dtype=np.float64, order="C")


@dataclass(frozen=True)
class Hit:
    """First collision along a segment.

    Attributes
    ----------
    s : float
        Segment parameter in [0, 1] of the first collision: the swept sphere
        at ``a + s (b - a)`` collides, and within a few ulps of ``s`` below it
        does not.  (In the near-tangent case that :meth:`CollisionChecker.segment_free`
        conservatively reports as not free, ``s`` is where the distance is
        within rounding of ``R``.)
    point : numpy.ndarray, shape (d,)
        ``a + s (b - a)``, m.
    obstacle : int
        Index of the obstacle hit (into the packed obstacles, i.e. the scene's
        obstacle list), or ``-1`` when the first violation is leaving the
        workspace bounds or the altitude band.
    time : float
        ``t0 + s (t1 - t0)``, s (0 for a static query).
    """

    s: float
    point: np.ndarray
    obstacle: int
    time: float


class CollisionChecker:
    """Exact, compiled collision checker for a sphere of radius ``R``.

    Parameters
    ----------
    packed : PackedObstacles
        Obstacles in the packed form of :func:`trajopt.world.obstacles.pack_obstacles`
        (2D or 3D).
    radius : float, default 0
        Radius ``R`` >= 0 of the checked sphere, m (vehicle radius plus
        margin; :meth:`from_scene` uses ``scene.inflation``).
    bounds : (array_like (d,), array_like (d,)) or None
        Closed workspace box ``(min, max)``, m; ``None`` = unbounded.
    altitude : (float, float) or None
        Open altitude band ``H_min < z < H_max``, m (3D only).

    Raises
    ------
    InvalidParameterError
        (a ``ValueError``) naming the argument for a wrong type, shape or
        value.

    Notes
    -----
    The broad phase is a uniform grid over the static obstacles' boxes
    inflated by ``R``, with about four cells per obstacle (see
    :mod:`trajopt.world.kernels` for the rule); moving obstacles are tested
    brute force.  A point query inspects one cell, so its cost depends on the
    local obstacle density, not on the number of obstacles.

    Examples
    --------
    >>> from trajopt.world.obstacles import Sphere, pack_obstacles
    >>> cc = CollisionChecker(pack_obstacles([Sphere([0, 0, 0], 1.0)], 3), radius=0.5)
    >>> cc.is_free([[2.0, 0, 0], [1.2, 0, 0]]).tolist()
    [True, False]
    """

    def __init__(
        self,
        packed: PackedObstacles,
        radius: float = 0.0,
        bounds: tuple[Any, Any] | None = None,
        altitude: tuple[float, float] | None = None,
    ) -> None:
        if not isinstance(packed, PackedObstacles):
            raise InvalidParameterError(
                f"packed: expected a PackedObstacles, got {type(packed).__name__}"
            )
        dim = packed.dim
        if dim not in (2, 3):
            raise InvalidParameterError(f"packed: dimension must be 2 or 3, got {dim}")
        try:
            r = float(radius)
        except (TypeError, ValueError):
            raise InvalidParameterError(f"radius: expected a number, got {radius!r}") from None
        if not np.isfinite(r) or r < 0.0:
            raise InvalidParameterError(f"radius: must be finite and >= 0, got {radius!r}")
        bmin = bmax = None
        if bounds is not None:
            try:
                lo, hi = bounds
            except (TypeError, ValueError):
                raise InvalidParameterError(
                    "bounds: expected a pair (min, max) of arrays of shape "
                    f"({dim},), got {bounds!r}"
                ) from None
            bmin = np.asarray(lo, dtype=float)
            bmax = np.asarray(hi, dtype=float)
            if bmin.shape != (dim,) or bmax.shape != (dim,):
                raise InvalidParameterError(
                    f"bounds: min and max must have shape ({dim},), got {bmin.shape} and {bmax.shape}"
                )
            if not (np.all(np.isfinite(bmin)) and np.all(np.isfinite(bmax))):
                raise InvalidParameterError("bounds: must be finite")
            if not np.all(bmin < bmax):
                raise InvalidParameterError(
                    f"bounds: min < max required per axis, got {bmin.tolist()} and {bmax.tolist()}"
                )
        alt: tuple[float, float] | None = None
        if altitude is not None:
            if dim != 3:
                raise InvalidParameterError("altitude: only allowed in 3D")
            try:
                h0, h1 = (float(x) for x in altitude)
            except (TypeError, ValueError):
                raise InvalidParameterError(
                    f"altitude: expected a pair (H_min, H_max), got {altitude!r}"
                ) from None
            if not (np.isfinite(h0) and np.isfinite(h1) and h0 < h1):
                raise InvalidParameterError(
                    f"altitude: need finite H_min < H_max, got {altitude!r}"
                )
            alt = (h0, h1)
        self._packed = packed
        self._radius = r
        self._dim = dim
        self._bounds = None if bmin is None else (bmin.copy(), bmax.copy())
        self._altitude = alt
        self._k = _kernels()
        self._data, self._info = self._k.build_data(packed, r, bmin, bmax, alt)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_scene(cls, scene: Any, radius: float | None = None) -> CollisionChecker:
        """Checker for a :class:`~trajopt.world.scene.Scene`.

        Parameters
        ----------
        scene : Scene
            Uses ``scene.packed()``, ``scene.inflation``, ``scene.bounds_min``,
            ``scene.bounds_max`` and ``scene.altitude``.
        radius : float, optional
            Checker radius ``R``, m; defaults to ``scene.inflation``
            (vehicle radius plus margin).
        """
        r = scene.inflation if radius is None else radius
        return cls(
            scene.packed(),
            radius=r,
            bounds=(scene.bounds_min, scene.bounds_max),
            altitude=scene.altitude,
        )

    # ------------------------------------------------------------------ properties
    @property
    def data(self) -> tuple[Any, ...]:
        """Opaque tuple for the numba kernels of :mod:`trajopt.world.kernels`."""
        return self._data  # type: ignore[no-any-return]

    @property
    def radius(self) -> float:
        """Checker radius ``R``, m."""
        return self._radius

    @property
    def dim(self) -> int:
        """Dimension d (2 or 3)."""
        return self._dim

    @property
    def packed(self) -> PackedObstacles:
        """The packed obstacles."""
        return self._packed

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Workspace box ``(min, max)`` or ``None``."""
        return self._bounds

    @property
    def altitude(self) -> tuple[float, float] | None:
        """Altitude band ``(H_min, H_max)`` or ``None``."""
        return self._altitude

    @property
    def grid_info(self) -> dict[str, Any]:
        """Broad-phase statistics: ``cell_size`` (m), ``shape``, ``items``, ``static``, ``moving``."""
        return dict(self._info)

    @property
    def nbytes(self) -> int:
        """Memory held by the packed obstacles and the kernel arrays, bytes (shared arrays once)."""
        seen: dict[int, int] = {}

        def add(a: Any) -> None:
            if isinstance(a, np.ndarray):
                base = a
                while isinstance(base.base, np.ndarray):
                    base = base.base
                seen[id(base)] = base.nbytes

        for a in self._packed:
            add(a)
        for a in self._data:
            add(a)
        return int(sum(seen.values()))

    # ------------------------------------------------------------------ input handling
    def _points(self, x: Any, name: str) -> tuple[np.ndarray, bool]:
        a = np.asarray(x, dtype=float)
        d = self._dim
        if a.ndim == 1 and a.shape == (d,):
            single = True
            a = a.reshape(1, d)
        elif a.ndim == 2 and a.shape[1] == d:
            single = False
        else:
            raise InvalidParameterError(
                f"{name}: expected shape ({d},) or (n, {d}), got {np.shape(x)}"
            )
        if not np.all(np.isfinite(a)):
            raise InvalidParameterError(f"{name}: must be finite")
        return _writable(a), single

    @staticmethod
    def _times(t: Any, n: int, name: str) -> np.ndarray:
        if t is None:
            return np.zeros(n)
        a = np.asarray(t, dtype=float)
        if a.ndim == 0:
            a = np.full(n, float(a))
        elif a.shape != (n,):
            raise InvalidParameterError(
                f"{name}: expected None, a scalar or shape ({n},), got shape {a.shape}"
            )
        if not np.all(np.isfinite(a)):
            raise InvalidParameterError(f"{name}: must be finite")
        return _writable(a)

    def _segments(
        self, a: Any, b: Any, t0: Any, t1: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
        A, single_a = self._points(a, "a")
        B, single_b = self._points(b, "b")
        if A.shape != B.shape:
            raise InvalidParameterError(
                f"a, b: shapes must match, got {np.shape(a)} and {np.shape(b)}"
            )
        if (t0 is None) != (t1 is None):
            raise InvalidParameterError("t0, t1: give both times or neither")
        n = A.shape[0]
        return A, B, self._times(t0, n, "t0"), self._times(t1, n, "t1"), single_a and single_b

    # ------------------------------------------------------------------ queries
    def is_free(self, points: Any, t: Any = None) -> Any:
        """Is the sphere of radius ``R`` centred at each point free?

        Free: signed distance to every obstacle ``>= R`` (touching is free),
        the centre inside the closed bounds and strictly inside the altitude
        band.  Exact.

        Parameters
        ----------
        points : array_like, shape (d,) or (n, d)
            Sphere centres, m.
        t : None, float or array_like (n,)
            Times, s; ``None`` = 0 (moving obstacles at their initial place).

        Returns
        -------
        bool or numpy.ndarray of bool, shape (n,)
        """
        P, single = self._points(points, "points")
        T = self._times(t, P.shape[0], "t")
        out = self._k.is_free_batch(self._data, P, T, False)
        return bool(out[0]) if single else out

    def distance(self, points: Any, t: Any = None, gradient: bool = False) -> Any:
        """Exact signed distance to the nearest obstacle surface.

        Parameters
        ----------
        points : array_like, shape (d,) or (n, d)
            Query points, m.
        t : None, float or array_like (n,)
            Times, s.
        gradient : bool
            Also return the unit (sub)gradient.

        Returns
        -------
        dist : float or numpy.ndarray, shape (n,)
            Signed distance, m (negative inside; ``+inf`` without obstacles).
            Not reduced by ``R`` (see :meth:`clearance`).
        grad : numpy.ndarray, shape (d,) or (n, d)
            Only with ``gradient=True``: unit vector of steepest ascent of the
            nearest obstacle's signed distance (a subgradient at kinks; zero
            without obstacles).
        """
        P, single = self._points(points, "points")
        T = self._times(t, P.shape[0], "t")
        G = np.zeros_like(P)
        D = self._k.distance_batch(self._data, P, T, G, False)
        if single:
            return (float(D[0]), G[0]) if gradient else float(D[0])
        return (D, G) if gradient else D

    def clearance(self, points: Any, t: Any = None) -> Any:
        """Signed distance minus ``R``, m (``>= 0`` means no obstacle contact)."""
        d = self.distance(points, t)
        return d - self._radius

    def obstacles_near(
        self, point: Any, r: float, t: float | None = None, max_count: int | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Obstacles whose signed distance from ``point`` is ``< r``.

        Parameters
        ----------
        point : array_like, shape (d,)
        r : float
            Threshold on the raw signed distance, m.
        t : float, optional
            Time, s.
        max_count : int, optional
            At most this many are returned (default: all).

        Returns
        -------
        idx : numpy.ndarray of int, shape (k,)
        dist : numpy.ndarray, shape (k,)
        grad : numpy.ndarray, shape (k, d)
        """
        P, single = self._points(point, "point")
        if not single:
            raise InvalidParameterError(
                f"point: expected shape ({self._dim},), got {np.shape(point)}"
            )
        rr = float(r)
        if not np.isfinite(rr):
            raise InvalidParameterError(f"r: must be finite, got {r!r}")
        T = self._times(t, 1, "t")
        cap = self._packed.n if max_count is None else int(max_count)
        if cap < 0:
            raise InvalidParameterError(f"max_count: must be >= 0, got {max_count!r}")
        idx, dist, grad = self._k.obstacles_near_batch(
            self._data, P[0], float(T[0]), rr, cap, False
        )
        return idx, dist, grad

    def segment_free(self, a: Any, b: Any, t0: Any = None, t1: Any = None) -> Any:
        """Exact swept-sphere test of the segment(s) ``a -> b``.

        True when no point of the sphere of radius ``R`` swept from ``a`` to
        ``b`` enters an obstacle -- at time ``t0 + s (t1 - t0)`` at
        ``a + s (b - a)`` -- and both endpoints satisfy the bounds and the
        altitude band (convex, so the whole segment does).  Never True when
        some point of the swept sphere enters an obstacle; a minimum distance
        within a few ulps of ``R`` counts as not free.

        Parameters
        ----------
        a, b : array_like, shape (d,) or (n, d)
            Endpoints, m.
        t0, t1 : None, float or array_like (n,)
            Times at ``a`` and ``b``, s; both or neither (``None`` = 0).

        Returns
        -------
        bool or numpy.ndarray of bool, shape (n,)
        """
        A, B, T0, T1, single = self._segments(a, b, t0, t1)
        out = self._k.segment_free_batch(self._data, A, B, T0, T1, False)
        return bool(out[0]) if single else out

    def first_hit(self, a: Any, b: Any, t0: Any = None, t1: Any = None) -> Any:
        """First collision along the segment(s) ``a -> b``.

        Parameters
        ----------
        a, b : array_like, shape (d,) or (n, d)
        t0, t1 : None, float or array_like (n,)

        Returns
        -------
        Hit or None
            ``None`` when :meth:`segment_free` is True; for batch input a
            list of them.  ``Hit.s`` is within a few ulps of the smallest
            colliding parameter (all obstacles convex: the distance to each
            is convex along the segment, so its crossing of ``R`` is single
            and is bisected).
        """
        A, B, T0, T1, single = self._segments(a, b, t0, t1)
        S, I = self._k.first_hit_batch(self._data, A, B, T0, T1, False)
        hits: list[Hit | None] = []
        for k in range(A.shape[0]):
            if I[k] == _NO_HIT:
                hits.append(None)
                continue
            s = float(S[k])
            hits.append(
                Hit(
                    s=s,
                    point=A[k] + s * (B[k] - A[k]),
                    obstacle=int(I[k]),
                    time=float(T0[k] + s * (T1[k] - T0[k])),
                )
            )
        return hits[0] if single else hits

    def __repr__(self) -> str:
        i = self._info
        return (
            f"CollisionChecker(dim={self._dim}, obstacles={self._packed.n} "
            f"(static {i['static']}, moving {i['moving']}), radius={self._radius:g}, "
            f"grid={i['shape']} cells of {i['cell_size']:.4g} m)"
        )
