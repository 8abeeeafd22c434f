"""``osqp``: safe corridors + sequential convex QP over a piecewise cubic Bezier curve.

Problem
-------
The pruned polyline's segments, and its turning waypoints (a short segment
along the outward bisector), get safe corridors
(:mod:`trajopt.smoothing.corridors`, convex polytopes free of every obstacle
inflated by ``r = radius + margin``).  Each segment corridor holds
``pieces_per_corridor`` cubic Bezier pieces, each corner corridor
``corner_pieces``; the unknowns are the ``3 n + 1`` control points
``P_{i,k}`` (``k = 0..3``, joints shared), in coordinates scaled by the
polyline length.  The QP of one SQP round is

.. math:: \\min_P \\sum_i \\frac{w_L}{h_i} \\int_0^1 |c_i'|^2 du
          + \\frac{w_A}{h_i^3} \\int_0^1 |c_i''|^2 du
          + \\frac{w_J}{h_i^5} \\int_0^1 |c_i'''|^2 du

(``h_i`` the width of piece ``i`` in ``s``, i.e. ``int |c'(s)|^2 ds`` -- a
length proxy, ``>= length^2`` -- plus ``int |c''(s)|^2`` and ``int |c'''(s)|^2``,
exact quadratic forms by the Bernstein Gram matrices) subject to

- ``P_{0,0}`` = start, ``P_{n-1,3}`` = goal; C0, C1 (and C2 with
  ``continuity=2``) at the joints, as linear equalities in ``s``;
- corridor: ``A_k P_{i,j} <= c_k`` for the four control points of every piece
  of corridor ``k`` -- by the convex-hull property the piece, for every s,
  stays in the corridor, hence at clearance ``>= r`` from every obstacle, in
  the workspace and in the altitude band;
- pitch (3D, SQP rounds >= 1): ``|q_z| <= tan(gamma) (u_i . q_xy)`` for the three hodograph
  control points ``q`` of piece ``i``, ``u_i`` the horizontal unit direction
  of the previous iterate's piece.  Since ``u . q_xy <= |q_xy|`` the cone is
  inside the pitch cone ``|q_z| <= tan(gamma) |q_xy|``, convex, so the whole
  hodograph (convex combinations of the ``q``) keeps the pitch limit;
- curvature (SQP rounds >= 1): ``u_i . q >= v_i`` (a speed floor along the
  previous iterate's chord direction ``u_i``) and the second-derivative
  control points ``w`` in an inner polytope of the ball of radius
  ``rho_i = kappa_max v_i^2`` (for Clarabel the ball itself, a second-order
  cone: ``curvature_cones``).  Then ``|c'| >= u . c' >= v_i`` and
  ``|c''| <= rho_i`` for every u (convex hull), so
  ``kappa = |c' x c''| / |c'|^3 <= |c''| / |c'|^2 <= kappa_max``;
- control-polygon turn (rounds >= 1, ``turn_cone=True``): the three legs of
  every piece in a polyhedral cone of half-angle ``max_turn / 2`` around
  ``u_i`` (a diamond inside the circular cone in 3D), so any two legs differ by
  at most ``max_turn``; across a joint the legs are parallel (C1);
- trust region (rounds >= 1, only around the iterate of a linearised round):
  ``|P - P_prev|_inf <= trust_region * chord_i``;
- elastic mode (``elastic > 0``): the pitch rows and the curvature-ball rows of piece ``i``
  get slacks ``sigma_i >= 0`` with the cost ``elastic * sum sigma`` (:func:`_add_slacks`), so a
  linearisation around a poor iterate still returns the least-violating curve; only an iterate
  with zero slacks is covered by the inner-bound argument above (any other is returned only if
  it certifies).

Before every linearised round the piece widths ``h_i`` are set from the previous iterate's arc
lengths (``reparametrise``: constant speed, no tangential acceleration forced by the joints);
a round whose slacks stay positive halves those pieces (knot insertion, ``knot_splits``).

Every constraint is an *inner* approximation: any QP solution keeps every
limit for every s.  Round 0 has only the corridors; when its sampled
curvature and pitch pass and its curve certifies, it is returned, else pitch
and curvature are linearised around it, and so on for at most
``max_iterations`` rounds (a round that only rebuilt mover corridors does not
linearise).  A QP is solved by ``solver`` (osqp by default, called directly;
clarabel called directly too; any other name through qpsolvers, imported only
then; ``fallback_solver`` when it neither solves nor proves infeasibility, and
first for the linearised rounds' QPs, which OSQP does not solve within its
iteration cap: ``linearised_fallback_first``) and its solution checked against
the true (un-tightened) constraints: the solver's
"solved" is never trusted.  The
inequalities are tightened by ``tol`` (relative to the scale) for the solver,
so that a solution within the solver's tolerance still meets the true ones.

Moving obstacles
----------------
Each corridor sweeps the movers over a time window: the polyline's arrival
times at cruise speed, widened by ``time_slack`` of the total flight time on
each side.  After each solve the curve's own times (arc length at cruise
speed, Gauss-Legendre quadrature) are compared with the windows; a piece that
leaves its window triggers a rebuild of its corridor around the curve's times
and another round.  A segment whose swept movers cut it is split (at most
``max_split`` times in halves) to shorten its window.

Statuses
--------
``ok`` when the curve certifies (:func:`trajopt.certify`); ``infeasible`` when
the elastic slacks of a family stay positive after every round and knot insertion (the
message names the limit), or when a QP is infeasible -- the message names the limit, found by dropping the
curvature, turn and pitch constraints in turn (or the corridors / clearance
when even the bare corridor QP is infeasible); ``solver_error`` for a solver
failure or a "solved" whose residuals break the constraints; ``timeout`` when
``max_iterations`` rounds end without a certified curve; ``invalid_input`` for
moving obstacles without ``vehicle.cruise_speed`` (no time windows).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from trajopt.core.bspline_ops import hodograph, split_bezier
from trajopt.core.errors import BackendUnavailableError, InvalidParameterError
from trajopt.core.status import Status
from trajopt.smoothing.constraints import D1, D2, D3, ball_directions, bernstein_gram
from trajopt.smoothing.corridors import Corridor, build_corridor, build_corridors, irredundant_many
from trajopt.smoothing.result import BackendOutput

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.core.curve import PiecewiseBezier
    from trajopt.smoothing.problem import SmoothProblem

__all__ = ["OsqpOptions", "QPData", "smooth_osqp"]

#: Solver settings applied by default (high accuracy; qpsolvers passes them through).
_SOLVER_DEFAULTS: dict[str, dict[str, Any]] = {
    "osqp": {
        "eps_abs": 1e-4,
        "eps_rel": 1e-4,
        "polish": True,
        "polish_refine_iter": 5,
        # ADMM either converges on these QPs in a few hundred iterations or stalls for
        # thousands (measured: 24 of 48 SQP QPs solved, all within 4,000, most within 600):
        # a stalled one goes to the fallback solver instead of costing 0.3-3 s
        "max_iter": 1000,
        # Ruiz equilibration: 2 passes instead of OSQP's 10.  On the 41 round-0 (corridor)
        # QPs of paper001-3d-simple and -2d-complex (bench routes) OSQP then solves 40
        # within the cap (before 30) in 300 iterations (median; before 600), and the
        # smoothings of -2d-complex need the fallback on 17 QPs instead of 23
        "scaling": 2,
        "verbose": False,
    },
    "scs": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 100000, "verbose": False},
    # no iterative refinement of the KKT solves: 32 % less CPU on the 27 linearised QPs of
    # paper001-3d-simple (bench routes), the same statuses, residuals within 1e-12 of the
    # sound bounds; a solution that fails the residual check is solved again with it
    # (``precise``)
    "clarabel": {"verbose": False, "iterative_refinement_enable": False},
    "highs": {},
    "daqp": {},
    "proxqp": {"eps_abs": 1e-10},
    "piqp": {},
}


def _bad(field: str, rule: str, value: Any) -> InvalidParameterError:
    return InvalidParameterError(f"osqp.{field}: {rule}, got {value!r}")


@dataclass(frozen=True)
class OsqpOptions:
    """Options of the ``osqp`` smoother (see the module doc for the QP).

    Attributes
    ----------
    solver : str
        qpsolvers backend name (``qpsolvers.available_solvers``); default ``"osqp"``,
        which calls the ``osqp`` package directly (same settings and statuses; qpsolvers
        is then imported only if the fallback is needed).
    fallback_solver : str or None
        Tried when ``solver`` neither returns a verified solution nor proves the QP
        infeasible (OSQP at its iteration limit, an "inaccurate" status, residuals
        that break the QP); used only if installed; ``None``: never.  Rounds it
        solved are counted in ``info["fallback_rounds"]``.  ``"clarabel"`` is called
        directly (the ``clarabel`` package, the rows qpsolvers would give it), without
        importing qpsolvers.
    linearised_fallback_first : bool
        Give the QPs of the linearised rounds (pitch and curvature rows, elastic slacks) to
        ``fallback_solver`` first, ``solver`` only if it fails; round 0 (the bare corridor
        QP) stays ``solver``'s.  True by default: OSQP solved none of the 27 linearised QPs of
        paper001-3d-simple and -2d-complex (bench routes) within its 1,000 iterations, with any
        of rho 0.001-10, sigma, alpha, scaling 0-25, a quadratic term on the slacks or a
        rescaled objective (some converge after 2,500-6,500 iterations, some not in 20,000:
        the l1 cost of the slacks leaves ADMM's dual residual at 0.03-0.5), and each failed
        attempt cost 25-75 ms of CPU before Clarabel solved the QP in 12-60 ms.  Only with
        ``solver="osqp"`` (the measured case): a solver chosen by name goes first for every
        QP.  Counted in ``info["fallback_rounds"]``; False: ``solver`` first (the sticky rule
        still applies).
    fallback_first : bool
        With ``solver="osqp"``, every QP (round 0's bare corridor QPs too) goes to
        ``fallback_solver`` first, OSQP second.  False by default (round 0 stays OSQP's):
        on the round-0 QPs of the bench routes Clarabel (without iterative refinement)
        took about half OSQP's CPU (demo 34 against 73 ms for 23 QPs, paper001-2d-complex
        93 / 210, -3d-simple 91 / 166, -3d-corridor 37 / 86; OSQP cold-started there).
    grow_corridors : int
        Passes of corridor growth along the curve after a round-0 (corridor QP) iterate that
        passes the sampled gate, static corridors only (:func:`_grow`: each corridor rebuilt
        around the curve's own chord, the QP solved again, kept when shorter); >= 0, 0: off.
        On paper001-3d-corridor (bench routes) 3 passes shorten the curves by 0.6 % (median;
        up to 8.8 %) for about 3 more QPs per path, so it is off by default.
    max_iterations : int
        SQP rounds at most (>= 1; round 0 has no curvature linearisation).
    continuity : int
        1 (C1) or 2 (C2) at the joints.
    pieces_per_corridor : int
        Cubic pieces per corridor (>= 1).
    corridor_pad : float
        Local box of a corridor: the segment's bounding box grown by
        ``corridor_pad * |b - a| + pad_turn_radii * min_turn_radius`` (>= 0).
    pad_turn_radii : float
        See ``corridor_pad`` (>= 0).
    w_length, w_accel, w_jerk : float
        Weights of ``int |c'|^2``, ``int |c''|^2`` and ``int |c'''|^2`` (scaled
        coordinates; >= 0, ``w_length + w_accel + w_jerk > 0``).
    trust_region : float
        Trust-region half-width per piece as a fraction of its chord (> 0).
    corner_corridors : bool
        Add a corridor at every turning waypoint, grown around a short
        segment along the outward bisector (room to swing wide of a corner).
    corner_pieces : int
        Cubic pieces in each corner corridor (>= 1).
    refine_layouts : int
        Retries with one more piece per corridor when a turn, pitch or
        control-polygon limit cannot be met (>= 0).
    homotopy : float
        In [0, 1): a piece whose sampled curvature is ``k`` gets the bound
        ``max(kappa_max, homotopy * k)`` in the next round (0: the limit at once).
    speed_floor : float
        ``v_i = speed_floor * min_k u_i . q_k(previous)`` (0 < value <= 1).  The
        curvature room ``rho_i = kappa_max v_i^2`` grows with it, the speed's freedom to
        drop between rounds shrinks; 0.9 (before 0.85) certifies paper001-3d-simple seed 3
        (a switchback climbing near the pitch limit) and keeps every other built-in seed.
    knot_splits : int
        Times a linearised QP found infeasible is retried after halving the pieces that turn
        most (:func:`_split_pieces`: adaptive knot insertion where a piece cannot bend or climb
        enough under its inner bounds); these rounds come on top of ``max_iterations`` (>= 0).
    elastic : float
        Weight of the elastic slacks of the linearised pitch and curvature bounds
        (:func:`_add_slacks`; scaled units, >= 0; 0: hard bounds, a linearised QP may then be
        infeasible around a poor iterate).
    reparametrise : bool
        Before every linearised round, set the piece widths in ``s`` proportional to the
        previous iterate's piece lengths (nearly constant speed, so the joints ask for no
        tangential acceleration and the curvature bound on ``|c''|`` is spent on turning).
    turn_cone : bool
        Constrain the control-polygon legs by ``max_turn_deg`` (rounds >= 1).
    corner_chords : float
        With > 0 (static scenes), the corner corridor at a turning waypoint ``w`` is grown
        around the chord ``[w - f s e_in, w + f s e_out]`` (``f`` this value, ``s`` the
        shorter adjacent segment) when that chord is free, so the curve may cut the corner
        inside it; else (and with 0) around the outward bisector as described above.
        In [0, 1]; 0 (off) by default: with 0.25 the curves of the bench routes are 0.1-0.8 %
        shorter (median per scene, all 8 built-in scenes, the same certified seeds), but
        the solve of paper001-2d-complex took 3-5 ms more per path and no length target
        was met by it; 0.5 lengthened demo's curves.
    prune_rows : bool
        Leave the redundant rows of each corridor out of the QPs (no vertex of the corridor
        on their plane, :func:`~trajopt.smoothing.corridors.irredundant`): the same feasible
        set with about half the corridor rows on the paper-001 scenes.
    curvature_cones : bool
        When Clarabel solves a linearised QP, bound each second-derivative point by the
        exact ball ``|w| <= rho_i (+ sigma_i)`` as a second-order cone instead of the
        inner polytope ``m_l . w <= beta rho_i`` (2 x 26 rows per piece in 3D, 2 x 8 in
        2D): the same sound bound with more room (no factor ``beta``) and far fewer rows
        (:func:`_ball_cones`).  Other solvers (OSQP, qpsolvers backends) get the polytope.
    time_slack : float
        Half-width added to each corridor's time window, as a fraction of the
        polyline's flight time at cruise speed (>= 0).
    max_split : int
        Times a segment may be halved to separate it from swept movers (>= 0).
    tol : float
        Tightening of every inequality for the solver, relative to the scale
        (the polyline length); also the equality residual allowed (> 0).
    """

    solver: str = "osqp"
    fallback_solver: str | None = "clarabel"
    linearised_fallback_first: bool = True
    fallback_first: bool = False
    grow_corridors: int = 0
    max_iterations: int = 6
    continuity: int = 2
    pieces_per_corridor: int = 2
    corridor_pad: float = 0.5
    pad_turn_radii: float = 2.0
    w_length: float = 1.0
    w_accel: float = 1e-3
    w_jerk: float = 0.0
    trust_region: float = 0.5
    speed_floor: float = 0.9
    turn_cone: bool = False
    curvature_cones: bool = True
    prune_rows: bool = False
    corner_chords: float = 0.0
    homotopy: float = 0.0
    corner_corridors: bool = True
    corner_pieces: int = 1
    refine_layouts: int = 1
    reparametrise: bool = True
    knot_splits: int = 3
    elastic: float = 100.0
    time_slack: float = 0.03
    max_split: int = 3
    tol: float = 1e-7

    def __post_init__(self) -> None:
        if not isinstance(self.solver, str) or not self.solver:
            raise _bad("solver", "must be a non-empty string", self.solver)
        if self.fallback_solver is not None and (
            not isinstance(self.fallback_solver, str) or not self.fallback_solver
        ):
            raise _bad(
                "fallback_solver", "must be a non-empty string or None", self.fallback_solver
            )
        for name, lo in (
            ("max_iterations", 1),
            ("pieces_per_corridor", 1),
            ("max_split", 0),
            ("corner_pieces", 1),
            ("refine_layouts", 0),
            ("knot_splits", 0),
            ("grow_corridors", 0),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise _bad(name, f"must be an integer >= {lo}", v)
        if self.continuity not in (1, 2) or isinstance(self.continuity, bool):
            raise _bad("continuity", "must be 1 or 2", self.continuity)
        for name in (
            "corridor_pad",
            "pad_turn_radii",
            "w_length",
            "w_accel",
            "w_jerk",
            "time_slack",
            "elastic",
            "corner_chords",
        ):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or v < 0
            ):
                raise _bad(name, "must be a finite number >= 0", v)
        if self.corner_chords > 1.0:  # beyond the neighbouring waypoints
            raise _bad("corner_chords", "must be <= 1 (of the shorter segment)", self.corner_chords)
        if self.w_length + self.w_accel + self.w_jerk <= 0:
            raise _bad("w_length", "w_length + w_accel + w_jerk must be > 0", self.w_length)
        for name in ("trust_region", "tol"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or v <= 0
            ):
                raise _bad(name, "must be a finite number > 0", v)
        v = self.speed_floor
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 < v <= 1.0:
            raise _bad("speed_floor", "must be in (0, 1]", v)
        v = self.homotopy
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v < 1.0:
            raise _bad("homotopy", "must be in [0, 1)", v)
        if not isinstance(self.corner_corridors, bool):
            raise _bad("corner_corridors", "must be a bool", self.corner_corridors)
        if not isinstance(self.reparametrise, bool):
            raise _bad("reparametrise", "must be a bool", self.reparametrise)
        if not isinstance(self.turn_cone, bool):
            raise _bad("turn_cone", "must be a bool", self.turn_cone)
        if not isinstance(self.curvature_cones, bool):
            raise _bad("curvature_cones", "must be a bool", self.curvature_cones)
        if not isinstance(self.prune_rows, bool):
            raise _bad("prune_rows", "must be a bool", self.prune_rows)
        if not isinstance(self.fallback_first, bool):
            raise _bad("fallback_first", "must be a bool", self.fallback_first)
        if not isinstance(self.linearised_fallback_first, bool):
            raise _bad(
                "linearised_fallback_first", "must be a bool", self.linearised_fallback_first
            )


# --------------------------------------------------------------------------- layout
@dataclass
class _Layout:
    """Pieces, their corridors and breaks; scaling of the coordinates."""

    corridors: list[Corridor]
    owner: np.ndarray  # corridor of each piece (n,)
    h: np.ndarray  # piece widths in s (n,)
    init: np.ndarray  # initial control points (n, 4, d), scaled
    origin: np.ndarray
    scale: float
    dim: int
    #: corridor rows kept in the QP (:func:`_corridor_rows`), by ``(id(corridor), pruned)``
    kept: dict[tuple[int, bool], tuple[Corridor, np.ndarray, np.ndarray]] = dataclasses.field(
        default_factory=dict
    )
    #: the corridor block of the QP rows (:func:`_corridor_block`): key, corridors, arrays
    block: Any = None

    @property
    def n(self) -> int:
        return int(self.owner.shape[0])


def _corridor_block(
    lay: _Layout, prune: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The corridor rows of every control point of every piece: ``(cols (R, d), vals (R, d),
    rhs (R,), row norms (R,))`` (:func:`_corridor_rows` of each piece's corridor for its 4
    control points, the joints shared).  Cached on the layout until its corridors or
    pieces change."""
    d = lay.dim
    key = (lay.owner.tobytes(), prune, len(lay.corridors))
    hit = lay.block
    if (
        hit is not None
        and hit[0] == key
        and all(a is b for a, b in zip(hit[1], lay.corridors, strict=True))
    ):
        return hit[2]
    cl, vl, rl, nl = [], [], [], []
    for kc, cor in enumerate(lay.corridors):
        idx = np.flatnonzero(lay.owner == kc)
        if not len(idx):
            continue
        A, c = _corridor_rows(lay, cor, prune)
        m = A.shape[0]
        pts = np.arange(3 * int(idx[0]), 3 * int(idx[-1]) + 4)
        k = len(pts)
        cols = (pts[:, None, None] * d + np.arange(d)[None, None, :]).repeat(m, axis=1)
        cl.append(cols.reshape(k * m, d))
        vl.append(np.tile(A, (k, 1)))
        rl.append(np.tile(c, k))
        nl.append(np.tile(np.linalg.norm(A, axis=1), k))
    out = (
        np.concatenate(cl) if cl else np.zeros((0, d), dtype=np.intp),
        np.concatenate(vl) if vl else np.zeros((0, d)),
        np.concatenate(rl) if rl else np.zeros(0),
        np.concatenate(nl) if nl else np.zeros(0),
    )
    lay.block = (key, list(lay.corridors), out)
    return out


def _prune_all(lay: _Layout, cors: list[Corridor]) -> None:
    """Fill :attr:`_Layout.kept` for ``cors`` at once (:func:`irredundant_many`)."""
    masks = irredundant_many([c.A for c in cors], [c.c for c in cors], 1e-9 * lay.scale)
    for cor, keep in zip(cors, masks, strict=True):
        A = cor.A[keep]
        lay.kept[(id(cor), True)] = (cor, A, (cor.c[keep] - A @ lay.origin) / lay.scale)


def _corridor_rows(lay: _Layout, cor: Corridor, prune: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(A, c)`` of a corridor in the layout's scaled coordinates, its redundant rows dropped.

    With ``prune`` the rows on which no vertex of the corridor lies
    (:func:`~trajopt.smoothing.corridors.irredundant`) are left out: the polytope, and so
    every QP's feasible set, is the same (on the bench routes of paper001-3d-simple 48 %
    of the rows, of -2d-complex 61 %, all redundant by an LP test too).  Cached per
    corridor object for the rounds of a smoothing.
    """
    hit = lay.kept.get((id(cor), prune))
    if hit is None or hit[0] is not cor:
        if prune:
            _prune_all(lay, [cor])
        else:
            lay.kept[(id(cor), False)] = (cor, cor.A, (cor.c - cor.A @ lay.origin) / lay.scale)
        hit = lay.kept[(id(cor), prune)]
    return hit[1], hit[2]


def _var(i: int, k: int, d: int) -> int:
    """First column of control point ``k`` of piece ``i``: joints are shared, ``3 i + k``."""
    return (3 * i + k) * d


def _nvar(lay: _Layout) -> int:
    return (3 * lay.n + 1) * lay.dim


@dataclass
class QPData:
    """One QP in qpsolvers' form (scaled coordinates): ``min 1/2 x'Px + q'x``, ``Gx <= h``, ``Ax = b``.

    ``h`` is already tightened by ``tol``; ``h_true`` holds the sound bounds the
    solution is checked against.  ``lb``/``ub`` are the trust region (or ``None``).
    """

    P: Any
    q: np.ndarray
    G: Any
    h: np.ndarray
    h_true: np.ndarray
    A: Any
    b: np.ndarray
    lb: np.ndarray | None
    ub: np.ndarray | None
    families: dict[str, slice]
    #: elastic slacks appended after the control points: family name -> columns (one per piece)
    slack_cols: dict[str, slice] = dataclasses.field(default_factory=dict)
    #: the verified solution's slacks (set by :func:`_solve_verified`), by family
    slack_value: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    #: the curvature balls as second-order cones (:func:`_ball_cones`), or ``None``
    cones: BallCones | None = None

    @property
    def n_slack(self) -> int:
        return sum(sl.stop - sl.start for sl in self.slack_cols.values())


@dataclass
class BallCones:
    """The curvature-ball rows of a QP as second-order cones (Clarabel's form).

    Cone ``j`` is ``s_j = h[j (d+1) : (j+1)(d+1)] - G[same rows] x`` in
    ``{(t, z) : |z| <= t}``: ``t = rho_i + sigma_i`` (tightened by ``tol`` in ``h``,
    sound in ``h_true``), ``z = w_k`` the second-derivative point ``k`` of piece ``i``.
    ``replaces`` are the rows of the QP's ``G`` (the inner polytope of the same balls)
    left out when the cones are used.
    """

    G: Any
    h: np.ndarray
    h_true: np.ndarray
    dim: int
    replaces: np.ndarray


class _Rows:
    """Sparse rows collected in chunks of arrays; ``matrix()`` stacks them (CSC)."""

    def __init__(self, nvar: int) -> None:
        self.r: list[np.ndarray] = []
        self.c: list[np.ndarray] = []
        self.v: list[np.ndarray] = []
        self.rhs: list[np.ndarray] = []
        self.count = 0
        self.nvar = nvar

    def add(self, cols: np.ndarray, vals: np.ndarray, rhs: float) -> None:
        """One row ``vals . x[cols] (<=, =) rhs``."""
        self.add_bulk(np.asarray(cols)[None, :], np.asarray(vals, float)[None, :], np.array([rhs]))

    def add_bulk(self, cols: np.ndarray, vals: np.ndarray, rhs: np.ndarray) -> None:
        """Rows ``vals[j] . x[cols[j]] (<=, =) rhs[j]``; ``cols``, ``vals`` of shape (m, k)."""
        m, k = cols.shape
        self.r.append(np.repeat(self.count + np.arange(m), k))
        self.c.append(cols.ravel())
        self.v.append(vals.ravel())
        self.rhs.append(np.asarray(rhs, float).ravel())
        self.count += m

    def add_block(
        self, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, rhs: np.ndarray
    ) -> None:
        """Rows given as dense coefficient arrays: ``rows`` local ids (m,), cols/vals (m, k)."""
        del rows
        self.add_bulk(cols, vals, rhs)

    def __len__(self) -> int:
        return self.count

    def rhs_array(self) -> np.ndarray:
        return np.concatenate(self.rhs) if self.rhs else np.zeros(0)

    def matrix(self) -> Any:
        from scipy.sparse import csc_matrix

        if not self.r:
            return csc_matrix((0, self.nvar))
        v = np.concatenate(self.v)
        keep = v != 0.0
        r = np.concatenate(self.r)[keep]
        c = np.concatenate(self.c)[keep]
        return csc_matrix((v[keep], (r, c)), shape=(self.count, self.nvar))


def _objective(lay: _Layout, opts: OsqpOptions) -> tuple[Any, np.ndarray]:
    from scipy.sparse import csc_matrix

    d, n = lay.dim, lay.n
    g2, g1 = bernstein_gram(2), bernstein_gram(1)
    h = np.asarray(lay.h, dtype=float)[:, None, None]
    # the 4 x 4 block of every piece at once (n, 4, 4), summed into the shared points
    blocks = (
        opts.w_length / h * (D1.T @ g2 @ D1)
        + opts.w_accel / h**3 * (D2.T @ g1 @ D2)
        + opts.w_jerk / h**5 * (D3.T @ D3)
    )
    idx = 3 * np.arange(n)[:, None] + np.arange(4)
    rr = np.broadcast_to(idx[:, :, None], (n, 4, 4)).ravel()
    cc = np.broadcast_to(idx[:, None, :], (n, 4, 4)).ravel()
    # kron(base, I_d) directly: entry (r, c) of base on the d diagonal positions (r d + j, c d + j);
    # csc_matrix sums the duplicates at the shared joints
    ax = np.arange(d)
    m = 3 * n + 1
    P = csc_matrix(
        (
            np.repeat(2.0 * blocks.ravel(), d),
            (np.add.outer(rr * d, ax).ravel(), np.add.outer(cc * d, ax).ravel()),
        ),
        shape=(m * d, m * d),
    )  # qpsolvers: 1/2 x'Px
    return P, np.zeros(P.shape[0])


def _equalities(
    lay: _Layout, start: np.ndarray, goal: np.ndarray, continuity: int
) -> tuple[Any, np.ndarray]:
    d, n = lay.dim, lay.n
    rows = _Rows(_nvar(lay))
    for j in range(d):
        rows.add(np.array([_var(0, 0, d) + j]), np.array([1.0]), start[j])
        rows.add(np.array([_var(n - 1, 3, d) + j]), np.array([1.0]), goal[j])
    if n > 1:
        # per joint i and axis j (in that order): (P3 - P2)/h0 = (Q1 - Q0)/h1 scaled by h1,
        # then (C2) (P3 - 2 P2 + P1)/h0^2 = (Q2 - 2 Q1 + Q0)/h1^2 scaled by h1^2
        i = np.arange(n - 1)
        r = np.asarray(lay.h[1:] / lay.h[:-1], dtype=float)
        pk = 3 * i[:, None] + np.arange(4)  # points of piece i (n-1, 4)
        qk = pk + 3  # points of piece i + 1
        ax = np.arange(d)
        m = n - 1
        c1 = np.stack([pk[:, 3], pk[:, 2], qk[:, 1], qk[:, 0]], axis=1)  # (m, 4)
        v1 = np.stack([r, -r, -np.ones(m), np.ones(m)], axis=1)
        cols1 = c1[:, None, :] * d + ax[None, :, None]  # (m, d, 4)
        vals1 = np.broadcast_to(v1[:, None, :], (m, d, 4))
        if continuity >= 2:
            r2 = r * r
            c2 = np.stack([pk[:, 3], pk[:, 2], pk[:, 1], qk[:, 2], qk[:, 1], qk[:, 0]], axis=1)
            v2 = np.stack([r2, -2 * r2, r2, -np.ones(m), 2 * np.ones(m), -np.ones(m)], axis=1)
            cols2 = c2[:, None, :] * d + ax[None, :, None]  # (m, d, 6)
            vals2 = np.broadcast_to(v2[:, None, :], (m, d, 6))
            # interleave: the C1 row then the C2 row of each (joint, axis); pad C1 to 6 columns
            # with explicit zeros (dropped by ``matrix``)
            pad_c = np.concatenate([cols1, cols1[..., :2]], axis=2)
            pad_v = np.concatenate([vals1, np.zeros((m, d, 2))], axis=2)
            cols = np.stack([pad_c, cols2], axis=2).reshape(-1, 6)
            vals = np.stack([pad_v, vals2], axis=2).reshape(-1, 6)
        else:
            cols = cols1.reshape(-1, 4)
            vals = np.ascontiguousarray(vals1).reshape(-1, 4)
        rows.add_bulk(cols, vals, np.zeros(len(cols)))
    return rows.matrix(), rows.rhs_array()


def _inequalities(
    lay: _Layout,
    prev: np.ndarray | None,
    problem: SmoothProblem,
    opts: OsqpOptions,
    use: dict[str, bool],
    balls: dict[str, Any] | None = None,
) -> tuple[Any, np.ndarray, np.ndarray, dict[str, slice]]:
    """G, h (tightened), h_true and the row range of each family.

    ``balls``, when given, receives the curvature radii ``"rho"`` (n,) of the
    linearised round (for :func:`_ball_cones`).
    """
    d, n = lay.dim, lay.n
    rows = _Rows(_nvar(lay))
    norms: list[np.ndarray] = []
    fam: dict[str, slice] = {}
    ref = lay.init if prev is None else prev

    def mark(name: str, start: int) -> None:
        fam[name] = slice(start, len(rows))

    # corridors (the same block in every round of a layout: cached on it)
    s0 = len(rows)
    cols_c, vals_c, rhs_c, norm_c = _corridor_block(lay, opts.prune_rows)
    rows.add_bulk(cols_c, vals_c, rhs_c)
    norms.append(norm_c)
    mark("corridor", s0)

    pend_i: list[int] = []
    pend_c: list[np.ndarray] = []
    pend_v: list[np.ndarray] = []
    pend_r: list[float] = []

    def add_linear(i: int, coef_pts: np.ndarray, vec: np.ndarray, rhs: float) -> None:
        """Row sum_k coef_pts[k] * (vec . P_{i,k}) <= rhs (queued; see ``flush``)."""
        pend_i.append(i)
        pend_c.append(coef_pts)
        pend_v.append(vec)
        pend_r.append(rhs)

    def emit(pi: np.ndarray, coef: np.ndarray, vec: np.ndarray, rhs: np.ndarray) -> None:
        """Rows ``sum_k coef[r, k] * (vec[r] . P_{pi[r],k}) <= rhs[r]`` (arrays (R,), (R, 4),
        (R, d), (R,)): what ``add_linear`` + ``flush`` give, built at once."""
        cols = (3 * pi[:, None, None] + np.arange(4)[None, :, None]) * d + np.arange(d)
        vals = (coef[:, :, None] * vec[:, None, :]).reshape(len(pi), -1)
        rows.add_bulk(cols.reshape(len(pi), -1), vals, rhs)
        norms.append(np.linalg.norm(vals, axis=1))

    def flush() -> None:
        if not pend_i:
            return
        emit(np.array(pend_i), np.array(pend_c), np.array(pend_v), np.array(pend_r))
        pend_i.clear()
        pend_c.clear()
        pend_v.clear()
        pend_r.clear()

    # pitch (3D)
    tan_p = None
    if use.get("pitch", False) and problem.max_pitch_rad is not None and d == 3:
        tan_p = math.tan(problem.max_pitch_rad)
    s0 = len(rows)
    if tan_p is not None:
        ch = ref[:, 3] - ref[:, 0]  # (n, 3)
        uxy = ch[:, :2].copy()
        nu = np.linalg.norm(uxy, axis=1)
        for i in np.flatnonzero(nu <= 1e-12 * np.maximum(np.linalg.norm(ch, axis=1), 1e-300)):
            cor = lay.corridors[lay.owner[i]]
            uxy[i] = (cor.b - cor.a)[:2]
            nu[i] = np.linalg.norm(uxy[i])
            if nu[i] == 0.0:
                uxy[i], nu[i] = np.array([1.0, 0.0]), 1.0
        u = np.column_stack([uxy[:, 0] / nu, uxy[:, 1] / nu, np.zeros(n)])
        ti = np.full(n, tan_p)
        if opts.homotopy > 0.0 and prev is not None:
            for i in range(n):
                q = D1 @ prev[i]
                along = q @ u[i]
                if np.all(along > 0.0):
                    ti[i] = max(tan_p, opts.homotopy * float(np.max(np.abs(q[:, 2]) / along)))
        # per piece, for k in 0..2 and sign +, -: D1[k] . (sign e_z - tan u) <= 0
        ez = np.array([0.0, 0.0, 1.0])
        vp = ez[None, :] - ti[:, None] * u
        vm = -ez[None, :] - ti[:, None] * u
        vec = np.stack([vp, vm, vp, vm, vp, vm], axis=1).reshape(-1, 3)
        coef = np.tile(np.repeat(D1, 2, axis=0), (n, 1))
        emit(np.repeat(np.arange(n), 6), coef, vec, np.zeros(6 * n))
    mark("pitch", s0)

    # curvature and turn cone around the previous iterate's chord direction
    kmax = problem.max_curvature * lay.scale
    s0 = len(rows)
    if use.get("curvature", False) and math.isfinite(kmax) and prev is not None:
        mdirs, beta = ball_directions(d)
        ki = np.full(n, kmax)
        if opts.homotopy > 0.0:
            # homotopy: a piece far above the limit is first asked for a fraction of its excess
            ki = np.maximum(kmax, opts.homotopy * _piece_curvature_sampled(prev))
        u = _chord_dirs(prev)  # (n, d)
        q = np.einsum("kj,njd->nkd", D1, prev)  # hodograph points (n, 3, d)
        vmin = np.min(np.einsum("nkd,nd->nk", q, u), axis=1)
        chord = np.linalg.norm(prev[:, 3] - prev[:, 0], axis=1)
        v = np.where(
            vmin > 0.0,
            opts.speed_floor * vmin,
            0.5 * opts.speed_floor * np.maximum(chord, 1e-12),
        )
        v = np.maximum(v, 0.25 * opts.speed_floor * chord)
        rho = ki * v * v
        if balls is not None:
            balls["rho"] = rho
        nd = mdirs.shape[0]
        per = 3 + 2 * nd
        # per piece: 3 speed rows D1[k] . (-u) <= -v, then for k in 0, 1 the ball rows
        # D2[k] . m_l <= beta rho
        coef = np.concatenate([D1, np.repeat(D2, nd, axis=0)])  # (per, 4)
        vec = np.empty((n, per, d))
        vec[:, :3] = -u[:, None, :]
        vec[:, 3:] = np.tile(mdirs, (2, 1))[None]
        rhs = np.empty((n, per))
        rhs[:, :3] = -v[:, None]
        rhs[:, 3:] = (beta * rho)[:, None]
        emit(
            np.repeat(np.arange(n), per),
            np.tile(coef, (n, 1)),
            vec.reshape(-1, d),
            rhs.ravel(),
        )
    mark("curvature", s0)

    s0 = len(rows)
    turn = problem.max_turn_rad
    if (
        use.get("turn", False)
        and opts.turn_cone
        and turn is not None
        and prev is not None
        and turn < math.pi
    ):
        t = math.tan(0.5 * turn)
        for i in range(n):
            u = _chord_dir(prev[i])
            basis = _perp_basis(u)
            legs = np.array([[-1.0, 1.0, 0, 0], [0, -1.0, 1.0, 0], [0, 0, -1.0, 1.0]])
            for k in range(3):
                if d == 2:
                    e = basis[0]
                    for sg in (1.0, -1.0):
                        add_linear(i, legs[k], sg * e - t * u, 0.0)
                else:
                    for s1 in (1.0, -1.0):
                        for s2 in (1.0, -1.0):
                            add_linear(i, legs[k], s1 * basis[0] + s2 * basis[1] - t * u, 0.0)
    flush()
    mark("turn", s0)

    G = rows.matrix()
    h_true = rows.rhs_array()
    h = h_true - opts.tol * (np.concatenate(norms) if norms else np.zeros(0))
    return G, h, h_true, fam


def _piece_turns(ctrl: np.ndarray) -> np.ndarray:
    """Angle (rad) between the end tangents of each piece, and in 3D the larger of it and the
    horizontal one (a piece turning in plan loses pitch room under its one-direction cone)."""
    q = hodograph(ctrl, 1)
    a, b = q[:, 0], q[:, 2]

    def ang(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        nx = np.linalg.norm(x, axis=1)
        ny = np.linalg.norm(y, axis=1)
        c = np.einsum("ij,ij->i", x, y) / np.maximum(nx * ny, 1e-300)
        return np.asarray(np.arccos(np.clip(c, -1.0, 1.0)))

    t = ang(a, b)
    if ctrl.shape[2] == 3:
        t = np.maximum(t, ang(a[:, :2], b[:, :2]))
    return t


def _split_pieces(
    lay: _Layout, ctrl: np.ndarray, share: float = 0.3, mask: np.ndarray | None = None
) -> np.ndarray:
    """Halve (de Casteljau at u = 1/2) the pieces that turn most; update ``lay`` in place.

    A piece is split when its turn (:func:`_piece_turns`) is at least ``share`` of the largest
    and above 5 degrees (the largest is always split).  The halves are the same curve, in the
    same corridor (their control points are convex combinations of the piece's), so the
    iterate stays feasible for the corridors and its continuity.  ``mask`` (n,) bool, when
    given, names the pieces to split instead.  Returns the new iterate.
    """
    if mask is None:
        t = _piece_turns(ctrl)
        mask = (t >= share * float(np.max(t))) & (t > math.radians(5.0))
        mask[int(np.argmax(t))] = True
    new_c, new_i, owner, h = [], [], [], []
    for i in range(lay.n):
        if not mask[i]:
            new_c.append(ctrl[i])
            new_i.append(lay.init[i])
            owner.append(lay.owner[i])
            h.append(lay.h[i])
            continue
        for src, dst in ((ctrl[i], new_c), (lay.init[i], new_i)):
            dst.extend(split_bezier(src, 0.5))
        owner += [lay.owner[i], lay.owner[i]]
        h += [0.5 * lay.h[i], 0.5 * lay.h[i]]
    lay.owner = np.array(owner)
    lay.h = np.array(h)
    lay.init = np.array(new_i)
    return np.array(new_c)


def _arc_widths(ctrl: np.ndarray, floor: float = 0.05) -> np.ndarray:
    """Piece widths ``h_i`` in ``s`` proportional to the pieces' arc lengths (sum 1).

    With these widths the curve of ``ctrl`` re-expressed in ``s`` has a nearly constant speed
    ``|c'(s)|``: the C1/C2 joints then ask for no tangential acceleration, so the bound on
    ``|c''|`` (curvature) is spent on turning only, and ``int |c'|^2 ds`` tracks the length
    squared (equality at constant speed).  Each width is at least ``floor`` times the mean.
    """
    lens = _piece_lengths(ctrl)
    lens = np.maximum(lens, floor * max(float(np.mean(lens)), 1e-300))
    return np.asarray(lens / lens.sum())


def _chord_dirs(ctrl: np.ndarray) -> np.ndarray:
    """:func:`_chord_dir` of every piece of ``ctrl`` (n, 4, d): unit chords (n, d)."""
    ch = ctrl[:, 3] - ctrl[:, 0]
    nrm = np.linalg.norm(ch, axis=1)
    out = ch / np.where(nrm > 0.0, nrm, 1.0)[:, None]
    for i in np.flatnonzero(~(nrm > 0.0)):
        out[i] = _chord_dir(ctrl[i])
    return out


def _chord_dir(ctrl: np.ndarray) -> np.ndarray:
    ch = ctrl[3] - ctrl[0]
    nrm = np.linalg.norm(ch)
    if nrm <= 0.0:
        ch = np.sum(D1 @ ctrl, axis=0)
        nrm = np.linalg.norm(ch)
    return ch / nrm if nrm > 0 else np.eye(ctrl.shape[1])[0]


def _perp_basis(u: np.ndarray) -> np.ndarray:
    if u.shape[0] == 2:
        return np.array([[-u[1], u[0]]])
    a = np.eye(3)[int(np.argmin(np.abs(u)))]
    e1 = np.cross(u, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    return np.array([e1, e2])


def build_qp(
    lay: _Layout,
    prev: np.ndarray | None,
    problem: SmoothProblem,
    opts: OsqpOptions,
    use: dict[str, bool],
    trust: bool,
    strict: bool = False,
) -> QPData:
    """The QP of one SQP round (scaled coordinates); ``strict``: no elastic slacks."""
    P, q = _objective(lay, opts)
    start = (problem.waypoints[0] - lay.origin) / lay.scale
    goal = (problem.waypoints[-1] - lay.origin) / lay.scale
    A, b = _equalities(lay, start, goal, opts.continuity)
    balls: dict[str, Any] = {}
    G, h, h_true, fam = _inequalities(lay, prev, problem, opts, use, balls)
    lb = ub = None
    if trust and prev is not None:
        chords = np.maximum(
            np.linalg.norm(prev[:, 3] - prev[:, 0], axis=1),
            np.linalg.norm(lay.init[:, 3] - lay.init[:, 0], axis=1),
        )
        per_pt = np.concatenate([np.repeat(chords, 3), chords[-1:]])
        per_pt[3:-1:3] = np.minimum(chords[:-1], chords[1:])  # joints: the smaller piece
        delta = np.repeat(opts.trust_region * per_pt, lay.dim)
        x0 = _shared(prev).ravel()
        lb, ub = x0 - delta, x0 + delta
    qp = QPData(P, q, G, h, h_true, A, b, lb, ub, fam)
    if opts.elastic > 0.0 and not strict:
        _add_slacks(qp, lay, opts, problem.dim)
    if opts.curvature_cones and "rho" in balls:
        qp.cones = _ball_cones(qp, lay, balls["rho"], opts.tol)
    return qp


def _ball_cones(qp: QPData, lay: _Layout, rho: np.ndarray, tol: float) -> BallCones:
    """The curvature balls ``|w_{i,k}| <= rho_i + sigma_i`` as second-order cones.

    ``w_{i,k} = sum_j D2[k, j] P_{i,j}`` (k = 0, 1) are the second-derivative control
    points of piece ``i`` (scaled coordinates, shape (d,)); ``|c''| <= rho_i`` on the
    piece follows from the convex hull, as for the inner polytope ``m_l . w <= beta rho_i``
    of the QP's rows, which these cones replace (:attr:`BallCones.replaces`) when Clarabel
    solves the QP.  ``sigma_i`` is the piece's curvature slack (elastic mode, else 0).
    The cone's ``t`` is tightened by ``tol |D2[k]|`` in ``h``, as the rows are.

    Parameters
    ----------
    qp : QPData
        The QP with its curvature family (``3 + 2 L`` rows per piece: 3 speed rows, then
        the ``L`` ball rows of ``w_0`` and of ``w_1``).
    lay : _Layout
    rho : numpy.ndarray, shape (n,)
        The radii ``kappa_max v_i^2`` of the round.
    tol : float
    """
    from scipy.sparse import csc_matrix

    d, n = lay.dim, lay.n
    nd = ball_directions(d)[0].shape[0]
    per = 3 + 2 * nd
    sl = qp.families["curvature"]
    base = sl.start + per * np.arange(n)[:, None] + 3 + np.arange(2 * nd)[None, :]
    replaces = base.ravel()
    # cone (i, k): row 0 is t = rho_i + sigma_i, rows 1..d are z = w_{i,k}
    nc = 2 * n
    w = d + 1
    ii = np.repeat(np.arange(n), 2)  # piece of each cone
    kk = np.tile(np.arange(2), n)  # its second-derivative point
    # z rows: -D2[k, j] at column (3 i + j) d + r (s = h - G x = w)
    rows_z = (np.arange(nc) * w)[:, None, None] + 1 + np.arange(d)[None, None, :]  # (nc, 1, d)
    rows_z = np.broadcast_to(rows_z, (nc, 4, d))
    cols_z = ((3 * ii)[:, None, None] + np.arange(4)[None, :, None]) * d + np.arange(d)
    vals_z = np.broadcast_to(-D2[kk][:, :, None], (nc, 4, d))
    r_l, c_l, v_l = [rows_z.ravel()], [cols_z.ravel()], [vals_z.ravel()]
    sc = qp.slack_cols.get("curvature")
    if sc is not None:  # t = rho_i + sigma_i: -1 at the slack column
        r_l.append(np.arange(nc) * w)
        c_l.append(sc.start + ii)
        v_l.append(-np.ones(nc))
    ncol = qp.P.shape[0]
    v = np.concatenate(v_l)
    keep = v != 0.0
    G = csc_matrix(
        (v[keep], (np.concatenate(r_l)[keep], np.concatenate(c_l)[keep])), shape=(nc * w, ncol)
    )
    h_true = np.zeros(nc * w)
    h_true[::w] = rho[ii]
    h = h_true.copy()
    h[::w] -= tol * np.linalg.norm(D2, axis=1)[kk] * math.sqrt(d)
    return BallCones(G=G, h=h, h_true=h_true, dim=w, replaces=replaces)


def _add_slacks(qp: QPData, lay: _Layout, opts: OsqpOptions, d: int) -> None:
    """Elastic mode: one slack ``sigma_i >= 0`` per piece and family (pitch, curvature ball).

    The pitch rows of piece ``i`` become ``+-q_z - tan(gamma) u . q_xy <= sigma_i`` and its
    curvature-ball rows ``m_l . w_k <= beta rho_i + sigma_i``; the objective gains
    ``elastic * sum sigma`` (an exact l1 penalty: for a large enough weight the slacks are 0
    whenever the linearised QP is feasible).  A QP that would be infeasible around a poor
    iterate (the bare corridor curve hugging the corners) thus still returns the least
    violating curve, around which the next round linearises.  A curve whose slacks are not 0
    keeps the limits only if the certificate says so.
    """
    from scipy.sparse import csc_matrix

    nx = qp.P.shape[0]
    n = lay.n
    ndir = ball_directions(d)[0].shape[0]
    cols: dict[str, slice] = {}
    r_idx: list[np.ndarray] = []
    k = nx
    for fam, per, skip in (("pitch", 6, 0), ("curvature", 3 + 2 * ndir, 3)):
        sl = qp.families.get(fam)
        if sl is None or sl.stop - sl.start != n * per:
            continue
        r_idx.append(sl.start + np.arange(n * per).reshape(n, per)[:, skip:])  # (n, per - skip)
        cols[fam] = slice(k, k + n)
        k += n
    ns = k - nx
    if ns == 0:
        return
    m = qp.G.shape[0]
    # CSC columns appended directly (no hstack / vstack): slack column j holds -1 in the rows
    # of its piece's family (ascending) and -1 in its own new row m + j (sigma_j >= 0)
    G = qp.G.tocsc()
    per_col = [np.concatenate([r, (m + off + np.arange(n))[:, None]], axis=1)
               for off, r in zip(range(0, ns, n), r_idx, strict=True)]  # fmt: skip
    new_rows = np.concatenate([pc.reshape(-1) for pc in per_col])
    counts = np.concatenate([np.full(n, pc.shape[1]) for pc in per_col])
    indptr = np.concatenate([G.indptr, G.indptr[-1] + np.cumsum(counts)])
    qp.G = csc_matrix(
        (
            np.concatenate([G.data, -np.ones(len(new_rows))]),
            np.concatenate([G.indices, new_rows]),
            indptr,
        ),
        shape=(m + ns, nx + ns),
    )
    qp.h = np.concatenate([qp.h, np.zeros(ns)])
    qp.h_true = np.concatenate([qp.h_true, np.zeros(ns)])
    qp.families["slack"] = slice(m, m + ns)
    qp.P = _zero_columns(qp.P, ns, ns)
    qp.q = np.concatenate([qp.q, np.full(ns, opts.elastic)])
    qp.A = _zero_columns(qp.A, ns, 0)
    if qp.lb is not None and qp.ub is not None:
        qp.lb = np.concatenate([qp.lb, np.zeros(ns)])
        qp.ub = np.concatenate([qp.ub, np.full(ns, 1e6)])
    qp.slack_cols = cols


def _zero_columns(M: Any, ncol: int, nrow: int) -> Any:
    """``M`` (CSC) with ``ncol`` zero columns and ``nrow`` zero rows appended."""
    from scipy.sparse import csc_matrix

    M = M.tocsc()
    indptr = np.concatenate([M.indptr, np.full(ncol, M.indptr[-1])])
    return csc_matrix((M.data, M.indices, indptr), shape=(M.shape[0] + nrow, M.shape[1] + ncol))


# --------------------------------------------------------------------------- solve
def _solve(
    qp: QPData, solver: str, x0: np.ndarray | None, precise: bool = False
) -> tuple[str, np.ndarray | None, str]:
    """(status, x, raw) with status in {"ok", "infeasible", "unsolved", "solver_error"}.

    ``solver="osqp"`` calls the ``osqp`` package directly (:func:`_solve_osqp`); any other
    name goes through qpsolvers, imported only then (it imports every installed backend:
    ~18 MB and ~80 ms per process).  Both report ``(found, x, raw status)`` and are mapped
    to the same statuses here.
    """
    settings = dict(_SOLVER_DEFAULTS.get(solver, {}))
    if precise and solver == "osqp":
        settings.update(eps_abs=1e-10, eps_rel=1e-10, max_iter=2000)
    if precise and solver == "clarabel":
        settings.update(iterative_refinement_enable=True)
    try:
        if solver == "osqp":
            found, x_sol, raw = _solve_osqp(qp, x0, settings)
        elif solver == "clarabel":
            found, x_sol, raw = _solve_clarabel(qp, settings)
        else:
            found, x_sol, raw = _solve_qpsolvers(qp, solver, x0, settings)
    except Exception as exc:  # a solver crash is an outcome, not misuse
        return "solver_error", None, f"{type(exc).__name__}: {exc}"
    low = raw.lower().replace(" ", "")
    if not found and x_sol is not None and low in ("almostsolved", "solvedinaccurate"):
        # a near-solution: usable only if it meets the sound constraints, which
        # _solve_verified checks exactly as for a "solved" one
        x = np.asarray(x_sol, dtype=float)
        if x.shape == qp.q.shape and np.all(np.isfinite(x)):
            return "ok", x, raw
    if not found or x_sol is None:
        if _proves_infeasible(raw):
            return "infeasible", None, raw
        # e.g. osqp's "maximum iterations reached", clarabel's "AlmostPrimalInfeasible" or a
        # dual infeasibility (an unbounded QP): no proof, the next solver gets its turn
        return "unsolved", None, raw
    x = np.asarray(x_sol, dtype=float)
    if x.shape != qp.q.shape or not np.all(np.isfinite(x)):
        return "solver_error", None, raw
    return "ok", x, raw


def _proves_infeasible(raw: str) -> bool:
    """True when a raw status is a proof of primal infeasibility.

    osqp's "primal infeasible", clarabel's "PrimalInfeasible", or another solver's status
    naming infeasibility; never an approximate verdict ("inaccurate", "Almost...") nor a
    dual infeasibility (an unbounded problem, not an empty one).
    """
    low = raw.lower().replace(" ", "").replace("_", "")
    if any(w in low for w in ("inaccurate", "almost", "dual")):
        return False
    return "infeas" in low


def _osqp_constraints(qp: QPData) -> tuple[Any, np.ndarray, np.ndarray]:
    """OSQP's ``l <= A x <= u`` from the QP: rows ``G`` (``-inf <= . <= h``), ``A`` (``= b``),
    then the identity for ``lb <= x <= ub`` when there is a trust region (qpsolvers' order).
    """
    from scipy.sparse import eye, vstack

    n = qp.q.shape[0]
    mats = [qp.G, qp.A]
    lo = [np.full(qp.h.shape, -np.inf), qp.b]
    hi = [qp.h, qp.b]
    if qp.lb is not None or qp.ub is not None:
        mats.append(eye(n, format="csc"))
        lo.append(qp.lb if qp.lb is not None else np.full(n, -np.inf))
        hi.append(qp.ub if qp.ub is not None else np.full(n, np.inf))
    return vstack(mats, format="csc"), np.concatenate(lo), np.concatenate(hi)


#: osqp >= 1.0 names of the settings (the old names still work there, with a DeprecationWarning).
_OSQP_RENAMED = {"polish": "polishing", "warm_start": "warm_starting"}


def _solve_osqp(
    qp: QPData, x0: np.ndarray | None, settings: dict[str, Any]
) -> tuple[bool, np.ndarray | None, str]:
    """One OSQP solve (``osqp.OSQP().setup(P, q, A, l, u, **settings)``), warm-started at ``x0``.

    Returns ``(found, x, raw status)``: ``found`` is OSQP's own ``OSQP_SOLVED`` (never
    trusted: the caller checks the residuals), ``x`` its last iterate (``None`` when it
    has none), ``raw`` its status text ("solved", "maximum iterations reached", ...).
    """
    import osqp

    A, lo, hi = _osqp_constraints(qp)
    settings = {_OSQP_RENAMED.get(k, k): v for k, v in settings.items()}
    solver = osqp.OSQP()
    solver.setup(P=qp.P, q=qp.q, A=A, l=lo, u=hi, **settings)
    if x0 is not None:
        solver.warm_start(x=x0)
    res = solver.solve(raise_error=False)
    found = res.info.status_val == osqp.SolverStatus.OSQP_SOLVED
    x = None if res.x is None else np.asarray(res.x, dtype=float)
    return bool(found), x, str(res.info.status)


def _solve_clarabel(
    qp: QPData, settings: dict[str, Any], cones: bool = True
) -> tuple[bool, np.ndarray | None, str]:
    """One Clarabel solve, called directly: ``(found, x, raw status)``.

    The same conic form qpsolvers' clarabel path builds (so the same solution): rows
    ``A x + s = b`` with ``s`` in the zero cone, then ``G``, ``-I`` (``-lb``), ``I``
    (``ub``) with ``s >= 0``; ``found`` is ``Solved`` (never trusted: the caller checks
    the residuals), ``raw`` the status name ("Solved", "AlmostSolved", "PrimalInfeasible").
    Calling it directly saves qpsolvers' import (all its backends) and its conversions.
    With ``cones`` and ``qp.cones`` (:func:`_ball_cones`), the curvature-ball rows of
    ``G`` are replaced by their second-order cones, appended last.
    """
    import clarabel
    from scipy.sparse import eye, vstack

    n = qp.q.shape[0]
    soc = qp.cones if cones else None
    G0, h0 = qp.G, qp.h
    if soc is not None:
        keep = np.ones(G0.shape[0], dtype=bool)
        keep[soc.replaces] = False
        G0, h0 = G0[np.flatnonzero(keep)], h0[keep]
    mats, rhs = [G0], [h0]
    if qp.lb is not None:
        mats.append(-eye(n, format="csc"))
        rhs.append(-qp.lb)
    if qp.ub is not None:
        mats.append(eye(n, format="csc"))
        rhs.append(qp.ub)
    kinds = [clarabel.ZeroConeT(qp.b.shape[0]), clarabel.NonnegativeConeT(sum(map(len, rhs)))]
    if soc is not None:
        mats.append(soc.G)
        rhs.append(soc.h)
        kinds += [clarabel.SecondOrderConeT(soc.dim)] * (soc.h.shape[0] // soc.dim)
    G = vstack(mats, format="csc") if len(mats) > 1 else G0
    h = np.concatenate(rhs)
    st = clarabel.DefaultSettings()
    for key, value in settings.items():
        setattr(st, key, value)
    solver = clarabel.DefaultSolver(
        qp.P, qp.q, vstack([qp.A, G], format="csc"), np.concatenate([qp.b, h]), kinds, st
    )
    res = solver.solve()
    found = res.status == clarabel.SolverStatus.Solved
    return bool(found), np.asarray(res.x, dtype=float), str(res.status)


def _solve_qpsolvers(
    qp: QPData, solver: str, x0: np.ndarray | None, settings: dict[str, Any]
) -> tuple[bool, np.ndarray | None, str]:
    """One solve through ``qpsolvers.solve_problem``: ``(found, x, raw status)``."""
    import qpsolvers

    prob = qpsolvers.Problem(qp.P, qp.q, qp.G, qp.h, qp.A, qp.b, qp.lb, qp.ub)
    # qpsolvers warns on stderr when a backend stops early ("maximum iterations
    # reached"); the status is read and reported by the caller, so the warning is noise
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        sol = qpsolvers.solve_problem(prob, solver=solver, initvals=x0, **settings)
    return bool(sol.found), sol.x, _raw_status(sol)


@functools.cache
def _installed(solver: str) -> bool:
    """Whether QP solver ``solver`` can be used; osqp and clarabel without importing qpsolvers.

    Cached per process (``importlib.util.find_spec`` walks ``sys.path``: ~0.1-0.3 ms a call,
    several calls per smoothing)."""
    if solver in ("osqp", "clarabel"):
        import importlib.util

        return importlib.util.find_spec(solver) is not None
    import qpsolvers

    return solver in qpsolvers.available_solvers


def _raw_status(sol: Any) -> str:
    ext = getattr(sol, "extras", None) or {}
    info = ext.get("info") if isinstance(ext, dict) else None
    for attr in ("status", "status_val"):
        if info is not None and hasattr(info, attr):
            return str(getattr(info, attr))
    if isinstance(ext, dict) and "status" in ext:
        return str(ext["status"])
    return "solved" if getattr(sol, "found", False) else "not found"


def _snap(
    lay: _Layout, x: np.ndarray, start: np.ndarray, goal: np.ndarray, continuity: int
) -> np.ndarray:
    """Control points (n, 4, d) with the endpoints and the C1 joints exact.

    ``P_{i+1,1} = P_{i,3} + (h_{i+1} / h_i) (P_{i,3} - P_{i,2})`` from the solver's own
    ``P_{i,2}, P_{i,3}`` (never from an already snapped point, so nothing propagates along the
    chain); the C2 relations are left at the solver's residual (a curvature jump of that size
    is harmless, whereas a tangent kink of 1e-9 rad is a corner to the certificate).
    """
    del continuity
    g = x[: (3 * lay.n + 1) * lay.dim].reshape(3 * lay.n + 1, lay.dim)  # slacks (if any) after
    p = np.stack([g[3 * i : 3 * i + 4] for i in range(lay.n)]).copy()
    p[0, 0] = start
    p[-1, 3] = goal
    if lay.n > 1:
        p[1:, 0] = p[:-1, 3]
    for i in range(lay.n - 1):
        r = lay.h[i + 1] / lay.h[i]
        p[i + 1, 1] = p[i, 3] + r * (p[i, 3] - p[i, 2])
    return p


# --------------------------------------------------------------------------- helpers
_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)
_GL_U = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


def _piece_lengths(ctrl: np.ndarray) -> np.ndarray:
    """Arc length of each cubic piece (n, 4, d) by 16-point Gauss-Legendre."""
    from trajopt.core.curve import bernstein

    b2 = bernstein(2, _GL_U)  # (16, 3)
    q = hodograph(ctrl, 1)  # (n, 3, d)
    vel = np.einsum("gk,nkd->ngd", b2, q)
    return np.asarray(np.linalg.norm(vel, axis=2) @ _GL_W)


def _max_curvature_sampled(ctrl: np.ndarray, m: int = 24) -> float:
    return float(np.max(_piece_curvature_sampled(ctrl, m)))


def _piece_curvature_sampled(ctrl: np.ndarray, m: int = 24) -> np.ndarray:
    """Largest sampled curvature of each piece (n,), scaled units."""
    from trajopt.core.curve import bernstein

    u = np.linspace(0.0, 1.0, m)
    q = hodograph(ctrl, 1)
    w = hodograph(ctrl, 2)
    v = np.einsum("gk,nkd->ngd", bernstein(2, u), q)
    a = np.einsum("gk,nkd->ngd", bernstein(1, u), w)
    sp = np.linalg.norm(v, axis=2)
    if ctrl.shape[2] == 2:
        cr = np.abs(v[..., 0] * a[..., 1] - v[..., 1] * a[..., 0])
    else:
        cr = np.linalg.norm(np.cross(v, a), axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(sp > 0, cr / sp**3, np.inf)
    return np.asarray(np.max(k, axis=1))


def _legs_turn(ctrl: np.ndarray) -> float:
    """Largest angle (rad) between successive legs of the control polygon (joints included)."""
    legs = np.concatenate([ctrl[0, 1:] - ctrl[0, :-1]] + [c[1:] - c[:-1] for c in ctrl[1:]])
    n = np.linalg.norm(legs, axis=1)
    legs = legs[n > 0]
    if len(legs) < 2:
        return 0.0
    a, b = legs[:-1], legs[1:]
    dot = np.einsum("ij,ij->i", a, b)
    if legs.shape[1] == 2:
        cr = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    else:
        cr = np.linalg.norm(np.cross(a, b), axis=1)
    return float(np.max(np.arctan2(cr, dot)))


def _round0_fine(
    ctrl: np.ndarray, kmax: float, pitch: float | None, turn: float | None = None
) -> bool:
    """A cheap gate before the certificate: sampled curvature, pitch at the hodograph's control
    points (and the control-polygon turn when asked) within the limits.  Not a proof."""
    if turn is not None and _legs_turn(ctrl) > turn:
        return False
    if math.isfinite(kmax) and _max_curvature_sampled(ctrl) > kmax:
        return False
    if pitch is not None and ctrl.shape[2] == 3:
        # a quick gate at the hodograph's control points only: the pitch cone is not convex, so
        # this proves nothing between them (the certificate decides)
        q = hodograph(ctrl, 1)
        tz = np.abs(q[..., 2]) - math.tan(pitch) * np.linalg.norm(q[..., :2], axis=2)
        if np.any(tz > 0.0):
            return False
    return True


def _shared(ctrl: np.ndarray) -> np.ndarray:
    """The ``3 n + 1`` shared control points of pieces (n, 4, d)."""
    return np.concatenate([ctrl[0], ctrl[1:, 1:].reshape(-1, ctrl.shape[2])])


def _windows(
    problem: SmoothProblem, opts: OsqpOptions, pts: np.ndarray
) -> tuple[np.ndarray | None, float]:
    """Cruise-speed arrival times at ``pts`` along the polyline, and the slack (s)."""
    sc = problem.scene
    if not any(ob.moving for ob in sc.obstacles):
        return None, 0.0
    v = sc.vehicle.cruise_speed
    if v is None or not v > 0:
        return None, 0.0
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    times = cum / float(v)
    return times, opts.time_slack * float(times[-1])


@dataclass
class _Item:
    """A corridor of the layout: its segment, time span, pieces and their length estimate (m)."""

    a: np.ndarray
    b: np.ndarray
    ta: float
    tb: float
    pieces: int
    length: float
    corner: bool
    depth: int = 0
    #: a chord corner (``corner_chords``): the bisector corner to fall back to, ``(a, b)``
    alt: tuple[np.ndarray, np.ndarray] | None = None


def _pad(opts: OsqpOptions, problem: SmoothProblem, length: float) -> float:
    rmin = problem.scene.vehicle.min_turn_radius or 0.0
    return opts.corridor_pad * length + opts.pad_turn_radii * rmin + 2.0 * problem.clearance


def _segments_with_corridors(
    problem: SmoothProblem, opts: OsqpOptions
) -> tuple[list[Corridor], list[_Item]]:
    """Corridors of the polyline segments (halved where swept movers cut them) and corners.

    A corner corridor sits at every interior waypoint ``w`` turning by ``theta > 2`` degrees:
    the corridor of the short segment from ``w`` along the outward bisector, of length
    ``min(r_min (1 / cos(theta / 2) - 1), 2 r_min)`` (halved until the segment is free, down
    to the point ``w`` itself), so that a curve keeping the turn radius may swing wide of a
    corner that an obstacle hugs.
    """
    sc = problem.scene
    w = problem.waypoints
    r = problem.clearance
    rmin = float(sc.vehicle.min_turn_radius or 0.0)
    times, slack = _windows(problem, opts, w)
    tol_room = 1e-6 * r + 1e-12

    def win(ta: float, tb: float) -> tuple[float, float] | None:
        return None if times is None else (ta - slack, tb + slack)

    todo: list[_Item] = []
    for k in range(len(w) - 1):
        ta = tb = 0.0
        if times is not None:
            ta, tb = float(times[k]), float(times[k + 1])
        if k > 0 and opts.corner_corridors:
            e1 = w[k] - w[k - 1]
            e2 = w[k + 1] - w[k]
            e1 = e1 / np.linalg.norm(e1)
            e2 = e2 / np.linalg.norm(e2)
            theta = math.atan2(float(np.linalg.norm(e1 - e2 * (e1 @ e2))), float(e1 @ e2))
            if theta > math.radians(2.0):
                out = e1 - e2
                out = out / np.linalg.norm(out)
                half = 0.5 * theta
                delta = min(rmin * (1.0 / max(math.cos(half), 1e-9) - 1.0), 2.0 * rmin)
                seg = min(
                    float(np.linalg.norm(w[k] - w[k - 1])), float(np.linalg.norm(w[k + 1] - w[k]))
                )
                est = max(rmin * theta, 0.5 * seg / opts.pieces_per_corridor)
                if opts.corner_chords > 0.0 and times is None:
                    # the chord across the corner; the bisector corner if it is not free
                    dc = opts.corner_chords * seg
                    p, q = w[k] - dc * e1, w[k] + dc * e2
                    alt = (w[k].copy(), w[k] + delta * out)
                    est_c = max(float(np.linalg.norm(q - p)), 1e-9)
                    todo.append(_Item(p, q, ta, ta, opts.corner_pieces, est_c, True, 0, alt))
                else:
                    todo.append(
                        _Item(w[k], w[k] + delta * out, ta, ta, opts.corner_pieces, est, True)
                    )
        todo.append(_Item(w[k], w[k + 1], ta, tb, opts.pieces_per_corridor, 0.0, False))
    cors: list[Corridor] = []
    items: list[_Item] = []
    # the first corridor of every item at once (the same corridors as build_corridor's, the
    # separating planes of the static obstacles batched over all segments)
    first: dict[int, Corridor] = {}
    if todo:
        batch = build_corridors(
            sc,
            np.array([it.a for it in todo]),
            np.array([it.b for it in todo]),
            r,
            np.array([_pad(opts, problem, float(np.linalg.norm(it.b - it.a))) for it in todo]),
            [win(it.ta, it.tb) for it in todo],
        )
        first = {id(it): cor for it, cor in zip(todo, batch, strict=True)}
    while todo:
        it = todo.pop(0)
        L = float(np.linalg.norm(it.b - it.a))
        pre = first.pop(id(it), None)
        if pre is not None:
            cor = pre
        else:
            cor = build_corridor(sc, it.a, it.b, r, _pad(opts, problem, L), win(it.ta, it.tb))
        if it.corner and it.alt is not None:
            if cor.room >= -tol_room:
                cors.append(cor)
                items.append(it)
                continue
            it.a, it.b = it.alt  # the chord is not free: the bisector corner instead
            it.alt = None
            L = float(np.linalg.norm(it.b - it.a))
            cor = build_corridor(sc, it.a, it.b, r, _pad(opts, problem, L), win(it.ta, it.tb))
        if it.corner:
            for _ in range(3):
                if cor.room >= -tol_room:
                    break
                it.b = it.a + 0.5 * (it.b - it.a)
                L = float(np.linalg.norm(it.b - it.a))
                cor = build_corridor(sc, it.a, it.b, r, _pad(opts, problem, L), win(it.ta, it.tb))
            if cor.room < -tol_room:
                it.b = it.a.copy()
                cor = build_corridor(sc, it.a, it.b, r, _pad(opts, problem, 0.0), win(it.ta, it.tb))
        elif cor.room < -tol_room and cor.movers and it.depth < opts.max_split:
            m = 0.5 * (it.a + it.b)
            tm = 0.5 * (it.ta + it.tb)
            todo[:0] = [
                _Item(it.a, m, it.ta, tm, it.pieces, 0.0, False, it.depth + 1),
                _Item(m, it.b, tm, it.tb, it.pieces, 0.0, False, it.depth + 1),
            ]
            continue
        if not it.corner:
            it.length = L
        cors.append(cor)
        items.append(it)
    return cors, items


def _layout(
    problem: SmoothProblem, opts: OsqpOptions, cors: list[Corridor], items: list[_Item]
) -> _Layout:
    d = problem.dim
    w = problem.waypoints
    origin = w[0].copy()
    scale = max(problem.length, 1e-300)
    init, owner, lens = [], [], []
    for k, (cor, it) in enumerate(zip(cors, items, strict=True)):
        a = (cor.a - origin) / scale
        b = (cor.b - origin) / scale if (not it.corner or it.alt is not None) else a
        m = it.pieces
        for j in range(m):
            p0 = a + (b - a) * (j / m)
            p1 = a + (b - a) * ((j + 1) / m)
            init.append(np.stack([p0 + (p1 - p0) * (t / 3.0) for t in range(4)]))
            owner.append(k)
            lens.append(it.length / m)
    lens_a = np.maximum(np.array(lens), 1e-9 * scale)
    h = lens_a / lens_a.sum()
    return _Layout(cors, np.array(owner), h, np.array(init), origin, scale, d)


def _curve(lay: _Layout, ctrl_scaled: np.ndarray) -> PiecewiseBezier:
    from trajopt.core.curve import PiecewiseBezier

    pts = lay.origin + lay.scale * ctrl_scaled
    breaks = np.concatenate([[0.0], np.cumsum(lay.h)])
    breaks[-1] = 1.0
    return PiecewiseBezier(pts, breaks=breaks)


def _check_residuals(
    qp: QPData,
    lay: _Layout,
    ctrl: np.ndarray,
    x_raw: np.ndarray,
    tol: float,
    cones: bool = False,
) -> str | None:
    """None when the snapped solution meets the sound constraints, else a message.

    ``cones``: the solution is one of the QP with its curvature balls as second-order
    cones (:func:`_ball_cones`): those are checked exactly (``|z| <= t`` with the sound
    ``h_true``) instead of the polytope rows they replace.
    """
    eq = qp.A @ x_raw - qp.b
    if eq.size and not float(np.max(np.abs(eq))) <= tol:  # NaN fails too
        return f"equality residual {float(np.max(np.abs(eq))):.3g} > tol {tol:.3g}"
    x = _shared(ctrl).ravel()
    if qp.n_slack:
        x = np.concatenate([x, np.maximum(x_raw[len(x) :], 0.0)])  # more slack only loosens
    viol = qp.G @ x - qp.h_true
    if cones and qp.cones is not None:
        viol[qp.cones.replaces] = 0.0
        sc = (qp.cones.h_true - qp.cones.G @ x).reshape(-1, qp.cones.dim)
        gap = np.linalg.norm(sc[:, 1:], axis=1) - sc[:, 0]
        if gap.size and not float(np.max(gap)) <= 1e-12:  # NaN fails too
            k = int(np.argmax(np.where(np.isnan(gap), np.inf, gap)))
            return f"curvature cone residual {float(gap[k]):.3g} > 0 (cone {k})"
    if viol.size and not float(np.max(viol)) <= 1e-12:  # NaN fails too
        k = int(np.argmax(np.where(np.isnan(viol), np.inf, viol)))
        fam = next((f for f, s in qp.families.items() if s.start <= k < s.stop), "?")
        return f"{fam} constraint residual {float(viol[k]):.3g} > 0 (row {k})"
    return None


def _times_ok(lay: _Layout, ctrl: np.ndarray, speed: float) -> list[int]:
    """Corridors (with movers) whose window misses the curve's own times of their pieces."""
    lens = _piece_lengths(ctrl) * lay.scale
    cum = np.concatenate([[0.0], np.cumsum(lens)])
    bad = []
    for k, cor in enumerate(lay.corridors):
        if cor.window is None:
            continue
        idx = np.flatnonzero(lay.owner == k)
        t0, t1 = cum[idx[0]] / speed, cum[idx[-1] + 1] / speed
        if t0 < cor.window[0] or t1 > cor.window[1]:
            bad.append(k)
    return bad


def _rewindow(
    problem: SmoothProblem, opts: OsqpOptions, lay: _Layout, ctrl: np.ndarray, bad: list[int]
) -> None:
    """Rebuild the corridors ``bad`` with windows around the curve's own times."""
    sc = problem.scene
    speed = float(sc.vehicle.cruise_speed)
    lens = _piece_lengths(ctrl) * lay.scale
    cum = np.concatenate([[0.0], np.cumsum(lens)])
    total = cum[-1] / speed
    slack = opts.time_slack * total
    r = problem.clearance
    for k in bad:
        cor = lay.corridors[k]
        idx = np.flatnonzero(lay.owner == k)
        t0, t1 = cum[idx[0]] / speed, cum[idx[-1] + 1] / speed
        pad = _pad(opts, problem, float(np.linalg.norm(cor.b - cor.a)))
        lay.corridors[k] = build_corridor(sc, cor.a, cor.b, r, pad, (t0 - slack, t1 + slack))


# --------------------------------------------------------------------------- entry point
def _acc(wall: dict[str, float], cpu: dict[str, float], key: str, t: float, tc: float) -> None:
    """Add the wall and CPU seconds since ``t`` / ``tc`` to phase ``key``."""
    wall[key] = wall.get(key, 0.0) + time.perf_counter() - t
    cpu[key] = cpu.get(key, 0.0) + time.process_time() - tc


def smooth_osqp(problem: SmoothProblem, options: OsqpOptions) -> BackendOutput:
    """Smooth ``problem`` by safe corridors and sequential QP (module doc).

    When a limit cannot be met with the layout of ``options``, the smoothing is
    repeated up to ``refine_layouts`` times with one more piece per segment and
    corner corridor (a finer layout has more freedom to turn and climb);
    ``info["layout_refinements"]`` counts them and the timings add up.

    Raises
    ------
    BackendUnavailableError
        ``options.solver`` is not an installed qpsolvers backend (the message
        lists the installed ones).
    """
    if not _installed(options.solver):
        import qpsolvers

        installed = list(qpsolvers.available_solvers)
        raise BackendUnavailableError(
            f"osqp.solver: QP solver {options.solver!r} is not installed "
            f"(installed qpsolvers backends: {', '.join(installed)})"
        )
    opts = options
    out = _smooth_once(problem, opts)
    total: dict[str, float] = dict(out.timings)
    cpu_total: dict[str, float] = dict(out.info.get("cpu_s", {}))
    iterations = out.iterations
    for k in range(options.refine_layouts):
        limit = out.info.get("infeasible_limit")
        if out.status is not Status.INFEASIBLE or limit not in _REFINABLE:
            break
        opts = dataclasses.replace(
            opts,
            pieces_per_corridor=opts.pieces_per_corridor + 1,
            corner_pieces=opts.corner_pieces + 1,
        )
        out = _smooth_once(problem, opts)
        for key, v in out.timings.items():
            total[key] = total.get(key, 0.0) + v
        for key, v in out.info.get("cpu_s", {}).items():
            cpu_total[key] = cpu_total.get(key, 0.0) + v
        iterations += out.iterations
        out.info["layout_refinements"] = k + 1
    out.timings = total
    out.info["cpu_s"] = cpu_total
    out.iterations = iterations
    return out


#: Limits a finer layout may meet where a coarse one could not.
_REFINABLE = ("max_curvature", "max_pitch_deg", "max_turn_deg")


def _smooth_once(problem: SmoothProblem, opts: OsqpOptions) -> BackendOutput:
    """One smoothing with the layout of ``opts`` (see :func:`smooth_osqp`)."""
    from trajopt.certificate import certify

    timings = {"corridors": 0.0, "qp_build": 0.0, "solve": 0.0, "certificate": 0.0}
    cpu = dict(timings)
    cruise = problem.scene.vehicle.cruise_speed
    if any(ob.moving for ob in problem.scene.obstacles) and not (cruise is not None and cruise > 0):
        return BackendOutput(
            None,
            Status.INVALID_INPUT,
            "",
            0,
            timings,
            "moving obstacles need vehicle.cruise_speed: a curve is timed at cruise speed "
            "(retime it and certify the trajectory instead)",
        )
    t, tc = time.perf_counter(), time.process_time()
    cors, items = _segments_with_corridors(problem, opts)
    lay = _layout(problem, opts, cors, items)
    if opts.prune_rows:  # the corridors' rows for the QPs (cached), timed as corridor work
        _prune_all(lay, cors)
    _acc(timings, cpu, "corridors", t, tc)
    info: dict[str, Any] = {
        "corridors": len(cors),
        "pieces": lay.n,
        "control_points": 3 * lay.n + 1,
        "corridor_room_min": float(min(c.room for c in cors)),
        # segments poking out of their own corridor (swept movers cutting them, after splits)
        "corridors_cut": int(sum(c.room < -1e-6 * problem.clearance for c in cors)),
        "solver": opts.solver,
        "continuity": opts.continuity,
        "cpu_s": cpu,
    }
    start = (problem.waypoints[0] - lay.origin) / lay.scale
    goal = (problem.waypoints[-1] - lay.origin) / lay.scale
    speed = problem.scene.vehicle.cruise_speed
    lin_ref: np.ndarray | None = None
    ref_feasible = False  # lin_ref is the iterate of a linearised round (keeps the limits)
    grown_cert: tuple[np.ndarray, Any, Any] | None = None  # a grown curve and its certificate
    rounds: list[str] = []
    info["rounds"] = rounds
    # round 0 is warm-started at the layout's own control points (the polyline, in its
    # corridors): 0.4-0.7 ms less OSQP per corridor QP on the bench routes, the same statuses
    x_prev: np.ndarray | None = _shared(lay.init).ravel()
    raw = ""
    last_cert = None
    last_curve = None
    it = 0
    splits = 0
    last_slack_family: str | None = None
    for it in range(opts.max_iterations + opts.knot_splits):
        # the limits are linearised once an iterate broke them (a rebuild of the mover
        # corridors alone does not call for it)
        linearise = lin_ref is not None
        use = {"pitch": linearise, "curvature": linearise, "turn": linearise}
        if linearise and opts.reparametrise:
            assert lin_ref is not None
            lay.h = _arc_widths(lin_ref)
        t, tc = time.perf_counter(), time.process_time()
        # no trust region around an iterate of the bare corridor QP: it breaks the limits, and a
        # box around it mostly makes the first linearised QP infeasible (a wasted solve)
        qp = build_qp(lay, lin_ref, problem, opts, use, trust=linearise and ref_feasible)
        _acc(timings, cpu, "qp_build", t, tc)
        t, tc = time.perf_counter(), time.process_time()
        status, ctrl, raw, msg = _solve_verified(qp, lay, start, goal, opts, x_prev, info)
        rounds.append(f"{it}:{'lin' if linearise else 'corr'}:{raw}")
        if status != "ok" and qp.lb is not None:
            qp = build_qp(lay, lin_ref, problem, opts, use, trust=False)
            status, ctrl, raw, msg = _solve_verified(qp, lay, start, goal, opts, x_prev, info)
        _acc(timings, cpu, "solve", t, tc)
        if status in ("infeasible", "unsolved") and lin_ref is None and opts.continuity == 2:
            # C2 joints may not fit the corridors where C1 ones do: fall back (reported in info)
            opts = dataclasses.replace(opts, continuity=1)
            info["continuity"] = 1
            t, tc = time.perf_counter(), time.process_time()
            qp = build_qp(lay, lin_ref, problem, opts, use, trust=False)
            status, ctrl, raw, msg = _solve_verified(qp, lay, start, goal, opts, None, info)
            _acc(timings, cpu, "solve", t, tc)
        if status == "solver_error":
            return BackendOutput(None, Status.SOLVER_ERROR, raw, it + 1, timings, msg, info)
        if status == "infeasible" and lin_ref is not None and splits < opts.knot_splits:
            # a linearised round is infeasible: the pieces that turn most cannot bend (or climb
            # while turning) enough under their inner bounds; halve them and try again
            lin_ref = _split_pieces(lay, lin_ref)
            x_prev = _shared(lin_ref).ravel()
            splits += 1
            _note_split(info, lay, splits)
            continue
        if status != "ok":
            return _failure(problem, opts, lay, lin_ref, status, raw, it, timings, info)
        assert ctrl is not None
        x_prev = _shared(ctrl).ravel()
        slack = _slack_by_piece(qp, lay.n)
        if lin_ref is not None:
            # a linearised round's iterate keeps the limits (when its elastic slacks are 0):
            # the next centre
            lin_ref = ctrl
            ref_feasible = not np.any(slack > 0.0)
            if not ref_feasible:
                info["elastic_rounds"] = info.get("elastic_rounds", 0) + 1
                worst = max(qp.slack_value, key=lambda f: float(np.sum(qp.slack_value[f])))
                last_slack_family = worst
        if speed is not None and speed > 0 and any(c.window is not None for c in lay.corridors):
            bad = _times_ok(lay, ctrl, float(speed))
            if bad:
                t, tc = time.perf_counter(), time.process_time()
                _rewindow(problem, opts, lay, ctrl, bad)
                _acc(timings, cpu, "corridors", t, tc)
                info["rewindowed"] = info.get("rewindowed", 0) + len(bad)
                continue
        kmax = problem.max_curvature * lay.scale
        turn = problem.max_turn_rad if opts.turn_cone else None
        if (
            opts.grow_corridors
            and not linearise
            and all(c.window is None for c in lay.corridors)
            and _round0_fine(ctrl, kmax, problem.max_pitch_rad, turn)
        ):
            t, tc = time.perf_counter(), time.process_time()
            saved = list(lay.corridors)
            grown = _grow(problem, opts, lay, ctrl, start, goal, info, kmax, turn)
            _acc(timings, cpu, "solve", t, tc)
            if grown is not ctrl:
                # kept only when it certifies: else the round-0 curve and its corridors go on
                t, tc = time.perf_counter(), time.process_time()
                curve_g = _curve(lay, grown)
                cert_g = certify(curve_g, problem.scene)
                _acc(timings, cpu, "certificate", t, tc)
                if cert_g.ok:
                    ctrl = grown
                    x_prev = _shared(ctrl).ravel()
                    grown_cert = (grown, curve_g, cert_g)  # reused below, not certified twice
                else:
                    lay.corridors[:] = saved
                    info.pop("corridors_grown", None)
                    info["growth_rejected"] = True
        if not _round0_fine(ctrl, kmax, problem.max_pitch_rad, turn):
            lin_ref = ctrl  # breaks the turn radius or the pitch: linearise around it
            if np.any(slack > 0.0) and splits < opts.knot_splits:
                # knot insertion at the violation: the pieces whose slack is not 0 cannot bend
                # (or climb while turning) enough under their inner bounds
                lin_ref = _split_pieces(lay, ctrl, mask=slack > 0.0)
                x_prev = _shared(lin_ref).ravel()
                splits += 1
                _note_split(info, lay, splits)
            continue
        if grown_cert is not None and grown_cert[0] is ctrl:
            curve, cert = grown_cert[1], grown_cert[2]
        else:
            t, tc = time.perf_counter(), time.process_time()
            curve = _curve(lay, ctrl)
            cert = certify(curve, problem.scene)
            _acc(timings, cpu, "certificate", t, tc)
        last_cert, last_curve = cert, curve
        if cert.ok:
            xs = _shared(ctrl).ravel()
            # the slack block of P is zero: pad instead of slicing the sparse matrix
            xf = np.concatenate([xs, np.zeros(qp.P.shape[0] - len(xs))])
            info["objective"] = float(0.5 * xf @ (qp.P @ xf))
            return BackendOutput(curve, Status.OK, raw, it + 1, timings, "", info, cert)
        # The sampled gate passed but the certificate did not (a pitch or curvature spike between
        # samples): linearise around this iterate, or the next round would repeat the same QP.
        lin_ref = ctrl
    if last_slack_family is not None and not ref_feasible:
        limit = {"pitch": "max_pitch_deg", "curvature": "max_curvature"}[last_slack_family]
        name = {
            "pitch": f"max_pitch_deg {problem.scene.vehicle.max_pitch_deg}",
            "curvature": f"min_turn_radius {problem.scene.vehicle.min_turn_radius} m",
        }[last_slack_family]
        info["infeasible_limit"] = limit
        return BackendOutput(
            None, Status.INFEASIBLE, raw, it + 1, timings,
            f"{name} cannot be met in the safe corridors: after {it + 1} SQP rounds and "
            f"{splits} knot insertions the elastic slack of the {last_slack_family} bounds "
            "is still > 0",
            info,
        )  # fmt: skip
    if last_curve is not None:
        return BackendOutput(
            last_curve, Status.TIMEOUT, raw, it + 1, timings,
            f"no certified curve after max_iterations={opts.max_iterations} SQP rounds",
            info, last_cert,
        )  # fmt: skip
    return BackendOutput(
        None, Status.TIMEOUT, raw, it + 1, timings,
        f"no certified curve after max_iterations={opts.max_iterations} SQP rounds",
        info,
    )  # fmt: skip


def _grow(
    problem: SmoothProblem,
    opts: OsqpOptions,
    lay: _Layout,
    ctrl: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    info: dict[str, Any],
    kmax: float,
    turn: float | None,
) -> np.ndarray:
    """Corridor growth along the curve (``grow_corridors`` passes, static corridors, round 0).

    Each corridor is rebuilt around the curve's own chord in it (from the first control point
    of its first piece to the last of its last piece) instead of the polyline's segment; the
    separating planes then face the curve's shortcut.  A new corridor is kept only when it
    holds every current control point of its pieces (so the current curve stays feasible),
    the corridor QP is solved again (warm-started) and its solution kept only when it passes
    the sampled gate and is shorter.  The corridors are sound by the same construction; the
    caller keeps the grown curve only when it certifies (else it restores the corridors and
    the round-0 curve).  Updates ``lay.corridors`` in place; returns the control points
    (n, 4, d), the very ``ctrl`` object when nothing grew.
    """
    d = lay.dim
    length = float(np.sum(_piece_lengths(ctrl)))
    use = {"pitch": False, "curvature": False, "turn": False}
    for _ in range(opts.grow_corridors):
        a, b, pads = [], [], []
        for k in range(len(lay.corridors)):
            idx = np.flatnonzero(lay.owner == k)
            a.append(lay.origin + lay.scale * ctrl[idx[0], 0])
            b.append(lay.origin + lay.scale * ctrl[idx[-1], 3])
            pads.append(_pad(opts, problem, float(np.linalg.norm(b[-1] - a[-1]))))
        new = build_corridors(
            problem.scene, np.array(a), np.array(b), problem.clearance, np.array(pads)
        )
        old = list(lay.corridors)
        changed = 0
        for k, cor in enumerate(new):
            pts = lay.origin + lay.scale * ctrl[lay.owner == k].reshape(-1, d)
            if bool(np.all(cor.contains(pts))):
                lay.corridors[k] = cor
                changed += 1
        if not changed:
            break
        qp = build_qp(lay, None, problem, opts, use, trust=False)
        info["growth_qps"] = info.get("growth_qps", 0) + 1
        status, c2, _, _ = _solve_verified(qp, lay, start, goal, opts, _shared(ctrl).ravel(), info)
        if status != "ok" or c2 is None or not _round0_fine(c2, kmax, problem.max_pitch_rad, turn):
            lay.corridors[:] = old
            break
        l2 = float(np.sum(_piece_lengths(c2)))
        if l2 >= length:
            lay.corridors[:] = old
            break
        ctrl, length = c2, l2
        info["corridors_grown"] = info.get("corridors_grown", 0) + changed
    return ctrl


def _solve_verified(
    qp: QPData,
    lay: _Layout,
    start: np.ndarray,
    goal: np.ndarray,
    opts: OsqpOptions,
    x0: np.ndarray | None,
    info: dict[str, Any],
) -> tuple[str, np.ndarray | None, str, str]:
    """Solve, snap and check the residuals; once more precisely (osqp, clarabel), then the fallback.

    Returns ``(status, control points (n, 4, d) or None, raw status, message)`` with status
    ``ok`` (verified), ``infeasible`` (the solver proved it), ``unsolved`` or ``solver_error``
    (a "solved" whose residuals break the QP, or a crash).
    """
    solvers = [opts.solver]
    fb = opts.fallback_solver
    if info.get("sticky_fallback") or (
        opts.solver == "osqp" and fb and fb != opts.solver
        and ((opts.linearised_fallback_first and _linearised(qp)) or opts.fallback_first)
        and _installed(fb)
    ):  # fmt: skip
        # ``solver`` already gave up on a linearised QP of this smoothing (its successors are
        # as hard), or a linearised QP, which OSQP does not solve within its cap: the
        # fallback goes first
        solvers = [fb, opts.solver]
    elif fb and fb != opts.solver:
        solvers.append(fb)  # checked for (and qpsolvers imported) only when it is needed
    status, raw, msg = "unsolved", "", ""
    for k, name in enumerate(solvers):
        if k > 0 and name == fb and not _installed(fb):
            break
        status, x, raw = _solve(qp, name, _fit_len(x0, qp.P.shape[0]))
        if name == "clarabel" and status in ("unsolved", "infeasible"):
            # a verdict of the unrefined KKT solves is confirmed with refinement first
            status, x, raw = _solve(qp, name, None, precise=True)
        if status == "ok" and x is not None:
            ctrl = _snap(lay, x, start, goal, opts.continuity)
            coned = name == "clarabel" and qp.cones is not None
            msg_r = _check_residuals(qp, lay, ctrl, x, 1e3 * opts.tol, coned)
            if msg_r is not None and name in ("osqp", "clarabel"):
                # unpolished (osqp) or unrefined (clarabel): once more, precisely
                st2, x2, raw2 = _solve(qp, name, x, precise=True)
                if st2 == "ok" and x2 is not None:
                    x = x2
                    ctrl = _snap(lay, x2, start, goal, opts.continuity)
                    msg_r = _check_residuals(qp, lay, ctrl, x2, 1e3 * opts.tol, coned)
                    raw = raw2
            if msg_r is None:
                qp.slack_value = {f: np.maximum(x[sl], 0.0) for f, sl in qp.slack_cols.items()}
            if msg_r is None:
                if name != opts.solver:
                    info["fallback_rounds"] = info.get("fallback_rounds", 0) + 1
                info.setdefault("qp_solvers", []).append(name)
                return "ok", ctrl, raw, ""
            status = "solver_error"
            msg = f"QP solver {name!r} reported {raw!r} but the solution breaks the QP: {msg_r}"
        elif status == "infeasible":
            return status, None, raw, f"QP solver {name!r}: {raw}"
        elif status == "solver_error":
            msg = f"QP solver {name!r} failed: {raw}"
        if (
            name == opts.solver
            and len(solvers) > 1
            and _linearised(qp)
            and fb is not None
            and _installed(fb)
        ):
            info["sticky_fallback"] = True
    return status, None, raw, msg


def _note_split(info: dict[str, Any], lay: _Layout, splits: int) -> None:
    """Record a knot insertion round in ``info`` (its count and the new sizes)."""
    info["knot_splits"] = splits
    info["control_points"] = 3 * lay.n + 1
    info["pieces"] = lay.n


def _slack_by_piece(qp: QPData, n: int) -> np.ndarray:
    """Largest elastic slack of each piece over the families (n,); zeros without slacks."""
    out = np.zeros(n)
    for v in qp.slack_value.values():
        if len(v) == n:
            out = np.maximum(out, np.where(v > 1e-9, v, 0.0))
    return out


def _fit_len(x0: np.ndarray | None, n: int) -> np.ndarray | None:
    """A warm start of length ``n``: cut, or padded with zeros (slacks)."""
    if x0 is None or len(x0) == n:
        return x0
    return np.concatenate([x0, np.zeros(n - len(x0))]) if len(x0) < n else x0[:n]


def _linearised(qp: QPData) -> bool:
    """True when the QP holds linearised limit rows (pitch, curvature or turn)."""
    return any(
        sl.stop > sl.start for f, sl in qp.families.items() if f in ("pitch", "curvature", "turn")
    )


def _failure(
    problem: SmoothProblem,
    opts: OsqpOptions,
    lay: _Layout,
    prev: np.ndarray | None,
    status: str,
    raw: str,
    it: int,
    timings: dict[str, float],
    info: dict[str, Any],
) -> BackendOutput:
    """Name the limit of an infeasible (or unsolved) QP by dropping constraint families in turn."""
    if status == "solver_error":
        return BackendOutput(
            None,
            Status.SOLVER_ERROR,
            raw,
            it + 1,
            timings,
            f"QP solver {opts.solver!r} failed: {raw}",
            info,
        )
    linearise = prev is not None
    full = {"pitch": linearise, "curvature": linearise, "turn": linearise}
    names = {
        "curvature": f"min_turn_radius {problem.scene.vehicle.min_turn_radius} m",
        "turn": f"max_turn_deg {problem.scene.vehicle.max_turn_deg}",
        "pitch": f"max_pitch_deg {problem.scene.vehicle.max_pitch_deg}",
    }
    t = time.perf_counter()
    culprit = None
    use = dict(full)
    for fam in ("curvature", "turn", "pitch"):
        if not use.get(fam):
            continue
        use[fam] = False
        qp = build_qp(lay, prev, problem, opts, use, trust=False)
        start = (problem.waypoints[0] - lay.origin) / lay.scale
        goal = (problem.waypoints[-1] - lay.origin) / lay.scale
        st, _, _, _ = _solve_verified(
            qp, lay, start, goal, opts, None, {"sticky_fallback": info.get("sticky_fallback")}
        )
        if st == "ok":
            culprit = fam
            break
    timings["solve"] += time.perf_counter() - t
    if culprit is None:
        msg = (
            f"the safe-corridor QP is infeasible (clearance {problem.clearance:g} m: the corridors "
            f"cannot hold a C{opts.continuity} curve from start to goal; smallest corridor room "
            f"{info.get('corridor_room_min', float('nan')):.3g} m)"
        )
        info["infeasible_limit"] = "clearance"
    else:
        limit = {"curvature": "max_curvature", "turn": "max_turn_deg", "pitch": "max_pitch_deg"}[
            culprit
        ]
        info["infeasible_limit"] = limit
        msg = (
            f"{names[culprit]} cannot be met in the safe corridors: the QP of SQP round {it} is "
            f"infeasible with the {culprit} constraints and feasible without them"
        )
    # only a QP the solver proved infeasible is `infeasible`; one it gave up on is a solver error
    st_out = Status.INFEASIBLE if status == "infeasible" else Status.SOLVER_ERROR
    if status == "unsolved":
        msg = f"the QP solver gave up (no verified solution): {msg}"
    return BackendOutput(None, st_out, raw, it + 1, timings, msg, info)
