"""The ``trajopt`` command.

Every bad input ends with one line on stderr naming the field, its value and
the rule, and exit code 2, without a traceback (``--debug`` shows it).
Planning failures exit 1; success exits 0.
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
    cert = check_result(sc, read_result(result))
    _print_certificate(cert)
    raise typer.Exit(0 if cert.ok else 1)


def _print_certificate(cert: Any) -> None:
    from rich.table import Table

    table = Table(title=f"certificate: {'OK' if cert.ok else 'VIOLATED'}")
    for col in ("figure", "value", "limit", "verdict"):
        table.add_column(col)
    for figure, value, limit, verdict in cert.summary_rows():
        if verdict == "-" and any(v.startswith(f"{figure}:") for v in cert.violations):
            verdict = "VIOLATED"  # e.g. a speed limit with no trajectory to check it against
        table.add_row(str(figure), str(value), str(limit), verdict)
    con = _console()
    con.print(table)
    for v in cert.violations:
        con.print(f"[red]violation:[/red] {v}")


@app.command("plan")
def plan_cmd(
    scene: Annotated[str, typer.Argument(help="Scene file (YAML/JSON) or built-in name.")],
    planner: Annotated[str, typer.Option(help="Planner registry name.")] = "sat-rrt",
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    budget: Annotated[float, typer.Option(help="Time budget in seconds.")] = 1.0,
    stop: Annotated[str, typer.Option(help="first | budget")] = "first",
    smoother: Annotated[str, typer.Option(help="Smoother backend (none).")] = "none",
    param: Annotated[
        list[str] | None, typer.Option("--param", "-p", help="Planner parameter NAME=VALUE.")
    ] = None,
    out: Annotated[str, typer.Option(help="Result file (spec/result.md).")] = "result.json",
) -> None:
    """Plan, prune (and later smooth and retime) a path; write OUT."""
    from trajopt.pipeline import run_pipeline
    from trajopt.results import write_result

    sc = _load_scene_arg(scene)
    params = _parse_params(param or [])
    _writable_target(out, "--out")
    result = run_pipeline(
        sc, planner=planner, seed=seed, budget=budget, stop=stop, smoother=smoother, params=params
    )
    write_result(out, result)
    con = _console()
    st = result["stages"]["plan"]
    con.print(
        f"{result['status']}: planner {planner} seed {seed}, "
        f"{st.get('nodes', 0)} nodes, plan length {st.get('length')}, "
        f"pruned {result['stages'].get('prune', {}).get('length')} m -> {out}"
    )
    # 0 when a path was planned (the file's status says whether it is certified), 1 otherwise.
    raise typer.Exit(0 if st["status"] == "ok" else 1)


def _parse_params(items: list[str]) -> dict[str, Any]:
    """``NAME=VALUE`` items; values read as YAML like scene files (YAML 1.2 core schema)."""
    from trajopt.world.scene import parse_yaml

    params: dict[str, Any] = {}
    for item in items:
        k, sep, v = item.partition("=")
        if not sep or not k.strip() or not v.strip():
            raise TrajoptError(f"--param: must be NAME=VALUE with both parts, got {item!r}")
        try:
            params[k.strip()] = parse_yaml(v)
        except SceneError as exc:
            rule = exc.rule if exc.rule.startswith("leading zeros") else "value is not valid YAML"
            raise TrajoptError(f"--param {k.strip()}: {rule}, got {v!r}") from None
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
) -> None:
    """Run every stage on the built-in `demo` scene and write the outputs."""
    import json

    from trajopt.pipeline import run_pipeline
    from trajopt.results import write_result
    from trajopt.scenes import load_builtin

    sc = load_builtin("demo")
    out = FsPath(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TrajoptError(f"--out-dir: cannot create {out_dir!r}: {exc.strerror or exc}") from None
    con = _console()
    con.print(f"scene [bold]{sc.name}[/bold]: {len(sc.obstacles)} obstacles, {sc.dim}D")
    result = run_pipeline(  # ended by the iteration limit: the same run on any machine
        sc,
        planner="sat-rrt",
        seed=seed,
        budget=DEMO_BUDGET_S,
        stop="first",
        smoother="none",
        params={"max_iterations": DEMO_MAX_ITERATIONS},
    )
    write_result(out / "result.json", result)
    (out / "scene.json").write_text(json.dumps(sc.to_dict(), indent=1))
    for name, st in result["stages"].items():
        con.print(f"  {name:7s} " + ", ".join(f"{k}={v}" for k, v in st.items()))
    from trajopt.results import check_result

    cert = check_result(sc, result)
    _print_certificate(cert)
    con.print(f"status {result['status']}; wrote {out / 'result.json'} and {out / 'scene.json'}")
    if not cert.ok:
        con.print(
            "the pruned polyline is collision-free but not flyable as it is: its corners break the "
            "turn-radius limit and it has no speed profile yet (smoothing and retiming stages to come)"
        )
    con.print(f"check it with: trajopt check {out / 'scene.json'} {out / 'result.json'}")
    # The demo succeeds when every stage ran; planning failures exit 1.
    raise typer.Exit(0 if result["stages"]["plan"]["status"] == "ok" else 1)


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
    """Usage-error classes of click and of the click copy typer may vendor."""
    import click

    types: list[type[BaseException]] = [click.UsageError]
    try:
        from typer._click.exceptions import UsageError as VendoredUsageError

        types.append(VendoredUsageError)
    except ImportError:  # pragma: no cover - typer without a vendored click
        pass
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
