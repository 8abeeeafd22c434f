"""Hostile input to the readers: deep nesting, YAML 1.1 number forms.

Every case ends in one line (for the command: one line on stderr, exit 2), never
in a RecursionError traceback or a silently re-valued number.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajopt.cli import main
from trajopt.core.errors import ResultFileError, SceneError
from trajopt.core.nesting import MAX_NESTING_DEPTH, json_depth_violation, value_depth
from trajopt.results import read_result
from trajopt.world.scene import load_scene, parse_yaml

HEAD = """\
version: 1
name: edge
bounds: {min: [0, 0, 0], max: [100, 100, 100]}
start: [1, 1, 1]
goal: [90, 90, 90]
"""
HEAD_JSON = (
    '{"version": 1, "name": "edge", "bounds": {"min": [0, 0, 0], "max": [100, 100, 100]}, '
    '"start": [1, 1, 1], "goal": [90, 90, 90], '
)
DEEP = "nested too deeply"
LIMIT = f"(at most {MAX_NESTING_DEPTH} levels of lists and mappings)"


def one_line(text: str) -> str:
    assert "\n" not in text and "Traceback" not in text, text
    return text


def run_cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    rc = main(list(args))
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err[:2000]
    return rc, lines[0]


# --------------------------------------------------------------------------- nesting: scenes


def _yaml_bodies(n: int) -> dict[str, str]:
    return {
        "flow-lists": HEAD + "obstacles: " + "[" * n + "]" * n + "\n",
        "flow-mappings": HEAD + "vehicle: " + "{a: " * n + "1" + "}" * n + "\n",
        "block-lists": HEAD + "obstacles:\n" + "".join("  " * i + "-\n" for i in range(n)),
        "block-mappings": HEAD + "vehicle:\n" + "".join("  " * (i + 1) + "a:\n" for i in range(n)),
    }


@pytest.mark.parametrize("kind", list(_yaml_bodies(1)))
@pytest.mark.parametrize("n", [500, 5000])
def test_deep_yaml_scene_is_one_line(tmp_path: Path, kind: str, n: int) -> None:
    f = tmp_path / "deep.yaml"
    f.write_text(_yaml_bodies(n)[kind])
    with pytest.raises(SceneError) as info:
        load_scene(f)
    text = one_line(str(info.value))
    assert text.startswith(f"{f}: {DEEP} at line ")
    assert text.endswith(LIMIT)


@pytest.mark.parametrize("n", [500, 5000, 100_000])
def test_deep_json_scene_is_one_line(tmp_path: Path, n: int) -> None:
    f = tmp_path / "deep.json"
    f.write_text(HEAD_JSON + '"obstacles": ' + "[" * n + "]" * n + "}")
    with pytest.raises(SceneError) as info:
        load_scene(f)
    # the root mapping is level 1: the 64th bracket opens level 65
    column = len(HEAD_JSON) + len('"obstacles": ') + MAX_NESTING_DEPTH
    assert one_line(str(info.value)) == f"{f}: {DEEP} at line 1, column {column} {LIMIT}"


def test_yaml_aliases_cannot_nest_deeper_or_loop(tmp_path: Path) -> None:
    chain = "".join(f"a{i}: &a{i} [*a{i - 1}]\n" for i in range(1, 200))
    f = tmp_path / "alias.yaml"
    for body in ("a0: &a0 []\n" + chain, "loop: &x [*x]\n"):
        f.write_text(HEAD + body)
        with pytest.raises(SceneError) as info:
            load_scene(f)
        assert one_line(str(info.value)) == f"{f}: {DEEP} through aliases {LIMIT}"
    f.write_text(HEAD + "loop: &x {k: *x}\n")  # PyYAML's constructor refuses this one itself
    with pytest.raises(SceneError) as info:
        load_scene(f)
    assert one_line(str(info.value)).endswith("found unconstructable recursive node")
    # shallow aliases are fine
    f.write_text(
        HEAD
        + "vehicle: &v {radius: 0.5}\nobstacles:\n  - sphere: {center: [50, 50, 50], radius: 5}\n"
    )
    assert load_scene(f).vehicle.radius == 0.5


def test_depth_limit_exactly(tmp_path: Path) -> None:
    """At the limit is read; one level more is refused (YAML, JSON text, parsed values)."""
    for depth, ok in ((MAX_NESTING_DEPTH, True), (MAX_NESTING_DEPTH + 1, False)):
        text = "[" * depth + "]" * depth
        assert (json_depth_violation(text) is None) == ok
        assert value_depth(json.loads(text)) == (depth if ok else MAX_NESTING_DEPTH + 1)
        if ok:
            assert parse_yaml(text) is not None
        else:
            with pytest.raises(SceneError, match=DEEP):
                parse_yaml(text)


_json_values = st.recursive(
    st.none() | st.integers() | st.text(alphabet='[]{}"\\ab\n\u00e9', max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(st.text(alphabet='[]{}"\\k', max_size=4), inner, max_size=3)
    ),
    max_leaves=40,
)


def _recursive_depth(v) -> int:
    """The reference: the definition, recursively."""
    if isinstance(v, dict):
        return 1 + max(
            (max(_recursive_depth(k), _recursive_depth(x)) for k, x in v.items()), default=0
        )
    if isinstance(v, list):
        return 1 + max((_recursive_depth(x) for x in v), default=0)
    return 0


@settings(max_examples=300, deadline=None)
@given(doc=_json_values, limit=st.integers(0, 8), indent=st.sampled_from([None, 1]))
def test_json_scan_agrees_with_the_parsed_depth(doc, limit: int, indent) -> None:
    """The text scan sees the depth ``json.loads`` builds (strings full of brackets, quotes,
    backslashes and non-ASCII text), and locates the bracket that passes the limit."""
    text = json.dumps(doc, indent=indent, ensure_ascii=False)
    depth = _recursive_depth(json.loads(text))
    assert value_depth(json.loads(text), limit=1000) == depth
    where = json_depth_violation(text, limit=limit)
    assert (where is None) == (depth <= limit)
    if where is not None:
        line, column = where
        assert text.splitlines()[line - 1][column - 1] in "[{"


def test_brackets_inside_strings_do_not_count(tmp_path: Path) -> None:
    label = '[{\\"' * 300  # brackets, braces and escaped quotes inside one JSON string
    assert json_depth_violation(json.dumps({"label": label})) is None
    f = tmp_path / "labels.json"
    doc = json.loads(HEAD_JSON + '"obstacles": []}')
    doc["obstacles"] = [{"sphere": {"center": [50, 50, 50], "radius": 5, "label": label}}]
    f.write_text(json.dumps(doc))
    assert load_scene(f).obstacles[0].label == label
    f = tmp_path / "labels.yaml"
    f.write_text(
        HEAD
        + f"obstacles:\n  - sphere: {{center: [50, 50, 50], radius: 5, label: '{'[' * 500}'}}\n"
    )
    assert load_scene(f).obstacles[0].label == "[" * 500


# --------------------------------------------------------------------------- nesting: results


def test_deep_result_file_is_one_line(tmp_path: Path) -> None:
    f = tmp_path / "deep.json"
    f.write_text('{"version": 1, "stages": ' + "[" * 5000 + "]" * 5000 + "}")
    with pytest.raises(ResultFileError) as info:
        read_result(f)
    assert one_line(str(info.value)) == f"{f}: {DEEP} at line 1, column {26 + 63} {LIMIT}"


# --------------------------------------------------------------------------- the command


def test_cli_deep_scene_and_result_exit_2(tmp_path: Path, capsys) -> None:
    scene = tmp_path / "deep.yaml"
    scene.write_text(_yaml_bodies(500)["flow-lists"])
    rc, line = run_cli(capsys, "plan", str(scene), "--out", str(tmp_path / "r.json"))
    assert rc == 2 and line.startswith(f"trajopt: {scene}: {DEEP} at line 6")
    result = tmp_path / "result.json"
    result.write_text("[" * 5000 + "]" * 5000)
    rc, line = run_cli(capsys, "check", "demo", str(result))
    assert rc == 2 and line.startswith(f"trajopt: {result}: {DEEP} at line 1")


def test_cli_last_guard_turns_recursion_error_into_exit_2(monkeypatch, capsys) -> None:
    import trajopt.world.scene as scene_mod

    def boom(path):
        raise RecursionError("maximum recursion depth exceeded")

    monkeypatch.setattr(scene_mod, "load_scene", boom)
    rc, line = run_cli(capsys, "plan", "x.yaml", "--out", "r.json")
    assert rc == 2
    assert line == "trajopt: input nested too deeply to process (maximum recursion depth exceeded)"


# --------------------------------------------------------------------------- YAML 1.2 numbers


def _scene_with(tmp_path: Path, body: str):
    f = tmp_path / "s.yaml"
    f.write_text(HEAD + body)
    return f


SPHERE = "obstacles:\n  - sphere: {center: [50, 50, 50], radius: %s, label: %s}\n"


@pytest.mark.parametrize(
    ("written", "message"),
    [
        ("1:40", "must be a number, got '1:40'"),  # YAML 1.1: sexagesimal 100
        ("0b101", "must be a number, got '0b101'"),  # YAML 1.1: binary 5
        ("1_000", "must be a number, got '1_000'"),  # YAML 1.1: 1000
        ("yes", "must be a number, got 'yes'"),  # YAML 1.1: true
        ("on", "must be a number, got 'on'"),
        ("+.inf", "must be a finite number, got inf"),
        (".NaN", "must be a finite number, got nan"),
        (
            "010",
            "leading zeros are ambiguous (YAML 1.1 reads them as octal, YAML 1.2 as decimal): write 10, got 010",
        ),
        (
            "-07",
            "leading zeros are ambiguous (YAML 1.1 reads them as octal, YAML 1.2 as decimal): write -7, got -07",
        ),
    ],
)
def test_yaml11_number_forms_are_refused_naming_the_key(
    tmp_path: Path, written: str, message: str
) -> None:
    f = _scene_with(tmp_path, SPHERE % (written, "x"))
    with pytest.raises(SceneError) as info:
        load_scene(f)
    assert one_line(str(info.value)) == f"{f}: obstacles[0].sphere.radius: {message}"


def test_the_issue_center_is_refused_not_moved(tmp_path: Path) -> None:
    f = _scene_with(tmp_path, "obstacles:\n  - sphere: {center: [010, 020, 5], radius: 1}\n")
    with pytest.raises(SceneError) as info:
        load_scene(f)
    assert str(info.value).startswith(
        f"{f}: obstacles[0].sphere.center[0]: leading zeros are ambiguous"
    )
    assert str(info.value).endswith(", got 010")


@pytest.mark.parametrize(
    ("written", "value"),
    [
        ("0x10", 16.0),
        ("0o10", 8.0),
        ("1e1", 10.0),
        ("1.5E+1", 15.0),
        (".5", 0.5),
        ("+5", 5.0),
        ("10", 10.0),
        ("10.", 10.0),
        ("010.5", 10.5),
    ],
)
def test_yaml12_numbers_are_read_as_yaml12_reads_them(
    tmp_path: Path, written: str, value: float
) -> None:
    scene = load_scene(_scene_with(tmp_path, SPHERE % (written, "x")))
    assert scene.obstacles[0].radius == value


@pytest.mark.parametrize(
    "word", ["yes", "no", "on", "off", "y", "n", "1:40", "0b101", "2001-12-14"]
)
def test_yaml11_words_are_strings_where_strings_are_expected(tmp_path: Path, word: str) -> None:
    scene = load_scene(_scene_with(tmp_path, SPHERE % (5, word)))
    assert scene.obstacles[0].label == word


def test_yaml12_booleans_and_explicit_tags() -> None:
    assert parse_yaml("[true, False, TRUE, null, ~, Null]") == [True, False, True, None, None, None]
    assert parse_yaml("!!int 0x1f") == 31
    for bad in ("!!bool yes", "!!float 1:40", "!!int 0b1"):
        with pytest.raises(SceneError, match=r"YAML syntax error at line 1: not a YAML 1\.2"):
            parse_yaml(bad)


def test_cli_param_values_are_read_as_yaml12(tmp_path: Path, capsys) -> None:
    rc, line = run_cli(
        capsys, "plan", "demo", "-p", "max_iterations=010", "--out", str(tmp_path / "r.json")
    )
    assert rc == 2
    assert line.startswith("trajopt: --param max_iterations: leading zeros are ambiguous")


# --------------------------------------------------------------------------- the two YAML readers

_READER_CORPUS = [
    "[true, False, TRUE, null, ~, Null, '', a, 'b c']",
    "{x: 0x1f, y: 0o17, z: 1e3, w: .5, v: -.inf, u: .nan, t: 10., s: 010.5}",
    "[1:40, 0b101, 1_000, yes, no, on, off, y, n, 2001-12-14, '010', \"07\"]",
    "a: !!int 0x1f\nb: !!str 12\nc: !!float 3\n",
    "base: &b {radius: 1}\nuse: {<<: *b, label: x}\n",  # aliases: the Python reader
    "[010]",  # leading zero: refused
    "{a: 1, a: 2}",  # duplicate key: refused
    "a: [1, 2\n",  # syntax error
    "!!bool yes",
    "[" * MAX_NESTING_DEPTH + "]" * MAX_NESTING_DEPTH,
    "[" * (MAX_NESTING_DEPTH + 1) + "]" * (MAX_NESTING_DEPTH + 1),
    "obstacles:\n" + "".join("  " * i + "-\n" for i in range(200)),
    "label: -07\n",
] + [
    (Path(__file__).parents[1] / "trajopt" / "scenes" / "data" / name).read_text()
    for name in ("demo.yaml", "paper000-env1.yaml", "paper001-2d-complex.yaml")
]


def _outcome(reader, text: str):
    try:
        return ("ok", reader(text))
    except SceneError as exc:
        return ("error", str(exc))


@pytest.mark.parametrize("text", _READER_CORPUS)
def test_fast_and_python_yaml_readers_agree(text: str) -> None:
    """libyaml's fast path accepts exactly what the Python reader accepts, with the same values."""
    from trajopt.world import scene as scene_module

    fast = scene_module._parse_yaml_fast(text)
    python = _outcome(scene_module._parse_yaml_python, text)
    if fast is scene_module._NOT_CLEAN:
        # only documents with aliases may be left to the Python reader when it accepts them
        assert python[0] == "error" or "*" in text
    else:
        assert python == ("ok", fast)
    assert _outcome(parse_yaml, text) == python


def test_fast_yaml_reader_reads_the_builtin_scenes() -> None:
    from trajopt.world import scene as scene_module

    for f in (Path(__file__).parents[1] / "trajopt" / "scenes" / "data").glob("*.yaml"):
        assert scene_module._parse_yaml_fast(f.read_text()) is not scene_module._NOT_CLEAN, f
