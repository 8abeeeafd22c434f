"""A first run's compile, cheaper: two shortcuts in numba's pipeline, installed on a cold run.

Installed by :func:`install` (``trajopt.coldstart.begin`` calls it when numba's cache lacks the
planner's kernels, i.e. on a first run only; a warm process never installs it), for the numba
versions they were checked against (:data:`CHECKED`; with any other, nothing is changed), unless
``TRAJOPT_FAST_COMPILE`` is ``0`` (or ``false``, ``off``, ``no``); removed by :func:`uninstall`
when the first run's planning and pruning are over (``trajopt.pipeline.plan_and_prune``), so
numba code compiled later in the process -- a notebook user's own functions -- goes through
numba's own pipeline (a read-only review found the first version left them installed: the
user's ``cache=True`` functions compiled then got other machine code, kept on disk).  While
installed they apply to every compile of the process, under numba's compiler lock.
Measured in ``docs/benchmarks.md`` ("First run", fourth round).

1. **One scope copy per inlined call** (same machine code, bit for bit).  numba's IR inliner
   (``numba.core.inline_closurecall.InlineWorker.inline_ir``, used for every call of an
   ``inline="always"`` function) deep-copies the callee's IR twice per call site, block by block,
   each block with its own ``copy.deepcopy``: every block's copy copies the function's whole
   scope again (its variable map: every variable of the function, with its location), so one
   copy costs (blocks x variables), not (blocks + variables).  Here the blocks copied within one
   ``inline_ir`` call share one copy of the scope (and of the objects it holds), as one
   ``copy.deepcopy`` of all the blocks would; ``inline_ir`` keeps the first block's scope copy
   and points every block at the caller's scope, so the inlined IR is the same.  Its second copy
   (the "unmutated callee IR" it returns, which both of numba's callers discard) is not made.
   For ``trajopt plan`` with sat-rrt: 4.95 s of CPU in those copies before, 0.48 s after.
2. **No function-level pre-optimisation** (same results, different machine code).  numba
   optimises every function of a new LLVM module at ``-O3`` on its own
   (``CPUCodeLibrary._optimize_functions``), then links the module with its callees' and runs
   the whole ``-O3`` module pipeline over it (which runs the same function simplification
   passes again).  The first is skipped: about half of LLVM's time in each compile.  No
   fast-math flag is involved, so every floating-point result is the same (LLVM's
   optimisations preserve IEEE semantics); the warm speed was measured unchanged
   (``tools/bidir_warm.py``, ``tools/kernel_warm.py``, the same digests).
"""

from __future__ import annotations

import copy
import os
import threading
import types
from typing import Any

#: numba versions this was checked against: ``InlineWorker.inline_ir``'s ``copy_ir`` copies
#: ``the_ir.blocks[label]`` with ``copy.deepcopy`` (the module's only use of it) and both callers
#: discard its first return value; ``CPUCodeLibrary._optimize_functions`` only sets the data
#: layout and runs the function pass manager.
CHECKED = ("0.68.",)

#: Environment switch: ``0`` leaves numba's pipeline as it is (``tests/test_coldstart.py``
#: compares a first run without the shortcuts with one with them).
ENV_SWITCH = "TRAJOPT_FAST_COMPILE"

_local = threading.local()
_installed = False
#: numba's originals while installed: ``(icc.copy, InlineWorker.inline_ir, _optimize_functions)``.
_saved: tuple[Any, Any, Any] | None = None
#: How many times :func:`install` installed the shortcuts in this process (for tests).
installed_count = 0


def _switched_off() -> bool:
    return os.environ.get(ENV_SWITCH, "1").strip().lower() in ("0", "false", "off", "no")


def _block_deepcopy(x: Any, memo: dict[int, Any] | None = None) -> Any:
    """``copy.deepcopy`` for the inliner: a block's scope is copied once per ``inline_ir`` call."""
    from numba.core import ir

    cache = getattr(_local, "scopes", None)
    if memo is not None or cache is None or type(x) is not ir.Block:
        return copy.deepcopy(x, memo) if memo is not None else copy.deepcopy(x)
    scope = x.scope
    if id(scope) in cache.get("made", ()):
        # the second copy ``inline_ir`` makes, of its own first copy, is returned to its callers
        # as "the unmutated callee IR", and both callers in numba (InlineInlinables,
        # InlineOverloads) discard it: the block itself stands for it
        return x
    entry = cache.get(id(scope))
    if entry is None:
        scope_memo: dict[int, Any] = {}
        made = copy.deepcopy(scope, scope_memo)
        entry = cache[id(scope)] = (scope, scope_memo)  # the scope is kept alive: ids stay unique
        cache.setdefault("made", {})[id(made)] = made
    return copy.deepcopy(x, dict(entry[1]))


def install() -> bool:
    """Install both shortcuts in this process (idempotent); True if installed.

    They stay until :func:`uninstall` (``trajopt.pipeline`` calls it when the first run's
    planning and pruning are over), so numba code compiled later in the process (the user's
    own, in a notebook) is compiled by numba's own pipeline.
    """
    global _installed, _saved, installed_count
    if _installed:
        return True
    import numba
    from numba.core import codegen
    from numba.core import inline_closurecall as icc
    from numba.core.compiler_lock import global_compiler_lock

    if _switched_off() or not numba.__version__.startswith(CHECKED):
        return False
    with global_compiler_lock:  # no compile of another thread sees half of it
        _saved = (icc.copy, icc.InlineWorker.inline_ir, codegen.CPUCodeLibrary._optimize_functions)
        _patch(icc, codegen)
        _installed = True
        installed_count += 1
    return True


def uninstall() -> None:
    """Give numba back its own pipeline (a no-op when not installed)."""
    global _installed, _saved
    if not _installed or _saved is None:
        return
    from numba.core import codegen
    from numba.core import inline_closurecall as icc
    from numba.core.compiler_lock import global_compiler_lock

    with global_compiler_lock:
        icc.copy, icc.InlineWorker.inline_ir, codegen.CPUCodeLibrary._optimize_functions = _saved
        _saved = None
        _installed = False


def _patch(icc: Any, codegen: Any) -> None:
    worker = icc.InlineWorker
    orig = worker.inline_ir

    def inline_ir(self: Any, *args: Any, **kwargs: Any) -> Any:
        outer = getattr(_local, "scopes", None)
        _local.scopes = {}
        try:
            return orig(self, *args, **kwargs)
        finally:
            _local.scopes = outer

    def _optimize_functions(self: Any, ll_module: Any) -> None:
        ll_module.data_layout = self._codegen._data_layout  # what numba's version also does

    shim = types.ModuleType("copy")
    shim.__dict__.update(copy.__dict__)
    shim.deepcopy = _block_deepcopy  # type: ignore[attr-defined]
    icc.copy = shim
    worker.inline_ir = inline_ir
    codegen.CPUCodeLibrary._optimize_functions = _optimize_functions
