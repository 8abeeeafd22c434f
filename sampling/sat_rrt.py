"""SAT-RRT (paper 001, §2.1-2.2): bidirectional RRT with APF-guided sampling.

Registered name: ``sat-rrt``.  It is the B-RRT loop of
:mod:`sampling.bidirectional` (two trees ``T_s``, ``T_g`` swapping roles, the
same space-time handling of moving obstacles, the same statistics) with the
active tree's extension replaced by the APF-guided step of §2.1 and the
collision-driven gain amplification of §2.2.  The force kernels are in
:mod:`sampling.apf`; the loop is :func:`sampling.bidirectional.apf_extend`.

APF force (§2.1)
----------------
At the expansion node ``p = p_current``, at its time stamp (so moving
obstacles are where they would be):

.. math::

    F_{total} = F_{att} + F_{rep}, \\qquad F_{att} = k_{att}(p_G - p),

    F_{rep,i} = k_{rep,i}\\Bigl(\\frac1{d_i} - \\frac1{d_0}\\Bigr)\\frac1{d_i^2}\\nabla d_i
    \\quad (d_i \\le d_0),

normalised as described in :mod:`sampling.apf`: conic-quadratic attraction
and the repulsion scaled by ``d_0^3``.  The paper's raw formula grows the
attraction with the distance to the goal while the repulsion stays bounded,
so its balance would depend on where the goal is and on the units; only
``F / |F|`` is used, so only ``k_rep / k_att`` matters, which is what the
paper fixes.  The attractor ``p_G`` is the goal for ``T_s``; for ``T_g`` it
is the newest node of ``T_s`` (``goal_attractor="newest"``, default: the
trees are pulled towards each other's frontier, as in B-RRT's second
extension) or the start (``"start"``).  ``d_i`` is the Euclidean distance
from the vehicle centre to the surface of obstacle ``i`` (the paper's
``d(p, O_i)``), ``nabla d_i`` its unit gradient (exact kernels).

Influence distance ``d_0 = R + 0.3 v_max`` (§2.1): ``R = scene.inflation``
(vehicle radius + margin, the radius of the collision checker: the
repulsion acts while the *clearance* of the vehicle sphere is below
``0.3 v_max``); ``v_max`` = the ``v_max`` parameter, else
``vehicle.max_speed``; with neither, the formula has no speed and we use
``d_0 = R + delta / 2`` (half a step).  Half, not a whole step: in clutter
a ball of one step's radius holds many obstacles, whose summed far-field
repulsion deflects the APF steps and costs a query over many grid cells.
Measured on the generated 100 m cubes of ``trajopt bench vs-ompl``'s scale
figure (100 seeds, median time to first solution / iterations): 20 boxes
0.235 ms / 76 with ``R + delta``, 0.217 ms / 68 with ``R + delta / 2``;
2,000 boxes 2.57 ms / 255 against 0.80 ms / 116 (``R + 0.35 delta`` and
``R + 0.7 delta`` were in between).  Every built-in scene gives a
``max_speed``, so the paper's formula applies there.

Density-adaptive gain: ``rho(p)`` = the number of obstacles whose surface is
within ``d_0`` of ``p`` (obstacles per influence ball).  ``k_rep =
k_rep_sparse k_att`` (paper: 0.5) when ``rho < rho_threshold`` (default 2:
one obstacle nearby is "sparse", a gap between two or more is "dense"),
else ``k_rep_dense k_att`` (paper: 0.8).

Sampling direction and new node (§2.1)
--------------------------------------
The paper combines the directions as

.. math::

    d_{sample} = \\alpha\\, d_{random} + (1-\\alpha) \\frac{F_{total}}{\\|F_{total}\\|},
    \\qquad p_{sample} = p_{current} + \\delta\\, d_{sample},

and claims that a small ``alpha`` (e.g. 0.1) keeps probabilistic
completeness.  **Taken as a vector sum this is wrong**: with unit
``d_random`` every ``d_sample`` lies in the cone of half-angle
``asin(alpha / (1 - alpha))`` around ``F / |F|`` (6.4 degrees for
``alpha = 0.1``; all directions only for ``alpha >= 0.5``), so a node whose
cone is blocked can never grow, and when that node is the start the start
tree never grows at all.  Measured with the literal sum (``combine="sum"``,
``alpha = 0.1``, ``expand_from="nearest"``, ``fallback=False``; 20 seeds,
at most 20 000 iterations each): ``paper000-env1`` 0/20,
``paper001-2d-complex`` 0/20, ``paper001-2d-simple`` 5/20,
``paper001-3d-corridor`` 1/20 (``paper001-3d-simple`` 20/20); the defaults
solve 20/20 on each.  We therefore read the weights as a **mixture**
(``combine="mixture"``, default): with probability ``alpha`` the iteration
is a plain RRT step (``x = steer(nearest(T_a, q), q)``, ``q`` uniform),
otherwise the APF step ``p_current + delta F/|F|`` (clipped into the
sampling box; every edge one step long).  The *expected* direction is the
paper's weighted combination, and **probabilistic completeness** holds
for every ``alpha > 0``: the random steps alone are a (thinned)
bidirectional RRT, which is probabilistically complete, and the APF steps
only add nodes.  ``alpha = 0`` (pure gradient descent, which stalls in APF
local minima) is rejected; ``alpha = 1`` is exactly B-RRT.  The literal sum
stays available as ``combine="sum"`` (``p_sample`` then normalised to one
step as well).

``p_current`` is the newest node of ``T_a`` (``expand_from="newest"``,
default: the frontier the tree is expanding, so the APF steps form descent
chains and few nodes are grown) or the node nearest to ``q``
(``"nearest"``).  A blocked APF step amplifies the obstacle it hit (below)
and, with ``fallback=True`` (default), the iteration takes the random step
instead, so APF local minima do not cost iterations.

The paper gives no values for these choices.  On ``paper001-3d-corridor``,
where they matter, the variants are within the seed-to-seed spread of each
other (median nodes at the first solution over seed blocks 0-29, 30-59,
60-89, 1 s, all solved): the defaults 884 / 799 / 966; ``alpha = 0.1`` (the
paper's example) 1016 / 974 / 1044; ``fallback=False`` 690 / 843 / 1137;
``connect=True`` 776 / 1083 / 1064.  Only ``expand_from="nearest"`` is
clearly worse (1646 / 2865 / 1702).  On the other paper 001 scenes the
variants differ little.  The scripts are in ``docs/planners.md``.

Amplification (§2.2)
--------------------
The obstacle that blocked an APF step is the one the edge's swept-sphere
test finds blocking it, walking the edge from its start
(:func:`sampling.apf.blocking_obstacle_nb`: the same single test that
rejects the step, so a blocked step costs no second query; none when the
edge leaves the bounds or the altitude band).  Its gain is amplified,
``k_rep,i <- lambda k_rep,i`` (``lambda_amp > 1``), up to ``amp_cap`` times
the base gain.  "Temporarily": the extra gain decays back to the base gain
by the factor ``amp_decay`` per iteration (:mod:`sampling.apf`).

Volume-aware collision (§2.2)
-----------------------------
The vehicle is a sphere of radius ``R``; every state and edge is checked by
the exact swept-sphere kernels of :mod:`trajopt.world.kernels` against
every obstacle kind.  For polytopes this decides exactly what a SAT with a
*complete* axis set decides (collision iff the distance from the sphere
centre to the polytope is below ``R``; see :mod:`trajopt.world.sat`).  The
paper's axis set (face normals, centre-to-centre axis, edge x that axis) is
not complete for a sphere: near edges and vertices it reports collisions
where there are none.

Pitch limit (§1.1)
------------------
Paper 001 bounds the pitch ``gamma`` of every leg, ``tan(gamma) = |dz| /
|dxy| < tan(gamma_max)``, at extension.  With ``pitch_limit=True``
(default) and a 3D scene whose vehicle has ``max_pitch_deg``, every new
edge (APF step, random step, the other tree's answer) and every joining
segment steeper than the limit is **rejected** like a blocked one (a
rejected APF step falls back to the random step; no amplification: no
obstacle blocked it).  Rejection rather than projecting the sample into the
pitch cone around the parent: it keeps the sampling distribution and the
single-step edges of B-RRT, and the limit is an edge test as cheap as a
comparison.  The whole raw path is then within the limit (the roots'
direct join too), and :func:`sampling.prune` with ``max_pitch_deg`` keeps
it so.  The limit is inclusive (``<=``); ``pitch_limit=False`` is the
pitch-blind planner.

The other tree answers (``T_b`` towards ``T_a``'s newest node) with B-RRT's
single step (``connect=False``, default, as in the paper) or with CONNECT.
Moving obstacles, budget, determinism and statistics: as in
:mod:`sampling.bidirectional`; ``extra`` adds ``apf_evaluations``,
``amplifications``, ``fallback_steps`` and ``d0``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from sampling.api import PlannerOutput, Problem
from sampling.bidirectional import COMMON_PARAMS, MODE_SAT, BidirConfig, reusable_run
from sampling.registry import Param, register_planner
from sampling.rrt import default_step

__all__ = ["influence_distance", "plan_sat_rrt", "sat_config"]


def influence_distance(problem: Problem, step: float, v_max: float | None = None) -> float:
    """``d_0 = R + 0.3 v_max`` (m), paper 001 §2.1.

    Parameters
    ----------
    problem : Problem
    step : float
        The length (m) added to ``R`` when no speed is known;
        :func:`sat_config` passes half the edge length delta.
    v_max : float or None
        Overrides ``scene.vehicle.max_speed`` (m/s).

    Returns
    -------
    float
        ``R + 0.3 v_max`` with ``R = scene.inflation``; ``R + step`` when
        neither ``v_max`` nor ``vehicle.max_speed`` is given.
    """
    r = float(problem.scene.inflation)
    v = v_max if v_max is not None else problem.scene.vehicle.max_speed
    if v is None:
        return r + float(step)
    return r + 0.3 * float(v)


SAT_PARAMS = (
    *COMMON_PARAMS,
    Param(
        "alpha",
        0.3,
        "1",
        lo=0.0,
        hi=1.0,
        lo_open=True,
        doc="alpha: probability of a random step (weight of d_random); > 0 for completeness",
    ),
    Param("k_rep_sparse", 0.5, "1", lo=0.0, doc="k_rep / k_att where rho < rho_threshold"),
    Param("k_rep_dense", 0.8, "1", lo=0.0, doc="k_rep / k_att where rho >= rho_threshold"),
    Param(
        "rho_threshold",
        2.0,
        "1",
        lo=0.0,
        lo_open=True,
        doc="rho_threshold: obstacles within d0 of p from which the area is dense",
    ),
    Param(
        "lambda_amp",
        2.0,
        "1",
        lo=1.0,
        lo_open=True,
        doc="lambda: gain factor for an obstacle that blocked an APF step",
    ),
    Param("amp_cap", 8.0, "1", lo=1.0, doc="largest amplification of a gain"),
    Param(
        "amp_decay",
        0.95,
        "1",
        lo=0.0,
        hi=1.0,
        lo_open=True,
        doc="per-iteration decay of the extra gain back to the base gain",
    ),
    Param(
        "v_max",
        None,
        "m/s",
        lo=0.0,
        lo_open=True,
        doc="v_max of d0 = R + 0.3 v_max; default vehicle.max_speed (neither: d0 = R + step/2)",
    ),
    Param(
        "goal_attractor",
        "newest",
        "",
        choices=("newest", "start"),
        doc="attractor of the goal tree: the start tree's newest node, or the start",
    ),
    Param(
        "expand_from",
        "newest",
        "",
        choices=("newest", "nearest"),
        doc="p_current of an APF step: the tree's newest node, or the node nearest to q",
    ),
    Param(
        "combine",
        "mixture",
        "",
        choices=("mixture", "sum"),
        doc="random step w.p. alpha else APF step, or the paper's literal vector sum",
    ),
    Param("fallback", True, "", doc="a blocked APF step is replaced by the random step"),
    Param("connect", False, "", doc="the other tree answers by CONNECT instead of one step"),
    Param(
        "pitch_limit",
        True,
        "",
        doc="reject edges steeper than vehicle.max_pitch_deg (paper 001 §1.1; 3D, if set)",
    ),
)


@register_planner(
    "sat-rrt",
    params=SAT_PARAMS,
    summary="SAT-RRT (paper 001): APF-guided bidirectional RRT, exact volume checks",
)
def plan_sat_rrt(
    problem: Problem, rng: np.random.Generator, budget: float, stop: str, params: dict[str, Any]
) -> PlannerOutput:
    """SAT-RRT, paper 001 §2.1-2.2 (see the module docstring).

    Parameters
    ----------
    problem : Problem
    rng : numpy.random.Generator
    budget : float
        Seconds, from the start of the call (a first call's JIT compilation excluded).
    stop : {"first", "budget"}
        Ignored: the first connection is returned.
    params : dict
        Resolved :data:`SAT_PARAMS`.

    Returns
    -------
    PlannerOutput
    """
    t0 = time.perf_counter()  # the solve starts: looking up / building the run is charged
    return reusable_run(problem, "sat-rrt", params, sat_config).solve(rng, budget, t0)


def sat_config(problem: Problem, params: dict[str, Any]) -> BidirConfig:
    """The :class:`~sampling.bidirectional.BidirConfig` of SAT-RRT for resolved ``params``."""
    step = float(params["step"]) if params["step"] is not None else default_step(problem)
    sat = {
        "alpha": params["alpha"],
        "d0": influence_distance(problem, 0.5 * step, params["v_max"]),
        "kappa_sparse": params["k_rep_sparse"],
        "kappa_dense": params["k_rep_dense"],
        "rho_threshold": params["rho_threshold"],
        "lam": params["lambda_amp"],
        "cap": params["amp_cap"],
        "gamma": params["amp_decay"],
        "attract_newest": params["goal_attractor"] == "newest",
        "from_newest": params["expand_from"] == "newest",
        "mixture": params["combine"] == "mixture",
        "fallback": params["fallback"],
    }
    return BidirConfig(
        MODE_SAT,
        bool(params["connect"]),
        step,
        params["max_nodes"],
        params["max_iterations"],
        sat=sat,
        max_pitch_deg=problem.scene.vehicle.max_pitch_deg if params["pitch_limit"] else None,
    )
