"""Import hygiene: importing the packages stays cheap and pulls in nothing heavy."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = [
    "numba",
    "scipy",
    "casadi",
    "cvxpy",
    "osqp",
    "qpsolvers",
    "toppra",
    "matplotlib",
    "plotly",
    "ompl",
    "fcl",
    "dask",
]


def _modules_after(code: str) -> set[str]:
    out = subprocess.run(
        [sys.executable, "-c", code + "\nimport sys, json; print(json.dumps(sorted(sys.modules)))"],
        check=True,
        capture_output=True,
        text=True,
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_import_trajopt_and_sampling_loads_nothing_heavy() -> None:
    mods = _modules_after("import trajopt, sampling")
    loaded = [h for h in HEAVY if h in mods]
    assert loaded == [], f"heavy modules imported at import time: {loaded}"


def test_import_sampling_does_not_load_back_end() -> None:
    mods = _modules_after("import sampling, sampling.api, sampling.registry")
    assert "trajopt.certificate" not in mods
    assert "trajopt.pipeline" not in mods


def test_lazy_exports_resolve() -> None:
    import trajopt

    for name in ("Scene", "load_scene", "CollisionChecker", "certify", "Status", "TrajoptError"):
        assert getattr(trajopt, name) is not None
