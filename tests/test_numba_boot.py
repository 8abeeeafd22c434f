"""numba's array-math registry without its BLAS probe: no scipy.linalg at start, BLAS intact."""

from __future__ import annotations

import subprocess
import sys
import threading

import pytest

from trajopt.world import numba_boot

CHILD = """
import sys
import numpy as np
import sampling.api  # noqa: F401  (imports numba and runs numba_boot.ensure)
from numba import njit
import numba.np.arraymath as arraymath

@njit
def plain(x):
    return x.sum()

plain(np.arange(3.0))  # a compile: numba's CPU target is refreshed now
print("AFTER_PLAIN", "scipy.linalg" in sys.modules, arraymath._HAVE_BLAS)

@njit
def blas(a):
    return np.dot(a, a), np.correlate(a, a)[0], np.linalg.norm(a)

print("BLAS", blas(np.arange(4.0)), "scipy.linalg" in sys.modules)
"""


def test_start_without_scipy_linalg_and_blas_still_works() -> None:
    out = subprocess.run(
        [sys.executable, "-c", CHILD], capture_output=True, text=True, check=True
    ).stdout
    lines = {ln.split()[0]: ln for ln in out.splitlines()}
    assert lines["AFTER_PLAIN"] == "AFTER_PLAIN False True"  # deferred, the flag as numba's
    assert lines["BLAS"] == "BLAS (14.0, 14.0, 3.7416573867739413) True"  # imported on use


def test_the_finder_refuses_only_its_own_thread() -> None:
    finder = numba_boot._NoScipyLinalg()
    with pytest.raises(ModuleNotFoundError):
        finder.find_spec("scipy.linalg")
    with pytest.raises(ModuleNotFoundError):
        finder.find_spec("scipy.linalg.cython_blas")
    assert finder.find_spec("scipy.sparse") is None
    seen: list[object] = []
    t = threading.Thread(target=lambda: seen.append(finder.find_spec("scipy.linalg")))
    t.start()
    t.join()
    assert seen == [None]
    assert finder not in sys.meta_path


def test_blas_lookup_finds_the_extension() -> None:
    assert numba_boot._blas_installed()
