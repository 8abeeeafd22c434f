"""Malformed scenes: one per rule, each with its exact one-line message."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from trajopt.core.errors import SceneError
from trajopt.world.scene import load_scene, scene_from_dict

DELETE = object()

BASE3: dict[str, Any] = {
    "version": 1,
    "name": "t3",
    "bounds": {"min": [0, 0, 0], "max": [20000, 20000, 2000]},
    "altitude": [100, 1800],
    "start": [0, 0, 500],
    "goal": [20000, 20000, 500],
    "margin": 200,
    "vehicle": {"radius": 0.3, "max_pitch_deg": 25, "max_speed": 40, "cruise_speed": 30},
    "obstacles": [
        {"sphere": {"center": [8000, 9000, 0], "radius": 2000, "label": "radar-1"}},
        {"cylinder": {"center": [12000, 5000], "radius": 1500, "z": [0, 2000]}},
        {"box": {"center": [5000, 15000, 500], "size": [200, 100, 300], "rpy_deg": [0, 0, 30]}},
        {
            "polyhedron": {
                "vertices": [
                    [15000, 15000, 0],
                    [16000, 15000, 0],
                    [15000, 16000, 0],
                    [15000, 15000, 1000],
                ]
            }
        },
        {"sphere": {"center": [10000, 10000, 1000], "radius": 100, "velocity": [5, 0, 0]}},
    ],
    "formation": {
        "followers": [{"offset": [-150, -150, -150]}, {"offset": [-150, 150, -150]}],
        "separation": 100,
        "gains": {"k0": 5},
    },
}

BASE2: dict[str, Any] = {
    "version": 1,
    "name": "t2",
    "bounds": {"min": [0, 0], "max": [100, 100]},
    "start": [1, 1],
    "goal": [99, 99],
    "obstacles": [
        {"circle": {"center": [50, 50], "radius": 10}},
        {"rectangle": {"center": [20, 70], "size": [10, 5], "angle_deg": 30}},
        {"polygon": {"vertices": [[70, 20], [80, 20], [75, 30]]}},
    ],
}

VALID3 = "sphere, cylinder, box, polyhedron"
VALID2 = "circle, rectangle, polygon"
TOP = "version, name, bounds, altitude, start, goal, margin, vehicle, obstacles, formation"
VEHICLE = "radius, max_pitch_deg, max_turn_deg, min_turn_radius, max_speed, max_accel, cruise_speed"
INFL = "inflated by vehicle.radius + margin = 200.3"


def edited(base: dict[str, Any], *edits: tuple[tuple[Any, ...], Any]) -> dict[str, Any]:
    """A deep copy of ``base`` with ``value`` set (or DELETE'd) at each key path."""
    doc = copy.deepcopy(base)
    for path, value in edits:
        node = doc
        for key in path[:-1]:
            node = node[key]
        if value is DELETE:
            del node[path[-1]]
        else:
            node[path[-1]] = value
    return doc


def e3(*edits: tuple[tuple[Any, ...], Any]) -> dict[str, Any]:
    return edited(BASE3, *edits)


def e2(*edits: tuple[tuple[Any, ...], Any]) -> dict[str, Any]:
    return edited(BASE2, *edits)


def _flat_tetra() -> list[list[int]]:
    return [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]


CASES = [
    # --- document and version
    ([1, 2], "a scene must be a mapping of the keys of spec/scene.md, got [1, 2]", "not-a-mapping"),
    (e3((("version",), DELETE)), "version: required key is missing", "version-missing"),
    (e3((("version",), 2)), "version: must be 1, got 2", "version-2"),
    (e3((("version",), "1")), "version: must be 1, got '1'", "version-string"),
    (e3((("version",), True)), "version: must be 1, got True", "version-bool"),
    (e3((("vehicle", 3), 1)), "vehicle: keys must be strings, got 3", "non-string-key"),
    # --- top-level keys, name
    (e3((("obstacle",), [])), f"obstacle: unknown key (valid: {TOP})", "unknown-top-key"),
    (e3((("name",), DELETE)), "name: required key is missing", "name-missing"),
    (e3((("name",), 5)), "name: must be a string, got 5", "name-type"),
    (e3((("name",), "")), "name: must be a non-empty string, got ''", "name-empty"),
    # --- bounds
    (e3((("bounds",), DELETE)), "bounds: required key is missing", "bounds-missing"),
    (e3((("bounds", "max"), DELETE)), "bounds.max: required key is missing", "bounds-max-missing"),
    (e3((("bounds",), [0, 1])), "bounds: must be a mapping, got [0, 1]", "bounds-type"),
    (e3((("bounds", "lo"), [0])), "bounds.lo: unknown key (valid: min, max)", "bounds-unknown"),
    (
        e3((("bounds", "min"), [0])),
        "bounds.min: must have 2 or 3 numbers (the dimension of the scene), got [0]",
        "bounds-dim",
    ),
    (
        e3((("bounds", "max"), [1, 2])),
        "bounds.max: must have 3 numbers (the dimension of bounds.min), got [1, 2]",
        "bounds-max-length",
    ),
    (
        e3((("bounds", "min", 1), 7.0), (("bounds", "max", 1), 5.0)),
        "bounds.min[1]: must be < bounds.max[1] (5.0), got 7.0",
        "bounds-order",
    ),
    (e3((("bounds", "min", 0), "a")), "bounds.min[0]: must be a number, got 'a'", "number-type"),
    (
        e3((("bounds", "max", 2), float("inf"))),
        "bounds.max[2]: must be a finite number, got inf",
        "non-finite-inf",
    ),
    (e3((("margin",), float("nan"))), "margin: must be a finite number, got nan", "non-finite-nan"),
    (e3((("margin",), True)), "margin: must be a number, got True", "bool-not-number"),
    (e3((("margin",), -1)), "margin: must be >= 0, got -1", "margin-negative"),
    # --- altitude
    (
        e2((("altitude",), [1, 2])),
        "altitude: only allowed in a 3D scene (bounds.min has 2 numbers), got [1, 2]",
        "altitude-2d",
    ),
    (
        e3((("altitude",), [1, 2, 3])),
        "altitude: must have 2 numbers (H_min, H_max), got [1, 2, 3]",
        "altitude-length",
    ),
    (
        e3((("altitude",), [1800, 100])),
        "altitude[0]: must be < altitude[1] (100), got 1800",
        "altitude-order",
    ),
    # --- start and goal
    (e3((("start",), DELETE)), "start: required key is missing", "start-missing"),
    (e3((("start",), "abc")), "start: must be a list, got 'abc'", "start-type"),
    (
        e3((("start",), [1, 2])),
        "start: must have 3 numbers (the dimension of bounds.min), got [1, 2]",
        "start-length",
    ),
    (
        e3((("start",), [-5, 0, 500])),
        "start[0]: must be within bounds.min[0] .. bounds.max[0] (0 .. 20000), got -5",
        "start-outside-bounds",
    ),
    (
        e3((("goal",), [20000, 20000, 100])),
        "goal[2]: must be strictly inside the altitude band (100 < z < 1800), got 100",
        "goal-outside-band",
    ),
    (
        e2((("goal",), [99, 101])),
        "goal[1]: must be within bounds.min[1] .. bounds.max[1] (0 .. 100), got 101",
        "goal-outside-bounds-2d",
    ),
    # --- vehicle
    (
        e3((("vehicle", "max_sped"), 3)),
        f"vehicle.max_sped: unknown key (valid: {VEHICLE})",
        "vehicle-unknown",
    ),
    (e3((("vehicle",), 3)), "vehicle: must be a mapping, got 3", "vehicle-type"),
    (
        e3((("vehicle", "max_pitch_deg"), 0)),
        "vehicle.max_pitch_deg: must be > 0, got 0",
        "pitch-zero",
    ),
    (
        e3((("vehicle", "max_pitch_deg"), 95)),
        "vehicle.max_pitch_deg: must be <= 90, got 95",
        "pitch-range",
    ),
    (
        e3((("vehicle", "max_turn_deg"), 200)),
        "vehicle.max_turn_deg: must be <= 180, got 200",
        "turn-range",
    ),
    (e3((("vehicle", "radius"), -0.1)), "vehicle.radius: must be >= 0, got -0.1", "vehicle-radius"),
    (
        e3((("vehicle", "max_speed"), -1)),
        "vehicle.max_speed: must be > 0, got -1",
        "limit-positive",
    ),
    (
        e3((("vehicle", "max_accel"), "5")),
        "vehicle.max_accel: must be a number, got '5'",
        "limit-type",
    ),
    (
        e3((("vehicle", "cruise_speed"), 50)),
        "vehicle.cruise_speed: must be <= vehicle.max_speed (40), got 50",
        "cruise-above-max",
    ),
    # --- obstacle items
    (e3((("obstacles",), {})), "obstacles: must be a list, got {}", "obstacles-type"),
    (
        e3((("obstacles", 0), "sphere")),
        "obstacles[0]: must be a mapping, got 'sphere'",
        "item-type",
    ),
    (
        e3((("obstacles", 0), {})),
        f"obstacles[0]: must have exactly one key, one of: {VALID3}, got {{}}",
        "item-no-key",
    ),
    (
        e3((("obstacles", 1, "box"), {"center": [1, 1, 1], "size": [1, 1, 1]})),
        f"obstacles[1]: must have exactly one key, one of: {VALID3}, got {{'cylinder': ",
        "item-two-keys",
    ),
    (
        e3((("obstacles", 0), {"spehre": {"center": [1, 1, 1], "radius": 1}})),
        f"obstacles[0].spehre: unknown key (valid: {VALID3})",
        "unknown-kind-3d",
    ),
    (
        e2((("obstacles", 0), {"sphere": {"center": [1, 1, 1], "radius": 1}})),
        "obstacles[0]: a 3D obstacle (sphere) in a 2D scene",
        "3d-in-2d",
    ),
    (
        e2((("obstacles", 0), {"cirle": {"center": [1, 1], "radius": 1}})),
        f"obstacles[0].cirle: unknown key (valid: {VALID2})",
        "unknown-kind-2d",
    ),
    (
        e3((("obstacles", 1), {"circle": {"center": [1, 1], "radius": 1}})),
        "obstacles[1]: a 2D obstacle (circle) in a 3D scene",
        "2d-in-3d",
    ),
    (
        e3((("obstacles", 0, "sphere"), None)),
        "obstacles[0].sphere: must be a mapping, got None",
        "body-null",
    ),
    # --- sphere / circle
    (
        e3((("obstacles", 2), {"sphere": {"center": [1, 1, 1], "radius": -2}})),
        "obstacles[2].sphere.radius: must be > 0, got -2",
        "sphere-radius",
    ),
    (
        e3((("obstacles", 0, "sphere", "radius"), DELETE)),
        "obstacles[0].sphere.radius: required key is missing",
        "sphere-radius-missing",
    ),
    (
        e3((("obstacles", 0, "sphere", "center"), [1, 2])),
        "obstacles[0].sphere.center: must have 3 numbers (the dimension of bounds.min), got [1, 2]",
        "sphere-center-length",
    ),
    (
        e3((("obstacles", 0, "sphere", "centre"), [1, 2, 3])),
        "obstacles[0].sphere.centre: unknown key (valid: center, radius, velocity, label)",
        "sphere-unknown-key",
    ),
    (
        e3((("obstacles", 0, "sphere", "label"), 5)),
        "obstacles[0].sphere.label: must be a string, got 5",
        "label-type",
    ),
    (
        e3((("obstacles", 4, "sphere", "velocity"), [1, 0])),
        "obstacles[4].sphere.velocity: must have 3 numbers (the dimension of bounds.min), got [1, 0]",
        "velocity-length",
    ),
    (
        e3((("obstacles", 4, "sphere", "velocity", 0), float("nan"))),
        "obstacles[4].sphere.velocity[0]: must be a finite number, got nan",
        "velocity-finite",
    ),
    (
        e2((("obstacles", 0, "circle", "center"), [1, 2, 3])),
        "obstacles[0].circle.center: must have 2 numbers (the dimension of bounds.min), got [1, 2, 3]",
        "circle-center-length",
    ),
    (
        e2((("obstacles", 0, "circle", "radius"), 0)),
        "obstacles[0].circle.radius: must be > 0, got 0",
        "circle-radius",
    ),
    # --- cylinder
    (
        e3((("obstacles", 1, "cylinder", "center"), [1, 2, 3])),
        "obstacles[1].cylinder.center: must have 2 numbers (x, y of the vertical axis), got [1, 2, 3]",
        "cylinder-center-length",
    ),
    (
        e3((("obstacles", 1, "cylinder", "z"), [5])),
        "obstacles[1].cylinder.z: must have 2 numbers (z_min, z_max), got [5]",
        "cylinder-z-length",
    ),
    (
        e3((("obstacles", 1, "cylinder", "z"), [5, 2])),
        "obstacles[1].cylinder.z[0]: must be < z[1] (2), got 5",
        "cylinder-z-order",
    ),
    (
        e3((("obstacles", 1, "cylinder", "radius"), -1)),
        "obstacles[1].cylinder.radius: must be > 0, got -1",
        "cylinder-radius",
    ),
    # --- box / rectangle
    (
        e3((("obstacles", 2, "box", "size"), [200, 0, 300])),
        "obstacles[2].box.size[1]: must be > 0, got 0",
        "box-size",
    ),
    (
        e3((("obstacles", 2, "box", "size"), [2, 1])),
        "obstacles[2].box.size: must have 3 numbers (the dimension of bounds.min), got [2, 1]",
        "box-size-length",
    ),
    (
        e3((("obstacles", 2, "box", "rpy_deg"), [0, 30])),
        "obstacles[2].box.rpy_deg: must have 3 numbers (roll, pitch, yaw), got [0, 30]",
        "box-rpy-length",
    ),
    (
        e2((("obstacles", 1, "rectangle", "size", 0), -1)),
        "obstacles[1].rectangle.size[0]: must be > 0, got -1",
        "rectangle-size",
    ),
    (
        e2((("obstacles", 1, "rectangle", "angle_deg"), "x")),
        "obstacles[1].rectangle.angle_deg: must be a number, got 'x'",
        "rectangle-angle-type",
    ),
    (
        e2((("obstacles", 1, "rectangle", "rpy_deg"), [0, 0, 0])),
        "obstacles[1].rectangle.rpy_deg: unknown key (valid: center, size, angle_deg, velocity, label)",
        "rectangle-unknown-key",
    ),
    # --- polyhedron / polygon
    (
        e3((("obstacles", 3, "polyhedron", "vertices"), _flat_tetra())),
        "obstacles[3].polyhedron.vertices: flat or degenerate hull (needs 4 affinely independent points)",
        "polyhedron-flat",
    ),
    (
        e3((("obstacles", 3, "polyhedron", "vertices"), [[0, 0, 0], [1, 0, 0], [0, 1, 0]])),
        "obstacles[3].polyhedron.vertices: must have at least 4 vertices, got [[0, 0, 0], [1, 0, 0], [0, 1, 0]]",
        "polyhedron-too-few",
    ),
    (
        e3((("obstacles", 3, "polyhedron", "vertices", 1), [1, 0])),
        "obstacles[3].polyhedron.vertices[1]: must have 3 numbers (the dimension of bounds.min), got [1, 0]",
        "polyhedron-vertex-length",
    ),
    (
        e3((("obstacles", 3, "polyhedron", "vertices", 1, 2), "z")),
        "obstacles[3].polyhedron.vertices[1][2]: must be a number, got 'z'",
        "polyhedron-vertex-type",
    ),
    (
        e2((("obstacles", 2, "polygon", "vertices"), [[0, 0], [1, 1], [2, 2], [3, 3]])),
        "obstacles[2].polygon.vertices: flat or degenerate hull (needs 3 affinely independent points)",
        "polygon-collinear",
    ),
    (
        e2((("obstacles", 2, "polygon", "vertices"), [[0, 0], [1, 1]])),
        "obstacles[2].polygon.vertices: must have at least 3 vertices, got [[0, 0], [1, 1]]",
        "polygon-too-few",
    ),
    # --- start and goal against the inflated obstacles
    (
        e3((("obstacles", 0, "sphere", "center"), [0, 0, 2600])),  # 100 m from the start
        f"start: inside obstacles[0] (sphere 'radar-1') {INFL}, got [0, 0, 500]",
        "start-in-inflated-obstacle",
    ),
    (
        e3((("obstacles", 4, "sphere", "center"), [0, 50, 500])),
        f"start: inside obstacles[4] (sphere) {INFL}, got [0, 0, 500]",
        "start-in-moving-obstacle-at-t0",
    ),
    (
        e3((("obstacles", 1, "cylinder", "center"), [20000, 21000])),
        f"goal: inside obstacles[1] (cylinder) {INFL}, got [20000, 20000, 500]",
        "goal-in-static-obstacle",
    ),
    (
        e2((("obstacles", 2, "polygon", "vertices"), [[90, 90], [100, 90], [100, 100]])),
        "goal: inside obstacles[2] (polygon) inflated by vehicle.radius + margin = 0.0, got [99, 99]",
        "goal-in-polygon-2d",
    ),
    # --- formation
    (
        e3((("formation", "followers"), DELETE)),
        "formation.followers: required key is missing",
        "followers-missing",
    ),
    (
        e3((("formation", "followers"), [])),
        "formation.followers: must have at least 1 item, got []",
        "followers-empty",
    ),
    (
        e3((("formation", "followers", 0, "offset"), [1, 2])),
        "formation.followers[0].offset: must have 3 numbers (the dimension of bounds.min), got [1, 2]",
        "offset-length",
    ),
    (
        e3((("formation", "followers", 0, "ofset"), [1, 2, 3])),
        "formation.followers[0].ofset: unknown key (valid: offset)",
        "follower-unknown-key",
    ),
    (
        e3((("formation", "separation"), 0)),
        "formation.separation: must be > 0, got 0",
        "separation-positive",
    ),
    (
        e3((("formation", "gains", "k0"), -1)),
        "formation.gains.k0: must be > 0, got -1",
        "gains-positive",
    ),
    (
        e3((("formation", "gains", "k"), 1)),
        "formation.gains.k: unknown key (valid: k0, c, m)",
        "gains-unknown",
    ),
    (
        e3((("formation", "followers", 1, "offset"), [-150, -100, -150])),
        "formation.followers[1].offset: must be at least formation.separation (100) from "
        "formation.followers[0].offset, got [-150, -100, -150]",
        "followers-too-close",
    ),
    (
        e3((("formation", "followers", 0, "offset"), [50, 0, 0])),
        "formation.followers[0].offset: must be at least formation.separation (100) from "
        "the leader (offset 0), got [50, 0, 0]",
        "follower-too-close-to-leader",
    ),
    (
        e3(
            (("formation", "separation"), DELETE),
            (("formation", "followers", 0, "offset"), [0, 0, 0]),
        ),
        "formation.followers[0].offset: must differ from the leader (offset 0), got [0, 0, 0]",
        "follower-on-leader",
    ),
]


@pytest.mark.parametrize(("doc", "message"), [c[:2] for c in CASES], ids=[c[2] for c in CASES])
def test_malformed_scene_message(doc: Any, message: str) -> None:
    with pytest.raises(SceneError) as info:
        scene_from_dict(doc)
    text = str(info.value)
    assert "\n" not in text
    if message.endswith(": "):  # value too long to spell out: path + rule + start of the value
        assert text.startswith(message)
    else:
        assert text == message


def test_bases_are_valid() -> None:
    assert scene_from_dict(BASE3).dim == 3
    assert scene_from_dict(BASE2).dim == 2


def test_error_carries_path_rule_value() -> None:
    with pytest.raises(SceneError) as info:
        scene_from_dict(e3((("obstacles", 2), {"sphere": {"center": [1, 1, 1], "radius": -2}})))
    err = info.value
    assert (err.path, err.rule, err.value) == ("obstacles[2].sphere.radius", "must be > 0", -2)


# --------------------------------------------------------------------------- files


def test_source_prefixes_every_message(tmp_path) -> None:
    f = tmp_path / "scene.json"
    import json

    f.write_text(json.dumps(e3((("vehicle", "max_pitch_deg"), 0))))
    with pytest.raises(
        SceneError, match=r"scene\.json: vehicle\.max_pitch_deg: must be > 0, got 0$"
    ):
        load_scene(f)


def test_missing_file(tmp_path) -> None:
    f = tmp_path / "nope.yaml"
    with pytest.raises(SceneError) as info:
        load_scene(f)
    assert str(info.value) == f"{f}: scene file not found"


def test_directory_is_not_a_file(tmp_path) -> None:
    with pytest.raises(SceneError, match="cannot read scene file"):
        load_scene(tmp_path)


YAML_BAD = """\
version: 1
name: bad
bounds:
  min: [0, 0]
  max: [10, 10]
start: [1, 1]
goal: [9, 9]: x
"""


def test_yaml_syntax_error_names_file_and_line(tmp_path) -> None:
    f = tmp_path / "scene.yaml"
    f.write_text(YAML_BAD)
    with pytest.raises(SceneError) as info:
        load_scene(f)
    text = str(info.value)
    assert text.startswith(f"{f}: YAML syntax error at line 7: ")
    assert "\n" not in text


def test_yaml_duplicate_key(tmp_path) -> None:
    f = tmp_path / "scene.yml"
    f.write_text("version: 1\nname: a\nname: b\n")
    with pytest.raises(SceneError) as info:
        load_scene(f)
    assert str(info.value) == f"{f}: YAML syntax error at line 3: duplicate key 'name'"


def test_yaml_empty_document(tmp_path) -> None:
    f = tmp_path / "scene.yaml"
    f.write_text("# nothing\n")
    with pytest.raises(SceneError) as info:
        load_scene(f)
    assert (
        str(info.value) == f"{f}: a scene must be a mapping of the keys of spec/scene.md, got None"
    )


def test_json_syntax_error_and_duplicate(tmp_path) -> None:
    f = tmp_path / "scene.json"
    f.write_text('{\n  "version": 1,\n  "name": "x",,\n}\n')
    with pytest.raises(SceneError) as info:
        load_scene(f)
    assert str(info.value).startswith(f"{f}: JSON syntax error at line 3: ")
    f.write_text('{"version": 1, "version": 1}')
    with pytest.raises(SceneError) as info:
        load_scene(f)
    assert str(info.value) == f"{f}: JSON error: duplicate key 'version'"
