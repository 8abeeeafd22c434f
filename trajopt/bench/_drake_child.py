"""The Drake peer of ``trajopt bench smoothing``: KinematicTrajectoryOptimization in a child process.

Drake's wheels need Python >= 3.12 while the project's venv may be older, so
the peer runs in its own interpreter (``make drake-env`` creates
``.venv-drake`` with ``pip install drake numpy``) and this file is executed
there as a *script*: it imports only the standard library, numpy and
(inside the functions that need it) pydrake -- never trajopt.  The parent
(:mod:`trajopt.bench.drake_peer`) speaks JSON lines with it:

* one request per line on stdin, ``{"id", "op": "solve", "scene", "path",
  "options"}`` (``scene`` a ``spec/scene.md`` dict of a static scene,
  ``path`` the pruned polyline (n, d) in metres), or ``{"id", "op": "hello"}``;
* one response per line on stdout (see :func:`solve` and :func:`hello`);
  nothing else is written to stdout (Drake's own messages go to stderr).

The optimisation is the one a Python user would write from Drake's
documentation (``KinematicTrajectoryOptimization``), configured as issue 7
describes the peer:

* the vehicle is a sphere of radius ``R`` on ``d`` prismatic joints (x, y
  and, in 3D, z), so the plant's positions are the vehicle's position; the
  obstacles are anchored collision geometry: ``Sphere``, ``Cylinder`` (the
  scene's vertical cylinder, ``z`` range as its length), ``Box`` (rotation
  ``Rz(yaw) Ry(pitch) Rx(roll)``, the scene's convention) and ``Convex``
  (hull of the polyhedron's vertices).  A 2D scene becomes 3D with the
  vehicle in the plane ``z = 0`` and every shape extruded symmetrically
  about it to a height ``H`` equal to the bounds' diagonal (circle ->
  cylinder, rectangle -> box, polygon -> convex prism): the nearest point of
  such a prism to a point in the plane is in the plane, so Drake's signed
  distance is the 2D distance exactly;
* a clamped cubic B-spline (order 4) with ``num_control_points = 20`` over
  ``s in [0, 1]``, time ``t = T s`` with the duration ``T`` a decision
  variable;
* cost ``duration_weight * T + length_weight * L`` with ``L`` Drake's path
  length cost (sum of the control polygon's leg lengths, an upper bound of
  the arc length); by default ``duration_weight = max_speed``, so that both
  terms are metres (``v_max T >= L``) and neither swamps the other;
* start and goal as equality constraints on ``r(0)`` and ``r(1)``, rest to
  rest (``r'(0) = r'(1) = 0``), as trajopt's retiming does by default;
* the position bounds (workspace box, the altitude band for z) on the
  control points (so, by the convex hull, for every s);
* speed and acceleration as *norm* limits, Lorentz cones on the derivative
  control points (again for every s by the convex hull property):
  ``||r'_i|| <= v_max T`` and ``||r''_i|| <= a_max u`` with an auxiliary
  ``u <= T^2`` (a quadratic constraint; the acceleration of ``r(t / T)`` is
  ``r''(s) / T^2``); both limits are given to SNOPT shrunk by the relative
  ``limit_tolerance = 1e-6`` (SNOPT meets a constraint to its feasibility
  tolerance, and without the shrink the certificate rejects curves riding
  the limit by a few 1e-8 relative: 60.000002 m/s against 60);
* collision: ``MinimumDistanceLowerBoundConstraint`` on ``r(s)`` at
  ``samples = 200`` values of s evenly spaced in [0, 1], bound
  ``margin + buffer * (R + margin)`` on the signed distance between the
  vehicle's sphere and every obstacle, i.e. a centre-line clearance of
  ``(1 + buffer) (R + margin)``; ``buffer = 0.5`` is the hand-tuned
  half-margin buffer the issue found to verify (without it the curve dips
  into the margin between the samples); ``influence_distance_offset``
  defaults to ``R + margin``;
* initial guess: the control points spread evenly by arc length along the
  pruned path (the first two at the start, the last two at the goal),
  ``T_0 = 1.5 (L / v_max + v_max / a_max)``;
* units: the program is solved in units of ``length_unit`` metres
  (``"auto"``, the default: the bounds' largest extent / 100, so every scene
  is about 100 units across; 200 m in the 20 km threat fields, 0.2 m in the
  20 m cubes) -- positions, speeds, accelerations, the margin and the
  obstacles are divided by it and the answer multiplied back.  Measured on
  ``paper000-env3``: in metres SNOPT stops at its iteration limit on most
  routes after 5-15 s; scaled, the same routes solve in 0.5-1.3 s, which is
  the peer a demanding user would build;
* solver: SNOPT as shipped in the wheel (IPOPT when ``solver = "ipopt"``),
  Drake's default options; ``result.is_success()`` is checked and reported,
  and a failed solve is a failure, whatever curve it returned.

Pitch, turn radius and heading change are not constrained (KTO has no such
constraint; the issue's peer does not add them).
"""

from __future__ import annotations

import json
import math
import sys
import time
from typing import Any

import numpy as np

PROTOCOL = 1

#: Defaults of the request's ``options``.
DEFAULTS: dict[str, Any] = {
    "num_control_points": 20,
    "samples": 200,
    "buffer": 0.5,
    "duration_weight": None,  # None: max_speed
    "length_weight": 1.0,
    "influence_distance_offset": None,  # None: R + margin
    "solver": "snopt",
    "rest_to_rest": True,
    "limit_tolerance": 1e-6,
    "length_unit": "auto",  # metres per solver unit; "auto": the bounds' largest extent / 100
}


# --------------------------------------------------------------------------- #
# Pure numpy pieces (testable without pydrake)
# --------------------------------------------------------------------------- #


def merged_options(options: dict[str, Any] | None) -> dict[str, Any]:
    """``DEFAULTS`` updated with ``options``; an unknown key or a bad value is a ``ValueError``."""
    opts = dict(DEFAULTS)
    for k, v in (options or {}).items():
        if k not in DEFAULTS:
            raise ValueError(f"drake peer: unknown option {k!r} (valid: {', '.join(DEFAULTS)})")
        opts[k] = v
    if int(opts["num_control_points"]) < 5:
        raise ValueError(
            f"drake peer: num_control_points must be >= 5, got {opts['num_control_points']!r}"
        )
    if int(opts["samples"]) < 2:
        raise ValueError(f"drake peer: samples must be >= 2, got {opts['samples']!r}")
    if not float(opts["buffer"]) >= 0.0:
        raise ValueError(f"drake peer: buffer must be >= 0, got {opts['buffer']!r}")
    if not 0.0 <= float(opts["limit_tolerance"]) < 0.1:
        raise ValueError(
            f"drake peer: limit_tolerance must be in [0, 0.1), got {opts['limit_tolerance']!r}"
        )
    if opts["length_unit"] != "auto":
        resolve_unit({}, opts["length_unit"])
    if opts["solver"] not in ("snopt", "ipopt"):
        raise ValueError(f"drake peer: solver must be 'snopt' or 'ipopt', got {opts['solver']!r}")
    return opts


def resolve_unit(scene: dict[str, Any], unit: Any) -> float:
    """Metres per solver length unit: ``unit``, or for ``"auto"`` the largest extent / 100."""
    if unit == "auto":
        ext = np.subtract(scene["bounds"]["max"], scene["bounds"]["min"])
        return float(np.max(ext)) / 100.0
    u = float(unit)
    if not (math.isfinite(u) and u > 0.0):
        raise ValueError(f"drake peer: length_unit must be > 0 or 'auto', got {unit!r}")
    return u


def scaled_scene(scene: dict[str, Any], unit: float) -> dict[str, Any]:
    """``scene`` with every length divided by ``unit`` (speeds and accelerations too).

    Angles, times and the obstacles' kinds are unchanged; the vehicle's
    ``max_speed`` and ``max_accel`` become units/s and units/s^2.
    """
    if unit == 1.0:
        return scene
    k = 1.0 / unit

    def sc(v: Any) -> Any:
        return (np.asarray(v, dtype=float) * k).tolist()

    out = json.loads(json.dumps(scene))
    out["bounds"] = {"min": sc(scene["bounds"]["min"]), "max": sc(scene["bounds"]["max"])}
    for key in ("start", "goal", "altitude"):
        if scene.get(key) is not None:
            out[key] = sc(scene[key])
    if scene.get("margin") is not None:
        out["margin"] = float(scene["margin"]) * k
    veh = dict(scene.get("vehicle") or {})
    for key in ("radius", "min_turn_radius", "max_speed", "max_accel", "cruise_speed"):
        if veh.get(key) is not None:
            veh[key] = float(veh[key]) * k
    out["vehicle"] = veh
    obs = []
    for item in scene.get("obstacles") or []:
        ((kind, p),) = item.items()
        q = dict(p)
        for key in ("center", "radius", "size", "z", "vertices", "velocity"):
            if q.get(key) is not None:
                q[key] = sc(q[key]) if not isinstance(q[key], (int, float)) else float(q[key]) * k
        obs.append({kind: q})
    out["obstacles"] = obs
    return out


def rotation_rpy(rpy_deg: Any) -> np.ndarray:
    """``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` of roll, pitch, yaw in degrees (the scene's convention)."""
    r, p, y = np.deg2rad(np.asarray(rpy_deg, dtype=float))
    rz = np.array([[math.cos(y), -math.sin(y), 0.0], [math.sin(y), math.cos(y), 0.0], [0, 0, 1.0]])
    ry = np.array(
        [[math.cos(p), 0.0, math.sin(p)], [0.0, 1.0, 0.0], [-math.sin(p), 0, math.cos(p)]]
    )
    rx = np.array([[1.0, 0, 0], [0.0, math.cos(r), -math.sin(r)], [0.0, math.sin(r), math.cos(r)]])
    return rz @ ry @ rx


def shapes(scene: dict[str, Any]) -> list[dict[str, Any]]:
    """The scene's obstacles as Drake shapes, in 3D: a list of plain dicts.

    Each item is ``{"shape": "sphere"|"cylinder"|"box"|"convex", "name",
    "translation" (3,), "rotation" (3, 3), ...}`` with ``radius``,
    ``radius`` + ``length``, ``size`` (3,) or ``points`` (n, 3) (in the
    shape's frame, which for a convex is the world frame).  2D obstacles are
    extruded about ``z = 0`` to the height ``H`` (the bounds' diagonal).

    Raises
    ------
    ValueError
        A moving obstacle (the peer is static; the parent removes movers),
        or an unknown obstacle kind.
    """
    lo = np.asarray(scene["bounds"]["min"], dtype=float)
    hi = np.asarray(scene["bounds"]["max"], dtype=float)
    height = float(np.linalg.norm(hi - lo))
    eye = np.eye(3)
    out: list[dict[str, Any]] = []
    for i, item in enumerate(scene.get("obstacles") or []):
        ((kind, p),) = item.items()
        if p.get("velocity") is not None:
            raise ValueError(f"drake peer: obstacles[{i}] moves; the peer takes static scenes")
        name = f"obstacle-{i}"
        if kind == "sphere":
            out.append(
                dict(
                    shape="sphere",
                    name=name,
                    translation=list(p["center"]),
                    rotation=eye.tolist(),
                    radius=float(p["radius"]),
                )
            )
        elif kind == "cylinder":
            z0, z1 = (float(v) for v in p["z"])
            c = [float(p["center"][0]), float(p["center"][1]), 0.5 * (z0 + z1)]
            out.append(
                dict(
                    shape="cylinder",
                    name=name,
                    translation=c,
                    rotation=eye.tolist(),
                    radius=float(p["radius"]),
                    length=z1 - z0,
                )
            )
        elif kind == "box":
            out.append(
                dict(
                    shape="box",
                    name=name,
                    translation=list(p["center"]),
                    rotation=rotation_rpy(p.get("rpy_deg", [0, 0, 0])).tolist(),
                    size=[float(v) for v in p["size"]],
                )
            )
        elif kind == "polyhedron":
            out.append(
                dict(
                    shape="convex",
                    name=name,
                    translation=[0.0, 0.0, 0.0],
                    rotation=eye.tolist(),
                    points=np.asarray(p["vertices"], float).tolist(),
                )
            )
        elif kind == "circle":
            c = [float(p["center"][0]), float(p["center"][1]), 0.0]
            out.append(
                dict(
                    shape="cylinder",
                    name=name,
                    translation=c,
                    rotation=eye.tolist(),
                    radius=float(p["radius"]),
                    length=height,
                )
            )
        elif kind == "rectangle":
            a = math.radians(float(p.get("angle_deg", 0.0)))
            c = [float(p["center"][0]), float(p["center"][1]), 0.0]
            out.append(
                dict(
                    shape="box",
                    name=name,
                    translation=c,
                    rotation=rotation_rpy([0.0, 0.0, math.degrees(a)]).tolist(),
                    size=[float(p["size"][0]), float(p["size"][1]), height],
                )
            )
        elif kind == "polygon":
            v = np.asarray(p["vertices"], dtype=float)
            pts = np.vstack(
                [np.column_stack([v, np.full(len(v), s * height / 2)]) for s in (-1, 1)]
            )
            out.append(
                dict(
                    shape="convex",
                    name=name,
                    translation=[0.0, 0.0, 0.0],
                    rotation=eye.tolist(),
                    points=pts.tolist(),
                )
            )
        else:
            raise ValueError(f"drake peer: obstacles[{i}]: unknown kind {kind!r}")
    return out


def clamped_uniform_knots(n_ctrl: int, degree: int = 3) -> np.ndarray:
    """Drake's ``kClampedUniform`` knots on [0, 1]: ``degree + 1`` repeats at each end."""
    inner = np.linspace(0.0, 1.0, n_ctrl - degree + 1)
    return np.concatenate([np.zeros(degree), inner, np.ones(degree)])


def derivative_matrices(knots: np.ndarray, n_ctrl: int, degree: int = 3) -> list[np.ndarray]:
    """Linear maps from control points to the control points of r', r'', ... (in s).

    For a B-spline of degree ``p`` with knots ``k``, the derivative is a
    B-spline of degree ``p - 1`` on ``k[1:-1]`` with control points
    ``D_i = p (P_{i+1} - P_i) / (k_{i+p+1} - k_{i+1})``.  Returns
    ``[M1, M2, ...]`` (``degree`` of them) with ``M_j`` of shape
    ``(n_ctrl - j, n_ctrl)``: the j-th derivative's control points are
    ``M_j @ P``.
    """
    k = np.asarray(knots, dtype=float)
    mats: list[np.ndarray] = []
    cur = np.eye(n_ctrl)
    p = degree
    for _ in range(degree):
        n = cur.shape[0]
        diff = np.zeros((n - 1, n))
        for i in range(n - 1):
            span = k[i + p + 1] - k[i + 1]
            w = p / span if span > 0 else 0.0
            diff[i, i], diff[i, i + 1] = -w, w
        cur = diff @ cur
        mats.append(cur)
        k = k[1:-1]
        p -= 1
    return mats


def arc_length_points(path: np.ndarray, n: int) -> np.ndarray:
    """``n`` points of the polyline ``path`` evenly spaced by arc length (ends included)."""
    path = np.asarray(path, dtype=float)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= 0.0:
        return np.repeat(path[:1], n, axis=0)
    s = np.linspace(0.0, cum[-1], n)
    return np.column_stack([np.interp(s, cum, path[:, j]) for j in range(path.shape[1])])


def initial_guess(
    path: np.ndarray, n_ctrl: int, vmax: float, amax: float, rest_to_rest: bool = True
) -> tuple[np.ndarray, float]:
    """Control points (n_ctrl, d) on the pruned path and a duration guess (s).

    With ``rest_to_rest`` the first two control points are the start and the
    last two the goal (zero velocity at both ends); the others are spread
    evenly by arc length.  ``T_0 = 1.5 (L / v_max + v_max / a_max)``.
    """
    path = np.asarray(path, dtype=float)
    if rest_to_rest:
        inner = arc_length_points(path, n_ctrl - 2)
        ctrl = np.vstack([inner[:1], inner, inner[-1:]])
    else:
        ctrl = arc_length_points(path, n_ctrl)
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    t0 = 1.5 * (length / vmax + vmax / amax)
    return ctrl, t0


def collision_bound(radius: float, margin: float, buffer: float) -> float:
    """Lower bound on the sphere-to-obstacle signed distance: ``margin + buffer (R + margin)``."""
    return float(margin) + float(buffer) * (float(radius) + float(margin))


def position_bounds(scene: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Box for the control points: the workspace, z narrowed to the altitude band (strictly inside)."""
    lo = np.asarray(scene["bounds"]["min"], dtype=float).copy()
    hi = np.asarray(scene["bounds"]["max"], dtype=float).copy()
    if len(lo) == 3 and scene.get("altitude") is not None:
        lo[2] = max(lo[2], float(scene["altitude"][0]))
        hi[2] = min(hi[2], float(scene["altitude"][1]))
    eps = 1e-6 * float(np.max(hi - lo))
    return lo + eps, hi - eps


# --------------------------------------------------------------------------- #
# Drake
# --------------------------------------------------------------------------- #


class _Plant:
    """A plant + scene graph for one scene (built once, reused for every path of the scene)."""

    def __init__(self, scene: dict[str, Any]) -> None:
        from pydrake.geometry import Box, Convex, Cylinder, Sphere  # type: ignore[import-not-found]
        from pydrake.math import RigidTransform, RotationMatrix  # type: ignore[import-not-found]
        from pydrake.multibody.plant import (  # type: ignore[import-not-found]
            AddMultibodyPlantSceneGraph,
            CoulombFriction,
        )
        from pydrake.multibody.tree import PrismaticJoint, SpatialInertia  # type: ignore[import-not-found]
        from pydrake.systems.framework import DiagramBuilder  # type: ignore[import-not-found]

        dim = len(scene["bounds"]["min"])
        vehicle = scene.get("vehicle") or {}
        radius = float(vehicle.get("radius") or 0.0)
        builder = DiagramBuilder()
        plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
        friction = CoulombFriction(0.9, 0.5)
        parent = plant.world_body()
        for j in range(dim):
            body = plant.AddRigidBody(f"slider-{j}", SpatialInertia.SolidSphereWithMass(1.0, 0.1))
            axis = np.zeros(3)
            axis[j] = 1.0
            plant.AddJoint(PrismaticJoint(f"q{j}", parent.body_frame(), body.body_frame(), axis))
            parent = body
        # a zero radius is not a valid Drake sphere; a point vehicle gets a tiny one
        r_geom = (
            radius
            if radius > 0
            else 1e-9
            * float(np.linalg.norm(np.subtract(scene["bounds"]["max"], scene["bounds"]["min"])))
        )
        plant.RegisterCollisionGeometry(
            parent, RigidTransform(), Sphere(r_geom), "vehicle", friction
        )
        world = plant.world_body()
        for sh in shapes(scene):
            pose = RigidTransform(
                RotationMatrix(np.asarray(sh["rotation"])),
                np.asarray(sh["translation"], dtype=float),
            )
            if sh["shape"] == "sphere":
                geom = Sphere(sh["radius"])
            elif sh["shape"] == "cylinder":
                geom = Cylinder(sh["radius"], sh["length"])
            elif sh["shape"] == "box":
                geom = Box(*sh["size"])
            else:
                geom = Convex(
                    np.asfortranarray(np.asarray(sh["points"], dtype=float).T), sh["name"]
                )
            plant.RegisterCollisionGeometry(world, pose, geom, sh["name"], friction)
        plant.Finalize()
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant = plant
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        self.dim = dim
        self.radius = radius


_PLANTS: dict[str, _Plant] = {}


def _plant_for(scene: dict[str, Any]) -> tuple[_Plant, float]:
    """The cached plant of ``scene`` and the seconds spent building it now (0 when cached)."""
    key = json.dumps(scene, sort_keys=True)
    if key in _PLANTS:
        return _PLANTS[key], 0.0
    t0 = time.perf_counter()
    plant = _Plant(scene)
    if len(_PLANTS) > 16:
        _PLANTS.clear()
    _PLANTS[key] = plant
    return plant, time.perf_counter() - t0


def solve(request: dict[str, Any]) -> dict[str, Any]:
    """Build and solve the KTO program of one request; the response dict.

    Response keys: ``status`` (``"ok"`` when Drake's ``is_success()``,
    ``"failed"`` otherwise), ``is_success``, ``solution_result``, ``solver``,
    ``solver_info`` (SNOPT's exit code), ``solve_time_s`` / ``solve_cpu_s``
    (``Solve`` alone, wall / process CPU), ``build_time_s`` (the program;
    ``plant_time_s`` for the plant, once per scene), ``duration`` (T, s),
    ``degree`` (3), ``knots`` (normalised, on [0, 1]), ``control_points``
    (n_ctrl, d) -- the curve is ``r(s)`` with ``t = T s`` -- the
    ``cost``, and the ``options`` used (defaults filled in).  A failed
    solve still returns Drake's last iterate (never to be used unchecked).
    """
    from pydrake.multibody.inverse_kinematics import (  # type: ignore[import-not-found]
        MinimumDistanceLowerBoundConstraint,
    )
    from pydrake.planning import KinematicTrajectoryOptimization  # type: ignore[import-not-found]
    from pydrake.solvers import IpoptSolver, SnoptSolver  # type: ignore[import-not-found]

    opts = merged_options(request.get("options"))
    unit = resolve_unit(request["scene"], opts["length_unit"])
    scene = scaled_scene(request["scene"], unit)
    path = np.asarray(request["path"], dtype=float) / unit
    vehicle = scene.get("vehicle") or {}
    vmax = vehicle.get("max_speed")
    amax = vehicle.get("max_accel")
    if vmax is None or amax is None:
        raise ValueError("drake peer: the scene needs vehicle.max_speed and vehicle.max_accel")
    shrink = 1.0 - float(opts["limit_tolerance"])
    vmax, amax = float(vmax) * shrink, float(amax) * shrink
    margin = float(scene.get("margin") or 0.0)
    plant, plant_s = _plant_for(scene)
    dim = plant.dim
    if path.ndim != 2 or path.shape[1] != dim or len(path) < 2:
        raise ValueError(f"drake peer: path must have shape (n >= 2, {dim}), got {path.shape}")
    n_ctrl = int(opts["num_control_points"])
    rest = bool(opts["rest_to_rest"])

    t0 = time.perf_counter()
    ctrl0, t_guess = initial_guess(path, n_ctrl, vmax, amax, rest)
    kto = KinematicTrajectoryOptimization(dim, n_ctrl, 4, t_guess)
    prog = kto.get_mutable_prog()
    # weights and offsets are given in metres; the program is in solver units
    w_t = vmax if opts["duration_weight"] is None else float(opts["duration_weight"]) / unit
    kto.AddDurationCost(w_t)
    kto.AddPathLengthCost(float(opts["length_weight"]))
    lo, hi = position_bounds(scene)
    kto.AddPositionBounds(lo, hi)
    kto.AddDurationConstraint(1e-3 * t_guess, 1e3 * t_guess)
    start, goal = path[0], path[-1]
    kto.AddPathPositionConstraint(start, start, 0.0)
    kto.AddPathPositionConstraint(goal, goal, 1.0)
    if rest:
        zero = np.zeros(dim)
        kto.AddPathVelocityConstraint(zero, zero, 0.0)
        kto.AddPathVelocityConstraint(zero, zero, 1.0)
    knots = np.asarray(kto.basis().knots(), dtype=float)
    m1, m2, _ = derivative_matrices(knots, n_ctrl, 3)
    cp = kto.control_points()  # (dim, n_ctrl) of Variables
    dur = kto.duration()
    for row in m1:
        expr = cp @ row
        prog.AddLorentzConeConstraint(np.concatenate([[vmax * dur], expr]))
    u = prog.NewContinuousVariables(1, "u")[0]
    prog.AddConstraint(dur * dur - u >= 0.0)
    prog.AddBoundingBoxConstraint(0.0, np.inf, u)
    for row in m2:
        expr = cp @ row
        prog.AddLorentzConeConstraint(np.concatenate([[amax * u], expr]))
    clearance = float(plant.radius) + margin
    bound = collision_bound(plant.radius, margin, float(opts["buffer"]))
    offset = opts["influence_distance_offset"]
    offset = max(clearance, 1e-3 / unit) if offset is None else float(offset) / unit
    collision = MinimumDistanceLowerBoundConstraint(
        plant.plant, bound, plant.plant_context, None, offset
    )
    for s in np.linspace(0.0, 1.0, int(opts["samples"])):
        kto.AddPathPositionConstraint(collision, float(s))
    prog.SetInitialGuess(cp, ctrl0.T)
    prog.SetInitialGuess(dur, t_guess)
    prog.SetInitialGuess(u, t_guess**2)
    solver = SnoptSolver() if opts["solver"] == "snopt" else IpoptSolver()
    if not solver.available() or not solver.enabled():
        raise ValueError(f"drake peer: solver {opts['solver']!r} is not available in this wheel")
    build_s = time.perf_counter() - t0

    c0, w0 = time.process_time(), time.perf_counter()
    result = solver.Solve(prog)
    solve_s, solve_cpu = time.perf_counter() - w0, time.process_time() - c0

    ok = bool(result.is_success())
    info = None
    try:
        details = result.get_solver_details()
        info = int(getattr(details, "info", getattr(details, "status", -1)))
    except Exception:
        info = None
    ctrl = np.asarray(result.GetSolution(cp), dtype=float).T * unit
    duration = float(result.GetSolution(dur))
    return {
        "status": "ok" if ok else "failed",
        "is_success": ok,
        "solution_result": str(result.get_solution_result()).split(".")[-1],
        "solver": str(result.get_solver_id().name()),
        "solver_info": info,
        "solve_time_s": solve_s,
        "solve_cpu_s": solve_cpu,
        "build_time_s": build_s,
        "plant_time_s": plant_s,
        "duration": duration,
        "degree": 3,
        "knots": knots.tolist(),
        "control_points": ctrl.tolist(),
        "cost": float(result.get_optimal_cost()),
        "bound": bound * unit,
        "length_unit": unit,
        "options": opts,
    }


def hello() -> dict[str, Any]:
    """What the child has: protocol, Python, Drake's version, the solvers the wheel ships."""
    import pydrake  # type: ignore[import-not-found]
    from pydrake.solvers import IpoptSolver, SnoptSolver  # type: ignore[import-not-found]

    version = getattr(pydrake, "__version__", None)
    if version is None:
        from importlib.metadata import version as _v

        version = _v("drake")
    return {
        "status": "ok",
        "protocol": PROTOCOL,
        "python": sys.version.split()[0],
        "drake": str(version),
        "snopt": bool(SnoptSolver().available() and SnoptSolver().enabled()),
        "ipopt": bool(IpoptSolver().available()),
    }


def handle(line: str) -> dict[str, Any]:
    """One request line -> one response dict (errors become ``{"status": "error", "message"}``)."""
    rid = None
    try:
        request = json.loads(line)
        rid = request.get("id")
        op = request.get("op", "solve")
        if op == "hello":
            out = hello()
        elif op == "solve":
            out = solve(request)
        else:
            raise ValueError(f"drake peer: unknown op {op!r}")
    except Exception as exc:
        out = {"status": "error", "message": f"{type(exc).__name__}: {exc}"}
    out["id"] = rid
    return out


def _finite(value: Any) -> Any:
    """``value`` with numpy types as Python ones and non-finite floats as ``None`` (strict JSON)."""
    if isinstance(value, dict):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_finite(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(float(value)) else None
    return value


def main() -> int:
    """Serve requests from stdin until it closes."""
    out = sys.stdout
    sys.stdout = sys.stderr  # anything printed by accident goes to stderr, not the protocol
    for line in sys.stdin:
        if not line.strip():
            continue
        response = handle(line)
        out.write(json.dumps(_finite(response), allow_nan=False) + "\n")
        out.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
