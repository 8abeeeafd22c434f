"""Formation on the small 3D scenes: the follower reshapes and is certified (issue 8).

The leader is the pipeline's (``trajopt formation paper001-3d-simple --seed
0``), stored in ``tests/data`` so that no planner runs here.  Properties,
not golden numbers: every certificate holds, no step needs slack, the
separation is certified over time, and the reshaping goal never leaves the
segment between the trail point and the ideal point.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from trajopt.certificate import certify
from trajopt.core.trajectory import SampledTrajectory
from trajopt.formation import fly_formation
from trajopt.formation.reshape import reshaped_goals, trail_lags
from trajopt.formation.rollout import auto_dt, auto_lookahead
from trajopt.scenes import load_builtin
from trajopt.world.collision import CollisionChecker

DATA = Path(__file__).parent / "data"


def _leader(scene: str = "paper001-3d-simple") -> SampledTrajectory:
    name = scene.removeprefix("paper001-").replace("-", "_")
    d = json.loads((DATA / f"formation_leader_{name}.json").read_text())
    return SampledTrajectory.from_dict(d["trajectory"])


@pytest.mark.parametrize("scene", ["paper001-3d-simple", "paper001-3d-corridor"])
def test_small_3d_scene_formation_is_certified_without_slack(scene: str) -> None:
    sc = load_builtin(scene)
    assert sc.formation is not None and len(sc.formation.followers) == 2
    lead = _leader(scene)
    assert certify(lead, sc).ok
    res = fly_formation(lead, sc)  # the defaults: auto dt and lookahead, reshaping on
    assert res.dt <= auto_dt(sc) + 1e-12
    assert res.metrics["reshape"] and res.metrics["reshaped_steps"] > 0
    assert res.metrics["slack_steps"] == 0
    assert res.metrics["repaired_steps"] == 0 and res.metrics["fallback_steps"] == 0
    for tr in res.followers:
        assert tr.certificate is not None and tr.certificate.ok, tr.certificate.violations
        assert np.all(np.isfinite(tr.trajectory.position))
    assert res.separation is not None and res.separation.ok
    assert res.separation.lower_bound >= sc.formation.separation
    assert res.status.value == "ok"


def test_the_paper_000_formation_does_not_reshape() -> None:
    sc = load_builtin("paper000-env1")
    # |Delta| = 260 m is inside the band 1.5 (R + margin) = 315 m: the paper's model, unchanged
    p0, g = np.asarray(sc.start, float), np.asarray(sc.goal, float)
    d = (g - p0) / np.linalg.norm(g - p0)
    t = np.linspace(0.0, 20.0, 41)
    v = np.tile(50.0 * d, (41, 1))
    lead = SampledTrajectory(t, p0 + 50.0 * t[:, None] * d, v, np.zeros_like(v))
    res = fly_formation(lead, sc, certify=False)
    assert res.metrics["reshape"] is False and res.metrics["reshaped_steps"] == 0
    assert res.dt == 0.5


def test_auto_step_and_lookahead_follow_the_scene_scale() -> None:
    big, small = load_builtin("paper000-env1"), load_builtin("paper001-3d-simple")
    assert auto_dt(big) == 0.5 and auto_lookahead(big) == 5.0  # the paper-000 figures unchanged
    v = small.vehicle
    assert auto_dt(small) <= small.inflation / (2 * v.cruise_speed) + 1e-12
    assert auto_lookahead(small) <= 1.25 * v.min_turn_radius / v.cruise_speed + 1e-12


def test_reshaped_goals_stay_on_the_segment_and_move_continuously() -> None:
    sc = load_builtin("paper001-3d-simple")
    lead = _leader()
    t = np.linspace(lead.t[0], lead.t[-1], 200)
    L, V = lead(t, 0), lead(t, 1)
    from trajopt.formation.forces import ideal_points

    off = np.array([-1.2, -1.2, 0.0])
    tar = ideal_points(L, V, off)
    lag = float(trail_lags([off], 0.6, 2.0, 2.0)[0])
    checker = CollisionChecker.from_scene(sc, radius=0.0)
    lo, hi = np.asarray(sc.bounds_min, float), np.asarray(sc.bounds_max, float)
    rate = 0.5
    g, alpha = reshaped_goals(lead, t, tar, lag, checker, 0.45, rate, lo, hi)
    assert np.all((alpha >= 0.0) & (alpha <= 1.0))
    assert np.all(np.abs(np.diff(alpha)) <= rate * np.diff(t) + 1e-12)  # rate limited
    assert np.any(alpha < 1.0)  # the cube is cluttered: the formation does reshape somewhere
    trail = g - alpha[:, None] * (
        tar - 0.0
    )  # g = c + alpha (tar - c)  =>  c = (g - alpha tar)/(1 - alpha)
    ok = alpha < 1.0 - 1e-9
    c = trail[ok] / (1.0 - alpha[ok])[:, None]
    # the implied trail point is free of the obstacles where the goal left the ideal point
    d = checker.distance(c, t[ok])
    assert np.all(d >= sc.inflation - 1e-9)


def test_trail_lags_are_distinct_and_spaced() -> None:
    offs = [np.array([-1.0, 1.0, 0.0]), np.array([-1.0, -1.0, 0.0]), np.array([-2.0, 0.0, 0.0])]
    lags = trail_lags(offs, 0.6, 2.0, 2.0)
    assert len(set(np.round(lags, 12))) == 3
    assert np.min(np.diff(np.sort(np.r_[0.0, lags]))) >= 2.0 * 0.6 / 2.0 - 1e-12
