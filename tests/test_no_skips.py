"""What ``make test`` installs is tested, never skipped.

``make test`` installs the ``plot``, ``bench`` and ``dev`` extras (see the Makefile), so a test
that needs OMPL or python-fcl must fail, with the reason, when they are missing: a silent skip
would let a fresh machine pass without running them.  pytest runs with ``-rs`` so that any skip
is listed with its reason.
"""

from __future__ import annotations

import importlib.metadata
import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SKIP = re.compile(r"pytest\.skip\(|importorskip|mark\.skip|skipif|pytest\.xfail|mark\.xfail")


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def _make_test_extras() -> list[str]:
    """The extras the Makefile's install step names (``-e ".[plot,bench,dev]"``)."""
    m = re.search(r'pip install --quiet -e "\.\[([a-z,]+)\]"', (ROOT / "Makefile").read_text())
    assert m, "the Makefile's install line changed: update this test"
    return m.group(1).split(",")


def test_no_test_skips_or_xfails() -> None:
    offenders = []
    for path in sorted((ROOT / "tests").glob("*.py")):
        if path.name == Path(__file__).name:
            continue
        for no, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if SKIP.search(line):
                offenders.append(f"{path.name}:{no}: {line.strip()}")
    assert not offenders, "fail instead of skipping:\n" + "\n".join(offenders)


def test_pytest_reports_skips() -> None:
    addopts = _pyproject()["tool"]["pytest"]["ini_options"]["addopts"].split()
    assert "-rs" in addopts or any(o.startswith("-r") and "s" in o for o in addopts), addopts


def test_everything_make_test_installs_is_installed() -> None:
    """Each requirement of the extras of ``make test`` is installed (ompl, python-fcl, ...)."""
    extras = _pyproject()["project"]["optional-dependencies"]
    missing = []
    for extra in _make_test_extras():
        for req in extras[extra]:
            name = re.split(r"[\s\[<>=!~;]", req, maxsplit=1)[0]
            try:
                importlib.metadata.version(name)
            except importlib.metadata.PackageNotFoundError:
                missing.append(f"{name} (extra {extra!r})")
    assert not missing, "not installed, though make test installs it: " + ", ".join(missing)
