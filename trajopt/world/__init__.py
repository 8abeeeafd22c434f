"""The shared leaf: scene model, obstacles, collision and distance kernels.

Imports only numpy (and, inside functions, scipy and numba) and
:mod:`trajopt.core`.  Names are re-exported lazily so that importing the
package does not compile or load numba.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, str] = {
    "Scene": "trajopt.world.scene",
    "Vehicle": "trajopt.world.scene",
    "Formation": "trajopt.world.scene",
    "load_scene": "trajopt.world.scene",
    "scene_from_dict": "trajopt.world.scene",
    "CollisionChecker": "trajopt.world.collision",
    "PackedObstacles": "trajopt.world.obstacles",
    "pack_obstacles": "trajopt.world.obstacles",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'trajopt.world' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
