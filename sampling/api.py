"""The front end's entry point: :func:`plan`.

Problem (:class:`Problem`), planner (a registered function) and result
(:class:`PlanResult`) are kept apart, as in OMPL's
ProblemDefinition / Planner / solution path.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from sampling import seeding as _seeding
from sampling.registry import get_planner
from sampling.seeding import SeededStream
from trajopt.core.errors import InvalidParameterError
from trajopt.core.path import Path
from trajopt.core.status import Status

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.world.collision import CollisionChecker
    from trajopt.world.scene import Scene


@dataclass(frozen=True)
class Problem:
    """A planning query built from a scene.

    Attributes
    ----------
    scene : Scene
    checker : CollisionChecker
        Built for ``scene.inflation`` (vehicle radius + margin), including the
        bounds and the altitude band.
    start, goal : numpy.ndarray, shape (d,)
    lo, hi : numpy.ndarray, shape (d,)
        Sampling box: the bounds, narrowed in z to the altitude band.
    speed : float
        ``vehicle.cruise_speed`` (m/s) used to time states against moving
        obstacles (arrival time = cumulative path length / speed); ``inf``
        when nothing moves, so every time is 0.
    workspace : dict
        Per-problem scratch the planners reuse from call to call (trees,
        buffers and parameter arrays of the bidirectional planners, one
        :class:`sampling.bidirectional.BidirRun` per planner), so a repeated
        ``sampling.plan(..., problem=problem)`` allocates nothing of its own
        size.  Not part of the problem's identity, and never copied: a
        ``dataclasses.replace`` of the problem starts with an empty one, and a
        run found there is used only by the problem it was built for.  Not
        thread-safe: plan on one problem from one thread at a time.
    """

    scene: Scene
    checker: CollisionChecker
    start: np.ndarray
    goal: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    speed: float
    workspace: dict[str, Any] = field(default_factory=dict, init=False, compare=False, repr=False)

    @property
    def dim(self) -> int:
        """Dimension d."""
        return int(self.start.shape[0])

    @property
    def has_moving(self) -> bool:
        """True when any obstacle moves (states must then be timed)."""
        return bool(np.any(self.checker.packed.moving))

    @classmethod
    def from_scene(cls, scene: Scene) -> Problem:
        """Build the problem (and its collision checker) for ``scene``."""
        from trajopt.world.collision import CollisionChecker

        checker = CollisionChecker.from_scene(scene)
        lo = np.array(scene.bounds_min, dtype=float)
        hi = np.array(scene.bounds_max, dtype=float)
        if scene.altitude is not None:
            lo[2] = max(lo[2], scene.altitude[0])
            hi[2] = min(hi[2], scene.altitude[1])
        moving = bool(np.any(checker.packed.moving))
        speed = scene.vehicle.cruise_speed
        if moving and speed is None:
            raise InvalidParameterError(
                "vehicle.cruise_speed: required when obstacles move "
                "(states are timed by it), got None"
            )
        return cls(
            scene=scene,
            checker=checker,
            start=np.array(scene.start, dtype=float),
            goal=np.array(scene.goal, dtype=float),
            lo=lo,
            hi=hi,
            speed=float(speed) if moving else float("inf"),
        )


@dataclass
class PlannerOutput:
    """What a planner function returns to :func:`plan`.

    Attributes
    ----------
    status : Status
        ``ok`` with a path, ``timeout`` when the budget ran out first,
        ``infeasible`` when the planner proved there is no path.
    waypoints : numpy.ndarray or None, shape (k, d)
    iterations, nodes, collision_checks : int
    time_to_first_s : float or None
        Seconds from the start of the run to the first solution.
    cost_history : list of (float, float), or numpy.ndarray of shape (k, 2)
        ``(time_s, best_cost_m)`` each time the best solution improved (an
        array is used as it is: it must be the planner's own, float64).
    extra : dict
        Planner-specific statistics.
    """

    status: Status
    waypoints: np.ndarray | None = None
    iterations: int = 0
    nodes: int = 0
    collision_checks: int = 0
    time_to_first_s: float | None = None
    cost_history: list[tuple[float, float]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class PlanResult:
    """Result of :func:`plan`.

    Attributes
    ----------
    status : Status
        ``ok``, ``timeout``, ``infeasible`` or ``invalid_input``.
    path : Path or None
        The (unpruned) solution polyline when ``status`` is ``ok``.
    planner, seed, params :
        What was run (params with defaults filled).
    iterations, nodes, collision_checks : int
    time_s : float
        Wall time of the whole call (s).
    time_to_first_s : float or None
    cost_history : numpy.ndarray, shape (k, 2)
        ``(time_s, best_cost_m)`` rows.
    extra : dict
    message : str
        Why the status is not ``ok`` (empty otherwise).
    """

    status: Status
    path: Path | None
    planner: str
    seed: int
    params: dict[str, Any]
    iterations: int = 0
    nodes: int = 0
    collision_checks: int = 0
    time_s: float = 0.0
    time_to_first_s: float | None = None
    cost_history: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    extra: dict[str, Any] = field(default_factory=dict)
    message: str = ""

    @property
    def length(self) -> float | None:
        """Length of the path in metres, ``None`` without a path."""
        return None if self.path is None else self.path.length()


def plan(
    scene: Scene,
    planner: str = "sat-rrt",
    seed: int = 0,
    budget: float = 1.0,
    stop: str = "first",
    problem: Problem | None = None,
    **params: Any,
) -> PlanResult:
    """Plan a collision-free polyline from ``scene.start`` to ``scene.goal``.

    Parameters
    ----------
    scene : Scene
    planner : str
        Registry name (see :func:`sampling.planners`).
    seed : int
        Seed of the planner's random stream (a
        :class:`sampling.seeding.SeededStream`: the compiled loops' xoshiro256**
        state is SplitMix64 of the seed); the same seed gives the same path.
    budget : float
        Wall-time budget in seconds, > 0.
    stop : {"first", "budget"}
        Return at the first solution, or keep improving (optimal planners)
        until the budget is spent.
    problem : Problem, optional
        A problem already built for ``scene`` by :meth:`Problem.from_scene`;
        reusing one skips rebuilding the collision checker (its build time is
        then not part of ``time_s``).
    **params
        Planner parameters; see ``sampling.planners()[name].params``.

    Returns
    -------
    PlanResult

    Raises
    ------
    BackendUnavailableError
        Unknown planner.
    InvalidParameterError
        Unknown or out-of-range parameter, budget or stop.
    """
    spec = get_planner(planner)
    if not (isinstance(budget, (int, float)) and math.isfinite(budget) and budget > 0):
        raise InvalidParameterError(
            f"budget: must be a finite number of seconds > 0, got {budget!r}"
        )
    if stop not in ("first", "budget"):
        raise InvalidParameterError(f"stop: must be one of ['first', 'budget'], got {stop!r}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidParameterError(f"seed: must be an integer >= 0, got {seed!r}")
    resolved = spec.resolve(params)
    t0 = time.perf_counter()
    if problem is None:
        problem = Problem.from_scene(scene)
    elif problem.scene is not scene:
        raise InvalidParameterError("problem: must be built from the scene passed to plan()")
    if not _seeding.WARMED[0]:
        _seeding.warm()  # compile / load the seeding kernel once, outside any planner clock
    rng = SeededStream(int(seed))  # xoshiro words straight from the seed (sampling.seeding)
    out: PlannerOutput = spec.fn(problem, rng, float(budget), stop, resolved)
    elapsed = time.perf_counter() - t0
    path = None
    status = out.status if type(out.status) is Status else Status(out.status)
    seed = int(seed)
    if status is Status.OK and out.waypoints is not None:
        path = _make_path(
            out.waypoints,
            planner,
            seed,
            {"nodes": out.nodes, "iterations": out.iterations, "time_s": elapsed},
        )
    hist = out.cost_history
    if type(hist) is np.ndarray:  # (a planner may hand over its own fresh (k, 2) array)
        hist_arr = hist
    else:
        hist_arr = np.array(hist, dtype=float).reshape(-1, 2) if hist else np.zeros((0, 2))
    extra = out.extra
    values = {
        "status": status,
        "path": path,
        "planner": planner,
        "seed": seed,
        "params": resolved,
        "iterations": out.iterations,
        "nodes": out.nodes,
        "collision_checks": out.collision_checks,
        "time_s": elapsed,
        "time_to_first_s": out.time_to_first_s,
        "cost_history": hist_arr,
        "extra": extra,
        "message": str(extra.get("message", "")) if "message" in extra else "",
    }
    if not _FAST_PLAN:
        return PlanResult(**values)
    res = object.__new__(PlanResult)
    res.__dict__.update(values)
    return res


# Building the result without the frozen dataclasses' ``__init__`` (issue 9).
# A frozen dataclass assigns each field through ``object.__setattr__``: 8 us
# for PlanResult's 13 fields and about as much for a Path on a loaded machine,
# a third of sampling.plan's fixed cost on an easy query.  These helpers write
# the same attributes straight into the instance ``__dict__`` (the objects stay
# frozen for their users) and fall back to the constructor when a class's
# fields are not the ones expected here.

_PLAN_FIELDS = tuple(f.name for f in fields(PlanResult))
_PATH_FIELDS = ("waypoints", "planner", "seed", "info")
#: ``plan`` writes PlanResult's attributes straight into the instance (its fields as expected).
_FAST_PLAN = _PLAN_FIELDS == (
    "status",
    "path",
    "planner",
    "seed",
    "params",
    "iterations",
    "nodes",
    "collision_checks",
    "time_s",
    "time_to_first_s",
    "cost_history",
    "extra",
    "message",
) and not hasattr(PlanResult, "__slots__")


def _path_fields_ok() -> bool:
    return tuple(f.name for f in fields(Path)) == _PATH_FIELDS and not hasattr(Path, "__slots__")


_FAST_PATH = _path_fields_ok()
_F64 = np.dtype(np.float64)


def _make_path(waypoints: np.ndarray, planner: str, seed: int, info: dict[str, Any]) -> Path:
    """``Path(waypoints, planner, seed, info)``, its validation kept, faster (see above).

    The planner's waypoints are its own fresh array: it becomes the path's
    (read-only) array instead of being copied again, unless it is not a
    float64 array it owns.
    """
    w = waypoints
    if (
        not _FAST_PATH
        or type(w) is not np.ndarray
        or w.dtype is not _F64  # (no dtype conversion: the builtin descriptor, or the slow path)
        or w.base is not None
        or len(shape := w.shape) != 2
        or shape[0] < 1
        or shape[1] not in (2, 3)
    ):
        return Path(waypoints, planner=planner, seed=seed, info=info)
    w.setflags(write=False)
    obj = object.__new__(Path)
    obj.__dict__.update(waypoints=w, planner=planner, seed=seed, info=info)
    return obj
