"""Formation: paper 000's forces by hand, the follower QP rollout by its certificates."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from trajopt.core.errors import InvalidParameterError, SceneError
from trajopt.core.trajectory import SampledTrajectory
from trajopt.formation import (
    ApfParams,
    FormationOptions,
    attraction,
    coupling,
    fly_formation,
    ideal_points,
    repulsion,
)
from trajopt.formation.check import check_separation
from trajopt.world.collision import CollisionChecker
from trajopt.world.obstacles import Box, Sphere, pack_obstacles
from trajopt.world.scene import scene_from_dict

P = ApfParams(k0=5.0, c=0.1, m=1e10, attract_threshold=1.0, dead_zone=10.0, influence=250.0)


# ------------------------------------------------------------------ forces by hand
def test_attraction_beyond_and_within_threshold() -> None:
    f = attraction(np.zeros(3), np.array([3.0, 4.0, 0.0]), P)
    assert np.allclose(f, [3.0, 4.0, 0.0])  # k0 * (3, 4, 0) / 5
    assert np.array_equal(attraction(np.zeros(3), np.array([0.5, 0.0, 0.0]), P), np.zeros(3))


@pytest.mark.parametrize(
    ("dx", "expected"),
    [
        (50.0, [0.1, 0.0, 0.0]),  # too close (< d - lambda = 90): repulsive, away from the leader
        (90.0, [0.0, 0.0, 0.0]),  # d - lambda <= dx: dead zone
        (105.0, [0.0, 0.0, 0.0]),  # dead zone
        (110.0, [-0.1, 0.0, 0.0]),  # d + lambda <= dx: attractive, towards the leader
        (400.0, [-0.1, 0.0, 0.0]),
    ],
)
def test_coupling_dead_zone_three_cases(dx: float, expected: list[float]) -> None:
    f = coupling(np.array([dx, 0.0, 0.0]), np.zeros(3), 100.0, P)
    assert np.allclose(f, expected, atol=1e-15)


def _sphere_query(x: list[float]) -> tuple[np.ndarray, np.ndarray]:
    cc = CollisionChecker(pack_obstacles([Sphere([0.0, 0.0, 0.0], 100.0)], 3))
    idx, dist, grad = cc.obstacles_near(np.array(x), 1e6)
    assert idx.tolist() == [0]
    return dist, grad


def test_repulsion_band_beyond_inside_sphere() -> None:
    # band: phi = 50 (R_r < d_i = 150 <= R_r + Delta R): m * (x - x_o) / d_i
    dist, grad = _sphere_query([0.0, 150.0, 0.0])
    assert dist[0] == pytest.approx(50.0)
    assert np.allclose(repulsion(dist, grad, P), [0.0, 1e10, 0.0])
    # beyond: phi = 300 > Delta R
    dist, grad = _sphere_query([300.0 + 100.0, 0.0, 0.0])
    assert np.array_equal(repulsion(dist, grad, P), np.zeros(3))
    # inside the threat (d_i = 80 < R_r = 100): strongest, never zero: m (1 + 20 / 250) n
    dist, grad = _sphere_query([0.0, 0.0, 80.0])
    f = repulsion(dist, grad, P)
    assert np.allclose(f, [0.0, 0.0, 1e10 * (1.0 + 20.0 / 250.0)])
    assert np.linalg.norm(f) > 1e10


def test_repulsion_uses_the_surface_of_a_box_not_its_centre() -> None:
    cc = CollisionChecker(pack_obstacles([Box([0.0, 0.0, 0.0], [2000.0, 200.0, 200.0])], 3))
    # 100 m above the top face, 900 m from the centre horizontally: in the band of the surface
    x = np.array([900.0, 0.0, 200.0])
    _idx, dist, grad = cc.obstacles_near(x, 1e6)
    assert dist[0] == pytest.approx(100.0)
    assert np.allclose(repulsion(dist, grad, P), [0.0, 0.0, 1e10])  # the face normal


def test_ideal_points_rotate_with_yaw_and_pitch() -> None:
    delta = np.array([-150.0, -150.0, -150.0])
    north = ideal_points(np.zeros((1, 3)), np.array([[0.0, 10.0, 0.0]]), delta)
    # body x -> +y, body y (left) -> -x, z up
    assert np.allclose(north[0], [150.0, -150.0, -150.0])
    s = math.sqrt(0.5)
    climb = ideal_points(np.zeros((1, 3)), np.array([[10.0, 0.0, 10.0]]), delta)
    # heading east climbing 45 deg: body x -> (s, 0, s), body z -> (-s, 0, s)
    expected = (
        -150.0 * np.array([s, 0, s]) - 150.0 * np.array([0, 1, 0]) - 150.0 * np.array([-s, 0, s])
    )
    assert np.allclose(climb[0], expected)
    assert np.allclose(np.linalg.norm(climb[0]), np.linalg.norm(delta))


def test_bad_gains_are_refused_naming_the_field() -> None:
    with pytest.raises(InvalidParameterError, match=r"formation\.influence"):
        ApfParams(influence=0.0)
    with pytest.raises(InvalidParameterError, match=r"formation\.facets"):
        FormationOptions(facets=3)


# ------------------------------------------------------------------ flights
def _scene(obstacles: list[dict], followers: list[list[float]], separation: float = 30.0) -> object:
    return scene_from_dict(
        {
            "version": 1,
            "name": "formation-test",
            "bounds": {"min": [0, -1000, 0], "max": [4000, 1000, 800]},
            "altitude": [20, 780],
            "start": [100, 0, 400],
            "goal": [3900, 0, 400],
            "margin": 20,
            "vehicle": {
                "radius": 1,
                "max_pitch_deg": 20,
                "min_turn_radius": 150,
                "max_speed": 30,
                "max_accel": 5,
                "cruise_speed": 20,
            },
            "obstacles": obstacles,
            "formation": {
                "followers": [{"offset": o} for o in followers],
                "separation": separation,
            },
        }
    )


def _straight_leader(
    x0: float = 100.0, x1: float = 3900.0, speed: float = 20.0
) -> SampledTrajectory:
    n = 60
    t = np.linspace(0.0, (x1 - x0) / speed, n)
    pos = np.c_[np.linspace(x0, x1, n), np.zeros(n), np.full(n, 400.0)]
    vel = np.tile([speed, 0.0, 0.0], (n, 1))
    return SampledTrajectory(t, pos, vel, np.zeros((n, 3)))


FOUR = [[-60.0, 60.0, 0.0], [-60.0, -60.0, 0.0], [-120.0, 0.0, 40.0], [-120.0, 0.0, -40.0]]


def test_four_followers_avoid_a_threat_with_certificates() -> None:
    # the right follower's ideal line passes 40 m from the sphere's surface: inside the band
    sc = _scene([{"sphere": {"center": [2000, -160, 400], "radius": 60}}], FOUR)
    res = fly_formation(_straight_leader(300.0, 3900.0), sc, dt=0.5, influence=80.0)
    m = res.metrics
    assert m["slack_steps"] == 0 and m["fallback_steps"] == 0
    assert m["min_distance_before"] < 80.0  # the baseline enters the band ...
    assert m["min_distance_after"] > m["min_distance_before"]  # ... the APF keeps further away
    assert m["min_distance_after"] >= sc.inflation
    for tr in res.followers:
        assert tr.certificate is not None and tr.certificate.ok, tr.certificate.violations
        assert np.all(np.isfinite(tr.trajectory.position))
    assert res.separation is not None and res.separation.ok
    assert res.separation.lower_bound >= 30.0
    assert res.status.value == "ok"


def test_determinism_and_an_independent_solver_agree() -> None:
    sc = _scene([{"sphere": {"center": [1500, -160, 400], "radius": 60}}], FOUR[:2])
    lead = _straight_leader(100.0, 2500.0)
    a = fly_formation(lead, sc, dt=0.5, influence=80.0, certify=False)
    b = fly_formation(lead, sc, dt=0.5, influence=80.0, certify=False)
    for fa, fb in zip(a.followers, b.followers, strict=True):
        assert fa.trajectory == fb.trajectory
    c = fly_formation(lead, sc, dt=0.5, influence=80.0, certify=False, solver="clarabel")
    for fa, fc in zip(a.followers, c.followers, strict=True):
        assert np.max(np.abs(fa.trajectory.position - fc.trajectory.position)) < 1e-2


def test_squeezed_follower_stays_feasible_through_slack_and_is_flagged() -> None:
    # the follower starts between two threats whose inflated zones overlap: no feasible point
    obstacles = [
        {"sphere": {"center": [60, -60 - 25, 400], "radius": 10}},
        {"sphere": {"center": [60, -60 + 25, 400], "radius": 10}},
    ]
    sc = _scene(obstacles, [[-40.0, -60.0, 0.0]])
    res = fly_formation(_straight_leader(100.0, 1500.0), sc, dt=0.5, influence=50.0)
    tr = res.followers[0]
    assert res.metrics["slack_steps"] > 0
    assert "slack" in set(tr.status.tolist())
    assert res.status.value != "ok"
    assert np.all(np.isfinite(tr.trajectory.position)) and np.all(
        np.isfinite(tr.trajectory.velocity)
    )
    # the hard limits hold even on the flagged steps; the certificate reports the clearance
    assert np.linalg.norm(tr.trajectory.acceleration, axis=1).max() <= 5.0 * (1 + 1e-9)
    assert np.linalg.norm(tr.trajectory.velocity, axis=1).max() <= 30.0 * (1 + 1e-9)
    assert tr.certificate is not None and not tr.certificate.ok
    assert "clearance" in [v.limit for v in tr.certificate.violation_details]


def test_moving_obstacle_crossing_the_formation() -> None:
    # a threat flies head-on through the formation at 6 m/s, on the right follower's line
    obstacles = [{"sphere": {"center": [2600, -50, 400], "radius": 40, "velocity": [-6, 0, 0]}}]
    sc = _scene(obstacles, FOUR[:2])
    res = fly_formation(_straight_leader(100.0, 2600.0), sc, dt=0.5, influence=100.0)
    assert res.metrics["min_distance_before"] < 0.0  # the baseline is hit
    assert res.metrics["slack_steps"] == 0
    for tr in res.followers:
        assert tr.certificate is not None and tr.certificate.ok, tr.certificate.violations
        assert tr.distance_after.min() >= sc.inflation
    assert res.separation is not None and res.separation.ok


def test_a_threat_chasing_a_follower_across_the_formation_is_never_silent() -> None:
    # from the side at 4 m/s: the repulsion pushes the right follower across the formation, the
    # threat follows, and separation cannot always be kept -- then the steps are flagged
    obstacles = [{"sphere": {"center": [1400, -332, 400], "radius": 40, "velocity": [0, 4, 0]}}]
    sc = _scene(obstacles, FOUR[:2])
    res = fly_formation(_straight_leader(100.0, 2600.0), sc, dt=0.5, influence=60.0)
    assert res.separation is not None
    for tr in res.followers:  # the clearance to the moving threat holds throughout
        assert tr.certificate is not None and tr.certificate.ok, tr.certificate.violations
    if not res.separation.ok:
        assert res.metrics["slack_steps"] > 0 and res.status.value != "ok"


def test_check_separation_certifies_and_finds_violations() -> None:
    t = np.linspace(0.0, 10.0, 11)
    a = SampledTrajectory(
        t, np.c_[t * 10, 0 * t, 0 * t], np.tile([10.0, 0, 0], (11, 1)), np.zeros((11, 3))
    )
    b = SampledTrajectory(
        t, np.c_[t * 10, 0 * t + 50, 0 * t], np.tile([10.0, 0, 0], (11, 1)), np.zeros((11, 3))
    )
    ok = check_separation([a, b], 40.0, spacing=1.0)
    assert ok.ok and ok.lower_bound <= 50.0 + 1e-9 and ok.min_distance == pytest.approx(50.0)
    bad = check_separation([a, b], 60.0, spacing=1.0)
    assert not bad.ok and bad.verdict == "violated"


def test_follower_closer_than_separation_is_refused_at_load() -> None:
    with pytest.raises(SceneError, match=r"formation\.followers\[0\]\.offset"):
        _scene([], [[-20.0, 0.0, 0.0]], separation=30.0)


def test_cli_refuses_the_scene_in_one_line(tmp_path, capsys) -> None:
    from trajopt.cli import main

    d = json.loads(json.dumps(_scene([], [[-60.0, 0.0, 0.0]]).to_dict()))
    d["formation"]["followers"][0]["offset"] = [-10, 0, 0]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    assert main(["formation", str(path), "--out", str(tmp_path / "f.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "formation.followers[0].offset" in err[0]


def test_cli_formation_then_check(tmp_path) -> None:
    from trajopt.cli import main

    sc = _scene([], [[-60.0, 60.0, 0.0], [-60.0, -60.0, 0.0]])
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(sc.to_dict()))
    out = tmp_path / "formation.json"
    assert main(["formation", str(path), "--planner", "rrt-connect", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert len(data["followers"]) == 2
    assert all(f["certificate"]["ok"] for f in data["followers"])
    assert main(["check", str(path), str(out)]) == 0
    # a follower moved onto the leader: check must fail on the separation
    data["followers"][0]["trajectory"] = data["trajectory"]
    out.write_text(json.dumps(data))
    assert main(["check", str(path), str(out)]) == 1
