"""Offline plants and the closed loop for the planner tests (ROS-free), shared by test modules.

Plants apply a command at the next cycle boundary, or at once from a hold, and report each
cycle when it has ended, i.e. when the next one is already running (as the simulation nodes
do). :func:`run` closes the loop with odom at a fixed step of simulation time.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FLEETS = ROOT / "config" / "fleets"
MAX_FREQUENCY = 5.0


class ToyPlant:
    """One swimmer whose cycles move it by ``step_fn(f)``; no inertia, no glide.

    Within a cycle the position follows x0 + disp * phase + a stroke-like excursion
    0.3 sin^2(pi phase) m; the velocity is its derivative (at a boundary: disp / period).
    """

    def __init__(self, step_fn, x=0.0):
        self.step_fn = step_fn
        self.t, self.x0 = 0.0, float(x)
        self.requested = 0.0
        self.cycle = None                  # (start, period, x_start, displacement)
        self.commands = []

    def command(self, f):
        self.commands.append((self.t, f))
        self.requested = f
        if self.cycle is None and f > 0:
            self._start(self.t)

    def _start(self, t):
        period = 1.0 / self.requested
        self.cycle = (t, period, self.x0, float(self.step_fn(self.requested)))

    def state(self, t):
        if self.cycle is None:
            return self.x0, 0.0
        start, period, x0, disp = self.cycle
        p = (t - start) / period
        x = x0 + disp * p + 0.3 * math.sin(math.pi * p) ** 2
        v = disp / period + 0.3 * math.pi / period * math.sin(2 * math.pi * p)
        return x, v

    def advance(self, t):
        reports = []
        while self.cycle is not None and self.cycle[0] + self.cycle[1] <= t:
            start, period, x0, disp = self.cycle
            reports.append((start, disp, period, disp / period))
            self.x0 = x0 + disp
            end = start + period
            self.cycle = None
            if self.requested > 0:
                self._start(end)
        self.t = t
        x, v = self.state(t)
        return [reports], [x], [v]


class FleetPlant:
    """The physics of the simulation nodes: a FleetStepper of the given swimmer configs (each
    may differ from the planner's model), or of ``dict`` values for swimmer_config."""

    def __init__(self, configs, report_end_velocity=True):
        from swimmer_sim.config import swimmer_config
        from swimmer_sim.lockstep import FleetStepper

        configs = [swimmer_config(c) if isinstance(c, dict) else c for c in configs]
        self.report_end_velocity = report_end_velocity
        self.stepper = FleetStepper(configs)
        self.commands = []

    @property
    def steppers(self):
        return self.stepper.steppers

    def command(self, f):
        self.commands.append((self.stepper.time, f))
        self.stepper.request_frequency(f)

    def advance(self, t):
        samples, cycles = self.stepper.advance(np.array([t]))
        end = (lambda c: c.end_velocity) if self.report_end_velocity else (lambda c: math.nan)
        return ([[(c.start_time, c.displacement, c.period, end(c)) for c in per] for per in cycles],
                [float(s.position[0]) for s in samples], [float(s.velocity[0]) for s in samples])


def run(planner, plant, goals, t_end, dt=0.01, t0=0.0, until=None):
    """Closed loop: ``goals`` [(t, goal or goal vector)], odom of every swimmer every dt;
    stops at t_end or when ``until(planner)``. Returns [(t, x (list), v (list), mode)]."""
    t = t0
    out = []
    goals = list(goals)
    while t < t_end - 1e-12:
        while goals and goals[0][0] <= t + 1e-12:
            goal = goals.pop(0)[1]
            commands = (planner.set_goals(goal) if isinstance(goal, list | tuple | np.ndarray)
                        else planner.set_goal(goal))
            for f in commands:
                plant.command(f)
        t = round(t + dt, 9)
        reports, x, v = plant.advance(t)
        for i, per in enumerate(reports):
            for report in per:
                for f in planner.on_cycle(*report, swimmer=i):
                    plant.command(f)
                planner.status()            # as the nodes publish it after every summary
        for i in range(len(x)):
            for f in planner.on_odom(t, x[i], v[i], swimmer=i):
                plant.command(f)
        out.append((t, list(x), list(v), planner.mode))
        if until is not None and until(planner):
            break
    return out


def settle_time(record, goal, tolerance, t0=0.0, swimmer=0):
    """First time after t0 from which |x - goal| <= tolerance to the end of the record."""
    inside = None
    for t, x, _, _ in record:
        if t < t0:
            continue
        if abs(x[swimmer] - goal) > tolerance:
            inside = None
        elif inside is None:
            inside = t
    return inside


@functools.cache
def fleet_maps(name: str, max_frequency: float = MAX_FREQUENCY, samples: int = 24):
    """(Fleet, FleetMaps) of ``config/fleets/<name>.yaml``, computed once per test session."""
    from swimmer_sim.control.maps import build_fleet_maps
    from swimmer_sim.fleet import load_fleet

    fleet = load_fleet(FLEETS / f"{name}.yaml")
    maps = build_fleet_maps([s.config for s in fleet.swimmers], max_frequency,
                            names=fleet.names, samples=samples)
    return fleet, maps


@functools.cache
def design_maps(designs: tuple, max_frequency: float = MAX_FREQUENCY, samples: int = 24):
    """FleetMaps of swimmers given as tuples of (key, value) pairs of swimmer parameters."""
    from swimmer_sim.config import swimmer_config
    from swimmer_sim.control.maps import build_fleet_maps

    configs = [swimmer_config(dict(d)) for d in designs]
    return build_fleet_maps(configs, max_frequency, samples=samples)
