"""The symbolic NLP of the ``casadi`` smoother, built once per size and cached.

Everything that depends on the data (knots, constraint-point locations,
obstacles, limits, weights) is a *parameter* of one CasADi ``nlpsol``; only
the sizes are structure.  :func:`get_model` returns the cached
:class:`Model` of a :class:`ModelKey` and counts the builds
(:data:`BUILD_COUNT`), so a second solve of the same size pays no build.

Layout (normalised coordinates ``x~ = (x - origin) / scale``; ``P`` the
``n x d`` control points, row-major in the decision vector):

- grid constraint points, ``Ng = (n - 3) m + 1``: point ``i`` lies in span
  ``j = min(i // m, n - 4)`` and its value and first two derivatives are
  ``W_r[i] . P[j : j + 4]`` (``W_r`` parameters of shape ``(Ng, 4)``,
  the four non-zero B-spline basis values of order ``r``): a sparse row;
- ``E`` extra points with dense rows ``(E, n)`` (supported, unused by the
  smoother: ``E = 0``; dense rows make the Hessian dense, so the refinement
  uses spare points inside the spans instead, the last ``e`` of the ``m``
  points of each span, whose rows are parameters like the others);
- per constraint point ``K`` obstacle slots
  (:mod:`trajopt.smoothing.obstacle_bounds`, ``F`` planes each);
- length quadrature: 4 Gauss points per span (``G1`` rows, weights ``wq``),
  smoothness ``Q = \\int B''^T B'' ds`` (a parameter ``n x n``).

Constraints ``g``, in order (each a block of :attr:`Model.blocks`):

- ``clearance``: ``ell_beta(c(s_k)) >= clearance`` per slot (lbg from the data);
- ``max_pitch_deg`` (3D): ``tan^2(p) |c'_xy|^2 - c'_z^2 >= 0``;
- ``max_curvature``: ``1 - |c' x c''|^2 / (kappa^2 |c'|^6) >= 0`` (the squared
  curvature relative to its limit: dimensionless, degree 0 in ``P``);
- ``max_turn_deg``: ``a . b / (|a| |b|) - cos(theta) >= 0`` for successive
  control-polygon legs ``a, b``.

Objective: ``w_len \\int |c'| ds + w_legs (n - 1) sum |P_{i+1} - P_i|^2 +
w_smooth \\int |c''|^2 ds`` (``Q`` used on its band ``|i - j| <= 3``, where it is
non-zero: a structurally dense ``Q`` made the Hessian dense).

Derivatives (IPOPT's ``jac_g`` and ``hess_lag``, built here, not by casadi's AD
of the whole graph): every point constraint is a function of the point's
*features* ``z_i = (c(s_i), c'(s_i), c''(s_i))`` (``3 d`` numbers), which are linear
in the controls of its span, ``z_i = M_i P_{j:j+4}``.  Its gradient and the
point's Lagrangian Hessian are taken w.r.t. ``z_i`` (a small graph) and chained
exactly, ``J_row = (dg/dz)^T M_i`` and ``H += M_i^T (sum_k lam_k d2 g_k / dz2) M_i``;
likewise the length quadrature through ``c'`` at each Gauss point.  Casadi's
Hessian of the flat graph sweeps the whole graph once per colour of the ``n d``
variables; the chained form costs about 40 % of its instructions (demo: 294k against 738k, 2.6 against 4.9 ms per evaluation) and
gives the same matrix (tested against casadi's AD and central differences).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from trajopt.smoothing.obstacle_bounds import slot_width

__all__ = ["BUILD_COUNT", "Model", "ModelKey", "get_model"]

#: Gauss points per span of the length quadrature.
N_GAUSS = 4
#: Scalars at the end of the parameter vector, in order.
SCALARS = ("beta", "tan2", "invk2", "cos_turn", "w_len", "w_legs", "w_smooth")
#: Builds made so far, per key (a test counts them).
BUILD_COUNT: dict[tuple[Any, ...], int] = {}
_CACHE: dict[tuple[Any, ...], Model] = {}
_LOCK = threading.Lock()


@dataclass(frozen=True)
class ModelKey:
    """The sizes that make the structure of the NLP (the cache key)."""

    dim: int
    n: int  # control points
    m: int  # grid points per span
    extra: int  # refinement point slots
    k: int  # obstacle slots per point
    planes: int  # planes per slot
    max_iter: int
    tol: float
    constr_tol: float
    ipopt: tuple[tuple[str, Any], ...] = ()

    @property
    def n_grid(self) -> int:
        """``Ng = (n - 3) m + 1``."""
        return (self.n - 3) * self.m + 1

    @property
    def n_quad(self) -> int:
        """Length quadrature points."""
        return (self.n - 3) * N_GAUSS

    @property
    def slot(self) -> int:
        """Numbers per slot row."""
        return slot_width(self.dim, self.planes)

    def as_tuple(self) -> tuple[Any, ...]:
        """Hashable form."""
        return (
            self.dim, self.n, self.m, self.extra, self.k, self.planes,
            self.max_iter, self.tol, self.constr_tol, self.ipopt,
        )  # fmt: skip


@dataclass
class Model:
    """A built NLP: the ``nlpsol``, the parameter layout and the constraint blocks.

    Attributes
    ----------
    key : ModelKey
    solver : casadi.Function
        ``nlpsol('ipopt')`` with inputs ``x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0``.
    params : dict of str -> (slice, shape)
        Where each named parameter sits in ``p``.
    n_params : int
    blocks : dict of str -> slice
        Rows of ``g`` per limit name (``clearance``, ``max_pitch_deg``,
        ``max_curvature``, ``max_turn_deg``).
    n_g : int
    g_fun : casadi.Function
        ``(x, p) -> g`` (to name the violated limit of a failed solve).
    f_fun : casadi.Function
        ``(x, p) -> f`` (the objective).
    jac_fun, hess_fun : casadi.Function
        ``(x, p) -> (g, dg/dx)`` and ``(x, p, lam_f, lam_g) -> triu(d2 L / dx2)``, the
        chained derivatives given to IPOPT.
    build_s : float
        Seconds the build took.
    """

    key: ModelKey
    solver: Any
    params: dict[str, tuple[slice, tuple[int, ...]]]
    n_params: int
    blocks: dict[str, slice]
    n_g: int
    g_fun: Any
    f_fun: Any
    jac_fun: Any
    hess_fun: Any
    build_s: float


def get_model(key: ModelKey) -> tuple[Model, bool]:
    """The cached model of ``key`` (building it on first use); second value: built now."""
    kt = key.as_tuple()
    with _LOCK:
        model = _CACHE.get(kt)
        if model is not None:
            return model, False
        model = _build(key)
        _CACHE[kt] = model
        BUILD_COUNT[kt] = BUILD_COUNT.get(kt, 0) + 1
        return model, True


def _add_block(ca: Any, H: Any, sl: slice, blk: Any) -> Any:
    """``H[sl, sl] += blk`` (symbolic, sparse)."""
    H[sl, sl] = H[sl, sl] + blk
    return H


def _build(key: ModelKey) -> Model:
    import casadi as ca

    t0 = time.perf_counter()
    d, n, m, E, K, F = key.dim, key.n, key.m, key.extra, key.k, key.planes
    ng, nq, S = key.n_grid, key.n_quad, key.slot
    layout: dict[str, tuple[int, ...]] = {
        "W0g": (ng, 4), "W1g": (ng, 4), "W2g": (ng, 4),
        "W0e": (E, n), "W1e": (E, n), "W2e": (E, n),
        "G1": (nq, 4), "wq": (nq,), "Q": (n, n),
        "SLg": (ng * K, S), "SLe": (E * K, S),
        "scalars": (len(SCALARS),),
    }  # fmt: skip
    params: dict[str, tuple[slice, tuple[int, ...]]] = {}
    offset = 0
    for name, shape in layout.items():
        size = int(np.prod(shape))
        params[name] = (slice(offset, offset + size), shape)
        offset += size
    p = ca.SX.sym("p", offset)

    def mat(name: str) -> Any:
        sl, shape = params[name]
        v = p[sl]
        if len(shape) == 1:
            return v
        # row-major numpy layout -> casadi (column-major reshape of the transpose)
        return ca.reshape(v, shape[1], shape[0]).T

    x = ca.SX.sym("x", n * d)
    P = ca.reshape(x, d, n).T  # (n, d), row i = control point i
    W0g, W1g, W2g = mat("W0g"), mat("W1g"), mat("W2g")
    W0e, W1e, W2e = mat("W0e"), mat("W1e"), mat("W2e")
    G1, wq, Q = mat("G1"), mat("wq"), mat("Q")
    SLg, SLe = mat("SLg"), mat("SLe")
    sc = mat("scalars")
    beta, tan2, invk2, cos_turn, w_len, w_legs, w_smooth = (sc[i] for i in range(len(SCALARS)))

    def slot_value(xk: Any, row: Any) -> Any:
        xk = ca.reshape(xk, d, 1)
        row = ca.reshape(row, S, 1)
        c, w, r, off = row[0:d], row[d : 2 * d], row[2 * d], row[2 * d + 1]
        eps = 1e-9
        ball = ca.sqrt(ca.sum1(w * (xk - c) ** 2) + eps**2) - eps - r
        terms = [ball]
        for f in range(F):
            base = 2 * d + 2 + f * (d + 1)
            terms.append(ca.dot(row[base : base + d], xk) - row[base + d])
        tv = ca.vertcat(*terms)
        mx = ca.mmax(tv)
        return mx + ca.log(ca.sum1(ca.exp(beta * (tv - mx)))) / beta - off

    # Per constraint point i: features z_i = (c, c', c'') at s_i (3d symbols), linear in
    # the controls of its support, z_i = M_i P[j0 : j0 + nc] (M_i = [W0; W1; W2] (x) I_d).
    # Every point constraint is written in z_i; its gradient and Hessian are taken w.r.t. z_i
    # (3d variables, a small graph) and chained through M_i (exact: z is linear in x).
    npts = ng + E
    support: list[tuple[int, int]] = []  # (first control, count)
    wrows: list[tuple[Any, Any, Any]] = []
    for i in range(ng):
        j = min(i // m, n - 4)
        support.append((j, 4))
        wrows.append((W0g[i, :], W1g[i, :], W2g[i, :]))
    for e in range(E):
        support.append((0, n))
        wrows.append((W0e[e, :], W1e[e, :], W2e[e, :]))
    eye = ca.DM.eye(d)
    zs, zexpr, mats = [], [], []
    for i in range(npts):
        j0, nc = support[i]
        Mi = ca.vertcat(*(ca.kron(ca.reshape(w, 1, nc), eye) for w in wrows[i]))  # (3d, nc d)
        z = ca.SX.sym(f"z{i}", 3 * d)
        zs.append(z)
        mats.append(Mi)
        zexpr.append(Mi @ x[j0 * d : (j0 + nc) * d])

    clr, clr_pt = [], []  # expressions in z, and their point
    for i in range(npts):
        rows = SLg if i < ng else SLe
        base = i * K if i < ng else (i - ng) * K
        for k in range(K):
            clr.append(slot_value(zs[i][0:d], rows[base + k, :]))
            clr_pt.append(i)
    pitch, pitch_pt = [], []
    if d == 3:
        for i in range(npts):
            v = zs[i][d : 2 * d]
            pitch.append(tan2 * (v[0] ** 2 + v[1] ** 2) - v[2] ** 2)
            pitch_pt.append(i)
    curv, curv_pt = [], []
    for i in range(npts):
        v, a = zs[i][d : 2 * d], zs[i][2 * d : 3 * d]
        if d == 3:
            cr2 = ca.sumsqr(ca.cross(v, a))
        else:
            cr2 = (v[0] * a[1] - v[1] * a[0]) ** 2
        curv.append(1.0 - invk2 * cr2 / (ca.sumsqr(v) ** 3 + 1e-12))
        curv_pt.append(i)
    turn = []
    eps_leg = 1e-12
    for i in range(n - 2):
        a = P[i + 1, :] - P[i, :]
        b = P[i + 2, :] - P[i + 1, :]
        na = ca.sqrt(ca.sumsqr(a) + eps_leg)
        nb = ca.sqrt(ca.sumsqr(b) + eps_leg)
        turn.append(ca.dot(a, b) / (na * nb) - cos_turn)

    # objective: length by quadrature on features v_q = G1[q] P[j : j + 4], the quadratic
    # terms directly (Q used on its band |i - j| <= 3 only: Q is banded, and a structurally
    # dense Q would make the Hessian dense)
    nxv = n * d
    vq_syms, vq_expr, vq_mats, vq_first = [], [], [], []
    length_terms = []
    for q in range(nq):
        j = q // N_GAUSS
        Mq = ca.kron(ca.reshape(G1[q, :], 1, 4), eye)
        vs = ca.SX.sym(f"v{q}", d)
        vq_syms.append(vs)
        vq_mats.append(Mq)
        vq_first.append(j)
        vq_expr.append(Mq @ x[j * d : (j + 4) * d])
        length_terms.append(wq[q] * ca.sqrt(ca.sumsqr(vs) + 1e-12))
    legs = ca.sumsqr(P[1:, :] - P[:-1, :]) * (n - 1)
    smooth = 0
    for a_ in range(n):
        for b_ in range(max(0, a_ - 3), min(n, a_ + 4)):
            smooth = smooth + Q[a_, b_] * ca.dot(P[a_, :], P[b_, :])
    quad = w_legs * legs + w_smooth * smooth

    blocks: dict[str, slice] = {}
    groups = [
        ("clearance", clr, clr_pt),
        ("max_pitch_deg", pitch, pitch_pt),
        ("max_curvature", curv, curv_pt),
        ("max_turn_deg", turn, None),
    ]
    g_list: list[Any] = []
    owner: list[int] = []  # point of each row (-1: a row written in x)
    for name, items, pts in groups:
        if items:
            blocks[name] = slice(len(g_list), len(g_list) + len(items))
            g_list.extend(items)
            owner.extend(pts if pts is not None else [-1] * len(items))
    n_g = len(g_list)
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", n_g)

    # Jacobian rows and the Lagrangian's Hessian, chained through the features
    jac_rows = []
    for e_, i in zip(g_list, owner, strict=True):
        if i < 0:
            jac_rows.append(ca.jacobian(e_, x))
            continue
        j0, nc = support[i]
        gz = ca.gradient(e_, zs[i]).T @ mats[i]  # (1, nc d)
        jac_rows.append(ca.horzcat(ca.SX(1, j0 * d), gz, ca.SX(1, nxv - (j0 + nc) * d)))
    J = ca.vertcat(*jac_rows)
    per_point: list[Any] = [0] * npts
    for r_, i in enumerate(owner):
        if i >= 0:
            per_point[i] = per_point[i] + lam_g[r_] * g_list[r_]
    H = ca.SX(nxv, nxv)
    for i in range(npts):
        if isinstance(per_point[i], int):
            continue
        j0, nc = support[i]
        Hz = ca.hessian(per_point[i], zs[i])[0]
        blk = mats[i].T @ Hz @ mats[i]
        sl_ = slice(j0 * d, (j0 + nc) * d)
        H = _add_block(ca, H, sl_, blk)
    for q in range(nq):
        j = vq_first[q]
        Hv = ca.hessian(lam_f * w_len * length_terms[q], vq_syms[q])[0]
        sl_ = slice(j * d, (j + 4) * d)
        H = _add_block(ca, H, sl_, vq_mats[q].T @ Hv @ vq_mats[q])
    turn_rows = [r_ for r_, i in enumerate(owner) if i < 0]
    lag_x = lam_f * quad + sum((lam_g[r_] * g_list[r_] for r_ in turn_rows), ca.SX(0))
    H = H + ca.hessian(lag_x, x)[0]

    # substitute the features
    zsym = ca.vertcat(*zs, *vq_syms)
    zval = ca.vertcat(*zexpr, *vq_expr)
    length = sum(length_terms, ca.SX(0))
    f_z = w_len * length + quad
    g_z = ca.vertcat(*g_list)
    f, g, J, Hs = ca.substitute([f_z, g_z, J, H], [zsym], [zval])
    Hs = ca.triu(Hs)
    nlp = {"x": x, "p": p, "f": f, "g": g}
    opts = {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": int(key.max_iter),
        "ipopt.tol": float(key.tol),
        "ipopt.constr_viol_tol": float(key.constr_tol),
        "ipopt.acceptable_tol": float(key.tol) * 100.0,
        "ipopt.acceptable_constr_viol_tol": float(key.constr_tol),
        "ipopt.mu_strategy": "adaptive",
        # warm starts: the refinement rounds restart from the last iterate and its
        # multipliers (zeros on the first solve), with a small barrier parameter so that
        # the barrier does not push a nearly optimal iterate back into the interior
        "ipopt.warm_start_init_point": "yes",
        "ipopt.mu_init": 1e-3,
        "ipopt.warm_start_bound_push": 1e-6,
        "ipopt.warm_start_mult_bound_push": 1e-6,
        "ipopt.warm_start_slack_bound_push": 1e-6,
        "error_on_fail": False,
    }
    opts.update({f"ipopt.{k}": v for k, v in key.ipopt})

    jac_fun = ca.Function("trajopt_casadi_jac_g", [x, p], [g, J], ["x", "p"], ["g", "jac_g_x"])
    hess_fun = ca.Function(
        "trajopt_casadi_hess_l", [x, p, lam_f, lam_g], [Hs],
        ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"],
    )  # fmt: skip
    opts["jac_g"] = jac_fun
    opts["hess_lag"] = hess_fun
    solver = ca.nlpsol("trajopt_casadi", "ipopt", nlp, opts)
    g_fun = ca.Function("trajopt_casadi_g", [x, p], [g])
    f_fun = ca.Function("trajopt_casadi_f", [x, p], [f])
    return Model(
        key=key,
        solver=solver,
        params=params,
        n_params=offset,
        blocks=blocks,
        n_g=n_g,
        g_fun=g_fun,
        f_fun=f_fun,
        jac_fun=jac_fun,
        hess_fun=hess_fun,
        build_s=time.perf_counter() - t0,
    )
