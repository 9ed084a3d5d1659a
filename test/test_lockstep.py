"""FleetStepper: several swimmers on one clock and one frequency switch at the same boundary."""

from __future__ import annotations

import numpy as np
import pytest

from swimmer_sim.config import swimmer_config
from swimmer_sim.lockstep import FleetStepper
from swimmer_sim.physics.stepper import SwimmerStepper

DESIGNS = [dict(fluid="synovial", drag_ratio=0.1), dict(fluid="synovial", drag_ratio=0.5),
           dict(fluid="synovial", contraction_ratio=0.5, amplitude=0.7)]


def configs():
    return [swimmer_config(d) for d in DESIGNS]


def drive(stepper, requests, times, advance):
    """Advance over ``times``, making ``requests`` [(t, f)] at the first time >= t; the cycles
    ``advance(stepper, t)`` returns, collected."""
    requests = list(requests)
    cycles = []
    for t in times:
        while requests and requests[0][0] <= t:
            stepper.request_frequency(requests.pop(0)[1])
        cycles.append(advance(stepper, t))
    return cycles


def fleet_cycles(fleet, requests, times):
    steps = drive(fleet, requests, times, lambda s, t: s.advance(np.array([t]))[1])
    return [[c for step in steps for c in step[i]] for i in range(len(fleet))]


def solo_cycles(stepper, requests, times):
    return [c for step in drive(stepper, requests, times, lambda s, t: s.advance_to(t))
            for c in step]


@pytest.mark.parametrize("step", [0.01, 0.037, 0.25], ids=["fine", "odd", "coarse"])
def test_a_change_lands_at_the_same_boundary_for_all(step):
    """Requests during cycles, a stop, a start from the hold: every swimmer's cycles start at
    the same instants with the same periods, whatever the sampling (the pace of the nodes);
    each swimmer is exactly the swimmer alone under the same requests."""
    requests = [(0.0, 0.5), (1.3, 2.0), (3.1, 0.0), (6.0, 1.0), (7.25, 0.25)]
    times = np.round(np.arange(step, 14.0, step), 9)
    fleet = FleetStepper(configs())
    per_swimmer = fleet_cycles(fleet, requests, times)
    starts = [[(c.start_time, c.period) for c in cycles] for cycles in per_swimmer]
    assert starts[0] == starts[1] == starts[2]
    # 0.5 Hz from 0 s; the 2 Hz requested at 1.3 s from the boundary at 2 s; the stop
    # requested at 3.1 s after the cycle in progress (3 - 3.5 s); 1 Hz at once from the hold
    assert starts[0][:4] == [(0.0, 2.0), (2.0, 0.5), (2.5, 0.5), (3.0, 0.5)]
    restart = times[np.searchsorted(times, 6.0) - 1]     # the time the request is made at
    assert starts[0][4] == (pytest.approx(restart), 1.0)
    for config, cycles in zip(configs(), per_swimmer, strict=True):
        alone = SwimmerStepper(config.model(), config.amplitude, config.contraction_ratio)
        solo = solo_cycles(alone, requests, times)
        assert [(c.start_time, c.period, c.displacement) for c in solo] == [
            (c.start_time, c.period, c.displacement) for c in cycles]


def test_requests_are_checked_before_any_swimmer_changes():
    fleet = FleetStepper(configs(), frequency=1.0)
    with pytest.raises(ValueError):
        fleet.request_frequency(-1.0)
    assert [s.requested_frequency for s in fleet.steppers] == [1.0, 1.0, 1.0]
    fleet.advance_to(2.5)
    fleet.reset()
    assert all(s.cycles_completed == 0 for s in fleet.steppers) and len(fleet) == 3
    samples, _ = fleet.advance(np.array([2.5]))
    assert all(float(s.position[0]) == 0.0 for s in samples)
