"""Greedy pruning (paper 000 §2.2): invariants first (hypothesis), then worked examples."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from sampling.pruning import prune
from trajopt.core.errors import InvalidParameterError
from trajopt.core.path import Path
from trajopt.world.reference import min_signed_distance
from trajopt.world.scene import Scene, scene_from_dict


def checker_of(scene: Scene):
    from trajopt.world.collision import CollisionChecker

    return CollisionChecker.from_scene(scene)


def length(w: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())


def times_of(w: np.ndarray, speed: float) -> np.ndarray:
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(w, axis=0), axis=1))])
    return cum / speed if np.isfinite(speed) else np.zeros_like(cum)


def dense(w: np.ndarray, t: np.ndarray, ds: float) -> tuple[np.ndarray, np.ndarray]:
    pts, ts = [w[:1]], [t[:1]]
    for a, b, ta, tb in zip(w[:-1], w[1:], t[:-1], t[1:], strict=True):
        k = max(2, int(np.ceil(np.linalg.norm(b - a) / ds)) + 1)
        s = np.linspace(0, 1, k)[1:]
        pts.append(a + s[:, None] * (b - a))
        ts.append(ta + s * (tb - ta))
    return np.concatenate(pts), np.concatenate(ts)


def all_segments_free(checker, w: np.ndarray, speed: float) -> bool:
    t = times_of(w, speed)
    return all(checker.segment_free(w[i], w[i + 1], t[i], t[i + 1]) for i in range(len(w) - 1))


def assert_pruned_ok(scene: Scene, checker, w: np.ndarray, out: np.ndarray, speed: float) -> None:
    assert out.shape[1] == w.shape[1] and 2 <= len(out) <= len(w)
    np.testing.assert_array_equal(out[0], w[0])
    np.testing.assert_array_equal(out[-1], w[-1])
    # a subsequence of the input, in order
    k = 0
    for p in out:
        while k < len(w) and not np.array_equal(w[k], p):
            k += 1
        assert k < len(w), "not a subsequence of the input"
        k += 1
    assert length(out) <= length(w) + 1e-9
    assert all_segments_free(checker, out, speed)
    if scene.obstacles:
        pts, ts = dense(out, times_of(out, speed), 0.02)
        vals, _ = min_signed_distance(scene.obstacles, pts, ts)
        assert vals.min() >= scene.inflation - 1e-9


def scene_around(
    w: np.ndarray,
    discs: list[tuple[float, ...]],
    hi: float,
    speed: float | None,
    inflation: float = 0.5,
) -> Scene:
    """A scene with the discs/balls that keep clear of the polyline ``w`` at t = 0."""
    dim = w.shape[1]
    kind = "circle" if dim == 2 else "sphere"
    obs = []
    for disc in discs:
        c = np.array(disc[:dim])
        r = float(disc[dim])
        v = np.array(disc[dim + 1 : 2 * dim + 1]) if speed is not None else None
        body = {"center": c.tolist(), "radius": r}
        if v is not None:
            body["velocity"] = v.tolist()
        obs.append({kind: body})
    doc = {
        "version": 1,
        "name": "prune-prop",
        "bounds": {"min": [0.0] * dim, "max": [hi] * dim},
        "start": w[0].tolist(),
        "goal": w[-1].tolist(),
        "vehicle": {"radius": inflation, **({"cruise_speed": speed} if speed else {})},
        "obstacles": obs,
    }
    return scene_from_dict(doc)


coord = st.floats(1.0, 29.0, allow_nan=False)


def polyline(dim: int):
    return st.lists(st.tuples(*([coord] * dim)), min_size=2, max_size=12).map(
        lambda pts: np.array(pts, dtype=float)
    )


def discs(dim: int, moving: bool):
    fields = [st.floats(0.0, 30.0)] * dim + [st.floats(0.5, 5.0)]
    if moving:
        fields += [st.floats(-2.0, 2.0)] * dim
    return st.lists(st.tuples(*fields), min_size=0, max_size=12)


def _keep_clear(w: np.ndarray, ds: list[tuple[float, ...]], dim: int, inflation: float) -> list:
    """Drop the discs whose inflated disc touches the polyline at t = 0."""
    pts, _ = dense(w, np.zeros(len(w)), 0.05)
    kept = []
    for disc in ds:
        c, r = np.array(disc[:dim]), disc[dim]
        if np.min(np.linalg.norm(pts - c, axis=1)) > r + inflation + 0.2:
            kept.append(disc)
    return kept


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dim=st.sampled_from([2, 3]), data=st.data(), mode=st.sampled_from(["furthest", "paper"]))
def test_prune_property_static(dim: int, data, mode: str) -> None:
    w = data.draw(polyline(dim))
    assume(np.all(np.linalg.norm(np.diff(w, axis=0), axis=1) > 1e-6))
    kept = _keep_clear(w, data.draw(discs(dim, False)), dim, 0.5)
    scene = scene_around(w, kept, 30.0, None)
    checker = checker_of(scene)
    assume(all_segments_free(checker, w, np.inf))
    out = prune(w, checker, mode=mode)
    assert_pruned_ok(scene, checker, w, out, np.inf)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), mode=st.sampled_from(["furthest", "paper"]))
def test_prune_property_moving(data, mode: str) -> None:
    dim = 2
    speed = 4.0
    w = data.draw(polyline(dim))
    assume(np.all(np.linalg.norm(np.diff(w, axis=0), axis=1) > 1e-6))
    kept = _keep_clear(w, data.draw(discs(dim, True)), dim, 0.5)
    scene = scene_around(w, kept, 30.0, speed)
    checker = checker_of(scene)
    assume(all_segments_free(checker, w, speed))
    out = prune(w, checker, t0=0.0, speed=speed, mode=mode)
    assert_pruned_ok(scene, checker, w, out, speed)


# --------------------------------------------------------------------------- worked examples


def open_scene(dim: int = 2) -> Scene:
    return scene_from_dict(
        {
            "version": 1,
            "name": "open",
            "bounds": {"min": [0.0] * dim, "max": [10.0] * dim},
            "start": [0.5] * dim,
            "goal": [9.5] * dim,
            "obstacles": [],
        }
    )


def test_zigzag_in_free_space_becomes_one_segment() -> None:
    scene = open_scene()
    w = np.array([[0.5, 0.5], [3, 1], [2, 5], [6, 4], [5, 9], [9.5, 9.5]])
    for mode in ("furthest", "paper"):
        out = prune(w, checker_of(scene), mode=mode)
        np.testing.assert_array_equal(out, w[[0, -1]])


def test_paper_and_furthest_differ_when_visibility_is_not_monotone() -> None:
    # w0 -> w2 and w1 -> w3 cross the disc at (5, 5); w0 -> w3 is free.
    scene = scene_from_dict(
        {
            "version": 1,
            "name": "nonmonotone",
            "bounds": {"min": [-1, -1], "max": [11, 11]},
            "start": [0, 0],
            "goal": [10, 0],
            "obstacles": [{"circle": {"center": [5, 5], "radius": 1.0}}],
        }
    )
    checker = checker_of(scene)
    w = np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0], [10.0, 0.0]])
    np.testing.assert_array_equal(prune(w, checker, mode="furthest"), w[[0, 3]])
    np.testing.assert_array_equal(prune(w, checker, mode="paper"), w)


def test_keeps_necessary_corner() -> None:
    scene = scene_from_dict(
        {
            "version": 1,
            "name": "corner",
            "bounds": {"min": [0, 0], "max": [10, 10]},
            "start": [1, 1],
            "goal": [9, 9],
            "obstacles": [{"rectangle": {"center": [5, 5], "size": [4, 4]}}],
        }
    )
    checker = checker_of(scene)
    w = np.array([[1, 1], [2, 1], [5, 1], [8, 1], [9, 1], [9, 5], [9, 9]], dtype=float)
    out = prune(w, checker)
    np.testing.assert_array_equal(out, w[[0, 4, 6]])


def test_accepts_path_and_short_inputs() -> None:
    scene = open_scene(3)
    checker = checker_of(scene)
    w = np.array([[1.0, 1, 1], [5, 5, 2], [9, 9, 9]])
    out = prune(Path(w), checker)
    np.testing.assert_array_equal(out, w[[0, 2]])
    np.testing.assert_array_equal(prune(w[:2], checker), w[:2])
    np.testing.assert_array_equal(prune(w[:1], checker), w[:1])


def test_rejects_a_blocked_input_and_bad_arguments() -> None:
    scene = scene_from_dict(
        {
            "version": 1,
            "name": "blocked",
            "bounds": {"min": [0, 0], "max": [10, 10]},
            "start": [1, 5],
            "goal": [9, 5],
            "obstacles": [{"circle": {"center": [5, 5], "radius": 1.0}}],
        }
    )
    checker = checker_of(scene)
    with pytest.raises(InvalidParameterError, match="segment 0 -> 1"):
        prune(np.array([[1.0, 5.0], [9.0, 5.0]]), checker)
    with pytest.raises(InvalidParameterError, match="waypoint 1"):
        prune(np.array([[1.0, 5.0], [5.0, 5.0], [9.0, 5.0]]), checker)
    with pytest.raises(InvalidParameterError, match="waypoint 1"):
        prune(np.array([[1.0, 5.0], [1.0, 50.0]]), checker)  # out of bounds
    good = np.array([[1.0, 5.0], [1.0, 9.0], [9.0, 9.0], [9.0, 5.0]])
    with pytest.raises(InvalidParameterError, match="mode"):
        prune(good, checker, mode="best")
    with pytest.raises(InvalidParameterError, match="speed"):
        prune(good, checker, speed=0.0)
    with pytest.raises(InvalidParameterError, match="shape"):
        prune(good[:, :1], checker)
    with pytest.raises(InvalidParameterError, match="finite"):
        prune(np.array([[1.0, 5.0], [np.nan, 9.0]]), checker)


def test_moving_shortcut_rejected_when_it_makes_the_rest_too_early() -> None:
    """A shortcut that is free itself but brings the vehicle early into a moving disc's way.

    Path A(0,0) B(0,10) C(10,10) D(10,0) E(20,0) at 1 m/s.  Static discs block
    A->D, A->E (at (5, 0)) and C->E (at (15, 5)).  The shortcut A->C is free,
    but it reaches C at 14.1 s instead of 20 s, and a disc moving in +x passes
    (10, 5) at 19.1 s -- exactly when the pruned path would fly C->D.
    """
    speed = 1.0
    scene = scene_from_dict(
        {
            "version": 1,
            "name": "moving-prune",
            "bounds": {"min": [-2, -2], "max": [22, 12]},
            "start": [0, 0],
            "goal": [20, 0],
            "vehicle": {"radius": 0.3, "cruise_speed": speed},
            "obstacles": [
                {"circle": {"center": [5, 0], "radius": 1.5}},
                {"circle": {"center": [15, 5], "radius": 1.5}},
                {"circle": {"center": [-9.1, 5], "radius": 1.0, "velocity": [1.0, 0.0]}},
            ],
        }
    )
    checker = checker_of(scene)
    w = np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0], [10.0, 0.0], [20.0, 0.0]])
    assert all_segments_free(checker, w, speed)
    # ignoring the time shift (the naive greedy) gives A C D E, unsafe in time
    from sampling.pruning import _prune_nb

    naive = w[_prune_nb(checker.data, w, 0.0, speed, False, True, np.zeros(1, np.int64))]
    np.testing.assert_array_equal(naive, w[[0, 2, 3, 4]])
    assert not all_segments_free(checker, naive, speed)
    for mode in ("furthest", "paper"):
        out = prune(w, checker, speed=speed, mode=mode)
        assert_pruned_ok(scene, checker, w, out, speed)
        assert not np.array_equal(out, naive)
    # with an infinite speed every time is 0 and the disc is far away: A C D E is fine
    out = prune(w, checker, speed=np.inf)
    np.testing.assert_array_equal(out, w[[0, 2, 3, 4]])


def test_speed_is_required_when_obstacles_move() -> None:
    from trajopt.world.collision import CollisionChecker
    from trajopt.world.scene import scene_from_dict

    scene = scene_from_dict(
        {
            "version": 1,
            "name": "movers",
            "bounds": {"min": [0, 0], "max": [10, 10]},
            "start": [1, 1],
            "goal": [9, 9],
            "vehicle": {"cruise_speed": 1.0},
            "obstacles": [{"circle": {"center": [5, 1], "radius": 0.5, "velocity": [0, 1]}}],
        }
    )
    checker = CollisionChecker.from_scene(scene)
    w = np.array([[1.0, 1.0], [1.0, 9.0], [9.0, 9.0]])
    with pytest.raises(InvalidParameterError, match=r"prune\.speed: required when obstacles move"):
        prune(w, checker)
