"""A first run's compile on two cores: a helper process compiles what the planner needs later.

A first ``trajopt plan`` / ``trajopt demo`` (empty numba cache) spends almost all of its time
in numba compiling, one function after the other, on one core: the planner's chunk with the
collision kernels it calls, then the pruner (``docs/benchmarks.md``, "First run and
start-up").  :func:`begin` splits that work over two processes when, and only when, the
kernels are not in numba's cache yet:

* a **helper** (``os.fork`` of this process, so it starts at once, with everything imported
  and the checker built) compiles the segment kernel (``_segment_core`` with ``_candidate`` and
  ``_sdf``), then, for the bidirectional planners, the APF's obstacle query (``_near``), then
  the pruner (``sampling.prune`` of a one-waypoint path); numba writes each to its on-disk cache
  as soon as it is compiled, and the helper reports each step through a pipe;
* meanwhile **this process** compiles the point kernel (``_point_free`` with its own ``_sdf``),
  then plans.  When the planner's compile reaches a kernel the helper is still compiling, its
  cache lookup waits for the helper (:meth:`ColdStart._wait_on_miss`) and loads the kernel
  instead of compiling it a second time;
* after planning, :meth:`ColdStart.planned` waits (a bounded time) for the helper's pruner,
  which then loads from the cache.

The result is bit for bit what a serial first run gives: the helper compiles the same
specialisations (:func:`trajopt.world.kernels.internal_signature`) from the same source with the
same options, and a caller links a cached kernel's LLVM module exactly as a freshly compiled one.

Warm runs pay one probe of numba's cache index (about a millisecond,
:func:`trajopt.world.kernels.is_compiled_or_cached`) and nothing else.  Nothing depends on the
helper: if it cannot start, fails or is slow, this process compiles what is missing itself (at
worst the helper's work was duplicated), after at most :data:`WAIT_KERNEL_S` per kernel and
:data:`WAIT_PRUNE_S` of waiting.  ``TRAJOPT_COLD_HELPER=0`` disables the helper; so do platforms
without ``os.fork`` and numba's ``NUMBA_DISABLE_JIT``.  The helper prints nothing and leaves by
``os._exit`` (it never runs the caller's code or flushes its buffers).
"""

from __future__ import annotations

import os
import select
import time
from typing import Any

#: Environment switch: ``0`` disables the helper process.
ENV_SWITCH = "TRAJOPT_COLD_HELPER"
#: Longest wait (s) for a kernel the helper is compiling, at the planner's lookup of it.
WAIT_KERNEL_S = 20.0
#: Longest wait (s) for the helper's pruner before pruning (compiling it here if need be).
WAIT_PRUNE_S = 10.0

#: Diagnostics (``tools/cold_wall.py``): a file to which the helper appends the CPU time
#: (s) at each step, and this process the time it waited for the helper.
ENV_LOG = "TRAJOPT_COLD_LOG"

#: Planners whose compiled chunk calls the APF's obstacle query (``obstacles_near_nb``).
_NEAR_PLANNERS = frozenset({"sat-rrt", "rrt-connect", "birrt"})


class ColdStart:
    """The helper process of one first run (see the module docstring)."""

    def __init__(self, pid: int, fd: int) -> None:
        self._pid = pid
        self._fd = fd
        self._seen = b""
        self._eof = False
        self._patched: list[Any] = []
        self.waited_s = 0.0

    def _wait_for(self, token: bytes, timeout: float) -> bool:
        """Read the helper's progress until ``token`` arrived, it exited, or ``timeout``."""
        t0 = time.monotonic()
        c0 = time.process_time()
        got = False
        try:
            got = self._read_until(token, t0 + timeout)
            return got
        finally:
            dt = time.monotonic() - t0
            self.waited_s += dt
            _log(f"main wait {token.decode()} at {c0:.3f} s CPU: {dt:.3f} s, got {got}")

    def _read_until(self, token: bytes, end: float) -> bool:
        while token not in self._seen and not self._eof and self._fd >= 0:
            left = end - time.monotonic()
            if left <= 0.0:
                return False
            ready, _, _ = select.select([self._fd], [], [], left)
            if not ready:
                return False
            chunk = os.read(self._fd, 16)
            if chunk:
                self._seen += chunk
            else:
                self._eof = True
        return token in self._seen

    def _wait_on_miss(self, dispatcher: Any, token: bytes) -> None:
        """Make ``dispatcher``'s cache lookup wait for the helper's ``token`` on a miss.

        numba looks a function up in its cache just before compiling it; when the planner's
        compile reaches a kernel the helper is still compiling, waiting for it (at most
        :data:`WAIT_KERNEL_S`) and looking again costs less than compiling it a second time.
        Undone by :meth:`planned`.
        """
        cache = dispatcher._cache
        orig = cache.load_overload

        def load_overload(sig: Any, target_context: Any) -> Any:
            cres = orig(sig, target_context)
            if cres is None and self._wait_for(token, WAIT_KERNEL_S):
                cres = orig(sig, target_context)
            return cres

        cache.load_overload = load_overload
        self._patched.append(cache)

    def planned(self, pruning: bool) -> None:
        """After planning: undo the cache-lookup hooks; if ``pruning``, wait for the pruner.

        The wait is at most :data:`WAIT_PRUNE_S`; the pruner then loads from numba's cache
        (or, if the helper did not finish it, compiles here as usual).
        """
        for cache in self._patched:
            cache.__dict__.pop("load_overload", None)
        self._patched.clear()
        if pruning:
            self._wait_for(b"p", WAIT_PRUNE_S)
        self.close()
        _log(f"main waited {self.waited_s:.3f} s, helper steps {self._seen.decode()!r}")

    def close(self) -> None:
        """Stop listening; reap the helper if it has exited (it never outlives its work long)."""
        for cache in self._patched:
            cache.__dict__.pop("load_overload", None)
        self._patched.clear()
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
        try:
            os.waitpid(self._pid, os.WNOHANG)
        except ChildProcessError:
            pass

    def __del__(self) -> None:
        if self._fd >= 0:
            self.close()


def _log(line: str) -> None:
    path = os.environ.get(ENV_LOG)
    if path:
        with open(path, "a") as f:
            f.write(f"{os.getpid()} {line}\n")


def _helper(checker: Any, scene: Any, speed: float, near: bool, wfd: int) -> None:
    """The helper's work; runs in the forked child, never returns to the caller."""
    code = 1
    c0 = time.process_time()

    def step(token: bytes) -> None:
        os.write(wfd, token)
        _log(f"helper {token.decode()} at {time.process_time() - c0:.3f} s CPU")

    try:
        from trajopt.world import kernels

        kernels.precompile(checker.data, ("_segment_core",))
        step(b"s")
        if near:
            kernels.precompile(checker.data, ("_near",))
            step(b"n")
        import numpy as np

        import sampling

        start = np.array(scene.start, dtype=float).reshape(1, -1)
        try:
            sampling.prune(start, checker, speed=speed, max_pitch_deg=scene.vehicle.max_pitch_deg)
        except Exception:  # compiled all the same (the test is in the kernel)
            pass
        step(b"p")
        code = 0
    finally:
        os._exit(code)


def begin(checker: Any, scene: Any, planner: str, speed: float) -> ColdStart | None:
    """On a first run, start the helper and compile this process's share; else do nothing.

    Parameters
    ----------
    checker : trajopt.world.CollisionChecker
        The planner's checker (``sampling.Problem.checker``): its ``data`` fixes the kernels'
        argument types.
    scene : trajopt.world.Scene
        Its start and pitch limit give the helper's one-waypoint pruning call.
    planner : str
        The planner about to run: the bidirectional ones also need the APF's obstacle query.
    speed : float
        The pruner's speed argument (``sampling.Problem.speed``).

    Returns
    -------
    ColdStart or None
        ``None`` when there is nothing to do (the segment kernel is compiled or cached, the
        helper is disabled or cannot start); else the helper: call :meth:`ColdStart.planned`
        after planning (before pruning).
    """
    if os.environ.get(ENV_SWITCH, "1") == "0" or not hasattr(os, "fork"):
        return None
    from numba.core import config

    if config.DISABLE_JIT:
        return None
    from trajopt.world import kernels

    data = checker.data
    if kernels.is_compiled_or_cached("_segment_core", data):
        return None
    near = planner in _NEAR_PLANNERS
    try:
        rfd, wfd = os.pipe()
    except OSError:
        return None
    try:
        pid = os.fork()
    except OSError:
        os.close(rfd)
        os.close(wfd)
        return None
    if pid == 0:  # the helper: silent, and holding none of the caller's output pipes open
        os.close(rfd)
        try:
            null = os.open(os.devnull, os.O_RDWR)
            for fd in (0, 1, 2):
                os.dup2(null, fd)
        except OSError:
            os._exit(1)
        _helper(checker, scene, speed, near, wfd)
    os.close(wfd)
    _log(f"main fork at {time.process_time():.3f} s CPU")
    cold = ColdStart(pid, rfd)
    try:
        cold._wait_on_miss(kernels._segment_core, b"s")
        if near:
            cold._wait_on_miss(kernels._near, b"n")
    except Exception:  # no hook: the planner compiles what it misses itself
        pass
    kernels.precompile(data, ("_point_free",))
    return cold
