"""The command line: exit codes and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


def _run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "trajopt.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


def test_help_lists_commands() -> None:
    r = _run("--help")
    assert r.returncode == 0
    for cmd in ("scenes", "check", "plan", "demo", "bench"):
        assert cmd in r.stdout


def test_scenes_lists_builtins() -> None:
    r = _run("scenes")
    assert r.returncode == 0, r.stderr
    for name in ("paper000-env1", "paper001-3d-corridor", "demo"):
        assert name in r.stdout


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        (
            "version: 1\nname: x\nbounds: {min: [0, 0], max: [10, 10]}\nstart: [1, 1]\ngoal: [9, 9]\nobstacles:\n  - circle: {center: [5, 5], radius: -2}\n",
            "radius",
        ),
        (
            "version: 1\nname: x\nbounds: {min: [0, 0], max: [10, 10]}\nstart: [1, 1]\ngoal: [9, 9]\nvehicel: {}\n",
            "vehicel",
        ),
        ("version: 1\nname: x\nbounds: {min: [0, 0], max: [10, 10]\nstart: [1, 1]\n", "line"),
        (
            "version: 1\nname: x\nbounds: {min: [0, 0], max: [10, 10]}\nstart: [5, 5]\ngoal: [9, 9]\nobstacles:\n  - circle: {center: [5, 5], radius: 2}\n",
            "start",
        ),
    ],
)
def test_bad_scene_is_one_line_exit_2(tmp_path: Path, body: str, needle: str) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(body)
    r = _run("plan", str(f), "--out", str(tmp_path / "r.json"))
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert needle in lines[0]
    assert "Traceback" not in r.stderr


def test_missing_file_and_unknown_planner_exit_2(tmp_path: Path) -> None:
    r = _run("check", str(tmp_path / "nope.yaml"), str(tmp_path / "nope.json"))
    assert r.returncode == 2 and "nope.yaml" in r.stderr and "Traceback" not in r.stderr
    r = _run("plan", "demo", "--planner", "warp-drive", "--out", str(tmp_path / "r.json"))
    assert r.returncode == 2 and "warp-drive" in r.stderr and "rrt" in r.stderr


def test_unknown_option_exit_2() -> None:
    r = _run("plan", "demo", "--no-such-option")
    assert r.returncode == 2
    assert len([ln for ln in r.stderr.splitlines() if ln.strip()]) == 1


def test_debug_shows_traceback(tmp_path: Path) -> None:
    r = _run("--debug", "check", str(tmp_path / "nope.yaml"), str(tmp_path / "nope.json"))
    assert r.returncode != 0 and "Traceback" in r.stderr


def test_plan_then_check_round_trip(tmp_path: Path) -> None:
    out = tmp_path / "result.json"
    # ended by the iteration limit, not the clock: the same outcome on any machine
    opts = ["--seed", "1", "--budget", "120", "-p", "max_iterations=20000"]
    r = _run("plan", "demo", "--planner", "rrt-connect", *opts, "--out", str(out))
    assert r.returncode in (0, 1), r.stderr
    data = json.loads(out.read_text())
    for key in (
        "version",
        "scene",
        "planner",
        "smoother",
        "seed",
        "status",
        "stages",
        "raw_waypoints",
        "waypoints",
        "samples",
    ):
        assert key in data
    assert data["stages"]["plan"]["status"] == "ok"
    r2 = _run("check", "demo", str(out))
    assert r2.returncode == (0 if data["certificate"]["ok"] else 1), r2.stdout + r2.stderr


def test_demo_writes_outputs(tmp_path: Path) -> None:
    r = _run("demo", "--out-dir", str(tmp_path / "out"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "out" / "result.json").exists()
    assert "result.json" in r.stdout


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["plan", "demo", "-p", "step=[1"], "not valid YAML"),
        (["plan", "demo", "-p", "step="], "NAME=VALUE"),
        (["plan", "demo", "--out", "/nonexistent-dir/r.json"], "does not exist"),
        (["demo", "--out-dir", "/etc/passwd/x"], "--out-dir"),
        (["bench", "collision", "--out", "/nonexistent-dir/b.md"], "does not exist"),
    ],
)
def test_bad_options_fail_fast_with_one_line(tmp_path: Path, args: list[str], needle: str) -> None:
    r = _run(*args, cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], r.stderr


def test_plan_stages_and_status_are_consistent(tmp_path: Path) -> None:
    from trajopt.core.status import Status

    out = tmp_path / "r.json"
    r = _run("plan", "demo", "--planner", "improved-rrt-star", "--out", str(out))
    assert r.returncode == 0, r.stderr
    data = json.loads(out.read_text())
    stages = data["stages"]
    # the default smoother (osqp) and retiming; demo has no moving obstacles: no movers stage
    assert list(stages) == ["plan", "prune", "smooth", "retime", "certify"]
    # the file's status is the worst stage status
    assert data["status"] == Status.worst(*(s["status"] for s in stages.values() if "status" in s))
    # the planner did not prune itself: the pipeline prunes once, raw stays raw
    assert len(data["raw_waypoints"]) >= len(data["waypoints"])
    assert stages["certify"]["status"] in ("ok", "approximate")


def test_a_post_planning_fault_still_yields_a_result_with_its_status(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import sampling
    from trajopt.core.errors import InvalidParameterError
    from trajopt.pipeline import run_pipeline
    from trajopt.results import to_jsonable, validate_result
    from trajopt.scenes import load_builtin

    def broken_prune(*args: object, **kwargs: object) -> None:
        raise InvalidParameterError("prune.path: segment 0 -> 1 is not collision-free")

    monkeypatch.setattr(sampling, "prune", broken_prune)
    result = run_pipeline(
        load_builtin("demo"),
        planner="rrt-connect",
        seed=0,
        budget=120.0,  # a hang cap: the iteration limit ends the run, on any machine
        params={"max_iterations": 20_000},
    )
    assert result["status"] == "solver_error"
    assert result["stages"]["prune"]["status"] == "solver_error"
    assert "not collision-free" in result["stages"]["prune"]["message"]
    assert result["curve"] is None and result["certificate"] is None
    validate_result(to_jsonable(result))  # a valid result file, never an uncertified curve


# ---------------------------------------------------------------------------------------------
# What the certificate says, and the exit codes that follow from it
# ---------------------------------------------------------------------------------------------
@pytest.fixture
def crossing(monkeypatch: pytest.MonkeyPatch) -> list[list[float]]:
    """A faulty planner (and a pruner that trusts it): the straight line through the demo's tower."""
    import numpy as np

    import sampling
    from sampling.api import PlanResult
    from trajopt.core.path import Path as TPath
    from trajopt.core.status import Status
    from trajopt.scenes import load_builtin

    scene = load_builtin("demo")
    line = np.array([scene.start, scene.goal], float)

    def plan(scene: object, planner: str = "sat-rrt", seed: int = 0, **_: object) -> PlanResult:
        return PlanResult(Status.OK, TPath(line), planner, seed, {}, iterations=1, nodes=2)

    monkeypatch.setattr(sampling, "plan", plan)
    monkeypatch.setattr(sampling, "prune", lambda raw, *a, **k: np.asarray(raw, float))
    monkeypatch.setenv("COLUMNS", "200")  # rich: no wrapped lines in the captured output
    return line.tolist()


def _main(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    from trajopt.cli import main

    rc = main(list(args))
    return rc, capsys.readouterr().out


def test_plan_names_the_violated_limit_and_a_solver_error_exits_1(
    tmp_path: Path, crossing: list[list[float]], capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r.json"
    # without a smoother: the optimisers (casadi here, after osqp refuses the colliding polyline)
    # would repair the faulty path into a certified curve
    rc, text = _main(capsys, "plan", "demo", "--smoother", "none", "--out", str(out))
    assert rc == 1, text
    assert "violated clearance: min_clearance -" in text and "(obstacle 1 'tower')" in text
    certified = next(ln for ln in text.splitlines() if ln.startswith("certified:"))
    assert "clearance" not in certified and "bounds" in certified
    data = json.loads(out.read_text())
    assert (
        data["status"] == "solver_error" and data["stages"]["certify"]["status"] == "solver_error"
    )
    assert data["stages"]["certify"]["violated"][0] == "clearance"


def test_demo_names_the_violated_limit_and_never_claims_collision_free(
    tmp_path: Path, crossing: list[list[float]], capsys: pytest.CaptureFixture[str]
) -> None:
    rc, text = _main(capsys, "demo", "--smoother", "none", "--out-dir", str(tmp_path / "demo"))
    assert "collision-free" not in text
    assert "violated clearance:" in text and "NOT certified safe: clearance violated" in text
    assert rc == 1, text
    rc, text = _main(capsys, "check", "demo", str(tmp_path / "demo" / "result.json"))
    assert rc == 1 and "violated clearance:" in text


def test_a_prune_fault_exits_1_with_its_reason(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import sampling
    from trajopt.core.errors import InvalidParameterError

    def broken_prune(*args: object, **kwargs: object) -> None:
        raise InvalidParameterError("prune.path: segment 0 -> 1 is not collision-free")

    monkeypatch.setattr(sampling, "prune", broken_prune)
    out = tmp_path / "r.json"
    rc, text = _main(capsys, "plan", "demo", "--planner", "rrt-connect", "--out", str(out))
    assert json.loads(out.read_text())["status"] == "solver_error"
    assert rc == 1, text
    assert "prune: solver_error: prune.path: segment 0 -> 1 is not collision-free" in text


def test_check_recomputes_and_names_the_violated_limit(tmp_path: Path) -> None:
    """A hand-written result whose polyline crosses the tower, with a stored verdict claiming ok."""
    from trajopt.scenes import load_builtin

    scene = load_builtin("demo")
    line = [list(map(float, scene.start)), list(map(float, scene.goal))]
    figures = dict.fromkeys(
        (
            "min_clearance",
            "max_pitch_deg",
            "max_turn_deg",
            "max_curvature",
            "max_speed",
            "max_accel",
        ),
        0.0,
    )
    result = {
        "version": 1,
        "scene": "demo",
        "planner": "by-hand",
        "smoother": None,
        "seed": None,
        "status": "ok",
        "stages": {},
        "raw_waypoints": line,
        "waypoints": line,
        "curve": None,
        "samples": line,
        "trajectory": None,
        "certificate": {"ok": True, **figures, "violations": [], "violation_details": []},
    }
    path = tmp_path / "by-hand.json"
    path.write_text(json.dumps(result))
    r = _run("check", "demo", str(path))
    assert r.returncode == 1, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert any(ln.startswith("violated clearance: min_clearance -") for ln in lines), r.stdout
    certified = next(ln for ln in lines if ln.startswith("certified:"))
    assert "clearance" not in certified and "collision-free" not in r.stdout


def test_certificate_status_comes_from_the_violated_limits() -> None:
    from trajopt.core.errors import InvalidParameterError
    from trajopt.core.status import Status
    from trajopt.core.verdict import FLYABILITY, LIMITS, Violation
    from trajopt.pipeline import certificate_status

    def v(limit: str, certified: bool = True) -> Violation:
        return Violation(limit, 1.0, 0.0, None, certified, f"{limit}: message")

    assert certificate_status([]) == Status.OK
    flyability = [v(k, certified=i % 2 == 0) for i, k in enumerate(FLYABILITY)]
    assert certificate_status(flyability) == Status.APPROXIMATE
    for limit in LIMITS:
        if limit in FLYABILITY:
            continue
        for certified in (True, False):
            assert certificate_status([*flyability, v(limit, certified)]) == Status.SOLVER_ERROR
            assert certificate_status([v(limit, certified)]) == Status.SOLVER_ERROR
    # the verdict is the limit, not the wording of the message
    assert certificate_status(
        [Violation("clearance", 1.0, 0.0, None, True, "max_turn_deg 1 > 0")]
    ) == (Status.SOLVER_ERROR)
    assert certificate_status([Violation("max_turn_deg", 1.0, 0.0, None, True, "clearance")]) == (
        Status.APPROXIMATE
    )
    with pytest.raises(InvalidParameterError, match="expects Violation objects"):
        certificate_status(["max_turn_deg 83 > max_turn_deg 60"])  # type: ignore[list-item]


def test_demo_says_what_its_certificate_says(tmp_path: Path) -> None:
    from trajopt.core.verdict import FLYABILITY

    r = _run("demo", "--out-dir", str(tmp_path / "out"))
    data = json.loads((tmp_path / "out" / "result.json").read_text())
    cert = data["certificate"]
    assert r.returncode == (0 if data["status"] in ("ok", "approximate") else 1), r.stdout
    flat = " ".join(r.stdout.split())  # rich may wrap long lines
    for d in cert["violation_details"]:
        verdict = "violated" if d["certified"] else "not certified"
        assert f"{verdict} {d['limit']}:" in flat
    details = cert["violation_details"]
    rough = bool(details) and all(d["limit"] in FLYABILITY for d in details)
    assert ("certified collision-free" in flat) == rough  # never claimed when clearance fails
    assert ("NOT certified safe" in flat) == (bool(details) and not rough)


def test_a_demo_whose_planner_fails_exits_1_and_says_there_is_nothing_to_certify(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import sampling
    from sampling.api import PlanResult
    from trajopt.core.status import Status

    def plan(scene: object, planner: str = "sat-rrt", seed: int = 0, **_: object) -> PlanResult:
        return PlanResult(Status.TIMEOUT, None, planner, seed, {}, iterations=5, nodes=3)

    monkeypatch.setattr(sampling, "plan", plan)
    rc, text = _main(capsys, "demo", "--out-dir", str(tmp_path / "demo"))
    assert rc == 1, text  # a failed run, not bad input
    assert "no path to certify (plan timeout)" in text and "collision-free" not in text
    assert json.loads((tmp_path / "demo" / "result.json").read_text())["status"] == "timeout"


def test_certificate_from_a_file_without_messages_in_its_details(tmp_path: Path) -> None:
    from trajopt.certificate import Certificate, certify
    from trajopt.results import read_result, write_result
    from trajopt.scenes import load_builtin

    scene = load_builtin("demo")
    line = [list(map(float, scene.start)), list(map(float, scene.goal))]
    cert = certify(line, scene)
    d = cert.to_dict()
    d["violation_details"] = [
        {k: v for k, v in x.items() if k != "message"} for x in d["violation_details"]
    ]
    res = {
        "version": 1, "scene": "demo", "planner": "p", "smoother": None, "seed": None,
        "status": "solver_error", "stages": {}, "raw_waypoints": line, "waypoints": line,
        "curve": None, "samples": line, "trajectory": None, "certificate": d,
    }  # fmt: skip
    write_result(tmp_path / "r.json", res)
    assert Certificate.from_dict(read_result(tmp_path / "r.json")["certificate"]) == cert
