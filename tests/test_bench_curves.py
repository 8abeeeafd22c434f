"""Smoke test of ``trajopt bench curves`` (quick): the report's rows, not its figures.

Timings depend on the machine; only the table's structure and the formats of
its values are checked (the suite itself checks every value against scipy
before timing it).
"""

from __future__ import annotations

import re

from trajopt.bench import SUITES, run_suite

HEADER = "| measure | trajopt | scipy | ratio scipy/trajopt | target | verdict |"


def test_quick_report_has_every_row() -> None:
    assert SUITES["curves"] == "trajopt.bench.curves"
    text = run_suite("curves", quick=True)
    lines = text.splitlines()
    start = lines.index(HEADER)
    rows = [ln for ln in lines[start + 2 :] if ln.strip()]
    measures = [ln[1:-1].split("|")[0].strip() for ln in rows]
    for curve in ("path-like", "random walk"):
        for order in range(4):
            assert f"{curve}: evaluate order {order}, batch of 1,000" in measures
        assert f"{curve}: evaluate one point (float)" in measures
        assert f"{curve}: sparse basis matrix, 1,000 x 30" in measures
        assert f"{curve}: length() of a new curve, 27 spans (rtol 1e-10)" in measures
    for ln in rows:
        cells = [c.strip() for c in ln[1:-1].split("|")]
        assert len(cells) == 6, ln
        assert re.fullmatch(r"\d+(\.\d+)?", cells[3]), ln  # the ratio
        if cells[4]:
            assert cells[5].startswith(("met", "NOT met")), ln
