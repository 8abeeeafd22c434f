"""Child process of ``trajopt bench startup``: one ``trajopt`` command, measured from inside.

Usage::

    python -m trajopt.bench._startup_child REPORT.json ARG...

runs ``trajopt ARG...`` (:func:`trajopt.cli.main`) exactly as the console
script does and writes to ``REPORT.json``:

``rc``
    the command's exit code;
``compile_s``, ``compiles``
    the time spent compiling with numba (the ``"numba:compile"`` events of
    :mod:`numba.core.event`, outermost only, so nested compiles are not
    counted twice; loading from numba's cache is not a compile) and how many
    functions were compiled;
``pipeline_s``, ``stages_s``
    for commands that run the pipeline (``plan``, ``demo``: they call
    :func:`trajopt.pipeline.run`, which :func:`~trajopt.pipeline.run_pipeline`
    wraps): the wall time of its first call and the sum of the ``time_s`` of
    the stages it reports.  The difference is the one-off cost of that
    call: imports, numba cache loads, building the collision checker, result
    assembly.

Wall time, CPU time and peak resident set are measured by the parent
(:func:`os.wait4`), so this module must stay cheap: it imports only
:mod:`numba.core.event` (numba is imported by any command that plans) and
the pipeline module (numpy and trajopt's core types).
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any


def _install_compile_timer(rec: dict[str, Any]) -> None:
    from numba.core import event

    depth = [0]
    start = [0.0]

    class _Timer(event.Listener):  # type: ignore[misc]
        def on_start(self, ev: Any) -> None:
            if depth[0] == 0:
                start[0] = time.perf_counter()
            depth[0] += 1
            rec["compiles"] += 1

        def on_end(self, ev: Any) -> None:
            depth[0] -= 1
            if depth[0] == 0:
                rec["compile_s"] += time.perf_counter() - start[0]

    event.register("numba:compile", _Timer())


def _wrap_pipeline(rec: dict[str, Any]) -> None:
    """Time the first :func:`trajopt.pipeline.run` (the CLI's entry; ``run_pipeline`` calls it)."""
    import trajopt.pipeline as pipeline

    original = pipeline.run

    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        result = original(*args, **kwargs)
        if "pipeline_s" not in rec:  # the first call of the process
            rec["pipeline_s"] = time.perf_counter() - t0
            stages = result.to_dict().get("stages", {})  # after the clock: not counted
            rec["stages_s"] = float(sum(st.get("time_s", 0.0) for st in stages.values()))
        return result

    pipeline.run = timed  # type: ignore[assignment]


def main(argv: list[str]) -> int:
    """Run ``trajopt argv[1:]``, write the report to ``argv[0]``; return the exit code."""
    report, args = argv[0], argv[1:]
    rec: dict[str, Any] = {"compile_s": 0.0, "compiles": 0}
    _install_compile_timer(rec)
    _wrap_pipeline(rec)
    from trajopt.cli import main as cli_main

    rc = cli_main(args)
    rec["rc"] = rc
    with open(report, "w", encoding="utf-8") as fh:
        json.dump(rec, fh)
    return rc


if __name__ == "__main__":  # pragma: no cover - run as a subprocess
    sys.exit(main(sys.argv[1:]))
