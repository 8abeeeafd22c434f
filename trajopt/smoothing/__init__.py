"""Smoothing back end: a pruned polyline in, a curve that keeps every limit for every s out.

``trajopt.smooth(path, scene, method=...)`` runs one of the registered
smoothers (:data:`SMOOTHERS`) and certifies its curve; see
:mod:`trajopt.smoothing.api`.  Each backend lives in its own module and is
imported only when used.
"""

from trajopt.smoothing.api import smooth
from trajopt.smoothing.problem import SmoothProblem
from trajopt.smoothing.registry import SMOOTHERS, SmootherSpec, available_smoothers, get_smoother
from trajopt.smoothing.result import BackendOutput, SmoothResult

__all__ = [
    "SMOOTHERS",
    "BackendOutput",
    "SmoothProblem",
    "SmoothResult",
    "SmootherSpec",
    "available_smoothers",
    "get_smoother",
    "smooth",
]
