"""Result files: round trip, atomic writes, one-line errors, checking against a scene."""

from __future__ import annotations

import copy
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajopt import results
from trajopt.certificate import certify
from trajopt.core.curve import BSplineCurve, PiecewiseBezier
from trajopt.core.errors import ResultFileError
from trajopt.core.trajectory import SampledTrajectory
from trajopt.results import check_result, read_result, result_object, write_result
from trajopt.world.scene import scene_from_dict

SCENE = {
    "version": 1,
    "name": "unit",
    "bounds": {"min": [0, 0, 0], "max": [1000, 1000, 500]},
    "start": [100, 100, 100],
    "goal": [900, 900, 100],
    "margin": 20,
    "vehicle": {"radius": 1, "max_speed": 12, "max_accel": 3, "min_turn_radius": 50},
    "obstacles": [{"sphere": {"center": [500, 700, 100], "radius": 80, "label": "radar-1"}}],
}


def straight_result(scene: Any, speed: float = 10.0) -> dict[str, Any]:
    """A complete, certified result flying the straight line start -> goal at ``speed``."""
    a, b = np.asarray(scene.start), np.asarray(scene.goal)
    length = float(np.linalg.norm(b - a))
    curve = BSplineCurve(a + np.linspace(0, 1, 6)[:, None] * (b - a))
    t = np.linspace(0, length / speed, 50)
    pos = a + (t / t[-1])[:, None] * (b - a)
    vel = np.tile((b - a) / length * speed, (50, 1))
    traj = SampledTrajectory(t, pos, vel, np.zeros((50, 3)))
    cert = check_result(scene, {"curve": curve.to_dict(), "trajectory": traj.to_dict()})
    return {
        "version": 1,
        "scene": scene.name,
        "planner": "improved-rrt-star",
        "smoother": "osqp",
        "seed": 0,
        "status": "ok" if cert.ok else "approximate",
        "stages": {
            "plan": {"status": "ok", "time_s": 0.004, "nodes": 812, "length": length},
            "retime": {"status": "ok", "time_s": 0.003, "duration_s": float(t[-1])},
        },
        "raw_waypoints": np.array([a, b]),
        "waypoints": [a.tolist(), b.tolist()],
        "curve": curve,
        "samples": curve(np.linspace(0, 1, 20)),
        "trajectory": traj,
        "certificate": cert,
    }


@pytest.fixture
def scene() -> Any:
    return scene_from_dict(SCENE)


def test_round_trip(tmp_path: Path, scene: Any) -> None:
    res = straight_result(scene)
    assert res["status"] == "ok"
    path = tmp_path / "result.json"
    write_result(path, res)
    back = read_result(path)
    assert back["certificate"]["ok"] is True
    assert set(results.CERTIFICATE_KEYS) <= set(back["certificate"])
    assert BSplineCurve.from_dict(back["curve"]) == res["curve"]
    assert SampledTrajectory.from_dict(back["trajectory"]) == res["trajectory"]
    np.testing.assert_array_equal(back["raw_waypoints"], res["raw_waypoints"])
    assert back["stages"]["plan"]["nodes"] == 812
    write_result(tmp_path / "again.json", back)  # what was read can be written again, unchanged
    assert (tmp_path / "again.json").read_text() == path.read_text()
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def with_spec_keys(res: dict[str, Any]) -> dict[str, Any]:
    """Fill the keys of spec/result.md a run did not produce (empty / null)."""
    out = {
        "raw_waypoints": [],
        "waypoints": [],
        "curve": None,
        "samples": [],
        "trajectory": None,
        "certificate": None,
    }
    out.update(res)
    return out


def test_non_finite_numbers_are_strict_json(tmp_path: Path) -> None:
    empty = scene_from_dict({**SCENE, "obstacles": [], "vehicle": {}})
    corner = np.array([[100, 100, 100], [500, 200, 100], [900, 900, 100]], float)
    cert = certify(corner, empty)
    assert cert.min_clearance == math.inf and cert.max_curvature == math.inf
    res = {
        "version": 1,
        "scene": "unit",
        "planner": "rrt",
        "smoother": None,
        "seed": None,
        "status": "approximate",
        "stages": {"plan": {"status": "ok", "length": math.inf}},
        "waypoints": corner,
        "certificate": cert,
    }
    res = with_spec_keys(res)
    path = tmp_path / "r.json"
    write_result(path, res)
    text = path.read_text()
    assert "Infinity" not in text and '"max_curvature": "inf"' in text
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))
    back = read_result(path)
    assert back["certificate"]["min_clearance"] == math.inf
    assert back["certificate"]["max_curvature"] == math.inf
    assert back["stages"]["plan"]["length"] == math.inf and back["stages"]["plan"]["status"] == "ok"


class Boom(Exception):
    pass


@pytest.mark.parametrize("where", ["encode", "fsync", "replace"])
def test_atomic_write_leaves_no_partial_file(
    tmp_path: Path, scene: Any, monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    path = tmp_path / "result.json"
    res = straight_result(scene)
    write_result(path, res)
    before = path.read_bytes()
    bad = copy.copy(res)

    def boom(*_: Any) -> None:
        raise Boom

    if where == "encode":
        bad["stages"] = {"plan": {"weird": object()}}
        with pytest.raises(
            ResultFileError, match=r"result\.json: stages\.plan\.weird: cannot be written"
        ):
            write_result(path, bad)
    else:
        monkeypatch.setattr(results.os, where, boom)
        with pytest.raises(Boom):
            write_result(path, bad)
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["result.json"]
    fresh = tmp_path / "fresh.json"
    if where != "encode":
        with pytest.raises(Boom):
            write_result(fresh, res)
        assert not fresh.exists()


def _mutations() -> list[tuple[str, Any, str]]:
    def drop(key: str) -> Any:
        return lambda r: r.pop(key)

    def put(keys: str, value: Any) -> Any:
        def f(r: dict[str, Any]) -> None:
            *head, last = keys.split(".")
            for k in head:
                r = r[k]
            r[last] = value

        return f

    return [
        ("missing version", drop("version"), "version: required key is missing"),
        ("bad version", put("version", 2), "version: must be 1, got 2"),
        ("bool version", put("version", True), "version: must be 1"),
        ("scene not str", put("scene", 3), "scene: must be a string"),
        ("bad status", put("status", "great"), "status: must be one of"),
        (
            "bad stage status",
            put("stages.plan.status", "fine"),
            "stages.plan.status: must be one of",
        ),
        (
            "negative time",
            put("stages.plan.time_s", -1),
            "stages.plan.time_s: must be a number >= 0",
        ),
        ("seed float", put("seed", 1.5), "seed: must be an integer or null"),
        (
            "bad point",
            put("waypoints", [[0, 0, 0], [1, 2]]),
            "waypoints[1]: must have 3 coordinates",
        ),
        ("empty samples", put("samples", []), 'samples: must not be empty when status is "ok"'),
        ("samples not a list", put("samples", 3), "samples: must be a list of points"),
        ("nan point", put("samples", [[0, "x", 0]]), "samples[0]: must be a point"),
        ("bad curve", put("curve.kind", "nurbs"), "curve: kind must be one of"),
        ("short curve", put("curve.knots", [0, 1]), "curve: knots must have"),
        (
            "bad trajectory",
            put("trajectory.t", [0, 0]),
            "trajectory: t must be finite and strictly increasing",
        ),
        (
            "missing figure",
            lambda r: r["certificate"].pop("max_turn_deg"),
            "certificate.max_turn_deg: required key is missing",
        ),
        (
            "bad figure",
            put("certificate.min_clearance", "lots"),
            "certificate.min_clearance: must be a number",
        ),
        (
            "bad violations",
            put("certificate.violations", "none"),
            "certificate.violations: must be a list",
        ),
        (
            "uncertified ok",
            put("certificate.ok", False),
            'certificate.ok: must be true when status is "ok"',
        ),
        (
            "ok without certificate",
            put("certificate", None),
            'certificate: must not be null when status is "ok"',
        ),
        ("missing curve key", drop("curve"), "curve: required key is missing"),
        ("missing trajectory key", drop("trajectory"), "trajectory: required key is missing"),
        ("2d samples in 3d", put("samples", [[0, 0], [1, 1]]), "points of different dimensions"),
    ]


@pytest.mark.parametrize(
    ("name", "mutate", "message"), _mutations(), ids=[m[0] for m in _mutations()]
)
def test_malformed_results_raise_one_line_errors(
    tmp_path: Path, scene: Any, name: str, mutate: Any, message: str
) -> None:
    good = results.to_jsonable(straight_result(scene))
    bad = copy.deepcopy(good)
    mutate(bad)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(ResultFileError) as err:
        read_result(path)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(f"{path}: ") and message in text, text
    with pytest.raises(ResultFileError):  # and it is never written
        write_result(tmp_path / "never.json", bad)
    assert not (tmp_path / "never.json").exists()


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(ResultFileError, match="cannot read"):
        read_result(tmp_path / "missing.json")
    broken = tmp_path / "broken.json"
    broken.write_text('{"version": 1,')
    with pytest.raises(
        ResultFileError, match=r"broken\.json: not valid JSON: .* \(line 1, column 15\)"
    ):
        read_result(broken)
    broken.write_text("[1, 2]")
    with pytest.raises(ResultFileError, match="result: must be a JSON object"):
        read_result(broken)


@settings(max_examples=20, deadline=None)
@given(
    st.dictionaries(
        st.text(min_size=1, max_size=8),
        st.one_of(st.floats(allow_nan=False), st.integers(), st.text(max_size=8), st.none()),
        max_size=5,
    )
)
def test_stage_extras_round_trip(
    tmp_path_factory: pytest.TempPathFactory, extras: dict[str, Any]
) -> None:
    extras = {k: v for k, v in extras.items() if k not in ("status", "time_s")}
    extras = {k: v for k, v in extras.items() if v not in ("inf", "-inf", "nan")}
    res = {
        "version": 1,
        "scene": "s",
        "planner": "p",
        "smoother": None,
        "seed": 1,
        "status": "timeout",
        "stages": {"plan": extras},
    }
    res = with_spec_keys(res)
    path = tmp_path_factory.mktemp("extras") / "r.json"
    write_result(path, res)
    assert read_result(path)["stages"]["plan"] == extras


def test_result_object_preference(scene: Any) -> None:
    res = results.to_jsonable(straight_result(scene))
    assert isinstance(result_object(res), BSplineCurve)
    res["curve"] = PiecewiseBezier([np.linspace(scene.start, scene.goal, 4)]).to_dict()
    assert isinstance(result_object(res), PiecewiseBezier)
    res["curve"] = None
    assert isinstance(result_object(res), SampledTrajectory)
    res["trajectory"] = None
    np.testing.assert_array_equal(result_object(res), res["samples"])
    res["samples"] = []
    np.testing.assert_array_equal(result_object(res), res["waypoints"])
    res["waypoints"] = res["raw_waypoints"] = []
    with pytest.raises(ResultFileError, match="no curve, trajectory, samples or waypoints"):
        result_object(res)


def test_check_result(scene: Any) -> None:
    res = results.to_jsonable(straight_result(scene))
    cert = check_result(scene, res)
    assert cert.ok and cert.kind == "curve+trajectory"
    assert cert.max_speed == pytest.approx(10.0) and cert.max_accel == 0.0
    fast = results.to_jsonable(straight_result(scene, speed=15.0))
    cert = check_result(scene, fast)
    assert not cert.ok and cert.violations == ["max_speed 15 > max_speed 12"]
    no_traj = {**res, "trajectory": None}
    cert = check_result(scene, no_traj)
    assert not cert.ok
    assert cert.violations == [
        "max_speed: no trajectory in the result to check it against",
        "max_accel: no trajectory in the result to check it against",
    ]
    blocked = scene_from_dict(
        {**SCENE, "obstacles": [{"sphere": {"center": [500, 500, 100], "radius": 50}}]}
    )
    cert = check_result(blocked, res)
    assert not cert.ok and cert.violations[0].startswith("min_clearance -")
    assert cert.worst["min_clearance"]["point"] == pytest.approx([500, 500, 100], abs=5)


def test_failed_and_polyline_only_runs_are_valid(tmp_path: Path, scene: Any) -> None:
    failed = {
        "version": 1,
        "scene": "unit",
        "planner": "rrt",
        "smoother": "none",
        "seed": 3,
        "status": "timeout",
        "stages": {"plan": {"status": "timeout", "time_s": 1.0, "length": None}},
        "raw_waypoints": [],
        "waypoints": [],
        "curve": None,
        "samples": [],
        "trajectory": None,
        "certificate": None,
    }
    write_result(tmp_path / "failed.json", failed)
    assert read_result(tmp_path / "failed.json") == failed
    with pytest.raises(ResultFileError, match="no curve, trajectory, samples or waypoints"):
        result_object(failed)
    pts = np.array([scene.start, [500, 400, 100], scene.goal])
    cert = certify(pts, scene_from_dict({**SCENE, "vehicle": {"radius": 1}}))
    assert cert.ok
    polyline_ok = {**failed, "status": "ok", "stages": {"plan": {"status": "ok"}}}
    polyline_ok.update(raw_waypoints=pts, waypoints=pts, samples=pts, certificate=cert)
    write_result(tmp_path / "poly.json", polyline_ok)
    back = read_result(tmp_path / "poly.json")
    np.testing.assert_array_equal(result_object(back), pts)


def test_atomic_write_text(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "table.md"
    results.atomic_write_text(target, "| a |\n")
    assert target.read_text() == "| a |\n"
    monkeypatch.setattr(results.os, "replace", lambda *_: (_ for _ in ()).throw(Boom()))
    with pytest.raises(Boom):
        results.atomic_write_text(target, "| b |\n")
    assert target.read_text() == "| a |\n" and sorted(os.listdir(tmp_path)) == ["table.md"]


# ---------------------------------------------------------------------------------------------
# Structured violations (certificate.violation_details)
# ---------------------------------------------------------------------------------------------
def violated_result(scene: Any) -> dict[str, Any]:
    """A complete result whose certificate breaks max_speed (a trajectory at 15 m/s, limit 12)."""
    res = straight_result(scene, speed=15.0)
    assert res["status"] == "approximate" and res["certificate"].violation_details
    return res


def test_structured_violations_round_trip(tmp_path: Path, scene: Any) -> None:
    from trajopt.certificate import Certificate
    from trajopt.core.verdict import Violation

    res = violated_result(scene)
    cert = res["certificate"]
    path = tmp_path / "r.json"
    write_result(path, res)
    raw = json.loads(path.read_text())["certificate"]
    assert raw["violations"] == cert.violations  # the strings stay, for existing readers
    assert [d["limit"] for d in raw["violation_details"]] == ["max_speed"]
    back = read_result(path)
    details = [Violation.from_dict(d) for d in back["certificate"]["violation_details"]]
    assert tuple(details) == cert.violation_details
    assert Certificate.from_dict(back["certificate"]) == cert
    write_result(tmp_path / "again.json", back)
    assert (tmp_path / "again.json").read_text() == path.read_text()
    # non-finite values (a corner's curvature) are encoded and decoded like every figure
    corner = np.array([scene.start, [500, 300, 100], scene.goal], float)
    poly = certify(corner, scene)
    curv = [v for v in poly.violation_details if v.limit == "max_curvature"]
    assert curv and curv[0].value == math.inf
    res = {**res, "status": "approximate", "curve": None, "trajectory": None, "certificate": poly}
    write_result(path, res)
    assert '"value": "inf"' in path.read_text()
    assert Certificate.from_dict(read_result(path)["certificate"]) == poly


def test_files_without_violation_details_still_read(tmp_path: Path, scene: Any) -> None:
    data = results.to_jsonable(violated_result(scene))
    del data["certificate"]["violation_details"]
    path = tmp_path / "old.json"
    path.write_text(json.dumps(data))
    assert read_result(path)["certificate"]["violations"] == ["max_speed 15 > max_speed 12"]


def _detail_mutations() -> list[tuple[str, Any, str]]:
    key = "certificate.violation_details"

    def at(i: int, name: str, value: Any) -> Any:
        def f(r: dict[str, Any]) -> None:
            r["certificate"]["violation_details"][i][name] = value

        return f

    def cert(name: str, value: Any) -> Any:
        return lambda r: r["certificate"].__setitem__(name, value)

    return [
        ("not a list", cert("violation_details", {"limit": "max_speed"}), f"{key}: must be a list"),
        (
            "item not an object",
            cert("violation_details", ["max_speed"]),
            f"{key}[0]: must be an object",
        ),
        (
            "one per violation",
            cert("violation_details", []),
            f"{key}: must have one object per entry of certificate.violations (1), got 0",
        ),
        (
            "missing limit",
            lambda r: r["certificate"]["violation_details"][0].pop("limit"),
            f"{key}[0].limit: required key is missing",
        ),
        (
            "missing certified",
            lambda r: r["certificate"]["violation_details"][0].pop("certified"),
            f"{key}[0].certified: required key is missing",
        ),
        ("unknown limit", at(0, "limit", "speeding"), f"{key}[0].limit: must be one of"),
        ("bad value", at(0, "value", "fast"), f"{key}[0].value: must be a number"),
        ("bool bound", at(0, "bound", True), f"{key}[0].bound: must be a number"),
        ("bad where", at(0, "where", [1, 2, 3]), f"{key}[0].where: must be an object or null"),
        ("bad certified", at(0, "certified", "yes"), f"{key}[0].certified: must be true or false"),
        (
            "other message",
            at(0, "message", "all fine"),
            f"{key}[0].message: must equal certificate.violations[0]",
        ),
        (
            "ok with violations",
            cert("ok", True),
            f"certificate.ok: must be false when {key} is not empty",
        ),
    ]


@pytest.mark.parametrize(
    ("name", "mutate", "message"), _detail_mutations(), ids=[m[0] for m in _detail_mutations()]
)
def test_malformed_violation_details_raise_one_line_errors(
    tmp_path: Path, scene: Any, name: str, mutate: Any, message: str
) -> None:
    good = results.to_jsonable(violated_result(scene))
    results.validate_result(good)
    bad = copy.deepcopy(good)
    mutate(bad)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(ResultFileError) as err:
        read_result(path)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(f"{path}: ") and message in text, text
    with pytest.raises(ResultFileError):
        results.validate_result(bad)


def test_check_result_reports_unchecked_speed_as_not_certified(scene: Any) -> None:
    res = results.to_jsonable(straight_result(scene))
    cert = check_result(scene, {**res, "trajectory": None})
    assert [(v.limit, v.certified, v.value, v.bound) for v in cert.violation_details] == [
        ("max_speed", False, None, 12.0),
        ("max_accel", False, None, 3.0),
    ]
    assert cert.verdicts()["max_speed"] == "not certified"
    rows = {r[0]: r[3] for r in cert.summary_rows()}
    assert rows["max_speed"] == rows["max_accel"] == "NOT CERTIFIED"
    # the stored verdict is never read: a certificate claiming ok changes nothing
    blocked = scene_from_dict(
        {**SCENE, "obstacles": [{"sphere": {"center": [500, 500, 100], "radius": 50}}]}
    )
    assert res["certificate"]["ok"] is True
    cert = check_result(blocked, res)
    assert [v.limit for v in cert.violation_details] == ["clearance"]
    assert cert.violation_details[0].certified and cert.violation_details[0].value < 20
