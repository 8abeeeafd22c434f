"""The smoothing problem: a pruned, collision-free polyline and the scene whose limits hold.

Kept apart from the solvers (qpsolvers' Problem / solve / Solution): a backend
reads a :class:`SmoothProblem` and returns a
:class:`~trajopt.smoothing.result.BackendOutput`; :func:`trajopt.smooth`
certifies what came back and builds the
:class:`~trajopt.smoothing.result.SmoothResult`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.core.errors import InvalidParameterError

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.world.scene import Scene

__all__ = ["SmoothProblem"]


@dataclass(frozen=True)
class SmoothProblem:
    """A path to smooth and the limits the curve must keep for every s.

    Attributes
    ----------
    waypoints : numpy.ndarray, shape (n, d), read-only
        The pruned polyline (m), ``n >= 2``, consecutive duplicates removed,
        first point the scene's start and last its goal.
    scene : Scene
        Workspace, obstacles, vehicle limits and margin.

    Notes
    -----
    The limits a smoother must respect, read from ``scene`` (``None`` = no limit):

    - clearance: signed distance to every obstacle surface minus the vehicle
      radius ``>= margin`` (:attr:`clearance`);
    - ``|pitch| <= max_pitch_deg`` (3D), the angle of the tangent above the
      horizontal plane;
    - curvature ``kappa <= 1 / min_turn_radius``;
    - ``max_turn_deg``, the heading change between successive control-polygon legs;
    - the workspace box and the altitude band.
    """

    waypoints: np.ndarray
    scene: Scene

    def __post_init__(self) -> None:
        w = np.array(self.waypoints, dtype=float, copy=True)
        if w.ndim != 2 or w.shape[1] != self.scene.dim:
            raise InvalidParameterError(
                f"smooth: path must have shape (n, {self.scene.dim}), got {w.shape}"
            )
        if not np.all(np.isfinite(w)):
            raise InvalidParameterError("smooth: path must be finite")
        if len(w) >= 2:
            keep = np.concatenate([[True], np.linalg.norm(np.diff(w, axis=0), axis=1) > 0.0])
            w = w[keep]
        if len(w) < 2:
            raise InvalidParameterError(
                f"smooth: path must have at least 2 distinct points, got {len(w)}"
            )
        w.setflags(write=False)
        object.__setattr__(self, "waypoints", w)

    @classmethod
    def from_path(cls, path: Any, scene: Scene) -> SmoothProblem:
        """From an array (n, d) or a :class:`~trajopt.core.path.Path`."""
        return cls(np.asarray(getattr(path, "waypoints", path), dtype=float), scene)

    @property
    def dim(self) -> int:
        """2 or 3."""
        return self.scene.dim

    @property
    def clearance(self) -> float:
        """Required distance from the curve to every obstacle surface (m): radius + margin."""
        return float(self.scene.vehicle.radius + self.scene.margin)

    @property
    def max_curvature(self) -> float:
        """``1 / min_turn_radius`` (1/m); ``inf`` without a limit."""
        r = self.scene.vehicle.min_turn_radius
        return math.inf if r is None else 1.0 / float(r)

    @property
    def max_pitch_rad(self) -> float | None:
        """The pitch limit in radians (3D only; ``None`` without a limit or in 2D)."""
        p = self.scene.vehicle.max_pitch_deg
        return None if p is None or self.dim == 2 else math.radians(float(p))

    @property
    def max_turn_rad(self) -> float | None:
        """The heading-change limit between control-polygon legs, radians (``None``: none)."""
        t = self.scene.vehicle.max_turn_deg
        return None if t is None else math.radians(float(t))

    @property
    def length(self) -> float:
        """Length of the polyline (m)."""
        return float(np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1).sum())
