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
from trajopt.world.obstacles import rotation_from_rpy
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
    st.one_of(st.just(0.0), st.floats(1e-3, 3.0)),  # (a 1e-54 m vehicle is refused: bounds)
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
    assert c.ok == (c.min_clearance >= margin - c.limits["tol_clearance"])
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
# Rigorous clearance: tangent paths pass, penetrations between samples fail
# ---------------------------------------------------------------------------------------------
SCALE = math.sqrt(1000**2 + 1000**2 + 500**2)  # bounds diagonal of make_scene


def old_sampled_clearance(scene: Any, pts: np.ndarray) -> float:
    """What a samples-only certificate sees: the clearance at the dense samples (margin / 10)."""
    h = scene.margin / 10
    fine = np.concatenate(
        [line(p, q, math.ceil(np.linalg.norm(q - p) / h) + 1) for p, q in itertools.pairwise(pts)]
    )
    return float(min_signed_distance(scene.obstacles, fine)[0].min()) - scene.vehicle.radius


def unit(v: Any) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


@settings(max_examples=40, deadline=None)
@given(
    st.floats(10.0, 200.0),
    st.floats(0.0, 5.0),
    st.floats(1.0, 60.0),
    st.floats(0, 2 * math.pi),
    st.floats(-0.5, 0.5),
    st.floats(0.05, 0.95),
)
def test_polyline_tangent_to_an_inflated_sphere_is_ok(
    r: float, radius: float, margin: float, phi: float, tilt: float, where: float
) -> None:
    centre = np.array([500.0, 500.0, 250.0])
    normal = np.array([math.cos(phi), math.sin(phi), 0.0])
    along = unit(np.cross(normal, [0.0, 0.0, 1.0]) + tilt * np.array([0.0, 0.0, 1.0]))
    touch = centre + (r + radius + margin) * normal  # the line touches the inflated ball here
    a, b = touch - where * 300 * along, touch + (1 - where) * 300 * along
    scene = make_scene(
        start=a.tolist(),
        goal=b.tolist(),
        margin=margin,
        vehicle={"radius": radius},
        obstacles=[{"sphere": {"center": centre.tolist(), "radius": r}}],
    )
    c = certify(np.array([a, touch, b]), scene)  # the touch point is even a vertex...
    assert c.ok, c.violations
    c = certify(np.array([a, b]), scene)  # ...or not
    assert c.ok, c.violations
    assert c.min_clearance == pytest.approx(margin, abs=1e-9 * SCALE)
    assert margin - 1e-9 * SCALE <= c.clearance_lower_bound <= c.min_clearance


@settings(max_examples=40, deadline=None)
@given(
    st.tuples(st.floats(40, 300), st.floats(40, 300), st.floats(40, 200)),
    st.floats(0, 90),
    st.floats(1.0, 60.0),
    st.floats(-0.9, 0.9),
    st.floats(0.0, 1.5),
    st.sampled_from(["face", "edge"]),
)
def test_polyline_tangent_to_an_inflated_box_is_ok(
    size: tuple, yaw: float, margin: float, y0: float, beta: float, where: str
) -> None:
    size_ = np.array(size)
    hx, hy, hz = size_ / 2
    centre = np.array([500.0, 500.0, 250.0])
    radius = 0.5
    rho = margin + radius
    if where == "face":  # in the plane x = hx + rho, any direction within the face's extent
        p0 = np.array([hx + rho, y0 * hy, 0.0])
        w = np.array([0.0, math.cos(beta), math.sin(beta)])
        half = 0.9 * min(hy * (1 - abs(y0)), hz) / 2
    else:  # across the edge x = hx, z = hz at distance rho; direction (1, 0, -1) tilted by beta
        p0 = np.array([hx + rho / math.sqrt(2), y0 * hy, hz + rho / math.sqrt(2)])
        w = unit([math.cos(beta) / math.sqrt(2), math.sin(beta), -math.cos(beta) / math.sqrt(2)])
        half = 120.0
    rot = rotation_from_rpy(np.array([0.0, 0.0, yaw]))
    a, b = centre + rot @ (p0 - half * w), centre + rot @ (p0 + half * w)
    scene = make_scene(  # the scene's start and goal stay away: an end on the margin is refused
        margin=margin,
        vehicle={"radius": radius},
        obstacles=[
            {"box": {"center": centre.tolist(), "size": list(size), "rpy_deg": [0, 0, yaw]}}
        ],
    )
    c = certify(np.array([a, b]), scene)
    assert [v.split(":")[0] for v in c.violations] == ["start", "goal"]
    assert c.min_clearance == pytest.approx(margin, abs=1e-9 * SCALE)
    assert c.min_clearance - c.clearance_lower_bound <= 1e-9 * SCALE


@pytest.mark.parametrize("kind", ["sphere", "box-edge", "cylinder"])
def test_polyline_penetrating_between_samples_is_not_ok(kind: str) -> None:
    margin, radius = 40.0, 2.0
    delta = 1e-6 * SCALE  # penetration of the margin
    h = margin / 10
    length = 300.0
    n = math.ceil(length / h)
    k = n // 2
    centre = np.array([500.0, 500.0, 250.0])
    x_dir = np.array([1.0, 0.0, 0.0])
    w = np.array([0.0, 1.0, 0.0])  # direction of flight
    if kind == "sphere":
        ob = {"sphere": {"center": centre.tolist(), "radius": 100.0}}
        closest = centre + (100.0 + radius + margin - delta) * x_dir
    elif kind == "box-edge":  # the edge x = z = 50 along y, passed across at 45 degrees
        ob = {"box": {"center": centre.tolist(), "size": [100, 300, 100]}}
        e = unit([1.0, 0.0, 1.0])
        closest = centre + np.array([50.0, 0.0, 50.0]) + (radius + margin - delta) * e
        w = unit([1.0, 0.0, -1.0])
    else:  # a vertical cylinder, passed horizontally
        ob = {"cylinder": {"center": centre[:2].tolist(), "radius": 80.0, "z": [0, 400]}}
        closest = centre + (80.0 + radius + margin - delta) * x_dir
    # the closest approach falls in the middle of a sampling interval
    a = closest - (k + 0.5) * (length / n) * w
    b = a + length * w
    scene = make_scene(
        start=a.tolist(),
        goal=b.tolist(),
        margin=margin,
        vehicle={"radius": radius},
        obstacles=[ob],
    )
    pts = np.array([a, b])
    assert old_sampled_clearance(scene, pts) >= margin  # the samples alone miss it
    c = certify(pts, scene)
    assert not c.ok
    assert c.violations == [f"min_clearance {c.min_clearance:.6g} < margin {margin:.6g}"]
    assert c.min_clearance == pytest.approx(margin - delta, abs=1e-9 * SCALE)
    assert c.worst["min_clearance"]["point"] == pytest.approx(closest.tolist(), abs=0.05)


def random_obstacle(kind: str, rng: np.random.Generator, dim: int, moving: bool) -> Any:
    from trajopt.world.obstacles import (
        Box,
        Circle,
        Cylinder,
        Polygon,
        Polyhedron,
        Rectangle,
        Sphere,
    )

    c = rng.uniform(300, 700, dim)
    size = rng.uniform(20, 150)
    vel = rng.normal(0, 5, dim) if moving else None
    if dim == 2:
        if kind == "sphere":
            return Circle(c, size, velocity=vel)
        if kind == "box":
            return Rectangle(c, rng.uniform(20, 200, 2), angle_deg=rng.uniform(0, 90), velocity=vel)
        return Polygon(c + rng.uniform(-size, size, (7, 2)), velocity=vel)
    if kind == "sphere":
        return Sphere(c, size, velocity=vel)
    if kind == "box":
        return Box(c, rng.uniform(20, 200, 3), rng.uniform(0, 90, 3), velocity=vel)
    if kind == "cylinder":
        return Cylinder(c[:2], size, [c[2] - size, c[2] + size], velocity=vel)
    return Polyhedron(c + rng.uniform(-size, size, (8, 3)), velocity=vel)


def brute_segment_min(ob: Any, a: np.ndarray, b: np.ndarray, ta: float, tb: float) -> float:
    """Dense sampling of phi(x(u), t(u)), then a second dense pass around the best sample."""
    u = np.linspace(0.0, 1.0, 10001)
    for _ in range(3):
        x = a + u[:, None] * (b - a)
        vals = signed_distance(ob, x, ta + u * (tb - ta))
        i = int(np.argmin(vals))
        du = u[1] - u[0]
        u = np.linspace(max(0.0, u[i] - 2 * du), min(1.0, u[i] + 2 * du), 2001)
    return float(vals.min())


@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from(["sphere", "box", "cylinder", "polyhedron"]),
    st.sampled_from([2, 3]),
    st.booleans(),
    st.integers(0, 2**32 - 1),
)
def test_exact_segment_minimum_matches_dense_brute_force(
    kind: str, dim: int, moving: bool, seed: int
) -> None:
    from trajopt.certificate import _segment_minimum

    rng = np.random.default_rng(seed)
    if dim == 2 and kind == "cylinder":
        kind = "polyhedron"
    ob = random_obstacle(kind, rng, dim, moving)
    m = 4
    xa = rng.uniform(100, 900, (m, dim))
    xb = np.where(rng.random((m, 1)) < 0.5, rng.uniform(100, 900, (m, dim)), 1000 - xa)
    ta = rng.uniform(0, 20, m) if moving else None
    tb = ta + rng.uniform(0, 60, m) if ta is not None else None
    truth = [
        brute_segment_min(
            ob, xa[k], xb[k], 0.0 if ta is None else ta[k], 0.0 if tb is None else tb[k]
        )
        for k in range(m)
    ]
    tol = 1e-10 * 1500
    for closed_form in (True, False):
        start = (math.inf, xa[0], 0.0, None, -1)
        res = _segment_minimum(
            [ob], xa, xb, ta, tb, start, np.zeros(m), np.ones(m), tol, closed_form=closed_form
        )
        best = min(truth)  # within ~1e-9 above the true minimum
        assert res.lower <= best + 1e-9  # a lower bound
        assert best - 1e-6 <= res.value <= best + tol  # an attained value, within tol of the min
        assert res.value - res.lower <= tol * (1 + 1e-9)
        if closed_form and kind == "sphere":
            assert res.value == res.lower
        # the reported point attains the value
        t_at = 0.0 if res.time is None else res.time
        assert signed_distance(ob, res.point, t_at)[0] == pytest.approx(res.value, abs=1e-9)


@settings(max_examples=15, deadline=None)
@given(
    st.lists(
        st.tuples(st.sampled_from(["sphere", "box", "cylinder", "polyhedron"]), st.booleans()),
        min_size=1,
        max_size=4,
    ),
    st.integers(0, 2**32 - 1),
    st.floats(3.0, 30.0),
)
def test_moving_obstacles_polyline_minimum_matches_space_time_sampling(
    obs: list, seed: int, cruise: float
) -> None:
    rng = np.random.default_rng(seed)
    built = [random_obstacle(kind, rng, 3, moving) for kind, moving in obs]
    w = np.vstack([[20, 20, 100], rng.uniform(150, 850, (3, 3)), [980, 980, 300]])
    scene = make_scene(
        start=w[0].tolist(),
        goal=w[-1].tolist(),
        vehicle={"cruise_speed": cruise},
        obstacles=[ob.to_dict() for ob in built],
    )
    c = certify(w, scene)
    times = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(w, axis=0), axis=1))]) / cruise
    truth = min(
        brute_segment_min(ob, w[k], w[k + 1], times[k], times[k + 1])
        for ob in scene.obstacles
        for k in range(len(w) - 1)
    )
    assert c.timing == "cruise_speed" or not any(ob.moving for ob in scene.obstacles)
    assert truth - 1e-6 <= c.min_clearance <= truth + 1e-10 * SCALE + 1e-9
    assert c.clearance_lower_bound <= truth + 1e-9
    assert c.min_clearance - c.clearance_lower_bound <= 1e-9 * SCALE
    where = c.worst["min_clearance"]
    ob = scene.obstacles[where["obstacle"]]
    t = 0.0 if where["time"] is None else where["time"]
    assert signed_distance(ob, np.array(where["point"]), t)[0] == pytest.approx(c.min_clearance)
    assert where["param"] / cruise == pytest.approx(t, abs=1e-9) or where["time"] is None


def closest_on_curve(curve: Any, centre: np.ndarray) -> tuple[float, float]:
    """``(distance, s)`` of the point of ``curve`` nearest to ``centre`` (dense + bounded refine)."""
    from scipy.optimize import minimize_scalar

    s = np.linspace(0.0, 1.0, 100001)
    d = np.linalg.norm(curve(s) - centre, axis=1)
    i = int(np.argmin(d))
    res = minimize_scalar(
        lambda x: float(np.linalg.norm(curve(x) - centre)),
        bounds=(s[max(i - 1, 0)], s[min(i + 1, len(s) - 1)]),
        method="bounded",
        options={"xatol": 1e-13},
    )
    return float(res.fun), float(res.x)


@pytest.mark.parametrize("bend", [0.0, 1.0])
def test_curve_grazing_between_samples_is_caught_by_the_refinement(bend: float) -> None:
    margin, radius, r = 40.0, 2.0, 20.0
    tol = 1e-4 * (margin + radius)  # the curve tolerance: tied to the inflation, not the world
    # a cubic, straight (bend 0) or curved, its closest approach in the middle of an interval
    ctrl = np.array([[200, 300, 250], [400, 400 + 200 * bend, 250], [600, 400 + 200 * bend, 250],
                     [800, 300, 250]], float)  # fmt: skip
    curve = PiecewiseBezier([ctrl])
    speed = 3 * np.max(np.linalg.norm(np.diff(ctrl, axis=0), axis=1))
    n = math.ceil(speed / (margin / 10))
    s_mid = (n // 2 + 0.5) / n
    p, tangent = curve(s_mid), unit(curve(s_mid, 1))
    away = unit(np.cross(tangent, [0.0, 0.0, 1.0]))
    if float(np.dot(away, curve(s_mid, 2))) > 0:  # the ball on the convex side
        away = -away
    results, scenes = {}, {}
    for label, dip in (("tangent", 0.0), ("grazing", 2 * tol), ("clear", -1e-3)):
        centre = p + away * (r + radius + margin - dip)
        d, _ = closest_on_curve(curve, centre)
        scene = make_scene(
            start=ctrl[0].tolist(),
            goal=ctrl[-1].tolist(),
            margin=margin,
            vehicle={"radius": radius},
            obstacles=[{"sphere": {"center": centre.tolist(), "radius": r}}],
        )
        c = certify(curve, scene)
        truth = d - r - radius
        assert c.clearance_lower_bound <= truth + 1e-9 <= c.min_clearance + 1e-8
        samples = curve(np.linspace(0.0, 1.0, n + 1))
        sampled = float(np.min(np.linalg.norm(samples - centre, axis=1))) - r - radius
        assert sampled > margin  # the dense samples alone never see the dip
        results[label], scenes[label] = c, scene
    assert results["tangent"].ok and results["clear"].ok, results["tangent"].violations
    assert results["tangent"].clearance_lower_bound >= margin - tol
    assert results["tangent"].n_refined > 0
    assert results["tangent"].limits["tol_clearance"] == pytest.approx(tol)
    g = results["grazing"]
    assert not g.ok and g.violations == [f"min_clearance {g.min_clearance:.6g} < margin 40"]
    assert g.min_clearance < margin - tol
    # the refinement cap turns "not yet certified" into a violation, never into ok
    capped = certify(curve, scenes["tangent"], max_refine=10)
    assert not capped.ok and capped.n_refined <= 10
    assert capped.violations[0].startswith("clearance: could not be certified: lower bound ")
    assert capped.min_clearance >= margin - tol


@settings(max_examples=20, deadline=None)
@given(
    st.lists(st.tuples(shapes, point, st.floats(5, 150)), min_size=1, max_size=4),
    st.lists(point, min_size=4, max_size=7),
    st.sampled_from([0.0, 5.0, 30.0]),
    st.integers(0, 2**32 - 1),
)
def test_curve_lower_bound_holds_and_the_clearance_verdict_is_rigorous(
    obs: list, ctrl: list, margin: float, seed: int
) -> None:
    from trajopt.world.obstacles import Box, Cylinder, Polyhedron, Sphere

    rng = np.random.default_rng(seed)
    built: list[Any] = []
    for kind, c, size in obs:
        if kind == "sphere":
            built.append(Sphere(c, size))
        elif kind == "box":
            built.append(Box(c, [size, size / 2, size * 1.5], rng.uniform(0, 90, 3)))
        elif kind == "cylinder":
            built.append(Cylinder(c[:2], size, [c[2] - size, c[2] + size]))
        else:
            built.append(Polyhedron(c + rng.uniform(-size, size, (6, 3))))
    curve = BSplineCurve(np.array(ctrl), degree=3)
    try:
        scene = make_scene(margin=margin, obstacles=[ob.to_dict() for ob in built])
    except ValueError:
        assume(False)
    c = certify(curve, scene)
    fine = float(min_signed_distance(scene.obstacles, curve(np.linspace(0.0, 1.0, 20001)))[0].min())
    assert c.clearance_lower_bound <= fine + 1e-9 <= c.min_clearance + c.spacing / 2 + 1e-9
    certified = c.clearance_lower_bound >= margin - c.limits["tol_clearance"]
    assert certified == (
        not any(v.startswith(("min_clearance", "clearance")) for v in c.violations)
    )
    if certified:  # never certified with a point below the margin (beyond the tolerance)
        assert fine >= margin - c.limits["tol_clearance"] - 1e-9
    elif c.min_clearance >= margin - c.limits["tol_clearance"]:
        assert any(v.startswith("clearance: could not be certified") for v in c.violations)


def test_curve_bounds_and_altitude_by_the_convex_hull_then_subdivision() -> None:
    h = 1e-3 * SCALE  # default spacing without a margin
    u_grid = np.linspace(0.0, 1.0, 200_001)

    def samples_of(curve: PiecewiseBezier, ctrl: np.ndarray) -> np.ndarray:
        n = math.ceil(3 * np.max(np.linalg.norm(np.diff(ctrl, axis=0), axis=1)) / h)
        return curve(np.linspace(0.0, 1.0, n + 1))

    # altitude: control points below the band, the curve inside it (min z 58.0093 at u 0.435)
    ctrl = np.array([[100, 500, 100], [300, 500, 30], [700, 500, 60], [900, 500, 100]], float)
    curve = PiecewiseBezier([ctrl])
    zmin = float(curve(u_grid)[:, 2].min())
    kw: dict[str, Any] = {"start": [100, 500, 100], "goal": [900, 500, 100]}
    inside = certify(curve, make_scene(altitude=[zmin - 1.0, 400], **kw))
    assert inside.ok, inside.violations
    assert 0.0 < inside.altitude_lower_bound <= 1.0 <= inside.altitude_margin
    assert inside.n_refined > 0  # the hull test alone failed
    lo = zmin + 1e-7  # the curve leaves the open band by 1e-7 between samples
    assert float(samples_of(curve, ctrl)[:, 2].min()) > lo
    dip = certify(curve, make_scene(altitude=[lo, 400], **kw))
    assert not dip.ok and dip.altitude_margin <= 0.0
    assert dip.violations == [
        f"altitude: z {dip.worst['altitude']['point'][2]:.6g} not in ({lo:.6g}, 400)"
    ]
    assert (
        certify(curve, make_scene(altitude=[lo, 400], **kw), max_refine=3)
        .violations[0]
        .startswith("altitude: could not be certified")
    )
    easy = certify(curve, make_scene(altitude=[20, 400], **kw))  # control points inside already
    assert easy.ok and easy.n_refined == 0 and easy.altitude_lower_bound == pytest.approx(10.0)

    # workspace box: a bulge past y_max between samples, by 50 tolerances
    ctrl = np.array([[100, 500, 100], [300, 1100, 100], [700, 970, 100], [900, 500, 100]], float)
    curve = PiecewiseBezier([ctrl])
    ymax = float(curve(u_grid)[:, 1].max())
    for top, ok in ((ymax + 1.0, True), (ymax - 5e-8 * SCALE, False)):
        scene = make_scene(bounds={"min": [0, 0, 0], "max": [1000, top, 500]}, **kw)
        assert float(samples_of(curve, ctrl)[:, 1].max()) < top
        c = certify(curve, scene)
        assert c.ok == ok, c.violations
        assert c.bounds_lower_bound <= top - ymax + 1e-9
        if not ok:
            assert c.violations[0].startswith("bounds: outside the workspace by ")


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
    # the Hermite interpolant's own figures: within (w h)^2 / 12 = 5e-6 of the circle's
    assert c.max_speed == pytest.approx(v, rel=1e-5)
    assert c.max_accel == pytest.approx(v * v / r, rel=1e-5)
    assert c.max_curvature == pytest.approx(1 / r, rel=1e-5)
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
    assert joined.clearance_lower_bound == traj.clearance_lower_bound
    assert (
        joined.limits["tol_clearance"]
        == traj.limits["tol_clearance"]
        >= fast.limits["tol_clearance"]  # equal here: margin + radius = 0 leaves the ulps alone
    )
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


# ---------------------------------------------------------------------------------------------
# Structured verdicts
# ---------------------------------------------------------------------------------------------
def _verdict_cases() -> dict[str, tuple[Any, Any, dict[str, Any], list[tuple[str, bool]]]]:
    """``name: (object, scene, certify kwargs, [(limit, certified), ...])``."""
    sphere = {"sphere": {"center": [500, 500, 100], "radius": 50, "label": "radar-1"}}
    ball = {"sphere": {"center": [500, 340, 100], "radius": 20, "velocity": [0, 4, 0]}}
    ends = {"start": [100, 500, 100], "goal": [900, 500, 100]}
    line_ = np.array([ends["start"], ends["goal"]], float)
    climb = np.array([[500, 500, 100], [800, 500, 100 + 300 * math.tan(math.radians(20))]])
    corner = np.array([[300, 300, 250], [500, 500, 250], [700, 300, 250]], float)
    # a straight line written as one cubic piece (so the curve refinement certifies it), passing
    # the ball at margin + h / 4: the samples are clear of the margin, the first bounds are not
    margin, h = 20.0, 2.0
    d = 50.0 + 1.0 + margin + h / 4
    cubic = BSplineCurve(line([100, 500 - d, 100], [900, 500 - d, 100], 4), degree=3)
    return {
        "clearance": (
            line_,
            make_scene(**ends, margin=20, obstacles=[sphere]),
            {},
            [("clearance", True)],
        ),
        "clearance not certified": (
            cubic,
            make_scene(
                start=[100, 500 - d, 100],
                goal=[900, 500 - d, 100],
                margin=margin,
                vehicle={"radius": 1.0},
                obstacles=[sphere],
            ),
            {"max_refine": 0},
            [("clearance", False)],
        ),
        "bounds": (
            np.array([[10, 10, 100], [1010, 500, 100], [990, 990, 100]], float),
            make_scene(),
            {},
            [("bounds", True)],
        ),
        "altitude": (
            np.array([[10, 10, 100], [500, 500, 40], [990, 990, 100]], float),
            make_scene(altitude=[50, 400]),
            {},
            [("altitude", True)],
        ),
        "endpoints": (
            np.array([[980, 990, 100], [10, 10, 100]], float),
            make_scene(),
            {},
            [("start", True), ("goal", True)],
        ),
        "timing": (line_, make_scene(**ends, obstacles=[ball]), {}, [("timing", False)]),
        "pitch": (
            climb,
            make_scene(
                start=climb[0].tolist(), goal=climb[1].tolist(), vehicle={"max_pitch_deg": 15}
            ),
            {},
            [("max_pitch_deg", True)],
        ),
        "turn and curvature": (
            corner,
            make_scene(
                start=corner[0].tolist(),
                goal=corner[-1].tolist(),
                vehicle={"max_turn_deg": 45, "min_turn_radius": 10},
            ),
            {},
            [("max_turn_deg", True), ("max_curvature", True)],
        ),
    }


@pytest.mark.parametrize("name", list(_verdict_cases()))
def test_every_violation_is_a_value_of_the_vocabulary(name: str) -> None:
    from trajopt.core.verdict import LIMITS, Violation

    obj, scene, kw, expected = _verdict_cases()[name]
    c = certify(obj, scene, **kw)
    details = c.violation_details
    assert [(v.limit, v.certified) for v in details] == expected, c.violations
    assert all(isinstance(v, Violation) and v.limit in LIMITS for v in details)
    assert [v.message for v in details] == c.violations and c.ok is (not details)
    verdicts = c.verdicts()
    for v in details:
        assert verdicts[v.limit] == v.verdict
    assert all(verdicts[k] in ("ok", "not checked") for k in verdicts if k not in dict(expected))
    v = details[0]
    lim = c.limits
    if v.limit == "clearance" and v.certified:  # a point breaks it: the figure, where it is
        assert v.value == c.min_clearance < lim["margin"] == v.bound
        assert v.where == c.worst["min_clearance"] and v.where["label"] == "radar-1"
    elif v.limit == "clearance":  # no point breaks it: the bound that failed, and the table says so
        assert c.min_clearance >= lim["margin"] and v.value == c.clearance_lower_bound < v.bound
        rows = {r[0]: r[3] for r in c.summary_rows()}
        assert rows["min_clearance"] == "ok" and rows["clearance_lower_bound"] == "NOT CERTIFIED"
        assert certify(obj, scene).ok  # with refinements allowed it certifies
    elif v.limit == "bounds":
        assert v.value == c.bounds_margin == pytest.approx(-10.0) and v.bound == 0.0
        assert v.where is not None and v.where["point"] == pytest.approx([1010, 500, 100])
    elif v.limit == "altitude":
        assert v.value == c.altitude_margin == pytest.approx(-10.0) and v.bound == 0.0
    elif v.limit == "start":
        assert [w.value for w in details] == [c.start_error, c.goal_error]
        assert all(w.bound == lim["tol_endpoint"] for w in details)
    elif v.limit == "timing":
        assert v.value is None and v.bound is None and c.timing == "untimed"
    elif v.limit == "max_pitch_deg":
        assert v.value == c.max_pitch_deg == pytest.approx(20.0) and v.bound == 15.0
        assert v.where == c.worst["max_pitch_deg"]
    else:
        assert v.value == c.max_turn_deg == pytest.approx(90.0) and v.bound == 45.0
        assert details[1].value == math.inf and details[1].bound == pytest.approx(0.1)
        assert details[1].where is not None and details[1].where.get("corner") is True
    assert v.describe().startswith(f"{v.verdict} {v.limit}: ")
    assert Certificate.from_dict(c.to_dict()) == c


@settings(max_examples=30, deadline=None)
@given(st.lists(point, min_size=2, max_size=5), st.sampled_from([0.0, 20.0]))
def test_violated_limits_follow_the_documented_rule(pts: list, margin: float) -> None:
    """The limits named by ``violation_details`` are exactly those whose figure breaks the rule."""
    scene = make_scene(
        margin=margin,
        altitude=[30, 470],
        vehicle={"max_pitch_deg": 25, "max_turn_deg": 60, "min_turn_radius": 50},
        obstacles=[{"sphere": {"center": [500, 500, 250], "radius": 120}}],
    )
    c = certify(np.array(pts), scene)
    lim, rtol = c.limits, 1e-9
    expect = set()
    if min(c.min_clearance, c.clearance_lower_bound) < margin - lim["tol_clearance"]:
        expect.add("clearance")
    if c.bounds_lower_bound < -lim["tol_bounds"]:
        expect.add("bounds")
    if c.altitude_lower_bound is not None and c.altitude_lower_bound <= 0.0:
        expect.add("altitude")
    for end in ("start", "goal"):
        if getattr(c, f"{end}_error") > lim["tol_endpoint"]:
            expect.add(end)
    for name in ("max_pitch_deg", "max_turn_deg", "max_curvature"):
        if getattr(c, name) > lim[name] * (1 + rtol):
            expect.add(name)
    assert {v.limit for v in c.violation_details} == expect
    assert len(c.violation_details) == len(expect)  # one violation per limit
    assert [v.message for v in c.violation_details] == c.violations
    assert c.ok is (not expect)
    for v in c.violation_details:
        assert v.certified == (
            v.limit != "clearance" or c.min_clearance < margin - lim["tol_clearance"]
        )


def test_certificate_refuses_an_inconsistent_verdict() -> None:
    import dataclasses

    from trajopt.core.verdict import Violation

    pts = np.array([[10, 10, 100], [1010, 500, 100], [990, 990, 100]], float)
    c = certify(pts, make_scene())
    assert not c.ok
    with pytest.raises(InvalidParameterError, match=r"Certificate\.ok"):
        dataclasses.replace(c, ok=True)
    with pytest.raises(InvalidParameterError, match=r"Certificate\.violations"):
        dataclasses.replace(c, violations=[])
    with pytest.raises(InvalidParameterError, match=r"Certificate\.violation_details"):
        dataclasses.replace(c, violation_details=("bounds: outside",))
    with pytest.raises(
        InvalidParameterError, match=r"Violation.limit: must be one of .*'clearence'"
    ):
        Violation("clearence", 0.0, 1.0, None, True, "x")
    with pytest.raises(InvalidParameterError, match=r"Violation\.certified"):
        Violation("clearance", 0.0, 1.0, None, 1, "x")  # type: ignore[arg-type]
    extra = Violation("max_speed", None, 12.0, None, False, "max_speed: no trajectory")
    more = c.with_violations([extra])
    assert more.violation_details[-1] == extra and more.violations[-1] == extra.message
    assert c.with_violations([]) == c
    ok = certify(np.array([[10, 10, 100], [990, 990, 100]], float), make_scene())
    assert ok.ok and not ok.with_violations([extra]).ok
    with pytest.raises(InvalidParameterError, match=r"certificate\.limits: required key"):
        Certificate.from_dict({k: v for k, v in ok.to_dict().items() if k != "limits"})


def test_combine_keeps_the_structured_verdict() -> None:
    ball = {"sphere": {"center": [500, 340, 100], "radius": 20, "velocity": [0, 4, 0]}}
    path = np.array([[100, 500, 100], [900, 500, 100]], float)
    kw: dict[str, Any] = {"start": [100, 500, 100], "goal": [900, 500, 100], "obstacles": [ball]}
    scene = make_scene(**kw, vehicle={"cruise_speed": 8, "max_speed": 8})  # passes behind it
    t = np.linspace(0, 80, 81)
    pos = path[0] + (t / 80)[:, None] * (path[1] - path[0])
    tr = SampledTrajectory(t, pos, np.tile([10.0, 0, 0], (81, 1)), np.zeros((81, 3)))
    fast, traj = certify(path, scene), certify(tr, scene)
    assert fast.ok
    joined = combine(fast, traj)
    assert [v.limit for v in joined.violation_details] == ["clearance", "max_speed"]
    assert joined.violation_details[0].where == joined.worst["min_clearance"]
    assert joined.violation_details[1].value == pytest.approx(10.0)
    assert joined.verdicts()["clearance"] == "violated"
