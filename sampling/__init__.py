"""Sampling front end: planners and pruning.

Depends only on :mod:`trajopt.world` and :mod:`trajopt.core`.
"""

from __future__ import annotations
