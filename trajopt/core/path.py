"""Waypoint paths with provenance."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Path:
    """A polyline of waypoints plus where it came from.

    Attributes
    ----------
    waypoints : numpy.ndarray, shape (n, d)
        Positions in metres, first the start, last the goal.
    planner : str
        Registry name of the planner that produced it (``""`` if none).
    seed : int or None
        Seed the planner was run with.
    info : dict
        Free-form provenance (tree size, time, ...).
    """

    waypoints: np.ndarray
    planner: str = ""
    seed: int | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        w = np.array(self.waypoints, dtype=float)
        if w.ndim != 2 or w.shape[0] < 1 or w.shape[1] not in (2, 3):
            raise ValueError(f"waypoints must have shape (n, 2) or (n, 3), got {w.shape}")
        w.setflags(write=False)
        object.__setattr__(self, "waypoints", w)

    @property
    def dim(self) -> int:
        """Dimension d."""
        return int(self.waypoints.shape[1])

    def length(self) -> float:
        """Total Euclidean length in metres."""
        return polyline_length(self.waypoints)

    def __len__(self) -> int:
        return int(self.waypoints.shape[0])


def polyline_length(waypoints: np.ndarray) -> float:
    """Total Euclidean length (m) of a polyline, shape (n, d)."""
    w = np.asarray(waypoints, dtype=float)
    return float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())


def densify_polyline(waypoints: np.ndarray, spacing: float) -> np.ndarray:
    """Points along a polyline, consecutive ones at most ``spacing`` (m) apart.

    Every waypoint is kept; each segment is cut into equal pieces.

    Parameters
    ----------
    waypoints : numpy.ndarray, shape (n, d)
    spacing : float
        Largest distance between consecutive output points, > 0.

    Returns
    -------
    numpy.ndarray, shape (m, d), m >= n
    """
    w = np.asarray(waypoints, dtype=float)
    out = [w[:1]]
    for a, b in itertools.pairwise(w):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        s = np.linspace(0.0, 1.0, k + 1)[1:, None]
        out.append(a + s * (b - a))
    return np.concatenate(out)
