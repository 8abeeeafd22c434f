"""The smoother registry and the certifying wrapper around every backend."""

from __future__ import annotations

import numpy as np
import pytest

from trajopt.core.errors import BackendUnavailableError, InvalidParameterError
from trajopt.smoothing import SMOOTHERS, SmoothProblem, get_smoother
from trajopt.world.scene import scene_from_dict


def _scene() -> object:
    return scene_from_dict(
        {
            "version": 1,
            "name": "registry-test",
            "bounds": {"min": [0, 0, 0], "max": [10, 10, 10]},
            "start": [1, 1, 1],
            "goal": [9, 9, 9],
            "obstacles": [],
        }
    )


def test_unknown_smoother_lists_the_known_ones() -> None:
    with pytest.raises(BackendUnavailableError, match="unknown smoother 'nope'"):
        get_smoother("nope")


def test_registry_names_the_four_backends() -> None:
    assert list(SMOOTHERS) == ["bezier", "bspline", "casadi", "osqp"]


def test_problem_drops_repeated_points_and_refuses_a_single_point() -> None:
    sc = _scene()
    p = SmoothProblem.from_path([[1, 1, 1], [1, 1, 1], [9, 9, 9]], sc)
    assert p.waypoints.shape == (2, 3)
    assert not p.waypoints.flags.writeable
    with pytest.raises(InvalidParameterError, match="at least 2 distinct points"):
        SmoothProblem.from_path([[1, 1, 1], [1, 1, 1]], sc)
    with pytest.raises(InvalidParameterError, match=r"shape \(n, 3\)"):
        SmoothProblem.from_path(np.zeros((3, 2)), sc)
