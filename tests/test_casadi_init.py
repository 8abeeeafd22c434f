"""The ``casadi`` smoother's ``init="osqp"`` initial guess: the exact spline refit, a certified
warm-started result, the fallbacks, the option's validation.  Iteration limits only."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import trajopt
from trajopt.core.curve import BSplineCurve
from trajopt.core.errors import InvalidParameterError
from trajopt.core.status import Status
from trajopt.scenes import load_builtin
from trajopt.smoothing import SmoothProblem, casadi_nlp, osqp_sqp
from trajopt.smoothing.casadi_nlp import CasadiOptions, _fit_controls, _osqp_guess
from trajopt.smoothing.result import BackendOutput


@functools.cache
def pruned(name: str, seed: int) -> np.ndarray:
    """The pruned sat-rrt path of a built-in scene (planner ended by its iteration limit)."""
    from pathcheck import plan_fixed

    import sampling

    scene = load_builtin(name)
    plan = plan_fixed(scene, "sat-rrt", seed=seed)
    assert plan.path is not None
    problem = sampling.Problem.from_scene(scene)
    return np.asarray(sampling.prune(plan.path.waypoints, problem.checker, speed=problem.speed))


def test_init_options_are_validated() -> None:
    with pytest.raises(
        InvalidParameterError, match=r"^casadi\.init: must be one of polyline, osqp, got 'x'$"
    ):
        CasadiOptions(init="x")
    with pytest.raises(InvalidParameterError, match=r"^casadi\.init_fallback: must be True"):
        CasadiOptions(init_fallback=1)
    with pytest.raises(InvalidParameterError, match=r"casadi\.init"):
        trajopt.smooth(pruned("demo", 0), load_builtin("demo"), method="casadi", init="nope")


@settings(max_examples=30, deadline=None)
@given(
    spans=st.integers(min_value=1, max_value=8),
    extra=st.integers(min_value=0, max_value=6),
    seed=st.integers(min_value=0, max_value=2**31 - 1),
)
def test_fit_is_exact_on_a_knot_superset(spans: int, extra: int, seed: int) -> None:
    """A cubic spline refitted on its knots plus inserted ones is the same curve (knot insertion)."""
    rng = np.random.default_rng(seed)
    inner = np.sort(rng.uniform(0.05, 0.95, spans - 1)) if spans > 1 else np.array([])
    knots = np.concatenate([[0.0] * 4, inner, [1.0] * 4])
    ctrl = rng.normal(size=(knots.size - 4, 3)) * 10.0
    curve = BSplineCurve(ctrl, degree=3, knots=knots)
    more = np.sort(np.concatenate([inner, rng.uniform(0.01, 0.99, extra)]))
    knots2 = np.concatenate([[0.0] * 4, more, [1.0] * 4])
    p = _fit_controls(curve, knots2, ctrl[0], ctrl[-1])
    fit = BSplineCurve(p, degree=3, knots=knots2)
    s = np.linspace(0.0, 1.0, 301)
    np.testing.assert_allclose(fit(s), curve(s), atol=1e-8 * (1 + np.abs(ctrl).max()))


def test_osqp_guess_is_the_osqp_curve_and_certifies() -> None:
    scene = load_builtin("paper001-2d-simple")
    problem = SmoothProblem.from_path(pruned("paper001-2d-simple", 0), scene)
    ctrl, knots, why = _osqp_guess(problem, CasadiOptions())
    assert why == "osqp" and ctrl is not None and knots is not None
    n = knots.size - 4
    assert n % 4 == 0 and n >= CasadiOptions().min_control
    guess = BSplineCurve(ctrl, degree=3, knots=knots)
    ref = trajopt.smooth(problem.waypoints, scene, "osqp").curve
    s = np.linspace(0.0, 1.0, 401)
    np.testing.assert_allclose(guess(s), ref(s), atol=1e-7 * problem.length)
    assert trajopt.certify(guess, scene).ok


@pytest.mark.parametrize("name", ["demo", "paper001-2d-simple"])
def test_warm_started_result_is_certified(name: str) -> None:
    scene = load_builtin(name)
    res = trajopt.smooth(pruned(name, 0), scene, method="casadi", init="osqp")
    assert res.status is Status.OK, (res.message, res.violated)
    assert res.certificate is not None and res.certificate.ok
    assert trajopt.certify(res.curve, scene).ok
    assert res.info["init"] in ("osqp", "osqp, then polyline")
    assert res.timings["init"] > 0.0


def test_osqp_failure_falls_back_to_the_polyline(monkeypatch: pytest.MonkeyPatch) -> None:
    def failing(problem: SmoothProblem, options: object) -> BackendOutput:
        return BackendOutput(None, Status.INFEASIBLE, "forced", 0, {}, "forced failure")

    monkeypatch.setattr(osqp_sqp, "smooth_osqp", failing)
    scene = load_builtin("demo")
    res = trajopt.smooth(pruned("demo", 0), scene, method="casadi", init="osqp")
    assert res.info["init"] == "polyline (osqp: infeasible)"
    assert res.status is Status.OK and res.certificate.ok
    plain = trajopt.smooth(pruned("demo", 0), scene, method="casadi")
    np.testing.assert_array_equal(res.curve.control_points, plain.curve.control_points)


def test_uncertified_warm_start_is_solved_again_from_the_polyline(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    real = casadi_nlp._solve_rounds
    calls: list[int] = []

    def first_fails(st, ctrl, x, lbx, ubx, timings, rounds, iterations):
        calls.append(iterations)
        if len(calls) == 1:  # the warm-started solves: one capped round, no curve
            rounds.append({"status": "Maximum_Iterations_Exceeded", "iterations": 7})
            return casadi_nlp._out(
                None, Status.TIMEOUT, "Maximum_Iterations_Exceeded", iterations + 7, timings,
                st, rounds, None, "forced",
            )  # fmt: skip
        return real(st, ctrl, x, lbx, ubx, timings, rounds, iterations)

    monkeypatch.setattr(casadi_nlp, "_solve_rounds", first_fails)
    scene = load_builtin("demo")
    res = trajopt.smooth(pruned("demo", 0), scene, method="casadi", init="osqp")
    assert calls == [0, 7]
    assert res.info["init"] == "osqp, then polyline"
    assert res.info["rounds"][0]["init"] == "osqp"
    assert res.status is Status.OK and res.certificate.ok
    assert res.iterations > 7
    # without the fallback the failure is reported, not hidden
    calls.clear()
    bad = trajopt.smooth(
        pruned("demo", 0), scene, method="casadi", init="osqp", init_fallback=False
    )
    assert calls == [0]
    assert bad.status is Status.TIMEOUT and bad.curve is None


@pytest.mark.parametrize("field", [{"n_control": 16}, {"knot_spacing": [1.0] * 13}])
def test_init_osqp_refuses_a_size_it_would_ignore(field: dict) -> None:
    name = next(iter(field))
    with pytest.raises(InvalidParameterError, match=rf"casadi\.{name}: applies to init='polyline'"):
        CasadiOptions(init="osqp", **field)
