"""Reading, writing and checking result files (``spec/result.md``).

- :func:`write_result` writes a result dictionary atomically: the JSON goes to
  a temporary file in the same directory, which then replaces the target
  (``os.replace``), so a reader never sees a partial file and an exception
  leaves the previous file (or none) in place.
- :func:`read_result` parses and validates a file; every problem raises a
  one-line :class:`~trajopt.core.errors.ResultFileError` naming the file,
  the key path and the rule.
- :func:`result_object` picks the best geometric object of a result to
  certify; :func:`check_result` certifies a result against a scene (what
  ``trajopt check SCENE RESULT`` runs).

Non-finite numbers
------------------
JSON has no infinity, yet a certificate can hold one (``min_clearance`` in a
scene without obstacles, ``max_curvature`` of a polyline with a corner).
:func:`write_result` writes strict JSON and encodes a non-finite float as the
string ``"inf"``, ``"-inf"`` or ``"nan"`` (which ``float()`` parses back);
:func:`read_result` decodes those strings to floats in ``certificate`` and in
``stages`` (except their ``status``/``backend_status``).

Rules checked by :func:`read_result`
------------------------------------
Always: every key of ``spec/result.md`` is present (``curve``, ``trajectory``
and ``certificate`` are null when the run did not produce them); ``version`` is 1; ``scene`` and ``planner`` are strings;
``smoother`` a string or null; ``seed`` an integer or null; ``status`` and
every ``stages.<name>.status`` one of :class:`~trajopt.core.status.Status`;
``stages`` an object of objects whose ``time_s`` is a number >= 0.
When not null: ``raw_waypoints``, ``waypoints``, ``samples`` lists of finite
points of one dimension (2 or 3), the same for all (an empty list stands for
"not reached", as a failed run writes it); ``curve`` a valid curve
(:func:`~trajopt.core.curve.curve_from_dict`); ``trajectory`` a valid
:class:`~trajopt.core.trajectory.SampledTrajectory`; ``certificate`` with
``ok`` (bool), the six figures (number, null or an encoded non-finite) and
``violations`` (list of strings); its optional ``violation_details`` (always
written, absent in files of older versions) is a list of one object per
entry of ``violations``, in the same order, each with ``limit`` (one of
:data:`trajopt.core.verdict.LIMITS`), ``value`` and ``bound`` (number, null
or an encoded non-finite), ``where`` (object or null), ``certified`` (bool)
and optionally ``message`` (equal to the matching ``violations`` entry); with
it, ``ok`` is true exactly when the list is empty.
With ``status: "ok"``: ``raw_waypoints``, ``waypoints`` and ``samples`` are
non-empty, ``certificate`` is present and ``certificate.ok`` is true (a
curve is never written uncertified under ``ok``).  ``curve`` and
``trajectory`` may be null: a run without a retiming stage has no
trajectory (``--smoother none`` writes the pruned polyline as a degree-1
B-spline curve).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from pathlib import Path as FilePath
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.certificate import Certificate, certify, combine
from trajopt.core.curve import BSplineCurve, PiecewiseBezier, curve_from_dict
from trajopt.core.errors import ResultFileError, format_value
from trajopt.core.nesting import depth_rule, json_depth_violation
from trajopt.core.status import Status
from trajopt.core.trajectory import SampledTrajectory
from trajopt.core.verdict import LIMITS, Violation

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.world.scene import Scene

__all__ = [
    "CERTIFICATE_KEYS",
    "REQUIRED_KEYS",
    "REQUIRED_WHEN_OK",
    "RESULT_VERSION",
    "atomic_write_text",
    "check_formation",
    "check_result",
    "read_result",
    "result_object",
    "to_jsonable",
    "validate_result",
    "write_result",
]

RESULT_VERSION = 1
#: Keys every result file has, whatever its status.
REQUIRED_KEYS = (
    "version",
    "scene",
    "planner",
    "smoother",
    "seed",
    "status",
    "stages",
    "raw_waypoints",
    "waypoints",
    "curve",
    "samples",
    "trajectory",
    "certificate",
)
#: Keys a result with ``status: "ok"`` must also have (point lists non-empty).
REQUIRED_WHEN_OK = ("raw_waypoints", "waypoints", "samples", "certificate")
#: Keys of the ``certificate`` object.
CERTIFICATE_KEYS = (
    "ok",
    "min_clearance",
    "max_pitch_deg",
    "max_turn_deg",
    "max_curvature",
    "max_speed",
    "max_accel",
    "violations",
)
#: Optional key of ``certificate``: the verdict as values (``Violation.to_dict`` objects).
VIOLATION_DETAILS = "violation_details"
#: Keys every object of ``certificate.violation_details`` has (``message`` is optional).
VIOLATION_KEYS = ("limit", "value", "bound", "where", "certified")
_POINT_KEYS = ("raw_waypoints", "waypoints", "samples")
_NONFINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}
_STRING_STAGE_KEYS = ("status", "backend_status")
#: Strings of ``certificate`` that are never decoded as non-finite numbers.
_STRING_CERTIFICATE_KEYS = ("violations", "limit", "message", "label", "kind", "timing")


# ---------------------------------------------------------------------------------------------
# JSON encoding
# ---------------------------------------------------------------------------------------------
def to_jsonable(value: Any, key: str = "") -> Any:
    """Turn ``value`` into plain JSON types.

    numpy arrays and scalars become lists and Python numbers; objects with a
    ``to_dict()`` (curves, trajectories, certificates) their dictionary;
    tuples lists; non-finite floats the strings ``"inf"``, ``"-inf"``, ``"nan"``.

    Raises
    ------
    ResultFileError
        For a value of another type (``key`` names where it was found).
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)) and not isinstance(value, np.bool_):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, (float, np.floating)):
        x = float(value)
        if math.isfinite(x):
            return x
        return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(value, np.ndarray):
        if value.ndim and (
            value.dtype.kind in "iu" or (value.dtype.kind == "f" and np.isfinite(value).all())
        ):
            return value.tolist()  # plain ints / finite floats already: no per-item pass
        return (
            [to_jsonable(v, key) for v in value.tolist()]
            if value.ndim
            else to_jsonable(value.item(), key)
        )
    if isinstance(value, dict):
        return {str(k): to_jsonable(v, f"{key}.{k}" if key else str(k)) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v, f"{key}[{i}]") for i, v in enumerate(value)]
    to_dict = getattr(value, "to_dict", None)
    if callable(to_dict):
        return to_jsonable(to_dict(), key)
    raise ResultFileError(f"{key or 'result'}: cannot be written as JSON ({type(value).__name__})")


def _decode_nonfinite(obj: dict[str, Any], skip: tuple[str, ...] = ()) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in obj.items():
        if k in skip:
            out[k] = v
        elif isinstance(v, str) and v in _NONFINITE:
            out[k] = _NONFINITE[v]
        elif isinstance(v, dict):
            out[k] = _decode_nonfinite(v, skip)
        elif isinstance(v, list):  # lists of objects (violation_details); other items as they are
            out[k] = [_decode_nonfinite(x, skip) if isinstance(x, dict) else x for x in v]
        else:
            out[k] = v
    return out


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------
class _Fail(Exception):
    def __init__(self, key: str, rule: str, value: Any = None, show: bool = False) -> None:
        msg = f"{key}: {rule}"
        if show:
            msg += f", got {format_value(value)}"
        super().__init__(msg)


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_number(x: Any, nonfinite: bool = False) -> bool:
    if isinstance(x, bool):
        return False
    if isinstance(x, (int, float)):
        return nonfinite or math.isfinite(x)
    return nonfinite and isinstance(x, str) and x in _NONFINITE


def _points(key: str, value: Any) -> int | None:
    """Dimension of a list of points (``None`` for an empty list)."""
    if not isinstance(value, list):
        raise _Fail(key, "must be a list of points", value, show=True)
    dim = None
    for i, p in enumerate(value):
        if not isinstance(p, list) or len(p) not in (2, 3) or not all(_is_number(x) for x in p):
            raise _Fail(f"{key}[{i}]", "must be a point of 2 or 3 finite numbers", p, show=True)
        if dim is None:
            dim = len(p)
        elif len(p) != dim:
            raise _Fail(f"{key}[{i}]", f"must have {dim} coordinates like {key}[0]", p, show=True)
    return dim


def validate_result(result: Any) -> None:
    """Check ``result`` against ``spec/result.md`` (see the module docstring for the rules).

    Raises
    ------
    ResultFileError
        One line: ``"<key path>: <rule>[, got <value>]"``.
    """
    try:
        _validate(result)
    except _Fail as exc:
        raise ResultFileError(str(exc)) from None


def _validate(r: Any) -> None:
    if not isinstance(r, dict):
        raise _Fail("result", "must be a JSON object", type(r).__name__, show=True)
    if "version" in r and (not _is_int(r["version"]) or r["version"] != RESULT_VERSION):
        raise _Fail("version", f"must be {RESULT_VERSION}", r["version"], show=True)
    for key in REQUIRED_KEYS:
        if key not in r:
            raise _Fail(key, "required key is missing")
    for key in ("scene", "planner"):
        if not isinstance(r[key], str):
            raise _Fail(key, "must be a string", r[key], show=True)
    if r["smoother"] is not None and not isinstance(r["smoother"], str):
        raise _Fail("smoother", "must be a string or null", r["smoother"], show=True)
    if r["seed"] is not None and not _is_int(r["seed"]):
        raise _Fail("seed", "must be an integer or null", r["seed"], show=True)
    statuses = [s.value for s in Status]
    if r["status"] not in statuses:
        raise _Fail("status", f"must be one of {statuses}", r["status"], show=True)
    if not isinstance(r["stages"], dict):
        raise _Fail("stages", "must be an object", r["stages"], show=True)
    for name, stage in r["stages"].items():
        if not isinstance(stage, dict):
            raise _Fail(f"stages.{name}", "must be an object", stage, show=True)
        if "status" in stage and stage["status"] not in statuses:
            raise _Fail(
                f"stages.{name}.status", f"must be one of {statuses}", stage["status"], show=True
            )
        if "time_s" in stage and not (_is_number(stage["time_s"]) and stage["time_s"] >= 0):
            raise _Fail(
                f"stages.{name}.time_s", "must be a number >= 0", stage["time_s"], show=True
            )
    dims: dict[str, int | None] = {key: _points(key, r[key]) for key in _POINT_KEYS if key in r}
    if r["curve"] is not None:
        try:
            dims["curve"] = curve_from_dict(r["curve"]).dim
        except (ValueError, TypeError, KeyError) as exc:
            raise _Fail("curve", str(exc)) from None
    if r["trajectory"] is not None:
        try:
            dims["trajectory"] = SampledTrajectory.from_dict(r["trajectory"]).dim
        except (ValueError, TypeError, KeyError) as exc:
            raise _Fail("trajectory", str(exc)) from None
    if len({d for d in dims.values() if d is not None}) > 1:
        raise _Fail("result", f"points of different dimensions: {dims}")
    if r["certificate"] is not None:
        _certificate(r["certificate"])
    if r["status"] == Status.OK.value:
        for key in REQUIRED_WHEN_OK:
            if r[key] is None:
                raise _Fail(key, 'must not be null when status is "ok"')
            if key in _POINT_KEYS and not r[key]:
                raise _Fail(key, 'must not be empty when status is "ok"')
        if r["certificate"]["ok"] is not True:
            raise _Fail(
                "certificate.ok",
                'must be true when status is "ok"',
                r["certificate"]["ok"],
                show=True,
            )
    cert = r["certificate"]
    if cert is not None and VIOLATION_DETAILS in cert:
        details = cert[VIOLATION_DETAILS]
        if cert["ok"] is not (not details):
            rule = "must be false when" if details else "must be true when"
            empty = "is not empty" if details else "is empty"
            raise _Fail(
                "certificate.ok",
                f"{rule} certificate.{VIOLATION_DETAILS} {empty}",
                cert["ok"],
                show=True,
            )


def _certificate(c: Any) -> None:
    if not isinstance(c, dict):
        raise _Fail("certificate", "must be an object", c, show=True)
    for key in CERTIFICATE_KEYS:
        if key not in c:
            raise _Fail(f"certificate.{key}", "required key is missing")
    if not isinstance(c["ok"], bool):
        raise _Fail("certificate.ok", "must be true or false", c["ok"], show=True)
    for key in CERTIFICATE_KEYS[1:-1]:
        v = c[key]
        if v is not None and not _is_number(v, nonfinite=True):
            raise _Fail(
                f"certificate.{key}", 'must be a number, null, "inf" or "-inf"', v, show=True
            )
    v = c["violations"]
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise _Fail("certificate.violations", "must be a list of strings", v, show=True)
    if VIOLATION_DETAILS in c:
        _violation_details(c[VIOLATION_DETAILS], v)


def _violation_details(details: Any, messages: list[str]) -> None:
    key = f"certificate.{VIOLATION_DETAILS}"
    if not isinstance(details, list):
        raise _Fail(key, "must be a list of objects", details, show=True)
    if len(details) != len(messages):
        raise _Fail(
            key,
            f"must have one object per entry of certificate.violations ({len(messages)})",
            len(details),
            show=True,
        )
    for i, d in enumerate(details):
        at = f"{key}[{i}]"
        if not isinstance(d, dict):
            raise _Fail(at, "must be an object", d, show=True)
        for name in VIOLATION_KEYS:
            if name not in d:
                raise _Fail(f"{at}.{name}", "required key is missing")
        if d["limit"] not in LIMITS:
            raise _Fail(f"{at}.limit", f"must be one of {list(LIMITS)}", d["limit"], show=True)
        for name in ("value", "bound"):
            if d[name] is not None and not _is_number(d[name], nonfinite=True):
                raise _Fail(
                    f"{at}.{name}", 'must be a number, null, "inf" or "-inf"', d[name], show=True
                )
        if d["where"] is not None and not isinstance(d["where"], dict):
            raise _Fail(f"{at}.where", "must be an object or null", d["where"], show=True)
        if not isinstance(d["certified"], bool):
            raise _Fail(f"{at}.certified", "must be true or false", d["certified"], show=True)
        if "message" in d and d["message"] != messages[i]:
            raise _Fail(
                f"{at}.message", f"must equal certificate.violations[{i}]", d["message"], show=True
            )


# ---------------------------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------------------------
def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically.

    The text goes to a temporary file in the target's directory, is flushed
    to disk (``fsync``) and moved onto ``path`` with :func:`os.replace`; on
    any error the temporary file is removed and ``path`` is left as it was.
    The file gets the usual permissions (``0o666`` minus the umask).

    Raises
    ------
    OSError
        If the file cannot be written.
    """
    target = FilePath(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_result(
    path: str | os.PathLike[str], result: dict[str, Any], *, validate: bool = True
) -> None:
    """Write ``result`` to ``path`` as JSON, atomically (:func:`atomic_write_text`).

    The whole text is encoded first (:func:`to_jsonable`, strict JSON), so an
    unencodable or invalid result never touches the file.

    Parameters
    ----------
    path : str or path-like
        Target file; its directory must exist.
    result : dict
        The result; may hold numpy values and objects with ``to_dict()``.
    validate : bool
        Check the encoded result against ``spec/result.md`` first (default).

    Raises
    ------
    ResultFileError
        If the result is invalid or cannot be encoded (prefixed with ``path``).
    OSError
        If the file cannot be written.
    """
    target = FilePath(path)
    try:
        data = to_jsonable(result)
        if validate:
            validate_result(data)
    except ResultFileError as exc:
        raise ResultFileError(f"{target}: {exc}") from None
    atomic_write_text(target, json.dumps(data, indent=1, allow_nan=False) + "\n")


def read_result(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate a result file.

    Returns
    -------
    dict
        The parsed JSON, with encoded non-finite numbers of ``certificate``
        and ``stages`` decoded to floats.

    Raises
    ------
    ResultFileError
        One line ``"<path>: <key path>: <rule>"`` for unreadable text,
        invalid JSON, JSON nested deeper than
        :data:`~trajopt.core.nesting.MAX_NESTING_DEPTH` levels (checked
        before parsing) or a broken rule.
    """
    target = FilePath(path)
    try:
        text = target.read_text(encoding="utf-8")
    except OSError as exc:
        raise ResultFileError(f"{target}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ResultFileError(f"{target}: not UTF-8 text") from None
    deep = json_depth_violation(text)
    if deep is not None:
        raise ResultFileError(f"{target}: {depth_rule(f' at line {deep[0]}, column {deep[1]}')}")
    try:
        data = json.loads(text)
    except RecursionError:  # pragma: no cover - the scan above refuses such text first
        raise ResultFileError(f"{target}: {depth_rule()}") from None
    except json.JSONDecodeError as exc:
        raise ResultFileError(
            f"{target}: not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})"
        ) from None
    try:
        validate_result(data)
    except ResultFileError as exc:
        raise ResultFileError(f"{target}: {exc}") from None
    if data["certificate"] is not None:
        data["certificate"] = _decode_nonfinite(data["certificate"], _STRING_CERTIFICATE_KEYS)
    data["stages"] = {
        k: _decode_nonfinite(v, _STRING_STAGE_KEYS) for k, v in data["stages"].items()
    }
    return data


# ---------------------------------------------------------------------------------------------
# Checking
# ---------------------------------------------------------------------------------------------
def result_object(
    result: dict[str, Any],
) -> BSplineCurve | PiecewiseBezier | SampledTrajectory | np.ndarray:
    """The best geometric object of a result to certify.

    In order of preference: the ``curve``; else the ``trajectory``; else the
    ``samples`` polyline; else the ``waypoints`` polyline (a run that stopped
    before smoothing).  Empty point lists count as absent.

    Raises
    ------
    ResultFileError
        If the chosen entry is malformed or the result has none of them.
    """
    try:
        if result.get("curve") is not None:
            return curve_from_dict(result["curve"])
        if result.get("trajectory") is not None:
            return SampledTrajectory.from_dict(result["trajectory"])
        for key in ("samples", "waypoints"):
            if result.get(key):
                _points(key, result[key])
                return np.asarray(result[key], dtype=float)
    except _Fail as exc:
        raise ResultFileError(str(exc)) from None
    except (ValueError, TypeError, KeyError) as exc:
        key = "curve" if result.get("curve") is not None else "trajectory"
        raise ResultFileError(f"{key}: {exc}") from None
    raise ResultFileError("result: has no curve, trajectory, samples or waypoints to check")


def check_result(
    scene: Scene,
    result: dict[str, Any],
    *,
    trajectory_certificate: Certificate | None = None,
) -> Certificate:
    """Certify a result against ``scene``, independently of the certificate it carries.

    The geometry of :func:`result_object` is certified; when the result also
    has a ``trajectory`` (and the geometry is not that trajectory), the
    trajectory is certified too and both are joined with
    :func:`trajopt.certificate.combine` (so speed and acceleration are checked,
    and with moving obstacles the clearance is the trajectory's).  A speed or
    acceleration limit of the scene that no trajectory in the result can be
    checked against is a violation (``certified`` false: the limit is not
    certified).  ``trajopt check`` exits 0 only when the returned certificate
    is ``ok``.  The certificate stored in ``result`` is never read.

    ``trajectory_certificate`` lets a caller that already holds
    ``certify(trajectory, scene)`` (default arguments) of *exactly* the
    result's trajectory pass it instead of recomputing it (the pipeline does,
    after the movers stage); the outcome is the same certificate.

    Raises
    ------
    ResultFileError
        If the result has nothing to check or a malformed entry.
    InvalidParameterError
        If its dimension differs from the scene's.
    """
    obj = result_object(result)
    cert = certify(obj, scene)
    if not isinstance(obj, SampledTrajectory) and result.get("trajectory") is not None:
        if trajectory_certificate is None:
            try:
                traj = SampledTrajectory.from_dict(result["trajectory"])
            except (ValueError, TypeError, KeyError) as exc:
                raise ResultFileError(f"trajectory: {exc}") from None
            trajectory_certificate = certify(traj, scene)
        cert = combine(cert, trajectory_certificate)
    if cert.max_speed is None:
        missing = [k for k in ("max_speed", "max_accel") if getattr(scene.vehicle, k) is not None]
        cert = cert.with_violations(
            [
                Violation(
                    limit=k,
                    value=None,
                    bound=float(getattr(scene.vehicle, k)),
                    where=None,
                    certified=False,  # the limit may hold: it cannot be checked
                    message=f"{k}: no trajectory in the result to check it against",
                )
                for k in missing
            ]
        )
    return cert


def check_formation(scene: Scene, result: dict[str, Any]) -> tuple[list[Certificate], Any]:
    """Certify the ``followers`` of a formation result and the separation over time.

    Each ``followers[i].trajectory`` is certified against ``scene`` with its
    own first and last points as start and goal
    (:func:`trajopt.formation.check.certify_follower`); the leader's
    ``trajectory`` and every follower's are then checked for
    ``formation.separation`` at every time
    (:func:`trajopt.formation.check.check_separation`).  Stored certificates
    are never read.

    Raises
    ------
    ResultFileError
        A missing or malformed follower trajectory, or a result without a
        leader trajectory.
    """
    from trajopt.formation.check import certify_follower, check_separation

    followers = result.get("followers")
    if not isinstance(followers, list):
        raise ResultFileError("followers: must be a list of objects")
    trajs = []
    for i, f in enumerate(followers):
        try:
            trajs.append(SampledTrajectory.from_dict(f["trajectory"]))
        except (ValueError, TypeError, KeyError) as exc:
            raise ResultFileError(f"followers[{i}].trajectory: {exc}") from None
    if result.get("trajectory") is None:
        raise ResultFileError("trajectory: a formation result needs the leader's trajectory")
    lead = SampledTrajectory.from_dict(result["trajectory"])
    certs = [certify_follower(t, scene) for t in trajs]
    sep = None if scene.formation is None else scene.formation.separation
    if sep is None:
        fm = result.get("formation")
        sep = fm.get("separation") if isinstance(fm, dict) else None
    spacing = (
        scene.margin / 10.0
        if scene.margin > 0
        else 1e-3
        * float(np.linalg.norm(np.asarray(scene.bounds_max) - np.asarray(scene.bounds_min)))
    )
    return certs, check_separation([lead, *trajs], sep, spacing)
