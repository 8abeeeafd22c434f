"""Smoke test of ``trajopt bench collision`` (quick): the report's rows, not its figures.

The figures depend on the machine (shared machines vary by 2x between runs),
so only the table's structure, the formats of its values and the consistency
of each verdict with its value are checked.  One quick run takes a few
seconds (about 7 s with a cold numba cache).
"""

from __future__ import annotations

import importlib.util
import re
import sys

import pytest

from trajopt.bench import collision as bench

HEADER = "| measure | value | target | verdict |"
NUMPY_ROW = "speed-up over numpy (vectorised exact)"
FCL_ROW = "speed-up over python-fcl manager"
SCALING_ROW = "per-query time 10,000 / 30 obstacles (same density)"
MEMORY_ROW = "memory for 20,000 obstacles"
THROUGHPUT_ROW = "point queries vs 30 boxes: trajopt"


def parse(text: str) -> tuple[list[str], dict[str, tuple[str, str, str]]]:
    """The report's lines and its rows by measure: ``(value, target, verdict)``."""
    lines = text.splitlines()
    rows: dict[str, tuple[str, str, str]] = {}
    start = lines.index(HEADER)
    assert lines[start + 1] == "|---|---|---|---|"
    for line in lines[start + 2 :]:
        if not line.strip():
            continue
        assert line.startswith("| ") and line.endswith(" |"), line
        cells = [c.strip() for c in line[1:-1].split("|")]
        assert len(cells) == 4, line
        rows[cells[0]] = (cells[1], cells[2], cells[3])
    return lines, rows


@pytest.fixture(scope="module")
def report() -> tuple[list[str], dict[str, tuple[str, str, str]]]:
    return parse(bench.run(quick=True))


def test_quick_report_is_a_markdown_table_with_every_row(report):
    lines, rows = report
    assert lines[0] == "## trajopt bench collision (quick)"
    assert list(rows) == [THROUGHPUT_ROW, NUMPY_ROW, FCL_ROW, SCALING_ROW, MEMORY_ROW]
    value, target, verdict = rows[THROUGHPUT_ROW]
    assert re.fullmatch(r"\d+\.\d\d M/s", value) and float(value.split()[0]) > 0
    assert target == "" and verdict == "agrees with numpy on all points"


def _ratio(value: str) -> float:
    m = re.fullmatch(r"(\d+\.\d)x", value)
    assert m, value
    return float(m.group(1))


def test_numpy_ratio_row(report):
    value, target, verdict = report[1][NUMPY_ROW]
    r = _ratio(value)
    assert target == ">= 5x"
    assert verdict == ("met" if r >= 5 else "NOT met")


def test_fcl_ratio_row(report):
    # python-fcl is installed by `make test` (the bench extra): missing, it is a failure, not a skip
    assert importlib.util.find_spec("fcl") is not None, (
        "python-fcl is not installed: pip install -e '.[bench]' (make test does)"
    )
    value, target, verdict = report[1][FCL_ROW]
    r = _ratio(value)
    assert target == ">= 10x"
    m = re.fullmatch(r"(met|NOT met) \(agreement (\d+\.\d{4})%\)", verdict)
    assert m, verdict
    assert (m.group(1) == "met") == (r >= 10)
    # same boxes, same convention: FCL and the exact checker agree off the boundary
    assert float(m.group(2)) >= 99.0


def test_scaling_ratio_row(report):
    value, target, verdict = report[1][SCALING_ROW]
    r = float(value)
    assert r > 0 and target == "<= 3"
    m = re.fullmatch(r"(met|NOT met) \((\d+) ns vs (\d+) ns\)", verdict)
    assert m, verdict
    assert (m.group(1) == "met") == (r <= 3)


def test_memory_row(report):
    value, target, verdict = report[1][MEMORY_ROW]
    m = re.fullmatch(r"(\d+\.\d) MB arrays, (\d+\.\d) MB RSS growth", value)
    assert m, value
    assert float(m.group(1)) > 0
    assert target == "< 500 MB"
    assert verdict == ("met" if max(map(float, m.groups())) < 500 else "NOT met")


def test_fcl_row_without_python_fcl(monkeypatch):
    monkeypatch.setitem(sys.modules, "fcl", None)  # import fcl raises ImportError
    value, target, verdict = parse(bench.run(quick=True))[1][FCL_ROW]
    assert value == "n/a" and target == ">= 10x"
    assert verdict.startswith("python-fcl missing")
