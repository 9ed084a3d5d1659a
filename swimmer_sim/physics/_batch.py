"""One batch from a model, a gait and extra arrays: every parameter broadcast, then flattened.

The compiled kernels take one swimmer at a time from flat arrays; this is the single place
where the (broadcastable) parameters of :class:`~.inchworm.Inchworm`, its drag law and
:class:`~.gait.ReciprocalGait` become those arrays.
"""

from __future__ import annotations

import math

import numpy as np

from .gait import ReciprocalGait
from .inchworm import Inchworm

__all__ = ["flatten_batch"]


def flatten_batch(model: Inchworm, gait: ReciprocalGait | None, *extra):
    """Broadcast a model, a gait and extra arrays to one batch; flat arrays per quantity.

    Returns ``(shape, dp, flat)``: the broadcast shape, the drag parameters (n x 5) and one
    flat array of n values per quantity, each a new writable C-contiguous float64 array.
    """
    params = model.drag.parameter_array()
    gait_arrays = ((gait.period, gait.amplitude, gait.contraction_ratio) if gait is not None
                   else (1.0, 1.0, 1.0))
    scalars = (model.m1, model.mass_ratio, model.mu1, model.drag_ratio, *gait_arrays, *extra)
    if params.ndim == 1 and all(np.ndim(a) == 0 for a in scalars):
        # one swimmer (a single call's common case: a tenth of the general path's cost)
        return (), np.array(params, dtype=float).reshape(1, 5), [np.array([float(a)])
                                                                   for a in scalars]
    shape = np.broadcast_shapes(params.shape[:-1], *[np.shape(a) for a in scalars])
    size = math.prod(shape)
    # Every array is a fresh, writable, C-contiguous float64 array: numba compiles a kernel
    # once per layout and writability of its arguments, and a read-only broadcast view would
    # cost a second compilation of the whole kernel chain (~15 s on a cold cache).
    # (0-d values the common case: np.full is several times cheaper than broadcast_to)
    flat = [np.full(size, float(a)) if np.ndim(a) == 0
            else np.array(np.broadcast_to(np.asarray(a, dtype=float), shape), order="C").reshape(-1)
            for a in scalars]
    dp = np.array(np.broadcast_to(params, (*shape, 5)), dtype=float, order="C").reshape(-1, 5)
    return shape, dp, flat
