"""trajopt — an optimisation-centric trajectory toolkit for UAVs.

Public names are re-exported lazily (PEP 562) so that ``import trajopt`` and
``import sampling`` stay cheap and never pull in the back end.
"""

from __future__ import annotations

import importlib

# ``typing`` costs more to import than the rest of ``import trajopt, sampling``
# together: only type checkers (which treat the name ``TYPE_CHECKING`` as True)
# see the typing imports.
TYPE_CHECKING = False
if TYPE_CHECKING:  # pragma: no cover
    from typing import Any

__version__ = "0.1.0"

_EXPORTS: dict[str, str] = {
    "Scene": "trajopt.world.scene",
    "Vehicle": "trajopt.world.scene",
    "load_scene": "trajopt.world.scene",
    "scene_from_dict": "trajopt.world.scene",
    "CollisionChecker": "trajopt.world.collision",
    "Status": "trajopt.core.status",
    "TrajoptError": "trajopt.core.errors",
    "SceneError": "trajopt.core.errors",
    "InvalidParameterError": "trajopt.core.errors",
    "BackendUnavailableError": "trajopt.core.errors",
    "Path": "trajopt.core.path",
    "BSplineCurve": "trajopt.core.curve",
    "SampledTrajectory": "trajopt.core.trajectory",
    "certify": "trajopt.certificate",
    "smooth": "trajopt.smoothing.api",
    "SmoothResult": "trajopt.smoothing.result",
    "retime": "trajopt.timing.api",
    "TimedResult": "trajopt.timing.result",
    "Certificate": "trajopt.certificate",
    "fly_formation": "trajopt.formation.rollout",
    "FormationResult": "trajopt.formation.rollout",
}

__all__ = [
    "BSplineCurve",
    "BackendUnavailableError",
    "Certificate",
    "CollisionChecker",
    "FormationResult",
    "InvalidParameterError",
    "Path",
    "SampledTrajectory",
    "Scene",
    "SceneError",
    "SmoothResult",
    "Status",
    "TimedResult",
    "TrajoptError",
    "Vehicle",
    "__version__",
    "certify",
    "fly_formation",
    "load_scene",
    "retime",
    "scene_from_dict",
    "smooth",
]

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.certificate import Certificate, certify
    from trajopt.core.curve import BSplineCurve
    from trajopt.core.errors import (
        BackendUnavailableError,
        InvalidParameterError,
        SceneError,
        TrajoptError,
    )
    from trajopt.core.path import Path
    from trajopt.core.status import Status
    from trajopt.core.trajectory import SampledTrajectory
    from trajopt.formation.rollout import FormationResult, fly_formation
    from trajopt.smoothing.api import smooth
    from trajopt.smoothing.result import SmoothResult
    from trajopt.timing.api import retime
    from trajopt.timing.result import TimedResult
    from trajopt.world.collision import CollisionChecker
    from trajopt.world.scene import Scene, Vehicle, load_scene, scene_from_dict


def __getattr__(name: str) -> Any:
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'trajopt' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
