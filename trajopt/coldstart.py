"""A first run's compile on two cores: a helper process compiles what the planner needs later.

A first ``trajopt plan`` / ``trajopt demo`` (empty numba cache) spends almost all of its time
in numba compiling, one function after the other, on one core: the planner's chunk with the
collision kernels it calls, then the pruner (``docs/benchmarks.md``, "First run and
start-up").  :func:`begin` splits that work over two processes when, and only when, the
kernels are not in numba's cache yet:

* a **helper** (``os.fork`` of this process, so it starts at once, with everything imported
  and the checker built) compiles, in the order the planner will ask for them, its share of
  :data:`SPLITS` (always the segment kernel, ``_segment_core`` with ``_candidate``, taking
  ``_sdf`` from this process; for the bidirectional planners also the tree's nearest-node query
  ``sampling.tree.nearest`` and the point kernel ``_point_free``), then the pruner
  (``sampling.prune`` of a one-waypoint path); for the single-tree planners it first compiles,
  while this process compiles ``_sdf``, the tree's small compiled functions and the seeding
  kernel (:func:`small_signatures`), which the chunk's typing would compile otherwise.  numba writes
  each to its on-disk cache as soon as it is compiled, and the helper reports each step through
  a pipe (:data:`TOKENS`);
* meanwhile **this process** compiles its share, the narrow phase ``_sdf`` first (and tells the
  helper after each, whose lookup of ``_sdf`` waits for it instead of compiling it again), then
  the APF's obstacle query ``_near`` (bidirectional planners) or the point kernel and
  ``nearest`` (the single-tree planners), then plans.  When the
  planner's compile reaches a function the helper is still compiling, its cache lookup of that
  very specialisation waits for the helper (:func:`_hook_cache_lookup`) and loads it instead of
  compiling it a second time;
* after planning, :meth:`ColdStart.planned` waits (a bounded time) for the helper's pruner,
  which then loads from the cache.

The split follows the order in which the planner's chunk asks for its callees and their compile
times (``tools/compile_profile.py --tree``): the segment kernel chain (``_sdf`` ->
``_candidate`` -> ``_segment_core``) is the longest and asked for first, so this process
compiles what it can before its chunk asks for it, and the helper the rest.  Both processes
also use :mod:`trajopt.world.fastcompile` (two shortcuts in numba's pipeline, installed on a
first run only).

The result is bit for bit what a serial first run gives: the helper compiles the same
specialisations (:func:`trajopt.world.kernels.internal_signature`) from the same source with the
same options, and a caller links a cached function's LLVM module exactly as a freshly compiled
one; the shortcuts change no floating-point result (``tests/test_coldstart.py`` compares the
paths with those of numba's plain serial compile: no helper, no shortcuts).

Warm runs pay one probe of numba's cache index (about a millisecond,
:func:`trajopt.world.kernels.is_compiled_or_cached`) and nothing else.  Nothing depends on the
helper: if it cannot start, fails or is slow, this process compiles what is missing itself (at
worst the helper's work was duplicated), after at most :data:`WAIT_TOTAL_S` of waiting in all
(a wait that times out ends every later one).  ``TRAJOPT_COLD_HELPER=0`` disables the helper;
so do platforms without ``os.fork``, numba's ``NUMBA_DISABLE_JIT``, a process allowed on fewer
than two CPUs, and a caller running other Python threads (``fork`` copies only the calling
thread; a lock another thread holds would stay locked in the helper).

The helper is detached from the caller (:func:`_detach`): it is a grandchild (a double fork,
so the init process reaps it and the caller never holds a zombie), every signal handler the
caller installed is reset to the default (Ctrl-C stops it, none of the caller's handlers runs
in it), every inherited file descriptor but its two pipes points at ``/dev/null`` (it holds
none of the caller's files, pipes or sockets open, so a reader of the caller's output sees its
end when the caller exits), the garbage collector does not see the caller's objects
(``gc.freeze`` around the fork: no finaliser of the caller's runs twice), it leaves by
``os._exit`` (never running the caller's code or flushing its buffers), stops at its next step
once the caller has closed its end of the pipe, and is killed by an alarm after
:data:`HELPER_LIFETIME_S` whatever happens.  If the caller is killed, the helper finishes its
compile into the cache (at most that long) and exits.
"""

from __future__ import annotations

import gc
import os
import select
import time
import traceback
import warnings
from typing import Any

#: Environment switch: ``0`` disables the helper process.
ENV_SWITCH = "TRAJOPT_COLD_HELPER"
#: Longest wait (s) for one kernel the helper is compiling, at the planner's lookup of it.
WAIT_KERNEL_S = 20.0
#: Longest wait (s) for the helper's pruner before pruning (compiling it here if need be).
WAIT_PRUNE_S = 10.0
#: Longest wait (s) for the helper in all, over every lookup and the pruner.
WAIT_TOTAL_S = 30.0

#: The helper is killed (SIGALRM) after this many seconds, whatever it is doing.
HELPER_LIFETIME_S = 300

#: Diagnostics (``tools/cold_wall.py``): a file to which the helper appends the CPU time
#: (s) at each step (and the traceback if it fails), and this process its waits.
ENV_LOG = "TRAJOPT_COLD_LOG"

#: One-byte token of each compiled step (the pipe's progress reports): the internal kernels
#: (``trajopt.world.kernels``), the tree's nearest-node query and the pruner.
TOKENS: dict[str, bytes] = {
    "_sdf": b"d",
    "_segment_core": b"s",  # with _candidate
    "nearest": b"t",
    "_point_free": b"f",
    "_near": b"n",
    "small": b"m",  # the tree's small functions (_compile_small)
    "prune": b"p",
}

#: The split of a first run's compile, per planner kind: (what this process compiles before
#: planning, in order; what the helper compiles, in order, before the pruner).  Both follow the
#: order in which the planner's chunk asks for its callees and their compile times
#: (``tools/compile_profile.py --tree``), so that each is ready when asked for: the segment
#: kernel chain (``_sdf`` -> ``_candidate`` -> ``_segment_core``, the longest, asked for first)
#: is split at ``_sdf``; this process compiles as much as it can before its chunk asks for the
#: segment kernel, the helper the rest and then the pruner (needed after planning only).
SPLITS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    # the bidirectional chunk asks for the segment kernel, nearest, _near, _point_free
    "bidirectional": (("_sdf", "_near"), ("_segment_core", "nearest", "_point_free")),
    # the single-tree chunks (dynamic RRT's too): the segment kernel, nearest, _point_free
    # ("small": while this process compiles _sdf, the helper compiles the tree's small
    # functions, which the chunk's typing would compile; not for the bidirectional planners,
    # whose helper is late for _point_free already)
    "single": (("_sdf", "_point_free", "nearest"), ("small", "_segment_core")),
}

#: Planner name -> its kind in :data:`SPLITS` (any other planner: ``"single"``).
PLANNER_KIND: dict[str, str] = {
    "sat-rrt": "bidirectional",
    "rrt-connect": "bidirectional",
    "birrt": "bidirectional",
}


def split_for(planner: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(this process's compiles, the helper's)`` for a first run of ``planner``."""
    return SPLITS[PLANNER_KIND.get(planner, "single")]


class _Channel:
    """The reading end of a pipe of one-byte progress tokens, with one budget for all waits."""

    def __init__(self, fd: int, budget_s: float = WAIT_TOTAL_S) -> None:
        self.fd = fd
        self.seen = b""
        self.eof = False
        self.waited_s = 0.0
        self.budget_s = budget_s

    def wait_for(self, token: bytes, timeout: float) -> bool:
        """Read until ``token`` arrived (True), the writer closed the pipe, ``timeout`` or the
        budget is spent (then every later wait returns at once)."""
        t0 = time.monotonic()
        c0 = time.process_time()
        got = False
        try:
            got = self._read_until(token, t0 + min(timeout, self.budget_s - self.waited_s))
            return got
        except (OSError, ValueError):  # a closed or broken pipe: nothing more will come
            self.eof = True
            return token in self.seen
        finally:
            dt = time.monotonic() - t0
            self.waited_s += dt
            if not got and not self.eof:
                self.budget_s = self.waited_s  # timed out: do not wait again
            _log(f"wait {token.decode()} at {c0:.3f} s CPU: {dt:.3f} s, got {got}")

    def _read_until(self, token: bytes, end: float) -> bool:
        poller = select.poll()  # not select.select: that refuses descriptors >= 1024
        poller.register(self.fd, select.POLLIN | select.POLLHUP)
        while token not in self.seen and not self.eof and self.fd >= 0:
            left = end - time.monotonic()
            if left <= 0.0:
                return False
            if not poller.poll(max(1, int(left * 1000.0))):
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


def _hook_cache_lookup(
    dispatcher: Any, sig: tuple[Any, ...], channel: _Channel, token: bytes, timeout: float
) -> Any:
    """Make ``dispatcher``'s cache lookup of ``sig`` wait for ``token`` on ``channel`` on a miss.

    numba looks a function up in its cache just before compiling it; when the other process is
    compiling that very specialisation, waiting for it (at most ``timeout``) and looking again
    costs less than compiling it a second time.  Another signature, or any failure of the wait,
    is a plain miss.  Returns the patched cache object (``del cache.load_overload`` restores it).
    """
    cache = dispatcher._cache
    orig = cache.load_overload
    want = tuple(sig)

    def load_overload(lookup: Any, target_context: Any) -> Any:
        cres = orig(lookup, target_context)
        if cres is not None:
            return cres
        try:
            if tuple(getattr(lookup, "args", lookup)) != want:
                return None
            if channel.wait_for(token, timeout):
                cres = orig(lookup, target_context)
                _log(f"lookup {token.decode()} after the wait: {'hit' if cres else 'miss'}")
        except Exception:  # never let the helper break a compile
            return None
        return cres

    cache.load_overload = load_overload
    return cache


class ColdStart:
    """The helper process of one first run (see the module docstring)."""

    def __init__(self, fd: int) -> None:
        self._channel = _Channel(fd)
        self._patched: list[Any] = []

    @property
    def waited_s(self) -> float:
        """Time (s) this process has waited for the helper."""
        return self._channel.waited_s

    def _hook(self, dispatcher: Any, sig: tuple[Any, ...], token: bytes) -> None:
        """Hook ``dispatcher``'s lookup of ``sig`` to wait for ``token`` (until :meth:`planned`)."""
        self._patched.append(
            _hook_cache_lookup(dispatcher, sig, self._channel, token, WAIT_KERNEL_S)
        )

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
        """Undo the hooks and stop listening (the helper then stops at its next step)."""
        self._unpatch()
        self._channel.close()

    def __del__(self) -> None:
        if self._channel.fd >= 0:
            self.close()


def _log(line: str) -> None:
    path = os.environ.get(ENV_LOG)
    if path:
        with open(path, "a") as f:
            f.write(f"{os.getpid()} {line}\n")


def _detach(keep: tuple[int, ...]) -> None:
    """In the helper: default signal handlers, every descriptor but ``keep`` on /dev/null, alarm."""
    import signal

    for sig in signal.valid_signals():
        try:
            if signal.getsignal(sig) not in (signal.SIG_DFL, None):
                signal.signal(sig, signal.SIG_DFL)
        except (OSError, ValueError, RuntimeError):  # not settable (SIGKILL, SIGSTOP, ...)
            pass
    null = os.open(os.devnull, os.O_RDWR)
    try:
        fds = [int(f) for f in os.listdir("/proc/self/fd")]
    except OSError:  # no /proc: at least the standard streams
        fds = [0, 1, 2]
    for fd in fds:
        if fd not in keep and fd != null:
            try:
                os.dup2(null, fd)  # not closed: a stale file object must not close a reused fd
            except OSError:
                pass
    os.close(null)
    signal.alarm(HELPER_LIFETIME_S)  # whatever happens, it does not outlive this


def _compile_step(name: str, checker: Any) -> None:
    """Compile (or load from the cache) one step of :data:`SPLITS` for ``checker``'s data."""
    if name == "small":
        _compile_small(checker)
    elif name == "nearest":
        from sampling import tree

        tree.nearest.compile(_nearest_signature(checker))
    else:
        from trajopt.world import kernels

        kernels.precompile(checker.data, (name,))


def small_signatures(checker: Any) -> dict[str, tuple[Any, ...]]:
    """The tree's small compiled functions (``sampling.tree``) and the one specialisation the
    planners' chunks ask for: a tree's arrays, C-contiguous float64 points, the generator's
    uint64 state (``tests/test_coldstart.py`` checks that the planner uses exactly these)."""
    import numpy as np
    from numba import typeof, types

    from sampling import tree

    d = int(checker.dim)
    arrays = typeof(tree.Tree(d, np.zeros(d), np.ones(d)).arrays)
    vec = types.float64[::1]
    return {
        "dist": (vec, vec),
        "steer": (vec, vec, types.float64, vec),
        "rand_uniform": (types.uint64[::1],),
        "grid_insert": (arrays, types.int64),
        "append_node": (arrays, vec, types.int64, types.float64, types.float64),
    }


def _compile_small(checker: Any) -> None:
    """Compile :func:`small_signatures` and the seeding kernel (``sampling.seeding.warm``).

    Any failure (a changed signature) only skips them: the chunk's typing compiles what it misses.
    """
    try:
        from sampling import seeding, tree

        seeding.warm()
        for name, sig in small_signatures(checker).items():
            getattr(tree, name).compile(sig)
    except Exception:
        _log("helper: small functions skipped:\n" + traceback.format_exc())


def _dispatcher_and_signature(name: str, checker: Any) -> tuple[Any, tuple[Any, ...]]:
    """The dispatcher of step ``name`` and the one specialisation the planners ask for."""
    if name == "nearest":
        from sampling import tree

        return tree.nearest, _nearest_signature(checker)
    from trajopt.world import kernels

    return getattr(kernels, name), kernels.internal_signature(name, checker.data)


def _helper(
    checker: Any, scene: Any, speed: float, steps: tuple[str, ...], mine: tuple[str, ...],
    wfd: int, rfd: int,
) -> None:  # fmt: skip
    """The helper's work (``steps``; ``mine``: this process's); runs in the forked grandchild,
    never returns to the caller."""
    code = 1
    c0 = time.process_time()

    def step(token: bytes) -> None:
        os.write(wfd, token)
        _log(f"helper {token.decode()} at {time.process_time() - c0:.3f} s CPU")

    try:
        import numpy as np

        import sampling

        # the main process's kernels (it says when each is compiled): a lookup of one of them
        # waits for it instead of compiling it again
        channel = _Channel(rfd)
        for name in mine:
            disp, sig = _dispatcher_and_signature(name, checker)
            _hook_cache_lookup(disp, sig, channel, TOKENS[name], WAIT_KERNEL_S)
        for name in steps:
            _compile_step(name, checker)
            step(TOKENS[name])
        start = np.array(scene.start, dtype=float).reshape(1, -1)
        try:
            sampling.prune(start, checker, speed=speed, max_pitch_deg=scene.vehicle.max_pitch_deg)
        except Exception:  # compiled all the same (the test is in the kernel)
            pass
        step(TOKENS["prune"])
        code = 0
    except BaseException:  # the caller compiles what is missing
        _log("helper failed:\n" + traceback.format_exc())
    finally:
        os._exit(code)


def _nearest_signature(checker: Any) -> tuple[Any, ...]:
    """The one specialisation of ``sampling.tree.nearest`` the planners call."""
    import numpy as np
    from numba import typeof, types

    from sampling import tree

    d = int(checker.dim)
    return (typeof(tree.Tree(d, np.zeros(d), np.ones(d)).arrays), types.float64[::1])


def _may_fork() -> bool:
    """The helper's preconditions (module docstring), cheapest first."""
    if os.environ.get(ENV_SWITCH, "1") == "0" or not hasattr(os, "fork"):
        return False
    affinity = getattr(os, "sched_getaffinity", None)
    if affinity is not None and len(affinity(0)) < 2:
        return False  # one CPU: the two processes would take turns
    import threading

    if threading.active_count() != 1:
        return False
    from numba.core import config

    return not config.DISABLE_JIT


def _fork_helper(
    checker: Any, scene: Any, speed: float, steps: tuple[str, ...], mine: tuple[str, ...]
) -> tuple[int, int] | None:
    """Start the detached helper (double fork); ``(progress fd, "d" fd)`` or None."""
    try:
        rfd, wfd = os.pipe()  # helper -> main: progress
        rfd2, wfd2 = os.pipe()  # main -> helper: the tokens of this process's compiles
    except OSError:
        return None
    gc.freeze()  # the helper's collector never sees (or finalises) the caller's objects
    try:
        with warnings.catch_warnings():
            # Python >= 3.12 warns about fork in a process with OS threads (numpy's BLAS pool):
            # the helper runs no BLAS and only this thread's compile, so it is safe here
            warnings.simplefilter("ignore", DeprecationWarning)
            pid = os.fork()
    except OSError:
        gc.unfreeze()
        for fd in (rfd, wfd, rfd2, wfd2):
            os.close(fd)
        return None
    if pid == 0:  # the intermediate child: fork the helper and leave at once
        try:
            if os.fork() != 0:
                os._exit(0)
            os.close(rfd)
            os.close(wfd2)
            _detach((wfd, rfd2))
        except BaseException:
            os._exit(1)
        _helper(checker, scene, speed, steps, mine, wfd, rfd2)
    gc.unfreeze()
    os.close(wfd)
    os.close(rfd2)
    try:
        os.waitpid(pid, 0)  # the intermediate child exits at once; the helper is init's
    except ChildProcessError:
        pass
    return rfd, wfd2


def end() -> None:
    """After a first run's planning and pruning: numba's own pipeline again (no-op when warm)."""
    from trajopt.world import fastcompile

    fastcompile.uninstall()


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
        The planner about to run: its kind chooses the split (:data:`SPLITS`).
    speed : float
        The pruner's speed argument (``sampling.Problem.speed``).

    Returns
    -------
    ColdStart or None
        ``None`` when there is nothing to do (the segment kernel is compiled or cached, the
        helper is disabled or cannot start); else the helper: call :meth:`ColdStart.planned`
        after planning (before pruning), or :meth:`ColdStart.close` if planning fails.
    """
    from trajopt.world import fastcompile, kernels

    data = checker.data
    if kernels.is_compiled_or_cached("_segment_core", data):
        return None
    fastcompile.install()  # a first run: two shortcuts in numba's pipeline (same results)
    if not _may_fork():
        return None
    mine, steps = split_for(planner)
    fds = _fork_helper(checker, scene, speed, steps, mine)
    if fds is None:
        return None
    rfd, wfd2 = fds
    _log(f"main fork at {time.process_time():.3f} s CPU")
    cold = ColdStart(rfd)
    try:
        try:
            for name in steps:
                if name == "small":
                    from sampling import tree

                    for fn, sig in small_signatures(checker).items():
                        cold._hook(getattr(tree, fn), sig, TOKENS[name])
                    continue
                disp, sig = _dispatcher_and_signature(name, checker)
                cold._hook(disp, sig, TOKENS[name])
        except Exception:  # no hook: the planner compiles what it misses itself
            pass
        try:
            for name in mine:
                _compile_step(name, checker)
                try:
                    os.write(wfd2, TOKENS[name])
                except OSError:
                    pass
                _log(f"main {TOKENS[name].decode()} at {time.process_time():.3f} s CPU")
        finally:
            os.close(wfd2)  # the helper sees the end of the pipe: it stops waiting for the main
    except BaseException:  # Ctrl-C or a failure during this process's share: no hooks left
        cold.close()
        raise
    return cold
