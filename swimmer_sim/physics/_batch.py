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
    """Broadcast a model, a gait and extra arrays to one batch; flat arrays per quantity."""
    params = model.drag.parameter_array()
    gait_arrays = ((gait.period, gait.amplitude, gait.contraction_ratio) if gait is not None
                   else (1.0, 1.0, 1.0))
    scalars = (model.m1, model.mass_ratio, model.mu1, model.drag_ratio, *gait_arrays, *extra)
    shape = np.broadcast_shapes(params.shape[:-1], *[np.shape(a) for a in scalars])
    size = math.prod(shape)
    # (0-d values the common case: np.full is several times cheaper than broadcast_to)
    flat = [np.full(size, float(a)) if np.ndim(a) == 0
            else np.broadcast_to(np.asarray(a, dtype=float), shape).ravel() for a in scalars]
    dp = np.broadcast_to(params, (*shape, 5)).reshape(-1, 5)
    return shape, dp, flat
