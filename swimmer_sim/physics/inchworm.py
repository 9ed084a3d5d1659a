"""The two-mass inchworm (paper, sec. "A Minimal Scallop Model").

Bodies of mass m1, m2 = mass_ratio m1 at x1, x2 with drag coefficients mu1,
mu2 = drag_ratio mu1, pushed apart by the actuator force f (eq. dynamics):

    m1 x1'' =  f - mu1 eta(x1'),      m2 x2'' = -f - mu2 eta(x2').

With the shape r = x1 - x2 prescribed and the centre of mass x = (m1 x1 + m2 x2) / M,
M = m1 + m2, the bodies sit at x1 = x + (m2/M) r, x2 = x - (m1/M) r and the only free motion is
the COM (eq. dynamics_com):

    M x'' = -mu1 eta(x' + (m2/M) r') - mu2 eta(x' - (m1/M) r').

Positive x points from body 2 towards body 1.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ._validation import checked_array
from .drag import DragLaw

__all__ = ["Inchworm"]


@dataclass(frozen=True)
class Inchworm:
    """Parameters of the two-mass swimmer; any of them may be an array (a batch of swimmers).

    Parameters
    ----------
    drag : DragLaw
        The fluid's drag function eta (eq. odw or eq. carr).
    m1 : mass of body 1, kg (the paper sweeps m1 = 2^n kg).
    mass_ratio : m2 / m1 (paper: 10).
    mu1 : drag coefficient of body 1, N per unit eta (paper: 1).
    drag_ratio : mu2 / mu1 (paper: 1/10).
    """

    drag: DragLaw
    m1: np.ndarray | float = 2.0**-8
    mass_ratio: np.ndarray | float = 10.0
    mu1: np.ndarray | float = 1.0
    drag_ratio: np.ndarray | float = 0.1

    def __post_init__(self):
        if not isinstance(self.drag, DragLaw):
            raise TypeError(f"drag must be a DragLaw, got {type(self.drag).__name__}")
        for name in ("m1", "mass_ratio", "mu1", "drag_ratio"):
            object.__setattr__(self, name, checked_array(name, getattr(self, name)))

    def map_parameters(self, fn) -> Inchworm:
        """The same swimmer with ``fn`` applied to every array-valued parameter, the drag
        law's included (e.g. ``lambda a: np.broadcast_to(a, shape)[index]`` picks one swimmer
        of a batch)."""
        return replace(self, drag=self.drag.map_parameters(fn), m1=fn(self.m1),
                       mass_ratio=fn(self.mass_ratio), mu1=fn(self.mu1),
                       drag_ratio=fn(self.drag_ratio))

    @property
    def m2(self):
        """Mass of body 2, kg."""
        return self.mass_ratio * self.m1

    @property
    def total_mass(self):
        """M = m1 + m2, kg."""
        return self.m1 + self.m2

    @property
    def mu2(self):
        """Drag coefficient of body 2."""
        return self.drag_ratio * self.mu1

    @property
    def lever1(self):
        """m2 / M: body 1 sits at x + (m2/M) r."""
        return self.m2 / self.total_mass

    @property
    def lever2(self):
        """m1 / M: body 2 sits at x - (m1/M) r."""
        return self.m1 / self.total_mass

    def body_velocities(self, com_velocity, shape_rate):
        """x1', x2' in m/s from the COM velocity x' and the shape rate r'."""
        return (com_velocity + self.lever1 * shape_rate,
                com_velocity - self.lever2 * shape_rate)

    def body_positions(self, com_position, shape):
        """x1, x2 in m from the COM position x and the shape r."""
        return com_position + self.lever1 * shape, com_position - self.lever2 * shape

    def drag_force(self, com_velocity, shape_rate):
        """Total drag on the swimmer, N: the right-hand side of eq. dynamics_com."""
        v1, v2 = self.body_velocities(com_velocity, shape_rate)
        return -self.mu1 * self.drag.eta(v1) - self.mu2 * self.drag.eta(v2)

    def drag_force_and_slope(self, com_velocity, shape_rate):
        """Total drag (N) and its derivative with respect to x' (N s/m, <= 0)."""
        v1, v2 = self.body_velocities(com_velocity, shape_rate)
        eta1, slope1 = self.drag.eta_and_slope(v1)
        eta2, slope2 = self.drag.eta_and_slope(v2)
        return (-self.mu1 * eta1 - self.mu2 * eta2,
                -self.mu1 * slope1 - self.mu2 * slope2)

    def com_acceleration(self, com_velocity, shape_rate):
        """x'' in m/s^2 from eq. dynamics_com."""
        return self.drag_force(com_velocity, shape_rate) / self.total_mass

    def actuator_force(self, com_velocity, shape_rate, shape_accel):
        """Plant-inversion actuator force f in N (paper, eq. after Fig. shape).

        ``f = (m1 m2 r'' + m2 mu1 eta(x1') - m1 mu2 eta(x2')) / (m1 + m2)`` makes the two bodies of
        eq. (dynamics) follow the prescribed r*(t) exactly.
        """
        v1, v2 = self.body_velocities(com_velocity, shape_rate)
        return (self.m1 * self.m2 * shape_accel + self.m2 * self.mu1 * self.drag.eta(v1)
                - self.m1 * self.mu2 * self.drag.eta(v2)) / self.total_mass

    def linear_motility_coefficient(self):
        """A = (mu2 m1 - mu1 m2) / ((mu1 + mu2)(m1 + m2)): zero-Re x' = A r' for linear drag."""
        return ((self.mu2 * self.m1 - self.mu1 * self.m2)
                / ((self.mu1 + self.mu2) * self.total_mass))
