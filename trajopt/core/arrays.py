"""Small array helpers shared by the core types (imports only numpy)."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["readonly_copy"]


def readonly_copy(a: Any) -> np.ndarray:
    """A float64 copy of ``a`` that cannot be written to (the stored arrays of the core types).

    Parameters
    ----------
    a : array_like

    Returns
    -------
    numpy.ndarray
        A new array (never a view of ``a``), ``dtype=float``, ``flags.writeable`` False.
    """
    out = np.array(a, dtype=float, copy=True)
    out.setflags(write=False)
    return out
