"""OMPL 2.0 driven from Python: the peer the sampling planners are measured against.

A Python user who picks OMPL (``pip install ompl``) instead of trajopt gets
OMPL's C++ planners but has to supply the collision test as a Python callback.
The best callback such a user has is our own compiled checker, called on one
state at a time; this module does exactly that, so a ratio against
:func:`ompl_plan` measures what our compiled planners buy over the realistic
alternative, on the same scene, with the same collision model.

Set-up (as documented for OMPL's geometric planners):

* state space: ``RealVectorStateSpace(d)`` over the scene's sampling box, i.e.
  ``bounds_min .. bounds_max`` with z narrowed to the altitude band (the same
  box :class:`sampling.api.Problem` samples in);
* state validity: our :class:`trajopt.world.collision.CollisionChecker`
  built for ``scene.inflation`` (vehicle radius + margin), one point per
  call -- by default its compiled point kernel ``point_free_nb`` called
  directly from the Python callback (about 2.5 us per validity call, OMPL's
  own work included, against about 8 us through the validating
  ``checker.is_free(point)``, which ``callback="is_free"`` selects); the
  most generous peer a Python user can build, so our ratios are
  conservative;
* motion validity, ``motion="exact"`` (default, the strongest peer): an
  ``ob.MotionValidator`` subclass checking a whole edge with one compiled call
  of our exact swept-sphere segment test, the state validity checker one
  compiled call of our point kernel, both compiled per scene with the
  collision data frozen in (:func:`exact_kernels`); every path is exact.
* motion validity, ``motion="discrete"`` (the former peer): OMPL's
  ``DiscreteMotionValidator``, which checks states
  every ``step`` metres along a motion.  OMPL takes the step as a fraction of
  the space's maximum extent (its bounding-box diagonal ``D``), so we call
  ``setStateValidityCheckingResolution(step / D)``.  The default step is the
  inflation ``rho = R + margin`` (OMPL's own default, 1 % of ``D``, is used
  when ``rho = 0``).

  What that step guarantees: if an accepted motion's centre line touched an
  un-inflated obstacle at ``q``, the ball ``B(q, rho)`` lies in the inflated
  obstacle, the motion would cross it along a chord of length ``>= 2 rho``
  (or end inside it), and a sample ``<= rho`` apart would have landed inside.
  So the vehicle's centre never enters an obstacle, but the clearance
  ``rho`` can be violated between samples by at most the sagitta
  ``rho - sqrt(rho**2 - step**2 / 4)`` (``~0.134 rho`` at ``step = rho``).
  Our own planners check segments exactly (swept sphere), so every path
  :func:`ompl_plan` returns is re-checked with the exact
  ``checker.segment_free``; ``exact_valid`` says whether it passed.
* seed: ``ompl.util.RNG.setSeed(seed + 1)`` before any planner is created
  (OMPL ignores the seed 0).  OMPL logs an error when the seed is changed
  after random numbers were drawn in the process; sampling is nevertheless
  reproducible for planners that stop at their first solution, because every
  planner, sampler and RNG is created afresh after the seed is set.  The
  message is silenced.
* planner parameters: OMPL's defaults (range ``0.2 D`` for the RRT family,
  goal bias 0.05), which is what a user gets.

Time to the first solution:

* planners that stop at their first solution (``RRT``, ``RRTConnect``, ...):
  the wall time of ``solve`` with the budget as time limit;
* asymptotically optimal planners (``RRTstar``, ``InformedRRTstar``,
  ``BITstar``, ...), ``stop="first"``: the path-length objective's cost
  threshold is set to ``+inf`` so that any solution satisfies it (the planner
  then stops at its first exact solution, inside C++), OR-ed with
  ``exactSolnPlannerTerminationCondition`` and the time limit.  OMPL 2.0's
  Python bindings do not accept an intermediate-solution callback
  (``ProblemDefinition.setIntermediateSolutionCallback`` rejects Python
  callables), so the first-solution time of a run that continues to its
  budget is not observable; ``stop="budget"`` reports ``time_to_first_s =
  None`` for those planners.

Path length "after the budget" is ``stop="budget"`` with ``simplify=True``:
the full budget, then ``PathSimplifier.simplifyMax`` (its time is reported
separately as ``simplify_time_s``).

Known issue: once ``BITstar`` has run in a process, nanobind reports
``nanobind: leaked 2 instances ...`` while the interpreter finalises -- the
planner (OMPL 2.0.1) keeps its ``SpaceInformation`` alive past the end of the
run.  Harmless; :func:`import_ompl` registers an ``atexit`` handler that
keeps those lines off the terminal (``TRAJOPT_OMPL_EXIT_STDERR=1`` shows them).
"""

from __future__ import annotations

import itertools
import time
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.core.errors import BackendUnavailableError, InvalidParameterError
from trajopt.core.path import polyline_length

if TYPE_CHECKING:  # pragma: no cover
    from sampling.api import Problem
    from trajopt.world.scene import Scene

__all__ = [
    "INSTALL_HINT",
    "OPTIMAL_PLANNERS",
    "exact_check",
    "exact_kernels",
    "import_ompl",
    "motion_step",
    "ompl_available",
    "ompl_plan",
    "sampled_clearance",
]

#: How to install the peer; part of every "OMPL missing" message.
INSTALL_HINT = "pip install 'trajopt-uav[bench]'  (or: pip install ompl)"

#: OMPL geometric planners that keep improving after their first solution.
OPTIMAL_PLANNERS = frozenset(
    {"RRTstar", "InformedRRTstar", "SORRTstar", "BITstar", "AORRTC", "PRMstar", "FMT", "BFMT"}
)

#: Planners :func:`ompl_plan` accepts (each is ``ompl.geometric.<name>(si)``).
PLANNERS = (
    "RRT",
    "RRTConnect",
    "KPIECE1",
    "BKPIECE1",
    "LBKPIECE1",
    "PRM",
    *sorted(OPTIMAL_PLANNERS),
)


def import_ompl() -> tuple[ModuleType, ModuleType, ModuleType]:
    """Import OMPL's ``base``, ``geometric`` and ``util`` modules.

    Returns
    -------
    (ompl.base, ompl.geometric, ompl.util)

    Raises
    ------
    BackendUnavailableError
        When the ``ompl`` package (>= 2.0, nanobind bindings) is not
        installed; the message says how to install it.
    """
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as exc:
        raise BackendUnavailableError(
            f"ompl: OMPL's Python bindings are not installed ({exc}); install them with "
            f"{INSTALL_HINT}"
        ) from None
    _quiet_exit()
    return ob, og, ou


_QUIET_EXIT = [False]


def _quiet_exit() -> None:
    """Keep nanobind's ``leaked N instances`` lines at interpreter exit off the terminal.

    OMPL 2.0.1's planners (BIT* in particular) keep objects alive past a run,
    and nanobind reports them on stderr while the interpreter finalises.  An
    ``atexit`` handler -- registered once, the first time OMPL is imported
    through :func:`import_ompl`; it runs after everything else the program
    does and before the finalisation that prints them -- flushes both streams
    and points file descriptor 2 at ``os.devnull``.  Set
    ``TRAJOPT_OMPL_EXIT_STDERR=1`` to see the lines.
    """
    import os

    if _QUIET_EXIT[0] or os.environ.get("TRAJOPT_OMPL_EXIT_STDERR") == "1":
        return
    _QUIET_EXIT[0] = True
    import atexit
    import sys

    def silence() -> None:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # pragma: no cover - closed stream
                pass
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 2)
            os.close(devnull)
        except OSError:  # pragma: no cover - nothing to silence then
            pass

    atexit.register(silence)


def ompl_available() -> bool:
    """True when :func:`import_ompl` succeeds."""
    try:
        import_ompl()
    except BackendUnavailableError:
        return False
    return True


def motion_step(scene: Scene, extent: float, step: float | None = None) -> tuple[float, float]:
    """The motion-check step in metres and as OMPL's fraction of the extent.

    Parameters
    ----------
    scene : Scene
    extent : float
        The state space's maximum extent ``D`` (m): the diagonal of the
        sampling box.
    step : float, optional
        Distance between checked states along a motion (m), > 0.  Default:
        ``scene.inflation`` (vehicle radius + margin), or ``0.01 D`` when the
        inflation is zero.

    Returns
    -------
    step_m : float
    fraction : float
        ``step_m / D``, the argument of
        ``SpaceInformation.setStateValidityCheckingResolution``.

    Raises
    ------
    InvalidParameterError
        ``step`` not a finite number > 0.
    """
    if step is None:
        rho = float(scene.inflation)
        step_m = rho if rho > 0 else 0.01 * extent
    else:
        if not (isinstance(step, (int, float)) and np.isfinite(step) and step > 0):
            raise InvalidParameterError(f"step: must be a finite distance > 0 (m), got {step!r}")
        step_m = float(step)
    step_m = min(step_m, extent)
    return step_m, step_m / extent


def exact_check(checker: Any, waypoints: np.ndarray) -> int:
    """Number of segments of ``waypoints`` our exact checker rejects.

    A waypoint that is not free makes both its segments count.

    Parameters
    ----------
    checker : CollisionChecker
    waypoints : numpy.ndarray, shape (k, d)

    Returns
    -------
    int
        0 when the polyline is collision-free for the swept vehicle sphere.
    """
    w = np.ascontiguousarray(waypoints, dtype=float)
    if len(w) == 1:
        return 0 if bool(np.all(checker.is_free(w))) else 1
    bad = 0
    for a, b in itertools.pairwise(w):
        if not checker.segment_free(a, b):
            bad += 1
    return bad


def sampled_clearance(checker: Any, waypoints: np.ndarray, spacing: float) -> float:
    """Smallest clearance to the obstacles along a polyline, sampled every ``spacing`` m.

    Clearance is ``checker.clearance``: signed distance minus the checker's
    radius (vehicle radius + margin), so a negative value is how deep the
    vehicle's safety sphere enters an obstacle's margin.  Sampled, hence an
    upper bound of the true minimum (by at most ``spacing / 2``).

    Parameters
    ----------
    checker : CollisionChecker
    waypoints : numpy.ndarray, shape (k, d)
    spacing : float
        Sample spacing along every segment (m), > 0.

    Returns
    -------
    float
        Metres; ``inf`` without obstacles.
    """
    from trajopt.core.path import densify_polyline

    return float(np.min(checker.clearance(densify_polyline(waypoints, spacing))))


def _states_to_array(path: Any, d: int) -> np.ndarray:
    return np.array([[s[i] for i in range(d)] for s in path.getStates()], dtype=float)


def ompl_plan(
    scene: Scene,
    planner: str = "RRTConnect",
    seed: int = 0,
    budget: float = 1.0,
    simplify: bool = False,
    stop: str = "first",
    *,
    problem: Problem | None = None,
    step: float | None = None,
    callback: str = "kernel",
    max_iterations: int | None = None,
    motion: str = "exact",
) -> dict[str, Any]:
    """Plan with an OMPL geometric planner, our checker as validity callback.

    Parameters
    ----------
    scene : Scene
        Static scene (OMPL's geometric planners have no time axis).
    planner : str
        Name of an ``ompl.geometric`` planner, one of :data:`PLANNERS`
        (``"RRTConnect"``, ``"RRTstar"``, ``"BITstar"``, ...).
    seed : int
        >= 0; OMPL is seeded with ``seed + 1`` (it ignores 0).
    budget : float
        Wall-time limit of ``solve`` (s), > 0.
    simplify : bool
        Run ``PathSimplifier.simplifyMax`` on the solution (timed separately).
    stop : {"first", "budget"}
        For asymptotically optimal planners: stop at the first exact solution,
        or keep improving until the budget is spent.  Planners that are not
        optimal always stop at their first solution.
    problem : sampling.api.Problem, optional
        A prepared problem for ``scene`` (its checker is reused, which avoids
        rebuilding it for every seed).
    step : float, optional
        Motion-check step (m); see :func:`motion_step`.
    callback : {"kernel", "is_free"}
        How one state is checked: the compiled kernel
        ``trajopt.world.kernels.point_free_nb(checker.data, p, 0.0)`` called
        from Python (default: the fastest per-state call a Python user has,
        ~2.5 us per validity call), or ``checker.is_free(p)`` (the same test
        through the validating batch API, ~8 us).
    max_iterations : int, optional
        Also end ``solve`` once OMPL has asked its termination condition this
        many times (it asks once per planner iteration), so that a run ends
        at the same point on any machine (the tests use it; the benchmark
        uses the wall-time ``budget``, which then stays a cap).  ``None``
        (default): the budget only.
    motion : {"exact", "discrete"}
        How OMPL checks a motion.  ``"exact"`` (default, the strongest peer a
        Python user can build): a ``MotionValidator`` subclass whose
        ``checkMotion`` makes one compiled call of our exact swept-sphere
        segment test per edge, and a state-validity checker making one
        compiled call of our point kernel per state, both compiled for this
        scene with its collision data frozen in (:func:`exact_kernels`, about
        1.5 us per call instead of ~9 us when the data tuple is passed);
        ``callback`` and ``step`` are then unused and every path is exact.
        ``"discrete"``: OMPL's ``DiscreteMotionValidator`` every ``step``
        metres, the state callback chosen by ``callback`` (the former peer;
        its paths can fail our exact check).

    Returns
    -------
    dict
        ``status`` (``"ok"`` exact solution, ``"approximate"``, ``"timeout"``),
        ``time_to_first_s`` (float or None), ``time_s`` (wall time of
        ``solve``), ``length`` (m, of the returned path, after simplification
        when asked; None without a path), ``length_raw`` (before
        simplification), ``nodes`` (vertices in OMPL's planner data),
        ``path`` (numpy array (k, d) or None), ``exact_valid`` (bool or None:
        the returned path passes our exact swept-sphere check),
        ``invalid_segments`` (count), ``exact_valid_raw`` (the same before
        simplification), ``simplify_time_s``, ``validity_calls`` (callback
        invocations), ``min_clearance_m`` (the returned path's smallest
        clearance, see :func:`sampled_clearance`; negative: the safety
        sphere enters a margin), ``step_m`` and ``resolution`` (see :func:`motion_step`),
        ``planner``, ``seed``, ``budget``, ``stop``, ``status_raw`` (OMPL's
        status text), ``call_time_s`` (set-up of space, planner and
        ``SimpleSetup`` plus ``solve``: the whole cost of a query).

    Raises
    ------
    BackendUnavailableError
        OMPL not installed (message: ``pip install 'trajopt-uav[bench]'``), or
        an unknown planner name.
    InvalidParameterError
        Bad budget, seed, stop or step; a scene with moving obstacles.
    """
    ob, og, ou = import_ompl()
    if planner not in PLANNERS or not hasattr(og, planner):
        available = [p for p in PLANNERS if hasattr(og, p)]
        raise BackendUnavailableError(
            f"planner: unknown OMPL planner {planner!r} (available: {', '.join(available)})"
        )
    if not (isinstance(budget, (int, float)) and np.isfinite(budget) and budget > 0):
        raise InvalidParameterError(
            f"budget: must be a finite number of seconds > 0, got {budget!r}"
        )
    if stop not in ("first", "budget"):
        raise InvalidParameterError(f"stop: must be one of ['first', 'budget'], got {stop!r}")
    if step is not None and not (
        isinstance(step, (int, float)) and np.isfinite(step) and step > 0
    ):  # validated whatever the motion check (the exact one does not use it)
        raise InvalidParameterError(f"step: must be a finite distance > 0 (m), got {step!r}")
    if motion not in ("exact", "discrete"):
        raise InvalidParameterError(f"motion: must be one of ['exact', 'discrete'], got {motion!r}")
    if callback not in ("kernel", "is_free"):
        raise InvalidParameterError(
            f"callback: must be one of ['kernel', 'is_free'], got {callback!r}"
        )
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidParameterError(f"seed: must be an integer >= 0, got {seed!r}")
    if max_iterations is not None and (
        not isinstance(max_iterations, (int, np.integer))
        or isinstance(max_iterations, bool)
        or max_iterations < 1
    ):
        raise InvalidParameterError(
            f"max_iterations: must be an integer >= 1 or None, got {max_iterations!r}"
        )
    if problem is None:
        from sampling.api import Problem

        problem = Problem.from_scene(scene)
    if problem.has_moving:
        raise InvalidParameterError(
            "scene.obstacles: ompl_plan supports static scenes only (OMPL's geometric "
            "planners have no time axis), got moving obstacles"
        )
    d = problem.dim
    checker = problem.checker
    optimal = planner in OPTIMAL_PLANNERS

    previous_level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)  # silence "changing the seed now is not deterministic"
    ou.RNG.setSeed(int(seed) + 1)
    # OMPL's informational chatter off for the run, warnings and errors kept.
    ou.setLogLevel(max(previous_level, ou.LOG_WARN, key=lambda lv: lv.value))
    try:
        return _solve(
            ob,
            og,
            problem,
            checker,
            planner,
            int(seed),
            float(budget),
            simplify,
            stop,
            optimal,
            d,
            scene,
            step,
            callback,
            max_iterations,
            motion,
        )
    finally:
        ou.setLogLevel(previous_level)


def _validity_callback(checker: Any, d: int, callback: str) -> tuple[Any, list[int]]:
    """OMPL's state-validity callback and its call counter (a one-element list)."""
    calls = [0]
    if callback == "kernel":
        from trajopt.world.kernels import point_free_nb

        data = checker.data

        def free(p: np.ndarray) -> bool:
            return bool(point_free_nb(data, p, 0.0))

    else:
        is_free = checker.is_free

        def free(p: np.ndarray) -> bool:
            return bool(is_free(p))

    free(np.zeros(d))  # compile (or load) the kernel now, not inside the timed solve
    if d == 3:

        def valid(s: Any) -> bool:
            calls[0] += 1
            return free(np.array((s[0], s[1], s[2])))

    else:

        def valid(s: Any) -> bool:
            calls[0] += 1
            return free(np.array((s[0], s[1])))

    return valid, calls


_EXACT_KERNELS: dict[int, tuple[Any, Any, Any]] = {}


def exact_kernels(checker: Any) -> tuple[Any, Any]:
    """Compiled exact segment and point tests of ``checker`` taking plain floats.

    Returns ``(seg_free, pt_free)``: ``seg_free(ax, ay[, az], bx, by[, bz])``
    is :func:`trajopt.world.kernels.segment_free_nb` (the swept-sphere test)
    and ``pt_free(x, y[, z])`` is :func:`~trajopt.world.kernels.point_free_nb`,
    both static (t = 0).  The checker's data tuple is frozen into the compiled
    code as a constant: passing it as an argument costs ~8 us of unboxing per
    call (29 arrays), the closure ~1.5 us per call, which is what a careful
    Python user writes.  Compiled once per checker (a few seconds, cached for
    the process; not charged to any timed solve).
    """
    key = id(checker)
    hit = _EXACT_KERNELS.get(key)
    if hit is not None and hit[0] is checker:
        return hit[1], hit[2]
    from numba import njit

    from trajopt.world.kernels import point_free_nb, segment_free_nb

    data = checker.data
    if checker.dim == 3:

        @njit
        def seg_free(ax: float, ay: float, az: float, bx: float, by: float, bz: float) -> bool:
            a = np.empty(3)
            b = np.empty(3)
            a[0], a[1], a[2] = ax, ay, az
            b[0], b[1], b[2] = bx, by, bz
            return segment_free_nb(data, a, b, 0.0, 0.0)  # type: ignore[no-any-return]

        @njit
        def pt_free(x: float, y: float, z: float) -> bool:
            a = np.empty(3)
            a[0], a[1], a[2] = x, y, z
            return point_free_nb(data, a, 0.0)  # type: ignore[no-any-return]

        seg_free(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        pt_free(0.0, 0.0, 0.0)
    else:

        @njit
        def seg_free(ax: float, ay: float, bx: float, by: float) -> bool:  # type: ignore[misc]
            a = np.empty(2)
            b = np.empty(2)
            a[0], a[1] = ax, ay
            b[0], b[1] = bx, by
            return segment_free_nb(data, a, b, 0.0, 0.0)  # type: ignore[no-any-return]

        @njit
        def pt_free(x: float, y: float) -> bool:  # type: ignore[misc]
            a = np.empty(2)
            a[0], a[1] = x, y
            return point_free_nb(data, a, 0.0)  # type: ignore[no-any-return]

        seg_free(0.0, 0.0, 0.0, 0.0)
        pt_free(0.0, 0.0)
    if len(_EXACT_KERNELS) > 32:
        _EXACT_KERNELS.clear()
    _EXACT_KERNELS[key] = (checker, seg_free, pt_free)
    return seg_free, pt_free


def _exact_state_callback(pt_free: Any, d: int) -> tuple[Any, list[int]]:
    calls = [0]
    if d == 3:

        def valid(s: Any) -> bool:
            calls[0] += 1
            return bool(pt_free(s[0], s[1], s[2]))

    else:

        def valid(s: Any) -> bool:
            calls[0] += 1
            return bool(pt_free(s[0], s[1]))

    return valid, calls


def _exact_motion_validator(ob: ModuleType, si: Any, seg_free: Any, d: int) -> Any:
    """An ``ob.MotionValidator`` checking a whole edge with one compiled call."""

    class ExactMotionValidator(ob.MotionValidator):  # type: ignore[misc,name-defined]
        def __init__(self, si: Any) -> None:
            super().__init__(si)
            self.calls = 0

        def checkMotion(self, s1: Any, s2: Any, *last: Any) -> bool:
            self.calls += 1
            if d == 3:
                return bool(seg_free(s1[0], s1[1], s1[2], s2[0], s2[1], s2[2]))
            return bool(seg_free(s1[0], s1[1], s2[0], s2[1]))

    return ExactMotionValidator(si)


def _solve(
    ob: ModuleType,
    og: ModuleType,
    problem: Problem,
    checker: Any,
    planner: str,
    seed: int,
    budget: float,
    simplify: bool,
    stop: str,
    optimal: bool,
    d: int,
    scene: Scene,
    step: float | None,
    callback: str,
    max_iterations: int | None = None,
    motion: str = "discrete",
) -> dict[str, Any]:
    exact_mv = motion == "exact"
    if exact_mv:
        seg_free, pt_free = exact_kernels(checker)  # compiled once per checker, not timed
    t_setup = time.perf_counter()
    space = ob.RealVectorStateSpace(d)
    bounds = ob.RealVectorBounds(d)
    for i in range(d):
        bounds.setLow(i, float(problem.lo[i]))
        bounds.setHigh(i, float(problem.hi[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)

    if exact_mv:
        valid, calls = _exact_state_callback(pt_free, d)
    else:
        valid, calls = _validity_callback(checker, d, callback)

    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    mv = None
    if exact_mv:
        step_m, fraction = None, None
        mv = _exact_motion_validator(ob, si, seg_free, d)
        si.setMotionValidator(mv)
    else:
        step_m, fraction = motion_step(scene, float(space.getMaximumExtent()), step)
        si.setStateValidityCheckingResolution(fraction)

    start, goal = space.allocState(), space.allocState()
    for i in range(d):
        start[i] = float(problem.start[i])
        goal[i] = float(problem.goal[i])
    ss.setStartAndGoalStates(start, goal)
    obj = ob.PathLengthOptimizationObjective(si)
    if optimal and stop == "first":
        # Any finite cost satisfies an infinite threshold: the planner stops at
        # its first exact solution (checked in C++ every iteration).
        obj.setCostThreshold(ob.Cost(float("inf")))
    ss.setOptimizationObjective(obj)
    algo = getattr(og, planner)(si)
    if planner == "BITstar" and stop == "first":
        algo.setStopOnSolnImprovement(True)
    ss.setPlanner(algo)
    ss.setup()
    pdef = ss.getProblemDefinition()
    timed = ob.timedPlannerTerminationCondition(budget)
    if max_iterations is not None:
        asked = [0]

        def enough() -> bool:
            asked[0] += 1
            return asked[0] > max_iterations

        timed = ob.plannerOrTerminationCondition(timed, ob.PlannerTerminationCondition(enough))
    ptc = (
        ob.plannerOrTerminationCondition(ob.exactSolnPlannerTerminationCondition(pdef), timed)
        if stop == "first" or not optimal
        else timed
    )
    calls[0] = 0
    if mv is not None:
        mv.calls = 0
    t0 = time.perf_counter()
    status = ss.solve(ptc)
    t_end = time.perf_counter()
    elapsed = t_end - t0
    solve_calls = calls[0]

    exact = bool(ss.haveExactSolutionPath())
    have = bool(ss.haveSolutionPath())
    pdata = ob.PlannerData(si)
    ss.getPlannerData(pdata)
    nodes = int(pdata.numVertices())

    out: dict[str, Any] = {
        "planner": planner,
        "seed": seed,
        "budget": budget,
        "stop": stop,
        "status": "ok" if exact else ("approximate" if have else "timeout"),
        "status_raw": status.asString(),
        "time_s": elapsed,
        "call_time_s": t_end - t_setup,
        "time_to_first_s": elapsed if exact and (stop == "first" or not optimal) else None,
        "nodes": nodes,
        "validity_calls": solve_calls,
        "motion_calls": None if mv is None else int(mv.calls),
        "motion": motion,
        "step_m": step_m,
        "resolution": fraction,
        "path": None,
        "length": None,
        "length_raw": None,
        "exact_valid": None,
        "exact_valid_raw": None,
        "invalid_segments": None,
        "simplify_time_s": None,
        "min_clearance_m": None,
    }
    if not have:
        return out
    sol = og.PathGeometric(ss.getSolutionPath())
    raw = _states_to_array(sol, d)
    out["length_raw"] = polyline_length(raw)
    bad_raw = exact_check(checker, raw)
    out["exact_valid_raw"] = bad_raw == 0
    final, bad = raw, bad_raw
    if simplify:
        simplifier = og.PathSimplifier(si, ss.getGoal(), obj)
        t1 = time.perf_counter()
        simplifier.simplifyMax(sol)
        out["simplify_time_s"] = time.perf_counter() - t1
        final = _states_to_array(sol, d)
        bad = exact_check(checker, final)
    out["path"] = final
    out["length"] = polyline_length(final)
    out["exact_valid"] = bad == 0
    out["invalid_segments"] = bad
    spacing = (step_m if step_m is not None else max(checker.radius, 1e-3)) / 20.0
    out["min_clearance_m"] = sampled_clearance(checker, final, spacing)
    return out
