"""The independent certificate of a path, curve or trajectory against a scene.

:func:`certify` measures an object against every limit of a scene and
returns a :class:`Certificate`.  It is deliberately a separate code path from
the planners, the smoothers and the compiled collision checker: distances come
only from the plain-numpy exact signed distances of
:mod:`trajopt.world.reference`, pruned by a broad phase of its own
(:mod:`trajopt.world.reference_index`: bounding balls in scipy k-d trees, no
compiled kernel), and the geometry (samples, derivatives) is recomputed here
from the object's own definition.

Method
------
Every object is first written as a chain of Bezier pieces ``(s0, s1, P)``
over its own parameter: a polyline as degree-1 pieces over arc length (m), a
:class:`~trajopt.core.curve.BSplineCurve` or
:class:`~trajopt.core.curve.PiecewiseBezier` as its polynomial pieces over
``s in [0, 1]``, a :class:`~trajopt.core.trajectory.SampledTrajectory` as its
Hermite cubics over time (s), recomputed here from its samples
(``P_1 = p_i + h v_i / 3``, ``P_2 = p_{i+1} - h v_{i+1} / 3``).  Each piece of
degree p is sampled uniformly in its local parameter with

.. math:: n_i = \\max\\Big(1, \\Big\\lceil \\frac{p \\max_k |P_{k+1} - P_k|}{h} \\Big\\rceil,
          \\Big\\lceil \\frac{v_{obs} \\Delta t_i}{h} \\Big\\rceil\\Big)

intervals.  By the convex-hull property of the derivative's control points,
``|c'(u)| <= p max_k |P_{k+1} - P_k|`` on the piece, so the arc between two
successive samples is at most ``h_k = p max_k |P_{k+1} - P_k| / n_i <= h``
(the chord deviation is then below ``h / 2``, which meets the
``margin / 10`` of ``spec/result.md``).  The target spacing is

- ``h = margin / 10`` when the scene has a margin, else ``h = 1e-3`` of the
  diagonal of the bounds (or the ``spacing`` argument) -- a cost, not a
  tolerance: every limit is certified between the samples too;
- raised, if needed, so that at most ``max_samples`` (200 000) intervals are
  used -- the ``spacing`` the certificate reports is the one achieved.

The samples give every figure a first value; every limit is then
*certified* for every point of the object, not only at the samples:

Clearance of straight pieces (polylines, degree-1 curves): exact
    Every obstacle kind is convex, so its signed distance ``phi`` is a convex
    function along a segment.  A moving obstacle seen from its own frame,
    ``q = x - velocity t``, with ``t`` linear along the segment (arc length
    / cruise speed), moves along a straight segment too, so the same holds.
    The segments are cut into sub-segments about as long as twice the best
    clearance so far plus the median obstacle size, and the broad phase pairs
    each only with the obstacles whose bounding ball can come closer than the
    best value (:func:`_segment_minimum`).  Per pair the minimum is found by
    a convex 1D minimisation: the closed form for balls (sphere, circle);
    golden-section search for the other kinds, bracketed by a lower bound
    from convexity (secant extensions) and the Lipschitz constant ``|q'|``,
    stopped within a tenth of ``tol_clearance`` of the pair's best value or
    of the best value over all pairs.  A path tangent to an inflated
    obstacle (clearance exactly the margin, as the planners make them) is
    thus certified, and one dipping below it anywhere is not.
Clearance of curved pieces: dense samples plus adaptive refinement
    Between successive samples phi is at least
    ``max(psi_l - sigma, psi_r - (H_k - sigma))`` for ``sigma in [0, H_k]``,
    ``H_k = h_k + v_obs tau_k`` the reach of the interval (arc bound plus
    obstacle motion during its time step ``tau_k``).  Every interval whose
    bound is below ``margin + R - tol_clearance`` is halved
    (:func:`_curve_minimum`), until a sample is below it (a true violation)
    or every bound is above it, or ``max_refine`` (200 000) new samples would
    be exceeded: then the clearance is *not certified*, a violation.
    ``psi`` is exact wherever it is below a cap just above that target, and
    the broad phase evaluates only the obstacles that can be below the cap.
Pitch, curvature, speed: Bernstein bounds, then subdivision
    (:mod:`trajopt.figure_bounds`) Each limit is a polynomial inequality on
    a piece -- ``tan^2(gamma) |c'_xy|^2 - c'_z^2 >= 0``,
    ``K^2 |c'|^6 - |c' x c''|^2 >= 0``, ``V^2 w^2 - |c'|^2 >= 0`` -- whose
    Bernstein coefficients (products of the hodograph's control points) are
    tested; pieces that fail are halved by de Casteljau until every piece
    passes (certified), a point found breaks the limit (a violation), or
    ``max_refine`` subdivisions would be exceeded (*not certified*, a
    violation).  Without a limit the figure is certified within 0.1 %.
    A trajectory's acceleration is its cubics' own ``p''``, linear per
    piece, so its maximum is exact at the piece ends.
Bounds and altitude band: convex hull, then subdivision
    The margin to the workspace box (or to the band) is concave and a curve
    piece lies in the hull of its control points, so the smallest margin of
    the control points bounds it from below (:func:`_hull_bound`; exact for
    polylines).  Only pieces failing that test are halved by de Casteljau
    until they pass, a point of the curve fails (a violation), or
    ``max_refine`` subdivisions would be exceeded (not certified).

Figures
-------
``min_clearance``
    ``min (phi(x, t) - R)`` over every point evaluated -- the samples, plus
    the points of the segment minimisation or of the refinement: the
    smallest clearance *found*, attained at ``worst["min_clearance"]``; ``phi``
    is the signed distance to the nearest obstacle surface and ``R`` the
    vehicle radius; ``+inf`` without obstacles.  Exact (within a tenth of
    ``tol_clearance``) for straight pieces.
``clearance_lower_bound``
    The *certified* lower bound of the clearance over the whole object:
    the smallest bound of all (segment, obstacle) pairs, or of all final
    intervals of the refinement.  The clearance verdict uses it.  phi is
    1-Lipschitz in space and ``v_obs``-Lipschitz in time (``v_obs`` the
    fastest obstacle).  Distances come from the reference, evaluated only
    where an obstacle's bounding ball (swept over the time window, if it
    moves) does not rule the point out.
``max_pitch_deg`` (3D only, else ``None``)
    Paper 001's ``tan(gamma) = |dz| / |d(x, y)|`` applied to the tangent
    ``c'`` of every piece, for every parameter value (a polyline: its segment
    directions; a trajectory: the Hermite velocity): the largest value found
    (samples and subdivision points), certified against the limit as above
    (``upper_bounds["max_pitch_deg"]``).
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
    ``kappa = |c' x c''| / |c'|^3`` (2D: ``|x'y'' - y'x''| / |c'|^3``) of every
    piece for every parameter value, found and certified as the pitch.  At a
    joint where the one-sided tangent directions differ by more than ``1e-9``
    rad (a corner) the curvature is unbounded and reported as ``inf``; every
    turn of a polyline is such a corner, so a polyline with any turn has
    ``max_curvature = inf``.  Parts of the object where ``|c'| <= 1e-9 max
    |c'|`` (a stationary point of the parameterisation, a trajectory at
    rest) have no tangent and are skipped for pitch and curvature.  For a
    trajectory, every Hermite piece is judged, including those with an end
    at rest (read from the polynomial: the hodograph's end coefficient
    within the noise floor).  Such a piece traces ``c(u) - P_0 = 3u^2(1-u) d +
    u^3 e`` (``d = P_2 - P_0``, ``e = P_3 - P_0``), whose curvature grows like
    ``1/u`` at the rest end unless the piece is straight, even when the
    samples come from a smooth path (an artefact of the interpolant, not of
    the path).  So the *rest-end neighbourhood* ``[0, u_d]``, where the path
    stays within ``delta = max(tol_clearance, REST_RTOL |e|)`` of its tangent
    line at the rest point (exactly ``u^3 |e_perp| <= delta``), is judged by
    its exact turn ``theta = angle(d, c'(u_d))``: it meets the limit ``K``
    when ``theta <= 2 arccos(1 / (1 + K delta)) + arccos(1 - K delta)`` (the
    corner a radius-``1/K`` arc rounds within ``delta``, plus the turn of a
    path of curvature ``<= K`` that stays within ``delta`` of its tangent),
    and its curvature figure is the least such ``K`` (:func:`_rest_curvature`).
    The allowance depends on ``K delta`` alone, not on the neighbourhood's
    length (about ``3 sqrt(2 K delta)`` rad when small): a hook or a turn at
    rest (``theta`` up to ``pi`` at a cusp, figure about ``0.6 / delta``) is a
    violation however long the piece, the interpolant's ``1/u`` is not.  The rest ``[u_d, 1]`` of
    the piece is certified pointwise like any piece (:func:`_rest_end`).
    The pitch of the tangent at a rest end (its limit ``d``) counts as a
    value found; corners at rest samples count as corners.  A stop inside a
    piece where the tangent reverses (a cusp: ``c'`` vanishes there, so the
    curvature test has no tangent to judge) is found by :func:`_first_cusp`
    and reported as ``inf``.
``max_speed``, ``max_accel`` (trajectories only, else ``None``)
    The Hermite interpolant's own: ``max |p'(t)|`` certified for every ``t``,
    and ``max |p''(t)|``, exact (``p''`` is linear on each cubic piece).  The
    stored velocities define the interpolant; the stored accelerations do
    not, and are compared with it: ``stored_accel_error`` is the largest
    distance from a stored ``a_i`` to the segment between the one-sided
    ``p''(t_i-)`` and ``p''(t_i+)``.
``bounds_margin``, ``altitude_margin`` (and their ``*_lower_bound``)
    ``min min(x - lo, hi - x)`` over all axes (>= 0 inside the workspace box)
    and ``min min(z - H_min, H_max - z)`` (must be > 0: the band is open), for
    the centre of the vehicle, as the collision checker: the smallest value
    found (samples, subdivision points) and the certified lower bound.
``start_error``, ``goal_error``
    Distances of the first and last point from the scene's start and goal.

Timing of moving obstacles
--------------------------
A trajectory is timed by its own ``t``.  A polyline or curve is flown at
``vehicle.cruise_speed``: ``t_k`` = arc length along the samples / cruise
speed (for a polyline: exactly its arc length), linear in the parameter
between successive samples -- the times of the refinement's new samples are
interpolated so.  When obstacles move and the scene has no cruise speed, a path has no
timing at all: the clearance is then measured at ``t = 0`` only and the
certificate is *not ok* (violation ``timing: ...``) -- certify a trajectory
instead.  Static obstacles ignore time.

Limits and tolerances
---------------------
``ok`` holds only when every limit of the scene holds, judged on the
certified bounds.  No tolerance depends on the size of the workspace: with
``r = margin + R`` and ``u = ULPS ulp(x_max)`` (64 ulps of the largest
``|coordinate|`` of the object: its rounding), :func:`tolerances` gives

- clearance: ``clearance_lower_bound >= margin - tol_clearance``, with
  ``tol_clearance = 1e-9 r + u`` for straight pieces (the minimisation itself
  stops within a tenth of it, so a path tangent to an inflated obstacle
  passes) and ``1e-4 r + u`` for curved pieces and trajectories (the
  refinement reaches it with intervals of about ``2 tol_clearance``);
- ``bounds_lower_bound >= -u`` (``x_max`` including the bounds);
  ``altitude_lower_bound > 0`` (the band is open: no tolerance);
- pitch, turn, curvature (``<= 1 / min_turn_radius``), speed, acceleration
  ``<= limit (1 + 1e-9)``, on the certified ``upper_bounds``;
- start and goal errors ``<= 1e-6 r + u``; a timed clearance when obstacles
  move;
- trajectories: ``stored_accel_error <= 1e-2 max_accel + 24 u / min(h)^2``
  (the stored accelerations within 1 % of the interpolant's peak, plus
  rounding).

When a sample (or minimiser, or subdivision point) itself breaks a limit the
violation names it (``min_clearance 180.2 < margin 200``); when none does but
the bound still fails after ``max_refine`` refinements, it says the limit
``could not be certified``.  A limit the scene leaves ``null`` is not
checked, nor are speed and acceleration of a geometric object (see
:func:`trajopt.results.check_result` for a result file).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from trajopt.core.bspline_ops import split_bezier
from trajopt.core.curve import BSplineCurve, PiecewiseBezier, bernstein
from trajopt.core.errors import InvalidParameterError
from trajopt.core.path import Path
from trajopt.core.trajectory import SampledTrajectory
from trajopt.core.verdict import Violation
from trajopt.figure_bounds import FigureBound, max_curvature, max_pitch, noise_floor
from trajopt.figure_bounds import max_accel as fb_max_accel
from trajopt.figure_bounds import max_speed as fb_max_speed
from trajopt.world.obstacles import Sphere
from trajopt.world.reference import signed_distance
from trajopt.world.reference_index import ReferenceIndex

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.world.obstacles import Obstacle
    from trajopt.world.scene import Scene

__all__ = [
    "MAX_REFINE",
    "MAX_SAMPLES",
    "Certificate",
    "Violation",
    "certify",
    "combine",
    "default_spacing",
    "tolerances",
]

#: Default cap on the number of sampling intervals.
MAX_SAMPLES = 200_000
#: A joint whose one-sided tangents differ by more than this (rad) is a corner.
CORNER_RAD = 1e-9
#: Default cap on the samples (or subdivisions) added by the adaptive refinement.
MAX_REFINE = 200_000
#: Tolerances (see :func:`tolerances`): relative to ``margin + vehicle.radius`` ...
#: ... for the clearance of straight pieces (exact minimisation, stopped within a tenth of it),
CLEARANCE_RTOL = 1e-9
#: ... for the clearance of curved pieces and trajectories (sampling with adaptive refinement),
CURVE_CLEARANCE_RTOL = 1e-4
#: Rest-end neighbourhood of a trajectory piece: where its path stays within
#: ``max(tol_clearance, REST_RTOL |P_3 - P_0|)`` of the tangent line at the rest point.
REST_RTOL = 1e-3
#: ... for the start and goal errors;
ENDPOINT_RTOL = 1e-6
#: plus, for every length compared, this many ulps of the largest |coordinate| involved.
ULPS = 64
#: Pitch, turn, curvature, speed and acceleration: relative to the limit.
LIMIT_RTOL = 1e-9
#: Stored accelerations of a trajectory against its interpolant's: relative to its peak.
STORED_ACCEL_RTOL = 1e-2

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

    The verdict is ``violation_details``, one
    :class:`~trajopt.core.verdict.Violation` per broken limit; ``ok`` and
    ``violations`` (its messages) follow from it, and the constructor refuses
    a certificate where they disagree.

    Attributes
    ----------
    ok : bool
        True only when every limit of the scene holds (``violation_details`` empty).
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
        One short line per broken limit, e.g. ``"min_clearance 180.2 < margin 200"``:
        the messages of ``violation_details``, in the same order.
    violation_details : tuple of Violation
        The verdict as values: limit (of the stable vocabulary
        :data:`trajopt.core.verdict.LIMITS`), value, bound, where, and whether
        the violation is established (``certified``) or the limit merely could
        not be certified.
    clearance_lower_bound : float
        Certified lower bound of the clearance over the whole object (m); the
        clearance verdict is ``clearance_lower_bound >= margin - tol_clearance``.
    spacing : float
        Achieved bound ``h`` on the arc length between successive dense samples (m).
    n_samples : int
        Number of distinct dense sample points.
    n_refined : int
        Extra evaluations made to certify: points of the exact segment
        minimisation, samples of the adaptive refinement, de Casteljau
        subdivisions of the bounds and altitude tests.
    bounds_margin : float
        Smallest distance to the faces of the workspace box found on the
        object (negative outside).
    bounds_lower_bound : float
        Certified lower bound of that distance over the whole object.
    altitude_margin : float or None
        Smallest distance to the altitude band found (must be > 0); ``None``
        without a band.
    altitude_lower_bound : float or None
        Certified lower bound of that distance over the whole object.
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
    upper_bounds : dict
        Certified upper bound of ``max_pitch_deg``, ``max_curvature``,
        ``max_speed`` and ``max_accel`` over every point of the object (each
        key present when the figure is): the limit when it is certified to
        hold, the largest value found times ``1 + 1e-3`` without a limit,
        ``inf`` when the refinement did not conclude.
    stored_accel_error : float or None
        Trajectories: the largest distance (m/s^2) from a stored acceleration
        to the Hermite interpolant's own at that sample (``None`` otherwise).
    """

    ok: bool
    min_clearance: float
    max_pitch_deg: float | None
    max_turn_deg: float
    max_curvature: float
    max_speed: float | None
    max_accel: float | None
    violations: list[str]
    violation_details: tuple[Violation, ...]
    clearance_lower_bound: float
    spacing: float
    n_samples: int
    n_refined: int
    bounds_margin: float
    bounds_lower_bound: float
    altitude_margin: float | None
    altitude_lower_bound: float | None
    start_error: float
    goal_error: float
    kind: str
    timing: str
    worst: dict[str, dict[str, Any]]
    limits: dict[str, Any]
    upper_bounds: dict[str, float] = field(default_factory=dict)
    stored_accel_error: float | None = None

    def __post_init__(self) -> None:
        details = tuple(self.violation_details)
        if not all(isinstance(v, Violation) for v in details):
            raise InvalidParameterError("Certificate.violation_details: must be Violation objects")
        object.__setattr__(self, "violation_details", details)
        if list(self.violations) != [v.message for v in details]:
            raise InvalidParameterError(
                "Certificate.violations: must be the messages of violation_details, got "
                f"{list(self.violations)!r}"
            )
        if bool(self.ok) == bool(details):
            raise InvalidParameterError(
                f"Certificate.ok: must be {not details} with {len(details)} violation(s), "
                f"got {self.ok!r}"
            )

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Certificate:
        """Inverse of :meth:`to_dict` (a certificate as ``trajopt plan`` writes it).

        Raises
        ------
        InvalidParameterError
            If a field is missing, a violation is malformed, or ``ok`` and
            ``violations`` disagree with ``violation_details``.
        """
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [n for n in names if n not in d]
        if missing:
            raise InvalidParameterError(f"certificate.{missing[0]}: required key is missing")
        values = {n: d[n] for n in names}
        values["violations"] = messages = list(d["violations"])
        raw = list(d["violation_details"])
        if len(raw) == len(messages):  # a file may leave the messages to ``violations``
            pairs = zip(raw, messages, strict=True)
            raw = [v if "message" in v else {**v, "message": m} for v, m in pairs]
        values["violation_details"] = tuple(Violation.from_dict(v) for v in raw)
        values["worst"] = {k: dict(v) for k, v in d["worst"].items()}
        values["limits"] = dict(d["limits"])
        return cls(**values)

    def with_violations(self, extra: Sequence[Violation]) -> Certificate:
        """A copy with ``extra`` violations appended (and ``ok`` false if there are any)."""
        details = (*self.violation_details, *extra)
        return dataclasses.replace(
            self,
            ok=not details,
            violations=[v.message for v in details],
            violation_details=details,
        )

    def verdicts(self) -> dict[str, str]:
        """The verdict on every limit the scene sets, in table order.

        Returns
        -------
        dict
            ``{limit: verdict}`` over the vocabulary of
            :data:`trajopt.core.verdict.LIMITS`; verdict ``"ok"`` (certified to
            hold for every point), ``"violated"`` (a point breaks it),
            ``"not certified"`` (no point breaks it but it could not be
            certified) or ``"not checked"`` (the object has no such figure:
            speed of a geometric path under :func:`certify`).  Limits the scene
            leaves ``null`` are absent.
        """
        out: dict[str, str] = {}
        for v in self.violation_details:
            if out.get(v.limit) != "violated":
                out[v.limit] = v.verdict
        rows: dict[str, list[bool | None]] = {}
        for row in _checks(self):
            if row.ok is not None or row.limit_text != "-":
                rows.setdefault(row.limit, []).append(row.ok)
        ordered: dict[str, str] = {}
        for limit, oks in rows.items():
            if limit in out:
                ordered[limit] = out.pop(limit)
            elif all(ok is True for ok in oks):
                ordered[limit] = "ok"
            elif any(ok is False for ok in oks):  # pragma: no cover - a failed row has a violation
                ordered[limit] = "violated"
            else:
                ordered[limit] = "not checked"
        ordered.update(out)
        return ordered

    def to_dict(self) -> dict[str, Any]:
        """The ``certificate`` object of ``spec/result.md`` plus the extras.

        ``violation_details`` is written as a list of
        :meth:`~trajopt.core.verdict.Violation.to_dict` objects.  Non-finite
        floats stay Python floats (``inf``); :func:`trajopt.results.write_result`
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
            "violation_details": [v.to_dict() for v in self.violation_details],
            "clearance_lower_bound": self.clearance_lower_bound,
            "spacing": self.spacing,
            "n_samples": self.n_samples,
            "n_refined": self.n_refined,
            "bounds_margin": self.bounds_margin,
            "bounds_lower_bound": self.bounds_lower_bound,
            "altitude_margin": self.altitude_margin,
            "altitude_lower_bound": self.altitude_lower_bound,
            "start_error": self.start_error,
            "goal_error": self.goal_error,
            "kind": self.kind,
            "timing": self.timing,
            "worst": {k: dict(v) for k, v in self.worst.items()},
            "limits": dict(self.limits),
            "upper_bounds": dict(self.upper_bounds),
            "stored_accel_error": self.stored_accel_error,
        }

    def summary_rows(self) -> list[tuple[str, str, str, str]]:
        """Rows ``(figure, value, limit, verdict)`` for a table.

        The verdict is ``ok``, ``VIOLATED`` (a point breaks the limit),
        ``NOT CERTIFIED`` (the limit could not be certified: see
        :attr:`Violation.certified`) or ``-`` (the scene sets no limit for the
        figure, or the object has no such figure and no violation names it).
        """
        by_limit: dict[str, list[Violation]] = {}
        for v in self.violation_details:
            by_limit.setdefault(v.limit, []).append(v)
        rows = []
        seen: set[str] = set()
        for row in _checks(self):
            if row.ok is True:
                verdict = "ok"
            elif row.ok is False:
                named = row.violation is not None and not row.violation.certified
                verdict = "NOT CERTIFIED" if named else "VIOLATED"
            elif row.limit in by_limit and row.limit not in seen:
                # e.g. a speed limit with no trajectory to check it against (check_result)
                certified = any(v.certified for v in by_limit[row.limit])
                verdict = "VIOLATED" if certified else "NOT CERTIFIED"
            else:
                verdict = "-"
            seen.add(row.limit)
            rows.append((row.figure, row.value, row.limit_text, verdict))
        rows.append(("samples", f"{self.n_samples} (spacing {_fmt(self.spacing)} m)", "", "-"))
        rows.append(("refinements", str(self.n_refined), "", "-"))
        return rows


def _fmt(x: float | None) -> str:
    if x is None:
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.6g}"


class _Check(NamedTuple):
    """One row of the verdict: a figure judged against one limit of the vocabulary."""

    figure: str  #: row name (a field of the certificate, or ``timing``)
    limit: str  #: the limit it judges (:data:`trajopt.core.verdict.LIMITS`)
    value: str  #: the figure, as text
    limit_text: str  #: the limit, as text; ``"-"`` when the scene sets none
    ok: bool | None  #: ``None``: not judged (no limit, or no such figure for this object)
    violation: Violation | None  #: set when ``ok`` is False (``None``: reported by another row)


def _checks(c: Certificate | dict[str, Any]) -> list[_Check]:
    """Every figure judged against its limit, with the :class:`Violation` of each failed one."""
    f = c if isinstance(c, dict) else c.__dict__
    lim = f["limits"]
    worst = f["worst"]
    out: list[_Check] = []

    def at_most(name: str, value: float | None, limit: float | None, label: str) -> None:
        if value is None:
            # Not computable from this object (speed of a geometric path): the
            # limit is shown; whether it counts is decided by the caller
            # (``results.check_result`` adds a violation when no trajectory exists).
            text = "-" if limit is None else f"<= {_fmt(limit)}"
            out.append(_Check(name, name, "-", text, None, None))
            return
        if limit is None:
            out.append(_Check(name, name, _fmt(value), "-", None, None))
            return
        ok = bool(value <= limit * (1.0 + LIMIT_RTOL))
        msg = f"{name} {_fmt(value)} > {label} {_fmt(limit)}"
        bad = None if ok else Violation(name, value, limit, worst.get(name), True, msg)
        out.append(_Check(name, name, _fmt(value), f"<= {_fmt(limit)}", ok, bad))

    margin, tol = lim["margin"], lim["tol_clearance"]
    mc, lb = f["min_clearance"], f["clearance_lower_bound"]
    found = bool(mc >= margin - tol)
    out.append(
        _Check(
            "min_clearance",
            "clearance",
            _fmt(mc),
            f">= {_fmt(margin)} (margin)",
            found,
            None
            if found
            else Violation(
                "clearance",
                mc,
                margin,
                worst.get("min_clearance"),
                True,
                f"min_clearance {_fmt(mc)} < margin {_fmt(margin)}",
            ),
        )
    )
    # the verdict: the certified bound; its own violation only when no point already breaks it
    certified = bool(lb >= margin - tol)
    out.append(
        _Check(
            "clearance_lower_bound",
            "clearance",
            _fmt(lb),
            f">= {_fmt(margin)} - {_fmt(tol)}",
            certified,
            None
            if certified or not found
            else Violation(
                "clearance",
                lb,
                margin,
                None,
                False,
                f"clearance: could not be certified: lower bound {_fmt(lb)} < margin "
                f"{_fmt(margin)} - {_fmt(tol)} after {f['n_refined']} refinements "
                f"(cap {lim['max_refine']})",
            ),
        )
    )
    at_most("max_pitch_deg", f["max_pitch_deg"], lim["max_pitch_deg"], "max_pitch_deg")
    at_most("max_turn_deg", f["max_turn_deg"], lim["max_turn_deg"], "max_turn_deg")
    at_most("max_curvature", f["max_curvature"], lim["max_curvature"], "1/min_turn_radius")
    at_most("max_speed", f["max_speed"], lim["max_speed"], "max_speed")
    at_most("max_accel", f["max_accel"], lim["max_accel"], "max_accel")
    for name in ("max_pitch_deg", "max_curvature", "max_speed", "max_accel"):
        value, limit, ub = f[name], lim[name], f.get("upper_bounds", {}).get(name)
        if value is None or limit is None or ub is None or value > limit * (1.0 + LIMIT_RTOL):
            continue  # no figure, no limit, or already a violation of its own
        if ub > limit * (1.0 + LIMIT_RTOL) * (1.0 + 1e-12):  # a row only when the bound fails
            msg = f"{name}: could not be certified <= {_fmt(limit)} (cap {lim['max_refine']})"
            bad = Violation(name, ub, limit, None, False, msg)
            out.append(
                _Check(f"{name}_upper_bound", name, _fmt(ub), f"<= {_fmt(limit)}", False, bad)
            )
    err, tol_a = f.get("stored_accel_error"), lim.get("tol_stored_accel")
    if err is not None and tol_a is not None:
        where = worst.get("stored_accel")
        t_a = (where or {}).get("time")
        ok = bool(err <= tol_a)
        msg = f"stored_accel: {_fmt(err)} m/s^2 from the interpolant's at t = {_fmt(t_a)}"
        bad = None if ok else Violation("stored_accel", err, tol_a, where, True, msg)
        out.append(
            _Check("stored_accel_error", "stored_accel", _fmt(err), f"<= {_fmt(tol_a)}", ok, bad)
        )
    bm, bl, tol_b = f["bounds_margin"], f["bounds_lower_bound"], lim["tol_bounds"]
    where = worst.get("bounds")
    ok = bool(bl >= -tol_b)
    if ok:
        bad = None
    elif bm < -tol_b:
        point = None if where is None else where.get("point")
        msg = f"bounds: outside the workspace by {_fmt(-bm)} at {_fmt_point(point)}"
        bad = Violation("bounds", bm, 0.0, where, True, msg)
    else:
        msg = (
            f"bounds: could not be certified: lower bound {_fmt(bl)} < -{_fmt(tol_b)} "
            f"(cap {lim['max_refine']})"
        )
        bad = Violation("bounds", bl, 0.0, None, False, msg)
    out.append(_Check("bounds_margin", "bounds", _with_bound(bm, bl), ">= 0", ok, bad))
    am, al = f["altitude_margin"], f["altitude_lower_bound"]
    if am is None or al is None:
        out.append(_Check("altitude_margin", "altitude", "-", "-", None, None))
    else:
        band = lim["altitude"]
        where = worst.get("altitude")
        ok = bool(al > 0.0)
        if ok:
            bad = None
        elif am <= 0.0:
            z = (where or {}).get("point", [math.nan])[-1]
            msg = f"altitude: z {_fmt(z)} not in ({_fmt(band[0])}, {_fmt(band[1])})"
            bad = Violation("altitude", am, 0.0, where, True, msg)
        else:
            msg = (
                f"altitude: could not be certified: lower bound {_fmt(al)} <= 0 "
                f"(cap {lim['max_refine']})"
            )
            bad = Violation("altitude", al, 0.0, None, False, msg)
        out.append(_Check("altitude_margin", "altitude", _with_bound(am, al), "> 0", ok, bad))
    tol_e = lim["tol_endpoint"]
    for end in ("start", "goal"):
        e = f[f"{end}_error"]
        ok = bool(e <= tol_e)
        msg = f"{end}: {_fmt(e)} m from the scene {end}"
        bad = None if ok else Violation(end, e, tol_e, None, True, msg)
        out.append(_Check(f"{end}_error", end, _fmt(e), f"<= {_fmt(tol_e)}", ok, bad))
    if lim["moving_obstacles"]:
        timed = f["timing"] != "untimed"
        msg = (
            f"timing: {lim['moving_obstacles']} moving obstacle(s) and no vehicle.cruise_speed "
            "to time a path: clearance at t = 0 only"
        )
        bad = None if timed else Violation("timing", None, None, None, False, msg)
        out.append(_Check("timing", "timing", f["timing"], "timed", timed, bad))
    return out


def _with_bound(value: float, lower: float) -> str:
    """``"600"``, or ``"600 (>= 599.2)"`` when the certified bound is below the value found."""
    text = _fmt(value)
    return text if _fmt(lower) == text else f"{text} (>= {_fmt(lower)})"


def _fmt_point(p: Sequence[float] | None) -> str:
    return "?" if p is None else "[" + ", ".join(_fmt(float(x)) for x in p) + "]"


def _finish(figures: dict[str, Any]) -> Certificate:
    """Judge measured figures against their limits and build the certificate."""
    details = tuple(
        row.violation for row in _checks(figures) if row.ok is False and row.violation is not None
    )
    return Certificate(
        ok=not details,
        violations=[v.message for v in details],
        violation_details=details,
        **figures,
    )


def _max_opt(a: float | None, b: float | None) -> float | None:
    if a is None:
        return b
    if b is None:
        return a
    return max(a, b)


def _min_opt(a: float | None, b: float | None) -> float | None:
    if a is None:
        return b
    if b is None:
        return a
    return min(a, b)


def combine(geometry: Certificate, motion: Certificate) -> Certificate:
    """Join the certificates of a curve and of the trajectory that flies it.

    Every ``max_*`` figure, error and sample count is the worse (or the sum)
    of both; margins and their lower bounds are the smaller.  The clearance
    is the smaller of both when obstacles are static, and its lower bound
    (with the tolerance it is judged with) that of the side closer to failing,
    i.e. the smaller ``clearance_lower_bound - (margin - tol_clearance)``
    (the smaller bound when both use the same tolerance); when obstacles move
    and ``motion`` is a trajectory, both come from ``motion`` alone, since
    its timing is the one flown (a cruise-speed or missing timing of the
    curve says nothing about it).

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
    limits = dict(a.limits)
    if motion_clearance:
        bound = b
    else:  # the side closer to failing its own tolerance (the smaller bound when they agree)
        bound = min(
            (a, b),
            key=lambda c: (
                c.clearance_lower_bound - (c.limits["margin"] - c.limits["tol_clearance"])
            ),
        )
    fields["clearance_lower_bound"] = bound.clearance_lower_bound
    limits["tol_clearance"] = bound.limits["tol_clearance"]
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
        fields[name] = _min_opt(va, vb)
        pick = b if (va is None or (vb is not None and vb < va)) else a
        if key in pick.worst:
            worst[key] = pick.worst[key]
    for name in ("bounds_lower_bound", "altitude_lower_bound"):
        fields[name] = _min_opt(getattr(a, name), getattr(b, name))
    fields["start_error"] = max(a.start_error, b.start_error)
    fields["goal_error"] = max(a.goal_error, b.goal_error)
    fields["spacing"] = max(a.spacing, b.spacing)
    fields["n_samples"] = a.n_samples + b.n_samples
    fields["n_refined"] = a.n_refined + b.n_refined
    fields["kind"] = f"{a.kind}+{b.kind}"
    for key in ("tol_bounds", "tol_endpoint"):  # each side's own rounding allowance
        limits[key] = max(a.limits[key], b.limits[key])
    ub = {
        k: max(a.upper_bounds.get(k, -math.inf), b.upper_bounds.get(k, -math.inf))
        for k in {**a.upper_bounds, **b.upper_bounds}
    }
    fields["upper_bounds"] = ub
    sides = [c for c in (a, b) if c.stored_accel_error is not None]
    side = max(
        sides, key=lambda c: c.stored_accel_error - c.limits["tol_stored_accel"], default=None
    )
    fields["stored_accel_error"] = None if side is None else side.stored_accel_error
    limits["tol_stored_accel"] = None if side is None else side.limits["tol_stored_accel"]
    if side is not None and "stored_accel" in side.worst:
        worst["stored_accel"] = side.worst["stored_accel"]
    fields["worst"] = worst
    fields["limits"] = limits
    return _finish(fields)


# ---------------------------------------------------------------------------------------------
# Sampling
# ---------------------------------------------------------------------------------------------
def _hermite_pieces(tr: SampledTrajectory) -> Pieces:
    """The Hermite cubics of a trajectory, recomputed here from its samples (class docstring).

    ``P_0 = p_i, P_1 = p_i + h v_i / 3, P_2 = p_{i+1} - h v_{i+1} / 3, P_3 = p_{i+1}``.
    """
    t, p, v = tr.t, tr.position, tr.velocity
    h = np.diff(t)[:, None]
    ctrl = np.stack([p[:-1], p[:-1] + h * v[:-1] / 3.0, p[1:] - h * v[1:] / 3.0, p[1:]], axis=1)
    return [(float(t[i]), float(t[i + 1]), ctrl[i]) for i in range(len(t) - 1)]


def _as_pieces(obj: Any, dim: int) -> tuple[str, Pieces, np.ndarray | None, float]:
    """``(kind, Bezier pieces, lone point, xmax)``.

    ``lone point`` only for a polyline of one point; ``xmax`` is the largest
    ``|coordinate|`` of the object's points and control points (the local
    coordinate magnitude the rounding tolerances are made of).  Polyline
    segments no longer than ``ULPS`` ulps of ``xmax`` are dropped.
    """
    if isinstance(obj, SampledTrajectory):
        kind, pieces, d = "trajectory", _hermite_pieces(obj), obj.dim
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
        eps = ULPS * float(np.spacing(float(np.abs(w).max())))
        seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        pieces = [
            (float(arc[i]), float(arc[i + 1]), w[i : i + 2])
            for i in range(len(seg))
            if seg[i] > eps
        ]
        if d == dim and not pieces:
            return kind, [], w[:1], float(np.abs(w).max())
    if d != dim:
        raise InvalidParameterError(f"certify: the object is {d}D but the scene is {dim}D")
    xmax = max((float(np.abs(c).max()) for _, _, c in pieces), default=0.0)
    return kind, pieces, None, xmax


def _end_directions(ctrl: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit tangent directions at both ends of Bezier pieces ``(P, p + 1, d)``.

    At ``u = 0`` the first non-vanishing derivative is along the first
    ``P_k - P_0`` that is not zero; likewise ``P_p - P_{p-k}`` at ``u = 1``.

    Returns
    -------
    start, end : (P, d) unit vectors (rows of a point piece are meaningless)
    live : (P,) bool, False for a piece that is a single point
    """
    m = ctrl.shape[0]
    fwd = ctrl[:, 1:] - ctrl[:, :1]  # P_k - P_0, k = 1..p
    bwd = ctrl[:, -1:] - ctrl[:, -2::-1]  # P_p - P_{p-k}, k = 1..p
    nf, nb = np.linalg.norm(fwd, axis=2), np.linalg.norm(bwd, axis=2)
    kf, kb = np.argmax(nf > eps, axis=1), np.argmax(nb > eps, axis=1)
    rows = np.arange(m)
    live = nf[rows, kf] > eps
    with np.errstate(divide="ignore", invalid="ignore"):
        start = fwd[rows, kf] / nf[rows, kf][:, None]
        end = bwd[rows, kb] / nb[rows, kb][:, None]
    return start, end, live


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
    all_piece: np.ndarray  # (M,) piece of every sample
    all_u: np.ndarray  # (M,) its local parameter
    d1: np.ndarray  # (M, d) derivative w.r.t. the parameter
    d2: np.ndarray
    spacing: float
    piece: np.ndarray  # (N,) piece of each distinct sample
    u: np.ndarray  # (N,) its local parameter in [0, 1]
    ctrl: np.ndarray  # (P, p + 1, d) control points of the pieces
    s0: np.ndarray  # (P,) start parameter of each piece
    width: np.ndarray  # (P,) parameter width of each piece
    speed: np.ndarray  # (P,) bound of |dc/du| on each piece: p max_k |P_{k+1} - P_k|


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
    return _Dense(
        pts[keep],
        param[keep],
        step,
        param,
        pts,
        piece,
        u,
        d1,
        d2,
        float(step.max()),
        piece[keep],
        u[keep],
        ctrl,
        s0,
        width,
        arc,
    )


def _nearest(
    obstacles: Sequence[Obstacle],
    pts: np.ndarray,
    times: np.ndarray | None,
    index: ReferenceIndex | None = None,
) -> tuple[float, int, int]:
    """Smallest signed distance over all points and obstacles: ``(value, point, obstacle)``.

    Exact, by :func:`trajopt.world.reference.signed_distance`, evaluated only
    where the broad phase of :class:`~trajopt.world.reference_index.ReferenceIndex`
    (bounding balls, moving obstacles swept over their time window) cannot
    rule an obstacle out.  Moving obstacles are handled in their own frame,
    ``q = x - velocity t``; ``times=None`` means ``t = 0``.
    """
    index = ReferenceIndex(obstacles) if index is None else index
    return index.global_min(pts, times)


def _ball_segment(
    center: np.ndarray, radius: np.ndarray, qa: np.ndarray, qb: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact ``(min_u phi, argmin u)`` of balls over segments ``qa + u (qb - qa)``, closed form.

    ``phi = |x - c| - r`` is smallest at the point of the segment nearest to
    ``c``; one ball per row (``center`` (m, d), ``radius`` (m,)).
    """
    e = qb - qa
    len2 = np.einsum("ij,ij->i", e, e)
    w = center - qa
    u = np.clip(np.einsum("ij,ij->i", w, e) / np.where(len2 > 0.0, len2, 1.0), 0.0, 1.0)
    value = np.linalg.norm(qa + u[:, None] * e - center, axis=1) - radius
    return value, u


def _bracket_lower_bound(
    a: np.ndarray,
    c: np.ndarray,
    d: np.ndarray,
    b: np.ndarray,
    fa: np.ndarray,
    fc: np.ndarray,
    fd: np.ndarray,
    fb: np.ndarray,
    lip: np.ndarray,
) -> np.ndarray:
    """Lower bound of a convex, ``lip``-Lipschitz ``f`` on ``[a, b]`` from its values at ``a < c < d < b``.

    On each of ``[a, c]``, ``[c, d]``, ``[d, b]`` the larger of two valid bounds:
    the Lipschitz cone of the interval's ends, ``(f_l + f_r - lip (r - l)) / 2``,
    and the extension of the neighbouring secants (a convex function lies
    above every secant line outside the secant's interval): the ``(c, d)``
    secant on ``[a, c]`` and ``[d, b]``; the larger of the ``(a, c)`` and
    ``(d, b)`` secants on ``[c, d]``, a convex piecewise-linear function
    whose minimum is at an end or at the crossing.  Near a smooth minimum the
    secant bound converges with the square of the bracket, at a kink or a
    plateau it is exact.
    """
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        s_ac = (fc - fa) / (c - a)
        s_cd = (fd - fc) / (d - c)
        s_db = (fb - fd) / (b - d)
        low1 = np.fmax(fc - np.fmax(s_cd, 0.0) * (c - a), 0.5 * (fa + fc - lip * (c - a)))
        low3 = np.fmax(fd + np.fmin(s_cd, 0.0) * (b - d), 0.5 * (fd + fb - lip * (b - d)))
        gc = np.fmax(fc, fd - s_db * (d - c))
        gd = np.fmax(fc + s_ac * (d - c), fd)
        x = (fd - fc + s_ac * c - s_db * d) / (s_ac - s_db)
        cross = (s_ac < s_db) & (x > c) & (x < d)
        gx = np.where(cross, fc + s_ac * (x - c), np.inf)
        low2 = np.fmax(np.fmin(np.fmin(gc, gd), gx), 0.5 * (fc + fd - lip * (d - c)))
    low = np.fmin(np.fmin(low1, low2), low3)
    return np.fmin(low, np.fmin(np.fmin(fa, fc), np.fmin(fd, fb)))


_GOLD = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass
class _Minimum:
    """Smallest signed distance found and a certified lower bound over an object."""

    value: float  # best value found (attained at the point below)
    lower: float  # certified lower bound of phi over the whole object
    point: np.ndarray
    param: float
    time: float | None
    obstacle: int
    evaluations: int  # extra reference evaluations beyond the dense samples
    capped: bool = False


def _segment_minimum(
    obstacles: Sequence[Obstacle],
    xa: np.ndarray,
    xb: np.ndarray,
    ta: np.ndarray | None,
    tb: np.ndarray | None,
    best: tuple[float, np.ndarray, float, float | None, int],
    sa: np.ndarray,
    sb: np.ndarray,
    tol: float,
    max_iter: int = 200,
    closed_form: bool = True,
    index: ReferenceIndex | None = None,
) -> _Minimum:
    """Exact minimum of phi over straight segments ``x = xa + u (xb - xa)``, ``u in [0, 1]``.

    Every obstacle kind is convex, so its signed distance is convex along a
    line; a moving obstacle seen from its own frame,
    ``q(u) = x(u) - velocity t(u)`` with ``t`` linear along the segment, runs
    along a straight segment too, so ``phi(q(u))`` is again convex, and
    ``|q'| = |(xb - tb v) - (xa - ta v)|``-Lipschitz in ``u``.

    The segments are cut into sub-segments no longer than
    ``2 (best + median bounding radius)``, and the broad phase
    (:meth:`~trajopt.world.reference_index.ReferenceIndex.candidates`) pairs
    each sub-segment only with the obstacles whose bounding-ball bound over
    it (and its time span) is below the best value so far: every other pair
    is at least that far.  Per remaining (sub-segment, obstacle) pair:

    - balls (sphere, circle): the closed form (nearest point to the centre);
    - every other pair whose ball bound is below ``best - tol``:
      golden-section search on ``[0, 1]`` with the lower bound of
      :func:`_bracket_lower_bound`; a pair stops when that bound is within
      ``tol`` of its own best value (converged) or of the best value over all
      pairs (it cannot hold the minimum), or after ``max_iter`` steps.

    The certified lower bound is the smallest bound of all pairs (those culled
    included), hence within ``tol`` of the best value.

    Parameters
    ----------
    xa, xb : (m, d) segment ends; ta, tb : (m,) their times, or None (``t = 0``).
    best : (value, point, param, time, obstacle) already attained (the samples);
        ``value = inf`` is allowed (the segment ends are then evaluated first).
    sa, sb : (m,) object parameter at the ends (for reporting).
    closed_form : bool
        False forces the golden-section search on balls too (tests).
    index : ReferenceIndex, optional
        The broad phase over ``obstacles`` (built here when not given).
    """
    index = ReferenceIndex(obstacles) if index is None else index
    value, point, param, time, which = best
    point = np.asarray(point, dtype=float)
    lower = math.inf
    evals = 0
    if not len(index) or xa.shape[0] == 0:
        return _Minimum(value, min(lower, value), point, param, time, which, evals)
    m = xa.shape[0]
    if not math.isfinite(value):  # a finite threshold for the broad phase: the segment ends
        ends = np.concatenate([xa, xb])
        te = None if ta is None or tb is None else np.concatenate([ta, tb])
        v, k, j = index.global_min(ends, te)
        value, which, point = v, j, ends[k]
        param = float((sa if k < m else sb)[k % m])
        time = None if te is None else float(te[k])

    # -- sub-segments and their candidate obstacles -----------------------------------------
    seg_len = np.linalg.norm(xb - xa, axis=1)
    piece_len = 2.0 * (max(value, 0.0) + float(np.median(index.radii)))
    n_sub = np.ones(m, np.int64)
    if piece_len > 0.0:
        n_sub = np.clip(np.ceil(seg_len / piece_len), 1, 1 << 16).astype(np.int64)
    parent = np.repeat(np.arange(m), n_sub)
    first = np.repeat(np.cumsum(n_sub) - n_sub, n_sub)
    k_in = np.arange(parent.size) - first
    u0, u1 = k_in / n_sub[parent], (k_in + 1) / n_sub[parent]

    def lerp(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
        if a.ndim == 2:
            return a[parent] + w[:, None] * (b[parent] - a[parent])
        return a[parent] + w * (b[parent] - a[parent])

    ya, yb = lerp(xa, xb, u0), lerp(xa, xb, u1)
    ra, rb = lerp(sa, sb, u0), lerp(sa, sb, u1)
    tya = tyb = None
    if ta is not None and tb is not None:
        tya, tyb = lerp(ta, tb, u0), lerp(ta, tb, u1)
    reach = 0.5 * np.linalg.norm(yb - ya, axis=1) * (1.0 + 1e-12)
    seg, ob_of, cheap = index.candidates(0.5 * (ya + yb), value, reach=reach, ta=tya, tb=tyb)

    def where(k: int, u: float) -> tuple[np.ndarray, float, float | None]:
        p = ya[k] + u * (yb[k] - ya[k])
        s = float(ra[k] + u * (rb[k] - ra[k]))
        t = None if tya is None or tyb is None else float(tya[k] + u * (tyb[k] - tya[k]))
        return p, s, t

    vel = index.velocities[ob_of]
    qa = ya[seg] if tya is None else ya[seg] - tya[seg, None] * vel
    qb = yb[seg] if tyb is None else yb[seg] - tyb[seg, None] * vel
    ball = np.array([isinstance(obstacles[j], Sphere) for j in range(len(obstacles))])
    if closed_form and np.any(ball[ob_of]):
        rows = np.flatnonzero(ball[ob_of])
        uniq, inv = np.unique(ob_of[rows], return_inverse=True)
        centers = np.array([obstacles[int(j)].center for j in uniq])[inv]
        radii = np.array([obstacles[int(j)].radius for j in uniq])[inv]
        vals, u = _ball_segment(centers, radii, qa[rows], qb[rows])
        k = int(np.argmin(vals))
        lower = min(lower, float(vals[k]))
        if vals[k] < value:
            value, which = float(vals[k]), int(ob_of[rows[k]])
            point, param, time = where(int(seg[rows[k]]), float(u[k]))
        generic = ~ball[ob_of]
    else:
        generic = np.ones(seg.size, bool)
    keep = generic & (cheap < value - tol)
    culled = generic & ~keep
    if np.any(culled):
        lower = min(lower, float(cheap[culled].min()))
    if not np.any(keep):
        return _Minimum(value, min(lower, value), point, param, time, which, evals)
    seg, ob_of = seg[keep], ob_of[keep]
    qa = qa[keep]
    e = qb[keep] - qa
    lip = np.linalg.norm(e, axis=1)

    def evaluate(u: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """phi at ``u`` for the pairs ``rows`` (sorted by obstacle), one reference call per obstacle."""
        out = np.empty(rows.size)
        obs = ob_of[rows]
        cuts = np.flatnonzero(np.diff(obs)) + 1
        for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, rows.size], strict=True):
            r = rows[lo:hi]
            q = qa[r] + u[lo:hi, None] * e[r]
            out[lo:hi] = signed_distance(obstacles[int(obs[lo])], q, 0.0)
        return out

    n = seg.size
    rows = np.arange(n)
    a, b = np.zeros(n), np.ones(n)
    c, d = np.full(n, 1.0 - _GOLD), np.full(n, _GOLD)
    f4 = evaluate(np.stack([a, c, d, b], axis=1).ravel(), np.repeat(rows, 4)).reshape(n, 4)
    fa, fc, fd, fb = f4[:, 0], f4[:, 1], f4[:, 2], f4[:, 3]
    evals += 4 * n
    for it in range(max_iter + 1):
        us = np.stack([a, c, d, b])
        fs = np.stack([fa, fc, fd, fb])
        k4 = np.argmin(fs, axis=0)
        own = fs[k4, np.arange(rows.size)]
        i = int(np.argmin(own))
        if own[i] < value:
            r = int(rows[i])
            value, which = float(own[i]), int(ob_of[r])
            point, param, time = where(int(seg[r]), float(us[k4[i], i]))
        low = _bracket_lower_bound(a, c, d, b, fa, fc, fd, fb, lip[rows])
        done = (own - low <= tol) | (low >= value - tol)
        if it == max_iter:
            done[:] = True
        if np.any(done):
            lower = min(lower, float(low[done].min()))
            live = ~done
            rows, a, b, c, d = rows[live], a[live], b[live], c[live], d[live]
            fa, fb, fc, fd = fa[live], fb[live], fc[live], fd[live]
        if rows.size == 0:
            break
        left = fc <= fd  # the minimum lies in [a, d]
        a_new = np.where(left, a, c)
        b_new = np.where(left, d, b)
        fa, fb = np.where(left, fa, fc), np.where(left, fd, fb)
        width = b_new - a_new
        u_new = np.where(left, b_new - _GOLD * width, a_new + _GOLD * width)
        f_new = evaluate(u_new, rows)
        evals += rows.size
        c, d = np.where(left, u_new, d), np.where(left, c, u_new)
        fc, fd = np.where(left, f_new, fd), np.where(left, fc, f_new)
        a, b = a_new, b_new
    return _Minimum(value, min(lower, value), point, param, time, which, evals)


def _interval_lower_bound(left: np.ndarray, right: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """Lower bound of phi on an interval from lower bounds at its ends and its reach ``H``.

    phi is 1-Lipschitz along the arc and ``v_obs``-Lipschitz in time, and a
    point of the interval is ``sigma`` from the left end and at most
    ``H - sigma`` from the right one in that sense, so phi is at least
    ``max(left - sigma, right - (H - sigma))``, smallest at the crossing
    ``sigma* = clip((left - right + H) / 2, 0, H)``.
    """
    sigma = np.clip(0.5 * (left - right + reach), 0.0, reach)
    return np.maximum(left - sigma, right - (reach - sigma))


def _curve_minimum(
    index: ReferenceIndex,
    ctrl: np.ndarray,
    s0: np.ndarray,
    width: np.ndarray,
    speed: np.ndarray,
    pts: np.ndarray,
    piece: np.ndarray,
    u: np.ndarray,
    times: np.ndarray | None,
    v_obs: float,
    target: float,
    max_refine: int,
) -> _Minimum:
    """Minimum of phi over Bezier pieces by the dense samples plus adaptive refinement.

    Interval ``k`` between successive samples has the reach
    ``H_k = S_i du_k + v_obs tau_k`` (``S_i = p max |P_{j+1} - P_j|`` bounds
    ``|c'(u)|`` on piece ``i``, ``tau_k`` its time step) and the lower bound
    of :func:`_interval_lower_bound`.  Every interval whose bound is below
    ``target`` is halved (the new sample evaluated, its time the mean of the
    ends': time is linear in ``u`` within an interval) until either a sample
    is below ``target`` (a true violation: refinement stops), or every
    interval's bound is ``>= target``, or ``max_refine`` new samples would be
    exceeded (``capped``).
    """
    p = ctrl.shape[1] - 1
    ip = piece[1:]
    ul = np.where(piece[:-1] == ip, u[:-1], 0.0)
    ur = u[1:]
    tl = None if times is None else times[:-1]
    tr = None if times is None else times[1:]
    v = v_obs if times is not None else 0.0

    def reach(ip: np.ndarray, ul: np.ndarray, ur: np.ndarray, tl: Any, tr: Any) -> np.ndarray:
        h = speed[ip] * (ur - ul)
        return h if tl is None else h + v * np.abs(tr - tl)

    hk = reach(ip, ul, ur, tl, tr)
    cap = target + 0.5 * float(hk.max()) * (1.0 + 1e-6)
    psi, which = index.capped(pts, times, cap)
    k = int(np.argmin(psi))
    if psi[k] < cap:
        value, ob = float(psi[k]), int(which[k])
    else:  # far from everything: the exact value all the same
        value, k, ob = index.global_min(pts, times)
    point = pts[k]
    param = float(s0[piece[k]] + u[k] * width[piece[k]])
    time = None if times is None else float(times[k])
    lo_b = _interval_lower_bound(psi[:-1], psi[1:], hk)
    open_ = lo_b < target
    lower = float(lo_b[~open_].min()) if np.any(~open_) else math.inf
    pl, pr = psi[:-1][open_], psi[1:][open_]
    ip, ul, ur, lo_b = ip[open_], ul[open_], ur[open_], lo_b[open_]
    if tl is not None and tr is not None:
        tl, tr = tl[open_], tr[open_]
    evals, capped = 0, False
    while ip.size and value >= target:
        if evals + ip.size > max_refine or np.any(ur - ul <= 1e-15):
            capped = True
            break
        um = 0.5 * (ul + ur)
        xm = np.einsum("mk,mkd->md", bernstein(p, um), ctrl[ip])
        tm = None if tl is None else 0.5 * (tl + tr)
        pm, wm = index.capped(xm, tm, cap)
        evals += ip.size
        j = int(np.argmin(pm))
        if pm[j] < min(value, cap):
            value, ob, point = float(pm[j]), int(wm[j]), xm[j]
            param = float(s0[ip[j]] + um[j] * width[ip[j]])
            time = None if tm is None else float(tm[j])
        ip = np.concatenate([ip, ip])
        ul, ur = np.concatenate([ul, um]), np.concatenate([um, ur])
        pl, pr = np.concatenate([pl, pm]), np.concatenate([pm, pr])
        if tl is not None and tr is not None and tm is not None:
            tl, tr = np.concatenate([tl, tm]), np.concatenate([tm, tr])
        lo_b = _interval_lower_bound(pl, pr, reach(ip, ul, ur, tl, tr))
        open_ = lo_b < target
        if np.any(~open_):
            lower = min(lower, float(lo_b[~open_].min()))
        pl, pr = pl[open_], pr[open_]
        ip, ul, ur, lo_b = ip[open_], ul[open_], ur[open_], lo_b[open_]
        if tl is not None and tr is not None:
            tl, tr = tl[open_], tr[open_]
    if lo_b.size:
        lower = min(lower, float(lo_b.min()))
    return _Minimum(value, min(lower, value), point, param, time, ob, evals, capped)


def _split_half(ctrl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """de Casteljau at ``u = 1/2``: control points of both halves of Bezier pieces (m, p + 1, d)."""
    p = ctrl.shape[1] - 1
    rows = [ctrl]
    for _ in range(p):
        rows.append(0.5 * (rows[-1][:, :-1] + rows[-1][:, 1:]))
    left = np.stack([r[:, 0] for r in rows], axis=1)
    right = np.stack([r[:, -1] for r in rows[::-1]], axis=1)
    return left, right


@dataclass
class _HullBound:
    """A concave margin over Bezier pieces: certified lower bound and the smallest value found."""

    lower: float
    value: float
    point: np.ndarray | None
    param: float
    subdivisions: int
    capped: bool


def _hull_bound(
    ctrl: np.ndarray,
    s0: np.ndarray,
    width: np.ndarray,
    margin: Any,
    good: Any,
    max_refine: int,
) -> _HullBound:
    """Certify a concave margin ``m(x)`` (workspace box, altitude band) over Bezier pieces.

    A curve piece lies in the convex hull of its control points and a concave
    function is smallest over a hull at one of its vertices, so
    ``min_k m(P_k)`` bounds ``m`` on the piece from below (exact for
    straight segments).  Pieces whose bound fails ``good`` are halved by de
    Casteljau (the halves' hulls shrink onto the curve) until every piece
    passes, or a piece's end point -- a point of the curve -- fails (a true
    violation), or ``max_refine`` subdivisions would be exceeded.
    """
    m = margin(ctrl)  # (P, p + 1)
    low = m.min(axis=1)
    ends = np.concatenate([m[:, 0], m[-1:, -1]])
    k = int(np.argmin(ends))
    value, param = float(ends[k]), float(s0[k] if k < len(s0) else s0[-1] + width[-1])
    point: np.ndarray | None = ctrl[k, 0] if k < len(s0) else ctrl[-1, -1]
    bad = ~good(low)
    lower = float(low[~bad].min()) if np.any(~bad) else math.inf
    c, a, w, low = ctrl[bad], s0[bad], width[bad], low[bad]
    subdivisions, capped = 0, False
    while c.shape[0]:
        em = margin(c[:, [0, -1]])
        if not np.all(good(em)):
            break  # a point of the curve breaks the limit: a true violation
        if subdivisions + c.shape[0] > max_refine:
            capped = True
            break
        left, right = _split_half(c)
        subdivisions += c.shape[0]
        mid = margin(left[:, -1])
        j = int(np.argmin(mid))
        if mid[j] < value:
            value, point, param = float(mid[j]), left[j, -1], float(a[j] + 0.5 * w[j])
        c = np.concatenate([left, right])
        a = np.concatenate([a, a + 0.5 * w])
        w = np.concatenate([0.5 * w, 0.5 * w])
        low = margin(c).min(axis=1)
        bad = ~good(low)
        if np.any(~bad):
            lower = min(lower, float(low[~bad].min()))
        c, a, w, low = c[bad], a[bad], w[bad], low[bad]
    if low.size:
        lower = min(lower, float(low.min()))
    return _HullBound(min(lower, value), value, point, param, subdivisions, capped)


def _clearance(
    scene: Scene,
    index: ReferenceIndex,
    dense: _Dense | None,
    pts: np.ndarray,
    param: np.ndarray,
    times: np.ndarray | None,
    v_obs: float,
    tols: tuple[float, float],
    max_refine: int,
    worst: dict[str, dict[str, Any]],
) -> tuple[float, float, float, int]:
    """``(min_clearance, clearance_lower_bound, tol_clearance, evaluations)``; fills ``worst``.

    Straight pieces (polylines, degree-1 curves) by :func:`_segment_minimum`,
    exact within a tenth of ``tols[0]`` and judged with it; curved pieces by
    :func:`_curve_minimum`, judged with ``tols[1]``; a lone point exactly.
    """
    obstacles = scene.obstacles
    radius = float(scene.vehicle.radius)
    tol = tols[0]
    if not obstacles:
        return math.inf, math.inf, tol, 0
    if dense is None or dense.ctrl.shape[1] == 2:
        value, i, ob = index.global_min(pts, times)
        t_i = None if times is None else float(times[i])
        res = _Minimum(value, value, pts[i], float(param[i]), t_i, ob, 0)
        if dense is not None:
            ta = tb = None
            if times is not None:
                ta = np.interp(dense.s0, param, times)
                tb = np.interp(dense.s0 + dense.width, param, times)
            res = _segment_minimum(
                obstacles,
                dense.ctrl[:, 0],
                dense.ctrl[:, 1],
                ta,
                tb,
                (res.value, res.point, res.param, res.time, res.obstacle),
                dense.s0,
                dense.s0 + dense.width,
                tol / 10.0,
                index=index,
            )
    else:
        tol = tols[1]
        res = _curve_minimum(
            index,
            dense.ctrl,
            dense.s0,
            dense.width,
            dense.speed,
            pts,
            dense.piece,
            dense.u,
            times,
            v_obs,
            float(scene.margin) + radius - tol,
            max_refine,
        )
    worst["min_clearance"] = _loc(
        res.point,
        res.param,
        res.time,
        obstacle=res.obstacle,
        label=obstacles[res.obstacle].label,
    )
    return res.value - radius, res.lower - radius, tol, res.evaluations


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


def _rest_ends(ctrl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ends of cubic pieces ``(P, 4, d)`` at rest, read from the polynomial itself.

    An end is at rest when the hodograph's end coefficient (``3 (P_1 - P_0)``,
    resp. ``3 (P_3 - P_2)``) is within the noise floor ``nu`` of the piece
    (:func:`trajopt.figure_bounds.noise_floor`): its control points coincide
    to rounding.  Returns ``(at u = 0, at u = 1)``, bool (P,) each.
    """
    nu = noise_floor(ctrl)
    q = 3.0 * np.diff(ctrl, axis=1)
    return np.linalg.norm(q[:, 0], axis=1) <= nu, np.linalg.norm(q[:, -1], axis=1) <= nu


class _RestEnd(NamedTuple):
    u: float  # extent of the neighbourhood [0, u] (in the piece's parameter, from the rest end)
    turn: float  # heading change across it (rad)
    chord: float  # |c(u) - c(0)| (m), a lower bound of its arc length
    deviation: float  # largest distance from the rest tangent line (m): u^3 |e_perp|
    point: np.ndarray  # c(0), the rest point


def _rest_end(c: np.ndarray, delta: float, nu: float) -> _RestEnd:
    """The rest-end neighbourhood of a cubic ``c`` (4, d) at rest at ``u = 0`` (module docstring).

    With ``P_1 = P_0`` (to rounding), ``d = P_2 - P_0`` and ``e = P_3 - P_0``,

    .. math:: c(u) - P_0 = 3u^2(1-u)\\,d + u^3 e, \\qquad
              c'(u) = 3u\\,g(u),\\ g(u) = 2(1-u)\\,d + u\\,(e - d),

    so the distance of ``c(u)`` from the tangent line ``P_0 + R d`` is exactly
    ``u^3 |e_perp|`` (``e_perp`` the part of ``e`` normal to ``d``), increasing in
    ``u``: the neighbourhood is ``[0, u_d]``, ``u_d = min(1, (delta / |e_perp|)^(1/3))``.
    The tangent direction is that of ``g``, which runs along a straight segment
    of vectors, so its angle from ``d`` grows monotonically: the heading change
    across the neighbourhood is exactly ``angle(d, g(u_d))`` (``pi`` when ``g``
    passes through 0: a cusp).
    """
    p0, p2, p3 = c[0], c[2], c[3]
    d, e = p2 - p0, p3 - p0
    nd = float(np.linalg.norm(d))
    if nd <= nu:  # c(u) - P_0 = u^3 e (to rounding): a straight segment
        return _RestEnd(1.0, 0.0, float(np.linalg.norm(e)), 0.0, p0)
    dh = d / nd
    e_perp = float(np.linalg.norm(e - float(e @ dh) * dh))
    u = 1.0 if e_perp <= delta else float((delta / e_perp) ** (1.0 / 3.0))
    g = 2.0 * (1.0 - u) * d + u * (e - d)
    turn = float(_angle(d[None, :], g[None, :])[0])
    chord = float(np.linalg.norm(3.0 * u * u * (1.0 - u) * d + u**3 * e))
    return _RestEnd(u, turn, chord, u**3 * e_perp, p0)


def _rest_turn_allowance(x: float) -> float:
    """The heading change a rest-end neighbourhood may show at ``x = K delta`` (rad).

    ``2 arccos(1 / (1 + x))``, the corner an arc of radius ``1/K`` rounds within
    ``delta`` (``r (sec(theta / 2) - 1) = delta``), plus ``arccos(1 - x)``, the
    turn of a path of curvature at most ``K`` that leaves its tangent line by
    at most ``delta`` (the tightest such path is the arc itself, which after
    turning by ``theta`` has left the line by ``(1 - cos theta) / K``).  Both
    depend on ``K delta`` only, never on the neighbourhood's length: a turn
    packed into a ``delta``-wide tube is not spread over the chord.
    Increasing in ``x`` on ``[0, 2]``, where it exceeds ``pi``.
    """
    x = min(max(x, 0.0), 2.0)
    return 2.0 * math.acos(1.0 / (1.0 + x)) + math.acos(1.0 - x)


def _rest_curvature(turn: float, delta: float) -> float:
    """The curvature figure of a rest-end neighbourhood: the least ``K`` it meets (1/m).

    The neighbourhood of :func:`_rest_end` stays within ``delta`` of its rest
    tangent and turns by ``turn``; it is accepted for a limit ``K`` when
    ``turn <= _rest_turn_allowance(K delta)``.  The figure is the smallest such
    ``K`` (bisection to 1e-12 relative, rounded up), so that the verdict is
    ``figure <= K`` like every curvature figure; a cusp (``turn = pi``) gives
    about ``0.6 / delta``.
    """
    if turn <= 0.0 or delta <= 0.0:
        return 0.0
    lo, hi = 0.0, 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _rest_turn_allowance(mid) >= turn:
            hi = mid
        else:
            lo = mid
    return hi / delta


def _tangent_figures(
    dense: _Dense,
    kind: str,
    scene: Scene,
    max_refine: int,
    where: Any,
    delta: float,
) -> tuple[FigureBound | None, FigureBound]:
    """``(pitch or None in 2D, curvature)``, certified for every parameter value.

    See :mod:`trajopt.figure_bounds`.  Parts with ``|c'| <= 1e-9 max |c'|``
    (over the samples, in the object's parameter) have no tangent.  For a
    trajectory, the ends of Hermite pieces at rest are judged by their
    rest-end neighbourhood (:func:`_rest_end`, the module docstring) and the
    rest of every piece pointwise; corners are the caller's.
    """
    vehicle = scene.vehicle
    speed = np.linalg.norm(dense.d1, axis=1)
    floor = 1e-9 * (float(speed.max()) if speed.size else 0.0) * dense.width
    pitch = None
    limit = None if vehicle.min_turn_radius is None else 1.0 / vehicle.min_turn_radius
    ctrl = dense.ctrl
    rest0 = rest1 = np.zeros(ctrl.shape[0], bool)
    if kind == "trajectory":
        rest0, rest1 = _rest_ends(ctrl)
    if ctrl.shape[2] == 3:
        pitch = max_pitch(
            ctrl,
            dense.all_piece,
            dense.all_u,
            limit_deg=vehicle.max_pitch_deg,
            max_refine=max_refine,
            tangent_floor=floor,
        )
        pitch = _rest_pitch(pitch, ctrl, rest0, rest1)
        if pitch.piece >= 0:
            where("max_pitch_deg", pitch)
    lo, hi = np.zeros(ctrl.shape[0]), np.ones(ctrl.shape[0])
    if kind == "trajectory":
        curv, lo, hi = _trajectory_curvature(dense, rest0, rest1, limit, max_refine, floor, delta)
    else:
        curv = max_curvature(
            ctrl,
            dense.all_piece,
            dense.all_u,
            limit=limit,
            max_refine=max_refine,
            tangent_floor=floor,
        )
    if curv.piece >= 0:
        where("max_curvature", curv)
    cusp = None
    if ctrl.shape[1] >= 3:
        cusp = _first_cusp(dense, lo, hi, curv.upper, floor)
    if cusp is not None:
        curv = dataclasses.replace(curv, value=math.inf, piece=cusp[0], u=cusp[1], upper=math.inf)
        where("max_curvature", curv)
    return pitch, curv


def _rest_pitch(
    fb: FigureBound, ctrl: np.ndarray, rest0: np.ndarray, rest1: np.ndarray
) -> FigureBound:
    """``fb`` with the pitch of the tangent at every rest end (its limit ``u -> 0``) included.

    At a rest end ``c'`` vanishes and the samples there have no tangent; the
    direction ``c'(u) / |c'(u)|`` tends to that of ``d = P_2 - P_0`` (``g(0)`` of
    :func:`_rest_end`), whose pitch is taken as a value found.
    """
    nu = noise_floor(ctrl)
    for i, end in [(int(i), 0) for i in np.flatnonzero(rest0)] + [
        (int(i), 1) for i in np.flatnonzero(rest1)
    ]:
        c = ctrl[i] if end == 0 else ctrl[i, ::-1]
        d = c[2] - c[0]
        if float(np.linalg.norm(d)) <= nu[i]:
            d = c[3] - c[0]
        if float(np.linalg.norm(d)) <= nu[i]:
            continue
        z = max(abs(float(d[2])) - nu[i], 0.0)
        value = math.degrees(math.atan2(z, math.hypot(float(d[0]), float(d[1]))))
        if value > fb.value:
            fb = dataclasses.replace(
                fb, value=value, piece=i, u=float(end), upper=max(fb.upper, value)
            )
    return fb


def _trajectory_curvature(
    dense: _Dense,
    rest0: np.ndarray,
    rest1: np.ndarray,
    limit: float | None,
    max_refine: int,
    floor: np.ndarray,
    delta: float,
) -> tuple[FigureBound, np.ndarray, np.ndarray]:
    """Curvature of a trajectory's Hermite path on every piece (module docstring).

    Pieces with no end at rest are tested whole; a piece with an end at rest
    has its rest-end neighbourhood ``[0, u_d]`` (:func:`_rest_end`) judged by
    its turn (:func:`_rest_curvature`, a figure ``<= K`` when it passes), and the
    remaining ``[u_d, 1]`` (cut by de Casteljau) tested pointwise like any
    piece.  The figure found is the largest of both; locations are mapped
    back to the original pieces.  Also returns ``(lo, hi)``: per piece, the
    part ``[lo, hi]`` outside its rest-end neighbourhoods.
    """
    ctrl = dense.ctrl
    m = ctrl.shape[0]
    nu = noise_floor(ctrl)
    lo, hi = np.zeros(m), np.ones(m)
    best: tuple[float, int, float] = (-math.inf, -1, 0.0)
    for i in np.flatnonzero(rest0 | rest1):
        for end in (0, 1):
            if not (rest0, rest1)[end][i]:
                continue
            c = (ctrl[i] if end == 0 else ctrl[i, ::-1]).copy()
            c[1] = c[0]
            dl = max(delta, REST_RTOL * float(np.linalg.norm(c[3] - c[0])))
            n = _rest_end(c, dl, float(nu[i]))
            if end == 0:
                lo[i] = n.u
            else:
                hi[i] = 1.0 - n.u
            value = _rest_curvature(n.turn, dl)
            if value > best[0]:
                best = (value, int(i), float(end))
    # the pointwise test on what is left of every piece
    keep = np.flatnonzero(lo < hi)
    subs = []
    for i in keep:
        c = ctrl[i]
        if hi[i] < 1.0:
            c = split_bezier(c, float(hi[i]))[0]
        if lo[i] > 0.0:
            c = split_bezier(c, float(lo[i] / hi[i]))[1]
        subs.append(c)
    fb = FigureBound(0.0, -1, 0.0, 0.0, 0, False)
    if subs:
        sub = np.stack(subs)
        new = np.full(m, -1)
        new[keep] = np.arange(keep.size)
        pc, uu = dense.all_piece, dense.all_u
        sel = (new[pc] >= 0) & (uu >= lo[pc]) & (uu <= hi[pc])
        width = (hi - lo)[keep]
        sp = np.concatenate([new[pc[sel]], np.arange(keep.size), np.arange(keep.size)])
        su = np.concatenate(
            [(uu[sel] - lo[pc[sel]]) / (hi - lo)[pc[sel]], np.zeros(keep.size), np.ones(keep.size)]
        )
        fb = max_curvature(
            sub,
            sp,
            np.clip(su, 0.0, 1.0),
            limit=limit,
            max_refine=max_refine,
            tangent_floor=floor[keep] * width,
        )
        if fb.piece >= 0:
            j = int(keep[fb.piece])
            fb = dataclasses.replace(fb, piece=j, u=float(lo[j] + fb.u * (hi[j] - lo[j])))
    value, piece, u = best
    if value > fb.value:
        upper = fb.upper if limit is not None and value <= limit * (1.0 + 1e-9) else value
        fb = dataclasses.replace(
            fb, value=value, piece=piece, u=u, upper=max(fb.upper, upper, value)
        )
    return fb, lo, hi


def _first_cusp(
    dense: _Dense, lo: np.ndarray, hi: np.ndarray, kappa: float, floor: np.ndarray
) -> tuple[int, float] | None:
    """``(piece, u)`` of the first reversal of the tangent inside a piece, or ``None``.

    The curvature test drops the points with no tangent (``|c'|`` within the
    floor); a cusp, where ``c'`` vanishes and the direction reverses (a
    trajectory that stops and turns back between two samples, which has zero
    curvature everywhere else when it stays on a line), is caught here: on a
    regular stretch with curvature at most ``kappa`` (the certified bound) the
    tangent turns by at most ``kappa`` times the arc length, so two successive
    samples of one piece (both with a tangent, both outside the rest-end
    neighbourhoods) whose tangents differ by more than ``kappa L + CORNER_RAD``
    plus their rounding (``4 nu / |c'|``; ``L >=`` the arc between them)
    enclose a point without one: a cusp.
    """
    if not math.isfinite(kappa):
        return None
    pc, uu, d1 = dense.all_piece, dense.all_u, dense.d1
    sp = np.linalg.norm(d1, axis=1) * dense.width[pc]  # |dc/du| in the piece's parameter
    keep = np.flatnonzero((sp > floor[pc]) & (uu >= lo[pc]) & (uu <= hi[pc]))
    if keep.size < 2:
        return None
    a, b = keep[:-1], keep[1:]
    same = pc[a] == pc[b]
    a, b = a[same], b[same]
    if not a.size:
        return None
    turn = _angle(d1[a], d1[b])
    arc = dense.speed[pc[a]] * (uu[b] - uu[a])
    # the rounding of a sampled direction: the noise floor over the speed (piece units)
    noise = 4.0 * noise_floor(dense.ctrl)[pc[a]] / np.minimum(sp[a], sp[b])
    bad = np.flatnonzero(turn > kappa * (1.0 + 1e-9) * arc + CORNER_RAD + noise)
    if not bad.size:
        return None
    i = int(bad[0])
    return int(pc[a[i]]), float(0.5 * (uu[a[i]] + uu[b[i]]))


def _stored_accel_error(
    tr: SampledTrajectory, ctrl: np.ndarray, width: np.ndarray
) -> tuple[float, int]:
    """Largest distance (m/s^2) from a stored acceleration to the interpolant's, and its sample.

    At sample ``i`` the Hermite cubic has the one-sided second derivatives
    ``p''(t_i-)`` (piece ``i - 1`` at ``u = 1``) and ``p''(t_i+)`` (piece
    ``i`` at ``u = 0``); the stored ``a_i`` is measured against the segment
    between them (either side, or anything between, at a jump).
    """
    r = 6.0 * (ctrl[:, 2:] - 2.0 * ctrl[:, 1:-1] + ctrl[:, :-2]) / (width**2)[:, None, None]
    a = np.asarray(tr.acceleration, dtype=float)
    left = np.concatenate([r[:1, 0], r[:, 1]])  # p''(t_i-); at i = 0 the right value
    right = np.concatenate([r[:, 0], r[-1:, 1]])  # p''(t_i+); at the end the left value
    e = right - left
    len2 = np.einsum("ij,ij->i", e, e)
    u = np.clip(np.einsum("ij,ij->i", a - left, e) / np.where(len2 > 0.0, len2, 1.0), 0.0, 1.0)
    err = np.linalg.norm(a - left - u[:, None] * e, axis=1)
    i = int(np.argmax(err))
    return float(err[i]), i


def _first_corner(pieces: Pieces, eps: float) -> tuple[float, np.ndarray] | None:
    """``(parameter, point)`` of the first joint whose one-sided tangents differ by > CORNER_RAD.

    Pieces that are single points are skipped: the joint is between the
    neighbouring pieces that have a tangent.
    """
    if len(pieces) < 2:
        return None
    ctrl = np.stack([c for _, _, c in pieces])
    start, end, live = _end_directions(ctrl, eps)
    idx = np.flatnonzero(live)
    if idx.size < 2:
        return None
    ang = _angle(end[idx[:-1]], start[idx[1:]])
    bad = np.flatnonzero(ang > CORNER_RAD)
    if bad.size == 0:
        return None
    j = int(idx[bad[0] + 1])
    return pieces[j][0], ctrl[j, 0]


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
    The spacing is a cost, not a tolerance: every limit is certified between
    the samples as well.
    """
    if scene.margin > 0.0:
        return float(scene.margin) / 10.0
    extent = np.asarray(scene.bounds_max, float) - np.asarray(scene.bounds_min, float)
    return 1e-3 * math.hypot(*(float(e) for e in extent))


def tolerances(scene: Scene, xmax: float) -> tuple[float, float, float]:
    r"""``(straight clearance, curved clearance, endpoint)`` tolerances (m) of an object.

    .. math:: tol = \mathrm{RTOL} (\mathrm{margin} + R) + \mathrm{ULPS}\,\mathrm{ulp}(x_{max})

    with ``RTOL`` :data:`CLEARANCE_RTOL` (1e-9), :data:`CURVE_CLEARANCE_RTOL`
    (1e-4) and :data:`ENDPOINT_RTOL` (1e-6), ``R`` the vehicle radius and
    ``x_max`` the largest ``|coordinate|`` of the object (its local
    coordinate magnitude: rounding there is ``ulp(x_max)``).  They never
    depend on the size of the workspace.
    """
    inflation = float(scene.margin) + float(scene.vehicle.radius)
    ulps = ULPS * float(np.spacing(float(xmax)))
    return (
        CLEARANCE_RTOL * inflation + ulps,
        CURVE_CLEARANCE_RTOL * inflation + ulps,
        ENDPOINT_RTOL * inflation + ulps,
    )


def certify(
    obj: Any,
    scene: Scene,
    *,
    spacing: float | None = None,
    max_samples: int = MAX_SAMPLES,
    max_refine: int = MAX_REFINE,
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
        ``margin / 10``, or ``1e-3`` of the bounds diagonal without a margin
        (a cost: no tolerance depends on it, see :func:`tolerances`).
    max_samples : int
        Cap on the number of sampling intervals; ``h`` grows to respect it.
    max_refine : int
        Cap on the samples added by the adaptive refinement of a curve's
        clearance, and (separately, per test) on the de Casteljau
        subdivisions of its bounds, altitude, pitch, curvature and speed
        tests.  A limit still not certified when the cap is reached is a
        violation (``... could not be certified ...``).

    Returns
    -------
    Certificate

    Raises
    ------
    InvalidParameterError
        For an object of another type, of the wrong dimension, malformed
        (non-finite, discontinuous), or a non-positive ``spacing``, ``max_samples``
        or ``max_refine``.
    """
    dim = scene.dim
    lo, hi = np.asarray(scene.bounds_min, float), np.asarray(scene.bounds_max, float)
    if spacing is None:
        h = default_spacing(scene)
    else:
        h = float(spacing)
        if not math.isfinite(h) or h <= 0.0:
            raise InvalidParameterError(f"certify: spacing must be > 0, got {spacing!r}")
    if int(max_samples) < 1:
        raise InvalidParameterError(f"certify: max_samples must be >= 1, got {max_samples!r}")
    if int(max_refine) < 0:
        raise InvalidParameterError(f"certify: max_refine must be >= 0, got {max_refine!r}")
    max_refine = int(max_refine)
    kind, pieces, lone, xmax = _as_pieces(obj, dim)
    vehicle = scene.vehicle
    tols = tolerances(scene, xmax)
    eps = ULPS * float(np.spacing(xmax))  # lengths below this are rounding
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
    upper: dict[str, float] = {}
    index = ReferenceIndex(scene.obstacles)

    # -- samples ------------------------------------------------------------------------------
    dense: _Dense | None = None
    if lone is not None:
        pts, param = lone, np.zeros(1)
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
        pts, param = dense.points, dense.param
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

    def time_of(s: float) -> float | None:
        if kind == "trajectory":
            return float(s)
        return None if times is None else float(np.interp(s, param, times))

    def where(name: str, fb: FigureBound) -> None:
        """``worst[name]`` at ``(piece, u)`` of ``fb`` (a point of the object)."""
        if dense is None:  # pragma: no cover - figures exist only with pieces
            return
        c = dense.ctrl[fb.piece]
        point = np.einsum("k,kd->d", bernstein(c.shape[0] - 1, np.array([fb.u]))[0], c)
        s = float(dense.s0[fb.piece] + fb.u * dense.width[fb.piece])
        worst[name] = _loc(point, s, time_of(s))

    min_clearance, lower, tol_clearance, n_refined = _clearance(
        scene, index, dense, pts, param, times, v_obs, tols, max_refine, worst
    )
    max_turn = _max_turn(pts, param, times, eps, worst)
    max_pitch_deg: float | None = None if dim == 2 else 0.0
    max_curv = 0.0
    if dense is not None:
        pitch, curv = _tangent_figures(dense, kind, scene, max_refine, where, tols[1])
        if pitch is not None:
            max_pitch_deg, upper["max_pitch_deg"] = pitch.value, pitch.upper
            n_refined += pitch.subdivisions
        max_curv, upper["max_curvature"] = curv.value, curv.upper
        n_refined += curv.subdivisions
    corner = _first_corner(pieces, eps)
    if corner is not None:
        s0, point = corner
        j = int(np.argmin(np.abs(param - s0)))
        max_curv = upper["max_curvature"] = math.inf
        worst["max_curvature"] = _loc(point, s0, time_at(j), corner=True)

    # -- speed and acceleration: the Hermite interpolant's own ------------------------------
    max_speed = max_accel = stored_error = None
    tol_stored = None
    if kind == "trajectory" and dense is not None:
        sp = fb_max_speed(
            dense.ctrl,
            dense.width,
            dense.all_piece,
            dense.all_u,
            limit=vehicle.max_speed,
            max_refine=max_refine,
        )
        max_speed, upper["max_speed"] = sp.value, sp.upper
        n_refined += sp.subdivisions
        where("max_speed", sp)
        ac = fb_max_accel(dense.ctrl, dense.width)
        max_accel, upper["max_accel"] = ac.value, ac.upper
        where("max_accel", ac)
        stored_error, i = _stored_accel_error(obj, dense.ctrl, dense.width)
        tol_stored = (
            STORED_ACCEL_RTOL * max_accel
            + 24.0 * ULPS * float(np.spacing(xmax)) / float(dense.width.min()) ** 2
        )
        worst["stored_accel"] = _loc(obj.position[i], float(obj.t[i]), float(obj.t[i]))

    # -- bounds, altitude, endpoints ----------------------------------------------------------
    tol_bounds = ULPS * float(
        np.spacing(max(xmax, float(np.abs(lo).max()), float(np.abs(hi).max())))
    )

    def box_margin(x: np.ndarray) -> np.ndarray:
        return np.minimum(x - lo, hi - x).min(axis=-1)

    margins = box_margin(pts)
    i = int(np.argmin(margins))
    bounds_margin = bounds_lower = float(margins[i])
    worst["bounds"] = _loc(pts[i], param[i], time_at(i))
    if dense is not None:
        hb = _hull_bound(
            dense.ctrl, dense.s0, dense.width, box_margin, lambda m: m >= -tol_bounds, max_refine
        )
        bounds_lower, n_refined = hb.lower, n_refined + hb.subdivisions
        if hb.value < bounds_margin and hb.point is not None:
            bounds_margin = hb.value
            worst["bounds"] = _loc(hb.point, hb.param, time_of(hb.param))
    altitude_margin = altitude_lower = None
    if dim == 3 and scene.altitude is not None:
        z_lo, z_hi = scene.altitude

        def band_margin(x: np.ndarray) -> np.ndarray:
            return np.minimum(x[..., 2] - z_lo, z_hi - x[..., 2])

        am = band_margin(pts)
        i = int(np.argmin(am))
        altitude_margin = altitude_lower = float(am[i])
        worst["altitude"] = _loc(pts[i], param[i], time_at(i))
        if dense is not None:
            hb = _hull_bound(
                dense.ctrl, dense.s0, dense.width, band_margin, lambda m: m > 0.0, max_refine
            )
            altitude_lower, n_refined = hb.lower, n_refined + hb.subdivisions
            if hb.value < altitude_margin and hb.point is not None:
                altitude_margin = hb.value
                worst["altitude"] = _loc(hb.point, hb.param, time_of(hb.param))

    limits = {
        "margin": float(scene.margin),
        "radius": float(vehicle.radius),
        "max_pitch_deg": vehicle.max_pitch_deg,
        "max_turn_deg": vehicle.max_turn_deg,
        "max_curvature": None if vehicle.min_turn_radius is None else 1.0 / vehicle.min_turn_radius,
        "max_speed": vehicle.max_speed,
        "max_accel": vehicle.max_accel,
        "altitude": None if scene.altitude is None else [float(x) for x in scene.altitude],
        "tol_clearance": tol_clearance,
        "tol_bounds": tol_bounds,
        "tol_endpoint": tols[2],
        "tol_stored_accel": tol_stored,
        "max_refine": max_refine,
        "moving_obstacles": len(moving),
    }
    return _finish(
        {
            "min_clearance": min_clearance,
            "max_pitch_deg": max_pitch_deg,
            "max_turn_deg": max_turn,
            "max_curvature": max_curv,
            "max_speed": max_speed,
            "max_accel": max_accel,
            "clearance_lower_bound": lower,
            "spacing": achieved,
            "n_samples": int(pts.shape[0]),
            "n_refined": int(n_refined),
            "bounds_margin": bounds_margin,
            "bounds_lower_bound": bounds_lower,
            "altitude_margin": altitude_margin,
            "altitude_lower_bound": altitude_lower,
            "start_error": float(np.linalg.norm(pts[0] - np.asarray(scene.start, float))),
            "goal_error": float(np.linalg.norm(pts[-1] - np.asarray(scene.goal, float))),
            "kind": kind,
            "timing": timing,
            "worst": worst,
            "limits": limits,
            "upper_bounds": upper,
            "stored_accel_error": stored_error,
        }
    )
