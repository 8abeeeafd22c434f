"""The certificate checks every point at every scale (issue 6, section 2).

Regressions: pitch and curvature between samples, trajectories whose stored
derivatives lie, tolerances that grew with the world, bounds that overflow;
properties: the certified figures against dense evaluation of the same
polynomials.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from trajopt.certificate import certify, tolerances
from trajopt.core.curve import BSplineCurve, PiecewiseBezier
from trajopt.core.errors import SceneError
from trajopt.core.trajectory import SampledTrajectory
from trajopt.figure_bounds import FIGURE_RTOL
from trajopt.world.reference import min_signed_distance
from trajopt.world.scene import scene_from_dict


def scene(**over: Any) -> Any:
    """A 3D 1000 x 1000 x 500 m scene; start and goal default to the object's ends."""
    doc: dict[str, Any] = {
        "version": 1,
        "name": "every-point",
        "bounds": {"min": [0, 0, 0], "max": [1000, 1000, 500]},
        "start": [100, 500, 100],
        "goal": [900, 500, 100],
    }
    doc.update(over)
    return scene_from_dict(doc)


def dense_figures(curve: Any, n: int = 400_001) -> tuple[float, float]:
    """``(max pitch deg, max curvature)`` of a curve at ``n`` parameter values (a lower bound)."""
    s = np.linspace(0.0, 1.0, n)
    d1, d2 = curve(s, 1), curve(s, 2)
    pitch = np.degrees(np.arctan2(np.abs(d1[:, 2]), np.hypot(d1[:, 0], d1[:, 1])))
    kappa = np.linalg.norm(np.cross(d1, d2), axis=1) / np.linalg.norm(d1, axis=1) ** 3
    return float(pitch.max()), float(kappa.max())


# ---------------------------------------------------------------------------------------------
# Pitch and curvature between the samples
# ---------------------------------------------------------------------------------------------
def hop_curve() -> PiecewiseBezier:
    """Degree 7: flat, a 6 m piece hopping 2 m up and down (flat ends), flat again."""
    p = 7

    def flat(a: list[float], b: list[float]) -> np.ndarray:
        return np.asarray(a) + np.linspace(0.0, 1.0, p + 1)[:, None] * (np.subtract(b, a))

    hop = flat([490, 500, 100], [496, 500, 100])
    hop[:, 2] += np.array([0, 0, 0, 1, 1, 0, 0, 0]) * 2 * 128 / 70  # z(1/2) = 102
    return PiecewiseBezier(
        np.stack(
            [flat([100, 500, 100], [490, 500, 100]), hop, flat([496, 500, 100], [900, 500, 100])]
        )
    )


def test_a_hop_shorter_than_one_sample_spacing_is_not_ok() -> None:
    curve = hop_curve()
    pitch, kappa = dense_figures(curve)
    assert 45 < pitch < 50 and 1.2 < kappa < 1.4  # true figures: about 48.9 deg and 4/3 per m
    limits = {"margin": 300.0, "vehicle": {"max_pitch_deg": 20, "min_turn_radius": 400}}
    c = certify(curve, scene(**limits))
    hop = curve.segments[1]
    assert 7 * np.linalg.norm(np.diff(hop, axis=0), axis=1).max() < 300.0 / 10  # no inner sample
    assert not c.ok
    assert [v.split()[0] for v in c.violations] == ["max_pitch_deg", "max_curvature"]
    assert 20 < c.max_pitch_deg <= pitch + 1e-9 and 0.0025 < c.max_curvature <= kappa * (1 + 1e-9)
    # without limits the figures are certified within FIGURE_RTOL of the truth
    free = certify(curve, scene(margin=300.0))
    assert free.ok
    assert (
        pitch / (1 + FIGURE_RTOL) - 1e-9 <= free.max_pitch_deg <= free.upper_bounds["max_pitch_deg"]
    )
    assert pitch <= free.upper_bounds["max_pitch_deg"] <= pitch * (1 + FIGURE_RTOL) + 1e-9
    assert kappa / (1 + FIGURE_RTOL) <= free.max_curvature <= free.upper_bounds["max_curvature"]
    assert kappa <= free.upper_bounds["max_curvature"]
    # a refinement cap turns an inconclusive bound into a violation, never into ok
    capped = certify(curve, scene(margin=300.0, vehicle={"max_pitch_deg": 50}), max_refine=2)
    assert not capped.ok and capped.violations == [
        "max_pitch_deg: could not be certified <= 50 (cap 2)"
    ]


def gentle_helix(radius: float, climb_deg: float, turns: float = 0.6) -> BSplineCurve:
    """A cubic B-spline on control points of a helix (radius, climb angle)."""
    th = np.linspace(0.0, 2 * math.pi * turns, 40)
    z = 100 + radius * th * math.tan(math.radians(climb_deg))
    ctrl = np.c_[500 + radius * np.cos(th), 500 + radius * np.sin(th), z]
    return BSplineCurve(ctrl, 3)


def test_a_gently_curved_curve_well_inside_its_limits_is_ok() -> None:
    curve = gentle_helix(300.0, 5.0)
    pitch, kappa = dense_figures(curve)
    assert pitch < 6.0 and kappa < 0.004  # limits 20 deg and 1 / 200 m
    ends = {"start": curve(0.0).tolist(), "goal": curve(1.0).tolist()}
    c = certify(
        curve, scene(**ends, margin=5.0, vehicle={"max_pitch_deg": 20, "min_turn_radius": 200})
    )
    assert c.ok, c.violations
    assert c.max_pitch_deg <= pitch + 1e-9 and c.max_curvature <= kappa * (1 + 1e-9)
    assert c.upper_bounds == {"max_pitch_deg": 20 * (1 + 1e-9), "max_curvature": 0.005 * (1 + 1e-9)}


@settings(max_examples=40, deadline=None)
@given(
    st.integers(2, 6),
    st.integers(0, 2**32 - 1),
    st.sampled_from([0.95, 1.05]),
)
def test_certified_figures_against_dense_evaluation(degree: int, seed: int, step: float) -> None:
    """Limits 5 % above the dense maximum certify; 5 % below are violated, at a point."""
    rng = np.random.default_rng(seed)
    m = degree + 1 + int(rng.integers(0, 4))
    ctrl = np.cumsum(rng.uniform([20, -30, -8], [80, 30, 8], (m, 3)), axis=0) + np.array(
        [100, 500, 150]
    )
    curve = BSplineCurve(ctrl, degree)
    s = np.linspace(0.0, 1.0, 200_001)
    speed = np.linalg.norm(curve(s, 1), axis=1)
    assume(speed.min() > 1e-3 * speed.max())  # no cusp: the figures are finite
    pitch, kappa = dense_figures(curve)
    assume(pitch < 80.0)
    ends = {"start": ctrl[0].tolist(), "goal": ctrl[-1].tolist(), "margin": 1.0}
    free = certify(curve, scene(**ends))
    for name, truth in (("max_pitch_deg", pitch), ("max_curvature", kappa)):
        found, upper = getattr(free, name), free.upper_bounds[name]
        assert truth / (1 + FIGURE_RTOL) - 1e-12 <= found <= upper and truth <= upper * (1 + 1e-12)
    limits = {"max_pitch_deg": pitch * step, "min_turn_radius": 1.0 / (kappa * step)}
    c = certify(curve, scene(**ends, vehicle=limits), max_refine=50_000)
    assert c.ok == (step > 1.0), c.violations
    if step < 1.0:
        assert [v.split()[0] for v in c.violations] == ["max_pitch_deg", "max_curvature"]
        assert c.max_pitch_deg > pitch * step and c.max_curvature > kappa * step


# ---------------------------------------------------------------------------------------------
# Trajectories: every figure from the positions and the Hermite interpolant
# ---------------------------------------------------------------------------------------------
def circle(r: float, v: float, n: int, accel: bool) -> SampledTrajectory:
    w = v / r
    t = np.linspace(0.0, math.pi / w, n)
    th = w * t - math.pi / 2
    pos = np.c_[500 + r * np.cos(th), 500 + r * np.sin(th), np.full(n, 100.0)]
    vel = np.c_[-r * w * np.sin(th), r * w * np.cos(th), np.zeros(n)]
    acc = np.c_[-r * w * w * np.cos(th), -r * w * w * np.sin(th), np.zeros(n)]
    return SampledTrajectory(t, pos, vel, acc if accel else np.zeros_like(acc))


def ends_of(tr: SampledTrajectory) -> dict[str, Any]:
    return {"start": tr.position[0].tolist(), "goal": tr.position[-1].tolist()}


def test_a_circle_stored_with_zero_acceleration_fails_its_accel_limit() -> None:
    tr = circle(60.0, 20.0, 200, accel=False)  # flies 20^2 / 60 = 6.67 m/s^2
    c = certify(tr, scene(**ends_of(tr), vehicle={"max_accel": 1}))
    assert not c.ok
    assert c.max_accel == pytest.approx(20.0**2 / 60.0, rel=1e-3)
    assert c.violations[0].startswith("max_accel 6.66")
    assert c.violations[1].startswith("stored_accel: 6.66")
    good = certify(
        circle(60.0, 20.0, 200, accel=True), scene(**ends_of(tr), vehicle={"max_accel": 7})
    )
    assert good.ok, good.violations
    assert good.stored_accel_error < 0.1 * good.limits["tol_stored_accel"]


def hermite_accel(tr: SampledTrajectory) -> float:
    """Largest |p''| of the Hermite cubics from the Hermite basis (not the Bezier form)."""
    t, p, v = tr.t, tr.position, tr.velocity
    h = np.diff(t)[:, None]
    out = 0.0
    for u in (0.0, 1.0):  # p'' is linear per interval
        a = ((12 * u - 6) * p[:-1] + (6 * u - 4) * h * v[:-1] + (6 - 12 * u) * p[1:]
             + (6 * u - 2) * h * v[1:]) / h**2  # fmt: skip
        out = max(out, float(np.linalg.norm(a, axis=1).max()))
    return out


def test_a_three_point_hermite_with_zero_stored_acceleration_fails() -> None:
    t = np.array([0.0, 1.0, 2.0])
    pos = np.array([[100, 500, 100], [110, 510, 100], [120, 500, 100]], float)
    vel = np.array([[0, 5, 0], [10, 0, 0], [0, -5, 0]], float)
    tr = SampledTrajectory(t, pos, vel, np.zeros((3, 3)))
    truth = hermite_accel(tr)
    assert truth == pytest.approx(40 * math.sqrt(2))  # 56.6 m/s^2 at the ends
    c = certify(tr, scene(**ends_of(tr), vehicle={"max_accel": 2}))
    assert (
        c.max_accel == pytest.approx(truth, rel=1e-12)
        and c.upper_bounds["max_accel"] == c.max_accel
    )
    assert not c.ok and c.violations[0] == "max_accel 56.5685 > max_accel 2"


@pytest.mark.parametrize(("extra", "ok"), [(0.5, True), (2.0, False)])
def test_stored_accelerations_are_checked_against_the_interpolant(extra: float, ok: bool) -> None:
    """A stored acceleration off by 0.5 tolerance passes, by 2 tolerances is a violation."""
    tr = circle(60.0, 20.0, 300, accel=True)
    base = certify(tr, scene(**ends_of(tr)))
    assert base.ok and base.stored_accel_error < 0.01 * base.limits["tol_stored_accel"]
    acc = np.array(tr.acceleration)
    acc[150, 2] += extra * base.limits["tol_stored_accel"]
    bent = SampledTrajectory(tr.t, tr.position, tr.velocity, acc)
    c = certify(bent, scene(**ends_of(tr)))
    assert c.ok == ok, c.violations
    assert c.stored_accel_error == pytest.approx(extra * base.limits["tol_stored_accel"], rel=0.05)
    if not ok:
        assert c.violations[0].startswith("stored_accel: ")
        assert c.worst["stored_accel"]["time"] == pytest.approx(float(tr.t[150]))


def rest_to_rest_arc(r: float, n: int) -> SampledTrajectory:
    """A quarter circle flown from rest to rest, s(tau) = L (3 tau^2 - 2 tau^3) over 40 s."""
    big_t, length = 40.0, math.pi * r / 2
    t = np.linspace(0.0, big_t, n)
    tau = t / big_t
    s = length * (3 * tau**2 - 2 * tau**3)
    sd = length * (6 * tau - 6 * tau**2) / big_t
    sdd = length * (6 - 12 * tau) / big_t**2
    th = s / r
    tan = np.c_[-np.sin(th), np.cos(th), np.zeros(n)]
    nor = -np.c_[np.cos(th), np.sin(th), np.zeros(n)]
    pos = np.c_[500 + r * np.cos(th), 500 + r * np.sin(th), np.full(n, 100.0)]
    return SampledTrajectory(
        t, pos, sd[:, None] * tan, sdd[:, None] * tan + (sd**2 / r)[:, None] * nor
    )


def test_rest_to_rest_on_a_curve_is_not_a_false_alarm() -> None:
    """Near a rest point the Hermite cubic's curvature blows up (an artefact): not judged there."""
    tr = rest_to_rest_arc(100.0, 161)
    c = certify(tr, scene(**ends_of(tr), vehicle={"min_turn_radius": 90}))
    assert c.ok, c.violations
    assert c.max_curvature == pytest.approx(1 / 100.0, rel=0.02)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(3, 12))
def test_trajectory_speed_and_accel_against_dense_evaluation(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.5, 3.0, n))
    pos = np.cumsum(rng.uniform(-20, 20, (n, 3)), axis=0) + np.array([500, 500, 200])
    vel = rng.uniform(-15, 15, (n, 3))
    tr = SampledTrajectory(t, pos, vel, np.zeros((n, 3)))
    q = np.linspace(t[0], t[-1], 200_001)
    speed = float(np.linalg.norm(tr(q, 1), axis=1).max())
    accel = hermite_accel(tr)
    c = certify(tr, scene(bounds={"min": [-1e4] * 3, "max": [1e4] * 3}, **ends_of(tr)))
    assert speed / (1 + FIGURE_RTOL) - 1e-9 <= c.max_speed <= c.upper_bounds["max_speed"]
    assert speed <= c.upper_bounds["max_speed"] * (1 + 1e-12)
    assert c.max_accel == pytest.approx(accel, rel=1e-9)


# ---------------------------------------------------------------------------------------------
# SampledTrajectory evaluation (precomputed pieces)
# ---------------------------------------------------------------------------------------------
@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 40))
def test_trajectory_evaluation_equals_the_hermite_formula(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.1, 2.0, n))
    pos, vel, acc = (rng.uniform(-50, 50, (n, 2)) for _ in range(3))
    tr = SampledTrajectory(t, pos, vel, acc)
    q = np.concatenate([t, rng.uniform(t[0], t[-1], 200)])
    i = np.clip(np.searchsorted(t, q, side="right") - 1, 0, n - 2)
    h = t[i + 1] - t[i]
    u = (q - t[i]) / h
    h00, h10, h01, h11 = (
        2 * u**3 - 3 * u**2 + 1,
        u**3 - 2 * u**2 + u,
        -2 * u**3 + 3 * u**2,
        u**3 - u**2,
    )
    p = h00[:, None] * pos[i] + (h10 * h)[:, None] * vel[i] + h01[:, None] * pos[i + 1]
    p += (h11 * h)[:, None] * vel[i + 1]
    d00, d10, d01, d11 = 6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1, -6 * u**2 + 6 * u, 3 * u**2 - 2 * u
    v = (d00 / h)[:, None] * pos[i] + d10[:, None] * vel[i] + (d01 / h)[:, None] * pos[i + 1]
    v += d11[:, None] * vel[i + 1]
    a = (1 - u)[:, None] * acc[i] + u[:, None] * acc[i + 1]
    scale = 1.0 + np.abs(pos).max() + np.abs(vel).max() * (t[-1] - t[0])
    for order, want in ((0, p), (1, v), (2, a)):
        got = tr(q, order)
        np.testing.assert_allclose(
            got, want, atol=1e-12 * scale / min(1.0, float(np.diff(t).min()))
        )
        single = np.array([tr(float(x), order) for x in q[:25]])  # the scalar fast path
        np.testing.assert_allclose(single, got[:25], rtol=0, atol=1e-12 * scale / 0.1)
    np.testing.assert_array_equal(tr(t, 0), pos)  # exact at the samples
    with pytest.raises(ValueError, match="must lie in"):
        tr(float(t[-1] + 1.0))
    with pytest.raises(ValueError, match="must lie in"):
        tr(float("nan"))


# ---------------------------------------------------------------------------------------------
# Tolerances: tied to margin, radius and ulps -- never to the size of the world
# ---------------------------------------------------------------------------------------------
def test_a_curve_one_metre_inside_a_box_in_a_2000_km_scene_is_not_ok() -> None:
    margin, radius = 20.0, 2.0
    box = {"box": {"center": [1e6, 1e6, 500], "size": [100, 100, 100]}}  # face y = 1e6 + 50
    y = 1e6 + 50 + radius + margin - 1.0  # the curve's closest approach: 1 m inside the margin
    ctrl = np.array([[1e6 - 300, y + 40, 500], [1e6 - 100, y - 40 / 3, 500],
                     [1e6 + 100, y - 40 / 3, 500], [1e6 + 300, y + 40, 500]])  # fmt: skip
    curve = PiecewiseBezier([ctrl])
    doc = {
        "bounds": {"min": [0, 0, 0], "max": [2e6, 2e6, 5000]},
        "start": ctrl[0].tolist(),
        "goal": ctrl[-1].tolist(),
        "margin": margin,
        "vehicle": {"radius": radius},
        "obstacles": [box],
    }
    c = certify(curve, scene(**doc))
    assert not c.ok and c.violations[0].startswith("min_clearance 19")
    assert c.limits["tol_clearance"] < 1e-2  # was 1e-6 x the 2830 km diagonal = 2.8 m
    up = ctrl + np.array([0, 2, 0])
    ok = certify(
        PiecewiseBezier([up]), scene(**{**doc, "start": up[0].tolist(), "goal": up[-1].tolist()})
    )
    assert ok.ok, ok.violations  # 1 m outside the margin


def test_a_polyline_through_a_sphere_with_bounds_1e12_is_not_ok() -> None:
    doc = {
        "bounds": {"min": [-1e12] * 3, "max": [1e12] * 3},
        "start": [1e11 - 500, 0, 0],
        "goal": [1e11 + 500, 0, 0],
        "margin": 1.0,
        "vehicle": {"radius": 1.0},
        "obstacles": [{"sphere": {"center": [1e11, 0, 0], "radius": 100}}],
    }
    c = certify(np.array([doc["start"], doc["goal"]], float), scene(**doc))
    assert not c.ok and c.min_clearance == pytest.approx(-101.0)
    assert c.limits["tol_clearance"] < 1e-2  # was 1e-9 x the 3.5e12 m diagonal = 3.5 km


def test_tolerances_do_not_grow_with_the_bounds() -> None:
    path = np.array([[100, 500, 100], [900, 500, 100]], float)
    ob = [{"sphere": {"center": [500, 530, 100], "radius": 10}}]
    small = scene(margin=5.0, vehicle={"radius": 1.0}, obstacles=ob)
    big = scene(bounds={"min": [-1e9] * 3, "max": [1e9] * 3}, margin=5.0,
                vehicle={"radius": 1.0}, obstacles=ob)  # fmt: skip
    a, b = certify(path, small), certify(path, big)
    for key in ("tol_clearance", "tol_endpoint"):
        assert a.limits[key] == b.limits[key]
    assert a.limits["tol_clearance"] == tolerances(small, 900.0)[0]
    assert a.min_clearance == b.min_clearance and a.ok and b.ok


@pytest.mark.parametrize(
    ("bounds", "radius", "message"),
    [
        ([-1e200, 1e200], 1.0, "bounds: extent overflows (sum of (max - min)^2 must be a finite"),
        ([-1e155, 1e155], 1.0, "bounds: extent overflows"),
        ([1e16, 1e16 + 1e6], 1.0, "bounds: coordinates up to 1e+16 m leave a precision of 2 m, "
                                  "more than 0.001 of vehicle.radius + margin = 1, got {"),
    ],
)  # fmt: skip
def test_bounds_that_overflow_or_lose_precision_are_refused(
    bounds: list[float], radius: float, message: str
) -> None:
    lo, hi = bounds
    doc = {
        "version": 1,
        "name": "huge",
        "bounds": {"min": [lo] * 3, "max": [hi] * 3},
        "start": [lo] * 3,
        "goal": [hi] * 3,
        "vehicle": {"radius": radius},
    }
    with pytest.raises(SceneError) as err:
        scene_from_dict(doc)
    text = str(err.value)
    assert "\n" not in text and text.startswith(message)


@pytest.mark.parametrize(("radius", "ok"), [(0.5, True), (0.1, False), (0.0, True)])
def test_the_precision_rule_at_its_threshold(radius: float, ok: bool) -> None:
    """At 2^40 m the doubles are 2^-12 = 2.4e-4 m apart: 1e-3 x radius must cover that."""
    x = 2.0**40
    doc = {
        "version": 1,
        "name": "far",
        "bounds": {"min": [x] * 3, "max": [x + 1000] * 3},
        "start": [x + 1] * 3,
        "goal": [x + 999] * 3,
        "vehicle": {"radius": radius},
    }
    if ok:
        scene_from_dict(doc)  # radius 0: no vehicle size to lose precision against
    else:
        with pytest.raises(SceneError, match=r"more than 0.001 of vehicle.radius \+ margin = 0.1"):
            scene_from_dict(doc)


# ---------------------------------------------------------------------------------------------
# The loader's start/goal check through the broad phase
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("inside", [True, False])
def test_start_and_goal_checks_on_many_obstacles(inside: bool) -> None:
    rng = np.random.default_rng(5)
    c = rng.uniform(0, 1000, (5000, 3))
    r = rng.uniform(1, 5, 5000)
    obstacles = [
        {"sphere": {"center": ci.tolist(), "radius": float(ri)}}
        for ci, ri in zip(c, r, strict=True)
    ]
    obstacles += [{"box": {"center": ci.tolist(), "size": [3, 4, 5], "rpy_deg": [0, 0, 30]}}
                  for ci in rng.uniform(0, 1000, (3000, 3))]  # fmt: skip
    k = 3777
    start = (c[k] + [0, 0, r[k] + (1.0 if inside else 2.5)]).tolist()  # inflation 2
    doc = {
        "version": 1, "name": "many", "bounds": {"min": [0, 0, 0], "max": [1000, 1000, 1000]},
        "start": start, "goal": [999.0, 999.0, 999.0], "margin": 1.0, "vehicle": {"radius": 1.0},
        "obstacles": obstacles,
    }  # fmt: skip
    built = [
        ob for ob in scene(**{**doc, "obstacles": obstacles[:1], "start": [999, 1, 999]}).obstacles
    ]
    assert built  # (the same loader builds the obstacles)
    dist, which = min_signed_distance(
        scene_from_dict({**doc, "obstacles": obstacles, "start": [999.0, 1.0, 999.0]}).obstacles,
        np.array([start]),
    )
    if inside:
        assert dist[0] < 2.0 and which[0] == k
        with pytest.raises(
            SceneError, match=rf"^start: inside obstacles\[{k}\] \(sphere\) inflated"
        ):
            scene_from_dict(doc)
    else:
        assert dist[0] >= 2.0
        assert len(scene_from_dict(doc).obstacles) == 8000
