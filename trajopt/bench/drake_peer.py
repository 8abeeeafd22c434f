"""Drake's KinematicTrajectoryOptimization as the peer of ``trajopt bench smoothing``.

Drake 1.58's wheels need Python >= 3.12, so the peer lives in its own
interpreter: ``make drake-env`` creates ``.venv-drake`` next to the project
(``python3.12 -m venv .venv-drake && .venv-drake/bin/pip install drake
numpy``), and :class:`DrakePeer` starts ``trajopt/bench/_drake_child.py``
there once and speaks JSON lines with it (one request, one response per
line).  The program it solves -- cubic B-spline with 20 control points, cost
duration + length, speed and acceleration norm cones, collision by
``MinimumDistanceLowerBoundConstraint`` at 200 samples with the half-margin
buffer, SNOPT, ``is_success`` checked -- is described in that file's
docstring and in ``docs/benchmarks.md``.

The peer's answer is a curve ``r(s)``, ``s in [0, 1]``, and a duration
``T`` (``t = T s``).  :meth:`PeerSolution.trajectory` rebuilds it as a
:class:`~trajopt.core.trajectory.SampledTrajectory` (positions, velocities
``r'(s) / T`` and accelerations ``r''(s) / T^2`` at the knots and between
them) so that trajopt's own certificate judges it exactly as it judges
ours: the Hermite cubic through samples that include every knot *is* the
spline (a cubic on each span), so nothing is lost in the conversion.

Which interpreter: ``$TRAJOPT_DRAKE_PYTHON`` when set, otherwise
``.venv-drake/bin/python`` in the project root (the directory holding the
``trajopt`` package) or in the current directory, otherwise this
interpreter when it can import pydrake (a project venv moved to 3.12).
"""

from __future__ import annotations

import itertools
import json
import math
import os
import select
import subprocess
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.bench.records import json_safe
from trajopt.core.errors import BackendUnavailableError, InvalidParameterError, TrajoptError

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.core.curve import BSplineCurve
    from trajopt.core.trajectory import SampledTrajectory
    from trajopt.world.scene import Scene

__all__ = [
    "CHILD",
    "INSTALL_HINT",
    "DrakePeer",
    "PeerOptions",
    "PeerSolution",
    "decode_response",
    "drake_python",
    "encode_request",
]

#: The script run in the Drake interpreter.
CHILD = Path(__file__).with_name("_drake_child.py")

#: How to create the peer's interpreter; part of every "Drake missing" message.
INSTALL_HINT = (
    "make drake-env  (= python3.12 -m venv .venv-drake && .venv-drake/bin/pip install drake numpy; "
    "or point TRAJOPT_DRAKE_PYTHON at a Python >= 3.12 with drake installed)"
)

#: Protocol version the parent expects from the child's ``hello``.
PROTOCOL = 1


@dataclass(frozen=True)
class PeerOptions:
    """The peer's configuration (issue 7's, by default).

    Attributes
    ----------
    num_control_points : int
        Control points of the cubic B-spline (20).
    samples : int
        Values of s, evenly spaced in [0, 1], where the collision constraint
        is imposed (200).
    buffer : float
        Extra clearance as a fraction of ``R + margin`` added to the
        collision bound (0.5: the half-margin buffer that verified).
    duration_weight : float or None
        Weight of T in the cost; ``None``: the scene's ``max_speed`` (so T is
        priced in metres, like the length).
    length_weight : float
        Weight of the path length cost (1).
    influence_distance_offset : float or None
        ``MinimumDistanceLowerBoundConstraint``'s influence offset (m);
        ``None``: ``R + margin``.
    solver : {"snopt", "ipopt"}
    rest_to_rest : bool
        Zero velocity at both ends (as trajopt's retiming by default).
    limit_tolerance : float
        Relative shrink of the speed and acceleration limits given to the
        solver (1e-6: SNOPT's feasibility tolerance; without it curves riding
        a limit break it by a few 1e-8 and the certificate rejects them).
    length_unit : float or "auto"
        Metres per solver length unit; ``"auto"``: the bounds' largest extent
        / 100 (SNOPT fails on most km-scale routes in metres, see the child).
    """

    num_control_points: int = 20
    samples: int = 200
    buffer: float = 0.5
    duration_weight: float | None = None
    length_weight: float = 1.0
    influence_distance_offset: float | None = None
    solver: str = "snopt"
    rest_to_rest: bool = True
    limit_tolerance: float = 1e-6
    length_unit: float | str = "auto"

    def __post_init__(self) -> None:
        if int(self.num_control_points) < 5:
            raise InvalidParameterError(
                f"kto.num_control_points: must be >= 5, got {self.num_control_points!r}"
            )
        if int(self.samples) < 2:
            raise InvalidParameterError(f"kto.samples: must be >= 2, got {self.samples!r}")
        if not (math.isfinite(float(self.buffer)) and float(self.buffer) >= 0.0):
            raise InvalidParameterError(f"kto.buffer: must be finite and >= 0, got {self.buffer!r}")
        for name in ("duration_weight", "influence_distance_offset"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(float(v)) and float(v) > 0.0):
                raise InvalidParameterError(f"kto.{name}: must be > 0 or None, got {v!r}")
        if not (math.isfinite(float(self.length_weight)) and float(self.length_weight) >= 0.0):
            raise InvalidParameterError(
                f"kto.length_weight: must be finite and >= 0, got {self.length_weight!r}"
            )
        if not 0.0 <= float(self.limit_tolerance) < 0.1:
            raise InvalidParameterError(
                f"kto.limit_tolerance: must be in [0, 0.1), got {self.limit_tolerance!r}"
            )
        if self.length_unit != "auto" and not (
            isinstance(self.length_unit, (int, float))
            and math.isfinite(float(self.length_unit))
            and float(self.length_unit) > 0.0
        ):
            raise InvalidParameterError(
                f"kto.length_unit: must be > 0 or 'auto', got {self.length_unit!r}"
            )
        if self.solver not in ("snopt", "ipopt"):
            raise InvalidParameterError(
                f"kto.solver: must be 'snopt' or 'ipopt', got {self.solver!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        """The request's ``options`` object."""
        return asdict(self)


@dataclass(frozen=True)
class PeerSolution:
    """The peer's answer to one request.

    Attributes
    ----------
    status : str
        ``"ok"`` (Drake's ``is_success()``), ``"failed"`` (the solver ran and
        did not succeed: its last iterate is in ``control_points``, never to
        be trusted), ``"error"`` (the request failed: ``message`` says why)
        or ``"timeout"`` (no answer in time; the child was restarted).
    is_success : bool
    solution_result : str
        Drake's ``SolutionResult`` (``kSolutionFound``, ``kIterationLimit``...).
    solver : str
        ``SNOPT`` or ``IPOPT``.
    solver_info : int or None
        SNOPT's exit code (1: optimality conditions satisfied).
    solve_time_s, solve_cpu_s : float
        ``Solve`` alone, wall and process CPU (s).
    build_time_s : float
        Building the program (s); ``plant_time_s`` the plant (once per scene).
    duration : float
        T (s).
    degree : int
    knots : numpy.ndarray, shape (m + degree + 1,)
        Normalised knots on [0, 1].
    control_points : numpy.ndarray, shape (m, d)
    cost : float or None
    message : str
    raw : dict
        The whole response.
    """

    status: str
    is_success: bool = False
    solution_result: str = ""
    solver: str = ""
    solver_info: int | None = None
    solve_time_s: float = math.nan
    solve_cpu_s: float = math.nan
    build_time_s: float = math.nan
    plant_time_s: float = 0.0
    duration: float = math.nan
    degree: int = 3
    knots: np.ndarray | None = None
    control_points: np.ndarray | None = None
    cost: float | None = None
    message: str = ""
    raw: dict[str, Any] = field(default_factory=dict)

    @property
    def has_curve(self) -> bool:
        """True when a curve came back (also for a failed solve: its last iterate)."""
        return (
            self.control_points is not None
            and self.knots is not None
            and bool(np.all(np.isfinite(self.control_points)))
            and math.isfinite(self.duration)
            and self.duration > 0.0
        )

    def curve(self) -> BSplineCurve:
        """The geometric curve ``r(s)``, ``s in [0, 1]``.

        Raises
        ------
        TrajoptError
            No (finite) curve in the answer.
        """
        from trajopt.core.curve import BSplineCurve

        if not self.has_curve:
            raise TrajoptError(f"drake peer: no curve in the answer (status {self.status})")
        return BSplineCurve(self.control_points, degree=self.degree, knots=self.knots)

    def trajectory(self, per_span: int = 4) -> SampledTrajectory:
        """The timed curve ``p(t) = r(t / T)`` as samples at every knot and between them.

        Parameters
        ----------
        per_span : int
            Samples per knot span (>= 1); the knots themselves are always
            samples, so the Hermite interpolant equals the spline for any value.

        Returns
        -------
        SampledTrajectory
            ``t = T s``, position ``r(s)``, velocity ``r'(s) / T``, acceleration
            ``r''(s) / T^2``.
        """
        from trajopt.core.trajectory import SampledTrajectory

        curve = self.curve()
        k = np.unique(np.asarray(self.knots, dtype=float))
        u0, u1 = curve.domain
        k = (k[(k >= u0) & (k <= u1)] - u0) / (u1 - u0)
        n = max(int(per_span), 1)
        s = np.unique(np.concatenate([np.linspace(a, b, n + 1) for a, b in itertools.pairwise(k)]))
        s[0], s[-1] = 0.0, 1.0
        big_t = float(self.duration)
        return SampledTrajectory(big_t * s, curve(s), curve(s, 1) / big_t, curve(s, 2) / big_t**2)


def encode_request(
    scene: Scene | dict[str, Any],
    path: Any,
    options: PeerOptions | None = None,
    rid: Any = None,
) -> str:
    """One request line (JSON, ``\\n``-terminated) for the child.

    Parameters
    ----------
    scene : Scene or dict
        A static scene (``spec/scene.md``); a scene with moving obstacles is
        refused (the peer has no time axis).
    path : array_like (n, d) or Path
        The pruned polyline (m).
    options : PeerOptions, optional
    rid : any JSON value
        Request id, echoed back.

    Raises
    ------
    InvalidParameterError
        Moving obstacles, or a path of the wrong shape.
    """
    d = scene if isinstance(scene, dict) else scene.to_dict()
    for i, item in enumerate(d.get("obstacles") or []):
        ((_, p),) = item.items()
        if p.get("velocity") is not None:
            raise InvalidParameterError(
                f"drake peer: obstacles[{i}] moves; pass the static part of the scene"
            )
    pts = np.asarray(getattr(path, "waypoints", path), dtype=float)
    dim = len(d["bounds"]["min"])
    if pts.ndim != 2 or pts.shape[1] != dim or len(pts) < 2 or not np.all(np.isfinite(pts)):
        raise InvalidParameterError(
            f"drake peer: path must be finite with shape (n >= 2, {dim}), got {pts.shape}"
        )
    req = {
        "id": rid,
        "op": "solve",
        "scene": d,
        "path": pts.tolist(),
        "options": (options or PeerOptions()).to_dict(),
    }
    return json.dumps(json_safe(req), allow_nan=False) + "\n"


def decode_response(line: str | dict[str, Any]) -> PeerSolution:
    """A response line (or its dict) as a :class:`PeerSolution`.

    Raises
    ------
    TrajoptError
        Not a JSON object with a ``status``.
    """
    if isinstance(line, dict):
        d = line
    else:
        try:
            d = json.loads(line)
        except json.JSONDecodeError as exc:
            raise TrajoptError(f"drake peer: malformed response {line[:200]!r}: {exc}") from None
    if not isinstance(d, dict) or not isinstance(d.get("status"), str):
        raise TrajoptError(f"drake peer: response without a status: {str(d)[:200]}")

    def num(key: str, default: float = math.nan) -> float:
        v = d.get(key)
        return default if v is None else float(v)

    ctrl = d.get("control_points")
    knots = d.get("knots")
    info = d.get("solver_info")
    return PeerSolution(
        status=d["status"],
        is_success=bool(d.get("is_success", False)),
        solution_result=str(d.get("solution_result", "")),
        solver=str(d.get("solver", "")),
        solver_info=None if info is None else int(info),
        solve_time_s=num("solve_time_s"),
        solve_cpu_s=num("solve_cpu_s"),
        build_time_s=num("build_time_s"),
        plant_time_s=num("plant_time_s", 0.0),
        duration=num("duration"),
        degree=int(d.get("degree", 3)),
        knots=None if knots is None else np.asarray(knots, dtype=float),
        control_points=None
        if ctrl is None
        else np.asarray([[math.nan if v is None else v for v in row] for row in ctrl], float),
        cost=None if d.get("cost") is None else float(d["cost"]),
        message=str(d.get("message", "")),
        raw=d,
    )


def drake_python() -> Path | None:
    """The interpreter of the peer, or ``None`` when there is none (see the module docstring)."""
    env = os.environ.get("TRAJOPT_DRAKE_PYTHON")
    if env:
        return Path(env) if Path(env).exists() else None
    root = Path(__file__).resolve().parents[2]
    for base in (root, Path.cwd()):
        cand = base / ".venv-drake" / "bin" / "python"
        if cand.exists():
            return cand
    import importlib.util
    import sys

    if importlib.util.find_spec("pydrake") is not None:  # a project venv on 3.12 with drake
        return Path(sys.executable)
    return None


class DrakePeer:
    """The child process serving KTO solves; a context manager.

    Parameters
    ----------
    python : path, optional
        The interpreter (default :func:`drake_python`).
    timeout : float
        Seconds to wait for one answer; after that the child is killed and
        restarted and the answer is ``status="timeout"``.

    Raises
    ------
    BackendUnavailableError
        No interpreter, or it cannot import pydrake (the message says how to
        create it: :data:`INSTALL_HINT`).
    """

    def __init__(self, python: str | os.PathLike[str] | None = None, timeout: float = 300.0):
        exe = Path(python) if python is not None else drake_python()
        if exe is None or not exe.exists():
            raise BackendUnavailableError(f"drake peer: no .venv-drake found; {INSTALL_HINT}")
        self.python = exe
        self.timeout = float(timeout)
        self._proc: subprocess.Popen[str] | None = None
        self._stderr: Any = None
        self._rid = 0
        self.info: dict[str, Any] = {}
        self._start()

    def _start(self) -> None:
        self._stderr = tempfile.TemporaryFile(mode="w+")
        self._proc = subprocess.Popen(
            [str(self.python), str(CHILD)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            text=True,
            bufsize=1,
        )
        got = self._ask({"op": "hello"}, timeout=max(self.timeout, 120.0))
        if got.get("status") != "ok":
            self.close()
            raise BackendUnavailableError(
                f"drake peer: {self.python} cannot run the peer "
                f"({got.get('message') or got.get('status')}); {INSTALL_HINT}"
            )
        if got.get("protocol") != PROTOCOL:
            self.close()
            raise BackendUnavailableError(
                f"drake peer: protocol {got.get('protocol')!r}, expected {PROTOCOL}"
            )
        self.info = got

    def _stderr_tail(self) -> str:
        if self._stderr is None:
            return ""
        try:
            self._stderr.seek(0)
            text = self._stderr.read()
        except (OSError, ValueError):
            return ""
        return " ".join(text.strip().splitlines()[-3:])[-400:]

    def _ask(self, request: dict[str, Any], timeout: float | None = None) -> dict[str, Any]:
        proc = self._proc
        if proc is None or proc.stdin is None or proc.stdout is None:
            return {"status": "error", "message": "drake peer: the child is not running"}
        self._rid += 1
        request = {**request, "id": self._rid}
        try:
            proc.stdin.write(json.dumps(json_safe(request), allow_nan=False) + "\n")
            proc.stdin.flush()
            ready, _, _ = select.select([proc.stdout], [], [], timeout or self.timeout)
            line: str | None = proc.stdout.readline() if ready else None
        except (BrokenPipeError, OSError) as exc:
            line = ""
            err = str(exc)
        else:
            err = ""
        if line is None:
            return {"status": "timeout", "message": f"no answer in {timeout or self.timeout:g} s"}
        if not line:
            return {
                "status": "error",
                "message": f"drake peer: the child exited ({err or proc.poll()}): "
                + self._stderr_tail(),
            }
        out: dict[str, Any] = json.loads(line)
        return out

    def solve(
        self, scene: Scene | dict[str, Any], path: Any, options: PeerOptions | None = None
    ) -> PeerSolution:
        """Solve KTO for ``path`` in the static ``scene``; never raises for a failed solve."""
        req = json.loads(encode_request(scene, path, options))
        got = self._ask({k: v for k, v in req.items() if k != "id"})
        if got.get("status") in ("timeout", "error") and (
            self._proc is None or self._proc.poll() is not None or got["status"] == "timeout"
        ):
            self._restart()
        return decode_response(got)

    def _restart(self) -> None:
        self.close()
        try:
            self._start()
        except BackendUnavailableError:
            self._proc = None

    def close(self) -> None:
        """Stop the child (closing its stdin; killed if it does not exit)."""
        proc, self._proc = self._proc, None
        if proc is not None:
            try:
                if proc.stdin is not None:
                    proc.stdin.close()
                proc.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                proc.kill()
                proc.wait()
            if proc.stdout is not None:
                proc.stdout.close()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None

    def __enter__(self) -> DrakePeer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
