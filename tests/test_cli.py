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
    assert set(stages) == {"plan", "prune", "certify"}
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
