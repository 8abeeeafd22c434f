"""The certificate's own broad phase: the same answers as brute force, moving obstacles included."""

from __future__ import annotations

import math
from typing import Any
from unittest import mock

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import trajopt.world.reference_index as ri
from trajopt.certificate import certify
from trajopt.core.curve import BSplineCurve
from trajopt.core.trajectory import SampledTrajectory
from trajopt.world.obstacles import (
    Box,
    Circle,
    Cylinder,
    Polygon,
    Polyhedron,
    Rectangle,
    Sphere,
)
from trajopt.world.reference import min_signed_distance, signed_distance
from trajopt.world.reference_index import ReferenceIndex, bounding_balls
from trajopt.world.scene import Scene, Vehicle

KINDS_3D = ["sphere", "box", "cylinder", "polyhedron"]


def obstacle(kind: str, rng: np.random.Generator, dim: int, vel: Any) -> Any:
    c = rng.uniform(0, 1000, dim)
    size = float(rng.uniform(2, 60))
    if dim == 2:
        if kind == "sphere":
            return Circle(c, size, velocity=vel)
        if kind == "box":
            return Rectangle(c, rng.uniform(2, 120, 2), angle_deg=rng.uniform(0, 90), velocity=vel)
        return Polygon(c + rng.uniform(-size, size, (6, 2)), velocity=vel)
    if kind == "sphere":
        return Sphere(c, size, velocity=vel)
    if kind == "box":
        return Box(c, rng.uniform(2, 120, 3), rng.uniform(0, 90, 3), velocity=vel)
    if kind == "cylinder":
        return Cylinder(c[:2], size, [c[2] - size, c[2] + size], velocity=vel)
    return Polyhedron(c + rng.uniform(-size, size, (8, 3)), velocity=vel)


def field(seed: int, dim: int, n: int, moving: float) -> list[Any]:
    """``n`` obstacles of mixed kinds (radii 2 .. 60 m), a fraction ``moving`` of them moving."""
    rng = np.random.default_rng(seed)
    kinds = KINDS_3D if dim == 3 else ["sphere", "box", "polygon"]
    out = []
    for _ in range(n):
        vel = rng.normal(0, 8, dim) if rng.random() < moving else None
        out.append(obstacle(str(rng.choice(kinds)), rng, dim, vel))
    return out


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([2, 3]), st.integers(1, 120), st.floats(0, 1))
def test_bounding_balls_contain_their_obstacles(seed: int, dim: int, n: int, moving: float) -> None:
    obs = field(seed, dim, n, moving)
    centers, radii, vel = bounding_balls(obs)
    rng = np.random.default_rng(seed)
    for j, ob in enumerate(obs):
        # points on the obstacle's boundary or inside it: phi <= 0 -> within the ball
        lo, hi = ob.aabb(0.0)
        q = rng.uniform(lo, hi, (400, dim))
        inside = signed_distance(ob, q, 0.0) <= 0.0
        assert np.all(np.linalg.norm(q[inside] - centers[j], axis=1) <= radii[j])
        assert np.array_equal(vel[j], np.zeros(dim) if ob.velocity is None else ob.velocity)


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from([2, 3]),
    st.integers(1, 150),
    st.floats(0, 1),
    st.booleans(),
)
def test_nearest_capped_and_global_min_equal_brute_force(
    seed: int, dim: int, n: int, moving: float, timed: bool
) -> None:
    obs = field(seed, dim, n, moving)
    rng = np.random.default_rng(seed + 1)
    pts = rng.uniform(-100, 1100, (300, dim))
    times = rng.uniform(0, 60, 300) if timed else None
    index = ReferenceIndex(obs)
    brute, which = min_signed_distance(obs, pts, 0.0 if times is None else times)
    # the same formulas on fewer points at a time: equal up to the rounding of a matrix product
    close = 1e-12 * (1.0 + np.abs(brute))
    values, nearest = index.nearest(pts, times)
    assert np.all(np.abs(values - brute) <= close)
    tie = (
        np.abs(
            brute
            - np.sort(
                np.stack([signed_distance(ob, pts, 0.0 if times is None else times) for ob in obs]),
                axis=0,
            )[min(1, n - 1)]
        )
        <= 2 * close
    )
    assert np.array_equal(nearest[~tie], which[~tie])  # the lowest index, as the brute force
    value, i, j = index.global_min(pts, times)
    assert abs(value - brute.min()) <= close.max() and abs(brute[i] - value) <= close.max()
    t_i = 0.0 if times is None else times[i : i + 1]
    assert signed_distance(obs[j], pts[i : i + 1], t_i)[0] == pytest.approx(value, abs=1e-9)
    for cap in (5.0, 40.0, float(np.median(brute))):
        psi, ob = index.capped(pts, times, cap)
        assert np.all(psi <= np.minimum(brute, cap) + close)
        exact = psi < cap
        assert np.all(np.abs(psi[exact] - brute[exact]) <= close[exact]) and np.all(ob[exact] >= 0)
        assert np.all(brute[~exact] >= cap - close[~exact]) and np.all(ob[~exact] == -1)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 200), st.floats(0, 1))
def test_pairs_left_out_are_at_least_the_threshold_away(seed: int, n: int, moving: float) -> None:
    """Every (element, obstacle) pair not returned keeps phi >= threshold over the element."""
    obs = field(seed, 3, n, moving)
    rng = np.random.default_rng(seed + 2)
    m = 60
    x = rng.uniform(0, 1000, (m, 3))
    reach = rng.uniform(0, 40, m)
    ta = rng.uniform(0, 30, m)
    tb = ta + rng.uniform(0, 10, m)
    thr = rng.uniform(0, 80, m)
    index = ReferenceIndex(obs)
    i, j, lb = index.candidates(x, thr, reach=reach, ta=ta, tb=tb)
    got = set(zip(i.tolist(), j.tolist(), strict=True))
    assert len(got) == i.size  # no duplicates
    assert np.all(lb < thr[i])
    # probe every pair with points of the element's ball and times of its span
    k = 64
    d = rng.normal(size=(m, k, 3))
    d *= (rng.uniform(0, 1, (m, k, 1)) ** (1 / 3)) / np.linalg.norm(d, axis=2, keepdims=True)
    probe = x[:, None, :] + reach[:, None, None] * d
    when = ta[:, None] + rng.uniform(0, 1, (m, k)) * (tb - ta)[:, None]
    for jj, ob in enumerate(obs):
        phi = signed_distance(ob, probe.reshape(-1, 3), when.ravel()).reshape(m, k).min(axis=1)
        for ii in np.flatnonzero(phi < thr):
            assert (ii, jj) in got, (ii, jj, phi[ii], thr[ii])
        assert np.all(lb[j == jj] <= phi[i[j == jj]] + 1e-9)  # a lower bound


def test_trees_and_windows_are_used_on_large_sets(monkeypatch: pytest.MonkeyPatch) -> None:
    """Past BRUTE balls and BRUTE_PAIRS pairs the k-d trees and the time windows take over."""
    monkeypatch.setattr(ri, "BRUTE_PAIRS", 1000)
    obs = field(7, 3, 3000, 0.3)
    index = ReferenceIndex(obs)
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 1000, (2000, 3))
    times = rng.uniform(0, 200, 2000)
    values, nearest = index.nearest(pts, times)
    brute, which = min_signed_distance(obs, pts, times)
    assert np.all(np.abs(values - brute) <= 1e-12 * (1.0 + np.abs(brute)))
    assert np.mean(nearest == which) > 0.99  # (near-ties may go either way)
    assert index._static_set is not None and index._static_set._trees  # trees were built
    windows = list(index._windows(times, times, times.size))
    assert 1 < len(windows) <= ri.MAX_WINDOWS
    assert sorted(np.concatenate([g for g, _ in windows]).tolist()) == list(range(times.size))


# ---------------------------------------------------------------------------------------------
# The certificate with its broad phase against the certificate without one
# ---------------------------------------------------------------------------------------------
def without_broad_phase(fn: Any) -> Any:
    """Run ``fn`` with every broad-phase query returning every pair (threshold +inf): brute force."""
    original = ReferenceIndex.candidates

    def every_pair(self: ReferenceIndex, x: np.ndarray, threshold: Any, **kw: Any) -> Any:
        return original(self, x, math.inf, **kw)

    with mock.patch.object(ReferenceIndex, "candidates", every_pair):
        return fn()


def scene_of(obs: list[Any], start: np.ndarray, goal: np.ndarray, cruise: float | None) -> Scene:
    return Scene(
        version=1,
        name="broad-phase",
        bounds_min=np.full(3, -200.0),
        bounds_max=np.full(3, 1200.0),
        start=start,
        goal=goal,
        margin=5.0,
        vehicle=Vehicle(radius=1.0, cruise_speed=cruise),
        obstacles=tuple(obs),
    )


@settings(max_examples=25, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(1, 80),
    st.sampled_from([0.0, 0.5]),
    st.sampled_from(["polyline", "curve", "trajectory"]),
)
def test_certificate_verdict_and_clearance_equal_brute_force(
    seed: int, n: int, moving: float, kind: str
) -> None:
    obs = field(seed, 3, n, moving)
    rng = np.random.default_rng(seed + 3)
    way = rng.uniform(0, 1000, (5, 3))
    if kind == "polyline":
        obj: Any = way
    elif kind == "curve":
        obj = BSplineCurve(way, 3)
    else:
        t = np.linspace(0.0, 100.0, 41)
        curve = BSplineCurve(way, 3)
        s = t / 100.0
        obj = SampledTrajectory(t, curve(s), curve(s, 1) / 100.0, curve(s, 2) / 1e4)
    start = way[0] if kind != "curve" else obj(0.0)
    goal = way[-1] if kind != "curve" else obj(1.0)
    scene = scene_of(obs, start, goal, 20.0 if moving else None)
    fast = certify(obj, scene, max_refine=20_000)
    slow = without_broad_phase(lambda: certify(obj, scene, max_refine=20_000))
    tol = fast.limits["tol_clearance"]
    assume(abs(fast.min_clearance - 5.0) > 10 * tol)  # no knife edge for the verdict
    assert fast.min_clearance == pytest.approx(slow.min_clearance, abs=tol)
    assert fast.ok == slow.ok and fast.violations == slow.violations
    assert fast.clearance_lower_bound <= fast.min_clearance
