"""Effective Reynolds number of an inchworm run.

The paper lowers the Reynolds number by lowering the mass at fixed gait and fluid. The number
reported here is the ratio of the inertial relaxation time of the COM equation to the gait
period,

    Re = tau / T,   tau = M / c_eff,   c_eff = mu1 eta'(U1) + mu2 eta'(U2),

with U1 = (m2/M) U and U2 = (m1/M) U the speeds of the two bodies relative to the COM when the
shape changes at its mean rate U = 2 A / T. For linear drag c_eff = mu1 + mu2 and tau is the
exact time constant of eq. (linear_com). Re -> 0 is the motility-map (zero-Re) limit; Re >> 1
means the COM barely responds within a cycle.
"""

from __future__ import annotations

import numpy as np

from .gait import ReciprocalGait
from .inchworm import Inchworm

__all__ = ["effective_reynolds", "effective_drag_slope"]


def effective_drag_slope(model: Inchworm, gait: ReciprocalGait):
    """c_eff in N s/m: the drag slope at the bodies' typical stroke speeds."""
    mean_shape_speed = 2.0 * gait.amplitude / gait.period
    slope1 = model.drag.slope(model.lever1 * mean_shape_speed)
    slope2 = model.drag.slope(model.lever2 * mean_shape_speed)
    return model.mu1 * slope1 + model.mu2 * slope2


def effective_reynolds(model: Inchworm, gait: ReciprocalGait):
    """Re = M / (c_eff T), dimensionless (see the module docstring)."""
    return np.asarray(model.total_mass / (effective_drag_slope(model, gait) * gait.period))
