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


def test_import_trajopt_and_sampling_loads_only_themselves() -> None:
    # the whole cost of the import is then the two small __init__ modules (the
    # start-up target is 50 ms; `typing` alone took 60-70 ms on a loaded machine)
    base = _modules_after("pass")
    new = _modules_after("import trajopt, sampling") - base
    # (importlib, half-loaded at start-up anyway, and the `warnings` it imports)
    cheap = {"trajopt", "sampling", "__future__", "warnings"}
    extra = sorted(m for m in new - cheap if m.split(".")[0] != "importlib")
    assert extra == [], f"`import trajopt, sampling` also imports {extra}"


def test_import_sampling_does_not_load_back_end() -> None:
    mods = _modules_after("import sampling, sampling.api, sampling.registry, sampling.pruning")
    for back_end in (
        "trajopt.certificate",
        "trajopt.results",
        "trajopt.pipeline",
        "trajopt.bench",
        "trajopt.cli",
    ):
        assert back_end not in mods, back_end


def test_lazy_exports_resolve() -> None:
    import trajopt
    import trajopt.certificate  # importing the submodule must not shadow the function

    assert callable(trajopt.certify) and trajopt.certify is trajopt.certificate.certify
    assert isinstance(trajopt.Scene, type) and issubclass(trajopt.SceneError, trajopt.TrajoptError)
    import sampling
    import sampling.pruning

    assert callable(sampling.prune) and sampling.prune is sampling.pruning.prune
