"""Smoke test of ``trajopt bench startup`` with a tiny configuration: the table, not its figures.

Wall and CPU times depend on the machine and its load, so only the report's
structure, the units of its cells and the consistency of verdicts with
values are checked (no timing is asserted).  The configuration runs no cold
compile: warm runs use the test environment's numba cache.
"""

from __future__ import annotations

import re

import pytest

from trajopt.bench import startup


@pytest.fixture(scope="module")
def report() -> dict[str, list[str]]:
    st = startup.Settings(
        cold_planners=(),
        demo=False,
        warm_scenes=("paper000-env1",),
        many=0,
        full_scenes=("paper000-env1",),
        repeats=1,
        isolated=False,
    )
    text = startup.run(settings=st)
    lines = text.splitlines()
    head = "| " + " | ".join(startup.HEADER) + " |"
    start = lines.index(head)
    rows = {}
    for line in lines[start + 2 :]:
        if line.strip():
            cells = [c.strip() for c in line.strip("|").split("|")]
            assert len(cells) == len(startup.HEADER), line
            rows[cells[0]] = cells
    return rows


def test_rows(report: dict[str, list[str]]) -> None:
    assert "`import trajopt, sampling`" in report
    assert "floor: `import numba` + one cached function" in report
    assert "warm `trajopt plan paper000-env1 --smoother none`" in report
    assert "first `run_pipeline` call above its stages (warm runs above)" in report
    assert "warm `trajopt plan paper000-env1` (osqp, retime, certify)" in report


def test_cells_have_units_and_consistent_verdicts(report: dict[str, list[str]]) -> None:
    imp = report["`import trajopt, sampling`"]
    ms = float(re.fullmatch(r"([0-9.]+) ms", imp[1]).group(1))
    assert imp[6] == ("met" if ms <= 50 else "NOT met")
    warm = report["warm `trajopt plan paper000-env1 --smoother none`"]
    assert re.fullmatch(r"[0-9.]+ s", warm[1]) and re.fullmatch(r"[0-9.]+ s", warm[2])
    rss = float(re.fullmatch(r"([0-9.]+) MB", warm[3]).group(1))
    assert 10 < rss < 10_000
    wall = float(warm[1].split()[0])
    assert warm[6] == ("met" if wall <= 1.5 and rss <= 200 else "NOT met")
    full = report["warm `trajopt plan paper000-env1` (osqp, retime, certify)"]
    wall, rss = float(full[1].split()[0]), float(full[3].split()[0])
    assert full[6] == ("met" if wall <= 2.0 and rss <= 200 else "NOT met")


def test_sphere_field_is_a_valid_scene() -> None:
    from trajopt.world.scene import scene_from_dict

    sc = scene_from_dict(startup.sphere_field(300, seed=1))
    assert 250 <= len(sc.obstacles) <= 300
