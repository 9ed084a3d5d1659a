"""Validation of array-valued physical parameters."""

from __future__ import annotations

import numpy as np

__all__ = ["checked_array"]


def checked_array(name: str, value) -> np.ndarray:
    """``value`` as a float array, or a ValueError naming ``name`` unless finite and > 0."""
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return arr
