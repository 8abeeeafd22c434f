"""`trajopt plan` end to end: every planner, the result file, `trajopt check`, failures, bad -p.

Every command runs in a subprocess (``sys.executable -m trajopt.cli``), as a
user would run it.  The 16 planning runs (8 planners x 2 scenes) and their
checks are launched concurrently from one module fixture, so the file stays
well under its 90 s allowance once numba's cache is warm.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

#: Every registered planner (checked against the registry below).
PLANNERS = (
    "birrt",
    "dynamic-rrt",
    "goal-rrt",
    "improved-rrt-star",
    "rrt",
    "rrt-connect",
    "rrt-star",
    "sat-rrt",
)
#: A 2D scene with moving obstacles and a static 3D scene with an altitude band.
SCENES = ("paper001-2d-simple", "demo")
#: Top-level keys of ``spec/result.md``: all are always present.  With ``--smoother none``
#: the curve is the pruned polyline as a degree-1 B-spline and the trajectory is null
#: (no retiming stage yet).
SPEC_KEYS = (
    "version",
    "scene",
    "planner",
    "smoother",
    "seed",
    "status",
    "stages",
    "raw_waypoints",
    "waypoints",
    "curve",
    "samples",
    "trajectory",
    "certificate",
)
#: The user guide whose parameter tables are generated from the registry.
PLANNERS_DOC = Path(__file__).resolve().parents[1] / "docs" / "planners.md"

#: The goal sits inside a closed ring of walls: no planner can reach it.
ENCLOSED = """\
version: 1
name: enclosed-goal
bounds: {min: [0, 0], max: [100, 100]}
start: [10, 50]
goal: [80, 50]
vehicle: {radius: 0.5}
obstacles:
  - rectangle: {center: [70, 50], size: [2, 22]}
  - rectangle: {center: [90, 50], size: [2, 22]}
  - rectangle: {center: [80, 40], size: [22, 2]}
  - rectangle: {center: [80, 60], size: [22, 2]}
"""


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "trajopt.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def _lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.strip()]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], dict[str, Any]]:
    """Plan every (planner, scene) pair, then check every result file."""
    tmp = tmp_path_factory.mktemp("plan_cli")
    jobs = [(p, s) for p in PLANNERS for s in SCENES]
    out = {job: tmp / f"{job[0]}__{job[1]}.json" for job in jobs}

    def plan(job: tuple[str, str]) -> subprocess.CompletedProcess[str]:
        p, s = job
        # ended by the iteration limit (the budget is a hang cap): the same runs on any machine
        opts = f"--planner {p} --seed 0 --budget 120 -p max_iterations=20000 --stop first"
        opts = [*opts.split(), "--smoother", "none"]
        return _run("plan", s, *opts, "--out", str(out[job]), cwd=tmp)

    def check(job: tuple[str, str]) -> subprocess.CompletedProcess[str] | None:
        if not out[job].exists():
            return None
        return _run("check", job[1], str(out[job]), cwd=tmp)

    workers = max(2, min(8, os.cpu_count() or 2))
    with ThreadPoolExecutor(workers) as pool:
        planned = dict(zip(jobs, pool.map(plan, jobs), strict=True))
        checked = dict(zip(jobs, pool.map(check, jobs), strict=True))
    return {job: {"plan": planned[job], "check": checked[job], "file": out[job]} for job in jobs}


def test_planner_list_is_the_registry() -> None:
    import sampling

    assert tuple(sampling.planners()) == PLANNERS


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("planner", PLANNERS)
def test_plan_writes_a_spec_result_and_check_agrees(
    runs: dict[tuple[str, str], dict[str, Any]], planner: str, scene: str
) -> None:
    run = runs[(planner, scene)]
    r = run["plan"]
    assert "Traceback" not in r.stderr, r.stderr
    assert run["file"].exists(), (r.stdout, r.stderr)
    data = json.loads(run["file"].read_text())

    # every top-level key of spec/result.md
    missing = [k for k in SPEC_KEYS if k not in data]
    assert not missing, missing
    assert data["curve"]["degree"] == 1
    assert data["curve"]["control_points"] == data["waypoints"]
    assert data["trajectory"] is None
    assert data["version"] == 1
    assert (data["planner"], data["seed"], data["smoother"]) == (planner, 0, "none")
    assert data["scene"] == scene

    plan = data["stages"]["plan"]
    assert plan["status"] == "ok", (plan, r.stdout)
    assert plan["nodes"] >= 2 and plan["length"] > 0
    # 0 for ok / approximate (a path was planned, only flyability limits may break), else 1
    assert r.returncode == (0 if data["status"] in ("ok", "approximate") else 1), (
        r.stdout,
        r.stderr,
    )
    assert data["samples"], "samples must not be empty"
    assert data["raw_waypoints"] and data["waypoints"]
    dim = 2 if "2d" in scene else 3
    assert all(len(p) == dim for p in data["samples"])
    assert data["stages"]["prune"]["length"] <= plan["length"] + 1e-6

    # the file's status is ok exactly when the certificate is, and check agrees
    cert = data["certificate"]
    assert isinstance(cert["ok"], bool)
    assert (data["status"] == "ok") == cert["ok"], (data["status"], cert["violations"])
    # the certify stage's status follows from the structured verdict, which plan prints
    from trajopt.core.verdict import Violation
    from trajopt.pipeline import certificate_status
    from trajopt.results import read_result

    stored = read_result(run["file"])["certificate"]["violation_details"]  # non-finite decoded
    details = [Violation.from_dict(d) for d in stored]
    assert [d.message for d in details] == cert["violations"]
    assert data["stages"]["certify"]["status"] == certificate_status(details)
    assert data["stages"]["certify"]["violated"] == list(dict.fromkeys(d.limit for d in details))
    flat = " ".join(r.stdout.split())  # rich may wrap long lines
    for d in details:
        assert f"{d.verdict} {d.limit}:" in flat, (d, r.stdout)
    c = run["check"]
    assert c is not None
    assert "Traceback" not in c.stderr, c.stderr
    assert c.returncode == (0 if cert["ok"] else 1), (cert, c.stdout, c.stderr)


@pytest.mark.parametrize("planner", ["rrt", "sat-rrt"])
def test_planning_failure_exits_1_and_writes_status(tmp_path: Path, planner: str) -> None:
    scene = tmp_path / "enclosed.yaml"
    scene.write_text(ENCLOSED)
    out = tmp_path / "fail.json"
    args = [
        "plan",
        str(scene),
        "--planner",
        planner,
        "--budget",
        "120",
        "-p",
        "max_iterations=2000",
    ]
    args += ["--out", str(out)]
    r = _run(*args, cwd=tmp_path)
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    data = json.loads(out.read_text())
    assert data["status"] == "timeout"
    assert data["stages"]["plan"]["status"] == "timeout"
    assert data["stages"]["plan"]["length"] is None
    assert "prune" not in data["stages"]
    assert all(k in data for k in SPEC_KEYS)
    assert data["curve"] is None and data["trajectory"] is None and data["certificate"] is None
    assert data["raw_waypoints"] == data["waypoints"] == data["samples"] == []
    # nothing to certify: bad input for `check`, one line, exit 2
    c = _run("check", str(scene), str(out), cwd=tmp_path)
    assert c.returncode == 2, (c.stdout, c.stderr)
    assert len(_lines(c.stderr)) == 1 and "no curve" in c.stderr


@pytest.mark.parametrize(
    ("planner", "param", "needles"),
    [
        ("sat-rrt", "alpah=0.5", ["alpah", "unknown parameter"]),
        ("improved-rrt-star", "prune_modes=paper", ["prune_modes", "unknown parameter"]),
        ("rrt", "step=-1", ["rrt.step", "(0, inf)", "-1"]),
        ("sat-rrt", "alpha=0", ["sat-rrt.alpha", "(0, 1]", "got 0"]),
        ("goal-rrt", "goal_bias=1.5", ["goal-rrt.goal_bias", "[0, 1]", "1.5"]),
        ("improved-rrt-star", "prune_mode=best", ["prune_mode", "furthest", "paper", "best"]),
        ("rrt-star", "max_nodes=10.5", ["rrt-star.max_nodes", "integer"]),
    ],
)
def test_bad_param_exits_2_with_one_line(
    tmp_path: Path, planner: str, param: str, needles: list[str]
) -> None:
    import sampling

    out = tmp_path / "r.json"
    r = _run("plan", "demo", "--planner", planner, "-p", param, "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = _lines(r.stderr)
    assert len(lines) == 1, r.stderr
    line = lines[0]
    assert line.startswith("trajopt: ") and "Traceback" not in line
    for needle in needles:
        assert needle in line, line
    if "unknown parameter" in line:  # lists every valid parameter with its range and default
        for p in sampling.get_planner(planner).params:
            assert p.describe() in line, (p.name, line)
    assert not out.exists(), "bad input must not write a result"


def test_planners_doc_parameter_tables_match_the_registry() -> None:
    """docs/planners.md pastes the output of its own script; both must agree with the registry."""
    text = PLANNERS_DOC.read_text()
    script = re.search(r"```python\n# param-tables\n(.*?)```", text, re.S)
    assert script, "the param-tables script is missing from docs/planners.md"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(script.group(1), "param-tables", "exec"), {})
    block = re.compile(r"^<!-- params: ([\w-]+) -->\n(.*?)^<!-- /params -->", re.S | re.M)
    generated = dict(block.findall(buf.getvalue()))
    assert sorted(generated) == sorted(PLANNERS)
    assert dict(block.findall(text)) == generated, "regenerate the tables in docs/planners.md"


# ---------------------------------------------------------------------------------------------
# The back end: every smoother, the fallback, compare, demo
# ---------------------------------------------------------------------------------------------
#: Every smoother `trajopt plan --smoother` accepts.
SMOOTHERS = ("bezier", "bspline", "casadi", "osqp", "none")
#: A scene with moving obstacles (2D) for the smoother runs.
SMOOTH_SCENE = "paper001-2d-simple"
_FIXED = ["--seed", "0", "--budget", "120", "-p", "max_iterations=20000"]


@pytest.fixture(scope="module")
def smoothed(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """`plan --smoother S` for every smoother, `check` of each file, `compare` and `demo`."""
    tmp = tmp_path_factory.mktemp("smooth_cli")

    def plan(s: str) -> dict[str, Any]:
        out = tmp / f"{s}.json"
        r = _run("plan", SMOOTH_SCENE, *_FIXED, "--smoother", s, "--out", str(out), cwd=tmp)
        c = _run("check", SMOOTH_SCENE, str(out), cwd=tmp) if out.exists() else None
        return {"plan": r, "check": c, "file": out}

    def compare() -> dict[str, Any]:
        out = tmp / "compare.json"
        r = _run("compare", "demo", "--seeds", "2", "-p", "max_iterations=20000", "--budget", "120",
                 "--json", str(out), cwd=tmp)  # fmt: skip
        return {"run": r, "file": out}

    def demo() -> dict[str, Any]:
        r = _run("demo", "--out-dir", str(tmp / "demo"), cwd=tmp)
        return {"run": r, "dir": tmp / "demo"}

    with ThreadPoolExecutor(2) as pool:
        plans = {s: pool.submit(plan, s) for s in SMOOTHERS}
        cmp_, dem = pool.submit(compare), pool.submit(demo)
        return {
            "plans": {s: f.result() for s, f in plans.items()},
            "compare": cmp_.result(),
            "demo": dem.result(),
        }


@pytest.mark.parametrize("smoother", SMOOTHERS)
def test_plan_with_each_smoother_writes_the_spec_layout_and_check_agrees(
    smoothed: dict[str, Any], smoother: str
) -> None:
    run = smoothed["plans"][smoother]
    r = run["plan"]
    assert "Traceback" not in r.stderr, r.stderr
    assert run["file"].exists(), (r.stdout, r.stderr)
    data = json.loads(run["file"].read_text())
    assert [k for k in SPEC_KEYS if k not in data] == []
    assert data["smoother"] == smoother
    stages = data["stages"]
    assert list(stages)[:2] == ["plan", "prune"] and list(stages)[-1] == "certify"
    if smoother == "none":
        assert "smooth" not in stages and data["trajectory"] is None
    else:
        assert stages["smooth"]["method"] in (
            smoother,
            "bezier",
            "bspline",
            "casadi",
            "osqp",
            "none",
        )
        if stages["smooth"]["method"] != "none":
            assert list(stages)[2:5] == ["smooth", "retime", "movers"]  # the scene has movers
            assert data["trajectory"] is not None
    cert = data["certificate"]
    assert (data["status"] == "ok") == cert["ok"]
    assert r.returncode == (0 if data["status"] in ("ok", "approximate") else 1), r.stdout
    # plan prints every stage's status, then the certificate
    flat = " ".join(r.stdout.split())
    for name, st in stages.items():
        assert f"{name} {st.get('status', '-')}" in flat, (name, r.stdout)
    assert "certificate:" in flat
    c = run["check"]
    assert c is not None and "Traceback" not in c.stderr
    assert c.returncode == (0 if cert["ok"] else 1), (cert["violations"], c.stdout)


def test_plan_with_the_default_smoother_fallback_on_impossible_options(tmp_path: Path) -> None:
    """osqp told to tighten every inequality by half the path's scale: its QP is infeasible."""
    out = tmp_path / "fb.json"
    r = _run("plan", "demo", *_FIXED, "-s", "tol=0.5", "--out", str(out), cwd=tmp_path)
    assert "Traceback" not in r.stderr, r.stderr
    data = json.loads(out.read_text())
    smooth = data["stages"]["smooth"]
    assert data["smoother"] == "osqp"
    assert smooth["fallback_from"] == "osqp" and smooth["reason"].startswith("osqp: infeasible")
    assert smooth["method"] in ("casadi", "bezier", "bspline")
    assert smooth["attempts"][0]["method"] == "osqp"
    assert smooth["attempts"][-1]["status"] == "ok"  # only a certified curve is accepted
    assert smooth["status"] == "approximate" and data["status"] != "ok"
    assert r.returncode == (0 if data["status"] in ("ok", "approximate") else 1)
    assert "fallback from osqp" in " ".join(r.stdout.split())
    c = _run("check", "demo", str(out), cwd=tmp_path)
    assert c.returncode == (0 if data["certificate"]["ok"] else 1)


def test_bad_smoother_and_smoother_options_exit_2(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    r = _run("plan", "demo", "--smoother", "magic", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2 and "magic" in r.stderr and len(_lines(r.stderr)) == 1
    r = _run("plan", "demo", "--smoother", "osqp", "-s", "no_such_option=1", "--out", str(out),
             cwd=tmp_path)  # fmt: skip
    assert r.returncode == 2 and "osqp.no_such_option" in r.stderr and len(_lines(r.stderr)) == 1
    r = _run("plan", "demo", "--smoother", "none", "-s", "x=1", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2 and len(_lines(r.stderr)) == 1
    r = _run("compare", "demo", "--seeds", "0", cwd=tmp_path)
    assert r.returncode == 2 and "--seeds" in r.stderr and len(_lines(r.stderr)) == 1
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_compare_prints_one_row_per_smoother_and_writes_json(smoothed: dict[str, Any]) -> None:
    run = smoothed["compare"]
    r = run["run"]
    assert r.returncode == 0, (r.stdout, r.stderr)
    rows = [
        ln
        for ln in r.stdout.splitlines()
        if ln.startswith("| ") and not ln.startswith("| smoother")
    ]
    names = [ln.split("|")[1].strip() for ln in rows]
    assert names == list(("none", "bezier", "bspline", "casadi", "osqp"))
    head = next(ln for ln in r.stdout.splitlines() if ln.startswith("| smoother"))
    for col in ("length", "max curv", "max pitch", "min clear", "violations", "duration", "solve"):
        assert col in head, head
    data = json.loads(run["file"].read_text())
    assert data["seeds"] == 2 and [row["smoother"] for row in data["rows"]] == names
    assert len(data["runs"]) == 2 * len(names)
    for row in data["rows"]:
        mine = [x for x in data["runs"] if x["smoother"] == row["smoother"]]
        assert row["ok"] == sum(x["status"] == "ok" for x in mine)
        # ok means no violation, and every optimised run is judged by the same certificate
        assert all(x["violations"] == 0 for x in mine if x["status"] == "ok")
    polyline = next(row for row in data["rows"] if row["smoother"] == "none")
    assert polyline["ok"] == 0 and polyline["duration_s"] is None  # corners, no retiming


def test_demo_runs_the_whole_pipeline_and_ends_certified_ok(smoothed: dict[str, Any]) -> None:
    run = smoothed["demo"]
    r = run["run"]
    assert r.returncode == 0, (r.stdout, r.stderr)
    data = json.loads((run["dir"] / "result.json").read_text())
    assert data["smoother"] == "osqp"
    assert data["status"] == "ok" and data["certificate"]["ok"], data["stages"]
    assert data["trajectory"] is not None
    assert "is certified: every limit of the scene holds" in " ".join(r.stdout.split())
    c = _run(
        "check", str(run["dir"] / "scene.json"), str(run["dir"] / "result.json"), cwd=run["dir"]
    )
    assert c.returncode == 0, c.stdout
