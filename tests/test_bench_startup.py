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


def _printed(cell: str) -> tuple[float, float]:
    """A printed number and half its last printed digit (the rounding it may carry)."""
    num = cell.split()[0]
    decimals = len(num.split(".")[1]) if "." in num else 0
    return float(num), 0.5 * 10.0**-decimals


def _consistent(verdict: str, *limits: tuple[str, float]) -> bool:
    """Whether ``verdict`` can follow from raw values printed as ``cell`` against ``limit``.

    The bench decides on the raw medians and prints them rounded: a printed value
    within its rounding of a limit may carry either verdict (no knife edge).
    """
    clear_met = all(v + h <= lim for v, h, lim in ((*_printed(c), lim) for c, lim in limits))
    clear_miss = any(v - h > lim for v, h, lim in ((*_printed(c), lim) for c, lim in limits))
    if clear_met:
        return verdict == "met"
    if clear_miss:
        return verdict == "NOT met"
    return verdict in ("met", "NOT met")


def test_cells_have_units_and_consistent_verdicts(report: dict[str, list[str]]) -> None:
    imp = report["`import trajopt, sampling`"]
    assert re.fullmatch(r"([0-9.]+) ms", imp[1])
    assert _consistent(imp[6], (imp[1], 50.0))
    warm = report["warm `trajopt plan paper000-env1 --smoother none`"]
    assert re.fullmatch(r"[0-9.]+ s", warm[1]) and re.fullmatch(r"[0-9.]+ s", warm[2])
    rss = float(re.fullmatch(r"([0-9.]+) MB", warm[3]).group(1))
    assert 10 < rss < 10_000
    assert _consistent(warm[6], (warm[1], 1.5), (warm[3], 200.0))
    full = report["warm `trajopt plan paper000-env1` (osqp, retime, certify)"]
    assert _consistent(full[6], (full[1], 2.0), (full[3], 200.0))


def test_sphere_field_is_a_valid_scene() -> None:
    from trajopt.world.scene import scene_from_dict

    sc = scene_from_dict(startup.sphere_field(300, seed=1))
    assert 250 <= len(sc.obstacles) <= 300
