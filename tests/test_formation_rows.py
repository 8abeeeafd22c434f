"""The compiled rows of the follower step agree with the numpy reference (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajopt.formation.step import FollowerStep

vec = st.lists(st.floats(-30.0, 30.0), min_size=3, max_size=3).map(np.array)


def _step(min_turn_radius: float | None, max_pitch: float | None) -> FollowerStep:
    return FollowerStep(
        dt=0.5,
        n_others=3,
        max_obstacles=4,
        max_speed=60.0,
        max_accel=8.0,
        max_pitch_deg=max_pitch,
        min_turn_radius=min_turn_radius,
        box_lo=np.array([-1e4, -1e4, 100.0]),
        box_hi=np.array([1e4, 1e4, 1500.0]),
        clearance=210.0,
        separation=100.0,
        min_speed=25.0,
    )


@settings(max_examples=60, deadline=None)
@given(
    p=vec,
    v=vec,
    hint=st.one_of(st.none(), st.floats(0.0, 10.0)),
    k=st.integers(0, 4),
    radius=st.sampled_from([None, 400.0]),
    pitch=st.sampled_from([None, 20.0]),
    seed=st.integers(0, 2**31 - 1),
)
def test_compiled_rows_equal_the_reference(p, v, hint, k, radius, pitch, seed) -> None:
    rng = np.random.default_rng(seed)
    others_now = rng.normal(size=(3, 3)) * 300.0
    others_cp = others_now[:, None, :] + rng.normal(size=(3, 3, 3)) * 20.0
    g = rng.normal(size=(k, 3))
    g /= np.linalg.norm(g, axis=1, keepdims=True) if k else 1.0
    od, ov = rng.uniform(-50.0, 400.0, size=k), rng.normal(size=(k, 3))
    heading = np.array([0.6, 0.8])
    out = []
    for build in ("build", "build_reference"):
        s = _step(radius, pitch)
        s.min_speed_now = 20.0
        s.brake_hint = hint
        A, lo, hi = getattr(s, build)(0.0, p, v, others_now, others_cp, od, g, ov, heading)
        out.append((A.copy(), lo.copy(), hi.copy(), s.brake_full))
    (A1, l1, h1, b1), (A2, l2, h2, b2) = out
    assert np.allclose(A1, A2, rtol=1e-12, atol=1e-12)
    assert np.allclose(l1, l2, rtol=1e-12, atol=1e-9, equal_nan=False)
    assert np.allclose(h1, h2, rtol=1e-12, atol=1e-9)
    assert (b1 == b2) or np.isclose(b1, b2)


@settings(max_examples=80, deadline=None)
@given(
    p=vec,
    v=vec,
    goal=vec,
    leader=vec,
    k=st.integers(0, 4),
    predictive=st.booleans(),
    seed=st.integers(0, 2**31 - 1),
)
def test_compiled_apf_command_equals_the_forces(p, v, goal, leader, k, predictive, seed) -> None:
    from trajopt.formation import ApfParams, attraction, coupling, repulsion
    from trajopt.formation._rows import apf_command
    from trajopt.formation.rollout import apf_acceleration, apf_velocity

    rng = np.random.default_rng(seed)
    prm = ApfParams(k0=5.0, c=0.1, m=1e10, attract_threshold=1.0, dead_zone=5.0, influence=20.0)
    g = rng.normal(size=(k, 3))
    if k:
        g /= np.linalg.norm(g, axis=1, keepdims=True)
    d, ov = rng.uniform(-10.0, 40.0, size=k), rng.normal(size=(k, 3))
    decel = 2.0 if predictive else -1.0
    f = attraction(p, goal, prm) + coupling(p, leader, 12.0, prm)
    if predictive:
        f = f + repulsion(d, g, prm, g @ v - np.sum(g * ov, axis=1), decel)
    else:
        f = f + repulsion(d, g, prm)
    ref = apf_acceleration(v, apf_velocity(f, p, goal, 2.5, 50.0), 0.5)
    gains = np.array([5.0, 0.1, 1e10, 1.0, 5.0, 20.0])
    got = apf_command(p, v, goal, leader, 12.0, d, g, ov, gains, decel, 2.5, 50.0, 0.5)
    assert np.allclose(got, ref, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("az", [1.0, 2.0, 4.0])
def test_one_violated_row_is_solved_by_its_projection_as_a_qp_solver_does(az: float) -> None:
    # climbing at the pitch limit: a vertical command violates the pitch wedge alone
    s = _step(400.0, 20.0)
    s.min_speed_now = 20.0
    v = np.array([50.0, 0.0, 18.0])
    far = np.full((3, 3), 1e4)
    A, lo, hi = s.build(
        0.0,
        np.array([0.0, 0.0, 500.0]),
        v,
        far,
        np.repeat(far[:, None, :], 3, axis=1),
        np.zeros(0),
        np.zeros((0, 3)),
        np.zeros((0, 3)),
        np.array([1.0, 0.0]),
    )
    a_apf = np.array([0.0, 0.0, az])
    a = s._single_row_optimum(a_apf, A, lo, hi)
    assert a is not None
    res = s.solve(a_apf, A, lo, hi)
    assert res.outcome.iterations == 0 and res.outcome.backend_status.startswith("one active")
    from trajopt.formation.qp import StepQP

    ref = StepQP(s._P, s.qp.mask, solver="clarabel").solve(s._q(a_apf), A, lo, hi)
    assert ref.status == "solved" and ref.z is not None
    assert np.allclose(res.a, ref.z[:3], atol=1e-5)
    assert float(np.max(A[:-1, :3] @ res.a - hi[:-1])) <= 0.0


@settings(max_examples=40, deadline=None)
@given(
    p=vec,
    v=vec,
    a=vec,
    k=st.integers(0, 4),
    rows=st.sampled_from([4, 16]),
    seed=st.integers(0, 2**31 - 1),
)
def test_reduced_qp_gives_the_full_qps_optimum(p, v, a, k, rows, seed) -> None:
    """The osqp step on the rows nearest to active agrees with clarabel on every row."""
    rng = np.random.default_rng(seed)
    others_now = rng.normal(size=(3, 3)) * 300.0
    others_cp = others_now[:, None, :] + rng.normal(size=(3, 3, 3)) * 20.0
    g = rng.normal(size=(k, 3))
    g /= np.linalg.norm(g, axis=1, keepdims=True) if k else 1.0
    od, ov = rng.uniform(-50.0, 400.0, size=k), rng.normal(size=(k, 3))
    heading = np.array([0.6, 0.8])
    # a state inside the limits (the rollout's), the command asked for anywhere (up to 3 x a_max)
    pos = np.array([0.0, 0.0, 800.0]) + 10.0 * p
    vel = np.array([40.0, 0.0, 0.0]) + 0.5 * v
    got = []
    for solver, active in (("osqp", rows), ("clarabel", 0)):
        s = FollowerStep(
            dt=0.5,
            n_others=3,
            max_obstacles=4,
            max_speed=60.0,
            max_accel=8.0,
            max_pitch_deg=20.0,
            min_turn_radius=400.0,
            box_lo=np.array([-1e4, -1e4, 100.0]),
            box_hi=np.array([1e4, 1e4, 1500.0]),
            clearance=210.0,
            separation=100.0,
            min_speed=25.0,
            solver=solver,
            backup="clarabel",
            active_rows=active,
        )
        s.always_solve = True  # the QP itself, no shortcut
        A, lo, hi = s.build(0.0, pos, vel, others_now, others_cp, od, g, ov, heading)
        res = s.solve(0.8 * a, A, lo, hi)
        got.append((res, s))
    (r1, s1), (r2, _) = got
    assert s1.reduced_hits + s1.reduced_misses >= 1
    if r2.status == "solved":  # where clarabel solves the full QP, so does the reduced one
        assert r1.status == "solved"
        assert np.allclose(r1.a, r2.a, atol=1e-3)
