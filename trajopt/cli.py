"""The ``trajopt`` command.

Every bad input ends with one line on stderr naming the field, its value and
the rule, and exit code 2, without a traceback (``--debug`` shows it).

Exit codes of ``plan`` and ``demo`` follow the run's ``status``
(:func:`_run_exit_code`): 0 for ``ok`` and ``approximate`` (a collision-free
path that breaks only flyability limits), 1 for ``timeout``, ``infeasible``
and ``solver_error`` (no path, or a path whose certificate breaks a safety
limit), 2 for ``invalid_input``.  ``check`` exits 0 only when every limit
holds, else 1.  Every command prints what the certificate says: the limits
certified to hold, then one line per violated or uncertified limit
(:meth:`trajopt.core.verdict.Violation.describe`).
"""

from __future__ import annotations

import sys
from pathlib import Path as FsPath
from typing import Annotated, Any

import typer

from trajopt.core.errors import SceneError, TrajoptError

app = typer.Typer(
    name="trajopt",
    help="Optimisation-centric trajectory toolkit for UAVs.",
    add_completion=False,
    pretty_exceptions_enable=False,
    no_args_is_help=True,
)

_STATE: dict[str, bool] = {"debug": False}
#: ``trajopt demo``: the planner's iteration limit (what ends a run that finds no path: the same
#: outcome on any machine) and its wall-time budget (s), only a cap against a hang.
DEMO_MAX_ITERATIONS = 20_000
DEMO_BUDGET_S = 60.0


@app.callback()
def _root(
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks of errors.")] = False,
) -> None:
    _STATE["debug"] = debug


def _console() -> Any:
    from rich.console import Console

    return Console()


def _load_scene_arg(scene: str) -> Any:
    """A scene argument is a file path or the name of a built-in scene."""
    from trajopt.world.scene import load_scene

    if FsPath(scene).exists() or scene.endswith((".yaml", ".yml", ".json")):
        return load_scene(scene)
    from trajopt.scenes import load_builtin

    return load_builtin(scene)


@app.command("scenes")
def scenes_cmd() -> None:
    """List the built-in scenes (use a name wherever a SCENE file is expected)."""
    from rich.table import Table

    from trajopt.scenes import list_scenes

    table = Table(title="built-in scenes")
    for col in ("name", "dim", "obstacles", "summary"):
        table.add_column(col)
    for info in list_scenes():
        table.add_row(info.name, str(info.dim), str(info.n_obstacles), info.summary)
    _console().print(table)


@app.command("check")
def check_cmd(
    scene: Annotated[str, typer.Argument(help="Scene file (YAML/JSON) or built-in name.")],
    result: Annotated[str, typer.Argument(help="Result file written by `trajopt plan`.")],
) -> None:
    """Certify RESULT against every limit of SCENE; exit 0 only when all hold."""
    from trajopt.results import check_result, read_result

    sc = _load_scene_arg(scene)
    # recomputed from the file's geometry: the certificate stored in the file is not read
    data = read_result(result)
    cert = check_result(sc, data)
    _print_certificate(cert)
    ok = cert.ok
    if data.get("followers") is not None:  # a formation result: every follower, and separation
        from trajopt.results import check_formation

        certs, sep = check_formation(sc, data)
        con = _console()
        for i, c in enumerate(certs):
            con.print(f"follower {i}: certificate {'OK' if c.ok else 'NOT OK'}")
            if not c.ok:
                _print_verdict(con, c)
        con.print(
            f"separation: {sep.verdict} (>= {sep.lower_bound:.6g} m certified, "
            f"{sep.min_distance:.6g} m found, limit {sep.separation})"
        )
        ok = ok and all(c.ok for c in certs) and sep.ok
    raise typer.Exit(0 if ok else 1)


def _run_exit_code(status: str) -> int:
    """Exit code of a run (``plan``, ``demo``) from the result's worst-stage ``status``.

    0 for ``ok`` and ``approximate``; 2 for ``invalid_input``; 1 otherwise
    (``timeout``, ``infeasible``, ``solver_error``).
    """
    if status in ("ok", "approximate"):
        return 0
    return 2 if status == "invalid_input" else 1


def _print_certificate(cert: Any, verdict: bool = True) -> None:
    """The certificate's table, then (``verdict``) its verdict (:func:`_print_verdict`)."""
    from rich.table import Table

    if cert.ok:
        title = "OK"
    elif any(v.certified for v in cert.violation_details):
        title = "VIOLATED"
    else:
        title = "NOT CERTIFIED"
    table = Table(title=f"certificate: {title}")
    for col in ("figure", "value", "limit", "verdict"):
        table.add_column(col)
    for figure, value, limit, judged in cert.summary_rows():
        table.add_row(str(figure), str(value), str(limit), judged)
    con = _console()
    con.print(table)
    if verdict:
        _print_verdict(con, cert)


def _print_verdict(con: Any, cert: Any) -> None:
    """What the certificate says, from its structured verdict.

    One line ``certified: <limits>`` naming every limit of the scene that is
    certified to hold for every point, one line per violation
    (``violated <limit>: ...`` or ``not certified <limit>: ...``), and
    ``not checked: <limits>`` for limits the object has no figure for.
    """
    from rich.markup import escape

    verdicts = cert.verdicts()
    held = [k for k, v in verdicts.items() if v == "ok"]
    con.print(f"[green]certified:[/green] {', '.join(held) if held else 'no limit'}")
    for v in cert.violation_details:
        style = "red" if v.certified else "yellow"
        con.print(f"[{style}]{v.verdict} {v.limit}:[/{style}] {escape(v.detail())}")
    unchecked = [k for k, v in verdicts.items() if v == "not checked"]
    if unchecked:
        con.print(f"not checked: {', '.join(unchecked)}")


def _print_run_verdict(con: Any, result: dict[str, Any]) -> None:
    """Print the failed stages of a run, then its certificate's verdict (or that there is none)."""
    from rich.markup import escape

    from trajopt.certificate import Certificate

    for name, st in result["stages"].items():
        if st.get("status", "ok") != "ok" and name != "certify":
            message = st.get("message") or st.get("reason")
            con.print(f"{name}: {st['status']}" + (f": {escape(message)}" if message else ""))
    if result["certificate"] is None:
        con.print("no certificate: the run stopped before the certify stage")
        return
    _print_verdict(con, Certificate.from_dict(result["certificate"]))


@app.command("plan")
def plan_cmd(
    scene: Annotated[str, typer.Argument(help="Scene file (YAML/JSON) or built-in name.")],
    planner: Annotated[str, typer.Option(help="Planner registry name.")] = "sat-rrt",
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    budget: Annotated[float, typer.Option(help="Time budget in seconds.")] = 1.0,
    stop: Annotated[str, typer.Option(help="first | budget")] = "first",
    smoother: Annotated[
        str, typer.Option(help="bezier | bspline | casadi | osqp | none (the pruned polyline).")
    ] = "osqp",
    param: Annotated[
        list[str] | None, typer.Option("--param", "-p", help="Planner parameter NAME=VALUE.")
    ] = None,
    smooth_param: Annotated[
        list[str] | None,
        typer.Option("--smooth-param", "-s", help="Smoother option NAME=VALUE."),
    ] = None,
    fallback: Annotated[
        bool, typer.Option(help="Fall back to another smoother when an optimiser fails.")
    ] = True,
    out: Annotated[str, typer.Option(help="Result file (spec/result.md).")] = "result.json",
) -> None:
    """Plan, prune, smooth, retime and certify a trajectory; write OUT."""
    from trajopt.pipeline import check_smoother, run
    from trajopt.results import write_result

    sc = _load_scene_arg(scene)
    params = _parse_params(param or [])
    options = _parse_params(smooth_param or [], "--smooth-param")
    check_smoother(smoother, options)
    _writable_target(out, "--out")
    res = run(
        sc,
        planner=planner,
        seed=seed,
        budget=budget,
        stop=stop,
        smoother=smoother,
        params=params,
        smoother_options=options,
        fallback=fallback,
    )
    result = res.to_dict()
    write_result(out, result)
    con = _console()
    st = result["stages"]["plan"]
    con.print(
        f"{result['status']}: planner {planner} seed {seed}, "
        f"{st.get('nodes', 0)} nodes, plan length {st.get('length')}, "
        f"pruned {result['stages'].get('prune', {}).get('length')} m, "
        f"smoother {smoother} -> {out}"
    )
    _print_stages(con, result)
    if res.certificate is not None:
        _print_certificate(res.certificate, verdict=False)
    _print_run_verdict(con, result)
    raise typer.Exit(_run_exit_code(result["status"]))


def _stage_line(name: str, st: dict[str, Any]) -> str:
    """One line per stage: status, time and what matters of it."""
    bits: list[str] = []
    if name == "plan":
        bits = [f"{st.get('nodes')} nodes", f"length {_g(st.get('length'))} m"]
    elif name == "prune":
        bits = [f"{st.get('waypoints')} waypoints", f"length {_g(st.get('length'))} m"]
    elif name == "smooth":
        bits = [str(st.get("method"))]
        if st.get("backend_status"):
            bits.append(f"backend {st['backend_status']}")
        if "iterations" in st:
            bits.append(f"{st['iterations']} iterations")
        if st.get("fallback_from"):
            bits.append(f"fallback from {st['fallback_from']}: {st.get('reason', '')}")
    elif name == "retime":
        bits = [f"duration {_g(st.get('duration_s'))} s"]
        if st.get("backend_status"):
            bits.append(f"backend {st['backend_status']}")
    elif name == "movers":
        action = str(st.get("action"))
        bits = [action]
        if action not in ("none", "clear", "unresolved"):
            how = f"wait {_g(st.get('delay_s'))} s, slow-down x{_g(st.get('scale'))}"
            if st.get("timing", "retimed") != "retimed":
                how += f" of the timing with {st['timing']}"
            bits = [f"{action}: {how}"]
            bits.append(f"duration {_g(st.get('duration_in_s'))} -> {_g(st.get('duration_s'))} s")
        for c in st.get("conflicts", [])[:1]:
            bits.append(
                f"conflict with {c['mover']} in t = [{_g(c['t_start'])}, {_g(c['t_end'])}] s"
            )
    elif name == "certify":
        bits = [f"{st.get('violations')} violations"]
        if st.get("violated"):
            bits.append(", ".join(st["violated"]))
    status = st.get("status", "-")
    return f"  {name:8s}{status:13s}{_g(st.get('time_s')):>10s} s  " + "; ".join(bits)


def _g(x: Any) -> str:
    if isinstance(x, float):
        return f"{x:.4g}"
    return "-" if x is None else str(x)


def _print_stages(con: Any, result: dict[str, Any]) -> None:
    from rich.markup import escape

    for name, st in result["stages"].items():
        con.print(escape(_stage_line(name, st)), highlight=False)


def _parse_params(items: list[str], option: str = "--param") -> dict[str, Any]:
    """``NAME=VALUE`` items; values read as YAML like scene files (YAML 1.2 core schema)."""
    from trajopt.world.scene import parse_yaml

    params: dict[str, Any] = {}
    for item in items:
        k, sep, v = item.partition("=")
        if not sep or not k.strip() or not v.strip():
            raise TrajoptError(f"{option}: must be NAME=VALUE with both parts, got {item!r}")
        try:
            params[k.strip()] = parse_yaml(v)
        except SceneError as exc:
            rule = exc.rule if exc.rule.startswith("leading zeros") else "value is not valid YAML"
            raise TrajoptError(f"{option} {k.strip()}: {rule}, got {v!r}") from None
    return params


def _writable_target(path: str | FsPath, option: str) -> FsPath:
    """Fail fast (before a long run) when ``path`` cannot be written as a file."""
    target = FsPath(path)
    if target.is_dir():
        raise TrajoptError(f"{option}: is a directory, got {str(target)!r}")
    parent = target.parent if str(target.parent) else FsPath(".")
    if not parent.is_dir():
        raise TrajoptError(
            f"{option}: directory {str(parent)!r} does not exist, got {str(target)!r}"
        )
    return target


@app.command("demo")
def demo_cmd(
    out_dir: Annotated[str, typer.Option("--out-dir", help="Where outputs go.")] = "trajopt-out",
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    smoother: Annotated[
        str | None,
        typer.Option(help="Smoother (default: osqp, else the first installed optimiser)."),
    ] = None,
) -> None:
    """Run the whole pipeline on the built-in `demo` scene and write the outputs."""
    import json

    from trajopt.pipeline import (
        DEFAULT_SMOOTHER,
        OPTIMISERS,
        available_smoothers,
        check_smoother,
        run,
    )
    from trajopt.results import atomic_write_text, write_result
    from trajopt.scenes import load_builtin

    sc = load_builtin("demo")
    out = FsPath(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TrajoptError(f"--out-dir: cannot create {out_dir!r}: {exc.strerror or exc}") from None
    con = _console()
    have = available_smoothers()
    smoother = smoother or next(
        (m for m in (DEFAULT_SMOOTHER, *OPTIMISERS, "bspline", "bezier") if m in have), "none"
    )
    con.print(f"scene [bold]{sc.name}[/bold]: {len(sc.obstacles)} obstacles, {sc.dim}D")
    check_smoother(smoother)
    if smoother != DEFAULT_SMOOTHER and DEFAULT_SMOOTHER not in have:
        con.print(f"smoother {DEFAULT_SMOOTHER} is not installed: using {smoother}")
    res = run(  # ended by the iteration limit: the same run on any machine
        sc,
        planner="sat-rrt",
        seed=seed,
        budget=DEMO_BUDGET_S,
        stop="first",
        smoother=smoother,
        params={"max_iterations": DEMO_MAX_ITERATIONS},
    )
    result = res.to_dict()
    write_result(out / "result.json", result)
    atomic_write_text(out / "scene.json", json.dumps(sc.to_dict(), indent=1))
    _print_stages(con, result)
    cert = res.certificate
    if cert is not None:
        _print_certificate(cert)
    con.print(f"status {result['status']}; wrote {out / 'result.json'} and {out / 'scene.json'}")
    con.print(_demo_conclusion(cert, result))
    if cert is not None:
        con.print(f"check it with: trajopt check {out / 'scene.json'} {out / 'result.json'}")
    raise typer.Exit(_run_exit_code(result["status"]))


def _demo_conclusion(cert: Any, result: dict[str, Any]) -> str:
    """One sentence on what the demo's certificate says (never more than it certifies)."""
    from rich.markup import escape

    from trajopt.core.verdict import FLYABILITY

    if cert is None:
        stages = result["stages"].items()
        failed = [f"{k} {v['status']}" for k, v in stages if v.get("status", "ok") != "ok"]
        return f"no path to certify ({', '.join(failed) or result['status']})"
    if cert.ok:
        what = "trajectory" if result.get("trajectory") is not None else "path"
        return f"the {what} is certified: every limit of the scene holds at every point"
    broken = {k: v for k, v in cert.verdicts().items() if v in ("violated", "not certified")}
    unsafe = [f"{k} {v}" for k, v in broken.items() if k not in FLYABILITY]
    if unsafe:
        return escape(
            f"the path is NOT certified safe: {', '.join(unsafe)} "
            f"(status {result['status']}: a fault of the planner or the pruner)"
        )
    rough = ", ".join(f"{k} {v}" for k, v in broken.items())
    return escape(
        f"the path is certified collision-free with the margin (clearance >= "
        f"{cert.clearance_lower_bound:.6g} m, margin {cert.limits['margin']:g} m), but not "
        f"flyable as it is: {rough}"
    )


@app.command("compare")
def compare_cmd(
    scene: Annotated[str, typer.Argument(help="Scene file (YAML/JSON) or built-in name.")],
    seeds: Annotated[int, typer.Option(help="Number of planner seeds (0 .. N-1).")] = 5,
    planner: Annotated[str, typer.Option(help="Planner registry name.")] = "sat-rrt",
    budget: Annotated[float, typer.Option(help="Planner time budget per seed (s).")] = 1.0,
    smoother: Annotated[
        list[str] | None,
        typer.Option(
            "--smoother", help="Smoothers to compare (repeatable; default: all installed)."
        ),
    ] = None,
    param: Annotated[
        list[str] | None, typer.Option("--param", "-p", help="Planner parameter NAME=VALUE.")
    ] = None,
    json_out: Annotated[
        str | None, typer.Option("--json", help="Also write every run and the medians (JSON).")
    ] = None,
) -> None:
    """Heuristic versus optimised smoothers on the same planned paths: one table, medians over seeds."""
    import json

    from trajopt.bench.compare import compare, format_table
    from trajopt.results import atomic_write_text, to_jsonable

    if seeds < 1:
        raise TrajoptError(f"--seeds: must be an integer >= 1, got {seeds}")
    sc = _load_scene_arg(scene)
    params = _parse_params(param or [])
    if json_out:
        _writable_target(json_out, "--json")
    report = compare(
        sc, seeds=seeds, planner=planner, budget=budget, smoothers=smoother, params=params
    )
    print(format_table(report))  # plain text: Markdown rows are not wrapped
    if json_out:
        atomic_write_text(
            json_out, json.dumps(to_jsonable(report), indent=1, allow_nan=False) + "\n"
        )
        print(f"wrote {json_out}")


def _default_formation(sc: Any) -> Any:
    """Two followers behind the leader, left and right, for a scene without a ``formation``.

    Offsets ``[-4 r, +-4 r, 0]`` with ``r = max(vehicle.radius + margin, 1e-3
    of the bounds diagonal)``, separation ``2 r``; the paper's gains.
    """
    import dataclasses

    import numpy as np

    from trajopt.world.scene import Follower, Formation

    diag = float(np.linalg.norm(np.asarray(sc.bounds_max) - np.asarray(sc.bounds_min)))
    r = max(sc.inflation, 1e-3 * diag)
    followers = (Follower([-4 * r, 4 * r, 0.0]), Follower([-4 * r, -4 * r, 0.0]))
    return dataclasses.replace(sc, formation=Formation(followers=followers, separation=2 * r))


def _cruise_leader(sc: Any, result: dict[str, Any]) -> tuple[Any, Any, str] | None:
    """The pipeline's curve retimed with the speed capped at the cruise speed, if it certifies.

    A time-optimal leader flies at ``max_speed``: the followers, held to the
    same limit by their speed polytope, could never close a gap.  The leader
    of a formation therefore flies its curve at ``cruise_speed`` (when the
    scene gives one below ``max_speed``), which leaves the followers the
    headroom ``max_speed - cruise_speed``.  ``None`` when there is no such cap,
    or the slower trajectory does not certify (a mover conflict, say): the
    pipeline's own trajectory is then flown.
    """
    import dataclasses

    from trajopt.certificate import certify
    from trajopt.core.curve import curve_from_dict
    from trajopt.core.status import Status
    from trajopt.timing import retime

    veh = sc.vehicle
    cap = veh.cruise_speed
    if result.get("curve") is None or cap is None or veh.max_speed is None:
        return None
    if cap >= veh.max_speed:
        return None
    timed = retime(curve_from_dict(result["curve"]), dataclasses.replace(veh, max_speed=cap))
    if timed.status is not Status.OK or timed.sampled is None:
        return None
    cert = certify(timed.sampled, sc)
    if not cert.ok:
        return None
    return timed.sampled, cert, f"pipeline curve retimed at the cruise speed {cap:g} m/s"


def _formation_leader(
    sc: Any, planner: str, smoother: str, seed: int, budget: float, dt: float
) -> tuple[dict[str, Any], Any, Any, str]:
    """The leader: the pipeline's retimed trajectory when it has one, else a stop-gap.

    Until the pipeline retimes (``trajopt.retime``), the leader is the
    pipeline's pruned polyline planned with an extra margin, its corners
    filleted with radius ``1.25 min_turn_radius`` and flown at the cruise
    speed (:func:`trajopt.formation.leader.fillet_trajectory`); the extra
    margin starts at the deepest corner cut and doubles until the leader's
    certificate holds (at most three plans).  Returns the pipeline result,
    the leader trajectory, its certificate and a note on how it was made.
    """
    import dataclasses

    import numpy as np

    from trajopt.certificate import certify
    from trajopt.core.trajectory import SampledTrajectory
    from trajopt.formation.leader import fillet_trajectory, max_corner_cut
    from trajopt.pipeline import run_pipeline

    result = run_pipeline(sc, planner=planner, seed=seed, budget=budget, smoother=smoother)
    if result.get("trajectory") is not None:
        lead = SampledTrajectory.from_dict(result["trajectory"])
        cert = certify(lead, sc)
        slow = _cruise_leader(sc, result)
        if slow is not None:
            return result, slow[0], slow[1], slow[2]
        return result, lead, cert, "pipeline trajectory"
    veh = sc.vehicle
    radius = 1.25 * (veh.min_turn_radius or 0.0) or 0.05 * float(
        np.linalg.norm(np.asarray(sc.bounds_max) - np.asarray(sc.bounds_min))
    )
    speed = veh.cruise_speed or (0.8 * veh.max_speed if veh.max_speed else 1.0)
    extra = 0.0
    best: tuple[dict[str, Any], Any, Any, str] | None = None
    for _attempt in range(3):
        if not result["waypoints"] or len(result["waypoints"]) < 2:
            break
        w = np.asarray(result["waypoints"], float)
        lead = fillet_trajectory(w, radius, speed, dt)
        cert = certify(lead, sc)
        note = (
            f"stop-gap leader: pruned polyline planned with margin + {extra:.6g} m, corners "
            f"filleted (radius {radius:.6g} m), flown at {speed:.6g} m/s"
        )
        best = (result, lead, cert, note)
        if cert.ok:
            break
        extra = max(2.0 * extra, max_corner_cut(w, radius), 1e-3)
        result = run_pipeline(
            dataclasses.replace(sc, margin=sc.margin + extra),
            planner=planner,
            seed=seed,
            budget=budget,
            smoother=smoother,
        )
        result["scene"] = sc.name
    if best is None:
        return result, None, None, "no leader path"
    return best


@app.command("formation")
def formation_cmd(
    scene: Annotated[str, typer.Argument(help="Scene file (YAML/JSON) or built-in name.")],
    planner: Annotated[str, typer.Option(help="Planner of the leader.")] = "improved-rrt-star",
    smoother: Annotated[str, typer.Option(help="Smoother of the leader.")] = "osqp",
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    budget: Annotated[float, typer.Option(help="Planner time budget, s.")] = 5.0,
    dt: Annotated[
        float | None,
        typer.Option(
            help="Control step of the followers, s [default: min(0.5, (R + margin) / 2v)]."
        ),
    ] = None,
    solver: Annotated[str, typer.Option(help="QP solver (osqp or a qpsolvers name).")] = "osqp",
    out: Annotated[str, typer.Option(help="Result file.")] = "formation.json",
) -> None:
    """Plan the leader, fly the followers with the APF-guided QP, write OUT."""
    from trajopt.core.status import Status
    from trajopt.core.verdict import certificate_status
    from trajopt.formation import fly_formation
    from trajopt.results import write_result

    sc = _load_scene_arg(scene)
    if sc.dim != 3:
        raise TrajoptError(f"scene: the formation needs a 3D scene, got {sc.dim}D")
    con = _console()
    if sc.formation is None:
        sc = _default_formation(sc)
        con.print("scene has no formation block: flying the default formation (2 followers)")
    _writable_target(out, "--out")
    result, lead, lead_cert, note = _formation_leader(
        sc, planner, smoother, seed, budget, dt or 0.5
    )
    con.print(f"leader: {note}")
    if lead is None:
        write_result(out, result)
        con.print(f"{result['status']}: no leader path -> {out}")
        raise typer.Exit(_run_exit_code(result["status"]))
    fr = fly_formation(lead, sc, dt=dt, solver=solver)
    result["curve"] = None
    result["trajectory"] = lead.to_dict()
    result["samples"] = lead.position.tolist()
    result["certificate"] = lead_cert.to_dict()
    result["stages"]["leader"] = {"time_s": 0.0, "source": note, "certified": lead_cert.ok}
    result["stages"]["certify"] = {  # the leader that is flown, not the planner's polyline
        "status": certificate_status(lead_cert.violation_details).value,
        "time_s": 0.0,
        "violations": len(lead_cert.violation_details),
    }
    result["stages"]["formation"] = fr.to_dict()

    statuses = [certificate_status(lead_cert.violation_details), fr.status]
    statuses += [st["status"] for st in result["stages"].values() if "status" in st]
    result["status"] = Status.worst(*statuses).value
    result["followers"] = [tr.to_dict() for tr in fr.followers]
    result["formation"] = {
        "followers": [tr.offset.tolist() for tr in fr.followers],
        "separation": None if sc.formation is None else sc.formation.separation,
    }
    write_result(out, result)
    m = fr.metrics
    con.print(
        f"{result['status']}: {len(fr.followers)} followers, {m['steps']} QP steps "
        f"(slack {m['slack_steps']}, repaired {m['repaired_steps']}, fallback "
        f"{m['fallback_steps']}), median solve {1e3 * m['solve_time_median_s']:.3f} ms -> {out}"
    )
    con.print(
        f"min distance to threats: before APF {m['min_distance_before']:.1f} m, after "
        f"{m['min_distance_after']:.1f} m; formation RMS error {m['formation_rms_error']:.1f} m; "
        f"min separation {m['min_separation']:.1f} m"
    )
    cap = m.get("follower_speed_cap")
    if cap is not None and m["leader_max_speed"] > cap:
        con.print(
            f"warning: the leader flies at up to {m['leader_max_speed']:.1f} m/s, faster than "
            f"the followers' speed polytope allows ({cap:.1f} m/s): they fall behind"
        )
    con.print(f"leader certificate: {'ok' if lead_cert.ok else 'NOT ok'}")
    for i, tr in enumerate(fr.followers):
        c = tr.certificate
        verdict = (
            "ok" if c is not None and c.ok else "NOT ok: " + "; ".join(c.violations if c else [])
        )
        con.print(f"follower {i}: certificate {verdict}")
    if fr.separation is not None:
        con.print(
            f"separation: {fr.separation.verdict} (>= {fr.separation.lower_bound:.6g} m "
            f"certified, {fr.separation.min_distance:.6g} m found)"
        )
    raise typer.Exit(_run_exit_code(result["status"]))


@app.command("bench")
def bench_cmd(
    suite: Annotated[str, typer.Argument(help="Benchmark suite (collision, ...).")],
    quick: Annotated[bool, typer.Option(help="Smaller sizes, for a smoke test.")] = False,
    out: Annotated[str | None, typer.Option(help="Also write the table (Markdown) here.")] = None,
) -> None:
    """Run a benchmark suite; prints ratios against peers measured in the same run."""
    from trajopt.bench import run_suite

    if out:
        _writable_target(out, "--out")
    text = run_suite(suite, quick=quick)
    if out:
        from trajopt.results import atomic_write_text

        atomic_write_text(out, text)


def _usage_error_types() -> tuple[type[BaseException], ...]:
    """Usage-error classes of click and of the click copy typer may vendor.

    The real ``click`` is imported only when typer does not vendor its own
    copy or something already imported it (typer >= 0.29 raises the vendored
    class; importing ``click`` only to name its class cost ~15 ms a process).
    """
    types: list[type[BaseException]] = []
    try:
        from typer._click.exceptions import UsageError as VendoredUsageError

        types.append(VendoredUsageError)
    except ImportError:  # pragma: no cover - typer without a vendored click
        pass
    if not types or "click" in sys.modules:
        import click

        types.append(click.UsageError)
    return tuple(types)


def _one_line(text: str) -> str:
    return " ".join(text.split())


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point; returns the exit code.

    0 success, 1 a planning failure or a violated certificate, 2 bad input
    (one line on stderr, no traceback unless ``--debug``).
    """
    args = sys.argv[1:] if argv is None else argv
    _STATE["debug"] = "--debug" in args
    usage_errors = _usage_error_types()
    try:
        rc = app(args=args, standalone_mode=False)
    except typer.Exit as exc:
        return int(exc.exit_code)
    except usage_errors as exc:
        if _STATE["debug"]:
            raise
        message = _one_line(exc.format_message())  # type: ignore[attr-defined]
        if message:  # empty when no arguments were given and help was shown
            print(f"trajopt: {message}", file=sys.stderr)
        return 2
    except TrajoptError as exc:
        if _STATE["debug"]:
            raise
        print(f"trajopt: {_one_line(str(exc)) or type(exc).__name__}", file=sys.stderr)
        return 2
    except OSError as exc:
        if _STATE["debug"]:
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"trajopt: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except RecursionError:
        # a last guard: the readers refuse deep documents themselves (trajopt.core.nesting)
        if _STATE["debug"]:
            raise
        print(
            "trajopt: input nested too deeply to process (maximum recursion depth exceeded)",
            file=sys.stderr,
        )
        return 2
    except (KeyboardInterrupt, typer.Abort):
        print("trajopt: interrupted", file=sys.stderr)
        return 130
    return int(rc) if isinstance(rc, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
