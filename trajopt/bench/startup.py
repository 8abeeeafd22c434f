"""``trajopt bench startup``: the first run from an empty numba cache, and every start after it.

Every figure is one ``trajopt`` command (or one ``import``) run in a fresh
subprocess, the way a user runs it, and measured from outside with
:func:`os.wait4`: wall time (from spawn to exit), CPU time (user + system of
that process) and peak resident set (``ru_maxrss``).  Inside the child
(:mod:`trajopt.bench._startup_child`) numba's compile events give the time
spent compiling, and a wrapper of :func:`trajopt.pipeline.run` (which ``run_pipeline`` calls)
gives the cost of its first call above the stages it reports.

Figures (targets of issue 6):

1. ``import trajopt, sampling`` (in the child, interpreter start excluded):
   at most 50 ms.
2. The floor of any numba program here: ``import numba`` and one call of a
   cached one-line function (no target; the RSS and time targets below sit
   on top of it).
3. Cold ``trajopt plan SCENE --planner P`` for each planner, each from its
   own empty ``NUMBA_CACHE_DIR``: at most 15 s wall.
4. Cold ``trajopt demo``: at most 20 s wall.
5. Warm ``trajopt plan SCENE --smoother none`` on built-in scenes (cache
   filled by a first run; median of ``repeats``): at most 1.5 s wall and
   200 MB peak RSS; the first ``run_pipeline`` call at most 0.5 s above its
   stages.
6. Warm ``trajopt plan`` on a generated scene of 2,000 spheres: at most
   300 MB peak RSS.
7. Warm ``trajopt plan SCENE`` with the default smoother (osqp, then
   retime and certify: the whole pipeline) on ``full_scenes``: at most
   2 s wall (issue 7's guide) and 200 MB peak RSS.

The suite never touches the user's numba or hull cache: every run uses a
temporary ``NUMBA_CACHE_DIR`` and ``TRAJOPT_CACHE_DIR`` (removed afterwards).  The machine's load changes wall
times (a shared 2-core machine can double them), CPU times much less; both
are printed.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: Targets of issue 6 (s, s, s, s, MB, MB, s).
COLD_PLAN_S = 15.0
COLD_DEMO_S = 20.0
WARM_PLAN_S = 1.5
WARM_FULL_S = 2.0
FIRST_CALL_S = 0.5
RSS_BUILTIN_MB = 200.0
RSS_MANY_MB = 300.0
IMPORT_S = 0.05

_FLOOR_MODULE = """\
from numba import njit


@njit(cache=True)
def f(x):
    return x + 1.0
"""


@dataclass(frozen=True)
class Settings:
    """What the suite runs (see the module docstring for the figures).

    Attributes
    ----------
    cold_planners : tuple of str
        Planners run once each from an empty cache (on ``cold_scene``);
        empty: no cold runs.
    cold_scene : str
        Built-in scene of the cold runs.
    demo : bool
        Also run ``trajopt demo`` cold and warm.
    warm_scenes : tuple of str
        Built-in scenes of the warm ``trajopt plan`` runs (planner ``sat-rrt``).
    many : int
        Spheres of the generated scene (0: skip figure 6).
    full_scenes : tuple of str
        Built-in scenes of the warm ``trajopt plan`` runs with the default
        smoother, retiming and certificate (figure 7; empty: skip).
    repeats : int
        Runs per warm figure (the median is reported) and of figure 1.
    timeout : float
        Seconds allowed per subprocess.
    isolated : bool
        Warm runs use a cache of their own, filled by a first run (default);
        ``False``: the environment's numba cache (``NUMBA_CACHE_DIR`` or the
        ``__pycache__`` directories), which may already be warm.  Cold runs
        always start from an empty cache of their own.
    extra_env : dict
        Environment variables added to every run.
    """

    cold_planners: tuple[str, ...] = (
        "rrt",
        "goal-rrt",
        "rrt-star",
        "improved-rrt-star",
        "birrt",
        "rrt-connect",
        "sat-rrt",
        "dynamic-rrt",
    )
    cold_scene: str = "paper001-3d-simple"
    demo: bool = True
    warm_scenes: tuple[str, ...] = (
        "demo",
        "paper000-env1",
        "paper001-2d-complex",
        "paper001-3d-simple",
        "paper001-3d-corridor",
    )
    many: int = 2000
    full_scenes: tuple[str, ...] = ("demo", "paper001-3d-simple")
    repeats: int = 3
    timeout: float = 900.0
    isolated: bool = True
    extra_env: dict[str, str] = field(default_factory=dict)


QUICK = Settings(
    cold_planners=("sat-rrt",),
    demo=False,
    warm_scenes=("demo",),
    many=0,
    full_scenes=("demo",),
    repeats=1,
)


@dataclass
class Measured:
    """One subprocess run: outside figures and the child's report."""

    wall_s: float
    cpu_s: float
    rss_mb: float
    rc: int
    report: dict[str, Any]
    stderr: str

    @property
    def compile_s(self) -> float:
        return float(self.report.get("compile_s", float("nan")))

    @property
    def first_call_s(self) -> float:
        """First ``run_pipeline`` call minus its stages (s), ``nan`` if not measured."""
        if "pipeline_s" not in self.report:
            return float("nan")
        return float(self.report["pipeline_s"]) - float(self.report["stages_s"])


def measure(
    args: list[str], env: dict[str, str], cwd: str, timeout: float, report: Path | None = None
) -> Measured:
    """Run ``python ARGS`` in a fresh process; wall, CPU and peak RSS from :func:`os.wait4`."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, *args], cwd=cwd, env=env, stdout=out, stderr=err)
        deadline = t0 + timeout
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() > deadline:
                proc.kill()
                pid, status, usage = os.wait4(proc.pid, 0)
                break
            time.sleep(0.005)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        stderr = err.read().decode(errors="replace")
    rec: dict[str, Any] = {}
    if report is not None and report.exists():
        rec = json.loads(report.read_text())
        report.unlink()
    return Measured(
        wall_s=wall,
        cpu_s=usage.ru_utime + usage.ru_stime,
        rss_mb=usage.ru_maxrss / 1024.0,  # KiB on Linux
        rc=proc.returncode,
        report=rec,
        stderr=stderr,
    )


def sphere_field(n: int, seed: int = 0) -> dict[str, Any]:
    """A ``spec/scene.md`` dict: ``n`` spheres (radius U(0.5, 1.5) m) in a 100 m cube.

    Start ``(2, 2, 2)`` and goal ``(98, 98, 98)``; spheres within 3 m of
    either are dropped (so slightly fewer than ``n`` may remain); vehicle
    radius 0.3 m.
    """
    rng = np.random.default_rng(seed)
    ends = np.array([[2.0, 2.0, 2.0], [98.0, 98.0, 98.0]])
    centers = rng.uniform(0.0, 100.0, size=(n, 3))
    radii = rng.uniform(0.5, 1.5, size=n)
    gap = np.min(np.linalg.norm(centers[:, None, :] - ends[None], axis=2), axis=1) - radii
    keep = gap > 3.0
    return {
        "version": 1,
        "name": f"generated-spheres-{n}",
        "bounds": {"min": [0, 0, 0], "max": [100, 100, 100]},
        "start": ends[0].tolist(),
        "goal": ends[1].tolist(),
        "vehicle": {"radius": 0.3},
        "obstacles": [
            {"sphere": {"center": c.tolist(), "radius": float(r)}}
            for c, r in zip(centers[keep], radii[keep], strict=True)
        ],
    }


class _Runner:
    def __init__(self, st: Settings, work: Path) -> None:
        self.st = st
        self.work = work
        self.report = work / "report.json"
        self.warm_cache = work / "cache-warm"
        self.warm_cache.mkdir()
        self._n = 0

    def env(self, cache: Path) -> dict[str, str]:
        env = dict(os.environ)
        if cache != self.warm_cache or self.st.isolated:
            env["NUMBA_CACHE_DIR"] = str(cache)
            env["TRAJOPT_CACHE_DIR"] = str(cache)  # the hull cache too: a cold run builds them
        env.update(self.st.extra_env)
        return env

    def fresh_cache(self) -> Path:
        self._n += 1
        p = self.work / f"cache-{self._n}"
        p.mkdir()
        return p

    def trajopt(self, args: list[str], cache: Path) -> Measured:
        m = measure(
            ["-m", "trajopt.bench._startup_child", str(self.report), *args],
            self.env(cache),
            str(self.work),
            self.st.timeout,
            self.report,
        )
        if m.rc not in (0, 1):  # 1: a planning failure or a violated certificate
            tail = m.stderr.strip().splitlines()[-1:] or ["(no output)"]
            raise RuntimeError(f"trajopt {' '.join(args)} exited {m.rc}: {tail[0]}")
        return m

    def python(self, code: str, cache: Path) -> Measured:
        return measure(["-c", code], self.env(cache), str(self.work), self.st.timeout)


def _fmt_s(t: float) -> str:
    return "n/a" if not np.isfinite(t) else (f"{t:.2f} s" if t < 10 else f"{t:.1f} s")


def _verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def _median(ms: list[Measured], attr: str) -> float:
    vals = [getattr(m, attr) for m in ms]
    vals = [v for v in vals if np.isfinite(v)]
    return float(statistics.median(vals)) if vals else float("nan")


Row = tuple[str, str, str, str, str, str, str]


def _row(what: str, ms: list[Measured], target: str, ok: bool | None) -> Row:
    return (
        what,
        _fmt_s(_median(ms, "wall_s")),
        _fmt_s(_median(ms, "cpu_s")),
        f"{_median(ms, 'rss_mb'):.0f} MB",
        _fmt_s(_median(ms, "compile_s")),
        target,
        "" if ok is None else _verdict(ok),
    )


def _out_args(work: Path) -> list[str]:
    return ["--out", str(work / "result.json")]


def collect(st: Settings, work: Path, console: Any = None) -> list[Row]:
    """Run every figure of ``st`` in ``work`` (a scratch directory); the table rows."""
    run = _Runner(st, work)
    rows: list[Row] = []

    def note(text: str) -> None:
        if console is not None:
            console.print(f"[dim]{text}[/dim]")

    # 1. import time, measured inside the child (interpreter start excluded)
    code = (
        "import time; t = time.perf_counter(); import trajopt, sampling; "
        "print(time.perf_counter() - t)"
    )
    imports = []
    for _ in range(st.repeats):
        with tempfile.TemporaryFile() as out:
            subprocess.run(
                [sys.executable, "-c", code],
                stdout=out,
                check=True,
                cwd=str(work),
                env=run.env(run.warm_cache),
                timeout=st.timeout,
            )
            out.seek(0)
            imports.append(float(out.read()))
    t_imp = float(statistics.median(imports))
    rows.append(
        (
            "`import trajopt, sampling`",
            f"{t_imp * 1000:.1f} ms",
            "",
            "",
            "",
            "<= 50 ms",
            _verdict(t_imp <= IMPORT_S),
        )
    )

    # 2. the floor of a numba program: import numba + one cached function
    (work / "floor_mod.py").write_text(_FLOOR_MODULE)
    floor_code = "import floor_mod; floor_mod.f(1.0)"
    run.python(floor_code, run.warm_cache)  # compiles and caches it
    floor = [run.python(floor_code, run.warm_cache) for _ in range(st.repeats)]
    rows.append(_row("floor: `import numba` + one cached function", floor, "", None))

    # 3. cold plan, one empty cache per planner
    for planner in st.cold_planners:
        note(f"cold trajopt plan {st.cold_scene} --planner {planner} ...")
        m = run.trajopt(
            ["plan", st.cold_scene, "--planner", planner, *_out_args(work)], run.fresh_cache()
        )
        rows.append(
            _row(
                f"cold `trajopt plan {st.cold_scene} --planner {planner}`",
                [m],
                f"<= {COLD_PLAN_S:g} s",
                m.wall_s <= COLD_PLAN_S,
            )
        )

    # 4. cold demo
    if st.demo:
        note("cold trajopt demo ...")
        m = run.trajopt(["demo", "--out-dir", str(work / "demo-out")], run.fresh_cache())
        rows.append(
            _row("cold `trajopt demo`", [m], f"<= {COLD_DEMO_S:g} s", m.wall_s <= COLD_DEMO_S)
        )

    # 5. warm plan on built-in scenes (sat-rrt), cache filled by a first run
    first_calls: list[Measured] = []
    for scene in st.warm_scenes:
        args = ["plan", scene, "--smoother", "none", *_out_args(work)]
        run.trajopt(args, run.warm_cache)  # fills the cache (not recorded)
        ms = [run.trajopt(args, run.warm_cache) for _ in range(st.repeats)]
        first_calls.extend(ms)
        ok = _median(ms, "wall_s") <= WARM_PLAN_S and _median(ms, "rss_mb") <= RSS_BUILTIN_MB
        rows.append(
            _row(
                f"warm `trajopt plan {scene} --smoother none`",
                ms,
                f"<= {WARM_PLAN_S:g} s, <= {RSS_BUILTIN_MB:g} MB",
                ok,
            )
        )
    if first_calls:
        extra = _median(first_calls, "first_call_s")
        rows.append(
            (
                "first `run_pipeline` call above its stages (warm runs above)",
                _fmt_s(extra),
                "",
                "",
                "",
                f"<= {FIRST_CALL_S:g} s",
                _verdict(extra <= FIRST_CALL_S),
            )
        )
    # 7. the whole pipeline: default smoother, retiming, certificate
    for scene in st.full_scenes:
        args = ["plan", scene, *_out_args(work)]
        run.trajopt(args, run.warm_cache)  # fills the cache (not recorded)
        ms = [run.trajopt(args, run.warm_cache) for _ in range(st.repeats)]
        ok = _median(ms, "wall_s") <= WARM_FULL_S and _median(ms, "rss_mb") <= RSS_BUILTIN_MB
        rows.append(
            _row(
                f"warm `trajopt plan {scene}` (osqp, retime, certify)",
                ms,
                f"<= {WARM_FULL_S:g} s, <= {RSS_BUILTIN_MB:g} MB",
                ok,
            )
        )
    if st.demo:
        args = ["demo", "--out-dir", str(work / "demo-out")]
        run.trajopt(args, run.warm_cache)
        ms = [run.trajopt(args, run.warm_cache) for _ in range(st.repeats)]
        rows.append(
            _row(
                "warm `trajopt demo`",
                ms,
                f"<= {RSS_BUILTIN_MB:g} MB",
                _median(ms, "rss_mb") <= RSS_BUILTIN_MB,
            )
        )

    # 6. a generated scene of many obstacles
    if st.many:
        path = work / f"spheres-{st.many}.json"
        path.write_text(json.dumps(sphere_field(st.many)))
        args = ["plan", str(path), "--smoother", "none", *_out_args(work)]
        run.trajopt(args, run.warm_cache)
        ms = [run.trajopt(args, run.warm_cache) for _ in range(st.repeats)]
        rows.append(
            _row(
                f"warm `trajopt plan` on {st.many:,} spheres",
                ms,
                f"<= {RSS_MANY_MB:g} MB",
                _median(ms, "rss_mb") <= RSS_MANY_MB,
            )
        )
    return rows


HEADER = ("measure", "wall", "CPU", "peak RSS", "numba compile", "target", "verdict")


def run(quick: bool = False, settings: Settings | None = None) -> str:
    """Run the suite, print and return the Markdown report."""
    from rich.console import Console
    from rich.table import Table

    st = settings or (QUICK if quick else Settings())
    con = Console()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="trajopt-bench-startup-") as tmp:
        rows = collect(st, Path(tmp), con)
    elapsed = time.perf_counter() - t0
    title = "trajopt bench startup" + (" (quick)" if quick else "")
    env = (
        f"Python {sys.version.split()[0]}, {os.cpu_count()} CPUs, load average "
        f"{os.getloadavg()[0]:.1f} at the end; {elapsed:.0f} s; medians of {st.repeats} "
        "run(s) for warm figures"
    )
    text = f"## {title}\n\n{env}\n\n"
    text += "| " + " | ".join(HEADER) + " |\n|" + "---|" * len(HEADER) + "\n"
    text += "\n".join("| " + " | ".join(r) + " |" for r in rows) + "\n"
    table = Table(title=title, caption=env)
    for col in HEADER:
        table.add_column(col)
    for r in rows:
        table.add_row(*r)
    con.print(table)
    return text
