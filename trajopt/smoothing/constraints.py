"""Linear operators and linear inner bounds on cubic Bezier pieces, shared by the convex smoothers.

All operators act on the 4 control points ``P_0..P_3`` of one cubic piece in
its local parameter ``u in [0, 1]``:

- hodograph ``q_k = 3 (P_{k+1} - P_k)``, ``k = 0, 1, 2`` (:data:`D1`), so
  ``c'(u) = sum_k B_{k,2}(u) q_k``;
- second derivative ``w_k = 6 (P_{k+2} - 2 P_{k+1} + P_k)``, ``k = 0, 1`` (:data:`D2`);
- third derivative ``6 (P_3 - 3 P_2 + 3 P_1 - P_0)`` (:data:`D3`);
- exact Gram matrices ``G_p[j, k] = int_0^1 B_{j,p} B_{k,p} du =
  C(p, j) C(p, k) / (C(2p, j + k) (2p + 1))`` (:func:`bernstein_gram`), so that
  ``int_0^1 |c^{(r)}(u)|^2 du = sum_{jk} G_{3-r}[j, k] d_j . d_k``.

Inner polytopes of the ball (:func:`ball_directions`): unit directions
``m_l`` and a factor ``beta`` with ``{w : m_l . w <= beta rho for all l}``
inside the ball ``|w| <= rho`` -- the circumradius of ``{m_l . w <= 1}`` is
``1 / beta``.
"""

from __future__ import annotations

import itertools
from functools import lru_cache
from math import comb

import numpy as np

from trajopt.core.bspline_ops import derivative_matrix

__all__ = ["D1", "D2", "D3", "ball_directions", "bernstein_gram"]

#: A cubic Bezier piece is the B-spline over the knots (0, 0, 0, 0, 1, 1, 1, 1): its
#: derivative maps are :func:`trajopt.core.bspline_ops.derivative_matrix` of those knots.
_BEZIER3_KNOTS = np.array([0.0] * 4 + [1.0] * 4)
#: Hodograph control points of a cubic from its control points: (3, 4), ``3 (P_{k+1} - P_k)``.
D1 = np.asarray(derivative_matrix(_BEZIER3_KNOTS, 3, 1)[0])
#: Second-derivative control points: (2, 4), ``6 (P_{k+2} - 2 P_{k+1} + P_k)``.
D2 = np.asarray(derivative_matrix(_BEZIER3_KNOTS, 3, 2)[0])
#: Third derivative (constant on the piece): (1, 4), ``6 (P_3 - 3 P_2 + 3 P_1 - P_0)``.
D3 = np.asarray(derivative_matrix(_BEZIER3_KNOTS, 3, 3)[0])
for _m in (D1, D2, D3):
    _m.setflags(write=False)


@lru_cache(maxsize=8)
def bernstein_gram(degree: int) -> np.ndarray:
    """``G[j, k] = int_0^1 B_{j,p}(u) B_{k,p}(u) du`` for ``p = degree``, shape (p + 1, p + 1)."""
    p = degree
    g = np.empty((p + 1, p + 1))
    for j in range(p + 1):
        for k in range(p + 1):
            g[j, k] = comb(p, j) * comb(p, k) / (comb(2 * p, j + k) * (2 * p + 1))
    g.setflags(write=False)
    return g


@lru_cache(maxsize=4)
def ball_directions(dim: int) -> tuple[np.ndarray, float]:
    """Directions ``m_l`` (L, d) and ``beta`` such that ``m_l . w <= beta rho`` implies ``|w| <= rho``.

    2D: 8 directions, ``beta = cos(pi / 8)`` (a regular octagon's inradius
    over its circumradius).  3D: the 26 directions of the cube's faces,
    edges and corners; ``beta`` is the inverse of the largest ``|w|`` over the
    vertices of ``{m_l . w <= 1}`` (every triple of planes), computed once.
    """
    if dim == 2:
        ang = np.arange(8) * np.pi / 4.0
        m = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        return m, float(np.cos(np.pi / 8.0))
    dirs = [np.array(v, float) for v in itertools.product((-1, 0, 1), repeat=3) if any(v)]
    m = np.array([v / np.linalg.norm(v) for v in dirs])
    best = 0.0
    for i, j, k in itertools.combinations(range(len(m)), 3):
        mat = m[[i, j, k]]
        if abs(np.linalg.det(mat)) < 1e-9:
            continue
        x = np.linalg.solve(mat, np.ones(3))
        if np.all(m @ x <= 1.0 + 1e-9):
            best = max(best, float(np.linalg.norm(x)))
    # 1e-9 safety on the vertex enumeration's rounding
    return m, (1.0 - 1e-9) / best
