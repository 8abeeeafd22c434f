"""Trajectories with an end at rest: the Hermite path is judged on every piece (issue 6 follow-up).

A Hermite piece with an end at rest traces ``c(u) - P_0 = 3u^2(1-u) d + u^3 e``;
its curvature grows like ``1/u`` at the rest end unless the piece is
straight.  The certificate judges the rest-end neighbourhood (where the path
stays within a tolerance of its tangent line) by its turn, and the rest of the
piece pointwise (``trajopt.certificate`` module docstring).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajopt.certificate import certify
from trajopt.core.trajectory import SampledTrajectory
from trajopt.world.scene import scene_from_dict


def scene(tr: SampledTrajectory, **vehicle: Any) -> Any:
    p = tr.position
    return scene_from_dict(
        {
            "version": 1,
            "name": "rest",
            "bounds": {"min": [0, 0, 0], "max": [1000, 1000, 500]},
            "start": p[0].tolist(),
            "goal": p[-1].tolist(),
            "vehicle": vehicle,
        }
    )


def hooked_start(rho: float, hook: float = 2.0, n: int = 41) -> SampledTrajectory:
    """From rest, an arc of radius ``rho`` for ``hook`` metres, then straight on (x direction).

    Flown with ``s(t) = 2 t^2`` up to the end of the hook (one Hermite piece, at
    rest at its start), then at constant speed: the hook lies wholly inside the
    first piece, which has an end at rest.
    """
    a = 2.0
    t1 = math.sqrt(hook / a)
    v1 = 2 * a * t1
    th = hook / rho  # heading change over the hook
    # the hook: from (100, 100) heading (cos th0, sin th0) turning right to heading +x
    p1 = np.array([100 + rho * math.sin(th), 100 + rho * (1 - math.cos(th)), 100.0])
    rest = np.linspace(1.0, 60.0, n - 1)
    t = np.concatenate([[0.0], t1 + rest - 1.0])
    pos = np.vstack([[100.0, 100.0, 100.0], p1 + np.outer(v1 * (rest - 1.0), [1.0, 0.0, 0.0])])
    # mirror y so the hook starts heading up and bends to +x
    pos[:, 1] = 2 * pos[1, 1] - pos[:, 1]
    vel = np.vstack([[0.0, 0.0, 0.0], np.tile([v1, 0.0, 0.0], (n - 1, 1))])
    tr = SampledTrajectory(t, pos, vel, np.zeros_like(pos))
    return SampledTrajectory(t, pos, vel, hermite_accel(tr))


def hermite_accel(tr: SampledTrajectory) -> np.ndarray:
    """Stored accelerations agreeing with the Hermite cubic: the mean of its one-sided ``p''``."""
    r = 6 * np.diff(tr.hermite_control(), 2, axis=1) / (np.diff(tr.t) ** 2)[:, None, None]
    acc = np.zeros_like(tr.position)
    acc[:-1] += r[:, 0]
    acc[1:] += r[:, 1]
    acc[1:-1] /= 2
    return acc


def hermite_curvature(tr: SampledTrajectory, i: int, u: np.ndarray) -> np.ndarray:
    """Curvature of piece ``i``'s Hermite path at ``u`` (independent: finite formulas)."""
    c = tr.hermite_control()[i]
    q = 3 * np.diff(c, axis=0)
    r = 2 * np.diff(q, axis=0)
    d1 = ((1 - u) ** 2)[:, None] * q[0] + (2 * u * (1 - u))[:, None] * q[1] + (u**2)[:, None] * q[2]
    d2 = (1 - u)[:, None] * r[0] + u[:, None] * r[1]
    return np.linalg.norm(np.cross(d1, d2), axis=1) / np.linalg.norm(d1, axis=1) ** 3


def test_a_hook_at_rest_breaks_the_turn_radius() -> None:
    """Radius 10 m for the first 2 m from rest against min_turn_radius 20: a violation.

    The old certificate left the piece with a rest end out of the curvature
    and said ok.  The path's own curvature there is at least 1/10 on the
    second half of the piece (checked independently below).
    """
    tr = hooked_start(10.0)
    u = np.linspace(0.5, 1.0, 1001)
    assert hermite_curvature(tr, 0, u).min() > 1 / 20  # the hook really is too tight
    c = certify(tr, scene(tr, min_turn_radius=20.0))
    assert not c.ok
    assert [v.split()[0] for v in c.violations] == ["max_curvature"]
    assert c.max_curvature > 1 / 20
    assert c.worst["max_curvature"]["time"] <= tr.t[1]


def test_a_gentle_start_from_rest_is_ok() -> None:
    """The same construction with radius 200 m (a tenth of the limit's curvature): ok."""
    tr = hooked_start(200.0)
    c = certify(tr, scene(tr, min_turn_radius=20.0))
    assert c.ok, c.violations
    assert 0.0 < c.max_curvature < 1 / 20


@pytest.mark.parametrize(("rho", "ok"), [(100.0, True), (6.0, False)])
def test_hook_radius_against_the_limit_a_clear_step(rho: float, ok: bool) -> None:
    """5x the limit's radius passes, under a third of it fails (min_turn_radius 20 m)."""
    tr = hooked_start(rho)
    assert certify(tr, scene(tr, min_turn_radius=20.0)).ok is ok


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_rest_end_neighbourhood_against_dense_evaluation(seed: int) -> None:
    """Deviation ``u^3 |e_perp|`` and turn ``angle(d, g(u_d))`` match a dense evaluation."""
    from trajopt.certificate import _rest_end

    rng = np.random.default_rng(seed)
    p0 = rng.uniform(-50, 50, 3)
    c = np.array([p0, p0, p0 + rng.uniform(-10, 10, 3), p0 + rng.uniform(-10, 10, 3)])
    delta = float(rng.uniform(1e-3, 1.0))
    n = _rest_end(c, delta, 1e-12)
    u = np.linspace(0.0, n.u, 20001)
    b = np.c_[(1 - u) ** 3, 3 * u * (1 - u) ** 2, 3 * u**2 * (1 - u), u**3]
    pts = b @ c
    dh = (c[2] - c[0]) / np.linalg.norm(c[2] - c[0])
    rel = pts - p0
    dev = np.linalg.norm(rel - np.outer(rel @ dh, dh), axis=1)
    assert dev.max() == pytest.approx(n.deviation, rel=1e-6, abs=1e-12)
    assert n.deviation <= delta * (1 + 1e-9)
    assert n.u == 1.0 or n.deviation == pytest.approx(delta, rel=1e-9)
    q = 3 * np.diff(c, axis=0)
    d1 = (
        ((1 - u) ** 2)[:, None] * q[0] + (2 * u * (1 - u))[:, None] * q[1] + (u**2)[:, None] * q[2]
    )[1:]
    cos = (d1 @ dh) / np.linalg.norm(d1, axis=1)
    turn = float(np.arccos(np.clip(cos, -1, 1)).max())
    assert turn == pytest.approx(n.turn, rel=1e-4, abs=1e-9)
    assert n.chord == pytest.approx(float(np.linalg.norm(pts[-1] - p0)), rel=1e-9, abs=1e-12)


def test_a_reversal_inside_a_piece_is_a_cusp() -> None:
    """Out and back along a line between two samples: zero curvature, but the tangent reverses.

    ``c'`` of the cubic vanishes at two interior times (forward, back, forward):
    the old certificate dropped those points (no tangent) and found curvature
    0; the turn through a stop is a violation of the turn radius.
    """
    t = np.array([0.0, 2.0, 20.0])
    pos = np.array([[100.0, 100, 100], [104, 100, 100], [284, 100, 100]])
    vel = np.array([[10.0, 0, 0], [10, 0, 0], [10, 0, 0]])
    tr = SampledTrajectory(t, pos, vel, np.zeros((3, 3)))
    tr = SampledTrajectory(t, pos, vel, hermite_accel(tr))
    c = certify(tr, scene(tr, min_turn_radius=20.0))
    assert not c.ok
    assert [v.split()[0] for v in c.violations] == ["max_curvature"]
    assert c.max_curvature == math.inf and c.worst["max_curvature"]["time"] < 2.0
    # the same samples without the hop back (p_1 consistent with v): ok
    straight = SampledTrajectory(
        t, pos + np.array([[0.0, 0, 0], [16, 0, 0], [16, 0, 0]]), vel, np.zeros((3, 3))
    )
    assert certify(straight, scene(straight, min_turn_radius=20.0)).ok


@pytest.mark.parametrize("length", [50.0, 400.0])
def test_a_reversal_from_rest_on_a_long_piece_breaks_the_turn_radius(length: float) -> None:
    """Out from rest and back inside the first piece: a 180 degree turn, however long the piece.

    The rest-end neighbourhood's allowance depends on ``K delta`` only; before it
    was divided by the chord, and a 400 m piece spread the reversal to 0.007 1/m.
    """
    t = np.array([0.0, 40.0, 50.0])
    pos = np.array([[100.0, 100, 100], [100 + length, 100, 100], [100 + length / 2, 100, 100]])
    vel = np.array([[0.0, 0, 0], [-3 * length / 40.0, 0, 0], [0.0, 0, 0]])
    tr = SampledTrajectory(t, pos, vel, np.zeros((3, 3)))
    tr = SampledTrajectory(t, pos, vel, hermite_accel(tr))
    cert = certify(tr, scene(tr, min_turn_radius=20.0))
    assert not cert.ok
    assert cert.max_curvature > 10 * 0.05


@pytest.mark.parametrize("length", [100.0, 400.0])
def test_a_right_angle_hook_at_the_end_of_a_rest_piece_is_a_violation(length: float) -> None:
    """100-400 m from rest, 1e-3 of it sideways, then leaving at 90 degrees: radius far below 20 m."""
    dl = 1e-3 * length
    p0 = np.array([100.0, 100, 100])
    p1 = p0 + np.array([length, dl, 0.0])
    pos = np.array([p0, p1, p1 + np.array([0.0, 300.0, 0.0])])
    vel = np.array([[0.0, 0, 0], [0, 3 * dl / 20.0, 0], [0.0, 0, 0]])
    t = np.array([0.0, 20.0, 40.0])
    tr = SampledTrajectory(t, pos, vel, np.zeros((3, 3)))
    tr = SampledTrajectory(t, pos, vel, hermite_accel(tr))
    assert hermite_curvature(tr, 0, np.linspace(0.5, 1.0, 2001)).max() > 1000.0
    cert = certify(tr, scene(tr, min_turn_radius=20.0))
    assert not cert.ok
    assert cert.max_curvature > 5 * 0.05


@given(st.floats(0.0, 1.99))
@settings(max_examples=50, deadline=None)
def test_rest_allowance_and_its_figure_agree(x: float) -> None:
    """The figure is the least K whose allowance covers the turn (monotone, consistent)."""
    from trajopt.certificate import _rest_curvature, _rest_turn_allowance

    delta = 0.37
    turn = min(_rest_turn_allowance(x), math.pi)
    k = _rest_curvature(turn, delta)
    assert _rest_turn_allowance(k * delta) >= turn * (1 - 1e-12)
    assert k * delta <= x * (1 + 1e-9) + 1e-12
    assert _rest_turn_allowance(x + 0.01) > _rest_turn_allowance(x)
