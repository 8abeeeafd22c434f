"""``trajopt bench smoothing``: the Drake peer's protocol and pure logic, and the harness.

Drake is not installed by ``make test`` (its wheels need Python >= 3.12; ``make drake-env``
creates the peer's own venv), so no test here needs pydrake: the JSON protocol is tested by a
round trip, the child script's numpy logic by importing it (it imports pydrake only inside the
functions that solve), its request loop by running it under this interpreter (where the solve
fails cleanly as data), and the harness with a fake peer.  No timing is asserted.
"""

from __future__ import annotations

import json
import py_compile
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.interpolate import BSpline

from trajopt.bench import _drake_child as child
from trajopt.bench import drake_peer
from trajopt.bench.drake_peer import PeerOptions, PeerSolution, decode_response, encode_request
from trajopt.bench.records import RunLog
from trajopt.core.errors import BackendUnavailableError, InvalidParameterError

SCENE_2D = {
    "version": 1,
    "name": "tiny-2d",
    "bounds": {"min": [0, 0], "max": [50, 50]},
    "start": [2, 2],
    "goal": [48, 48],
    "margin": 0.5,
    "vehicle": {"radius": 0.5, "max_speed": 5, "max_accel": 3},
    "obstacles": [
        {"circle": {"center": [25, 25], "radius": 5}},
        {"rectangle": {"center": [10, 30], "size": [4, 2], "angle_deg": 30}},
        {"polygon": {"vertices": [[35, 5], [40, 5], [38, 10]]}},
    ],
}


def _scene(d=SCENE_2D):
    from trajopt.world.scene import scene_from_dict

    return scene_from_dict(d)


def _fake_answer(path, vmax=5.0, amax=3.0, status="ok"):
    """A response as the child would send it: the peer's initial guess, on the path."""
    ctrl, t0 = child.initial_guess(np.asarray(path, float), 20, vmax, amax)
    return {
        "id": 7,
        "status": status,
        "is_success": status == "ok",
        "solution_result": "kSolutionFound" if status == "ok" else "kIterationLimit",
        "solver": "SNOPT",
        "solver_info": 1,
        "solve_time_s": 0.5,
        "solve_cpu_s": 0.4,
        "build_time_s": 0.01,
        "plant_time_s": 0.0,
        "duration": 3 * t0,
        "degree": 3,
        "knots": child.clamped_uniform_knots(20).tolist(),
        "control_points": ctrl.tolist(),
        "cost": 1.0,
    }


# --------------------------------------------------------------------------- #
# Protocol
# --------------------------------------------------------------------------- #


def test_request_round_trip_carries_scene_path_and_options():
    scene = _scene()
    path = np.array([[2.0, 2.0], [10.0, 40.0], [48.0, 48.0]])
    opts = PeerOptions(samples=50, buffer=0.25)
    line = encode_request(scene, path, opts, rid=3)
    assert line.endswith("\n") and line.count("\n") == 1
    req = json.loads(line)
    assert req["op"] == "solve" and req["id"] == 3
    assert req["scene"] == json.loads(json.dumps(scene.to_dict()))
    np.testing.assert_array_equal(req["path"], path)
    assert req["options"]["samples"] == 50 and req["options"]["buffer"] == 0.25
    # the child accepts exactly these options
    assert child.merged_options(req["options"])["num_control_points"] == 20
    assert set(req["options"]) == set(child.DEFAULTS)


def test_request_refuses_movers_and_bad_paths():
    d = json.loads(json.dumps(SCENE_2D))
    d["obstacles"].append({"circle": {"center": [5, 40], "radius": 1, "velocity": [1, 0]}})
    with pytest.raises(InvalidParameterError, match="moves"):
        encode_request(d, [[2, 2], [48, 48]])
    with pytest.raises(InvalidParameterError, match="shape"):
        encode_request(SCENE_2D, [[2, 2, 2], [48, 48, 48]])
    with pytest.raises(InvalidParameterError, match=r"kto\.buffer"):
        PeerOptions(buffer=-1)
    with pytest.raises(InvalidParameterError, match=r"kto\.solver"):
        PeerOptions(solver="gurobi")


def test_response_round_trip_rebuilds_the_spline_exactly():
    path = [[2.0, 2.0], [10.0, 40.0], [48.0, 48.0]]
    ans = _fake_answer(path)
    sol = decode_response(json.dumps(ans))
    assert isinstance(sol, PeerSolution) and sol.is_success and sol.has_curve
    curve = sol.curve()
    np.testing.assert_allclose(curve(0.0), path[0])
    np.testing.assert_allclose(curve(1.0), path[-1])
    traj = sol.trajectory(per_span=2)
    big_t = ans["duration"]
    assert traj.duration == pytest.approx(big_t)
    # the Hermite cubic through samples at every knot is the spline itself
    t = np.random.default_rng(0).uniform(0, big_t, 200)
    np.testing.assert_allclose(traj(t), curve(t / big_t), atol=1e-9)
    np.testing.assert_allclose(traj(t, 1), curve(t / big_t, 1) / big_t, atol=1e-9)
    np.testing.assert_allclose(traj(t, 2), curve(t / big_t, 2) / big_t**2, atol=1e-8)
    # rest to rest
    np.testing.assert_allclose(traj(np.array([0.0, big_t]), 1), 0.0, atol=1e-12)


def test_response_without_curve_and_malformed_lines():
    sol = decode_response({"status": "error", "message": "boom", "id": 1})
    assert sol.status == "error" and not sol.has_curve and sol.message == "boom"
    ans = _fake_answer([[2, 2], [48, 48]])
    ans["control_points"][3][0] = None  # a NaN on the wire
    assert not decode_response(ans).has_curve
    from trajopt.core.errors import TrajoptError

    with pytest.raises(TrajoptError, match="malformed"):
        decode_response("{not json")
    with pytest.raises(TrajoptError, match="status"):
        decode_response("[1, 2]")


# --------------------------------------------------------------------------- #
# The child script, without pydrake
# --------------------------------------------------------------------------- #


def test_child_script_compiles_and_imports_no_trajopt():
    py_compile.compile(str(drake_peer.CHILD), doraise=True)
    text = drake_peer.CHILD.read_text()
    assert "import trajopt" not in text and "from trajopt" not in text


def test_child_loop_answers_every_line_as_json():
    """Under this interpreter (no pydrake) every request still gets one JSON answer."""
    lines = ['{"op": "hello", "id": 1}', "{broken", '{"op": "nope", "id": 3}']
    out = subprocess.run(
        [sys.executable, str(drake_peer.CHILD)],
        input="\n".join(lines) + "\n",
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    answers = [json.loads(x) for x in out.stdout.splitlines()]
    assert [a["id"] for a in answers] == [1, None, 3]
    assert answers[0]["status"] in ("ok", "error")
    assert answers[1]["status"] == "error" and answers[2]["status"] == "error"
    assert "unknown op" in answers[2]["message"]


def test_child_knots_and_derivative_maps_match_scipy():
    n, p = 20, 3
    knots = child.clamped_uniform_knots(n, p)
    from trajopt.core.curve import BSplineCurve

    ctrl = np.random.default_rng(1).normal(size=(n, 3))
    np.testing.assert_allclose(BSplineCurve(ctrl).knots, knots)
    spl = BSpline(knots, ctrl, p)
    s = np.linspace(0, 1, 57)
    for order, m in enumerate(child.derivative_matrices(knots, n, p), start=1):
        assert m.shape == (n - order, n)
        d = BSpline(knots[order:-order], m @ ctrl, p - order)
        np.testing.assert_allclose(d(s), spl(s, nu=order), rtol=1e-10, atol=1e-9)


def test_child_geometry_matches_the_scene():
    from trajopt.world.obstacles import rotation_from_rpy

    rpy = [10.0, -20.0, 35.0]
    np.testing.assert_allclose(child.rotation_rpy(rpy), rotation_from_rpy(np.array(rpy)))
    sh = child.shapes(SCENE_2D)
    assert [s["shape"] for s in sh] == ["cylinder", "box", "convex"]
    height = float(np.linalg.norm([50, 50]))
    assert sh[0]["length"] == pytest.approx(height) and sh[0]["translation"][2] == 0.0
    assert sh[1]["size"][2] == pytest.approx(height)
    pts = np.asarray(sh[2]["points"])
    assert pts.shape == (6, 3) and np.allclose(sorted(set(pts[:, 2])), [-height / 2, height / 2])
    d3 = {
        "bounds": {"min": [0, 0, 0], "max": [10, 10, 10]},
        "obstacles": [
            {"cylinder": {"center": [5, 5], "radius": 1, "z": [2, 6]}},
            {"box": {"center": [1, 2, 3], "size": [1, 2, 3], "rpy_deg": rpy}},
            {"sphere": {"center": [8, 8, 8], "radius": 1}},
        ],
    }
    cyl, box, sph = child.shapes(d3)
    assert cyl["translation"] == [5.0, 5.0, 4.0] and cyl["length"] == 4.0
    np.testing.assert_allclose(box["rotation"], rotation_from_rpy(np.array(rpy)))
    assert sph["radius"] == 1.0
    d3["obstacles"][0]["cylinder"]["velocity"] = [1, 0, 0]
    with pytest.raises(ValueError, match="moves"):
        child.shapes(d3)


def test_child_initial_guess_bounds_and_collision_bound():
    path = np.array([[0.0, 0.0, 5.0], [10.0, 0.0, 5.0], [10.0, 10.0, 5.0]])
    ctrl, t0 = child.initial_guess(path, 20, vmax=2.0, amax=1.0)
    assert ctrl.shape == (20, 3)
    np.testing.assert_array_equal(ctrl[0], ctrl[1])  # rest at the start
    np.testing.assert_array_equal(ctrl[-1], ctrl[-2])  # and at the goal
    assert t0 == pytest.approx(1.5 * (20.0 / 2.0 + 2.0))
    lo, hi = child.position_bounds(
        {"bounds": {"min": [0, 0, 0], "max": [10, 10, 10]}, "altitude": [1, 9]}
    )
    assert lo[2] > 1 and hi[2] < 9 and lo[0] > 0
    assert child.collision_bound(0.3, 0.0, 0.5) == pytest.approx(0.15)
    assert child.collision_bound(10.0, 200.0, 0.5) == pytest.approx(305.0)
    with pytest.raises(ValueError, match="unknown option"):
        child.merged_options({"nope": 1})


# --------------------------------------------------------------------------- #
# The harness, with a fake peer
# --------------------------------------------------------------------------- #


class FakePeer:
    """Answers every solve with the child's initial guess on the route (no Drake)."""

    def __init__(self):
        self.calls = 0
        self.info = {"drake": "fake", "python": "3.12", "snopt": True}

    def solve(self, scene, path, options=None):
        self.calls += 1
        v = scene.vehicle
        return decode_response(_fake_answer(path, v.max_speed, v.max_accel))

    def close(self):
        pass


def test_harness_tiny_run_writes_records_and_table(tmp_path, capsys):
    from trajopt.bench import smoothing

    st = smoothing.Settings(scenes=("paper001-2d-simple",), seeds=1, warmup=False)
    peer = FakePeer()
    rec = tmp_path / "smoothing.jsonl"
    text = smoothing.run(records=rec, settings=st, peer_factory=lambda: peer)
    assert peer.calls == 1
    log = RunLog(rec)
    assert log.skipped_lines == 0
    kinds = [r.get("kind") for r in log]
    assert kinds.count("route") == 1 and kinds.count("kto") == 1
    assert kinds.count("ours") == len(smoothing.installed_methods())
    for r in log:
        json.dumps(r, allow_nan=False)
        assert r["key"].startswith("smoothing|")
    kto = next(r for r in log if r["kind"] == "kto")
    assert kto["judged"] == "trajectory" and isinstance(kto["certificate_ok"], bool)
    assert kto["ok"] == (kto["is_success"] and kto["certificate_ok"])
    assert "### paper001-2d-simple" in text and "| KTO (SNOPT) |" in text
    assert "### Targets" in text and "osqp" in text
    assert text in capsys.readouterr().out
    # resumed: nothing is measured again
    peer2 = FakePeer()
    again = smoothing.run(records=rec, settings=st, peer_factory=lambda: peer2)
    assert peer2.calls == 0 and "(0 runs measured now" in again


def test_harness_without_peer_says_how_to_create_it(tmp_path, capsys):
    from trajopt.bench import smoothing

    def missing():
        raise BackendUnavailableError(
            f"drake peer: no .venv-drake found; {drake_peer.INSTALL_HINT}"
        )

    st = smoothing.Settings(scenes=("paper001-2d-simple",), seeds=1, warmup=False, methods=())
    text = smoothing.run(records=tmp_path / "r.jsonl", settings=st, peer_factory=missing)
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("Drake peer not available"))
    assert "make drake-env" in line
    assert "make drake-env" in text and "| KTO (" not in text


def test_same_route_measure():
    from trajopt.bench.smoothing import hausdorff

    a = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    assert hausdorff(a, a) == 0.0
    assert hausdorff(a, a + np.array([0.0, 0.5])) == pytest.approx(0.5)
    assert hausdorff(a, a[:1]) == pytest.approx(2.0)


def test_child_scaling_divides_every_length():
    assert child.resolve_unit(SCENE_2D, "auto") == pytest.approx(0.5)
    assert child.resolve_unit(SCENE_2D, 2.0) == 2.0
    with pytest.raises(ValueError, match="length_unit"):
        child.resolve_unit(SCENE_2D, 0.0)
    scaled = child.scaled_scene(SCENE_2D, 2.0)
    assert scaled["vehicle"]["max_speed"] == 2.5 and scaled["margin"] == 0.25
    assert scaled["bounds"]["max"] == [25.0, 25.0] and scaled["goal"] == [24.0, 24.0]
    for a, b in zip(child.shapes(SCENE_2D), child.shapes(scaled), strict=True):
        np.testing.assert_allclose(np.asarray(b["translation"]) * 2, a["translation"])
        for key in ("radius", "size", "points"):
            if key in a:
                np.testing.assert_allclose(np.asarray(b[key]) * 2, a[key])
    assert SCENE_2D["bounds"]["max"] == [50, 50]  # the input is not modified


@dataclass(frozen=True)
class FakeOptions:
    """Options of :func:`fake_backend` (none)."""


def fake_backend(problem, options):
    """A smoother for the harness test: the peer's initial-guess spline on the path."""
    from trajopt.core.curve import BSplineCurve
    from trajopt.core.status import Status
    from trajopt.smoothing.result import BackendOutput

    ctrl, _ = child.initial_guess(problem.waypoints, 12, 1.0, 1.0)
    return BackendOutput(BSplineCurve(ctrl), Status.OK, backend_status="fake", iterations=1)


def test_harness_runs_our_side_through_trajopt_smooth(tmp_path, monkeypatch):
    from trajopt.bench import smoothing
    from trajopt.smoothing import registry

    spec = registry.SmootherSpec("fake", __name__, "fake_backend", "FakeOptions")
    monkeypatch.setitem(registry.SMOOTHERS, "fake", spec)
    st = smoothing.Settings(
        scenes=("paper001-2d-simple",), seeds=1, warmup=True, methods=("fake",), peer=False
    )
    text = smoothing.run(records=tmp_path / "r.jsonl", settings=st)
    (ours,) = [r for r in RunLog(tmp_path / "r.jsonl") if r.get("kind") == "ours"]
    assert ours["method"] == "fake" and ours["smooth_backend_status"] == "fake"
    assert ours["judged"] in ("curve", "trajectory") and isinstance(ours["ok"], bool)
    assert ours["length"] > 0 and len(ours["route"]) == smoothing.ROUTE_SAMPLES
    assert ours["time_s"] >= 0 and "| fake" in text and "switched off" in text
