"""The independent certificate of a path, curve or trajectory against a scene.

:func:`certify` measures an object against every limit of a scene and
returns a :class:`Certificate`.  It is deliberately a separate code path from
the planners, the smoothers and the compiled collision checker: distances come
only from the plain-numpy exact signed distances of
:mod:`trajopt.world.reference`, and the geometry (samples, derivatives) is
recomputed here from the object's own definition.

Method
------
Every object is first written as a chain of Bezier pieces ``(s0, s1, P)``
over its own parameter: a polyline as degree-1 pieces over arc length (m), a
:class:`~trajopt.core.curve.BSplineCurve` or
:class:`~trajopt.core.curve.PiecewiseBezier` as its polynomial pieces over
``s in [0, 1]``, a :class:`~trajopt.core.trajectory.SampledTrajectory` as its
Hermite cubics over time (s).  Each piece of degree p is sampled uniformly in
its local parameter with

.. math:: n_i = \\max\\Big(1, \\Big\\lceil \\frac{p \\max_k |P_{k+1} - P_k|}{h} \\Big\\rceil,
          \\Big\\lceil \\frac{v_{obs} \\Delta t_i}{h} \\Big\\rceil\\Big)

intervals.  By the convex-hull property of the derivative's control points,
``|c'(u)| <= p max_k |P_{k+1} - P_k|`` on the piece, so the arc between two
successive samples is at most ``h_k = p max_k |P_{k+1} - P_k| / n_i <= h``
(the chord deviation is then below ``h / 2``, which meets the
``margin / 10`` of ``spec/result.md``).  The target spacing is

- ``h = margin / 10`` when the scene has a margin, else ``h = 1e-3`` of the
  diagonal of the bounds (or the ``spacing`` argument);
- raised, if needed, so that at most ``max_samples`` (200 000) intervals are
  used -- the ``spacing`` the certificate reports is the one achieved.

Figures
-------
``min_clearance``
    ``min_k (phi(x_k, t_k) - R)`` over the samples, ``phi`` the signed
    distance to the nearest obstacle surface and ``R`` the vehicle radius;
    ``+inf`` without obstacles.  Signed distance is 1-Lipschitz in space and
    ``v_obs``-Lipschitz in time (``v_obs`` the fastest obstacle), hence for the
    whole object

    .. math:: \\text{clearance\\_lower\\_bound} = \\min_k c_k
              - \\max_k \\tfrac{1}{2} (h_k + v_{obs} \\tau_k)

    (``tau_k`` the time step of interval k: a point between samples k and
    k + 1 is within ``(h_k + v_obs tau_k) / 2`` of one of them in this sense);
    for static obstacles it is ``min - h / 2``.  The minimum is exact over the
    samples; the reference distance is evaluated only where an obstacle's
    bounding box does not already rule the point out (see ``_nearest``).
``max_pitch_deg`` (3D only, else ``None``)
    Paper 001's ``tan(gamma) = |dz| / |d(x, y)|`` applied to the tangent:
    the segment directions of a polyline, the exact ``c'(s)`` of a curve at
    every sample (both one-sided tangents at a joint), the sampled velocities
    of a trajectory.
``max_turn_deg``
    Paper 001's ``cos(theta) = v_k . v_{k+1} / (|v_k| |v_{k+1}|)`` (computed as
    ``atan2(|v_k x v_{k+1}|, v_k . v_{k+1})``, accurate at small angles) between
    successive chords ``v_k = x_{k+1} - x_k`` of the dense sampling, zero-length
    chords skipped.  For a polyline this is exactly the heading change between
    successive segments (the samples inside a segment are collinear).  For a
    smooth curve it is the heading change *per sampling step* (about
    ``kappa h``, tending to 0 as ``h -> 0``) plus the full angle of any corner;
    for smooth curves the turning limit that matters is the curvature.
``max_curvature`` (1/m)
    ``kappa = |c' x c''| / |c'|^3`` (2D: ``|x'y'' - y'x''| / |c'|^3``) from exact
    derivatives at every sample of a curve, and from the sampled velocity and
    acceleration of a trajectory.  At a joint where the one-sided tangent
    directions differ by more than ``1e-9`` rad (a corner) the curvature is
    unbounded and reported as ``inf``; every turn of a polyline is such a
    corner, so a polyline with any turn has ``max_curvature = inf``.  Samples
    where ``|c'| <= 1e-9 max |c'|`` (a stationary point of the
    parameterisation, or a trajectory at rest) have no tangent and are skipped
    for pitch and curvature; their neighbours stand for them.
``max_speed``, ``max_accel`` (trajectories only, else ``None``)
    ``max |v(t)|`` over the dense samples of the Hermite velocity and
    ``max_i |a_i|`` over the samples (exact for the linear acceleration).
``bounds_margin``, ``altitude_margin``
    ``min_k min(x_k - lo, hi - x_k)`` over all axes (>= 0 inside the
    workspace box) and ``min_k min(z_k - H_min, H_max - z_k)`` (must be > 0:
    the band is open), for the centre of the vehicle, as the collision checker.
``start_error``, ``goal_error``
    Distances of the first and last point from the scene's start and goal.

Timing of moving obstacles
--------------------------
A trajectory is timed by its own ``t``.  A polyline or curve is flown at
``vehicle.cruise_speed``: ``t_k`` = arc length along the samples / cruise
speed.  When obstacles move and the scene has no cruise speed, a path has no
timing at all: the clearance is then measured at ``t = 0`` only and the
certificate is *not ok* (violation ``timing: ...``) -- certify a trajectory
instead.  Static obstacles ignore time.

Limits and tolerances (``scale`` = diagonal of the bounds)
----------------------------------------------------------
``ok`` holds only when every limit of the scene holds:
``min_clearance >= margin - 1e-9 scale``; pitch, turn, curvature
(``<= 1 / min_turn_radius``), speed, acceleration ``<= limit (1 + 1e-9)``;
``bounds_margin >= -1e-9 scale``; ``altitude_margin > 0``; start and goal
errors ``<= 1e-6 scale``; a timed clearance when obstacles move.  A limit the
scene leaves ``null`` is not checked, nor are speed and acceleration of a
geometric object (see :func:`trajopt.results.check_result` for a result file).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.core.curve import BSplineCurve, PiecewiseBezier, bernstein
from trajopt.core.errors import InvalidParameterError
from trajopt.core.path import Path
from trajopt.core.trajectory import SampledTrajectory
from trajopt.world.reference import signed_distance

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.world.obstacles import Obstacle
    from trajopt.world.scene import Scene

__all__ = ["MAX_SAMPLES", "Certificate", "certify", "combine", "default_spacing"]

#: Default cap on the number of sampling intervals.
MAX_SAMPLES = 200_000
#: A joint whose one-sided tangents differ by more than this (rad) is a corner.
CORNER_RAD = 1e-9
#: Tolerances, relative to the bounds diagonal (clearance, bounds) or the limit.
CLEARANCE_RTOL = 1e-9
ENDPOINT_RTOL = 1e-6
LIMIT_RTOL = 1e-9
#: Points per call of the reference distance (bounds temporary memory).
_CHUNK = 50_000

Pieces = list[tuple[float, float, np.ndarray]]


# ---------------------------------------------------------------------------------------------
# Certificate
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Certificate:
    """Figures of one object against one scene, and the limits it breaks.

    The first eight attributes are the ``certificate`` object of
    ``spec/result.md``; the rest are extras (also written by :meth:`to_dict`).
    See the module docstring for the definition of every figure.

    Attributes
    ----------
    ok : bool
        True only when every limit of the scene holds (``violations`` empty).
    min_clearance : float
        Minimum over the samples of signed distance minus vehicle radius (m);
        ``inf`` without obstacles.
    max_pitch_deg : float or None
        Largest climb/descent angle (deg); ``None`` in 2D.
    max_turn_deg : float
        Largest heading change between successive chords of the sampling (deg).
    max_curvature : float
        Largest curvature (1/m); ``inf`` at a corner.
    max_speed, max_accel : float or None
        Trajectories only (m/s, m/s^2).
    violations : list of str
        One short line per broken limit, e.g. ``"min_clearance 180.2 < margin 200"``.
    clearance_lower_bound : float
        Lower bound of the clearance over the whole object (m).
    spacing : float
        Achieved bound ``h`` on the arc length between successive samples (m).
    n_samples : int
        Number of distinct sample points.
    bounds_margin : float
        Smallest distance to the faces of the workspace box (negative outside).
    altitude_margin : float or None
        Smallest distance to the altitude band (must be > 0); ``None`` without a band.
    start_error, goal_error : float
        Distances of the first/last point from the scene's start/goal (m).
    kind : str
        ``"polyline"``, ``"curve"``, ``"trajectory"`` (joined by ``+`` by :func:`combine`).
    timing : str
        How moving obstacles were timed: ``"static"`` (none move),
        ``"cruise_speed"``, ``"trajectory"`` or ``"untimed"``.
    worst : dict
        Where each figure is attained: ``{figure: {"point", "param", "time", ...}}``;
        ``param`` is arc length (m) for a polyline, ``s`` for a curve and time
        (s) for a trajectory; the clearance entry adds ``obstacle`` (index)
        and ``label``.
    limits : dict
        The scene limits and tolerances the figures were judged against.
    """

    ok: bool
    min_clearance: float
    max_pitch_deg: float | None
    max_turn_deg: float
    max_curvature: float
    max_speed: float | None
    max_accel: float | None
    violations: list[str]
    clearance_lower_bound: float
    spacing: float
    n_samples: int
    bounds_margin: float
    altitude_margin: float | None
    start_error: float
    goal_error: float
    kind: str
    timing: str
    worst: dict[str, dict[str, Any]]
    limits: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """The ``certificate`` object of ``spec/result.md`` plus the extras.

        Non-finite floats stay Python floats (``inf``); :func:`trajopt.results.write_result`
        encodes them for JSON.
        """
        return {
            "ok": self.ok,
            "min_clearance": self.min_clearance,
            "max_pitch_deg": self.max_pitch_deg,
            "max_turn_deg": self.max_turn_deg,
            "max_curvature": self.max_curvature,
            "max_speed": self.max_speed,
            "max_accel": self.max_accel,
            "violations": list(self.violations),
            "clearance_lower_bound": self.clearance_lower_bound,
            "spacing": self.spacing,
            "n_samples": self.n_samples,
            "bounds_margin": self.bounds_margin,
            "altitude_margin": self.altitude_margin,
            "start_error": self.start_error,
            "goal_error": self.goal_error,
            "kind": self.kind,
            "timing": self.timing,
            "worst": {k: dict(v) for k, v in self.worst.items()},
            "limits": dict(self.limits),
        }

    def summary_rows(self) -> list[tuple[str, str, str, str]]:
        """Rows ``(figure, value, limit, verdict)`` for a table; verdict ``ok``, ``VIOLATED`` or ``-``.

        ``-`` marks a figure the scene sets no limit for (or that does not
        apply to the object).
        """
        rows = []
        for figure, value, limit, ok, _ in _checks(self):
            rows.append((figure, value, limit, "-" if ok is None else ("ok" if ok else "VIOLATED")))
        rows.insert(1, ("clearance_lower_bound", _fmt(self.clearance_lower_bound), "", "-"))
        rows.append(("samples", f"{self.n_samples} (spacing {_fmt(self.spacing)} m)", "", "-"))
        return rows


def _fmt(x: float | None) -> str:
    if x is None:
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.6g}"


def _checks(c: Certificate | dict[str, Any]) -> list[tuple[str, str, str, bool | None, str]]:
    """``(figure, value text, limit text, ok or None, violation message)`` for every figure."""
    f = c if isinstance(c, dict) else c.__dict__
    lim = f["limits"]
    out: list[tuple[str, str, str, bool | None, str]] = []

    def at_most(name: str, value: float | None, limit: float | None, label: str) -> None:
        if value is None:
            out.append((name, "-", "-", None, ""))
            return
        if limit is None:
            out.append((name, _fmt(value), "-", None, ""))
            return
        ok = bool(value <= limit * (1.0 + LIMIT_RTOL))
        out.append(
            (
                name,
                _fmt(value),
                f"<= {_fmt(limit)}",
                ok,
                f"{name} {_fmt(value)} > {label} {_fmt(limit)}",
            )
        )

    margin = lim["margin"]
    mc = f["min_clearance"]
    out.append(
        (
            "min_clearance",
            _fmt(mc),
            f">= {_fmt(margin)} (margin)",
            bool(mc >= margin - lim["tol_clearance"]),
            f"min_clearance {_fmt(mc)} < margin {_fmt(margin)}",
        )
    )
    at_most("max_pitch_deg", f["max_pitch_deg"], lim["max_pitch_deg"], "max_pitch_deg")
    at_most("max_turn_deg", f["max_turn_deg"], lim["max_turn_deg"], "max_turn_deg")
    at_most("max_curvature", f["max_curvature"], lim["max_curvature"], "1/min_turn_radius")
    at_most("max_speed", f["max_speed"], lim["max_speed"], "max_speed")
    at_most("max_accel", f["max_accel"], lim["max_accel"], "max_accel")
    bm = f["bounds_margin"]
    where = f["worst"].get("bounds", {}).get("point")
    out.append(
        (
            "bounds_margin",
            _fmt(bm),
            ">= 0",
            bool(bm >= -lim["tol_bounds"]),
            f"bounds: outside the workspace by {_fmt(-bm)} at {_fmt_point(where)}",
        )
    )
    am = f["altitude_margin"]
    if am is None:
        out.append(("altitude_margin", "-", "-", None, ""))
    else:
        band = lim["altitude"]
        z = f["worst"].get("altitude", {}).get("point", [math.nan])[-1]
        out.append(
            (
                "altitude_margin",
                _fmt(am),
                "> 0",
                bool(am > 0.0),
                f"altitude: z {_fmt(z)} not in ({_fmt(band[0])}, {_fmt(band[1])})",
            )
        )
    tol_e = lim["tol_endpoint"]
    for end in ("start", "goal"):
        e = f[f"{end}_error"]
        out.append(
            (
                f"{end}_error",
                _fmt(e),
                f"<= {_fmt(tol_e)}",
                bool(e <= tol_e),
                f"{end}: {_fmt(e)} m from the scene {end}",
            )
        )
    if lim["moving_obstacles"]:
        timed = f["timing"] != "untimed"
        out.append(
            (
                "timing",
                f["timing"],
                "timed",
                timed,
                f"timing: {lim['moving_obstacles']} moving obstacle(s) and no vehicle.cruise_speed "
                "to time a path: clearance at t = 0 only",
            )
        )
    return out


def _fmt_point(p: Sequence[float] | None) -> str:
    return "?" if p is None else "[" + ", ".join(_fmt(float(x)) for x in p) + "]"


def _finish(fields: dict[str, Any]) -> Certificate:
    """Judge measured figures against their limits and build the certificate."""
    violations = [msg for _, _, _, ok, msg in _checks(fields) if ok is False]
    return Certificate(ok=not violations, violations=violations, **fields)


def _max_opt(a: float | None, b: float | None) -> float | None:
    if a is None:
        return b
    if b is None:
        return a
    return max(a, b)


def combine(geometry: Certificate, motion: Certificate) -> Certificate:
    """Join the certificates of a curve and of the trajectory that flies it.

    Every ``max_*`` figure, error and sample count is the worse (or the sum)
    of both; margins are the smaller.  The clearance is the smaller of both
    when obstacles are static; when they move and ``motion`` is a trajectory,
    it comes from ``motion`` alone, since its timing is the one flown (a
    cruise-speed or missing timing of the curve says nothing about it).

    Parameters
    ----------
    geometry, motion : Certificate
        Certificates against the same scene.

    Returns
    -------
    Certificate
        Judged again against the limits of ``geometry``.
    """
    a, b = geometry, motion
    fields: dict[str, Any] = {}
    worst: dict[str, dict[str, Any]] = {}
    motion_clearance = bool(a.limits["moving_obstacles"]) and b.timing == "trajectory"
    if motion_clearance or b.min_clearance < a.min_clearance:
        src = b
    else:
        src = a
    fields["min_clearance"] = src.min_clearance
    if "min_clearance" in src.worst:
        worst["min_clearance"] = src.worst["min_clearance"]
    fields["clearance_lower_bound"] = (
        b.clearance_lower_bound
        if motion_clearance
        else min(a.clearance_lower_bound, b.clearance_lower_bound)
    )
    fields["timing"] = (
        b.timing if motion_clearance else "+".join(dict.fromkeys((a.timing, b.timing)))
    )
    if not motion_clearance and "untimed" in (a.timing, b.timing):
        fields["timing"] = "untimed"
    for name in ("max_pitch_deg", "max_turn_deg", "max_curvature", "max_speed", "max_accel"):
        va, vb = getattr(a, name), getattr(b, name)
        fields[name] = _max_opt(va, vb)
        pick = b if (va is None or (vb is not None and vb > va)) else a
        if name in pick.worst:
            worst[name] = pick.worst[name]
    for name, key in (("bounds_margin", "bounds"), ("altitude_margin", "altitude")):
        va, vb = getattr(a, name), getattr(b, name)
        if va is None or vb is None:
            fields[name] = va if vb is None else vb
        else:
            fields[name] = min(va, vb)
        pick = b if (va is None or (vb is not None and vb < va)) else a
        if key in pick.worst:
            worst[key] = pick.worst[key]
    fields["start_error"] = max(a.start_error, b.start_error)
    fields["goal_error"] = max(a.goal_error, b.goal_error)
    fields["spacing"] = max(a.spacing, b.spacing)
    fields["n_samples"] = a.n_samples + b.n_samples
    fields["kind"] = f"{a.kind}+{b.kind}"
    fields["worst"] = worst
    fields["limits"] = a.limits
    return _finish(fields)


# ---------------------------------------------------------------------------------------------
# Sampling
# ---------------------------------------------------------------------------------------------
def _as_pieces(obj: Any, dim: int, eps: float) -> tuple[str, Pieces, np.ndarray | None]:
    """``(kind, Bezier pieces, lone point)``; ``lone point`` only for a polyline of one point."""
    if isinstance(obj, SampledTrajectory):
        kind, pieces, d = "trajectory", obj.bezier_pieces(), obj.dim
    elif isinstance(obj, (BSplineCurve, PiecewiseBezier)):
        if isinstance(obj, BSplineCurve) and obj.degree < 1:
            raise InvalidParameterError("certify: a degree-0 B-spline is not a continuous curve")
        try:
            pieces = obj.bezier_pieces()
        except ValueError as exc:
            raise InvalidParameterError(f"certify: {exc}") from None
        kind, d = "curve", obj.dim
    else:
        if isinstance(obj, Path):
            w = np.asarray(obj.waypoints, dtype=float)
        elif isinstance(obj, (np.ndarray, list, tuple)):
            w = np.asarray(obj, dtype=float)
        else:
            raise InvalidParameterError(
                f"certify: cannot certify a {type(obj).__name__}; expected an (n, d) array, a Path, "
                "a BSplineCurve, a PiecewiseBezier or a SampledTrajectory"
            )
        if w.ndim != 2 or w.shape[0] < 1:
            raise InvalidParameterError(
                f"certify: a polyline must have shape (n, d), got {w.shape}"
            )
        if not np.all(np.isfinite(w)):
            raise InvalidParameterError("certify: polyline points must be finite")
        kind, d = "polyline", w.shape[1]
        seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        pieces = [
            (float(arc[i]), float(arc[i + 1]), w[i : i + 2])
            for i in range(len(seg))
            if seg[i] > eps
        ]
        if d == dim and not pieces:
            return kind, [], w[:1]
    if d != dim:
        raise InvalidParameterError(f"certify: the object is {d}D but the scene is {dim}D")
    return kind, pieces, None


def _end_directions(ctrl: np.ndarray, eps: float) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Unit tangent directions at both ends of a Bezier piece (``None`` if it is a point).

    At ``u = 0`` the first non-vanishing derivative is along the first
    ``P_k - P_0`` that is not zero; likewise ``P_p - P_{p-k}`` at ``u = 1``.
    """
    p = ctrl.shape[0] - 1
    start = end = None
    for k in range(1, p + 1):
        v = ctrl[k] - ctrl[0]
        n = float(np.linalg.norm(v))
        if n > eps:
            start = v / n
            break
    for k in range(1, p + 1):
        v = ctrl[p] - ctrl[p - k]
        n = float(np.linalg.norm(v))
        if n > eps:
            end = v / n
            break
    return start, end


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (rad) between the rows of ``a`` and ``b`` (2D or 3D): ``atan2(|a x b|, a . b)``."""
    dot = np.einsum("ij,ij->i", a, b)
    if a.shape[1] == 2:
        cross = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    else:
        cross = np.linalg.norm(np.cross(a, b), axis=1)
    return np.arctan2(cross, dot)


@dataclass
class _Dense:
    points: np.ndarray  # (N, d) distinct samples, in order
    param: np.ndarray  # (N,)
    step: np.ndarray  # (N - 1,) arc-length bound of each interval
    all_param: np.ndarray  # (M,) every piece sample, joints twice
    all_points: np.ndarray
    d1: np.ndarray  # (M, d) derivative w.r.t. the parameter
    d2: np.ndarray
    spacing: float


def _sample(
    pieces: Pieces,
    h: float,
    max_samples: int,
    v_obs: float,
    time_per_param: float,
    time_per_arc: float,
) -> _Dense:
    ctrl = np.stack([c for _, _, c in pieces])  # (P, p + 1, d)
    s0 = np.array([a for a, _, _ in pieces])
    width = np.array([b - a for a, b, _ in pieces])
    p = ctrl.shape[1] - 1
    arc = p * np.max(np.linalg.norm(np.diff(ctrl, axis=1), axis=2), axis=1)  # bound of |c'| du
    dt = width * time_per_param + arc * time_per_arc

    def counts(h: float) -> np.ndarray:
        return np.maximum(1, np.maximum(np.ceil(arc / h), np.ceil(v_obs * dt / h))).astype(np.int64)

    n = counts(h)
    while n.sum() > max_samples and np.any(n > 1):
        h *= 1.0001 * n.sum() / max_samples
        n = counts(h)
    piece = np.repeat(np.arange(len(pieces)), n + 1)
    first = np.concatenate([[0], np.cumsum(n + 1)[:-1]])
    k = np.arange(piece.shape[0]) - np.repeat(first, n + 1)
    u = k / n[piece]
    c = ctrl[piece]
    pts = np.einsum("mk,mkd->md", bernstein(p, u), c)
    q1 = p * np.diff(c, axis=1)
    d1 = np.einsum("mk,mkd->md", bernstein(p - 1, u), q1) / width[piece][:, None]
    if p >= 2:
        q2 = (p - 1) * np.diff(q1, axis=1)
        d2 = np.einsum("mk,mkd->md", bernstein(p - 2, u), q2) / width[piece][:, None] ** 2
    else:
        d2 = np.zeros_like(d1)
    param = s0[piece] + u * width[piece]
    keep = (k > 0) | (piece == 0)
    step = np.repeat(arc / n, n)
    return _Dense(pts[keep], param[keep], step, param, pts, d1, d2, float(step.max()))


def _nearest(
    obstacles: Sequence[Obstacle], pts: np.ndarray, times: np.ndarray | None
) -> tuple[float, int, int]:
    """Smallest signed distance over all points and obstacles: ``(value, point, obstacle)``.

    Exact, by :func:`trajopt.world.reference.signed_distance`, evaluated only
    where it could beat the best value so far: outside an obstacle's
    axis-aligned box the distance to the box is a lower bound of the signed
    distance (inside the box there is no bound and the point is always
    evaluated).  Moving obstacles are handled in their own frame,
    ``q = x - velocity t``.
    """
    bounds = []
    for ob in obstacles:
        q = pts if times is None or ob.velocity is None else pts - times[:, None] * ob.velocity
        lo, hi = ob.aabb(0.0)
        gap = np.maximum(np.maximum(lo - q, q - hi), 0.0)
        lb = np.linalg.norm(gap, axis=1)
        lb[~np.any(gap > 0.0, axis=1)] = -np.inf
        bounds.append(lb)
    best, best_point, best_ob = math.inf, 0, -1
    for j in np.argsort([float(lb.min()) for lb in bounds], kind="stable"):
        cand = np.flatnonzero(bounds[j] < best)
        for a in range(0, cand.size, _CHUNK):
            idx = cand[a : a + _CHUNK]
            t: float | np.ndarray = 0.0 if times is None else times[idx]
            values = signed_distance(obstacles[j], pts[idx], t)
            k = int(np.argmin(values))
            if values[k] < best:
                best, best_point, best_ob = float(values[k]), int(idx[k]), int(j)
    return best, best_point, best_ob


def _clearance(
    scene: Scene,
    pts: np.ndarray,
    param: np.ndarray,
    times: np.ndarray | None,
    step: np.ndarray,
    v_obs: float,
    worst: dict[str, dict[str, Any]],
) -> tuple[float, float]:
    """``(min_clearance, clearance_lower_bound)`` from the reference distances; fills ``worst``.

    The bound is ``min_k c_k - max_k (h_k + v_obs tau_k) / 2`` (module docstring).
    """
    if not scene.obstacles:
        return math.inf, math.inf
    value, i, ob = _nearest(scene.obstacles, pts, times)
    clearance = value - scene.vehicle.radius
    worst["min_clearance"] = _loc(
        pts[i],
        param[i],
        None if times is None else float(times[i]),
        obstacle=ob,
        label=scene.obstacles[ob].label,
    )
    if step.size == 0:
        return clearance, clearance
    tau = np.zeros_like(step) if times is None else np.diff(times)
    v = 0.0 if times is None else v_obs
    return clearance, clearance - float(np.max(step + v * tau)) / 2.0


def _max_turn(
    pts: np.ndarray,
    param: np.ndarray,
    times: np.ndarray | None,
    eps: float,
    worst: dict[str, dict[str, Any]],
) -> float:
    """Largest angle (deg) between successive non-degenerate chords; fills ``worst``."""
    chords = np.diff(pts, axis=0)
    live = np.flatnonzero(np.linalg.norm(chords, axis=1) > eps)
    if live.size < 2:
        return 0.0
    ang = np.degrees(_angle(chords[live[:-1]], chords[live[1:]]))
    j = int(np.argmax(ang))
    v = int(live[j + 1])  # the sample shared by the two chords
    worst["max_turn_deg"] = _loc(pts[v], param[v], None if times is None else float(times[v]))
    return float(ang[j])


def _tangent_figures(
    pts: np.ndarray,
    param: np.ndarray,
    d1: np.ndarray,
    d2: np.ndarray,
    times: np.ndarray | None,
    worst: dict[str, dict[str, Any]],
) -> tuple[float | None, float]:
    """``(max_pitch_deg or None in 2D, max_curvature)`` from first and second derivatives.

    Samples with ``|d1| <= 1e-9 max |d1|`` have no tangent and are skipped.
    """
    dim = pts.shape[1]
    speed = np.linalg.norm(d1, axis=1)
    valid = speed > 1e-9 * (float(speed.max()) if speed.size else 0.0)

    def where(i: int) -> dict[str, Any]:
        return _loc(pts[i], param[i], None if times is None else float(times[i]))

    max_pitch: float | None = None if dim == 2 else 0.0
    if not np.any(valid):
        return max_pitch, 0.0
    g, a = d1[valid], d2[valid]
    rows = np.flatnonzero(valid)
    if dim == 3:
        pitch = np.degrees(np.arctan2(np.abs(g[:, 2]), np.hypot(g[:, 0], g[:, 1])))
        i = int(np.argmax(pitch))
        max_pitch = float(pitch[i])
        worst["max_pitch_deg"] = where(int(rows[i]))
        cross = np.linalg.norm(np.cross(g, a), axis=1)
    else:
        cross = np.abs(g[:, 0] * a[:, 1] - g[:, 1] * a[:, 0])
    kappa = cross / speed[valid] ** 3
    i = int(np.argmax(kappa))
    worst["max_curvature"] = where(int(rows[i]))
    return max_pitch, float(kappa[i])


def _first_corner(pieces: Pieces, eps: float) -> tuple[float, np.ndarray] | None:
    """``(parameter, point)`` of the first joint whose one-sided tangents differ by > CORNER_RAD."""
    prev_end: np.ndarray | None = None
    for s0, _, ctrl in pieces:
        start, end = _end_directions(ctrl, eps)
        if start is None:  # a piece that is a single point
            continue
        if prev_end is not None and float(_angle(prev_end[None], start[None])[0]) > CORNER_RAD:
            return s0, ctrl[0]
        prev_end = end
    return None


# ---------------------------------------------------------------------------------------------
# certify
# ---------------------------------------------------------------------------------------------
def _loc(point: np.ndarray, param: float, time: float | None, **extra: Any) -> dict[str, Any]:
    return {
        "point": [float(x) for x in point],
        "param": float(param),
        "time": None if time is None else float(time),
        **extra,
    }


def default_spacing(scene: Scene) -> float:
    """Target sample spacing ``h`` (m): ``margin / 10``, or ``1e-3`` of the bounds diagonal.

    With this spacing the chord between two samples deviates from the curve by
    at most ``h / 2 < margin / 10`` (the rule of ``spec/result.md`` for ``samples``).
    """
    if scene.margin > 0.0:
        return float(scene.margin) / 10.0
    return 1e-3 * float(np.linalg.norm(np.asarray(scene.bounds_max) - np.asarray(scene.bounds_min)))


def certify(
    obj: Any,
    scene: Scene,
    *,
    spacing: float | None = None,
    max_samples: int = MAX_SAMPLES,
) -> Certificate:
    """Measure ``obj`` against every limit of ``scene``, independently of how it was made.

    See the module docstring for the sampling, the definition of every
    figure, the timing of moving obstacles and the tolerances.

    Parameters
    ----------
    obj : numpy.ndarray (n, d), Path, BSplineCurve, PiecewiseBezier or SampledTrajectory
        A polyline (waypoints in metres), a geometric curve or a trajectory.
    scene : Scene
        The scene whose limits are checked.
    spacing : float, optional
        Target bound ``h`` on the arc length between samples (m); default
        ``margin / 10``, or ``1e-3`` of the bounds diagonal without a margin.
    max_samples : int
        Cap on the number of sampling intervals; ``h`` grows to respect it.

    Returns
    -------
    Certificate

    Raises
    ------
    InvalidParameterError
        For an object of another type, of the wrong dimension, malformed
        (non-finite, discontinuous), or a non-positive ``spacing``/``max_samples``.
    """
    dim = scene.dim
    lo, hi = np.asarray(scene.bounds_min, float), np.asarray(scene.bounds_max, float)
    scale = float(np.linalg.norm(hi - lo))
    eps = 1e-12 * scale
    if spacing is None:
        h = default_spacing(scene)
    else:
        h = float(spacing)
        if not math.isfinite(h) or h <= 0.0:
            raise InvalidParameterError(f"certify: spacing must be > 0, got {spacing!r}")
    if int(max_samples) < 1:
        raise InvalidParameterError(f"certify: max_samples must be >= 1, got {max_samples!r}")
    kind, pieces, lone = _as_pieces(obj, dim, eps)
    vehicle = scene.vehicle
    moving = [ob for ob in scene.obstacles if ob.moving]
    v_obs = max((float(np.linalg.norm(np.asarray(ob.velocity))) for ob in moving), default=0.0)
    cruise = vehicle.cruise_speed
    if not moving:
        timing = "static"
    elif kind == "trajectory":
        timing = "trajectory"
    elif cruise:
        timing = "cruise_speed"
    else:
        timing = "untimed"
    worst: dict[str, dict[str, Any]] = {}

    # -- samples ------------------------------------------------------------------------------
    if lone is not None:
        pts, param, step = lone, np.zeros(1), np.zeros(0)
        all_pts, all_param = np.zeros((0, dim)), np.zeros(0)
        d1 = d2 = np.zeros((0, dim))
        achieved = 0.0
    else:
        dense = _sample(
            pieces,
            h,
            int(max_samples),
            v_obs if timing in ("trajectory", "cruise_speed") else 0.0,
            1.0 if timing == "trajectory" else 0.0,
            1.0 / cruise if timing == "cruise_speed" and cruise else 0.0,
        )
        pts, param, step = dense.points, dense.param, dense.step
        all_pts, all_param, d1, d2 = dense.all_points, dense.all_param, dense.d1, dense.d2
        achieved = dense.spacing
    chord_len = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    if timing == "trajectory":
        times: np.ndarray | None = param
    elif timing == "cruise_speed":
        times = np.concatenate([[0.0], np.cumsum(chord_len)]) / float(cruise or 1.0)
    else:
        times = None

    def time_at(i: int) -> float | None:
        return None if times is None else float(times[i])

    min_clearance, lower = _clearance(scene, pts, param, times, step, v_obs, worst)
    max_turn = _max_turn(pts, param, times, eps, worst)
    if kind == "trajectory":  # tangent figures from the trajectory's own samples
        tr: SampledTrajectory = obj
        max_pitch, max_curv = _tangent_figures(
            tr.position, tr.t, tr.velocity, tr.acceleration, tr.t, worst
        )
    else:
        max_pitch, max_curv = _tangent_figures(all_pts, all_param, d1, d2, None, worst)
    corner = _first_corner(pieces, eps)
    if corner is not None:
        s0, where = corner
        j = int(np.argmin(np.abs(param - s0)))
        max_curv = math.inf
        worst["max_curvature"] = _loc(where, s0, time_at(j), corner=True)

    # -- speed and acceleration -------------------------------------------------------------
    max_speed = max_accel = None
    if kind == "trajectory":
        sp = np.linalg.norm(d1, axis=1)
        i = int(np.argmax(sp))
        max_speed = float(sp[i])
        worst["max_speed"] = _loc(all_pts[i], all_param[i], float(all_param[i]))
        acc = np.linalg.norm(tr.acceleration, axis=1)
        i = int(np.argmax(acc))
        max_accel = float(acc[i])
        worst["max_accel"] = _loc(tr.position[i], tr.t[i], float(tr.t[i]))

    # -- bounds, altitude, endpoints ----------------------------------------------------------
    margins = np.minimum(pts - lo, hi - pts).min(axis=1)
    i = int(np.argmin(margins))
    bounds_margin = float(margins[i])
    worst["bounds"] = _loc(pts[i], param[i], time_at(i))
    altitude_margin = None
    if dim == 3 and scene.altitude is not None:
        z_lo, z_hi = scene.altitude
        am = np.minimum(pts[:, 2] - z_lo, z_hi - pts[:, 2])
        i = int(np.argmin(am))
        altitude_margin = float(am[i])
        worst["altitude"] = _loc(pts[i], param[i], time_at(i))

    limits = {
        "margin": float(scene.margin),
        "radius": float(vehicle.radius),
        "max_pitch_deg": vehicle.max_pitch_deg,
        "max_turn_deg": vehicle.max_turn_deg,
        "max_curvature": None if vehicle.min_turn_radius is None else 1.0 / vehicle.min_turn_radius,
        "max_speed": vehicle.max_speed,
        "max_accel": vehicle.max_accel,
        "altitude": None if scene.altitude is None else [float(x) for x in scene.altitude],
        "tol_clearance": CLEARANCE_RTOL * scale,
        "tol_bounds": CLEARANCE_RTOL * scale,
        "tol_endpoint": ENDPOINT_RTOL * scale,
        "moving_obstacles": len(moving),
    }
    return _finish(
        {
            "min_clearance": min_clearance,
            "max_pitch_deg": max_pitch,
            "max_turn_deg": max_turn,
            "max_curvature": max_curv,
            "max_speed": max_speed,
            "max_accel": max_accel,
            "clearance_lower_bound": lower,
            "spacing": achieved,
            "n_samples": int(pts.shape[0]),
            "bounds_margin": bounds_margin,
            "altitude_margin": altitude_margin,
            "start_error": float(np.linalg.norm(pts[0] - np.asarray(scene.start, float))),
            "goal_error": float(np.linalg.norm(pts[-1] - np.asarray(scene.goal, float))),
            "kind": kind,
            "timing": timing,
            "worst": worst,
            "limits": limits,
        }
    )
