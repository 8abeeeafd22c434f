"""The independent certificate: invariants against closed forms."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from trajopt.certificate import Certificate, certify, combine
from trajopt.core.curve import BSplineCurve, PiecewiseBezier
from trajopt.core.errors import InvalidParameterError
from trajopt.core.path import Path
from trajopt.core.trajectory import SampledTrajectory
from trajopt.world.reference import min_signed_distance, signed_distance
from trajopt.world.scene import scene_from_dict

RESULT_KEYS = {
    "ok",
    "min_clearance",
    "max_pitch_deg",
    "max_turn_deg",
    "max_curvature",
    "max_speed",
    "max_accel",
    "violations",
}


def make_scene(**over: Any) -> Any:
    """A 3D 1000 x 1000 x 500 m scene from (10, 10, 100) to (990, 990, 100); keys overridable."""
    doc: dict[str, Any] = {
        "version": 1,
        "name": "test",
        "bounds": {"min": [0, 0, 0], "max": [1000, 1000, 500]},
        "start": [10, 10, 100],
        "goal": [990, 990, 100],
    }
    vehicle = over.pop("vehicle", None)
    doc.update(over)
    if vehicle is not None:
        doc["vehicle"] = vehicle
    return scene_from_dict(doc)


def line(a: Any, b: Any, n: int = 2) -> np.ndarray:
    return np.asarray(a, float) + np.linspace(0, 1, n)[:, None] * (
        np.asarray(b, float) - np.asarray(a, float)
    )


point = st.tuples(st.floats(20, 980), st.floats(20, 980), st.floats(20, 480)).map(np.array)


# ---------------------------------------------------------------------------------------------
# Straight lines, climbs, corners
# ---------------------------------------------------------------------------------------------
@settings(max_examples=30, deadline=None)
@given(point, point, st.integers(2, 6))
def test_straight_segment_in_empty_scene(a: np.ndarray, b: np.ndarray, n: int) -> None:
    assume(np.linalg.norm(b - a) > 1.0)
    scene = make_scene(start=a.tolist(), goal=b.tolist())
    for obj in (line(a, b, n), BSplineCurve(line(a, b, 5)), Path(line(a, b))):
        c = certify(obj, scene)
        assert c.max_turn_deg == pytest.approx(0.0, abs=1e-6)
        assert c.max_curvature == pytest.approx(0.0, abs=1e-9)
        pitch = math.degrees(math.atan2(abs(b[2] - a[2]), math.hypot(b[0] - a[0], b[1] - a[1])))
        assert c.max_pitch_deg == pytest.approx(pitch, abs=1e-7)
        assert c.min_clearance == math.inf and c.ok, c.violations
        assert c.max_speed is None and c.max_accel is None


@settings(max_examples=20, deadline=None)
@given(st.floats(1.0, 60.0), st.floats(0, 2 * math.pi))
def test_pitch_of_a_known_climb(gamma: float, heading: float) -> None:
    a = np.array([500.0, 500.0, 100.0])
    horiz = 300.0
    b = a + np.array(
        [
            horiz * math.cos(heading),
            horiz * math.sin(heading),
            horiz * math.tan(math.radians(gamma)),
        ]
    )
    assume(b[2] < 480)
    scene = make_scene(start=a.tolist(), goal=b.tolist(), vehicle={"max_pitch_deg": gamma + 0.5})
    c = certify(np.array([a, b]), scene)
    assert c.max_pitch_deg == pytest.approx(gamma, abs=1e-9)
    assert c.ok
    tight = make_scene(start=a.tolist(), goal=b.tolist(), vehicle={"max_pitch_deg": gamma - 0.5})
    c = certify(np.array([a, b]), tight)
    assert not c.ok and c.violations[0].startswith("max_pitch_deg ")


@settings(max_examples=20, deadline=None)
@given(st.floats(0.5, 179.0))
def test_polyline_turn_is_the_3d_angle_and_corners_have_infinite_curvature(theta: float) -> None:
    v = np.array([1.0, 0.0, 0.0])
    th = math.radians(theta)
    w = np.array([math.cos(th), math.sin(th) * 0.6, math.sin(th) * 0.8])  # a turn in a tilted plane
    mid = np.array([500.0, 500.0, 250.0])
    pts = np.array([mid - 200 * v, mid, mid + 200 * w])
    scene = make_scene(
        start=pts[0].tolist(), goal=pts[-1].tolist(), vehicle={"max_turn_deg": 179.5}
    )
    c = certify(pts, scene)
    assert c.max_turn_deg == pytest.approx(theta, abs=1e-7)
    np.testing.assert_allclose(c.worst["max_turn_deg"]["point"], mid)
    assert c.max_curvature == math.inf and c.worst["max_curvature"]["point"] == pytest.approx(
        mid.tolist()
    )
    assert c.ok  # no turn radius limit
    limited = make_scene(
        start=pts[0].tolist(),
        goal=pts[-1].tolist(),
        vehicle={"max_turn_deg": theta / 2, "min_turn_radius": 10},
    )
    c = certify(pts, limited)
    assert any(v.startswith("max_turn_deg ") for v in c.violations)
    assert any(v.startswith("max_curvature inf > 1/min_turn_radius") for v in c.violations)


def test_collinear_and_repeated_waypoints_are_not_corners() -> None:
    pts = np.array([[10, 10, 100], [300, 300, 100], [300, 300, 100], [990, 990, 100]], float)
    c = certify(pts, make_scene(vehicle={"min_turn_radius": 50}))
    assert c.max_turn_deg < 1e-6 and c.max_curvature == 0.0 and c.ok


# ---------------------------------------------------------------------------------------------
# Clearance
# ---------------------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(
    st.floats(5.0, 200.0),
    st.floats(0.0, 150.0),
    st.floats(0, 2 * math.pi),
    st.floats(0.0, 3.0),
    st.sampled_from([0.0, 5.0, 40.0]),
)
def test_grazing_a_sphere_matches_the_closed_form(
    r: float, gap: float, phi: float, radius: float, margin: float
) -> None:
    centre = np.array([500.0, 500.0, 250.0])
    normal = np.array([math.cos(phi), math.sin(phi), 0.0])  # closest approach direction
    along = np.array([-math.sin(phi), math.cos(phi), 0.0])
    d = r + gap  # distance of the line from the centre
    a, b = centre + d * normal - 300 * along, centre + d * normal + 300 * along
    scene = make_scene(
        start=a.tolist(),
        goal=b.tolist(),
        margin=margin,
        vehicle={"radius": radius},
        obstacles=[{"sphere": {"center": centre.tolist(), "radius": r, "label": "ball"}}],
    )
    c = certify(np.array([a, b]), scene)
    exact = d - r - radius
    assert exact - 1e-9 <= c.min_clearance <= exact + c.spacing / 2
    assert c.clearance_lower_bound <= exact + 1e-9
    assert c.clearance_lower_bound >= c.min_clearance - c.spacing / 2 - 1e-9
    expect_h = margin / 10 if margin else 1e-3 * math.sqrt(1000**2 + 1000**2 + 500**2)
    assert c.spacing <= expect_h * (1 + 1e-12)
    assert c.worst["min_clearance"]["label"] == "ball" and c.worst["min_clearance"]["obstacle"] == 0
    assert c.ok == (c.min_clearance >= margin - 1e-9 * 1500)
    if not c.ok:
        assert c.violations == [f"min_clearance {c.min_clearance:.6g} < margin {margin:.6g}"]


boxes = st.tuples(
    st.floats(100, 900),
    st.floats(100, 900),
    st.floats(100, 400),
    st.floats(20, 200),
    st.floats(20, 200),
    st.floats(20, 200),
    st.floats(0, 90),
)


@settings(max_examples=25, deadline=None)
@given(st.lists(boxes, min_size=1, max_size=4), st.lists(point, min_size=2, max_size=5))
def test_clearance_lower_bound_holds_against_a_denser_sampling(obs: list, pts: list) -> None:
    obstacles = [
        {"box": {"center": [x, y, z], "size": [sx, sy, sz], "rpy_deg": [0, 0, yaw]}}
        for x, y, z, sx, sy, sz, yaw in obs
    ]
    poly = np.array(pts)
    scene_doc = {"obstacles": obstacles, "margin": 30.0}
    try:
        scene = make_scene(**scene_doc, start=[1, 1, 1], goal=[999, 999, 499])
    except ValueError:
        assume(False)
    c = certify(poly, scene)
    fine = np.concatenate([line(p, q, 2000) for p, q in itertools.pairwise(poly)])
    dense, _ = min_signed_distance(scene.obstacles, fine)
    fine_min = float(dense.min())  # exact min <= fine_min <= exact min + fine_h / 2
    fine_h = float(np.max(np.linalg.norm(np.diff(poly, axis=0), axis=1))) / 1999
    assert c.clearance_lower_bound <= fine_min + 1e-9
    assert c.min_clearance >= fine_min - fine_h / 2 - 1e-9
    assert c.min_clearance - c.clearance_lower_bound <= c.spacing / 2 + 1e-9


shapes = st.sampled_from(["sphere", "box", "cylinder", "polyhedron"])


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.tuples(shapes, point, st.floats(5, 150), st.booleans()), min_size=1, max_size=5),
    st.integers(0, 2**32 - 1),
)
def test_culled_nearest_matches_brute_force(obs: list, seed: int) -> None:
    from trajopt.certificate import _nearest
    from trajopt.world.obstacles import Box, Cylinder, Polyhedron, Sphere

    rng = np.random.default_rng(seed)
    built = []
    for kind, c, size, moves in obs:
        vel = rng.normal(0, 3, 3) if moves else None
        if kind == "sphere":
            built.append(Sphere(c, size, velocity=vel))
        elif kind == "box":
            built.append(Box(c, [size, size / 2, size * 1.5], rng.uniform(0, 90, 3), velocity=vel))
        elif kind == "cylinder":
            built.append(Cylinder(c[:2], size, [c[2] - size, c[2] + size], velocity=vel))
        else:
            built.append(Polyhedron(c + rng.uniform(-size, size, (6, 3)), velocity=vel))
    pts = rng.uniform([0, 0, 0], [1000, 1000, 500], (300, 3))
    pts[:20] = np.array([ob.aabb(0.0)[0] for ob in built])[rng.integers(0, len(built), 20)] + 1.0
    for times in (None, rng.uniform(0, 50, 300)):
        value, i, j = _nearest(built, pts, times)
        brute, _ = min_signed_distance(built, pts, 0.0 if times is None else times)
        assert value == pytest.approx(float(brute.min()), abs=1e-9)
        t_i = 0.0 if times is None else times[i : i + 1]
        assert brute[i] == pytest.approx(value, abs=1e-9)  # point i and obstacle j attain it
        assert signed_distance(built[j], pts[i : i + 1], t_i)[0] == pytest.approx(value, abs=1e-9)


def test_curve_clearance_and_bezier_corner() -> None:
    centre = np.array([500.0, 500.0, 100.0])
    scene = make_scene(
        start=[100, 500, 100],
        goal=[900, 500, 100],
        margin=10,
        obstacles=[{"sphere": {"center": centre.tolist(), "radius": 50}}],
    )
    arc = BSplineCurve([[100, 500, 100], [300, 700, 100], [700, 700, 100], [900, 500, 100]])
    c = certify(arc, scene)
    s = np.linspace(0, 1, 20001)
    truth = float(np.min(np.linalg.norm(arc(s) - centre, axis=1)) - 50)
    assert c.clearance_lower_bound <= truth + 1e-9 <= c.min_clearance + 1e-6 + 1e-9
    assert c.min_clearance - truth <= c.spacing / 2
    assert c.ok and math.isfinite(c.max_curvature)
    kinked = PiecewiseBezier(
        [line([100, 500, 100], [500, 600, 100], 4), line([500, 600, 100], [900, 500, 100], 4)]
    )
    c = certify(
        kinked,
        make_scene(start=[100, 500, 100], goal=[900, 500, 100], vehicle={"min_turn_radius": 1}),
    )
    assert c.max_curvature == math.inf and not c.ok
    assert c.max_turn_deg == pytest.approx(2 * math.degrees(math.atan2(100, 400)), abs=1e-6)


# ---------------------------------------------------------------------------------------------
# Curvature of curves
# ---------------------------------------------------------------------------------------------
@settings(max_examples=10, deadline=None)
@given(st.floats(20.0, 400.0), st.floats(0.5, 1.9))
def test_curvature_of_a_circle_arc_spline(r: float, sweep: float) -> None:
    from scipy.interpolate import make_interp_spline

    th = np.linspace(0.0, sweep * math.pi, 80)
    pts = np.c_[500 + r * np.cos(th), 500 + r * np.sin(th), np.full_like(th, 200.0)]
    dth = sweep * math.pi  # d theta / d s: clamp the interpolant with the exact end tangents
    ends = [r * dth * np.array([-math.sin(x), math.cos(x), 0.0]) for x in (th[0], th[-1])]
    spl = make_interp_spline(th / th[-1], pts, k=3, bc_type=([(1, ends[0])], [(1, ends[1])]))
    curve = BSplineCurve(spl.c, degree=3, knots=spl.t)
    scene = make_scene(
        start=pts[0].tolist(), goal=pts[-1].tolist(), vehicle={"min_turn_radius": r * 0.99}
    )
    c = certify(curve, scene)
    assert c.max_curvature == pytest.approx(1.0 / r, rel=2e-3)
    assert c.max_pitch_deg == pytest.approx(0.0, abs=1e-9)
    assert c.ok, c.violations
    tight = make_scene(
        start=pts[0].tolist(), goal=pts[-1].tolist(), vehicle={"min_turn_radius": r * 1.05}
    )
    assert any(v.startswith("max_curvature ") for v in certify(curve, tight).violations)


def test_curvature_2d_quarter_circle_bezier() -> None:
    k = 4 / 3 * (math.sqrt(2) - 1)  # the classic cubic approximation of a quarter circle
    r = 100.0
    seg = np.array([[r, 0], [r, k * r], [k * r, r], [0, r]]) + 200
    scene = scene_from_dict(
        {
            "version": 1,
            "name": "2d",
            "bounds": {"min": [0, 0], "max": [400, 400]},
            "start": seg[0].tolist(),
            "goal": seg[-1].tolist(),
            "obstacles": [{"circle": {"center": [200, 200], "radius": 90}}],
        }
    )
    c = certify(PiecewiseBezier([seg]), scene)
    assert c.max_pitch_deg is None and c.altitude_margin is None
    assert c.max_curvature == pytest.approx(1 / r, rel=0.03)  # the approximation is within ~2 %
    assert c.min_clearance == pytest.approx(10.0, abs=0.03)


# ---------------------------------------------------------------------------------------------
# Trajectories
# ---------------------------------------------------------------------------------------------
def circle_trajectory(r: float, v: float, n: int = 400) -> SampledTrajectory:
    w = v / r
    t = np.linspace(0.0, math.pi / w, n)
    th = w * t - math.pi / 2
    pos = np.c_[500 + r * np.cos(th), 500 + r * np.sin(th), np.full(n, 100.0)]
    vel = np.c_[-r * w * np.sin(th), r * w * np.cos(th), np.zeros(n)]
    acc = np.c_[-r * w * w * np.cos(th), -r * w * w * np.sin(th), np.zeros(n)]
    return SampledTrajectory(t, pos, vel, acc)


@settings(max_examples=15, deadline=None)
@given(st.floats(30.0, 300.0), st.floats(1.0, 40.0))
def test_trajectory_speed_accel_curvature_against_analytic(r: float, v: float) -> None:
    tr = circle_trajectory(r, v)
    scene = make_scene(
        start=tr.position[0].tolist(),
        goal=tr.position[-1].tolist(),
        vehicle={"max_speed": v * 1.01, "max_accel": v * v / r * 1.01},
    )
    c = certify(tr, scene)
    assert c.max_speed == pytest.approx(v, rel=1e-5)
    assert c.max_accel == pytest.approx(v * v / r, rel=1e-9)
    assert c.max_curvature == pytest.approx(1 / r, rel=1e-9)
    assert c.ok, c.violations
    slow = make_scene(
        start=tr.position[0].tolist(),
        goal=tr.position[-1].tolist(),
        vehicle={"max_speed": v * 0.9, "max_accel": v * v / r * 0.9},
    )
    viol = certify(tr, slow).violations
    assert [x.split()[0] for x in viol] == ["max_speed", "max_accel"]


def test_rest_to_rest_trajectory() -> None:
    a = 2.0
    t = np.linspace(0.0, 10.0, 51)
    x = np.where(t <= 5, a * t**2 / 2, 50 - a * (10 - t) ** 2 / 2)
    v = np.where(t <= 5, a * t, a * (10 - t))
    acc = np.where(t < 5, a, -a)
    z = np.zeros_like(t)
    tr = SampledTrajectory(t, np.c_[100 + x, 100 + z, 100 + z], np.c_[v, z, z], np.c_[acc, z, z])
    scene = make_scene(start=[100, 100, 100], goal=[150, 100, 100], vehicle={"min_turn_radius": 10})
    c = certify(tr, scene)
    assert c.max_speed == pytest.approx(10.0, rel=1e-9) and c.max_accel == pytest.approx(2.0)
    assert c.max_curvature == 0.0 and c.max_turn_deg < 1e-6 and c.ok, c.violations


def test_moving_obstacles_are_timed() -> None:
    # the vehicle flies x = 100 .. 900 at y = 500 at 10 m/s; a ball starting at y = 100 moves up
    # at 4 m/s and reaches the line at x = 500 exactly when the vehicle does (t = 40 s).
    ball = {"sphere": {"center": [500, 340, 100], "radius": 20, "velocity": [0, 4, 0]}}
    path = np.array([[100, 500, 100], [900, 500, 100]], float)
    kw: dict[str, Any] = {"start": [100, 500, 100], "goal": [900, 500, 100], "obstacles": [ball]}
    untimed = certify(path, make_scene(**kw))
    assert untimed.timing == "untimed" and not untimed.ok
    assert untimed.violations[-1].startswith("timing: 1 moving obstacle(s)")
    timed = certify(path, make_scene(**kw, vehicle={"cruise_speed": 10}))
    assert timed.timing == "cruise_speed"
    assert timed.min_clearance == pytest.approx(-20.0, abs=timed.spacing)
    assert timed.worst["min_clearance"]["time"] == pytest.approx(40.0, abs=0.5)
    assert not timed.ok
    fast = certify(path, make_scene(**kw, vehicle={"cruise_speed": 40}))  # long gone at t = 10 s
    assert fast.ok and fast.min_clearance > 90
    t = np.linspace(0, 80, 81)
    pos = path[0] + (t / 80)[:, None] * (path[1] - path[0])
    tr = SampledTrajectory(t, pos, np.tile([10.0, 0, 0], (81, 1)), np.zeros((81, 3)))
    traj = certify(tr, make_scene(**kw))
    assert traj.timing == "trajectory"
    assert traj.min_clearance == pytest.approx(-20.0, abs=0.5)
    assert traj.clearance_lower_bound <= -20.0
    joined = combine(fast, traj)  # the trajectory's timing wins over the cruise-speed one
    assert joined.min_clearance == traj.min_clearance and not joined.ok
    assert joined.kind == "polyline+trajectory" and joined.max_speed == pytest.approx(10.0)


# ---------------------------------------------------------------------------------------------
# Bounds, altitude, endpoints, misuse, output
# ---------------------------------------------------------------------------------------------
def test_bounds_altitude_and_endpoint_violations() -> None:
    scene = make_scene(altitude=[50, 400])
    good = np.array([[10, 10, 100], [500, 500, 300], [990, 990, 100]], float)
    assert certify(good, scene).ok
    low = np.array([[10, 10, 100], [500, 500, 40], [990, 990, 100]], float)
    c = certify(low, scene)
    assert c.altitude_margin == pytest.approx(-10.0)
    assert c.violations == ["altitude: z 40 not in (50, 400)"]
    on_band = np.array([[10, 10, 100], [500, 500, 50], [990, 990, 100]], float)
    assert not certify(on_band, scene).ok  # the band is open
    out = np.array([[10, 10, 100], [1010, 500, 100], [990, 990, 100]], float)
    c = certify(out, scene)
    assert c.bounds_margin == pytest.approx(-10.0)
    assert c.violations == ["bounds: outside the workspace by 10 at [1010, 500, 100]"]
    short = np.array([[10, 10, 100], [980, 990, 100]], float)
    c = certify(short, scene)
    assert c.goal_error == pytest.approx(10.0) and c.violations == [
        "goal: 10 m from the scene goal"
    ]
    c = certify(short[::-1], scene)
    assert [v.split(":")[0] for v in c.violations] == ["start", "goal"]


def test_misuse_raises() -> None:
    scene = make_scene()
    with pytest.raises(InvalidParameterError, match="2D but the scene is 3D"):
        certify(np.zeros((3, 2)), scene)
    with pytest.raises(InvalidParameterError, match="cannot certify a dict"):
        certify({}, scene)
    with pytest.raises(InvalidParameterError, match="spacing"):
        certify(np.zeros((2, 3)), scene, spacing=0.0)
    with pytest.raises(InvalidParameterError, match="finite"):
        certify(np.array([[0, 0, 0], [1, np.nan, 0]]), scene)


def test_sample_cap_and_explicit_spacing() -> None:
    scene = make_scene()
    pts = np.array([[10, 10, 100], [990, 990, 100]], float)
    c = certify(pts, scene, spacing=1.0)
    assert c.spacing <= 1.0 and c.n_samples == math.ceil(np.linalg.norm(pts[1] - pts[0])) + 1
    capped = certify(pts, scene, spacing=1e-3, max_samples=1000)
    assert capped.n_samples <= 1001 and capped.spacing == pytest.approx(
        np.linalg.norm(pts[1] - pts[0]) / 1000, rel=1e-3
    )
    lone = certify(np.array([[10, 10, 100]]), make_scene(goal=[10, 10, 100]))
    assert lone.ok and lone.n_samples == 1 and lone.max_turn_deg == 0.0


def test_trajopt_certify_is_callable_in_any_import_order() -> None:
    import subprocess
    import sys

    code = (
        "import numpy as np, trajopt\n"
        "import trajopt.results  # loads the submodule trajopt.certificate first; the name trajopt.certify stays the function\n"
        "from trajopt.world.scene import scene_from_dict\n"
        "s = scene_from_dict({'version': 1, 'name': 'x', 'bounds': {'min': [0, 0], 'max': [9, 9]},"
        " 'start': [1, 1], 'goal': [8, 8]})\n"
        "assert trajopt.certify(np.array([[1.0, 1.0], [8.0, 8.0]]), s).ok\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_certificate_output() -> None:
    scene = make_scene(
        margin=20,
        vehicle={"max_pitch_deg": 10},
        obstacles=[{"sphere": {"center": [500, 500, 100], "radius": 50, "label": "radar-1"}}],
    )
    c = certify(np.array([[10, 10, 100], [500, 530, 100], [990, 990, 100]], float), scene)
    assert isinstance(c, Certificate) and not c.ok
    d = c.to_dict()
    assert RESULT_KEYS <= set(d) and d["violations"] == c.violations
    assert d["worst"]["min_clearance"]["label"] == "radar-1"
    rows = c.summary_rows()
    assert all(len(r) == 4 and all(isinstance(x, str) for x in r) for r in rows)
    verdicts = {r[0]: r[3] for r in rows}
    assert verdicts["min_clearance"] == "VIOLATED" and verdicts["max_pitch_deg"] == "ok"
    assert verdicts["max_speed"] == "-"
    with pytest.raises(AttributeError):
        c.ok = True  # type: ignore[misc]
