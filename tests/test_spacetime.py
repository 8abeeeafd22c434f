"""Moving obstacles in space-time: conflicts of a retimed trajectory, found, repaired, certified.

The trajectories here are built by hand (a straight rest-to-rest flight with a
trapezoidal speed profile, exact in the Hermite samples), so the tests need no
smoother or retimer; the pipeline's own runs on the built-in scenes are in
``test_pipeline_smoothing.py``.  Every claim is judged by the independent
certificate (:func:`trajopt.certify`).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajopt.certificate import certify
from trajopt.core.errors import InvalidParameterError
from trajopt.core.status import Status
from trajopt.core.trajectory import SampledTrajectory
from trajopt.spacetime import MoverOptions, find_conflicts, resolve_movers, wait_and_scale
from trajopt.world.scene import scene_from_dict


def trapezoid(
    a: list[float], b: list[float], vmax: float, amax: float, n: int = 60
) -> SampledTrajectory:
    """Rest-to-rest straight flight a -> b: accelerate, cruise, brake (samples at the switches)."""
    pa, pb = np.asarray(a, float), np.asarray(b, float)
    length = float(np.linalg.norm(pb - pa))
    u = (pb - pa) / length
    ta = vmax / amax
    tc = (length - amax * ta**2) / vmax
    assert tc > 0
    total = 2 * ta + tc
    t = np.unique(
        np.concatenate(
            [np.linspace(0, ta, n), np.linspace(ta, ta + tc, n), np.linspace(ta + tc, total, n)]
        )
    )
    s = np.where(
        t < ta,
        0.5 * amax * t**2,
        np.where(
            t < ta + tc,
            0.5 * amax * ta**2 + vmax * (t - ta),
            length - 0.5 * amax * (total - t) ** 2,
        ),
    )
    sd = np.where(t < ta, amax * t, np.where(t < ta + tc, vmax, amax * (total - t)))
    sdd = np.where(t < ta, amax, np.where(t < ta + tc, 0.0, -amax))
    return SampledTrajectory(t, pa + s[:, None] * u, sd[:, None] * u, sdd[:, None] * u)


def scene(obstacles: list[dict]) -> object:
    return scene_from_dict(
        {
            "version": 1,
            "name": "crossing",
            "bounds": {"min": [0, 0], "max": [100, 100]},
            "start": [10, 50],
            "goal": [90, 50],
            "margin": 0.5,
            "vehicle": {"radius": 1.0, "max_speed": 8, "max_accel": 4, "cruise_speed": 5},
            "obstacles": obstacles,
        }
    )


#: A circle crossing the route just when the vehicle (8 m/s) passes x = 50.
CROSSING = [{"circle": {"center": [50, 32], "radius": 4, "velocity": [0, 3], "label": "crosser"}}]
FLIGHT = trapezoid([10, 50], [90, 50], 8.0, 4.0)


def clearance_violated(cert: object) -> bool:
    return any(v.limit == "clearance" for v in cert.violation_details)  # type: ignore[attr-defined]


def test_without_movers_nothing_is_done() -> None:
    sc = scene([{"circle": {"center": [50, 80], "radius": 4}}])
    res = resolve_movers(FLIGHT, sc)
    assert res.status is Status.OK and res.action == "none"
    assert res.trajectory is FLIGHT and res.conflicts == ()


def test_a_clear_trajectory_is_certified_and_kept() -> None:
    sc = scene([{"circle": {"center": [50, 10], "radius": 4, "velocity": [0, -1]}}])
    res = resolve_movers(FLIGHT, sc)
    assert res.status is Status.OK and res.action == "clear"
    assert res.trajectory is FLIGHT
    assert res.certificate is not None and not clearance_violated(res.certificate)


def test_a_conflict_is_found_then_resolved_within_every_limit() -> None:
    sc = scene(CROSSING)
    before = certify(FLIGHT, sc)
    assert clearance_violated(before)
    conflicts = find_conflicts(FLIGHT, sc)
    assert [c.mover for c in conflicts] == ["crosser"]
    c = conflicts[0]
    assert 0.0 < c.t_start < c.t_end < FLIGHT.duration and c.min_clearance < sc.margin
    # the conflict is where the certificate found the worst clearance
    worst_t = before.worst["min_clearance"]["time"]
    assert c.t_start - 0.1 <= worst_t <= c.t_end + 0.1

    res = resolve_movers(FLIGHT, sc)
    assert res.status is Status.OK, res.message
    assert res.action in ("wait", "slow", "wait+slow")
    assert res.delay_s > 0.0 or res.scale > 1.0
    assert res.duration_out == pytest.approx(res.delay_s + res.scale * FLIGHT.duration)
    # judged again, independently: the clearance holds and so does every limit
    after = certify(res.trajectory, sc)
    assert after.ok, after.violations
    assert after.max_speed <= before.max_speed * (1 + 1e-9)
    assert after.max_accel <= before.max_accel * (1 + 1e-9)
    # the same points: only the timing changed
    assert np.allclose(res.trajectory.position[-len(FLIGHT) :], FLIGHT.position)
    stage = res.to_stage_dict()
    assert stage["status"] == "ok" and stage["conflicts"][0]["mover"] == "crosser"


def test_an_unresolvable_conflict_is_infeasible_and_never_ok() -> None:
    sc = scene(CROSSING)
    # nothing may change the timing: the conflict stays, and says so
    res = resolve_movers(FLIGHT, sc, MoverOptions(scales=(1.0,), delay_steps=0))
    assert res.status is Status.INFEASIBLE and res.action == "unresolved"
    assert res.trajectory is FLIGHT
    assert res.certificate is not None and clearance_violated(res.certificate)
    assert "crosser" in res.message and "not resolved" in res.message


def test_a_mover_that_keeps_the_route_blocked_is_not_resolved() -> None:
    # a long wall sliding along the route at the vehicle's pace: no wait or slow-down in range helps
    wall = [{"rectangle": {"center": [30, 50], "size": [4, 30], "velocity": [0.5, 0]}}]
    sc = scene(wall)
    res = resolve_movers(FLIGHT, sc, MoverOptions(max_delay_s=10.0, delay_steps=10))
    assert not res.ok
    assert clearance_violated(certify(res.trajectory, sc))


@settings(max_examples=25, deadline=None)
@given(
    delay=st.floats(0.0, 20.0),
    scale=st.floats(1.0, 5.0),
    t=st.floats(0.0, 1.0),
)
def test_wait_and_scale_only_retimes(delay: float, scale: float, t: float) -> None:
    q = wait_and_scale(FLIGHT, delay, scale)
    assert q.duration == pytest.approx(delay + scale * FLIGHT.duration)
    tt = t * FLIGHT.duration
    assert np.allclose(q(delay + scale * tt), FLIGHT(tt), atol=1e-9)
    assert np.allclose(q(delay + scale * tt, 1), FLIGHT(tt, 1) / scale, atol=1e-9)
    if delay > 0:
        assert np.allclose(q(t * delay), FLIGHT.position[0])


def test_bad_options_and_a_wait_while_moving_are_errors() -> None:
    with pytest.raises(InvalidParameterError, match=r"movers.scales: .*>= 1"):
        MoverOptions(scales=(0.5,))
    with pytest.raises(InvalidParameterError, match=r"movers.delay_steps"):
        MoverOptions(delay_steps=-1)
    with pytest.raises(InvalidParameterError, match=r"movers.max_certify"):
        MoverOptions(max_certify=0)
    moving = SampledTrajectory([0, 1], [[0, 0], [1, 0]], [[1, 0], [1, 0]], [[0, 0], [0, 0]])
    with pytest.raises(InvalidParameterError, match="starts at rest"):
        wait_and_scale(moving, delay=1.0)
    with pytest.raises(InvalidParameterError, match=r"movers.scale"):
        wait_and_scale(FLIGHT, scale=0.5)


def test_an_alternative_timing_of_the_same_path_can_resolve_the_conflict() -> None:
    sc = scene(CROSSING)
    slower = trapezoid([10, 50], [90, 50], 5.0, 4.0)  # the planner's cruise speed
    asked: list[bool] = []

    def alternatives() -> list[tuple[str, SampledTrajectory]]:
        asked.append(True)
        return [("cruise", slower)]

    # the time-optimal flight alone may neither wait nor slow down: only the alternative helps
    res = resolve_movers(
        FLIGHT, sc, MoverOptions(scales=(1.0,), delay_steps=0), alternatives=alternatives
    )
    assert asked == [True]
    assert res.status is Status.OK and res.action == "bounded" and res.timing == "cruise"
    assert certify(res.trajectory, sc).ok
    # without a conflict the alternatives are never computed
    clear = scene([{"circle": {"center": [50, 10], "radius": 4, "velocity": [0, -1]}}])
    asked.clear()
    assert resolve_movers(FLIGHT, clear, alternatives=alternatives).action == "clear"
    assert asked == []
