"""A first run's compile on two cores: a helper process compiles what the planner needs later.

A first ``trajopt plan`` / ``trajopt demo`` (empty numba cache) spends almost all of its time
in numba compiling, one function after the other, on one core: the planner's chunk with the
collision kernels it calls, then the pruner (``docs/benchmarks.md``, "First run and
start-up").  :func:`begin` splits that work over two processes when, and only when, the
kernels are not in numba's cache yet:

* a **helper** (``os.fork`` of this process, so it starts at once, with everything imported
  and the checker built) compiles, in the order the planner will ask for them, the segment
  kernel (``_segment_core`` with ``_candidate``; it takes ``_sdf`` from this process, below),
  then, for the bidirectional planners, the tree's nearest-node query
  (``sampling.tree.nearest``) and the point kernel (``_point_free``), then the pruner
  (``sampling.prune`` of a one-waypoint path).  numba writes each to its on-disk cache as soon
  as it is compiled, and the helper reports each step through a pipe;
* meanwhile **this process** compiles the narrow phase ``_sdf`` (and tells the helper, whose
  lookup of ``_sdf`` waits for it instead of compiling it again), then the APF's obstacle query
  ``_near`` (bidirectional planners) or the point kernel ``_point_free`` (the others), then
  plans.  When the planner's compile reaches a function the helper is still compiling, its
  cache lookup waits for the helper (:meth:`ColdStart._wait_on_miss`) and loads it instead of
  compiling it a second time;
* after planning, :meth:`ColdStart.planned` waits (a bounded time) for the helper's pruner,
  which then loads from the cache.

The split follows the order in which ``bidir_chunk``'s compile asks for its callees (segment
kernel, ``nearest``, ``_near``, ``_point_free``) and their compile times
(``tools/compile_profile.py --tree``), so that each is ready, here or in the cache, when asked
for.

The result is bit for bit what a serial first run gives: the helper compiles the same
specialisations (:func:`trajopt.world.kernels.internal_signature`) from the same source with the
same options, and a caller links a cached function's LLVM module exactly as a freshly compiled
one (``tests/test_coldstart.py`` compares the paths).

Warm runs pay one probe of numba's cache index (about a millisecond,
:func:`trajopt.world.kernels.is_compiled_or_cached`) and nothing else.  Nothing depends on the
helper: if it cannot start, fails or is slow, this process compiles what is missing itself (at
worst the helper's work was duplicated), after at most :data:`WAIT_KERNEL_S` per function and
:data:`WAIT_PRUNE_S` of waiting.  ``TRAJOPT_COLD_HELPER=0`` disables the helper; so do platforms
without ``os.fork``, numba's ``NUMBA_DISABLE_JIT``, and a caller running other Python threads
(``fork`` copies only the calling thread).  The helper prints nothing, holds none of the
caller's output pipes, leaves by ``os._exit`` (it never runs the caller's code or flushes its
buffers) and is killed by an alarm after :data:`HELPER_LIFETIME_S` whatever happens.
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

#: The helper is killed (SIGALRM) after this many seconds, whatever it is doing.
HELPER_LIFETIME_S = 300

#: Diagnostics (``tools/cold_wall.py``): a file to which the helper appends the CPU time
#: (s) at each step, and this process the time it waited for the helper.
ENV_LOG = "TRAJOPT_COLD_LOG"

#: The bidirectional planners: their compiled chunk (``bidir_chunk``) calls the APF's obstacle
#: query (``obstacles_near_nb``), and asks for ``nearest`` right after the segment kernel.
_NEAR_PLANNERS = frozenset({"sat-rrt", "rrt-connect", "birrt"})


class _Channel:
    """The reading end of a pipe of one-byte progress tokens."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.seen = b""
        self.eof = False
        self.waited_s = 0.0

    def wait_for(self, token: bytes, timeout: float) -> bool:
        """Read until ``token`` arrived (True), the writer closed the pipe, or ``timeout``."""
        t0 = time.monotonic()
        c0 = time.process_time()
        got = False
        try:
            got = self._read_until(token, t0 + timeout)
            return got
        finally:
            dt = time.monotonic() - t0
            self.waited_s += dt
            _log(f"wait {token.decode()} at {c0:.3f} s CPU: {dt:.3f} s, got {got}")

    def _read_until(self, token: bytes, end: float) -> bool:
        while token not in self.seen and not self.eof and self.fd >= 0:
            left = end - time.monotonic()
            if left <= 0.0:
                return False
            ready, _, _ = select.select([self.fd], [], [], left)
            if not ready:
                return False
            chunk = os.read(self.fd, 16)
            if chunk:
                self.seen += chunk
            else:
                self.eof = True
        return token in self.seen

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def _wait_on_miss(dispatcher: Any, channel: _Channel, token: bytes, timeout: float) -> Any:
    """Make ``dispatcher``'s cache lookup wait for ``token`` on ``channel`` on a miss.

    numba looks a function up in its cache just before compiling it; when the other process is
    compiling that very function, waiting for it (at most ``timeout``) and looking again costs
    less than compiling it a second time.  Returns the patched cache object (``del
    cache.load_overload`` restores it).
    """
    cache = dispatcher._cache
    orig = cache.load_overload

    def load_overload(sig: Any, target_context: Any) -> Any:
        cres = orig(sig, target_context)
        if cres is None and channel.wait_for(token, timeout):
            cres = orig(sig, target_context)
        return cres

    cache.load_overload = load_overload
    return cache


class ColdStart:
    """The helper process of one first run (see the module docstring)."""

    def __init__(self, pid: int, fd: int) -> None:
        self._pid = pid
        self._channel = _Channel(fd)
        self._patched: list[Any] = []

    @property
    def waited_s(self) -> float:
        """Time (s) this process has waited for the helper."""
        return self._channel.waited_s

    def _wait_on_miss(self, dispatcher: Any, token: bytes) -> None:
        """Hook ``dispatcher``'s cache lookup to wait for the helper's ``token`` (until :meth:`planned`)."""
        self._patched.append(_wait_on_miss(dispatcher, self._channel, token, WAIT_KERNEL_S))

    def _unpatch(self) -> None:
        for cache in self._patched:
            cache.__dict__.pop("load_overload", None)
        self._patched.clear()

    def planned(self, pruning: bool) -> None:
        """After planning: undo the cache-lookup hooks; if ``pruning``, wait for the pruner.

        The wait is at most :data:`WAIT_PRUNE_S`; the pruner then loads from numba's cache
        (or, if the helper did not finish it, compiles here as usual).
        """
        self._unpatch()
        if pruning:
            self._channel.wait_for(b"p", WAIT_PRUNE_S)
        seen = self._channel.seen.decode()
        self.close()
        _log(f"main waited {self.waited_s:.3f} s, helper steps {seen!r}")

    def close(self) -> None:
        """Stop listening; reap the helper (waiting only when it has reported its last step,
        which it follows by ``os._exit`` at once; else only if it has exited already)."""
        self._unpatch()
        done = b"p" in self._channel.seen  # its last step: it is leaving by os._exit now
        self._channel.close()
        try:
            os.waitpid(self._pid, 0 if done else os.WNOHANG)
        except ChildProcessError:
            pass

    def __del__(self) -> None:
        if self._channel.fd >= 0:
            self.close()


def _log(line: str) -> None:
    path = os.environ.get(ENV_LOG)
    if path:
        with open(path, "a") as f:
            f.write(f"{os.getpid()} {line}\n")


def _helper(checker: Any, scene: Any, speed: float, near: bool, wfd: int, rfd: int) -> None:
    """The helper's work; runs in the forked child, never returns to the caller."""
    code = 1
    c0 = time.process_time()

    def step(token: bytes) -> None:
        os.write(wfd, token)
        _log(f"helper {token.decode()} at {time.process_time() - c0:.3f} s CPU")

    try:
        import numpy as np
        from numba import typeof, types

        import sampling
        from sampling import tree
        from trajopt.world import kernels

        data = checker.data
        # this process's narrow phase: the main process compiles it first and says "d"
        _wait_on_miss(kernels._sdf, _Channel(rfd), b"d", WAIT_KERNEL_S)
        kernels.precompile(data, ("_segment_core",))
        step(b"s")
        if near:
            d = int(checker.dim)
            arrays = tree.Tree(d, np.zeros(d), np.ones(d)).arrays
            tree.nearest.compile((typeof(arrays), types.float64[::1]))
            step(b"t")
            kernels.precompile(data, ("_point_free",))
            step(b"f")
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
    import threading

    if threading.active_count() != 1:
        # a fork copies only this thread: a lock another thread holds (numba's compiler lock)
        # would stay locked in the helper for ever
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
        rfd, wfd = os.pipe()  # helper -> main: progress
        rfd2, wfd2 = os.pipe()  # main -> helper: "d", this process's _sdf is compiled
    except OSError:
        return None
    try:
        pid = os.fork()
    except OSError:
        for fd in (rfd, wfd, rfd2, wfd2):
            os.close(fd)
        return None
    if pid == 0:  # the helper: silent, and holding none of the caller's output pipes open
        try:
            os.close(rfd)
            os.close(wfd2)
            null = os.open(os.devnull, os.O_RDWR)
            for fd in (0, 1, 2):
                os.dup2(null, fd)
            import signal

            signal.alarm(HELPER_LIFETIME_S)  # whatever happens, it does not outlive this
        except (OSError, ValueError):
            os._exit(1)
        _helper(checker, scene, speed, near, wfd, rfd2)
    os.close(wfd)
    os.close(rfd2)
    _log(f"main fork at {time.process_time():.3f} s CPU")
    cold = ColdStart(pid, rfd)
    try:
        try:
            cold._wait_on_miss(kernels._segment_core, b"s")
            if near:
                from sampling import tree

                cold._wait_on_miss(tree.nearest, b"t")
                cold._wait_on_miss(kernels._point_free, b"f")
        except Exception:  # no hook: the planner compiles what it misses itself
            pass
        kernels.precompile(data, ("_sdf",))
        try:
            os.write(wfd2, b"d")
        except OSError:
            pass
    finally:
        os.close(wfd2)  # the helper sees the end of the pipe: it stops waiting for "d"
    # the bidirectional chunk asks for _near before _point_free: this process compiles the one
    # it needs first, the helper the other
    kernels.precompile(data, ("_near",) if near else ("_point_free",))
    return cold
