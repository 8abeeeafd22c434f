"""Core types shared by every layer: errors, statuses and path containers.

This package is a leaf: it imports nothing else of :mod:`trajopt` and nothing
of :mod:`sampling`.
"""

from trajopt.core.errors import (
    BackendUnavailableError,
    InvalidParameterError,
    ResultFileError,
    SceneError,
    TrajoptError,
)
from trajopt.core.status import Status

__all__ = [
    "BackendUnavailableError",
    "InvalidParameterError",
    "ResultFileError",
    "SceneError",
    "Status",
    "TrajoptError",
]
