"""The prescribed reciprocal shape change r*(t) (paper, eq. shape and Fig. shape).

One cycle of period ``T`` is an expansion stroke, r: 0 -> A in time ``t_e``, then a contraction
stroke, r: A -> 0 in time ``t_c = contraction_ratio * t_e``. Each stroke is the quintic Hermite
polynomial with zero first and second derivatives at both ends,

    s(u) = 10 u^3 - 15 u^4 + 6 u^5,    u in [0, 1],

so that r, r', r'' are continuous across strokes and across cycles of any period (the cycle
starts and ends at r = r' = r'' = 0): a sequence of cycles of different periods is C^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validation import checked_array

__all__ = ["ReciprocalGait", "smoothstep5"]


def smoothstep5(u):
    """The quintic Hermite stroke s(u) and its derivatives s'(u), s''(u) for u in [0, 1]."""
    u = np.asarray(u, dtype=float)
    u2 = u * u
    s = u2 * u * (10.0 + u * (-15.0 + 6.0 * u))
    ds = 30.0 * u2 * (1.0 - u) ** 2
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
    return s, ds, dds


@dataclass(frozen=True)
class ReciprocalGait:
    """Reciprocal two-stroke gait r*(t); parameters broadcast for batched use.

    Parameters
    ----------
    period : float or array
        Cycle period T in s (> 0); the drive frequency is 1 / T.
    amplitude : float or array
        Stroke length A in m (> 0); the paper uses 1 m.
    contraction_ratio : float or array
        Contraction time over expansion time (> 0); the paper's runs use 1/5. A ratio of 1 gives
        the time-symmetric gait r(T - t) = r(t).
    """

    period: np.ndarray | float
    amplitude: np.ndarray | float = 1.0
    contraction_ratio: np.ndarray | float = 0.2

    def __post_init__(self):
        object.__setattr__(self, "period", checked_array("period", self.period))
        object.__setattr__(self, "amplitude", checked_array("amplitude", self.amplitude))
        object.__setattr__(self, "contraction_ratio",
                           checked_array("contraction_ratio", self.contraction_ratio))

    def map_parameters(self, fn) -> ReciprocalGait:
        """The same gait with ``fn`` applied to each array-valued parameter."""
        return ReciprocalGait(fn(self.period), fn(self.amplitude), fn(self.contraction_ratio))

    @property
    def frequency(self):
        """Drive frequency 1/T in Hz."""
        return 1.0 / self.period

    @property
    def expansion_time(self):
        """t_e = T / (1 + contraction_ratio), s."""
        return self.period / (1.0 + self.contraction_ratio)

    @property
    def contraction_time(self):
        """t_c = T - t_e, s."""
        return self.period - self.expansion_time

    def shape(self, t):
        """r, r', r'' (m, m/s, m/s^2) at time ``t`` in s, extended periodically."""
        t = np.asarray(t, dtype=float)
        return self.shape_at_phase(np.mod(t, self.period) / self.period)

    def shape_at_phase(self, phase):
        """r, r', r'' at cycle phase ``phase`` = t / T in [0, 1] (not wrapped)."""
        phase = np.asarray(phase, dtype=float)
        t_e, t_c = self.expansion_time, self.contraction_time
        t = phase * self.period
        expanding = t <= t_e
        u = np.where(expanding, t / t_e, (t - t_e) / t_c)
        u = np.clip(u, 0.0, 1.0)
        s, ds, dds = smoothstep5(u)
        amp = self.amplitude
        r = np.where(expanding, amp * s, amp * (1.0 - s))
        rdot = np.where(expanding, amp * ds / t_e, -amp * ds / t_c)
        rddot = np.where(expanding, amp * dds / t_e**2, -amp * dds / t_c**2)
        return r, rdot, rddot

    def shape_rate_at_phase(self, phase):
        """r' alone (m/s) at cycle phase ``phase``; the only gait input of eq. dynamics_com."""
        return self.shape_at_phase(phase)[1]

    def stroke_breaks(self):
        """Phases where the stroke changes (0, t_e / T, 1): the gait is only C^2 there."""
        return np.stack(np.broadcast_arrays(0.0, self.expansion_time / self.period, 1.0))
