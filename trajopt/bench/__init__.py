"""Benchmark harness behind ``trajopt bench SUITE``.

Every suite measures trajopt against a peer in the same run on the same
inputs and prints ratios, never absolute timings alone.  Suites are looked up
by name in :data:`SUITES`; each is a module with ``run(quick: bool) -> str``
returning the Markdown table it also printed.
"""

from __future__ import annotations

import importlib

from trajopt.core.errors import BackendUnavailableError

#: Suite name -> module implementing ``run(quick) -> str``.
SUITES: dict[str, str] = {
    "collision": "trajopt.bench.collision",
    "curves": "trajopt.bench.curves",
    "formation": "trajopt.bench.formation",
    "startup": "trajopt.bench.startup",
    "vs-ompl": "trajopt.bench.vs_ompl",
}


def run_suite(name: str, quick: bool = False) -> str:
    """Run the suite ``name``; return its Markdown report.

    Raises
    ------
    BackendUnavailableError
        Unknown suite (the message lists the available ones).
    """
    try:
        module = SUITES[name]
    except KeyError:
        raise BackendUnavailableError(
            f"bench: unknown suite {name!r} (available: {', '.join(sorted(SUITES))})"
        ) from None
    text: str = importlib.import_module(module).run(quick=quick)
    return text
