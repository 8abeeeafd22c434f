"""numba's array-math registry imported without its BLAS probe: 0.3-0.4 s off every start.

The first compile or cache load of any numba function in a process refreshes
numba's CPU target, which imports :mod:`numba.np.arraymath`; at import that
module computes one flag, ``_HAVE_BLAS``, by importing
``scipy.linalg.cython_blas`` -- and so all of ``scipy.linalg``, 0.3-0.5 s on
this machine kind, about a quarter of a warm ``trajopt plan``, for code
(numba's ``np.correlate`` / ``np.convolve``) that trajopt never compiles.

:func:`ensure` imports :mod:`numba.np.arraymath` first, with the import of
``scipy.linalg`` refused for the duration of that one import (a finder at
the front of ``sys.meta_path``, removed right after), and then sets
``_HAVE_BLAS`` to what the probe would have found: whether scipy's
``linalg/cython_blas`` extension is installed (a file lookup; scipy is a
dependency of trajopt, so it is).  numba's behaviour is otherwise unchanged:
the functions that do use BLAS (``np.dot`` and the ``np.linalg`` family)
call numba's ``ensure_blas`` when they are compiled, which imports
``scipy.linalg`` then and runs numba's guard against a scipy built for the
other LAPACK integer width (``_check_lapack_int_width``); what changes is
that, on such a broken install, functions that use no BLAS still compile
(the probe would have refused every first compile).  The finder refuses
only the thread that installed it: another thread importing ``scipy.linalg``
meanwhile is not affected.  Nothing is done when the module is already imported
(numba used before trajopt), or when ``scipy.linalg`` already is (nothing to
save).  Every module of trajopt and sampling that defines numba functions
calls :func:`ensure` at import, before any of them can compile.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys
import threading
from pathlib import Path

__all__ = ["ensure"]


class _NoScipyLinalg(importlib.abc.MetaPathFinder):
    """Refuses ``scipy.linalg`` (and its submodules) to the installing thread only."""

    def __init__(self) -> None:
        self.thread = threading.get_ident()
        self.refused = False

    def find_spec(self, fullname: str, path: object = None, target: object = None) -> None:
        if threading.get_ident() != self.thread:
            return None  # another thread's import goes through untouched
        if fullname == "scipy.linalg" or fullname.startswith("scipy.linalg."):
            self.refused = True
            raise ModuleNotFoundError(f"{fullname} deferred by trajopt.world.numba_boot")
        return None


def _blas_installed() -> bool:
    """Whether the extension ``scipy.linalg.cython_blas`` is installed (a file lookup, no import)."""
    import scipy  # the base package only (numba has imported it already)

    names = [f"cython_blas{suffix}" for suffix in importlib.machinery.EXTENSION_SUFFIXES]
    return any(Path(p, "linalg", n).is_file() for p in scipy.__path__ for n in names)


def ensure() -> None:
    """Import :mod:`numba.np.arraymath` without importing ``scipy.linalg`` (see the module)."""
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return
    finder = _NoScipyLinalg()
    sys.meta_path.insert(0, finder)
    try:
        import numba.np.arraymath as arraymath
    finally:
        sys.meta_path.remove(finder)
    if finder.refused and not arraymath._HAVE_BLAS:
        arraymath._HAVE_BLAS = _blas_installed()
