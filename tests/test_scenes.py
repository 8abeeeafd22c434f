"""The built-in scenes: catalogue, reproducibility, loading, and what each promises.

Distances come from :mod:`trajopt.world.reference` (plain numpy); the
detour figures of the threat fields from the independent visibility graph of
``tools/make_scenes.py``, whose path is cross-checked here against the
reference distances.
"""

from __future__ import annotations

import importlib.util
import itertools
import math
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

import trajopt
from trajopt.core.errors import SceneError
from trajopt.scenes import SUMMARIES, list_scenes, load_builtin, scene_names, scene_path
from trajopt.world.reference import min_signed_distance

ROOT = Path(__file__).resolve().parents[1]
NAMES = scene_names()
PAPER = [n for n in NAMES if n.startswith("paper")]
THREAT_FIELDS = [n for n in NAMES if n.startswith("paper000")]


@pytest.fixture(scope="module")
def gen() -> ModuleType:
    """``tools/make_scenes.py`` imported as a module."""
    spec = importlib.util.spec_from_file_location("make_scenes", ROOT / "tools" / "make_scenes.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["make_scenes"] = mod  # dataclasses look their module up here
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def scenes() -> dict[str, trajopt.Scene]:
    return {name: load_builtin(name) for name in NAMES}


def _dist(
    scene: trajopt.Scene,
    points: np.ndarray,
    t: float | np.ndarray = 0.0,
    moving: bool | None = None,
):
    """Reference signed distance to the scene's obstacles (all, only static, or only moving)."""
    obs = [o for o in scene.obstacles if moving is None or o.moving == moving]
    return min_signed_distance(obs, np.atleast_2d(points), t)[0]


def _segment(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


# --- catalogue and files -------------------------------------------------------------


def test_catalogue_generator_and_data_files_agree(gen: ModuleType) -> None:
    files = {p.stem for p in scene_path(NAMES[0]).parent.glob("*.yaml")}
    assert files == set(SUMMARIES) == set(gen.BUILDERS)
    assert set(gen.SEEDS) <= set(gen.BUILDERS)


def test_list_scenes_reports_every_scene() -> None:
    infos = list_scenes()
    assert [i.name for i in infos] == NAMES == sorted(NAMES)
    assert {i.name: i.dim for i in infos} == {
        "demo": 3,
        "paper000-env1": 3,
        "paper000-env2": 3,
        "paper000-env3": 3,
        "paper001-2d-simple": 2,
        "paper001-2d-complex": 2,
        "paper001-3d-simple": 3,
        "paper001-3d-corridor": 3,
    }
    for info in infos:
        assert info.summary == SUMMARIES[info.name] and info.n_obstacles > 0


def test_files_are_what_the_generator_writes(gen: ModuleType) -> None:
    for name, text in gen.render_all().items():
        assert scene_path(name).read_text(encoding="utf-8") == text, (
            f"{name}: run python tools/make_scenes.py"
        )


def test_files_say_what_they_are_and_who_wrote_them() -> None:
    for name in NAMES:
        head = scene_path(name).read_text(encoding="utf-8").splitlines()[:4]
        assert head[0] == f"# {name}: {SUMMARIES[name]}"
        assert all(line.startswith("#") for line in head)
        assert "tools/make_scenes.py" in head[1]


def test_unknown_name_lists_the_valid_ones() -> None:
    for call in (load_builtin, scene_path):
        with pytest.raises(SceneError) as err:
            call("paper002-env9")
        msg = str(err.value)
        assert "paper002-env9" in msg and all(name in msg for name in NAMES)


# --- every scene -------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_scene_loads_and_matches_its_listing(name: str, scenes: dict[str, trajopt.Scene]) -> None:
    scene = scenes[name]
    info = {i.name: i for i in list_scenes()}[name]
    assert scene.name == name and scene.dim == info.dim and len(scene.obstacles) == info.n_obstacles
    assert trajopt.load_scene(scene_path(name)) == scene


@pytest.mark.parametrize("name", NAMES)
def test_start_and_goal_are_free(name: str, scenes: dict[str, trajopt.Scene]) -> None:
    scene = scenes[name]
    ends = np.vstack([scene.start, scene.goal])
    assert np.all(_dist(scene, ends) > scene.inflation)
    assert np.all((ends > scene.bounds_min) & (ends < scene.bounds_max))
    if scene.altitude is not None:
        assert np.all((ends[:, 2] > scene.altitude[0]) & (ends[:, 2] < scene.altitude[1]))


@pytest.mark.parametrize("name", NAMES)
def test_straight_segment_is_blocked_by_static_obstacles(
    name: str, scenes: dict[str, trajopt.Scene]
) -> None:
    scene = scenes[name]
    pts = _segment(scene.start, scene.goal, 4001)
    assert _dist(scene, pts, moving=False).min() < scene.inflation


@pytest.mark.parametrize("name", NAMES)
def test_vehicle_limits_are_consistent(name: str, scenes: dict[str, trajopt.Scene]) -> None:
    """Cruise fits the speed limit, a minimum-radius turn at cruise fits the acceleration limit,
    and the climb from start to goal fits the pitch limit."""
    v = scenes[name].vehicle
    assert v.cruise_speed is not None and v.cruise_speed <= v.max_speed
    assert v.cruise_speed**2 / v.min_turn_radius <= v.max_accel
    d = scenes[name].goal - scenes[name].start
    if len(d) == 3:
        assert math.degrees(math.atan2(abs(d[2]), np.hypot(d[0], d[1]))) <= v.max_pitch_deg


@pytest.mark.parametrize("name", NAMES)
def test_moving_obstacles_are_slow_and_never_reach_start_or_goal(
    name: str, scenes: dict[str, trajopt.Scene]
) -> None:
    """Over twice the straight-line flight time at cruise speed."""
    scene = scenes[name]
    movers = [o for o in scene.obstacles if o.moving]
    if not movers:
        return
    vmax = max(float(np.linalg.norm(o.velocity)) for o in movers)
    assert vmax <= 2.0
    horizon = 2.0 * float(np.linalg.norm(scene.goal - scene.start)) / scene.vehicle.cruise_speed
    t = np.linspace(0.0, horizon, 401)
    slack = vmax * (t[1] - t[0]) / 2.0  # the distance changes by at most |v| dt
    for end in (scene.start, scene.goal):
        d = _dist(scene, np.tile(end, (len(t), 1)), t, moving=True)
        assert d.min() - slack > scene.inflation


# --- paper 000: threat fields ----------------------------------------------------------


@pytest.mark.parametrize("name", THREAT_FIELDS)
def test_threat_zones_cannot_be_overflown(name: str, scenes: dict[str, trajopt.Scene]) -> None:
    """Radar zones are hemispheres, artillery zones cylinders from the ground, all above the band."""
    scene = scenes[name]
    top = scene.altitude[1] + scene.inflation
    for ob in scene.obstacles:
        if ob.kind == "sphere":
            assert ob.center[2] == 0.0 and ob.radius > top
        else:
            assert ob.kind == "cylinder" and ob.z[0] == 0.0 and ob.z[1] > top


@pytest.mark.parametrize("name", THREAT_FIELDS)
def test_threat_field_detour_is_in_the_papers_range(
    name: str, gen: ModuleType, scenes: dict[str, trajopt.Scene]
) -> None:
    """A constant-altitude path 1.02-1.10 times the straight distance exists (coarse visibility graph,
    an upper bound), and it is free by the reference distances."""
    scene = scenes[name]
    raw = gen.build(name)
    z0 = float(scene.start[2])
    length, path = gen.shortest_path_2d(
        gen.zone_discs(raw, z0),
        0.0,
        scene.start[:2],
        scene.goal[:2],
        scene.bounds_min[:2],
        scene.bounds_max[:2],
        32,
    )
    ratio = length / float(np.linalg.norm(scene.goal - scene.start))
    assert 1.02 <= ratio <= 1.10
    pts = np.vstack(
        [
            _segment(a, b, max(2, int(np.linalg.norm(b - a) / 5.0)))
            for a, b in itertools.pairwise(path)
        ]
    )
    pts3 = np.c_[pts, np.full(len(pts), z0)]
    assert _dist(scene, pts3).min() >= scene.inflation - 1e-6


# --- paper 001: the narrow corridor -------------------------------------------------------


def test_corridor_wall_leaves_only_the_hole(
    gen: ModuleType, scenes: dict[str, trajopt.Scene]
) -> None:
    """Across the whole cross-section of the cube, inside the wall's thickness, only the hole is free."""
    scene = scenes["paper001-3d-corridor"]
    (x0, x1), (hy, hz), w = (
        gen.CORRIDOR["x"],
        gen.CORRIDOR["hole_center"],
        gen.CORRIDOR["hole_size"],
    )
    lo, hi = scene.bounds_min, scene.bounds_max
    y, z = np.meshgrid(
        np.linspace(lo[1], hi[1], 161), np.linspace(lo[2], hi[2], 161), indexing="ij"
    )
    in_hole = (np.abs(y - hy) < w / 2) & (np.abs(z - hz) < w / 2)
    for x in (x0, 0.5 * (x0 + x1), x1):
        pts = np.c_[np.full(y.size, x), y.ravel(), z.ravel()]
        d = _dist(scene, pts, moving=False)
        assert np.all(d[~in_hole.ravel()] <= 1e-9)  # on or inside the wall
    # the hole is open for the vehicle: its axis keeps w/2 - R = 0.45 m of clearance
    axis = np.c_[np.linspace(x0 - 1.0, x1 + 1.0, 201), np.full(201, hy), np.full(201, hz)]
    clearance = _dist(scene, axis, moving=False) - scene.inflation
    assert clearance.min() == pytest.approx(w / 2 - scene.inflation, abs=1e-9)
    # and so narrow that the inflated opening is 0.9 m
    assert w - 2 * scene.inflation == pytest.approx(0.9)


def test_corridor_movers_stay_away_from_the_hole(
    gen: ModuleType, scenes: dict[str, trajopt.Scene]
) -> None:
    scene = scenes["paper001-3d-corridor"]
    hy, hz = gen.CORRIDOR["hole_center"]
    hole = np.array([0.5 * sum(gen.CORRIDOR["x"]), hy, hz])
    t = np.linspace(0.0, 60.0, 241)
    assert _dist(scene, np.tile(hole, (len(t), 1)), t, moving=True).min() > 5.0
