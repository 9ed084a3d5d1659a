"""Several swimmers simulated in lockstep under one drive frequency (ROS-free).

A fleet shares one field: every swimmer runs the same commanded frequency. :class:`FleetStepper`
holds one :class:`~swimmer_sim.physics.stepper.SwimmerStepper` per swimmer on one simulation
clock, gives every frequency request to all of them at the same instant, and advances them
over the same times. A cycle at frequency f lasts 1/f whatever the swimmer, and every stepper
starts a cycle at the same instant (from a hold, at the request; otherwise at the boundary of
the same previous cycle), so the cycle boundaries of all swimmers coincide - bit for bit, as
each computes them with the same arithmetic - and a new frequency takes effect at the same
boundary for all. :meth:`FleetStepper.advance` checks that and raises if it ever fails.

Used by ``fleet_sim_node`` and by the offline tests of the fleet planner.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .physics.stepper import CycleSummary, StateSamples, SwimmerStepper

__all__ = ["FleetStepper", "LockstepError"]


class LockstepError(RuntimeError):
    """The swimmers' cycle boundaries differ (cannot happen with one frequency and clock)."""


class FleetStepper:
    """N swimmers, one frequency, one clock.

    Parameters
    ----------
    configs : sequence of :class:`~swimmer_sim.config.SwimmerConfig`
    frequency : float
        Drive frequency at the start, Hz (0: at rest).
    start_time : float
        Simulation time of the start, s.
    **stepper_options
        Passed to every :class:`SwimmerStepper` (``rtol``, ``hold_chunk``, ``cycle_cache``).
    """

    def __init__(self, configs: Sequence, frequency: float = 0.0, *, start_time: float = 0.0,
                 **stepper_options):
        self.configs = tuple(configs)
        if not self.configs:
            raise ValueError("FleetStepper needs at least one swimmer")
        self.steppers = [SwimmerStepper(c.model(), c.amplitude, c.contraction_ratio, frequency,
                                        start_time=start_time, **stepper_options)
                         for c in self.configs]

    def __len__(self) -> int:
        return len(self.steppers)

    @property
    def time(self) -> float:
        """Current simulation time, s."""
        return self.steppers[0].time

    @property
    def requested_frequency(self) -> float:
        return self.steppers[0].requested_frequency

    @property
    def holding(self) -> bool:
        return self.steppers[0].holding

    @property
    def next_boundary(self) -> float | None:
        return self.steppers[0].next_boundary

    def request_frequency(self, frequency: float) -> None:
        """Ask every swimmer for ``frequency`` Hz from the next (common) cycle boundary on;
        during a hold a positive frequency starts every swimmer's cycle at once."""
        self.steppers[0].request_frequency(frequency)      # validates before any changes
        for stepper in self.steppers[1:]:
            stepper.request_frequency(frequency)

    def reset(self) -> None:
        """Every swimmer back to rest at x = 0, cycle phase 0, at the current time."""
        for stepper in self.steppers:
            stepper.reset()

    def advance(self, times) -> tuple[list[StateSamples], list[list[CycleSummary]]]:
        """States of every swimmer at ``times`` (non-decreasing), and each swimmer's completed
        cycles; raises :class:`LockstepError` if the swimmers' boundaries differ."""
        times = np.asarray(times, dtype=float)
        samples, cycles = [], []
        for stepper in self.steppers:
            s, c = stepper.advance(times)
            samples.append(s)
            cycles.append(c)
        reference = [(c.start_time, c.period) for c in cycles[0]]
        for k, other in enumerate(cycles[1:], start=1):
            mine = [(c.start_time, c.period) for c in other]
            if mine != reference:
                raise LockstepError(f"swimmer {k}'s cycles {mine} differ from swimmer 0's "
                                    f"{reference}")
        return samples, cycles

    def advance_to(self, t: float) -> list[list[CycleSummary]]:
        """Advance to time ``t``; each swimmer's completed cycles."""
        return self.advance(np.array([float(t)]))[1]
