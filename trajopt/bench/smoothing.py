"""``trajopt bench smoothing``: trajopt's smoothers + retiming against Drake's KTO, same paths.

For every scene (the built-ins by default; their static part: KTO has no
time axis, so movers are removed on both sides and the table says how many)
and seeds ``0 .. N-1`` (``N = 20``; quick: 2 seeds on 2 scenes):

1. **Route**: ``sampling.plan(scene, "sat-rrt", seed, budget=2 s)`` and
   ``sampling.prune`` -- the pruned polyline every method starts from.  It is
   recorded, so a resumed suite (and every method) uses the very same path.
2. **Ours**, for each installed smoother (``bezier``, ``bspline``,
   ``casadi``, ``osqp``; whatever the registry finds): ``trajopt.smooth(path,
   scene, method)`` then ``trajopt.retime(curve, scene.vehicle)`` (rest to
   rest).  Time per path = the smoother's backend function called directly
   (as ``trajopt.smooth`` calls it, without the wrapper's certification) +
   the ``trajopt.retime`` call, process CPU and wall.  Before the first recorded run of a method on a scene one
   unrecorded warm-up call is made (JIT compilation, CasADi's symbolic build
   are one-off costs; the issue's casadi guide is "with a cached build").
3. **Peer**: Drake's ``KinematicTrajectoryOptimization`` on the same pruned
   path and limits (:mod:`trajopt.bench.drake_peer`; the configuration is in
   ``trajopt/bench/_drake_child.py``).  Time per path = process CPU and wall
   time of ``Solve`` alone (the program's build and the plant, built once per scene,
   excluded: the most generous reading for the peer).  ``is_success`` is
   checked: a failed solve is a failure whatever it returned.
4. **Judge**: trajopt's own certificate, the same call for both sides:
   :func:`trajopt.certify` of a
   :class:`~trajopt.core.trajectory.SampledTrajectory` -- ours from the
   retimed trajectory, the peer's rebuilt from its spline (positions,
   velocities, accelerations at every knot and between them:
   :meth:`~trajopt.bench.drake_peer.PeerSolution.trajectory`).  ``ok`` =
   every limit of the scene holds (clearance, bounds, altitude, pitch,
   curvature, heading, speed, acceleration); ``safe`` = no clearance,
   bounds or altitude violation.  Without ``trajopt.timing`` (not merged
   yet) our curve itself is certified and durations are not compared.

Figures per scene: median time per path of each method, the ratio median
KTO / median ours (> 1: ours faster; the speed targets use CPU time, the
machine being shared, with the wall ratio beside it), ok counts (ours vs KTO), and on the
seeds where both succeeded *on the same route* the median ratios of
duration and length ours / KTO.  Same route: the discrete Hausdorff
distance of the two curves (65 samples each) is at most
``max(5 (R + margin), 5 % of |goal - start|)``.

Targets (issue 7): ``osqp`` + retime >= 10x faster than KTO, ``casadi`` +
retime >= 3x; ``osqp`` and ``casadi`` ok on >= 19 of 20 seeds per scene;
duration <= KTO + 3 % and length <= KTO + 1 % (median over same-route
pairs).  Each is printed met / missed / not measured.

Records: one JSON line per run in ``./trajopt-out/bench/smoothing[-quick].jsonl``
(:class:`~trajopt.bench.records.RunLog`), keyed by the scene's fingerprint,
the seed, the route's hash, and a fingerprint of the code (ours: smoothing,
timing, core, certificate; the peer: its script, Drake's version and its
options), so an interrupted suite resumes and stale figures are never
recalled.

Without ``.venv-drake`` the suite runs our side and prints one line saying
how to create the peer's environment (``make drake-env``).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path as FsPath
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.bench.drake_peer import DrakePeer, PeerOptions, PeerSolution
from trajopt.bench.records import RunLog, default_path
from trajopt.core.errors import BackendUnavailableError, TrajoptError

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.world.scene import Scene

SUITE = "smoothing"

#: Every built-in scene, in the catalogue's order.
ALL_SCENES = (
    "demo",
    "paper000-env1",
    "paper000-env2",
    "paper000-env3",
    "paper001-2d-simple",
    "paper001-2d-complex",
    "paper001-3d-simple",
    "paper001-3d-corridor",
)

#: Speed targets: median KTO time / median (smoother + retime) time.
SPEED_TARGETS = {"osqp": 10.0, "casadi": 3.0}
#: Methods held to the ok-count and quality targets.
TARGET_METHODS = ("osqp", "casadi")
#: ok on at least this fraction of the seeds (19 of 20).
OK_FRACTION = 19 / 20
#: Duration and length at most KTO's times these (median over same-route pairs).
DURATION_TARGET = 1.03
LENGTH_TARGET = 1.01
#: Limits whose violation makes a curve unsafe (the rest are flyability limits).
SAFETY_LIMITS = frozenset({"min_clearance", "clearance", "bounds", "altitude", "start", "goal"})
#: Version of what a record of our side holds and how it is measured; part of
#: :func:`code_fingerprint` (bump it when :func:`ours_record` changes; the table's
#: code can change without invalidating records).
RECORD_VERSION = 2
#: Samples of each curve kept in its record (route comparison).
ROUTE_SAMPLES = 65


@dataclass(frozen=True)
class Settings:
    """What one suite run measures (defaults: the full suite).

    Attributes
    ----------
    scenes : tuple of str
        Built-in scene names.
    seeds : int
        Seeds ``0 .. seeds - 1`` per scene.
    planner : str
        Planner of the routes (``sampling.plan``).
    plan_budget : float
        Its budget (s), ``stop="first"``.
    methods : tuple of str or None
        Smoothers to measure; ``None``: every installed one.
    kto : PeerOptions
        The peer's configuration.
    peer : bool
        Run the peer (when ``.venv-drake`` exists).
    peer_timeout : float
        Seconds per KTO solve before the child is restarted (a timeout counts
        as a failure).
    route_tolerance : float
        Same route when the Hausdorff distance is at most
        ``max(5 (R + margin), route_tolerance |goal - start|)``.
    warmup : bool
        One unrecorded call per method and scene before the recorded ones.
    """

    scenes: tuple[str, ...] = ALL_SCENES
    seeds: int = 20
    planner: str = "sat-rrt"
    plan_budget: float = 2.0
    methods: tuple[str, ...] | None = None
    kto: PeerOptions = field(default_factory=PeerOptions)
    peer: bool = True
    peer_timeout: float = 300.0
    route_tolerance: float = 0.05
    warmup: bool = True

    @classmethod
    def quick(cls) -> Settings:
        """The ``--quick`` sizes: 2 seeds on ``demo`` and ``paper001-2d-simple``."""
        return cls(scenes=("demo", "paper001-2d-simple"), seeds=2)


# --------------------------------------------------------------------------- #
# Fingerprints and keys
# --------------------------------------------------------------------------- #


def _hash_files(files: Sequence[FsPath], extra: str = "") -> str:
    """Hash of the files' syntax trees (comments and layout do not count) and ``extra``."""
    import ast

    h = hashlib.sha1()
    for f in files:
        h.update(f.name.encode())
        try:
            h.update(ast.dump(ast.parse(f.read_text(encoding="utf-8"))).encode())
        except (SyntaxError, UnicodeDecodeError):
            h.update(f.read_bytes())
    h.update(extra.encode())
    return h.hexdigest()[:8]


def _module_file(name: str) -> FsPath | None:
    """The source file of the trajopt module ``name`` (package ``__init__`` or module)."""
    root = FsPath(__file__).resolve().parents[2]
    base = root.joinpath(*name.split("."))
    for cand in (base.with_suffix(".py"), base / "__init__.py"):
        if cand.exists():
            return cand
    return None


def _trajopt_imports(path: FsPath) -> set[str]:
    """Names of the trajopt modules ``path`` imports anywhere (functions included)."""
    import ast

    out: set[str] = set()
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"))
    except (SyntaxError, UnicodeDecodeError):
        return out
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("trajopt")}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("trajopt"):
            mod = node.module or ""
            out.add(mod)
            out |= {f"{mod}.{a.name}" for a in node.names}  # submodules imported by name
    return out


def method_files(method: str) -> list[FsPath]:
    """Every trajopt source a run of ``method`` depends on, by static import closure.

    Roots: the method's backend module, :func:`trajopt.smooth`'s module,
    :mod:`trajopt.timing` and the certificate; every ``trajopt.*`` import
    found in them (inside functions too) is followed.  So a change in
    another smoother's module does not invalidate this method's records.
    """
    from trajopt.smoothing.registry import SMOOTHERS

    roots = ["trajopt.smoothing.api", "trajopt.timing", "trajopt.certificate"]
    spec = SMOOTHERS.get(method)
    if spec is not None:
        roots.append(spec.module)
    seen: dict[str, FsPath] = {}
    todo = list(roots)
    while todo:
        name = todo.pop()
        f = _module_file(name)
        if f is None or str(f) in {str(v) for v in seen.values()}:
            continue
        seen[name] = f
        todo += sorted(_trajopt_imports(f))
    return sorted(set(seen.values()))


@functools.cache
def method_fingerprint(method: str) -> str:
    """Hash of the code one method's records depend on (:func:`method_files`, RECORD_VERSION)."""
    return _hash_files(method_files(method), f"record-version={RECORD_VERSION}|{method}")


@functools.cache
def code_fingerprint() -> str:
    """Hash of our side's code: smoothing, timing, core, world, the certificate, :data:`RECORD_VERSION`."""
    root = FsPath(__file__).resolve().parents[1]
    files = [root / "certificate.py", root / "figure_bounds.py"]
    for sub in ("smoothing", "timing", "core", "world"):
        files += sorted((root / sub).glob("*.py"))
    return _hash_files(files, f"record-version={RECORD_VERSION}")


def peer_fingerprint(options: PeerOptions, drake_version: str) -> str:
    """Hash of the peer: its script, Drake's version and the options."""
    from trajopt.bench.drake_peer import CHILD

    return _hash_files(
        [CHILD], drake_version + json.dumps(options.to_dict(), sort_keys=True, default=str)
    )


def scene_fingerprint(scene: Scene) -> str:
    """First 10 hex digits of the SHA-1 of the scene's canonical JSON."""
    text = json.dumps(scene.to_dict(), sort_keys=True)
    return hashlib.sha1(text.encode("utf-8")).hexdigest()[:10]


def route_hash(path: Any) -> str:
    """First 10 hex digits of the SHA-1 of a route's waypoints (rounded to 1e-9 m)."""
    pts = np.round(np.asarray(path, dtype=float), 9)
    return hashlib.sha1(json.dumps(pts.tolist()).encode()).hexdigest()[:10]


# --------------------------------------------------------------------------- #
# Scenes and routes
# --------------------------------------------------------------------------- #


@dataclass
class Bench:
    """One scene under test: its static part, label and fingerprint."""

    scene: Scene
    label: str
    movers: int = 0
    fp: str = ""
    _problem: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.fp = scene_fingerprint(self.scene)

    @property
    def problem(self) -> Any:
        """The sampling problem (its collision checker built once)."""
        if self._problem is None:
            import sampling

            self._problem = sampling.Problem.from_scene(self.scene)
        return self._problem

    @property
    def clearance(self) -> float:
        """``R + margin`` (m)."""
        return float(self.scene.vehicle.radius + self.scene.margin)


def load_bench(name: str) -> Bench:
    """The built-in scene ``name``, its static part.

    Raises
    ------
    TrajoptError
        The scene does not load (nothing is substituted for it).
    """
    from trajopt.bench.vs_ompl import static_part
    from trajopt.scenes import load_builtin

    try:
        scene = load_builtin(name)
    except (LookupError, ValueError, OSError) as exc:
        raise TrajoptError(
            f"bench {SUITE}: built-in scene {name!r} failed to load: " + " ".join(str(exc).split())
        ) from None
    static, movers = static_part(scene)
    return Bench(static, name, movers)


def route_record(bench: Bench, planner: str, seed: int, budget: float) -> dict[str, Any]:
    """Plan and prune once: the record with the pruned path (or why there is none)."""
    import sampling

    res = sampling.plan(
        bench.scene, planner, seed=seed, budget=budget, stop="first", problem=bench.problem
    )
    rec: dict[str, Any] = {
        "kind": "route",
        "scene": bench.label,
        "planner": planner,
        "seed": seed,
        "plan_status": str(res.status),
        "plan_time_s": res.time_s,
        "path": None,
    }
    if res.path is None:
        rec["message"] = res.message
        return rec
    try:
        pruned = sampling.prune(
            np.asarray(res.path.waypoints),
            bench.problem.checker,
            speed=bench.problem.speed,
            max_pitch_deg=bench.scene.vehicle.max_pitch_deg,  # as the pipeline prunes
        )
    except TrajoptError as exc:
        rec["message"] = f"prune: {exc}"
        return rec
    rec["path"] = np.asarray(pruned, dtype=float).tolist()
    rec["length"] = float(np.linalg.norm(np.diff(pruned, axis=0), axis=1).sum())
    return rec


# --------------------------------------------------------------------------- #
# Judging
# --------------------------------------------------------------------------- #


def timing_available() -> bool:
    """True when ``trajopt.timing`` (``trajopt.retime``) is importable."""
    import importlib.util

    return importlib.util.find_spec("trajopt.timing") is not None


def _retime() -> Callable[..., Any]:
    """``trajopt.retime`` (from :mod:`trajopt.timing`)."""
    import trajopt

    fn: Callable[..., Any] | None = getattr(trajopt, "retime", None)
    if fn is None:
        import importlib

        fn = importlib.import_module("trajopt.timing").retime
    assert fn is not None
    return fn


def as_sampled(traj: Any) -> Any:
    """A :class:`SampledTrajectory` of a retimed trajectory (itself, when it is one).

    The timing back end's own ``to_sampled()`` when it has one (samples at its
    grid and between, the form it certifies and writes to result files),
    otherwise ``traj.sample(dt)`` with ``dt = duration / 2000``.
    """
    from trajopt.core.trajectory import SampledTrajectory

    if isinstance(traj, SampledTrajectory):
        return traj
    if hasattr(traj, "to_sampled"):
        return traj.to_sampled()
    return traj.sample(float(traj.duration) / 2000.0)


def judge(obj: Any, scene: Scene) -> dict[str, Any]:
    """Certificate figures of ``obj`` (a trajectory or curve) as record fields."""
    from trajopt.certificate import certify

    t0 = time.perf_counter()
    cert = certify(obj, scene)
    limits = []
    for v in cert.violation_details:
        if v.limit not in limits:
            limits.append(v.limit)
    return {
        "ok": bool(cert.ok),
        "safe": not any(lim in SAFETY_LIMITS for lim in limits),
        "violated": limits,
        "violations": list(cert.violations),
        "min_clearance": cert.min_clearance,
        "max_curvature": cert.max_curvature,
        "max_pitch_deg": cert.max_pitch_deg,
        "max_speed": cert.max_speed,
        "max_accel": cert.max_accel,
        "certify_time_s": time.perf_counter() - t0,
    }


def curve_samples(curve: Any, n: int = ROUTE_SAMPLES) -> list[list[float]]:
    """``n`` points of a curve at evenly spaced s (for the route comparison)."""
    return np.asarray(curve(np.linspace(0.0, 1.0, n)), dtype=float).tolist()


def hausdorff(a: Any, b: Any) -> float:
    """Discrete Hausdorff distance of two point sets (m)."""
    pa, pb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def backend_times(method: str, path: np.ndarray, scene: Scene) -> tuple[float, float]:
    """Wall and process-CPU seconds of the smoother's backend alone on ``path`` (no certificate).

    The registered backend function is called directly, exactly as
    :func:`trajopt.smooth` calls it, so the time excludes the wrapper's own
    certification (the peer's time has no certificate either).
    """
    from trajopt.smoothing.problem import SmoothProblem
    from trajopt.smoothing.registry import get_smoother

    spec = get_smoother(method)
    opts = spec.make_options({})
    problem = SmoothProblem.from_path(path, scene)
    fn, _ = spec.load()
    c0, w0 = time.process_time(), time.perf_counter()
    fn(problem, opts)
    return time.perf_counter() - w0, time.process_time() - c0


def ours_record(bench: Bench, method: str, path: np.ndarray) -> dict[str, Any]:
    """Smooth, retime, certify: one run of our side (never raises for a failed stage).

    Times: the backend alone (:func:`backend_times`, wall and CPU) plus the
    retiming (wall and CPU around ``trajopt.retime``); the certified result is
    that of :func:`trajopt.smooth` on the same path (a second, deterministic
    call of the same backend).
    """
    import trajopt

    rec: dict[str, Any] = {"kind": "ours", "method": method, "scene": bench.label}
    wall, cpu = backend_times(method, path, bench.scene)
    rec.update(backend_time_s=wall, backend_cpu_s=cpu, time_s=wall, cpu_s=cpu)
    res = trajopt.smooth(path, bench.scene, method)
    rec.update(
        smooth_status=str(res.status.value),
        smooth_time_s=res.time_s,
        smooth_backend_status=res.backend_status,
        smooth_iterations=res.iterations,
        smooth_violated=list(res.violated),
        smooth_message=res.message,
    )
    if res.curve is None:
        rec.update(ok=False, safe=False, stage="smooth")
        return rec
    rec["length"] = float(res.curve.length())
    rec["route"] = curve_samples(res.curve)
    if not timing_available():
        rec["retime_status"] = "unavailable"
        rec.update(judge(res.curve, bench.scene))
        rec["judged"] = "curve"
        return rec
    c0, w0 = time.process_time(), time.perf_counter()
    timed = _retime()(res.curve, bench.scene.vehicle)
    rwall, rcpu = time.perf_counter() - w0, time.process_time() - c0
    rec.update(
        retime_status=str(getattr(timed.status, "value", timed.status)),
        retime_time_s=float(timed.time_s),
        retime_call_s=rwall,
        retime_cpu_s=rcpu,
        retime_backend_status=str(timed.backend_status),
        retime_message=str(timed.message),
        time_s=wall + rwall,
        cpu_s=cpu + rcpu,
    )
    if timed.trajectory is None:
        rec.update(ok=False, safe=False, stage="retime")
        return rec
    rec["duration"] = float(timed.trajectory.duration)
    rec.update(judge(as_sampled(timed.trajectory), bench.scene))
    rec["judged"] = "trajectory"
    return rec


def peer_record(bench: Bench, sol: PeerSolution) -> dict[str, Any]:
    """The peer's answer judged by our certificate (``ok`` needs ``is_success`` too)."""
    rec: dict[str, Any] = {
        "kind": "kto",
        "scene": bench.label,
        "status": sol.status,
        "is_success": sol.is_success,
        "solution_result": sol.solution_result,
        "solver": sol.solver,
        "solver_info": sol.solver_info,
        "time_s": sol.solve_time_s,
        "cpu_s": sol.solve_cpu_s,
        "build_time_s": sol.build_time_s,
        "plant_time_s": sol.plant_time_s,
        "message": sol.message,
        "ok": False,
        "safe": False,
    }
    if not sol.has_curve:
        return rec
    curve = sol.curve()
    rec.update(
        duration=sol.duration,
        length=float(curve.length()),
        route=curve_samples(curve),
        knots=np.asarray(sol.knots).tolist(),
        control_points=np.asarray(sol.control_points).tolist(),
    )
    verdict = judge(sol.trajectory(), bench.scene)
    verdict["judged"] = "trajectory"
    # A failed solve is a failure, whatever its last iterate looks like; what
    # the certificate says of that iterate is kept apart.
    rec["certificate_ok"] = verdict.pop("ok")
    rec["certificate_safe"] = verdict.pop("safe")
    rec.update(verdict)
    rec["ok"] = bool(sol.is_success and rec["certificate_ok"])
    rec["safe"] = bool(sol.is_success and rec["certificate_safe"])
    return rec


# --------------------------------------------------------------------------- #
# Running
# --------------------------------------------------------------------------- #


@dataclass
class SceneRuns:
    """Every record of one scene: routes by seed, ours by method and seed, the peer's by seed."""

    bench: Bench
    routes: dict[int, dict[str, Any]] = field(default_factory=dict)
    ours: dict[str, dict[int, dict[str, Any]]] = field(default_factory=dict)
    kto: dict[int, dict[str, Any]] = field(default_factory=dict)


class Runner:
    """Runs (or recalls) the records of the suite."""

    def __init__(
        self,
        log: RunLog,
        st: Settings,
        peer_factory: Callable[[], Any] | None,
        progress: Callable[[str], None],
    ) -> None:
        self.log = log
        self.st = st
        self._peer_factory = peer_factory
        self._peer: Any = None
        self.peer_error = ""
        self.peer_info: dict[str, Any] = {}
        self.progress = progress
        self.ran = 0
        self.recalled = 0
        self._warm: set[tuple[str, str]] = set()

    def _get(self, key: str, fn: Callable[[], dict[str, Any]]) -> dict[str, Any]:
        if key in self.log:
            self.recalled += 1
        else:
            self.ran += 1
        return self.log.run(key, fn)

    @property
    def peer(self) -> Any:
        """The peer, started on first use; ``None`` when unavailable (see ``peer_error``)."""
        if self._peer is None and self._peer_factory is not None and not self.peer_error:
            try:
                self._peer = self._peer_factory()
                self.peer_info = dict(getattr(self._peer, "info", {}) or {})
            except (BackendUnavailableError, OSError) as exc:
                self.peer_error = str(exc)
        return self._peer

    def close(self) -> None:
        """Stop the peer."""
        if self._peer is not None:
            self._peer.close()
            self._peer = None

    def scene(self, bench: Bench, methods: Sequence[str]) -> SceneRuns:
        """Every run of one scene."""
        st = self.st
        out = SceneRuns(bench)
        for seed in range(st.seeds):
            key = (
                f"{SUITE}|route|{bench.label}@{bench.fp}|{st.planner}"
                f"|budget={st.plan_budget:g}|seed={seed}"
            )
            out.routes[seed] = self._get(
                key, functools.partial(route_record, bench, st.planner, seed, st.plan_budget)
            )
        for method in methods:
            code = method_fingerprint(method)
            runs: dict[int, dict[str, Any]] = {}
            for seed, route in out.routes.items():
                if route.get("path") is None:
                    continue
                path = np.asarray(route["path"], dtype=float)
                key = (
                    f"{SUITE}|code={code}|{bench.label}@{bench.fp}|{method}"
                    f"|route={route_hash(path)}|seed={seed}"
                )
                if key not in self.log and st.warmup and (bench.label, method) not in self._warm:
                    self._warm.add((bench.label, method))
                    self.progress(f"{bench.label}: warm-up {method}")
                    try:
                        ours_record(bench, method, path)
                    except Exception:  # the recorded run below records the failure
                        pass
                runs[seed] = self._get(key, functools.partial(self._ours, bench, method, path))
            out.ours[method] = runs
        if st.peer and self.peer is not None:
            version = str(self.peer_info.get("drake", "?"))
            pfp = peer_fingerprint(st.kto, version)
            for seed, route in out.routes.items():
                if route.get("path") is None:
                    continue
                path = np.asarray(route["path"], dtype=float)
                key = (
                    f"{SUITE}|kto={pfp}|{bench.label}@{bench.fp}"
                    f"|route={route_hash(path)}|seed={seed}"
                )
                out.kto[seed] = self._get(key, functools.partial(self._kto, bench, path, seed))
        return out

    def _ours(self, bench: Bench, method: str, path: np.ndarray) -> dict[str, Any]:
        self.progress(f"{bench.label}: {method}")
        try:
            return ours_record(bench, method, path)
        except Exception as exc:  # a crash inside a backend is recorded, not fatal to the suite
            return {
                "kind": "ours",
                "method": method,
                "scene": bench.label,
                "ok": False,
                "safe": False,
                "stage": "error",
                "message": f"{type(exc).__name__}: {exc}",
            }

    def _kto(self, bench: Bench, path: np.ndarray, seed: int) -> dict[str, Any]:
        self.progress(f"{bench.label}: KTO seed {seed}")
        sol = self.peer.solve(bench.scene, path, self.st.kto)
        return peer_record(bench, sol)


# --------------------------------------------------------------------------- #
# Table
# --------------------------------------------------------------------------- #


def _median(values: Sequence[float | None]) -> float | None:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return statistics.median(vals) if vals else None


def _ms(v: float | None) -> str:
    if v is None:
        return "-"
    ms = 1e3 * v
    return f"{ms:.0f}" if ms >= 100 else f"{ms:.3g}"


def _ratio(v: float | None, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}g}"


def _top_violations(recs: Sequence[dict[str, Any]], n: int = 3) -> str:
    counts: dict[str, int] = {}
    for r in recs:
        for lim in r.get("violated") or []:
            counts[lim] = counts.get(lim, 0) + 1
        stage = r.get("stage")
        if stage:  # no curve or no trajectory: say which stage stopped, with its status
            status = r.get(f"{stage}_status") or r.get("message", "")[:40]
            name = f"{stage} {status}".strip()
            counts[name] = counts.get(name, 0) + 1
    top = sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))[:n]
    return ", ".join(f"{k} {v}" for k, v in top) or "-"


@dataclass
class MethodSummary:
    """One row of a scene's table."""

    method: str
    n: int
    ok: int
    safe: int
    time_s: float | None
    cpu_s: float | None
    speedup: float | None = None
    cpu_speedup: float | None = None
    solved: int | None = None
    duration_ratio: float | None = None
    length_ratio: float | None = None
    worst_duration_ratio: float | None = None
    worst_length_ratio: float | None = None
    pairs: int = 0
    violations: str = "-"
    extra: str = ""


def summarise(runs: SceneRuns, st: Settings) -> tuple[list[MethodSummary], MethodSummary | None]:
    """Rows of one scene: ours by method, then the peer's (or ``None`` without the peer)."""
    bench = runs.bench
    sg = float(np.linalg.norm(np.subtract(bench.scene.goal, bench.scene.start)))
    tol = max(5.0 * bench.clearance, st.route_tolerance * sg)
    kto = runs.kto
    kto_row = None
    kto_time = None
    if kto:
        recs = list(kto.values())
        kto_time = _median([r.get("time_s") for r in recs])
        solved = sum(1 for r in recs if r.get("is_success"))
        builds = _median([r.get("build_time_s") for r in recs])
        unsafe_failed = sum(
            1 for r in recs if not r.get("is_success") and not r.get("certificate_safe", False)
        )
        kto_row = MethodSummary(
            "KTO (" + (next((r["solver"] for r in recs if r.get("solver")), "?")) + ")",
            len(recs),
            sum(1 for r in recs if r.get("ok")),
            sum(1 for r in recs if r.get("safe")),
            kto_time,
            _median([r.get("cpu_s") for r in recs]),
            violations=_top_violations([r for r in recs if r.get("is_success")]),
            solved=solved,
            extra=f"program build {_ms(builds)} ms"
            + (
                f"; failed solves' last iterates unsafe {unsafe_failed}/{len(recs) - solved}"
                if solved < len(recs)
                else ""
            ),
        )
    rows = []
    for method, by_seed in runs.ours.items():
        recs = list(by_seed.values())
        t = _median([r.get("time_s") for r in recs])
        row = MethodSummary(
            method + ("+retime" if any(r.get("judged") == "trajectory" for r in recs) else ""),
            len(recs),
            sum(1 for r in recs if r.get("ok")),
            sum(1 for r in recs if r.get("safe")),
            t,
            _median([r.get("cpu_s") for r in recs]),
            violations=_top_violations(recs),
        )
        if kto_time is not None and t:
            row.speedup = kto_time / t
        if kto_row is not None and kto_row.cpu_s is not None and row.cpu_s:
            row.cpu_speedup = kto_row.cpu_s / row.cpu_s
        d_ratios, l_ratios = [], []
        for seed, r in by_seed.items():
            k = kto.get(seed)
            if not (
                k and k.get("is_success") and r.get("ok") and r.get("route") and k.get("route")
            ):
                continue
            if hausdorff(r["route"], k["route"]) > tol:
                continue
            if r.get("duration") and k.get("duration"):
                d_ratios.append(r["duration"] / k["duration"])
            if r.get("length") and k.get("length"):
                l_ratios.append(r["length"] / k["length"])
        row.pairs = max(len(d_ratios), len(l_ratios))
        row.duration_ratio = _median(d_ratios)
        row.length_ratio = _median(l_ratios)
        row.worst_duration_ratio = max(d_ratios) if d_ratios else None
        row.worst_length_ratio = max(l_ratios) if l_ratios else None
        rows.append(row)
    return rows, kto_row


COLUMNS = (
    "method",
    "ok",
    "safe",
    "solved",
    "median CPU ms/path",
    "KTO / ours (CPU)",
    "median wall ms/path",
    "KTO / ours (wall)",
    "duration / KTO",
    "length / KTO",
    "violations (count)",
)


def _row_cells(r: MethodSummary, kto: MethodSummary | None) -> list[str]:
    ok = f"{r.ok}/{r.n}" + (f" (KTO {kto.ok}/{kto.n})" if kto is not None and r is not kto else "")
    pair = (
        f" (n={r.pairs}, worst {_ratio(r.worst_duration_ratio, 4)})"
        if r.duration_ratio is not None
        else ""
    )
    lpair = (
        f" (n={r.pairs}, worst {_ratio(r.worst_length_ratio, 4)})"
        if r.length_ratio is not None
        else ""
    )
    return [
        r.method,
        ok,
        f"{r.safe}/{r.n}",
        "-" if r.solved is None else f"{r.solved}/{r.n}",
        _ms(r.cpu_s),
        "1" if r is kto else _ratio(r.cpu_speedup),
        _ms(r.time_s),
        "1" if r is kto else _ratio(r.speedup),
        "1" if r is kto else (_ratio(r.duration_ratio, 4) + pair),
        "1" if r is kto else (_ratio(r.length_ratio, 4) + lpair),
        r.violations + (f"; {r.extra}" if r.extra else ""),
    ]


def targets(
    label: str, rows: Sequence[MethodSummary], kto: MethodSummary | None, seeds: int
) -> list[tuple[str, str, str, str]]:
    """``(target, scene, value, verdict)`` rows for the issue's targets on one scene."""
    out = []
    by = {r.method.split("+")[0]: r for r in rows}
    for m in TARGET_METHODS:
        r = by.get(m)
        if r is None:
            out.append(
                (f"{m}: all targets", label, f"{m} not installed / not on main", "not measured")
            )
            continue
        retimed = r.method.endswith("+retime")
        need = math.ceil(OK_FRACTION * r.n) if r.n else math.ceil(OK_FRACTION * seeds)
        out.append(
            (f"{m} ok >= {need}/{r.n}", label, f"{r.ok}/{r.n}", "met" if r.ok >= need else "missed")
        )
        tgt = SPEED_TARGETS[m]
        name = f"{m}+retime >= {tgt:g}x faster than KTO"
        if kto is None or r.cpu_speedup is None:
            out.append((name, label, "-", "not measured (no peer)"))
        else:
            val = f"{r.cpu_speedup:.3g}x CPU ({_ratio(r.speedup)}x wall)"
            if not retimed:
                out.append((name, label, val + ", smoothing only", "not measured (no retime)"))
            else:
                out.append((name, label, val, "met" if r.cpu_speedup >= tgt else "missed"))
        for what, ratio, lim in (
            ("duration <= KTO + 3 %", r.duration_ratio, DURATION_TARGET),
            ("length <= KTO + 1 %", r.length_ratio, LENGTH_TARGET),
        ):
            if kto is None:
                out.append((f"{m} {what}", label, "-", "not measured (no peer)"))
            elif ratio is None:
                out.append((f"{m} {what}", label, "no same-route pair", "not measured"))
            else:
                out.append(
                    (
                        f"{m} {what}",
                        label,
                        f"{ratio:.4g} (n={r.pairs})",
                        "met" if ratio <= lim else "missed",
                    )
                )
    return out


def render(
    all_runs: Sequence[SceneRuns], st: Settings, header: Sequence[str], notes: Sequence[str]
) -> str:
    """The Markdown report."""
    md = list(header)
    target_rows: list[tuple[str, str, str, str]] = []
    for runs in all_runs:
        b = runs.bench
        rows, kto = summarise(runs, st)
        found = sum(1 for r in runs.routes.values() if r.get("path") is not None)
        movers = f"; static part, {b.movers} movers removed" if b.movers else ""
        md += [
            "",
            f"### {b.label}",
            "",
            f"{found}/{len(runs.routes)} routes ({st.planner}, pruned){movers}; "
            f"clearance R + margin = {b.clearance:g} m.",
            "",
            "| " + " | ".join(COLUMNS) + " |",
            "|" + "---|" * len(COLUMNS),
        ]
        for r in [*rows, *([kto] if kto is not None else [])]:
            md.append("| " + " | ".join(c.replace("|", "/") for c in _row_cells(r, kto)) + " |")
        target_rows += targets(b.label, rows, kto, st.seeds)
    md += ["", "### Targets", "", "| target | scene | value | verdict |", "|---|---|---|---|"]
    md += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in target_rows]
    if notes:
        md += [""] + [f"- {n}" for n in notes]
    return "\n".join(md) + "\n"


def installed_methods() -> list[str]:
    """The smoothers the registry finds installed, in its order."""
    from trajopt.smoothing.registry import available_smoothers

    return available_smoothers()


def run(
    quick: bool = False,
    records: str | os.PathLike[str] | None = None,
    fresh: bool = False,
    settings: Settings | None = None,
    peer_factory: Callable[[], Any] | None = None,
) -> str:
    """Run the suite, print the Markdown report and return it.

    Parameters
    ----------
    quick : bool
        2 seeds on ``demo`` and ``paper001-2d-simple``.
    records : path, optional
        JSON-lines records; default ``./trajopt-out/bench/smoothing[-quick].jsonl``.
    fresh : bool
        Delete the records first.
    settings : Settings, optional
        Overrides ``quick``.
    peer_factory : callable, optional
        Returns the peer (an object with ``solve(scene, path, options) ->
        PeerSolution``, ``close()`` and ``info``); default: :class:`DrakePeer`
        on ``.venv-drake``.
    """
    st = settings or (Settings.quick() if quick else Settings())
    path = FsPath(records) if records is not None else default_path(SUITE, quick)
    log = RunLog(path, fresh=fresh)

    def progress(msg: str) -> None:
        print(f"[bench {SUITE}] {msg}", file=sys.stderr, flush=True)

    factory = peer_factory
    if factory is None and st.peer:
        factory = functools.partial(DrakePeer, timeout=st.peer_timeout)
    runner = Runner(log, st, factory if st.peer else None, progress)
    methods = list(st.methods) if st.methods is not None else installed_methods()
    notes: list[str] = []
    if not methods:
        notes.append(
            "no smoother is installed (trajopt.smoothing has no backend module yet): "
            "only the routes and the peer are measured"
        )
    if not timing_available():
        notes.append(
            "trajopt.timing is not available: our curves are certified without retiming; "
            "no duration, and time per path is smoothing only"
        )
    t_start = time.perf_counter()
    benches = [load_bench(name) for name in st.scenes]  # a scene that fails ends the suite now
    if st.peer and runner.peer is None:
        line = f"Drake peer not available, KTO columns empty: {runner.peer_error}"
        print(line, flush=True)
        notes.append(line)
    all_runs = []
    try:
        for bench in benches:
            all_runs.append(runner.scene(bench, methods))
    finally:
        runner.close()
    if not st.peer:
        notes.append("the peer was switched off (Settings.peer=False): KTO columns empty")
    elapsed = time.perf_counter() - t_start
    info = runner.peer_info
    title = f"trajopt bench {SUITE}" + (" (quick)" if quick and settings is None else "")
    header = [
        f"## {title}",
        "",
        f"Command: `trajopt bench {SUITE}{' --quick' if quick else ''}`; "
        f"date {datetime.now(UTC):%Y-%m-%d %H:%M} UTC; {st.seeds} seeds per scene; "
        f"records `{path}` ({runner.ran} runs measured now, {runner.recalled} recalled); "
        f"{elapsed:.0f} s; code fingerprint {code_fingerprint()}.",
        "",
        f"Environment: Python {platform.python_version()}, {platform.machine()}, "
        f"{os.cpu_count()} CPUs; peer: "
        + (
            f"Drake {info.get('drake')} on Python {info.get('python')} "
            f"(SNOPT {'yes' if info.get('snopt') else 'no'}), {st.kto.num_control_points} "
            f"control points, {st.kto.samples} collision samples, buffer {st.kto.buffer:g}"
            if info
            else "not run"
        )
        + ".",
        "",
        "Time per path: ours = the smoother's backend (called directly, no certificate) + "
        "`trajopt.retime`; KTO = `Solve` alone (program build and plant excluded). Process "
        "CPU time is the primary figure (the machine is shared) and the speed targets are "
        "judged on the ratio of CPU medians; wall medians beside it. duration / length: "
        "median ratio ours / KTO over the seeds where both succeeded on the same route "
        "(n), with the worst.",
    ]
    text = render(all_runs, st, header, notes)
    print(text, flush=True)
    return text
