"""``trajopt.smooth``: run a registered smoother, then certify what it returned."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from trajopt.core.errors import InvalidParameterError
from trajopt.core.status import Status
from trajopt.core.verdict import certificate_status, limits_of
from trajopt.smoothing.problem import SmoothProblem
from trajopt.smoothing.registry import get_smoother
from trajopt.smoothing.result import BackendOutput, SmoothResult

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.world.scene import Scene

__all__ = ["smooth"]


def smooth(path: Any, scene: Scene, method: str = "osqp", **options: Any) -> SmoothResult:
    """Smooth a collision-free polyline into a curve that keeps the scene's limits for every s.

    Parameters
    ----------
    path : numpy.ndarray (n, d) or Path
        The pruned polyline, from the scene's start to its goal (m).
    scene : Scene
    method : str
        A name of :data:`~trajopt.smoothing.registry.SMOOTHERS`: ``bezier``,
        ``bspline``, ``casadi`` or ``osqp``.
    **options
        The backend's options (its ``*Options`` dataclass); an unknown name
        is an error listing the valid ones.

    Returns
    -------
    SmoothResult
        ``ok`` only when :func:`trajopt.certify` of the returned curve holds:
        the backend's own "solved" is never trusted.  A backend claiming ``ok``
        whose curve breaks a limit gets the certificate's status
        (``approximate`` for flyability limits, ``solver_error`` for safety
        ones) and the violated limits; a backend without a curve keeps its
        status (``infeasible``, ``solver_error``, ``timeout``).

    Raises
    ------
    BackendUnavailableError
        Unknown or not installed smoother.
    InvalidParameterError
        Bad path or options.
    """
    from trajopt.certificate import certify

    spec = get_smoother(method)
    opts = spec.make_options(options)
    problem = SmoothProblem.from_path(path, scene)
    fn, _ = spec.load()
    t0 = time.perf_counter()
    out = fn(problem, opts)
    elapsed = time.perf_counter() - t0
    if not isinstance(out, BackendOutput):
        raise InvalidParameterError(
            f"smoother {method!r}: backend returned {type(out).__name__}, not BackendOutput"
        )
    timings = dict(out.timings)
    cert = None
    status = Status(out.status)
    if out.curve is not None:
        t1 = time.perf_counter()
        cert = out.certificate
        if cert is None:
            cert = certify(out.curve, scene)
        timings["certify"] = time.perf_counter() - t1
        if cert.ok:
            status = Status.OK
        else:
            verdict = certificate_status(cert.violation_details)
            claim = Status.APPROXIMATE if status is Status.OK else status
            status = Status.worst(claim, verdict)
    elif status is Status.OK:
        status = Status.SOLVER_ERROR
    violated = tuple(limits_of(cert.violation_details)) if cert is not None else ()
    message = out.message
    if cert is not None and not cert.ok and not message:
        message = "; ".join(cert.violations)
    return SmoothResult(
        method=method,
        status=status,
        curve=out.curve,
        certificate=cert,
        time_s=elapsed,
        timings=timings,
        iterations=int(out.iterations),
        backend_status=str(out.backend_status),
        message=message,
        violated=violated,
        info=dict(out.info),
    )
