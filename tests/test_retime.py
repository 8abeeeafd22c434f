"""trajopt.retime: norm-limited TOPPRA retiming (certificates, robustness, references, invariants).

Properties, not golden numbers: the certificate of the retimed samples keeps
speed, acceleration and the stored accelerations; the norms between grid points
(10x denser) stay within 1 %; the duration is within 2 % of TOPPRA's own
time-optimal profile on a 10x finer grid and of an independent phase-plane
integration; degenerate curves give ``ok`` or a status, never NaN.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import trajopt
from trajopt.core.curve import BSplineCurve, PiecewiseBezier
from trajopt.core.errors import InvalidParameterError
from trajopt.core.status import Status
from trajopt.core.trajectory import SampledTrajectory
from trajopt.scenes import load_builtin
from trajopt.timing.constraints import ball_directions, plane_polygon
from trajopt.world.scene import Vehicle, scene_from_dict

#: Pruned sat-rrt paths (seed 0) of the built-in scenes, rounded to mm: fixed inputs, so the
#: tests neither plan nor depend on a planner (made with sampling.plan + sampling.prune).
PRUNED = {
    "demo": [
        [8.0, 10.0, 10.0],
        [37.981, 32.707, 24.571],
        [74.855, 55.811, 21.199],
        [92.0, 88.0, 18.0],
    ],
    "paper000-env1": [
        [1750.0, 8500.0, 600.0],
        [2789.594, 7539.157, 630.434],
        [4191.225, 7437.521, 803.64],
        [9393.618, 10433.166, 764.412],
        [18000.0, 11400.0, 600.0],
    ],
    "paper000-env2": [
        [1750.0, 8500.0, 600.0],
        [10471.561, 13823.466, 932.691],
        [16606.078, 11151.239, 600.0],
        [18000.0, 11400.0, 600.0],
    ],
    "paper000-env3": [
        [1750.0, 8500.0, 600.0],
        [3726.478, 7464.875, 468.991],
        [12153.331, 9540.091, 565.896],
        [13987.209, 11697.972, 572.507],
        [18086.125, 12812.815, 562.115],
        [18000.0, 11400.0, 600.0],
    ],
    "paper001-2d-complex": [
        [5.0, 5.0],
        [36.655, 84.777],
        [18.683, 105.802],
        [70.807, 144.385],
        [142.714, 102.119],
        [153.785, 110.919],
        [136.761, 133.404],
        [195.0, 195.0],
    ],
    "paper001-2d-simple": [
        [5.0, 5.0],
        [79.916, 51.42],
        [102.989, 43.914],
        [137.407, 50.463],
        [135.0, 135.0],
        [195.0, 195.0],
    ],
    "paper001-3d-corridor": [
        [1.0, 1.0, 1.0],
        [7.054, 17.638, 10.488],
        [9.443, 18.012, 12.829],
        [16.049, 16.049, 16.049],
        [19.0, 19.0, 19.0],
    ],
    "paper001-3d-simple": [
        [1.0, 1.0, 1.0],
        [9.653, 8.911, 4.241],
        [15.34, 15.413, 10.549],
        [15.835, 11.942, 14.565],
        [17.22, 15.353, 17.248],
        [19.0, 19.0, 19.0],
    ],
}

TIMING_LIMITS = {"max_speed", "max_accel", "stored_accel"}


def dense_polyline(waypoints, n: int = 40) -> np.ndarray:
    """About ``n`` points spaced equally along the polyline, every vertex kept."""
    w = np.asarray(waypoints, dtype=float)
    seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
    h = seg.sum() / n
    pts = [w[:1]]
    for a, b, L in zip(w[:-1], w[1:], seg, strict=True):
        k = max(1, math.ceil(L / h))
        pts.append(a + (b - a) * (np.arange(1, k + 1) / k)[:, None])
    return np.concatenate(pts)


def polyline_curve(waypoints, n: int = 40) -> BSplineCurve:
    """Cubic B-spline whose control points are the densified polyline (rounded corners)."""
    return BSplineCurve(dense_polyline(waypoints, n), degree=3)


def free_scene(dim: int, vehicle: dict, extent: float = 1e6) -> trajopt.Scene:
    """An obstacle-free scene holding the vehicle limits (for certificates of arbitrary curves)."""
    lo, hi = [-extent] * dim, [extent] * dim
    return scene_from_dict(
        {
            "version": 1,
            "name": "free",
            "bounds": {"min": lo, "max": hi},
            "start": [0.0] * dim,
            "goal": [1.0] * dim,
            "vehicle": vehicle,
        }
    )


def timing_violations(cert) -> list[str]:
    return [v.message for v in cert.violation_details if v.limit in TIMING_LIMITS]


def dense_norms(traj, factor: int = 10) -> tuple[float, float]:
    """Largest |v| and |a| at ``factor`` points per grid interval (interior points, both sides)."""
    t = traj.grid_times
    w = (np.arange(1, factor) / factor)[None, :]
    tt = (t[:-1, None] + np.diff(t)[:, None] * w).ravel()
    tt = np.concatenate([tt, t[:-1] + 1e-9 * np.diff(t), t[1:] - 1e-9 * np.diff(t)])
    v = np.linalg.norm(traj(tt, 1), axis=1)
    a = np.linalg.norm(traj(tt, 2), axis=1)
    return float(v.max()), float(a.max())


def phase_plane_duration(curve, v_max: float, a_max: float, n: int = 40_000) -> float:
    """Independent time-optimal duration (no toppra): exact norm ball, explicit phase-plane sweeps.

    Arc length by the trapezoid rule on ``n`` points, curvature from the curve's
    derivatives, ``x = sdot^2``: forward ``x' = 2 sqrt(a^2 - (kappa x)^2)`` from rest,
    backward the same from rest at the end, both under ``min(v^2, a / kappa)``.
    """
    s = np.linspace(0.0, 1.0, n)
    d1, d2 = curve(s, 1), curve(s, 2)
    sp = np.linalg.norm(d1, axis=1)
    sig = np.concatenate([[0.0], np.cumsum(0.5 * (sp[1:] + sp[:-1]) * np.diff(s))])
    if d1.shape[1] == 2:
        cross = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    else:
        cross = np.linalg.norm(np.cross(d1, d2), axis=1)
    kappa = cross / np.maximum(sp, 1e-300) ** 3
    with np.errstate(divide="ignore"):
        xmax = np.minimum(v_max**2, np.where(kappa > 0, a_max / kappa, np.inf))
    ds = np.diff(sig)
    fwd = np.empty(n)
    fwd[0] = 0.0
    for i in range(n - 1):
        u = math.sqrt(max(a_max**2 - (kappa[i] * fwd[i]) ** 2, 0.0))
        fwd[i + 1] = min(xmax[i + 1], fwd[i] + 2.0 * ds[i] * u)
    bwd = np.empty(n)
    bwd[-1] = 0.0
    for i in range(n - 1, 0, -1):
        u = math.sqrt(max(a_max**2 - (kappa[i] * bwd[i]) ** 2, 0.0))
        bwd[i - 1] = min(xmax[i - 1], bwd[i] + 2.0 * ds[i - 1] * u)
    x = np.minimum(fwd, bwd)
    r = np.sqrt(x)
    return float(np.sum(2.0 * ds / (r[1:] + r[:-1])))


# ------------------------------------------------------------------------------------------
# certificates on the built-in scenes
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(PRUNED))
def test_retimed_samples_certify_on_builtin_scenes(name: str) -> None:
    scene = load_builtin(name)
    curve = polyline_curve(PRUNED[name])
    res = trajopt.retime(curve, scene.vehicle)
    assert res.status is Status.OK, res.message
    assert isinstance(res.sampled, SampledTrajectory)
    cert = trajopt.certify(res.sampled, scene)
    assert timing_violations(cert) == []
    v_max, a_max = scene.vehicle.max_speed, scene.vehicle.max_accel
    assert cert.max_speed <= v_max * (1 + 1e-9)
    assert cert.max_accel <= a_max * (1 + 1e-9)
    assert cert.stored_accel_error <= 0.01 * a_max
    # rest to rest, from the curve's start to its end
    assert np.allclose(res.sampled.position[[0, -1]], curve(np.array([0.0, 1.0])), atol=1e-9)
    assert np.linalg.norm(res.sampled.velocity[[0, -1]], axis=1).max() == 0.0
    # the continuous trajectory between grid points (10x denser) within 1 % of the limits
    v, a = dense_norms(res.trajectory)
    assert v <= 1.01 * v_max and a <= 1.01 * a_max
    # the stage entry of spec/result.md
    stage = res.to_stage_dict()
    assert stage["status"] == "ok" and stage["duration_s"] == pytest.approx(res.duration_s)
    assert stage["time_s"] >= 0.0
    json.dumps(stage)


# ------------------------------------------------------------------------------------------
# references: TOPPRA on a 10x finer grid, an independent phase-plane integration
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["demo", "paper001-2d-simple", "paper001-3d-simple"])
def test_duration_within_2_percent_of_the_fine_grid_optimum(name: str) -> None:
    scene = load_builtin(name)
    curve = polyline_curve(PRUNED[name])
    res = trajopt.retime(curve, scene.vehicle)
    assert res.ok, res.message
    n = res.grid_points - 1
    # TOPPRA's own time-optimal profile on a grid 10x finer, within 0.1 % of the vehicle's
    # limits ((1 - safety)(1 + grid_tol) <= 1 must hold) and a 64-face polygon (0.03 % inside)
    fine = trajopt.retime(
        curve,
        scene.vehicle,
        safety=1e-3,
        grid_tol=1e-3,
        faces=64,
        min_points=10 * n,
        points_per_piece=10 * max(1, n // len(np.unique(curve.knots))),
        max_points=40 * n,
        sample=False,
        solver="seidel",  # toppra's own LPs: the reference for the default native passes
    )
    assert fine.ok, fine.message
    assert fine.grid_points - 1 >= 10 * n
    assert fine.duration_s <= res.duration_s <= 1.02 * fine.duration_s
    # an independent reference (no toppra, the exact ball)
    ref = phase_plane_duration(curve, scene.vehicle.max_speed, scene.vehicle.max_accel)
    assert res.duration_s == pytest.approx(ref, rel=0.02)
    assert fine.duration_s == pytest.approx(ref, rel=0.005)


def test_trajectory_derivatives_agree_with_finite_differences() -> None:
    curve = polyline_curve(PRUNED["paper001-3d-simple"])
    res = trajopt.retime(curve, Vehicle(max_speed=3.0, max_accel=4.0))
    tr = res.trajectory
    t = np.linspace(0.3, tr.duration - 0.3, 23)
    h = 1e-4
    v_fd = (tr(t + h) - tr(t - h)) / (2 * h)
    a_fd = (tr(t + h) - 2 * tr(t) + tr(t - h)) / h**2
    assert np.abs(v_fd - tr(t, 1)).max() <= 1e-6 * 3.0 + 1e-7
    # h^2 truncation + rounding / h^2 (1e-16 * 20 / 1e-8 = 2e-7); the tolerance is h^(1/3)-free
    assert np.abs(a_fd - tr(t, 2)).max() <= 1e-3 * 4.0
    # the trajectory lies on the curve
    s = np.linspace(0.0, 1.0, 2001)
    pts = curve(s)
    p = tr(t)
    d = np.min(np.linalg.norm(p[:, None, :] - pts[None, :, :], axis=2), axis=1)
    assert d.max() <= 0.05  # within the chord spacing of the reference sampling


# ------------------------------------------------------------------------------------------
# robustness suite
# ------------------------------------------------------------------------------------------
def _wiggle(
    dim: int, n: int = 12, scale: float = 10.0, seed: int = 0, noise: float = 0.2
) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)
    base = np.zeros((n, dim))
    base[:, 0] = scale * 3 * t
    base[:, 1] = scale * np.sin(2.5 * t)
    if dim == 3:
        base[:, 2] = scale * 0.3 * t
    return base + noise * scale * rng.normal(size=base.shape) * (t * (1 - t))[:, None]


def _cases() -> dict[str, tuple[object, Vehicle, dict]]:
    v = Vehicle(max_speed=8.0, max_accel=4.0)
    w3, w2 = _wiggle(3), _wiggle(2)
    dup = np.insert(w3, 5, w3[5], axis=0)
    trip = np.insert(np.insert(w3, 5, w3[5], axis=0), 5, w3[5], axis=0)
    quad = np.insert(trip, 5, w3[5], axis=0)
    ends = np.concatenate([w3[:1], w3[:1], w3, w3[-1:], w3[-1:]])
    near = w3.copy()
    near[6] = near[5] + 1e-9
    near[7] = near[5] - 1e-9
    seg = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [1.0, 1.0, 1.0]]) * 100.0
    bez = PiecewiseBezier(
        [
            [[0, 0], [10, 0], [20, 5], [30, 5]],
            [[30, 5], [40, 5], [40, 5], [50, 20]],  # a duplicated inner control point
        ]
    )
    zig = np.array([[0, 0], [1, 1], [2, 0], [3, 1], [4, 0], [4.001, 0.001], [4.002, 0]], float) * 10
    return {
        "3d": (BSplineCurve(w3), v, {}),
        "2d": (BSplineCurve(w2), v, {}),
        "duplicate": (BSplineCurve(dup), v, {}),
        "triplicate": (BSplineCurve(trip), v, {}),
        "quadruplicate": (BSplineCurve(quad), v, {}),
        "duplicate-ends": (BSplineCurve(ends), v, {}),
        "near-coincident": (BSplineCurve(near), v, {}),
        "dense": (BSplineCurve(dense_polyline(PRUNED["demo"], 200)), v, {}),
        "dense-smooth": (BSplineCurve(_wiggle(3, n=200, noise=0.0)), v, {}),
        "short": (BSplineCurve(1e3 + 1e-2 * _wiggle(3) / 30.0), v, {}),
        "tiny-at-origin": (BSplineCurve(1e-7 * _wiggle(2)), v, {}),
        "straight": (BSplineCurve(np.linspace([0, 0, 0], [100, 50, 10], 9)), v, {}),
        "straight-uneven": (
            BSplineCurve(np.array([[0, 0], [1, 0], [1.001, 0], [40, 0], [41, 0], [100, 0]], float)),
            v,
            {},
        ),
        "back-and-forth": (BSplineCurve(seg, degree=1), v, {}),
        "mid-span-reversal": (
            BSplineCurve(np.array([[0, 0, 0], [0, 0, 0], [0, 0, 10.0], [0, 0, 0]])),
            v,
            {},
        ),
        "line-degree1": (BSplineCurve(np.array([[0.0, 0.0], [10.0, 5.0]]), degree=1), v, {}),
        "end-speeds": (BSplineCurve(_wiggle(3, scale=40.0)), v, {"v_start": 3.0, "v_end": 2.0}),
        "bezier-2d": (bez, v, {}),
        "zigzag-degree1": (BSplineCurve(zig, degree=1), v, {}),
        "zigzag-degree2": (BSplineCurve(zig, degree=2), v, {}),  # C1: curvature jumps at knots
        "zigzag-degree3": (BSplineCurve(zig, degree=3), v, {}),
        "speed-only": (BSplineCurve(w3), Vehicle(max_speed=8.0), {}),
        "accel-only": (BSplineCurve(w3), Vehicle(max_accel=4.0), {}),
        "ball-model": (BSplineCurve(w3), v, {"accel_model": "ball"}),
        "collocation": (BSplineCurve(w3), v, {"discretization": "collocation"}),
    }


CASES = _cases()


@pytest.mark.parametrize("case", sorted(CASES))
def test_robustness_suite(case: str) -> None:
    curve, vehicle, kw = CASES[case]
    res = trajopt.retime(curve, vehicle, **kw)
    assert res.status is Status.OK, res.message
    tr, sm = res.trajectory, res.sampled
    assert np.isfinite(tr.duration) and tr.duration > 0.0
    for arr in (sm.t, sm.position, sm.velocity, sm.acceleration):
        assert np.all(np.isfinite(arr))
    v0, v1 = kw.get("v_start", 0.0), kw.get("v_end", 0.0)
    assert np.linalg.norm(tr(0.0, 1)) == pytest.approx(v0, abs=1e-9 + 1e-6 * v0)
    assert np.linalg.norm(tr(tr.duration, 1)) == pytest.approx(v1, abs=1e-9 + 1e-6 * v1)
    assert np.allclose(
        tr(np.array([0.0, tr.duration])),
        curve(np.array([0.0, 1.0])),
        rtol=0,
        atol=1e-9 * (1 + np.abs(curve(0.0)).max()),
    )
    vd = {k: getattr(vehicle, k) for k in ("max_speed", "max_accel") if getattr(vehicle, k)}
    cert = trajopt.certify(sm, free_scene(curve(0.0).shape[0], vd))
    assert timing_violations(cert) == []
    v, a = dense_norms(tr)
    if vehicle.max_speed:
        assert v <= 1.01 * vehicle.max_speed
    if vehicle.max_accel:
        assert a <= 1.01 * vehicle.max_accel


@pytest.mark.parametrize("case", sorted(CASES))
def test_native_passes_agree_with_toppra(case: str) -> None:
    """The default solver (numpy passes) against toppra's seidel LPs on the same problem."""
    curve, vehicle, kw = CASES[case]
    ours = trajopt.retime(curve, vehicle, sample=False, **kw)
    ref = trajopt.retime(curve, vehicle, sample=False, solver="seidel", **kw)
    assert ours.status is ref.status, (ours.message, ref.message)
    assert ours.grid_points == ref.grid_points
    assert ours.duration_s == pytest.approx(ref.duration_s, rel=1e-6)
    tr, rt = ours.trajectory, ref.trajectory
    np.testing.assert_allclose(
        tr.grid_speed, rt.grid_speed, rtol=1e-6, atol=1e-9 * rt.grid_speed.max()
    )


@pytest.mark.parametrize("name", sorted(PRUNED))
@pytest.mark.parametrize("kw", [{}, {"v_end": 1.0}], ids=["rest", "end-speed"])
def test_native_controllable_sets_equal_toppras(name: str, kw: dict) -> None:
    from trajopt.timing import toppra_backend

    seen: list = []
    real = toppra_backend.solve_profile

    def spy(*args, **kwargs):
        seen.append((args, kwargs))
        return real(*args, **kwargs)

    scene = load_builtin(name)
    import trajopt.timing.api as api

    api_solve, api.solve_profile = api.solve_profile, spy
    try:
        trajopt.retime(polyline_curve(PRUNED[name]), scene.vehicle, sample=False, **kw)
    finally:
        api.solve_profile = api_solve
    args, kwargs = seen[-1]
    kwargs = {k: v for k, v in kwargs.items() if k != "solver"}
    ours = real(*args, solver="native", **kwargs)
    ref = real(*args, solver="seidel", **kwargs)
    assert ours.status == ref.status == "ok"
    scale = float(np.nanmax(ref.K))
    np.testing.assert_allclose(ours.K, ref.K, rtol=1e-9, atol=1e-12 * scale)
    np.testing.assert_allclose(ours.x, ref.x, rtol=1e-6, atol=1e-12 * scale)


def test_default_retime_does_not_import_toppra() -> None:
    """toppra (and the matplotlib and scipy.interpolate it imports) stays out of the process."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np, trajopt\n"
        "from trajopt.core.curve import BSplineCurve\n"
        "from trajopt.world.scene import Vehicle\n"
        "c = BSplineCurve(np.array([[0, 0], [10, 0], [10, 10], [20, 10.0]]))\n"
        "r = trajopt.retime(c, Vehicle(max_speed=5.0, max_accel=2.0))\n"
        "assert r.ok, r.message\n"
        "print(sorted(m for m in ('toppra', 'matplotlib', 'scipy.interpolate') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


@pytest.mark.parametrize(
    "curve",
    [
        BSplineCurve(_wiggle(3, n=200)),  # 200 noisy control points: radii down to mm
        BSplineCurve(1e3 + 1e-4 * _wiggle(3) / 30.0),  # 0.1 mm at 1 km: rounding-bound samples
        BSplineCurve(np.array([[0, 0, 1], [14, 0, 0], [-1, 0, 0], [0, 0, 0]], float)),  # near-cusp
    ],
    ids=["kinky", "sub-mm-at-km", "near-cusp"],
)
def test_hopeless_inputs_give_a_status_never_nan(curve) -> None:
    res = trajopt.retime(curve, Vehicle(max_speed=8.0, max_accel=4.0), max_points=2000)
    assert res.status in (Status.OK, Status.SOLVER_ERROR)
    if res.ok:
        assert np.all(np.isfinite(res.sampled.acceleration))
    else:
        assert res.trajectory is None and res.message


def test_back_and_forth_stops_at_the_reversal() -> None:
    curve, vehicle, _ = CASES["back-and-forth"]
    tr = trajopt.retime(curve, vehicle).trajectory
    # the reversal is at the joint s = 1/2 (degree 1, uniform knots): speed 0 there
    i = np.argmin(np.abs(tr.grid_s - 0.5))
    assert tr.grid_s[i] == pytest.approx(0.5) and tr.grid_speed[i] == 0.0


# ------------------------------------------------------------------------------------------
# statuses and misuse
# ------------------------------------------------------------------------------------------
def test_unreachable_end_speed_is_infeasible() -> None:
    curve = BSplineCurve(np.linspace([0.0, 0.0], [10.0, 0.0], 5))
    res = trajopt.retime(curve, Vehicle(max_speed=50.0, max_accel=2.0), v_end=20.0)
    # from rest over 10 m at 2 m/s^2 at most sqrt(40) = 6.3 m/s
    assert res.status is Status.INFEASIBLE
    assert res.trajectory is None and res.sampled is None
    assert "v_end = 20" in res.message
    assert res.to_stage_dict()["status"] == "infeasible"


def test_start_speed_above_the_limit_is_infeasible() -> None:
    curve = BSplineCurve(np.linspace([0.0, 0.0], [10.0, 0.0], 5))
    res = trajopt.retime(curve, Vehicle(max_speed=5.0, max_accel=2.0), v_start=6.0)
    assert res.status is Status.INFEASIBLE and "v_start" in res.message


def test_end_speed_too_fast_for_the_final_curvature_is_infeasible() -> None:
    # a quarter circle of radius 10 m: 5 m/s needs 2.5 m/s^2 of normal acceleration
    th = np.linspace(0.0, np.pi / 2, 9)
    curve = BSplineCurve(np.stack([10 * np.cos(th), 10 * np.sin(th)], axis=1))
    res = trajopt.retime(curve, Vehicle(max_speed=20.0, max_accel=1.0), v_end=5.0)
    assert res.status is Status.INFEASIBLE


def test_reachable_end_speed_is_met() -> None:
    curve = BSplineCurve(np.linspace([0.0, 0.0], [10.0, 0.0], 5))
    res = trajopt.retime(curve, Vehicle(max_speed=50.0, max_accel=2.0), v_end=6.0)
    assert res.ok, res.message
    assert np.linalg.norm(res.trajectory(res.duration_s, 1)) == pytest.approx(6.0, rel=1e-9)


def test_zero_length_curve_is_invalid_input() -> None:
    res = trajopt.retime(BSplineCurve(np.ones((5, 3))), Vehicle(max_speed=1.0, max_accel=1.0))
    assert res.status is Status.INVALID_INPUT and res.trajectory is None
    assert "no length" in res.message


def test_no_limits_uses_cruise_speed_or_raises() -> None:
    curve = BSplineCurve(_wiggle(2))
    res = trajopt.retime(curve, Vehicle(cruise_speed=5.0))
    assert res.ok and "cruise_speed" in res.message
    assert res.sampled is not None
    assert np.linalg.norm(res.sampled.velocity, axis=1).max() <= 5.0 * (1 + 1e-9)
    with pytest.raises(InvalidParameterError, match="no max_speed, max_accel or cruise_speed"):
        trajopt.retime(curve, Vehicle())


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"safety": 0.7}, r"retime\.safety: must lie in"),
        ({"safety": 0.0}, r"retime\.grid_tol: must keep \(1 - safety\) \(1 \+ grid_tol\) <= 1"),
        ({"faces": 1}, r"retime\.faces: must be an integer >= 2"),
        ({"accel_model": "box"}, r"retime\.accel_model"),
        ({"solver": "gurobi"}, r"retime\.solver"),
        ({"frobnicate": 1}, r"retime\.frobnicate: unknown option"),
        ({"v_end": -1.0}, r"retime\.v_end"),
        ({"v_start": float("nan")}, r"retime\.v_start"),
    ],
)
def test_bad_arguments_raise(kw: dict, match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        trajopt.retime(BSplineCurve(_wiggle(2)), Vehicle(max_speed=1.0, max_accel=1.0), **kw)


def test_trajectory_interface() -> None:
    res = trajopt.retime(BSplineCurve(_wiggle(3)), Vehicle(max_speed=8.0, max_accel=4.0))
    tr = res.trajectory
    assert tr(0.5).shape == (3,) and tr(np.array([0.0, 0.5]), 2).shape == (2, 3)
    with pytest.raises(ValueError, match="order"):
        tr(0.0, 3)
    with pytest.raises(ValueError, match="t must lie"):
        tr(tr.duration + 1.0)
    sm = tr.sample(0.05)
    assert isinstance(sm, SampledTrajectory)
    assert sm.duration == pytest.approx(tr.duration) and np.all(np.diff(sm.t) <= 0.05 + 1e-12)
    assert np.allclose(sm.position, tr(sm.t))
    assert np.allclose(tr.to_sampled(1).t, tr.grid_times)
    assert "TimedTrajectory" in repr(tr)


# ------------------------------------------------------------------------------------------
# the inner polytopes
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("m", [2, 3, 16, 64])
def test_plane_polygon_is_inscribed_in_the_half_disc(m: int) -> None:
    normals, ratio = plane_polygon(m)
    # vertices: (+-1, 0) and the intersections of consecutive faces
    verts = [np.array([1.0, 0.0]), np.array([-1.0, 0.0])]
    for j in range(m - 1):
        A = normals[j : j + 2]
        verts.append(np.linalg.solve(A, [ratio, ratio]))
    for v in verts:
        assert np.all(normals @ v <= ratio + 1e-12)
        assert np.linalg.norm(v) <= 1.0 + 1e-12
    assert ratio == pytest.approx(math.cos(math.pi / (2 * m)))


@pytest.mark.parametrize(("k", "dim"), [(8, 2), (64, 3), (200, 3)])
def test_ball_polytope_lies_inside_the_unit_ball(k: int, dim: int) -> None:
    from scipy.spatial import HalfspaceIntersection

    n, dmin = ball_directions(k, dim)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    hs = HalfspaceIntersection(np.hstack([n, -dmin * np.ones((k, 1))]), np.zeros(dim))
    assert np.linalg.norm(hs.intersections, axis=1).max() <= 1.0 + 1e-9
    assert np.linalg.norm(hs.intersections, axis=1).max() >= 1.0 - 1e-6  # and touches it


# ------------------------------------------------------------------------------------------
# invariants (hypothesis)
# ------------------------------------------------------------------------------------------
points = st.integers(min_value=4, max_value=9).flatmap(
    lambda n: st.lists(
        st.lists(st.floats(-50, 50, allow_nan=False), min_size=3, max_size=3),
        min_size=n,
        max_size=n,
    )
)


@settings(
    max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(
    pts=points,
    v_max=st.floats(1.0, 30.0),
    a_max=st.floats(0.5, 10.0),
    flat=st.booleans(),
)
def test_invariants(pts, v_max: float, a_max: float, flat: bool) -> None:
    P = np.array(pts)
    if flat:
        P = P[:, :2]
    curve = BSplineCurve(P)
    vehicle = Vehicle(max_speed=v_max, max_accel=a_max)
    res = trajopt.retime(curve, vehicle)
    if res.status is Status.INVALID_INPUT:  # all points equal
        assert np.ptp(P, axis=0).max() == 0.0
        return
    sp = np.linalg.norm(curve(np.linspace(0.0, 1.0, 20_001), 1), axis=1)
    if res.status is Status.SOLVER_ERROR:
        # only a near-cusp (|c_s| dips to ~1e-4 of its peak without vanishing:
        # turn radii of micrometres) may end here, with the figures, never NaN
        assert res.trajectory is None and res.message
        assert sp.min() <= 1e-3 * sp.max(), res.message
        return
    assert res.status is Status.OK, res.message
    tr = res.trajectory
    t = tr.grid_times
    assert np.all(np.diff(t) > 0.0) and np.isfinite(tr.duration)
    v, a = dense_norms(tr)
    assert v <= 1.01 * v_max and a <= 1.01 * a_max
    sp, ac, err = (
        res.info["hermite_max_speed"],
        res.info["hermite_max_accel"],
        res.info["hermite_stored_accel_error"],
    )
    assert sp <= v_max and ac <= a_max and err <= 0.01 * a_max
    # faster vehicles are never slower
    faster = trajopt.retime(curve, Vehicle(max_speed=2 * v_max, max_accel=2 * a_max), sample=False)
    assert faster.ok and faster.duration_s <= tr.duration * (1 + 1e-9)


@settings(
    max_examples=10, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(
    v_start=st.floats(0.0, 12.0),
    v_end=st.floats(0.0, 12.0),
    scale=st.sampled_from([1.0, 20.0]),
)
def test_boundary_speeds_are_met_or_infeasible(v_start: float, v_end: float, scale: float) -> None:
    curve = BSplineCurve(_wiggle(3, scale=scale))
    vehicle = Vehicle(max_speed=8.0, max_accel=4.0)
    res = trajopt.retime(curve, vehicle, v_start=v_start, v_end=v_end)
    assert res.status in (Status.OK, Status.INFEASIBLE), res.message
    json.dumps(res.to_stage_dict())
    if res.status is Status.INFEASIBLE:
        assert res.trajectory is None and ("v_start" in res.message or "v_end" in res.message)
        # above the limit, or the fastest profile from v_start cannot end at v_end
        # (or vice versa): then a rest-to-rest retiming still works
        assert trajopt.retime(curve, vehicle, sample=False).ok
        return
    tr = res.trajectory
    assert np.linalg.norm(tr(0.0, 1)) == pytest.approx(v_start, abs=1e-9, rel=1e-6)
    assert np.linalg.norm(tr(tr.duration, 1)) == pytest.approx(v_end, abs=1e-9, rel=1e-6)
    cert = trajopt.certify(res.sampled, free_scene(3, {"max_speed": 8.0, "max_accel": 4.0}))
    assert timing_violations(cert) == []


def test_speed_cap_slows_the_vehicle_where_asked() -> None:
    curve = polyline_curve(PRUNED["paper001-2d-simple"])
    vehicle = Vehicle(max_speed=8.0, max_accel=6.0)

    def cap(s: np.ndarray) -> np.ndarray:
        return np.where((s > 0.4) & (s < 0.6), 2.0, np.inf)

    free = trajopt.retime(curve, vehicle)
    slow = trajopt.retime(curve, vehicle, speed_cap=cap)
    assert free.ok and slow.ok, slow.message
    assert slow.duration_s > free.duration_s
    tr = slow.trajectory
    t = np.linspace(0.0, tr.duration, 20_001)
    v = np.linalg.norm(tr(t, 1), axis=1)
    # where the vehicle is inside the capped stretch (by arc length of the grid)
    s_of_t = np.interp(t, tr.grid_times, tr.grid_s)
    inside = (s_of_t > 0.41) & (s_of_t < 0.59)
    assert inside.any() and v[inside].max() <= 2.0 * 1.01
    assert v.max() <= 8.0 * 1.01
    cert = trajopt.certify(slow.sampled, load_builtin("paper001-2d-simple"))
    assert timing_violations(cert) == []
    # a cap below the start speed is infeasible, a bad cap is misuse
    res = trajopt.retime(curve, vehicle, v_start=3.0, speed_cap=lambda s: np.full_like(s, 2.0))
    assert res.status is Status.INFEASIBLE and "speed_cap" in res.message
    with pytest.raises(InvalidParameterError, match="speed_cap"):
        trajopt.retime(curve, vehicle, speed_cap=lambda s: -np.ones_like(s))


def test_native_backward_with_a_positive_lower_speed_bound_matches_linear_programs() -> None:
    """Ending at rest but with x >= x_min > 0 on some stages, the sets are the LPs' (review finding).

    The rest shortcut assumes (u, x) = (0, 0) feasible at every stage; with a positive
    lower bound of x it is not, and the sets must come from the stage-by-stage pass.
    The reference is scipy's linprog on each stage's exact projection.
    """
    from scipy.optimize import linprog

    from trajopt.timing.reachability import backward

    rng = np.random.default_rng(3)
    n, r = 12, 4
    alpha = np.concatenate([np.ones((n + 1, 2)), -np.ones((n + 1, 2))], axis=1)
    beta = rng.uniform(0.2, 1.0, (n + 1, r)) * np.array([1, 1, -1, -1]) * 0.1
    gamma = rng.uniform(1.0, 2.0, (n + 1, r))
    xbound = np.column_stack([np.zeros(n + 1), np.full(n + 1, 50.0)])
    xbound[3:7, 0] = 0.3  # a positive lower bound of x = sdot^2 on four stages
    deltas = np.full(n, 0.02)  # short stages: the bound reaches back to stage 2
    K = backward(alpha, beta, gamma, xbound, deltas, 0.0)
    assert K[2, 0] > 0.1  # the case of the review: K_{i+1} with a positive lower end
    for i in range(n - 1, -1, -1):
        if not np.all(np.isfinite(K[i + 1])):
            assert not np.all(np.isfinite(K[i]))
            continue
        # variables (u, x): alpha u + beta x <= gamma, xbound, K_{i+1} on x + 2 delta u
        a_ub = np.column_stack([alpha[i], beta[i]])
        two_d = 2.0 * deltas[i]
        a_ub = np.vstack([a_ub, [two_d, 1.0], [-two_d, -1.0]])
        b_ub = np.concatenate([gamma[i], [K[i + 1, 1], -K[i + 1, 0]]])
        bounds = [(None, None), (max(xbound[i, 0], 0.0), xbound[i, 1])]
        lo = linprog([0, 1], A_ub=a_ub, b_ub=b_ub, bounds=bounds)
        hi = linprog([0, -1], A_ub=a_ub, b_ub=b_ub, bounds=bounds)
        if lo.status == 2:  # infeasible stage: the pass stops with NaN rows from here on
            assert not np.all(np.isfinite(K[i]))
            break
        np.testing.assert_allclose(K[i], [lo.fun, -hi.fun], atol=1e-7, rtol=1e-7)
