"""Formation flight: followers around the leader, an APF-guided QP per step (paper 000, 3).

Public entry point: :func:`fly_formation` (also ``trajopt.fly_formation``).
Modules: :mod:`~trajopt.formation.forces` (ideal points and the forces
F_k, F_c, F_p), :mod:`~trajopt.formation.qp` (a fixed-structure QP, osqp kept
warm or any qpsolvers solver), :mod:`~trajopt.formation.step` (one
follower's step QP), :mod:`~trajopt.formation.rollout` (the flight and its
metrics), :mod:`~trajopt.formation.check` (follower certificates and
separation over time), :mod:`~trajopt.formation.leader` (a stop-gap leader
from a polyline).

A back-end package: it never imports ``sampling``, the pipeline, the CLI or
the benchmarks; obstacle distances come from :mod:`trajopt.world`.
"""

from __future__ import annotations

from trajopt.formation.forces import ApfParams, attraction, coupling, ideal_points, repulsion
from trajopt.formation.rollout import (
    FollowerTrack,
    FormationOptions,
    FormationResult,
    apf_velocity,
    fly_formation,
)

__all__ = [
    "ApfParams",
    "FollowerTrack",
    "FormationOptions",
    "FormationResult",
    "apf_velocity",
    "attraction",
    "coupling",
    "fly_formation",
    "ideal_points",
    "repulsion",
]
