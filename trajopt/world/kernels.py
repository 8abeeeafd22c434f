"""Compiled (numba, ``nopython``, ``cache=True``) collision and distance kernels.

Everything here reads the opaque ``data`` tuple that
:class:`trajopt.world.collision.CollisionChecker` builds with :func:`build_data`
(packed obstacle arrays, the broad-phase grid, the checker radius ``R``, the
workspace bounds and the altitude band).  Pass it through unchanged.

Narrow phase
------------
Per obstacle an exact signed distance (negative inside) and a unit
(sub)gradient, for every kind of :mod:`trajopt.world.obstacles`:

* ``BALL`` -- ``|p - c| - r``.
* ``CYLINDER`` -- vertical capped cylinder, exact SDF from the radial excess
  ``rho - r`` and the axial excess ``|z - zc| - h``.
* ``BOX`` -- oriented box (2D or 3D), exact OBB SDF in the box frame.
* ``POLYTOPE`` -- inside: ``max_f (n_f . p - o_f)`` (gradient: that face
  normal); outside: the exact Euclidean distance, the minimum over the faces
  with positive plane distance of the distance to that face polygon (3D:
  project onto the plane, inside test with the CCW edge loop, else the nearest
  boundary edge; 2D: faces are edges, the segment distance).  This is exact
  because the nearest point ``x*`` of a convex polytope lies on a face whose
  plane separates ``p`` (``|p - x*|^2 = sum_f l_f (n_f . p - o_f)`` over the
  faces through ``x*`` with ``l_f >= 0``).

The returned gradient is always a true subgradient of the (convex) signed
distance, so ``sdf(y) >= sdf(p) + g . (y - p)`` for every ``y``; the segment
test relies on this.  A moving obstacle is queried at ``t = 0`` with the point
shifted by ``-velocity * t``.

Broad phase
-----------
A uniform grid of cubic cells over the union of the *static* obstacles'
bounding boxes inflated by ``R`` (plus a pad of ``1e-9`` times the scene scale,
which absorbs floating-point rounding).  Each cell lists, CSR-style, the
static obstacles whose inflated box overlaps it.  Cell-size rule: the edge
``h = (vol(U) / (4 n))^(1/d)`` gives about four cells per static obstacle
(at most ``2**22`` cells); ``h`` grows by 25 % while the lists would hold more
than 32 entries per obstacle (obstacles much larger than ``h``), so memory is
O(n) either way.  Queries:

* a point query (``free iff sdf >= R``) visits the one cell containing the
  point (nothing when the point is outside the grid box);
* radius queries (``obstacles_near``, nearest distance with an expanding
  radius) visit the cells overlapping the query box; an obstacle seen in
  several cells is evaluated once, in the cell whose index is the per-axis
  maximum of the lowest cells of the obstacle and of the query box (a
  stateless "reference cell" deduplication -- no stamp array, so every kernel
  is reentrant and safe to call from ``prange`` loops);
* the nearest distance first scans the cell containing the point, then boxes
  of half-width ``r = best`` (or a growing ``r`` while nothing is found): once
  the best distance is ``<= r`` no unseen obstacle can be nearer, so the
  result is exact; at worst the box covers the whole grid;
* a segment is cut where it crosses the grid planes of its major axis, and
  each piece visits the (small) box of cells covering its bounding box; an
  obstacle is evaluated in the first piece whose box meets its cell range
  (the boxes advance monotonically, so the pieces meeting an obstacle are
  consecutive and a check against the previous piece deduplicates
  statelessly).  Every point of the segment lies in some piece's box, so no
  obstacle within ``R`` of the segment is missed.

Moving obstacles are few in practice and are kept in a separate list that is
tested brute force (with a bounding-box rejection) by every query.

Segment test
------------
Along a segment ``x(s) = a0 + s * dv`` the signed distance ``phi(s)`` of a
convex obstacle is convex, so the minimum is bracketed with the directional
subgradient ``phi'(s) = g . dv`` and certified with the tangent-line lower
bound (the intersection of the tangents at the bracket ends): free if the
bound is ``>= R`` (plus a few ulps), hit as soon as an evaluated value is
``< R``; after 64 bisections (or a bracket of a few ulps) the answer is "not
free" (conservative).  A moving obstacle's relative motion ``a - v t0 ->
b - v t1`` is again a straight segment, so the same test is exact in
space-time.  Balls use the closed form (point-segment distance).
``first_hit`` bisects the single crossing of ``phi = R`` on ``[0, s_in]``.

Implementation notes
--------------------
Nothing here allocates, and everything is compiled with ``_nrt=False`` (no
reference counting).  With reference counting every access to an array of
the ``data`` tuple inside a called function costs an atomic
increment/decrement pair, which made each narrow-phase call about ten times
slower than the arithmetic it performs.

Compile time (a first run compiles everything a command needs; numba's cache
makes later runs load it instead) is governed by three rules:

* Few compiled functions (``_kernel``): numba emits and optimises the
  machine code of every function a compiled function calls *again* inside
  it, so each dispatcher boundary costs the compile time of everything below
  it.  The compiled kernels are :func:`_sdf`, :func:`_point_free`,
  :func:`_candidate`, :func:`_segment_core`, :func:`_near`,
  :func:`_nearest` and the batch entry points (the point kernel calls
  :func:`_sdf` for polytopes: it has no polytope narrow phase of its own);
  every other helper
  (``_inline``) is inlined into its caller at numba IR level and compiles as
  part of it -- which costs compile time per call site, so a helper of some
  size has one call site (e.g. :func:`_point_free` tests its candidates in
  one loop).
* One specialisation per function: numba compiles a function again for
  every distinct tuple of argument types, and read-only arrays,
  non-contiguous arrays and literal constants are distinct types.  The
  ``data`` arrays are always read-only C arrays, every other array argument
  a writable C array (the checker normalises its inputs).
* Loops over the coordinates run to ``d = min(x.shape[0], 3)`` (the
  dimension is 2 or 3): with a trip count LLVM can bound it unrolls such a
  loop fully, instead of an 8-way unrolled body plus remainder and vector
  variants for an unknown count.  That halved the optimised IR of
  :func:`_sdf` (3,383 -> 1,759 lines), and every compiled caller links and
  re-optimises that code.  Floating-point results are unchanged (no
  fastmath: LLVM keeps the order of every sum).
* The kernels only compiled code calls (``_internal``) have no CPython or C
  wrapper: unboxing the 29 arrays of ``data`` from Python objects is about a
  thousand lines of LLVM IR per function, never used.
* Compile-time options ``first`` and ``brute`` are passed as ``None`` (off)
  or ``True``: numba removes the branches of an option that is ``None``
  before typing them (``if first is not None:`` with a ``None`` argument is
  dead code to numba), so the planners' kernels do not compile the
  ``first_hit`` refinement or the brute-force loops that only
  :func:`first_hit_batch` and the tests use.
* The internal kernels can be compiled ahead of their callers, for the
  exact specialisation the callers will ask for
  (:func:`internal_signature`, :func:`precompile`), and numba's cache can be
  probed without loading anything (:func:`is_compiled_or_cached`): a first
  run compiles the segment kernel in a helper process while the main process
  compiles the point kernel and the planner (``trajopt.coldstart``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

from trajopt.world import numba_boot
from trajopt.world.obstacles import BALL, BOX, CYLINDER, POLYTOPE, PackedObstacles

numba_boot.ensure()  # before any of this module's functions can compile

__all__ = [
    "BOUNDS_HIT",
    "NO_HIT",
    "build_data",
    "distance_batch",
    "distance_nb",
    "first_hit_batch",
    "first_hit_nb",
    "is_free_batch",
    "obstacle_sdf_batch",
    "obstacles_near_batch",
    "obstacles_near_nb",
    "point_free_nb",
    "segment_free_batch",
    "segment_free_nb",
]

# ---------------------------------------------------------------------------
# Layout of the ``data`` tuple (indices are compile-time constants).
# ---------------------------------------------------------------------------
D_KIND = 0  # int64 (n,)
D_CENTER = 1  # float64 (n, d)
D_VEL = 2  # float64 (n, d)
D_RADIUS = 3  # float64 (n,)
D_HALF = 4  # float64 (n, d)
D_ROT = 5  # float64 (n, d, d)
D_FACE_PTR = 6  # int64 (n + 1,)
D_FACE_N = 7  # float64 (F, d)
D_FACE_O = 8  # float64 (F,)
D_EDGE_PTR = 9  # int64 (F + 1,)
D_EDGE_A = 10  # float64 (E, d)
D_EDGE_B = 11  # float64 (E, d)
D_VERT_PTR = 12  # int64 (n + 1,)
D_VERTS = 13  # float64 (V, d)
D_ILO = 14  # float64 (n, d): bounding box at t = 0 inflated by R + pad
D_IHI = 15  # float64 (n, d)
D_STATIC = 16  # int64 (ns,): indices of static obstacles
D_MOVING = 17  # int64 (nm,): indices of moving obstacles
D_GLO = 18  # float64 (3,): grid origin (unused axes 0)
D_GHI = 19  # float64 (3,): upper corner of the union of inflated boxes
D_GSHAPE = 20  # int64 (3,): cells per axis (unused axes 1)
D_CELL_PTR = 21  # int64 (ncells + 1,)
D_CELL_ITEMS = 22  # int64 (nitems,)
D_OCLO = 23  # int64 (n, 3): lowest cell of each static obstacle
D_OCHI = 24  # int64 (n, 3): highest cell
D_SCAL = 25  # float64 (4,): R, cell size, 1 / cell size, pad
D_BMIN = 26  # float64 (d,): workspace bounds (-inf when none)
D_BMAX = 27  # float64 (d,)
D_ALT = 28  # float64 (2,): altitude band (open), (-inf, inf) when none

#: Segment-test outcomes of one obstacle.
FREE, HIT, UNSURE = 0, 1, 2
#: ``first_hit`` obstacle codes: no hit, leaving the bounds / altitude band.
NO_HIT, BOUNDS_HIT = -2, -1

_EPS = 2.220446049250313e-16
_MAXIT = 64
_MAX_CELLS = 1 << 22
_CELLS_PER_OBSTACLE = 4.0
_MAX_ITEMS_PER_OBSTACLE = 32.0
_PAD_REL = 1e-9
#: Most (cell, obstacle) pairs :func:`_grid_fill` generates at once.
_FILL_BLOCK = 1 << 15


#: A compiled kernel: its own machine code (cached), linked into its callers.
_kernel = njit(cache=True, _nrt=False)
#: A kernel only compiled code calls: no CPython or C wrapper.  Unboxing the
#: 29 arrays of ``data`` from Python objects is about a thousand lines of LLVM
#: IR per function (and numba's Python-side lowering of it); the internal
#: kernels never need it.
_internal = njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
#: A helper inlined into its callers at numba IR level: no compilation of its
#: own (compiling a kernel re-optimises and re-emits the code of every kernel it
#: calls, so each dispatcher boundary costs compile time).  Not cached: only a
#: direct call from Python (tests) compiles it on its own, and a cached
#: dispatcher costs about twice as much to create at import.
_inline = njit(_nrt=False, inline="always")


@intrinsic
def _scratch(typingctx, n):
    """A float64 array of length ``n <= 3`` in the caller's stack frame.

    No heap allocation and no meminfo (so no reference counting): the
    single-query kernels below use it for their few scratch vectors and stay
    free of the runtime.  The array must not outlive the calling function.
    """
    arrty = types.Array(types.float64, 1, "C")

    def codegen(context, builder, sig, args):
        ptr = cgutils.alloca_once(builder, context.get_value_type(types.float64), size=3)
        ary = make_array(arrty)(context, builder)
        itemsize = context.get_constant(types.intp, 8)
        populate_array(
            ary,
            data=ptr,
            shape=cgutils.pack_array(builder, [args[0]]),
            strides=cgutils.pack_array(builder, [itemsize]),
            itemsize=itemsize,
            meminfo=None,
        )
        return ary._getvalue()

    return arrty(types.intp), codegen


# ---------------------------------------------------------------------------
# Narrow phase: signed distance of one obstacle.
# ---------------------------------------------------------------------------
@_inline
def _seg_dist2(q, ea, eb, e):
    """Squared distance from ``q`` to segment ``e`` and its parameter."""
    d = min(q.shape[0], 3)
    num = 0.0
    den = 0.0
    for k in range(d):
        w = eb[e, k] - ea[e, k]
        num += (q[k] - ea[e, k]) * w
        den += w * w
    s = 0.0
    if den > 0.0:
        s = num / den
        if s < 0.0:
            s = 0.0
        elif s > 1.0:
            s = 1.0
    dd = 0.0
    for k in range(d):
        r = q[k] - ea[e, k] - s * (eb[e, k] - ea[e, k])
        dd += r * r
    return dd, s


#: Layout of :func:`_geom`'s tuple (the arrays :func:`_sdf` reads).
G_KIND, G_CENTER, G_RADIUS, G_HALF, G_ROT, G_FACE_PTR = 0, 1, 2, 3, 4, 5
G_FACE_N, G_FACE_O, G_EDGE_PTR, G_EDGE_A, G_EDGE_B = 6, 7, 8, 9, 10


@_inline
def _geom(data):
    """The narrow-phase arrays of ``data`` (layout ``G_*``), the argument of :func:`_sdf`."""
    return (
        data[D_KIND],
        data[D_CENTER],
        data[D_RADIUS],
        data[D_HALF],
        data[D_ROT],
        data[D_FACE_PTR],
        data[D_FACE_N],
        data[D_FACE_O],
        data[D_EDGE_PTR],
        data[D_EDGE_A],
        data[D_EDGE_B],
    )


@_internal
def _sdf(geom, i, q, g):
    """Signed distance from ``q`` (obstacle frame at t = 0) to obstacle ``i``.

    ``geom`` is :func:`_geom` of the ``data`` tuple: only the arrays the
    narrow phase reads, so a call passes 91 machine words instead of 229
    (this function is called, not inlined, by the segment and distance
    kernels).

    Writes a unit subgradient into ``g`` (shape (d,)).
    """
    kind = geom[G_KIND][i]
    d = min(q.shape[0], 3)
    c = geom[G_CENTER]
    if kind == BALL:
        ss = 0.0
        for k in range(d):
            v = q[k] - c[i, k]
            g[k] = v
            ss += v * v
        nrm = math.sqrt(ss)
        if nrm > 0.0:
            for k in range(d):
                g[k] /= nrm
        else:
            for k in range(d):
                g[k] = 0.0
            g[0] = 1.0
        return nrm - geom[G_RADIUS][i]
    if kind == CYLINDER:
        dx = q[0] - c[i, 0]
        dy = q[1] - c[i, 1]
        dz = q[2] - c[i, 2]
        rho = math.sqrt(dx * dx + dy * dy)
        if rho > 0.0:
            ux = dx / rho
            uy = dy / rho
        else:
            ux = 1.0
            uy = 0.0
        sz = 1.0 if dz >= 0.0 else -1.0
        er = rho - geom[G_RADIUS][i]
        ez = abs(dz) - geom[G_HALF][i, 2]
        if er > 0.0 or ez > 0.0:
            pr = er if er > 0.0 else 0.0
            pz = ez if ez > 0.0 else 0.0
            dist = math.sqrt(pr * pr + pz * pz)
            g[0] = pr * ux / dist
            g[1] = pr * uy / dist
            g[2] = pz * sz / dist
            return dist
        if er >= ez:
            g[0] = ux
            g[1] = uy
            g[2] = 0.0
            return er
        g[0] = 0.0
        g[1] = 0.0
        g[2] = sz
        return ez
    if kind == BOX:
        rot = geom[G_ROT]
        half = geom[G_HALF]
        out2 = 0.0
        inmax = -np.inf
        kmax = 0
        smax = 1.0
        for k in range(d):
            lk = 0.0
            for j in range(d):
                lk += rot[i, j, k] * (q[j] - c[i, j])
            wk = abs(lk) - half[i, k]
            if wk > 0.0:
                out2 += wk * wk
            if wk > inmax:
                inmax = wk
                kmax = k
                smax = 1.0 if lk >= 0.0 else -1.0
        if out2 > 0.0:
            dist = math.sqrt(out2)
            for j in range(d):
                g[j] = 0.0
            for k in range(d):
                lk = 0.0
                for j in range(d):
                    lk += rot[i, j, k] * (q[j] - c[i, j])
                wk = abs(lk) - half[i, k]
                if wk > 0.0:
                    coef = (wk if lk >= 0.0 else -wk) / dist
                    for j in range(d):
                        g[j] += rot[i, j, k] * coef
            return dist
        for j in range(d):
            g[j] = rot[i, j, kmax] * smax
        return inmax
    # POLYTOPE
    fn = geom[G_FACE_N]
    fo = geom[G_FACE_O]
    eptr = geom[G_EDGE_PTR]
    ea = geom[G_EDGE_A]
    eb = geom[G_EDGE_B]
    f0 = geom[G_FACE_PTR][i]
    f1 = geom[G_FACE_PTR][i + 1]
    hmax = -np.inf
    fmax = f0
    for f in range(f0, f1):
        h = -fo[f]
        for k in range(d):
            h += fn[f, k] * q[k]
        if h > hmax:
            hmax = h
            fmax = f
    if hmax <= 0.0:
        for k in range(d):
            g[k] = fn[fmax, k]
        return hmax
    best2 = np.inf
    best_face = -1  # face whose interior is nearest, or -1 when an edge is
    best_h = 0.0
    best_e = -1
    best_s = 0.0
    for f in range(f0, f1):
        h = -fo[f]
        for k in range(d):
            h += fn[f, k] * q[k]
        if h <= 0.0 or h * h >= best2:
            continue
        e0 = eptr[f]
        e1 = eptr[f + 1]
        if d == 3:
            inside = True
            for e in range(e0, e1):
                # n . ((b - a) x (q - a)) >= 0 for every CCW edge <=> projection inside
                wx = eb[e, 0] - ea[e, 0]
                wy = eb[e, 1] - ea[e, 1]
                wz = eb[e, 2] - ea[e, 2]
                rx = q[0] - ea[e, 0]
                ry = q[1] - ea[e, 1]
                rz = q[2] - ea[e, 2]
                cr = (
                    fn[f, 0] * (wy * rz - wz * ry)
                    + fn[f, 1] * (wz * rx - wx * rz)
                    + fn[f, 2] * (wx * ry - wy * rx)
                )
                if cr < 0.0:
                    inside = False
                    break
            if inside:
                best2 = h * h
                best_face = f
                best_h = h
                continue
        for e in range(e0, e1):
            dd, s = _seg_dist2(q, ea, eb, e)
            if dd < best2:
                best2 = dd
                best_face = -1
                best_e = e
                best_s = s
    if best_face >= 0:
        for k in range(d):
            g[k] = fn[best_face, k]
        return best_h
    dist = math.sqrt(best2)
    if dist > 0.0:
        for k in range(d):
            g[k] = (q[k] - ea[best_e, k] - best_s * (eb[best_e, k] - ea[best_e, k])) / dist
    else:
        for k in range(d):
            g[k] = fn[fmax, k]
    return dist


@_inline
def _poly_val(data, i, x0, x1, x2, d):
    """Polytope signed distance at ``(x0, x1[, x2])`` without gradient (no allocation)."""
    fn = data[D_FACE_N]
    fo = data[D_FACE_O]
    eptr = data[D_EDGE_PTR]
    ea = data[D_EDGE_A]
    eb = data[D_EDGE_B]
    f0 = data[D_FACE_PTR][i]
    f1 = data[D_FACE_PTR][i + 1]
    hmax = -np.inf
    for f in range(f0, f1):
        h = -fo[f]
        h += fn[f, 0] * x0
        h += fn[f, 1] * x1
        if d == 3:
            h += fn[f, 2] * x2
        if h > hmax:
            hmax = h
    if hmax <= 0.0:
        return hmax
    best2 = np.inf
    best_h = -1.0
    for f in range(f0, f1):
        h = -fo[f]
        h += fn[f, 0] * x0
        h += fn[f, 1] * x1
        if d == 3:
            h += fn[f, 2] * x2
        if h <= 0.0 or h * h >= best2:
            continue
        e0 = eptr[f]
        e1 = eptr[f + 1]
        if d == 3:
            inside = True
            for e in range(e0, e1):
                wx = eb[e, 0] - ea[e, 0]
                wy = eb[e, 1] - ea[e, 1]
                wz = eb[e, 2] - ea[e, 2]
                rx = x0 - ea[e, 0]
                ry = x1 - ea[e, 1]
                rz = x2 - ea[e, 2]
                cr = (
                    fn[f, 0] * (wy * rz - wz * ry)
                    + fn[f, 1] * (wz * rx - wx * rz)
                    + fn[f, 2] * (wx * ry - wy * rx)
                )
                if cr < 0.0:
                    inside = False
                    break
            if inside:
                best2 = h * h
                best_h = h
                continue
        for e in range(e0, e1):
            wx = eb[e, 0] - ea[e, 0]
            wy = eb[e, 1] - ea[e, 1]
            rx = x0 - ea[e, 0]
            ry = x1 - ea[e, 1]
            wz = 0.0
            rz = 0.0
            if d == 3:
                wz = eb[e, 2] - ea[e, 2]
                rz = x2 - ea[e, 2]
            den = wx * wx + wy * wy + wz * wz
            s = 0.0
            if den > 0.0:
                s = (rx * wx + ry * wy + rz * wz) / den
                if s < 0.0:
                    s = 0.0
                elif s > 1.0:
                    s = 1.0
            ux = rx - s * wx
            uy = ry - s * wy
            uz = rz - s * wz
            dd = ux * ux + uy * uy + uz * uz
            if dd < best2:
                best2 = dd
                best_h = -1.0
    if best_h >= 0.0:
        return best_h
    return math.sqrt(best2)


@_inline
def _sdf_val(data, i, p, t):
    """Signed distance (no gradient) from ``p`` at time ``t`` to obstacle ``i``.

    Used by :mod:`trajopt.world.sat` (the kernels here call :func:`_sdf` or
    :func:`_simple_val`).
    """
    if data[D_KIND][i] != POLYTOPE:
        return _simple_val(data, i, p, t)
    d = min(p.shape[0], 3)
    v = data[D_VEL]
    x0 = p[0] - v[i, 0] * t
    x1 = p[1] - v[i, 1] * t
    x2 = p[2] - v[i, 2] * t if d == 3 else 0.0
    return _poly_val(data, i, x0, x1, x2, d)


@_inline
def _simple_val(data, i, p, t):
    """:func:`_sdf_val` of a ball, a cylinder or a box (any kind but ``POLYTOPE``)."""
    kind = data[D_KIND][i]
    d = min(p.shape[0], 3)
    c = data[D_CENTER]
    v = data[D_VEL]
    if kind == BALL:
        ss = 0.0
        for k in range(d):
            w = p[k] - v[i, k] * t - c[i, k]
            ss += w * w
        return math.sqrt(ss) - data[D_RADIUS][i]
    if kind == CYLINDER:
        dx = p[0] - v[i, 0] * t - c[i, 0]
        dy = p[1] - v[i, 1] * t - c[i, 1]
        dz = p[2] - v[i, 2] * t - c[i, 2]
        er = math.sqrt(dx * dx + dy * dy) - data[D_RADIUS][i]
        ez = abs(dz) - data[D_HALF][i, 2]
        if er > 0.0 or ez > 0.0:
            pr = er if er > 0.0 else 0.0
            pz = ez if ez > 0.0 else 0.0
            return math.sqrt(pr * pr + pz * pz)
        return er if er >= ez else ez
    rot = data[D_ROT]  # BOX
    half = data[D_HALF]
    out2 = 0.0
    inmax = -np.inf
    for k in range(d):
        lk = 0.0
        for j in range(d):
            lk += rot[i, j, k] * (p[j] - v[i, j] * t - c[i, j])
        wk = abs(lk) - half[i, k]
        if wk > 0.0:
            out2 += wk * wk
        if wk > inmax:
            inmax = wk
    if out2 > 0.0:
        return math.sqrt(out2)
    return inmax


@_inline
def _box_lb(data, i, q):
    """Lower bound of obstacle ``i``'s signed distance at ``q``.

    The distance to its inflated bounding box when ``q`` is outside that box
    (then the obstacle is farther), ``-inf`` inside (no information).
    """
    lo = data[D_ILO]
    hi = data[D_IHI]
    ss = 0.0
    for k in range(min(q.shape[0], 3)):
        if q[k] < lo[i, k]:
            w = lo[i, k] - q[k]
            ss += w * w
        elif q[k] > hi[i, k]:
            w = q[k] - hi[i, k]
            ss += w * w
    if ss > 0.0:
        return math.sqrt(ss)
    return -np.inf


@_inline
def _in_ibox(data, i, p, t):
    """True when ``p - v t`` lies in the inflated bounding box of obstacle ``i``."""
    lo = data[D_ILO]
    hi = data[D_IHI]
    v = data[D_VEL]
    for k in range(min(p.shape[0], 3)):
        x = p[k] - v[i, k] * t
        if x < lo[i, k] or x > hi[i, k]:
            return False
    return True


# ---------------------------------------------------------------------------
# Grid helpers.
# ---------------------------------------------------------------------------
@_inline
def _cidx(x, lo, inv, n):
    """Cell index of coordinate ``x``: ``floor((x - lo) / h)`` clamped to ``[0, n)``.

    Monotone in ``x`` (floating-point subtraction and multiplication by a
    positive constant are monotone), which is what makes the grid exact.
    """
    u = (x - lo) * inv
    if u <= 0.0:
        return 0
    if u >= n:
        return n - 1
    ci = int(u)
    if ci > n - 1:
        ci = n - 1
    return ci


@_inline
def _inside_bounds(data, p):
    bmin = data[D_BMIN]
    bmax = data[D_BMAX]
    d = min(p.shape[0], 3)
    for k in range(d):
        if not (p[k] >= bmin[k] and p[k] <= bmax[k]):
            return False
    if d == 3:
        alt = data[D_ALT]
        if not (p[2] > alt[0] and p[2] < alt[1]):
            return False
    return True


@_inline
def _box_cells(data, p, r):
    """Cell ranges of the query box ``[p - r, p + r]``.

    Returns ``(meets, lo0, hi0, lo1, hi1, lo2, hi2, covers)``: ``meets`` is
    False when the box misses the grid box; ``covers`` is True when it
    contains the whole grid box (then every static obstacle is listed).
    """
    d = min(p.shape[0], 3)
    glo = data[D_GLO]
    ghi = data[D_GHI]
    gs = data[D_GSHAPE]
    inv = data[D_SCAL][2]
    meets = True
    covers = True
    lo0 = hi0 = lo1 = hi1 = lo2 = hi2 = 0
    for k in range(d):
        a = p[k] - r
        b = p[k] + r
        if b < glo[k] or a > ghi[k]:
            meets = False
        if a > glo[k] or b < ghi[k]:
            covers = False
        ca = _cidx(a, glo[k], inv, gs[k])
        cb = _cidx(b, glo[k], inv, gs[k])
        if k == 0:
            lo0, hi0 = ca, cb
        elif k == 1:
            lo1, hi1 = ca, cb
        else:
            lo2, hi2 = ca, cb
    return meets, lo0, hi0, lo1, hi1, lo2, hi2, covers


# ---------------------------------------------------------------------------
# Point queries.
# ---------------------------------------------------------------------------
@_internal
def _point_free(data, p, t, brute):
    """Point query; ``brute`` ``None`` (the grid) or ``True`` (every obstacle, tests).

    The candidates -- the moving obstacles (at time ``t``), then the static
    ones (at 0): all of them, or the list of the grid cell containing ``p``
    (none when ``p`` is outside the grid box) -- are tested in one loop, so the
    obstacle test is compiled once.  A polytope is tested by a call of
    :func:`_sdf` (the gradient it also writes is not used), so the point
    kernel has no polytope narrow phase of its own (about half its compile
    time); balls, cylinders and boxes by the closed forms of
    :func:`_simple_val`, inlined (calling :func:`_sdf` for them too made the
    planners about 5-10 % slower).  The values are the same floating-point
    expressions, bit for bit, as the former value-only copy.
    """
    if not _inside_bounds(data, p):
        return False
    d = min(p.shape[0], 3)
    q = _scratch(d)
    g = _scratch(d)
    vel = data[D_VEL]
    R = data[D_SCAL][0]
    mov = data[D_MOVING]
    nm = mov.shape[0]
    src = data[D_STATIC]
    s0 = 0
    s1 = src.shape[0]
    if brute is None and s1 > 0:
        glo = data[D_GLO]
        ghi = data[D_GHI]
        gs = data[D_GSHAPE]
        inv = data[D_SCAL][2]
        lin = 0
        outside = False
        for k in range(3):
            ck = 0
            if k < d:
                if p[k] < glo[k] or p[k] > ghi[k]:
                    outside = True
                ck = _cidx(p[k], glo[k], inv, gs[k])
            lin = lin * gs[k] + ck
        src = data[D_CELL_ITEMS]
        s1 = 0
        if not outside:
            ptr = data[D_CELL_PTR]
            s0 = ptr[lin]
            s1 = ptr[lin + 1]
    for c in range(nm + s1 - s0):
        if c < nm:
            j = mov[c]
            tj = t
        else:
            j = src[s0 + c - nm]
            tj = 0.0
        if _in_ibox(data, j, p, tj):
            if data[D_KIND][j] == POLYTOPE:
                for k in range(d):
                    q[k] = p[k] - vel[j, k] * tj
                f = _sdf(_geom(data), j, q, g)
            else:
                f = _simple_val(data, j, p, tj)
            if f < R:
                return False
    return True


@_inline
def point_free_nb(data, p, t):
    """True when a sphere of radius ``R`` centred at ``p`` at time ``t`` is free.

    Free means: every obstacle's signed distance ``>= R``, ``p`` inside the
    closed workspace bounds and strictly inside the altitude band (3D).

    Parameters
    ----------
    data : tuple
        ``CollisionChecker.data``.
    p : float64 (d,)
        Sphere centre, m.
    t : float
        Time, s (0.0 for static scenes).
    """
    return _point_free(data, p, t, None)


@_internal
def _nearest(data, p, t, gout, q, g, brute):
    """Nearest signed distance; its gradient into ``gout``; ``q``, ``g`` scratch (d,)."""
    d = min(p.shape[0], 3)
    best = np.inf
    for k in range(d):
        gout[k] = 0.0
    mov = data[D_MOVING]
    vel = data[D_VEL]
    for jj in range(mov.shape[0]):
        j = mov[jj]
        for k in range(d):
            q[k] = p[k] - vel[j, k] * t
        if _box_lb(data, j, q) >= best:
            continue
        f = _sdf(_geom(data), j, q, g)
        if f < best:
            best = f
            for k in range(d):
                gout[k] = g[k]
    st = data[D_STATIC]
    if st.shape[0] == 0:
        return best
    if brute is not None:
        for jj in range(st.shape[0]):
            j = st[jj]
            if _box_lb(data, j, p) >= best:
                continue
            f = _sdf(_geom(data), j, p, g)
            if f < best:
                best = f
                for k in range(d):
                    gout[k] = g[k]
        return best
    glo = data[D_GLO]
    ghi = data[D_GHI]
    gs = data[D_GSHAPE]
    cs = data[D_SCAL][1]
    inv = data[D_SCAL][2]
    ptr = data[D_CELL_PTR]
    items = data[D_CELL_ITEMS]
    ocl = data[D_OCLO]
    # 1. the cell containing p gives a first bound
    inside = True
    lin = 0
    ss = 0.0
    for k in range(3):
        ck = 0
        if k < d:
            if p[k] < glo[k]:
                inside = False
                ss += (glo[k] - p[k]) ** 2
            elif p[k] > ghi[k]:
                inside = False
                ss += (p[k] - ghi[k]) ** 2
            ck = _cidx(p[k], glo[k], inv, gs[k])
        lin = lin * gs[k] + ck
    if inside:
        for it in range(ptr[lin], ptr[lin + 1]):
            j = items[it]
            if _box_lb(data, j, p) >= best:
                continue
            f = _sdf(_geom(data), j, p, g)
            if f < best:
                best = f
                for k in range(d):
                    gout[k] = g[k]
    # 2. boxes of half-width r: exact once the best distance is <= r
    r = math.sqrt(ss) * (1.0 + 1e-12)
    if best < np.inf:
        r = max(r, best)
    else:
        r = max(r, cs)
    while True:
        meets, lo0, hi0, lo1, hi1, lo2, hi2, covers = _box_cells(data, p, r)
        if meets:
            for c0 in range(lo0, hi0 + 1):
                for c1 in range(lo1, hi1 + 1):
                    for c2 in range(lo2, hi2 + 1):
                        cl = (c0 * gs[1] + c1) * gs[2] + c2
                        for it in range(ptr[cl], ptr[cl + 1]):
                            j = items[it]
                            if (
                                max(ocl[j, 0], lo0) != c0
                                or max(ocl[j, 1], lo1) != c1
                                or max(ocl[j, 2], lo2) != c2
                            ):
                                continue  # counted in its reference cell
                            if _box_lb(data, j, p) >= best:
                                continue
                            f = _sdf(_geom(data), j, p, g)
                            if f < best:
                                best = f
                                for k in range(d):
                                    gout[k] = g[k]
        if best <= r or covers:
            return best
        r = best if best < np.inf else 2.0 * r


@_inline
def distance_nb(data, p, t, grad_out):
    """Exact signed distance from ``p`` at time ``t`` to the nearest obstacle.

    Raw distance (not minus ``R``), m; negative inside an obstacle; ``+inf``
    with a zero gradient when there are no obstacles.  The static search box
    grows until the best distance found lies inside it (exact), at worst
    covering the whole grid.

    Parameters
    ----------
    data : tuple
    p : float64 (d,)
    t : float
    grad_out : float64 (d,)
        Receives the unit (sub)gradient of the nearest obstacle's signed
        distance.
    """
    d = min(p.shape[0], 3)
    return _nearest(data, p, t, grad_out, _scratch(d), _scratch(d), None)


@_inline
def _near_add(data, j, q, r, g, n, idx_out, dist_out, grad_out):
    """Append obstacle ``j`` when its signed distance at ``q`` is ``< r``."""
    if _box_lb(data, j, q) >= r:
        return n
    f = _sdf(_geom(data), j, q, g)
    if f < r:
        idx_out[n] = j
        dist_out[n] = f
        for k in range(min(q.shape[0], 3)):
            grad_out[n, k] = g[k]
        n += 1
    return n


@_internal
def _near(data, p, t, r, idx_out, dist_out, grad_out, q, g, brute):
    d = min(p.shape[0], 3)
    cap = idx_out.shape[0]
    n = 0
    mov = data[D_MOVING]
    vel = data[D_VEL]
    for jj in range(mov.shape[0]):
        if n >= cap:
            return n
        j = mov[jj]
        for k in range(d):
            q[k] = p[k] - vel[j, k] * t
        n = _near_add(data, j, q, r, g, n, idx_out, dist_out, grad_out)
    st = data[D_STATIC]
    if st.shape[0] == 0:
        return n
    if brute is not None:
        for jj in range(st.shape[0]):
            if n >= cap:
                return n
            n = _near_add(data, st[jj], p, r, g, n, idx_out, dist_out, grad_out)
        return n
    gs = data[D_GSHAPE]
    ptr = data[D_CELL_PTR]
    items = data[D_CELL_ITEMS]
    ocl = data[D_OCLO]
    meets, lo0, hi0, lo1, hi1, lo2, hi2, _cov = _box_cells(data, p, max(r, 0.0))
    if not meets:
        return n
    for c0 in range(lo0, hi0 + 1):
        for c1 in range(lo1, hi1 + 1):
            for c2 in range(lo2, hi2 + 1):
                cl = (c0 * gs[1] + c1) * gs[2] + c2
                for it in range(ptr[cl], ptr[cl + 1]):
                    j = items[it]
                    if (
                        max(ocl[j, 0], lo0) != c0
                        or max(ocl[j, 1], lo1) != c1
                        or max(ocl[j, 2], lo2) != c2
                    ):
                        continue
                    if n >= cap:
                        return n
                    n = _near_add(data, j, p, r, g, n, idx_out, dist_out, grad_out)
    return n


@_inline
def obstacles_near_nb(data, p, t, r, idx_out, dist_out, grad_out):
    """Obstacles whose signed distance from ``p`` at time ``t`` is ``< r``.

    Parameters
    ----------
    data : tuple
    p : float64 (d,)
    t : float
    r : float
        Distance threshold, m (raw signed distance, not minus ``R``).
    idx_out : int64 (k,)
        Receives obstacle indices; at most ``k`` are reported (moving
        obstacles first, then static ones in grid order).
    dist_out : float64 (k,)
        Their signed distances.
    grad_out : float64 (k, d)
        Their unit (sub)gradients.

    Returns
    -------
    int
        Number of entries written (``<= k``).
    """
    d = min(p.shape[0], 3)
    return _near(data, p, t, r, idx_out, dist_out, grad_out, _scratch(d), _scratch(d), None)


# ---------------------------------------------------------------------------
# Segment queries.
# ---------------------------------------------------------------------------
@_inline
def _phi(data, i, a0, dv, s, q, g):
    """Signed distance and directional slope at ``x(s) = a0 + s dv``."""
    d = min(a0.shape[0], 3)
    for k in range(d):
        q[k] = a0[k] + s * dv[k]
    f = _sdf(_geom(data), i, q, g)
    m = 0.0
    for k in range(d):
        m += g[k] * dv[k]
    return f, m


@_inline
def _seg_test(data, i, a0, dv, smax, R, q, g):
    """Does ``phi(s) = sdf_i(a0 + s dv)`` drop below ``R`` on ``[0, smax]``?

    Returns ``(status, s)``: ``(FREE, .)``; ``(HIT, s)`` with ``phi(s) < R``;
    ``(UNSURE, s)`` when the minimum is within rounding of ``R`` (treated as a
    hit: conservative).
    """
    d = min(a0.shape[0], 3)
    if data[D_KIND][i] == BALL:
        c = data[D_CENTER]
        num = 0.0
        den = 0.0
        for k in range(d):
            num += (c[i, k] - a0[k]) * dv[k]
            den += dv[k] * dv[k]
        s = 0.0
        if den > 0.0:
            s = num / den
            if s < 0.0:
                s = 0.0
            elif s > smax:
                s = smax
        f, _m = _phi(data, i, a0, dv, s, q, g)
        if f < R:
            return HIT, s
        return FREE, s
    flo, mlo = _phi(data, i, a0, dv, 0.0, q, g)
    if flo < R:
        return HIT, 0.0
    if mlo >= 0.0:
        return FREE, 0.0
    fhi, mhi = _phi(data, i, a0, dv, smax, q, g)
    if fhi < R:
        return HIT, smax
    if mhi <= 0.0:
        return FREE, smax
    lo = 0.0
    hi = smax
    for _ in range(_MAXIT):
        # tangents at lo and hi intersect at sx; phi >= lb on [lo, hi] (convexity)
        den = mhi - mlo
        sx = (flo - fhi + mhi * hi - mlo * lo) / den
        if sx < lo:
            sx = lo
        elif sx > hi:
            sx = hi
        lb = flo + mlo * (sx - lo)
        tol = 8.0 * _EPS * (abs(flo) + abs(fhi) + abs(R) + den * (hi - lo))
        if lb >= R + tol:
            return FREE, sx
        if hi - lo <= 4.0 * _EPS * smax:
            break
        s = 0.5 * (lo + hi)
        f, m = _phi(data, i, a0, dv, s, q, g)
        if f < R:
            return HIT, s
        if m > 0.0:
            hi = s
            fhi = f
            mhi = m
        elif m < 0.0:
            lo = s
            flo = f
            mlo = m
        else:
            return FREE, s  # 0 is a subgradient: s minimises phi, phi(s) >= R
    return UNSURE, lo


@_inline
def _entry(data, i, a0, dv, s_in, R, q, g):
    """Bisect the single crossing of ``phi = R`` on ``[0, s_in]`` (phi(s_in) < R).

    Returns a parameter with ``phi < R`` within a few ulps of the crossing.
    """
    if s_in <= 0.0:
        return 0.0
    f0, _m = _phi(data, i, a0, dv, 0.0, q, g)
    if f0 < R:
        return 0.0
    lo = 0.0
    hi = s_in
    for _ in range(80):
        if hi - lo <= 2.0 * _EPS * hi:
            break
        mid = 0.5 * (lo + hi)
        f, _m = _phi(data, i, a0, dv, mid, q, g)
        if f < R:
            hi = mid
        else:
            lo = mid
    return hi


@_inline
def _seg_bbox_meets(data, i, a0, dv, smax):
    """Does the bounding box of ``a0 + [0, smax] dv`` meet ``i``'s inflated box?"""
    lo = data[D_ILO]
    hi = data[D_IHI]
    for k in range(min(a0.shape[0], 3)):
        x0 = a0[k]
        x1 = a0[k] + smax * dv[k]
        if x1 < x0:
            x0, x1 = x1, x0
        if x1 < lo[i, k] or x0 > hi[i, k]:
            return False
    return True


@_inline
def _candidate_if_near(data, j, a0, dv, smax, R, q, g, first):
    """:func:`_candidate` when the boxes meet, else ``(False, 0.0)`` without a call."""
    if not _seg_bbox_meets(data, j, a0, dv, smax):
        return False, 0.0
    return _candidate(data, j, a0, dv, smax, R, q, g, first)


@_internal
def _candidate(data, j, a0, dv, smax, R, q, g, first):
    """Segment test of one obstacle whose inflated box the segment's box meets.

    Returns ``(collides, s)``; with ``first`` the ``s`` of a collision is
    refined to the entry point.  The caller tests the boxes first
    (:func:`_seg_bbox_meets`, inlined there): most candidates fail that test,
    and this function is called, not inlined.
    """
    st, s = _seg_test(data, j, a0, dv, smax, R, q, g)
    if st == FREE:
        return False, 0.0
    if first is not None and st == HIT:
        s = _entry(data, j, a0, dv, s, R, q, g)
    return True, s


@_inline
def _bounds_exit(data, a, b):
    """First ``s`` in [0, 1] where ``a + s (b - a)`` violates bounds/altitude, else inf."""
    if not _inside_bounds(data, a):
        return 0.0
    bmin = data[D_BMIN]
    bmax = data[D_BMAX]
    d = min(a.shape[0], 3)
    s_out = np.inf
    for k in range(d):
        w = b[k] - a[k]
        if b[k] > bmax[k]:
            s_out = min(s_out, (bmax[k] - a[k]) / w)
        elif b[k] < bmin[k]:
            s_out = min(s_out, (bmin[k] - a[k]) / w)
    if d == 3:
        alt = data[D_ALT]
        w = b[2] - a[2]
        if b[2] >= alt[1]:
            s_out = min(s_out, (alt[1] - a[2]) / w)
        elif b[2] <= alt[0]:
            s_out = min(s_out, (alt[0] - a[2]) / w)
    if s_out < np.inf:
        s_out = min(max(s_out, 0.0), 1.0)
    return s_out


@_inline
def _piece_cells(data, a, dv, s1, s2):
    """Cell ranges of the bounding box of the piece ``a + [s1, s2] dv``."""
    d = min(a.shape[0], 3)
    glo = data[D_GLO]
    gs = data[D_GSHAPE]
    inv = data[D_SCAL][2]
    lo0 = hi0 = lo1 = hi1 = lo2 = hi2 = 0
    for k in range(d):
        x1 = a[k] + s1 * dv[k]
        x2 = a[k] + s2 * dv[k]
        if x2 < x1:
            x1, x2 = x2, x1
        ca = _cidx(x1, glo[k], inv, gs[k])
        cb = _cidx(x2, glo[k], inv, gs[k])
        if k == 0:
            lo0, hi0 = ca, cb
        elif k == 1:
            lo1, hi1 = ca, cb
        else:
            lo2, hi2 = ca, cb
    return lo0, hi0, lo1, hi1, lo2, hi2


@_internal
def _segment_core(data, a, b, t0, t1, first, brute, q, g, a0, dv):
    """Swept-sphere test of ``a -> b`` with times ``t0 -> t1``.

    ``q``, ``g``, ``a0``, ``dv`` are scratch arrays of shape (d,).  Returns
    ``(s, idx)``: ``idx == NO_HIT`` when free; otherwise a colliding obstacle
    (``BOUNDS_HIT`` for the bounds / altitude band) and, with ``first``, the
    smallest such ``s``.
    """
    d = min(a.shape[0], 3)
    R = data[D_SCAL][0]
    best_s = np.inf
    best_i = NO_HIT
    sb = _bounds_exit(data, a, b)
    if sb <= 1.0:
        if first is None or sb <= 0.0:
            return sb, BOUNDS_HIT
        best_s = sb
        best_i = BOUNDS_HIT
    smax = min(1.0, best_s)
    vel = data[D_VEL]
    mov = data[D_MOVING]
    dt = t1 - t0
    for jj in range(mov.shape[0]):
        j = mov[jj]
        for k in range(d):
            a0[k] = a[k] - vel[j, k] * t0
            dv[k] = (b[k] - a[k]) - vel[j, k] * dt
        hit, s = _candidate_if_near(data, j, a0, dv, smax, R, q, g, first)
        if hit:
            if first is None:
                return s, j
            if s < best_s or (s == best_s and best_i == BOUNDS_HIT):
                best_s = s
                best_i = j
                smax = s
                if smax <= 0.0:
                    return best_s, best_i
    st = data[D_STATIC]
    if st.shape[0] == 0:
        return best_s, best_i
    for k in range(d):
        a0[k] = a[k]
        dv[k] = b[k] - a[k]
    if brute is not None:
        for jj in range(st.shape[0]):
            j = st[jj]
            hit, s = _candidate_if_near(data, j, a0, dv, smax, R, q, g, first)
            if hit:
                if first is None:
                    return s, j
                if s < best_s or (s == best_s and best_i == BOUNDS_HIT):
                    best_s = s
                    best_i = j
                    smax = s
                    if smax <= 0.0:
                        return best_s, best_i
        return best_s, best_i
    # --- grid traversal -----------------------------------------------------
    glo = data[D_GLO]
    ghi = data[D_GHI]
    gs = data[D_GSHAPE]
    cs = data[D_SCAL][1]
    inv = data[D_SCAL][2]
    ptr = data[D_CELL_PTR]
    items = data[D_CELL_ITEMS]
    ocl = data[D_OCLO]
    och = data[D_OCHI]
    # clip the parameter range to the grid box padded by half a cell
    sa = 0.0
    sz = smax
    padg = 0.5 * cs
    for k in range(d):
        lo_k = glo[k] - padg
        hi_k = ghi[k] + padg
        if dv[k] == 0.0:
            if a[k] < lo_k or a[k] > hi_k:
                return best_s, best_i
        else:
            u1 = (lo_k - a[k]) / dv[k]
            u2 = (hi_k - a[k]) / dv[k]
            if u1 > u2:
                u1, u2 = u2, u1
            sa = max(sa, u1)
            sz = min(sz, u2)
    if sa > sz:
        return best_s, best_i
    # cut where the segment crosses the grid planes of its major axis
    km = 0
    for k in range(1, d):
        if abs(dv[k]) > abs(dv[km]):
            km = k
    nb = 0
    b_first = 0
    step = 1
    if dv[km] != 0.0:
        ua = (a[km] + sa * dv[km] - glo[km]) * inv
        ub = (a[km] + sz * dv[km] - glo[km]) * inv
        lo_b = max(1.0, math.floor(min(ua, ub)) + 1.0)
        hi_b = min(float(gs[km] - 1), math.ceil(max(ua, ub)) - 1.0)
        if hi_b >= lo_b:
            nb = int(hi_b - lo_b) + 1
            if dv[km] > 0.0:
                b_first = int(lo_b)
            else:
                b_first = int(hi_b)
                step = -1
    have_prev = False
    p0lo = p0hi = p1lo = p1hi = p2lo = p2hi = 0
    s_prev = sa
    for pc in range(nb + 1):
        if s_prev > smax:
            break
        if pc < nb:
            s_next = (glo[km] + (b_first + step * pc) * cs - a[km]) / dv[km]
            if s_next < s_prev:
                s_next = s_prev
            if s_next > sz:
                s_next = sz
        else:
            s_next = sz
        lo0, hi0, lo1, hi1, lo2, hi2 = _piece_cells(data, a, dv, s_prev, s_next)
        for c0 in range(lo0, hi0 + 1):
            for c1 in range(lo1, hi1 + 1):
                for c2 in range(lo2, hi2 + 1):
                    cl = (c0 * gs[1] + c1) * gs[2] + c2
                    for it in range(ptr[cl], ptr[cl + 1]):
                        j = items[it]
                        if (
                            max(ocl[j, 0], lo0) != c0
                            or max(ocl[j, 1], lo1) != c1
                            or max(ocl[j, 2], lo2) != c2
                        ):
                            continue  # not this obstacle's reference cell in this piece
                        if (
                            have_prev
                            and ocl[j, 0] <= p0hi
                            and och[j, 0] >= p0lo
                            and ocl[j, 1] <= p1hi
                            and och[j, 1] >= p1lo
                            and ocl[j, 2] <= p2hi
                            and och[j, 2] >= p2lo
                        ):
                            continue  # already met in the previous piece
                        hit, s = _candidate_if_near(data, j, a0, dv, smax, R, q, g, first)
                        if hit:
                            if first is None:
                                return s, j
                            if s < best_s or (s == best_s and best_i == BOUNDS_HIT):
                                best_s = s
                                best_i = j
                                smax = s
                                if smax <= 0.0:
                                    return best_s, best_i
        p0lo, p0hi, p1lo, p1hi, p2lo, p2hi = lo0, hi0, lo1, hi1, lo2, hi2
        have_prev = True
        s_prev = s_next
    return best_s, best_i


@_inline
def segment_free_nb(data, a, b, t0, t1):
    """Exact swept-sphere test of the segment ``a -> b``.

    True when no point of the sphere of radius ``R`` swept along the segment
    (at time ``t0 + s (t1 - t0)`` at ``a + s (b - a)``) enters an obstacle,
    both endpoints are inside the bounds and the altitude band (both convex,
    so then the whole segment is).  Never True when some point of the swept
    sphere enters an obstacle (up to floating-point rounding of the distance
    itself); near-tangent cases within a few ulps are reported not free.

    Parameters
    ----------
    data : tuple
    a, b : float64 (d,)
        Endpoints, m.
    t0, t1 : float
        Times at ``a`` and ``b``, s.
    """
    d = min(a.shape[0], 3)
    _s, idx = _segment_core(
        data, a, b, t0, t1, None, None, _scratch(d), _scratch(d), _scratch(d), _scratch(d)
    )
    return idx == NO_HIT


@_inline
def first_hit_nb(data, a, b, t0, t1):
    """Smallest ``s`` in [0, 1] where the swept sphere collides.

    Returns
    -------
    s : float
        Parameter of the first collision (``inf`` when the segment is free);
        ``clearance(a + s (b - a)) < 0`` there, and within a few ulps of the
        true entry.
    idx : int
        Obstacle index, ``BOUNDS_HIT`` (-1) when the first violation is
        leaving the bounds or the altitude band, ``NO_HIT`` (-2) when free.
    """
    d = min(a.shape[0], 3)
    return _segment_core(
        data, a, b, t0, t1, True, None, _scratch(d), _scratch(d), _scratch(d), _scratch(d)
    )


# ---------------------------------------------------------------------------
# Batch kernels (the Python API).  Each query has a grid entry and a brute-force
# entry (tests): the cores take ``brute`` as a compile-time constant, so the
# grid entries share their specialisation with the planners' loops.  The
# entries allocate nothing (outputs come from Python), so no entry needs the
# reference-counting runtime.
# ---------------------------------------------------------------------------
@_kernel
def _is_free_grid(data, P, T, out):
    for i in range(P.shape[0]):
        out[i] = _point_free(data, P[i], T[i], None)


@_kernel
def _is_free_brute(data, P, T, out):
    for i in range(P.shape[0]):
        out[i] = _point_free(data, P[i], T[i], True)


@_kernel
def _distance_grid(data, P, T, G, out):
    d = min(P.shape[1], 3)
    q = _scratch(d)
    g = _scratch(d)
    for i in range(P.shape[0]):
        out[i] = _nearest(data, P[i], T[i], G[i], q, g, None)


@_kernel
def _distance_brute(data, P, T, G, out):
    d = min(P.shape[1], 3)
    q = _scratch(d)
    g = _scratch(d)
    for i in range(P.shape[0]):
        out[i] = _nearest(data, P[i], T[i], G[i], q, g, True)


@_kernel
def _segment_free_grid(data, A, B, T0, T1, out):
    d = min(A.shape[1], 3)
    q, g, a0, dv = _scratch(d), _scratch(d), _scratch(d), _scratch(d)
    for i in range(A.shape[0]):
        _s, idx = _segment_core(data, A[i], B[i], T0[i], T1[i], None, None, q, g, a0, dv)
        out[i] = idx == NO_HIT


@_kernel
def _segment_free_brute(data, A, B, T0, T1, out):
    d = min(A.shape[1], 3)
    q, g, a0, dv = _scratch(d), _scratch(d), _scratch(d), _scratch(d)
    for i in range(A.shape[0]):
        _s, idx = _segment_core(data, A[i], B[i], T0[i], T1[i], None, True, q, g, a0, dv)
        out[i] = idx == NO_HIT


@_kernel
def _first_hit_grid(data, A, B, T0, T1, S, I):
    d = min(A.shape[1], 3)
    q, g, a0, dv = _scratch(d), _scratch(d), _scratch(d), _scratch(d)
    for i in range(A.shape[0]):
        S[i], I[i] = _segment_core(data, A[i], B[i], T0[i], T1[i], True, None, q, g, a0, dv)


@_kernel
def _first_hit_brute(data, A, B, T0, T1, S, I):
    d = min(A.shape[1], 3)
    q, g, a0, dv = _scratch(d), _scratch(d), _scratch(d), _scratch(d)
    for i in range(A.shape[0]):
        S[i], I[i] = _segment_core(data, A[i], B[i], T0[i], T1[i], True, True, q, g, a0, dv)


@_kernel
def _near_grid(data, p, t, r, idx, dist, grad):
    d = min(p.shape[0], 3)
    return _near(data, p, t, r, idx, dist, grad, _scratch(d), _scratch(d), None)


@_kernel
def _near_brute(data, p, t, r, idx, dist, grad):
    d = min(p.shape[0], 3)
    return _near(data, p, t, r, idx, dist, grad, _scratch(d), _scratch(d), True)


@_kernel
def _obstacle_sdf(data, i, P, T, G, out):
    d = min(P.shape[1], 3)
    q = _scratch(d)
    vel = data[D_VEL]
    for r in range(P.shape[0]):
        for k in range(d):
            q[k] = P[r, k] - vel[i, k] * T[r]
        out[r] = _sdf(_geom(data), i, q, G[r])


def is_free_batch(data: tuple[Any, ...], P: np.ndarray, T: np.ndarray, brute: bool) -> np.ndarray:
    """``point_free`` for each row of ``P`` (n, d) at times ``T`` (n,); bool (n,).

    ``P``, ``T``: C-contiguous, writable float64 (the checker passes them so:
    other layouts or read-only arrays would compile extra specialisations).
    ``brute=True`` skips the grid (tests).
    """
    out = np.empty(P.shape[0], np.bool_)
    (_is_free_brute if brute else _is_free_grid)(data, P, T, out)
    return out


def distance_batch(
    data: tuple[Any, ...], P: np.ndarray, T: np.ndarray, G: np.ndarray, brute: bool
) -> np.ndarray:
    """Nearest signed distance for each row of ``P``; gradients into ``G`` (n, d)."""
    out = np.empty(P.shape[0])
    (_distance_brute if brute else _distance_grid)(data, P, T, G, out)
    return out


def segment_free_batch(
    data: tuple[Any, ...], A: np.ndarray, B: np.ndarray, T0: np.ndarray, T1: np.ndarray, brute: bool
) -> np.ndarray:
    """``segment_free`` for each pair of rows of ``A``, ``B`` (n, d); bool (n,)."""
    out = np.empty(A.shape[0], np.bool_)
    (_segment_free_brute if brute else _segment_free_grid)(data, A, B, T0, T1, out)
    return out


def first_hit_batch(
    data: tuple[Any, ...], A: np.ndarray, B: np.ndarray, T0: np.ndarray, T1: np.ndarray, brute: bool
) -> tuple[np.ndarray, np.ndarray]:
    """``first_hit`` for each pair of rows; returns ``(s (n,), idx (n,))``."""
    n = A.shape[0]
    S = np.empty(n)
    I = np.empty(n, np.int64)
    (_first_hit_brute if brute else _first_hit_grid)(data, A, B, T0, T1, S, I)
    return S, I


def obstacles_near_batch(
    data: tuple[Any, ...], p: np.ndarray, t: float, r: float, cap: int, brute: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``obstacles_near`` for one point with room for ``cap`` entries."""
    idx = np.empty(cap, np.int64)
    dist = np.empty(cap)
    grad = np.empty((cap, p.shape[0]))
    n = int((_near_brute if brute else _near_grid)(data, p, float(t), float(r), idx, dist, grad))
    return idx[:n].copy(), dist[:n].copy(), grad[:n].copy()


def obstacle_sdf_batch(
    data: tuple[Any, ...], i: int, P: np.ndarray, T: np.ndarray, G: np.ndarray
) -> np.ndarray:
    """Signed distance of each row of ``P`` at times ``T`` to obstacle ``i``."""
    out = np.empty(P.shape[0])
    _obstacle_sdf(data, int(i), P, T, G, out)
    return out


#: The compiled entry points called from Python (one specialisation each; see
#: ``tests/test_specialisations.py``).
ENTRY_POINTS = (
    "_is_free_grid",
    "_is_free_brute",
    "_distance_grid",
    "_distance_brute",
    "_segment_free_grid",
    "_segment_free_brute",
    "_first_hit_grid",
    "_first_hit_brute",
    "_near_grid",
    "_near_brute",
    "_obstacle_sdf",
)


# ---------------------------------------------------------------------------
# Compiling the internal kernels ahead of their callers (a cold first run).
# ---------------------------------------------------------------------------
#: The internal kernels :func:`internal_signature` knows, in an order in
#: which each one's compiled callees come first.
INTERNAL_KERNELS = ("_sdf", "_candidate", "_segment_core", "_point_free", "_near", "_nearest")


def internal_signature(name: str, data: tuple[Any, ...]) -> tuple[Any, ...]:
    """The argument types of the one specialisation of internal kernel ``name``.

    The types the compiled callers pass (``point_free_nb``, ``segment_free_nb``,
    ``obstacles_near_nb``, ``distance_nb``, :func:`_candidate_if_near` and the
    narrow-phase calls): ``numba.typeof(data)``, scalars as ``int64`` /
    ``float64``, scratch and output arrays as writable C arrays, and the
    compile-time options ``first`` / ``brute`` as ``None``.  Compiling a kernel
    for this signature (:func:`precompile`) is the very compile its first
    caller would trigger, so that caller then finds it (in memory or in
    numba's cache) instead of compiling it.  ``tests/test_coldstart.py``
    checks that a planner compiles no other specialisation.

    Raises
    ------
    KeyError
        ``name`` is not one of :data:`INTERNAL_KERNELS`.
    """
    from numba import typeof

    td = typeof(data)
    f1 = types.float64[::1]
    f2 = types.float64[:, ::1]
    i1 = types.int64[::1]
    f8, i8, none = types.float64, types.int64, types.none
    if name == "_sdf":
        g = (D_KIND, D_CENTER, D_RADIUS, D_HALF, D_ROT, D_FACE_PTR, D_FACE_N, D_FACE_O)
        g = (*g, D_EDGE_PTR, D_EDGE_A, D_EDGE_B)
        geom = types.BaseTuple.from_types([td.types[k] for k in g])
        return (geom, i8, f1, f1)
    sigs = {
        "_candidate": (td, i8, f1, f1, f8, f8, f1, f1, none),
        "_segment_core": (td, f1, f1, f8, f8, none, none, f1, f1, f1, f1),
        "_point_free": (td, f1, f8, none),
        "_near": (td, f1, f8, f8, i1, f1, f2, f1, f1, none),
        "_nearest": (td, f1, f8, f1, f1, f1, none),
    }
    return sigs[name]


def is_compiled_or_cached(name: str, data: tuple[Any, ...]) -> bool:
    """True when internal kernel ``name`` needs no compile in this process.

    Compiled here already, or present in numba's on-disk cache for this
    source (the cache index, read without loading the code: about a
    millisecond).  Any failure to tell (a numba without these internals, a
    cache that cannot be read) answers True, i.e. "nothing to do": the
    caller then compiles as usual.
    """
    disp = globals()[name]
    try:
        sig = internal_signature(name, data)
        if sig in disp.overloads:
            return True
        cache = disp._cache
        key = cache._index_key(tuple(sig), disp.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # a probe: never fail the caller
        return True


def precompile(data: tuple[Any, ...], names: tuple[str, ...]) -> None:
    """Compile (or load from numba's cache) the internal kernels ``names``.

    Each for its one specialisation (:func:`internal_signature`); a kernel's
    compiled callees are compiled with it.  Used by a first run to compile
    the kernels in parallel with, or ahead of, the planner that calls them
    (``trajopt.coldstart``); the result is the same machine code as the
    planner's own compile would give.
    """
    for name in names:
        globals()[name].compile(internal_signature(name, data))


# ---------------------------------------------------------------------------
# Building the data tuple (numpy: nothing here is compiled).
# ---------------------------------------------------------------------------
def _cell_range(x: np.ndarray, lo: np.ndarray, inv: float, n: np.ndarray) -> np.ndarray:
    """:func:`_cidx` of every entry: ``floor((x - lo) * inv)`` clamped to ``[0, n)``.

    The same floating-point operations as the compiled :func:`_cidx` (a
    subtraction and a multiplication, then a clamp), so the cells agree bit
    for bit with what the queries compute.
    """
    u = x - lo
    u *= inv
    np.floor(u, out=u)
    np.clip(u, 0.0, (n - 1).astype(float), out=u)
    return u.astype(np.int64)


def _obstacle_cells(
    ilo: np.ndarray, ihi: np.ndarray, st: np.ndarray, glo: np.ndarray, inv: float, gs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest cell (ns, 3) of each static obstacle's inflated box (axes >= d: 0)."""
    d = ilo.shape[1]
    cl = np.zeros((st.size, 3), np.int64)
    ch = np.zeros((st.size, 3), np.int64)
    cl[:, :d] = _cell_range(ilo[st], glo[:d], inv, gs[:d])
    ch[:, :d] = _cell_range(ihi[st], glo[:d], inv, gs[:d])
    return cl, ch


def _grid_count(
    ilo: np.ndarray, ihi: np.ndarray, st: np.ndarray, glo: np.ndarray, inv: float, gs: np.ndarray
) -> int:
    """Number of (cell, obstacle) entries the grid would hold."""
    cl, ch = _obstacle_cells(ilo, ihi, st, glo, inv, gs)
    return int(np.prod(ch - cl + 1, axis=1).sum())


def _grid_fill(
    ilo: np.ndarray, ihi: np.ndarray, st: np.ndarray, glo: np.ndarray, inv: float, gs: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """CSR cell lists of the static obstacles: ``(ptr, items, ocl, och)``.

    Each cell lists the obstacles whose inflated box overlaps it, in
    increasing obstacle index; ``ocl``/``och`` (n, 3) are the lowest and
    highest cell of each static obstacle (zero rows for moving ones).  The
    (cell, obstacle) pairs are generated for blocks of obstacles of at most
    :data:`_FILL_BLOCK` pairs, so the temporaries stay small next to the
    lists themselves.
    """
    n = ilo.shape[0]
    ocl = np.zeros((n, 3), np.int64)
    och = np.zeros((n, 3), np.int64)
    cl, ch = _obstacle_cells(ilo, ihi, st, glo, inv, gs)
    ocl[st] = cl
    och[st] = ch
    ncell = int(gs[0] * gs[1] * gs[2])
    ext = ch - cl + 1
    m = np.prod(ext, axis=1)
    ends = np.cumsum(m)
    blocks = []  # [j0, j1) ranges of static obstacles, each at most _FILL_BLOCK pairs (or one obstacle)
    j0 = 0
    while j0 < st.size:
        base = ends[j0] - m[j0]
        j1 = max(j0 + 1, int(np.searchsorted(ends, base + _FILL_BLOCK, side="right")))
        blocks.append((j0, j1))
        j0 = j1

    def cells_of(j0: int, j1: int) -> np.ndarray:
        """Cell of every (cell, obstacle) pair of obstacles ``st[j0:j1]``, in generation order."""
        mb = m[j0:j1]
        owner = np.repeat(np.arange(j0, j1), mb)
        local = np.arange(owner.size, dtype=np.int64) - np.repeat(np.cumsum(mb) - mb, mb)
        e1 = ext[owner, 1]
        e2 = ext[owner, 2]
        c2 = cl[owner, 2] + local % e2
        rest = local // e2
        c1 = cl[owner, 1] + rest % e1
        c0 = cl[owner, 0] + rest // e1
        return np.asarray((c0 * gs[1] + c1) * gs[2] + c2, dtype=np.int64)

    counts = np.zeros(ncell, np.int64)
    for j0, j1 in blocks:
        counts += np.bincount(cells_of(j0, j1), minlength=ncell)
    ptr = np.zeros(ncell + 1, np.int64)
    np.cumsum(counts, out=ptr[1:])
    items = np.empty(int(ptr[-1]), np.int64)
    cursor = ptr[:-1].copy()
    for j0, j1 in blocks:
        cell = cells_of(j0, j1)
        owner = np.repeat(np.arange(j0, j1), m[j0:j1])
        order = np.argsort(cell, kind="stable")  # by cell, generation order within a cell
        sc = cell[order]
        first = np.ones(sc.size, np.bool_)
        first[1:] = sc[1:] != sc[:-1]
        run_start = np.flatnonzero(first)
        rank = np.arange(sc.size) - np.repeat(run_start, np.diff(np.append(run_start, sc.size)))
        items[cursor[sc] + rank] = st[owner[order]]
        np.add.at(cursor, sc[run_start], np.diff(np.append(run_start, sc.size)))
    return ptr, items, ocl, och


def _ro(a: np.ndarray, dtype: Any) -> np.ndarray:
    """C-contiguous read-only view (copy only when dtype/layout differ)."""
    v = np.ascontiguousarray(a, dtype=dtype).view()
    v.flags.writeable = False
    return v


def _exact_aabb(packed: PackedObstacles) -> tuple[np.ndarray, np.ndarray]:
    """Bounding boxes recomputed from the geometry the kernels read, united with the packed ones."""
    n, d = packed.n, packed.dim
    lo = np.array(packed.aabb_lo, dtype=float).reshape(n, d)
    hi = np.array(packed.aabb_hi, dtype=float).reshape(n, d)
    kind = np.asarray(packed.kind)
    c = np.asarray(packed.center, dtype=float)
    ball = kind == BALL
    lo[ball] = np.minimum(lo[ball], c[ball] - packed.radius[ball, None])
    hi[ball] = np.maximum(hi[ball], c[ball] + packed.radius[ball, None])
    cyl = kind == CYLINDER
    lo[cyl] = np.minimum(lo[cyl], c[cyl] - packed.half[cyl])
    hi[cyl] = np.maximum(hi[cyl], c[cyl] + packed.half[cyl])
    box = kind == BOX
    if np.any(box):
        ext = np.einsum("njk,nk->nj", np.abs(packed.rot[box]), packed.half[box])
        lo[box] = np.minimum(lo[box], c[box] - ext)
        hi[box] = np.maximum(hi[box], c[box] + ext)
    poly = np.flatnonzero(kind == POLYTOPE)
    if poly.size:
        # edges cover every vertex of every face
        fp, ep = np.asarray(packed.face_ptr), np.asarray(packed.edge_ptr)
        e0, e1 = ep[fp[poly]], ep[fp[poly + 1]]
        ok = e1 > e0
        if np.any(ok):
            ea = np.asarray(packed.edge_a, dtype=float)
            lo[poly[ok]] = np.minimum(lo[poly[ok]], np.minimum.reduceat(ea, e0[ok], axis=0))
            hi[poly[ok]] = np.maximum(hi[poly[ok]], np.maximum.reduceat(ea, e0[ok], axis=0))
    return lo, hi


def build_data(
    packed: PackedObstacles,
    radius: float,
    bounds_min: np.ndarray | None,
    bounds_max: np.ndarray | None,
    altitude: tuple[float, float] | None,
) -> tuple[tuple[Any, ...], dict[str, Any]]:
    """Build the ``data`` tuple of the kernels (validated inputs assumed).

    Parameters
    ----------
    packed : PackedObstacles
    radius : float
        Checker radius ``R`` >= 0, m (vehicle radius plus margin).
    bounds_min, bounds_max : float64 (d,) or None
        Closed workspace box; ``None`` for unbounded.
    altitude : (float, float) or None
        Open altitude band (3D only).

    Returns
    -------
    data : tuple
        The opaque tuple (layout: the ``D_*`` constants of this module).
    info : dict
        Grid statistics: ``cell_size``, ``shape``, ``items``, ``static``,
        ``moving``.
    """
    n, d = packed.n, packed.dim
    R = float(radius)
    lo, hi = _exact_aabb(packed)
    scale = 1.0
    if n:
        scale = max(1.0, float(np.max(np.abs(lo))), float(np.max(np.abs(hi))), R)
    pad = _PAD_REL * scale
    ilo = lo - (R + pad)
    ihi = hi + (R + pad)
    vel = np.asarray(packed.velocity, dtype=float).reshape(n, d)
    moving = np.any(vel != 0.0, axis=1)
    static_idx = np.flatnonzero(~moving).astype(np.int64)
    moving_idx = np.flatnonzero(moving).astype(np.int64)
    ns = static_idx.size
    glo = np.zeros(3)
    ghi = np.zeros(3)
    gs = np.ones(3, dtype=np.int64)
    cs = 1.0
    if ns:
        ulo = ilo[static_idx].min(axis=0)
        uhi = ihi[static_idx].max(axis=0)
        ext = np.maximum(uhi - ulo, 1e-12 * scale)
        target = min(_CELLS_PER_OBSTACLE * ns, float(_MAX_CELLS))
        cs = float(np.prod(ext) / target) ** (1.0 / d)
        cs = max(cs, float(np.max(ext)) / _MAX_CELLS)
        glo[:d] = ulo
        ghi[:d] = uhi
        while True:
            shape = np.maximum(1, np.ceil(ext / cs)).astype(np.int64)
            gs[:] = 1
            gs[:d] = shape
            if int(np.prod(gs)) > _MAX_CELLS:
                cs *= 1.25
                continue
            items = int(_grid_count(ilo, ihi, static_idx, glo, 1.0 / cs, gs))
            if items > _MAX_ITEMS_PER_OBSTACLE * ns and int(np.prod(gs)) > 1:
                cs *= 1.25
                continue
            break
    else:
        ghi[:] = -1.0  # empty grid box: every point is outside
    inv = 1.0 / cs
    cell_ptr, cell_items, ocl, och = _grid_fill(ilo, ihi, static_idx, glo, inv, gs)
    bmin = np.full(d, -np.inf) if bounds_min is None else np.asarray(bounds_min, dtype=float)
    bmax = np.full(d, np.inf) if bounds_max is None else np.asarray(bounds_max, dtype=float)
    alt = np.array([-np.inf, np.inf]) if altitude is None else np.asarray(altitude, dtype=float)
    f8, i8 = np.float64, np.int64
    data = (
        _ro(packed.kind, i8),
        _ro(np.asarray(packed.center).reshape(n, d), f8),
        _ro(vel, f8),
        _ro(packed.radius, f8),
        _ro(np.asarray(packed.half).reshape(n, d), f8),
        _ro(np.asarray(packed.rot).reshape(n, d, d), f8),
        _ro(packed.face_ptr, i8),
        _ro(np.asarray(packed.face_normal).reshape(-1, d), f8),
        _ro(packed.face_offset, f8),
        _ro(packed.edge_ptr, i8),
        _ro(np.asarray(packed.edge_a).reshape(-1, d), f8),
        _ro(np.asarray(packed.edge_b).reshape(-1, d), f8),
        _ro(packed.vert_ptr, i8),
        _ro(np.asarray(packed.vertices).reshape(-1, d), f8),
        _ro(ilo, f8),
        _ro(ihi, f8),
        _ro(static_idx, i8),
        _ro(moving_idx, i8),
        _ro(glo, f8),
        _ro(ghi, f8),
        _ro(gs, i8),
        _ro(cell_ptr, i8),
        _ro(cell_items, i8),
        _ro(ocl, i8),
        _ro(och, i8),
        _ro(np.array([R, cs, inv, pad]), f8),
        _ro(bmin, f8),
        _ro(bmax, f8),
        _ro(alt, f8),
    )
    info = {
        "cell_size": cs,
        "shape": tuple(int(x) for x in gs[:d]),
        "items": int(cell_items.size),
        "static": int(ns),
        "moving": int(moving_idx.size),
        "pad": pad,
    }
    return data, info
