"""Compiled artificial-potential-field (APF) kernels of SAT-RRT (paper 001, §2.1-2.2).

Everything here is ``numba.njit`` code inlined into the compiled growth loop
(:func:`sampling.bidirectional.apf_extend`, see :mod:`sampling.tree` on
inlining); nothing is meant to be called per point from Python.

Force (paper 001, §2.1)
-----------------------
The paper's total force at the expansion node ``p`` is

.. math::

    F_{total} = F_{att} + F_{rep},\\qquad F_{att} = k_{att}(p_G - p),

    F_{rep,i} = k_{rep,i}\\Bigl(\\frac{1}{d_i} - \\frac{1}{d_0}\\Bigr)\\frac{1}{d_i^2}\\,\\nabla d_i
    \\quad (d_i \\le d_0),\\qquad 0 \\text{ otherwise},

with ``d_i = d(p, O_i)`` the Euclidean distance from ``p`` to obstacle ``i``
and ``d_0`` the influence distance.  Only the direction ``F / |F|`` is ever
used (the sampling direction of §2.1), so only the *ratio* of the gains
matters -- which is what the paper fixes (``k_rep = 0.5 k_att`` or
``0.8 k_att``).  The paper's formula, however, mixes scales: the attraction
grows linearly with the distance to the goal (metres) while the repulsion is
bounded by the geometry near the obstacle (m^-3), so with the raw formula the
repulsion would vanish for a far goal and dominate for a near one, and the
behaviour would change with the units of the scene.  We therefore use the
same shapes, made dimensionless with the one length scale of the field,
``d_0``:

.. math::

    \\frac{F}{k_{att} d_0} = \\frac{p_G - p}{\\max(|p_G - p|,\\, d_0)}
    + \\sum_{i:\\,d_i \\le d_0} \\kappa_i \\Bigl(\\frac{d_0}{d_i} - 1\\Bigr)
      \\Bigl(\\frac{d_0}{d_i}\\Bigr)^2 \\nabla d_i,
    \\qquad \\kappa_i = k_{rep,i} / k_{att}.

The attraction is the classical conic-quadratic potential (quadratic -- the
paper's ``k_att (p_G - p)`` -- within ``d_0`` of the attractor, conic with unit
magnitude beyond it; Choset et al., *Principles of Robot Motion*, 2005, §4.1);
the repulsion is exactly the paper's term with ``k_rep`` read in units of
``k_att d_0^4`` (so ``kappa = 0.5`` means: at ``d = d_0 / 2`` the repulsion is
twice the far attraction; at ``d = 0.59 d_0`` they balance).  Distances are
floored at ``1e-3 d_0`` so the force stays finite.

Density-adaptive gain
---------------------
The local obstacle density ``rho(p)`` is the number of obstacles whose surface
lies within the influence distance ``d_0`` of ``p`` (i.e. obstacles per
influence ball).  ``kappa = kappa_sparse`` (paper: 0.5) when
``rho < rho_threshold`` and ``kappa_dense`` (paper: 0.8) otherwise.

Amplification
-------------
When an extension collides with obstacle ``i`` its gain is multiplied,
``k_rep,i <- lambda k_rep,i`` (§2.2), up to a cap.  The paper says
"temporarily"; we let the extra gain decay geometrically back to 1 with the
iteration count: the multiplier at iteration ``k`` is
``1 + (m_i - 1) gamma^(k - k_i)`` where ``m_i`` was stored at iteration
``k_i``.  The decay is applied lazily (only for the obstacles a query
touches), so the cost per iteration does not grow with the number of
obstacles.
"""

from __future__ import annotations

import math

import numpy as np

from sampling.tree import _inline, stack_vec
from trajopt.world.kernels import _segment_core as _kernel_segment_core
from trajopt.world.kernels import obstacles_near_nb

#: Distances are floored at this fraction of d0 so the repulsion stays finite.
D_FLOOR = 1e-3


@_inline
def blocking_obstacle_nb(data: tuple, a: np.ndarray, b: np.ndarray, t0: float, t1: float) -> int:
    """The swept-sphere test of ``a -> b`` that also names what blocks it.

    The same exact test as :func:`trajopt.world.kernels.segment_free_nb`, in
    one pass (it is that kernel's core): ``NO_HIT`` (-2) when the segment is
    free, ``BOUNDS_HIT`` (-1) when it leaves the bounds or the altitude band,
    else the index of an obstacle the swept sphere enters -- the first one the
    test meets while walking the segment from ``a`` (the grid pieces along
    the segment's major axis, in order), which for an edge of one step is in
    practice the first along it.  SAT-RRT amplifies that obstacle (§2.2).
    :func:`trajopt.world.kernels.first_hit_nb` would name the first one
    exactly, but refines the entry point of every hit obstacle by bisection:
    ~10 us per blocked edge in ``paper001-3d-simple``, 13 times this test.
    """
    d = min(a.shape[0], 3)
    _s, idx = _kernel_segment_core(
        data, a, b, t0, t1, None, None, stack_vec(d), stack_vec(d), stack_vec(d), stack_vec(d)
    )
    return idx


@_inline
def amp_value_nb(amp: np.ndarray, amp_iter: np.ndarray, i: int, gamma: float, it: int) -> float:
    """Current amplification multiplier of obstacle ``i`` (>= 1).

    Parameters
    ----------
    amp : float64 (n_obs,)
        Multiplier stored at iteration ``amp_iter[i]``.
    amp_iter : int64 (n_obs,)
        Iteration at which ``amp[i]`` was stored.
    i : int
    gamma : float
        Per-iteration decay of the extra gain, in (0, 1].
    it : int
        Current iteration.
    """
    m = amp[i]
    if m <= 1.0:
        return 1.0
    k = it - amp_iter[i]
    if k <= 0:
        return m
    return 1.0 + (m - 1.0) * gamma**k


@_inline
def amplify_nb(
    amp: np.ndarray, amp_iter: np.ndarray, i: int, lam: float, cap: float, gamma: float, it: int
) -> None:
    """Amplify obstacle ``i``: ``m_i <- min(lambda m_i, cap)`` at iteration ``it``."""
    m = amp_value_nb(amp, amp_iter, i, gamma, it) * lam
    amp[i] = m if m < cap else cap
    amp_iter[i] = it


@_inline
def apf_direction_nb(
    data: tuple,
    p: np.ndarray,
    t: float,
    target: np.ndarray,
    d0: float,
    kappa_sparse: float,
    kappa_dense: float,
    rho_threshold: float,
    amp: np.ndarray,
    amp_iter: np.ndarray,
    gamma: float,
    it: int,
    idx_buf: np.ndarray,
    dist_buf: np.ndarray,
    grad_buf: np.ndarray,
    out: np.ndarray,
) -> int:
    """Unit direction of the total APF force at ``p`` (see the module docstring).

    Parameters
    ----------
    data : tuple
        ``checker.data`` (passed through to the collision kernels).
    p : float64 (d,)
        Expansion node ``p_current`` (m).
    t : float
        Time (s) at which the obstacles are taken (their arrival time).
    target : float64 (d,)
        Attractor ``p_G`` (m).
    d0 : float
        Influence distance ``d_0`` (m), > 0.
    kappa_sparse, kappa_dense : float
        ``k_rep / k_att`` below and at/above ``rho_threshold``.
    rho_threshold : float
        Density threshold (obstacles within ``d0``).
    amp, amp_iter, gamma, it :
        Amplification state, see :func:`amp_value_nb`.
    idx_buf : int64 (m,), dist_buf : float64 (m,), grad_buf : float64 (m, d)
        Scratch for :func:`obstacles_near_nb`; at most ``m`` obstacles count.
    out : float64 (d,)
        Receives ``F / |F|``, or zeros when ``|F|`` vanishes.

    Returns
    -------
    int
        The local density ``rho`` (number of obstacles within ``d0``).
    """
    dim = min(p.shape[0], 3)
    r2 = 0.0
    for k in range(dim):
        out[k] = target[k] - p[k]
        r2 += out[k] * out[k]
    r = math.sqrt(r2)
    scale = 1.0 / (r if r > d0 else d0)
    for k in range(dim):
        out[k] *= scale
    n = obstacles_near_nb(data, p, t, d0, idx_buf, dist_buf, grad_buf)
    kappa = kappa_dense if n >= rho_threshold else kappa_sparse
    floor = D_FLOOR * d0
    for j in range(n):
        d = dist_buf[j]
        if d < floor:
            d = floor
        x = d0 / d
        mag = kappa * amp_value_nb(amp, amp_iter, idx_buf[j], gamma, it) * (x - 1.0) * x * x
        for k in range(dim):
            out[k] += mag * grad_buf[j, k]
    nrm = 0.0
    for k in range(dim):
        nrm += out[k] * out[k]
    nrm = math.sqrt(nrm)
    if nrm > 1e-12:
        for k in range(dim):
            out[k] /= nrm
    else:
        for k in range(dim):
            out[k] = 0.0
    return n
