"""The whole pipeline with every smoother: plan -> prune -> smooth -> retime -> movers -> certify.

- every smoother on the built-in scenes with moving obstacles (and ``demo``): the written
  file is a valid ``spec/result.md`` object, ``check_result`` on the file agrees with the stored
  certificate, the run is ``ok`` exactly when the certificate is, a mover conflict is never ok;
- the fallback: the chosen optimiser failing (impossible options) hands over to another
  smoother only with a certified curve, reported ``approximate`` with ``fallback_from`` and
  ``reason``; the decision rules themselves on a scripted test double (labelled below);
- a mover conflict forced on a straight route, resolved by the movers stage, or reported.

Deterministic: planners end by their iteration limit, smoothers by theirs.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from trajopt.certificate import default_spacing
from trajopt.core.status import Status
from trajopt.pipeline import (
    SMOOTHERS,
    PipelineResult,
    fallback_chain,
    finish,
    plan_and_prune,
)
from trajopt.results import check_result, read_result, write_result
from trajopt.scenes import load_builtin
from trajopt.world.scene import scene_from_dict

#: The built-in scenes with moving obstacles, and the demo scene (static, 3D, altitude band).
SCENES = ("paper001-2d-simple", "paper001-2d-complex", "paper001-3d-simple", "demo")
PLAN = {"max_iterations": 20_000}


@pytest.fixture(scope="module")
def planned() -> dict[str, Any]:
    """One planned, pruned path per scene (the same path for every smoother)."""
    out = {}
    for name in SCENES:
        sc = load_builtin(name)
        out[name] = (sc, plan_and_prune(sc, "sat-rrt", 0, 120.0, "first", PLAN))
    return out


def _written(res: PipelineResult, tmp_path: Path) -> dict[str, Any]:
    path = tmp_path / "result.json"
    write_result(path, res.to_dict())  # validates against spec/result.md
    return read_result(path)


def _assert_consistent(sc: Any, res: PipelineResult, data: dict[str, Any]) -> None:
    """The file's certificate is what check recomputes; ok exactly when it holds."""
    cert = data["certificate"]
    again = check_result(sc, data)
    assert again.ok == cert["ok"]
    assert again.violations == cert["violations"]
    assert (data["status"] == "ok") == cert["ok"], (data["status"], cert["violations"])
    worst = Status.worst(*(st["status"] for st in data["stages"].values() if "status" in st))
    assert data["status"] == worst.value


@pytest.mark.parametrize("smoother", SMOOTHERS)
@pytest.mark.parametrize("scene", SCENES)
def test_every_smoother_writes_a_result_that_check_agrees_with(
    planned: dict[str, Any], scene: str, smoother: str, tmp_path: Path
) -> None:
    sc, plan = planned[scene]
    assert plan.plan.status is Status.OK
    res = finish(sc, plan, planner="sat-rrt", seed=0, smoother=smoother, fallback=False)
    data = _written(res, tmp_path)
    _assert_consistent(sc, res, data)
    assert data["smoother"] == smoother
    stages = data["stages"]
    # samples: the final curve, consecutive points within the certificate's spacing
    pts = np.asarray(data["samples"])
    assert np.allclose(pts[0], sc.start) and np.allclose(pts[-1], sc.goal)
    gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert gaps.max() <= default_spacing(sc) * (1 + 1e-9)
    if smoother == "none":
        assert data["curve"]["degree"] == 1 and data["trajectory"] is None
        assert "smooth" not in stages and "retime" not in stages
        return
    smooth = stages["smooth"]
    assert smooth["method"] in (smoother, "none")
    assert "fallback_from" not in smooth or smooth["method"] == "none"
    if smooth["method"] == "none":  # the smoother gave no collision-free curve: the polyline
        assert smooth["status"] != "ok" and data["status"] != "ok"
        assert data["trajectory"] is None
        return
    assert data["curve"]["degree"] >= 2
    assert stages["retime"]["status"] in ("ok", "approximate"), stages["retime"]
    traj = data["trajectory"]
    assert traj is not None and stages["retime"]["duration_s"] > 0
    moving = any(ob.moving for ob in sc.obstacles)
    assert ("movers" in stages) == moving
    if moving:
        mv = stages["movers"]
        assert mv["duration_s"] == pytest.approx(traj["t"][-1] - traj["t"][0], rel=1e-6)
        if mv["status"] != "ok":  # a mover conflict is never ok
            assert data["status"] != "ok"
            details = data["certificate"]["violation_details"]
            assert any(v["limit"] == "clearance" for v in details)
    if smooth["status"] == "ok" and data["certificate"]["ok"]:
        assert data["status"] == "ok"  # nothing else may spoil a certified run


# ---------------------------------------------------------------------------------------------
# Fallback
# ---------------------------------------------------------------------------------------------
def test_fallback_order() -> None:
    every = list(SMOOTHERS)
    assert fallback_chain("osqp", every) == ["osqp", "casadi", "bezier", "bspline"]
    assert fallback_chain("casadi", every) == ["casadi", "osqp", "bezier", "bspline"]
    assert fallback_chain("bezier", every) == ["bezier"]
    assert fallback_chain("osqp", ["none", "osqp", "bspline"]) == ["osqp", "bspline"]


def test_impossible_osqp_options_fall_back_to_a_certified_curve(demo_plan: tuple[Any, Any]) -> None:
    """The real back ends: osqp tightening every inequality by half the scale is infeasible."""
    sc, plan = demo_plan
    res = finish(
        sc,
        plan,
        planner="sat-rrt",
        seed=0,
        smoother="osqp",
        smoother_options={"osqp": {"tol": 0.5}},
    )
    st = res.smooth
    assert st is not None and st.fallback_from == "osqp"
    assert st.attempts[0].method == "osqp" and st.attempts[0].status is Status.INFEASIBLE
    assert st.reason.startswith("osqp: infeasible")
    assert st.method != "osqp" and st.result is not None and st.result.ok  # certified only
    assert st.status is Status.APPROXIMATE and res.status is not Status.OK
    assert res.certificate is not None


class _ScriptedSmooth:
    """TEST DOUBLE (tests only, never in the package): ``trajopt.smooth`` replaced by a script.

    ``outcomes[method]`` is the status that method reports; ``ok`` ones return the path
    itself as a degree-1 curve (the scripted "ok" is a claim the final certificate judges:
    the corners break the turn radius, so such a run is never ``ok``), others no curve.
    """

    def __init__(self, outcomes: dict[str, Status]) -> None:
        self.outcomes = outcomes
        self.calls: list[str] = []

    def __call__(self, path: Any, scene: Any, method: str = "osqp", **options: Any) -> Any:
        from trajopt.core.curve import BSplineCurve
        from trajopt.smoothing.result import SmoothResult

        self.calls.append(method)
        status = self.outcomes[method]
        if status is Status.OK:
            curve = BSplineCurve(np.asarray(path, float), degree=1)
            return SmoothResult(
                method, Status.OK, curve, None, 0.001, {}, 1, "scripted", "", (), {}
            )
        return SmoothResult(
            method,
            status,
            None,
            None,
            0.001,
            {},
            1,
            "scripted",
            f"{method} scripted {status}",
            (),
            {},
        )


@pytest.fixture
def demo_plan(planned: dict[str, Any]) -> tuple[Any, Any]:
    return planned["demo"]


def test_a_failed_optimiser_falls_back_to_a_certified_curve(
    demo_plan: tuple[Any, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    import trajopt.smoothing

    sc, plan = demo_plan
    script = _ScriptedSmooth(
        {
            "osqp": Status.INFEASIBLE,
            "casadi": Status.SOLVER_ERROR,
            "bezier": Status.OK,
            "bspline": Status.OK,
        }
    )
    monkeypatch.setattr(trajopt.smoothing, "smooth", script)
    monkeypatch.setattr("trajopt.pipeline.available_smoothers", lambda: list(SMOOTHERS))
    res = finish(sc, plan, planner="sat-rrt", seed=0, smoother="osqp")
    assert script.calls == ["osqp", "casadi", "bezier"]
    st = res.smooth
    assert st is not None and st.method == "bezier" and st.status is Status.APPROXIMATE
    assert st.fallback_from == "osqp" and st.reason.startswith("osqp: infeasible")
    d = res.to_dict()
    assert d["stages"]["smooth"]["fallback_from"] == "osqp"
    assert [a["method"] for a in d["stages"]["smooth"]["attempts"]] == ["osqp", "casadi", "bezier"]
    assert d["status"] != "ok"  # a fallback is reported approximate, never ok


def test_no_certified_curve_keeps_the_polyline_and_is_never_ok(
    demo_plan: tuple[Any, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    import trajopt.smoothing

    sc, plan = demo_plan
    script = _ScriptedSmooth({m: Status.INFEASIBLE for m in SMOOTHERS if m != "none"})
    monkeypatch.setattr(trajopt.smoothing, "smooth", script)
    monkeypatch.setattr("trajopt.pipeline.available_smoothers", lambda: list(SMOOTHERS))
    res = finish(sc, plan, planner="sat-rrt", seed=0, smoother="casadi")
    assert script.calls == ["casadi", "osqp", "bezier", "bspline"]
    assert res.smooth is not None and res.smooth.method == "none"
    assert res.status is Status.INFEASIBLE and res.trajectory is None
    assert res.curve is not None and res.curve.degree == 1
    assert "no certified curve" in res.smooth.reason


def test_without_fallback_the_chosen_smoother_alone_decides(
    demo_plan: tuple[Any, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    import trajopt.smoothing

    sc, plan = demo_plan
    script = _ScriptedSmooth({"osqp": Status.TIMEOUT, "casadi": Status.OK})
    monkeypatch.setattr(trajopt.smoothing, "smooth", script)
    res = finish(sc, plan, planner="sat-rrt", seed=0, smoother="osqp", fallback=False)
    assert script.calls == ["osqp"]
    assert res.status is Status.TIMEOUT and res.smooth is not None and res.smooth.method == "none"


# ---------------------------------------------------------------------------------------------
# A mover conflict forced on a straight route
# ---------------------------------------------------------------------------------------------
def _crossing_scene(velocity: float) -> Any:
    """No static obstacle: the route is the straight line; a circle crosses it mid-way."""
    return scene_from_dict(
        {
            "version": 1,
            "name": "crossing",
            "bounds": {"min": [0, 0], "max": [100, 100]},
            "start": [10, 50],
            "goal": [90, 50],
            "margin": 0.5,
            "vehicle": {
                "radius": 1.0,
                "max_speed": 8,
                "max_accel": 4,
                "cruise_speed": 5,
                "min_turn_radius": 5,
            },
            "obstacles": [
                {
                    "circle": {
                        "center": [50, 20],
                        "radius": 4,
                        "velocity": [0, velocity],
                        "label": "crosser",
                    }
                }
            ],
        }
    )


@pytest.mark.parametrize("smoother", [s for s in SMOOTHERS if s != "none"])
def test_a_mover_conflict_is_resolved_or_reported(smoother: str, tmp_path: Path) -> None:
    from trajopt.pipeline import Planned, PlanStage, PruneStage

    line = np.array([[10.0, 50.0], [50.0, 50.0], [90.0, 50.0]])
    plan = Planned(
        PlanStage(Status.OK, 0.0, 2, 1, 1, 0.0, 80.0), PruneStage(0.0, 80.0, 3), line, line, None
    )
    # where the retimed flight (faster than cruise) meets the crosser: find its crossing time
    probe = finish(
        _crossing_scene(0.0), plan, planner="given", seed=0, smoother=smoother, fallback=False
    )
    assert probe.trajectory is not None, probe.stages()
    tr = probe.trajectory
    t_mid = float(np.interp(50.0, tr.position[:, 0], tr.t))
    # the crosser reaches y = 50 exactly then (4 m radius + 1 m vehicle: a head-on conflict)
    sc = _crossing_scene(30.0 / t_mid)
    res = finish(sc, plan, planner="given", seed=0, smoother=smoother, fallback=False)
    data = _written(res, tmp_path)
    _assert_consistent(sc, res, data)
    mv = data["stages"]["movers"]
    assert mv["conflicts"] and mv["conflicts"][0]["mover"] == "crosser"
    if mv["status"] == "ok":
        assert mv["action"] in ("wait", "slow", "wait+slow")
        assert not any(v["limit"] == "clearance" for v in data["certificate"]["violation_details"])
    else:
        assert data["status"] != "ok" and not data["certificate"]["ok"]
    assert json.dumps(data["stages"])  # plain JSON
