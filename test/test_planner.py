"""SteeringPlanner, ROS-free: step fitting, cycle boundaries, hysteresis, the unreachable case,
and learning from measurements when the model is wrong.

Plants: :class:`ToyPlant` (cycles of prescribed net displacement, commands applied with the
sim_node rules) and :class:`StepperPlant` (the physics of sim_node: a
:class:`~swimmer_sim.physics.stepper.SwimmerStepper`, possibly of another fluid or mass than the
planner's model). Both apply a command at the next cycle boundary, or at once from a hold, and
report each cycle when it has ended, i.e. when the next one is already running.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from swimmer_sim.control import MODES, FrequencyTable, PlannerSettings, SteeringPlanner

M1 = 2.0**-8
MAX_FREQUENCY = 5.0


# ---------------------------------------------------------------------------------- plants
class ToyPlant:
    """Cycles whose net displacement is ``step_fn(f)``; no inertia, no glide.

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
        return reports, x, v


class StepperPlant:
    """sim_node's physics: a SwimmerStepper of the given fluid and mass."""

    def __init__(self, fluid="synovial", m1=M1, report_end_velocity=True):
        from swimmer_sim.config import swimmer_config
        from swimmer_sim.physics.stepper import SwimmerStepper

        self.report_end_velocity = report_end_velocity
        config = swimmer_config(dict(fluid=fluid, m1=m1))
        self.stepper = SwimmerStepper(config.model(), config.amplitude,
                                      config.contraction_ratio, 0.0)
        self.commands = []

    def command(self, f):
        self.commands.append((self.stepper.time, f))
        self.stepper.request_frequency(f)

    def advance(self, t):
        samples, cycles = self.stepper.advance(np.array([t]))
        end = (lambda c: c.end_velocity) if self.report_end_velocity else (lambda c: math.nan)
        return ([(c.start_time, c.displacement, c.period, end(c)) for c in cycles],
                float(samples.position[0]), float(samples.velocity[0]))


def run(planner, plant, goals, t_end, dt=0.01, t0=0.0):
    """Closed loop: ``goals`` [(t, goal)], odom every dt; returns [(t, x, v, mode)]."""
    t = t0
    out = []
    goals = list(goals)
    while t < t_end - 1e-12:
        while goals and goals[0][0] <= t + 1e-12:
            for f in planner.set_goal(goals.pop(0)[1]):
                plant.command(f)
        t = round(t + dt, 9)
        reports, x, v = plant.advance(t)
        for report in reports:
            for f in planner.on_cycle(*report):
                plant.command(f)
        for f in planner.on_odom(t, x, v):
            plant.command(f)
        out.append((t, x, v, planner.mode))
    return out


def settle_time(record, goal, tolerance, t0=0.0):
    """First time after t0 from which |x - goal| <= tolerance to the end of the record."""
    inside = None
    for t, x, _, _ in record:
        if t < t0:
            continue
        if abs(x - goal) > tolerance:
            inside = None
        elif inside is None:
            inside = t
    return inside


# ---------------------------------------------------------------------------------- tables
def toy_table(forward=True, backward=True):
    """Forward below 1 Hz (up to 4 cm per cycle), backward above (up to 0.5 m per cycle)."""
    f = np.geomspace(0.05, 5.0, 41)
    step = toy_step(f, forward, backward)
    return FrequencyTable(f, step)


def toy_step(f, forward=True, backward=True):
    f = np.asarray(f, dtype=float)
    fwd = 0.04 * np.sin(np.pi * np.clip(np.log(f / 0.05) / np.log(20.0), 0, 1)) * (f < 1.0)
    bwd = -0.5 * np.clip(np.log(f) / np.log(5.0), 0, 1) ** 0.7 * (f > 1.0)
    return fwd * forward + bwd * backward


@pytest.fixture(scope="module")
def synovial():
    """(DirectionMap, FrequencyTable) of the synovial swimmer at m1 = 2^-8 kg up to 5 Hz."""
    from swimmer_sim.config import swimmer_config
    from swimmer_sim.nodes.steer_node import build_direction_map

    return build_direction_map(swimmer_config(dict(fluid="synovial", m1=M1)), MAX_FREQUENCY)


# ---------------------------------------------------------------------------------- tests
def test_table_validates_and_interpolates():
    with pytest.raises(ValueError):
        FrequencyTable([1.0, 0.5], [0.1, 0.2])
    with pytest.raises(ValueError):
        FrequencyTable([0.0, 1.0], [0.1, 0.2])
    with pytest.raises(ValueError):
        FrequencyTable([1.0, 2.0], [0.1, math.nan])
    table = toy_table()
    assert np.array_equal(table.first_step, table.step) and not np.any(table.coast)
    at = table.interpolate(table.frequency)
    assert np.allclose(at.step, table.step, atol=1e-15)
    mid = table.interpolate([0.3, 10.0])          # beyond the end: the end value
    assert mid.step[1] == pytest.approx(table.step[-1])
    assert table.mean_speed == pytest.approx(table.step * table.frequency)


def test_fastest_far_away_fitted_step_near_the_goal():
    table = toy_table()
    planner = SteeringPlanner(table, PlannerSettings(tolerance=0.03))
    log = " ".join(e.text for e in planner.drain_log())
    assert "fastest forward" in log and "fastest backward" in log
    plant = ToyPlant(lambda f: float(toy_step(f)))
    record = run(planner, plant, [(0.5, -1.6)], 20.0)
    freqs = [f for _, f in plant.commands]
    best = planner.frequencies[np.argmax(-planner.model.step * planner.frequencies)]
    assert freqs[0] == pytest.approx(best)            # far away: the fastest backward
    assert freqs[-1] == 0.0 and freqs.count(0.0) == 1  # one stop, at the end
    # the cycle before the stop was fitted: smaller than the fastest step
    fitted = [f for f in freqs if f > 0][-1]
    assert abs(float(toy_step(fitted))) < abs(float(toy_step(best)))
    assert planner.mode == "holding" and abs(record[-1][1] + 1.6) <= 0.015 + 1e-9
    st = planner.status()
    assert st.mode == "holding" and st.level == 0 and st.model_source == "model"
    keys = dict(st.key_values())
    for key in ("goal", "position", "distance_to_goal", "commanded_frequency",
                "best_forward_frequency", "best_backward_frequency", "predicted_step",
                "measured_step", "model_source"):
        assert key in keys
    assert st.mode in MODES


def test_commands_change_only_at_cycle_boundaries_and_rest():
    """A decision is made when a cycle ends (for the cycle after the running one) or at rest."""
    table = toy_table()
    planner = SteeringPlanner(table)
    plant = ToyPlant(lambda f: float(toy_step(f)))
    boundaries = []
    original = plant.advance

    def advance(t):
        reports, x, v = original(t)
        boundaries.extend(start + period for start, _, period, _ in reports)
        return reports, x, v

    plant.advance = advance
    run(planner, plant, [(0.3, 0.25)], 60.0)
    for t, f in plant.commands:       # at the goal, or at the first sample after a boundary
        on_boundary = any(0.0 <= t - b <= 0.01 + 1e-9 for b in boundaries)
        assert on_boundary or abs(t - 0.3) < 1e-9, (t, f)
    # forward only, no reversal, no dithering: at most a handful of distinct commands
    assert all(toy_step(f) > 0 for _, f in plant.commands if f > 0)
    assert len(plant.commands) <= 6
    assert planner.mode == "holding"


def test_hysteresis_holding_resume_and_goal_changes():
    table = toy_table()
    s = PlannerSettings(tolerance=0.03, hysteresis=0.02)
    planner = SteeringPlanner(table, s)
    planner.on_odom(0.0, 0.0, 0.0)
    assert planner.set_goal(0.01) == [0.0] and planner.mode == "holding"   # within tolerance
    t = 0.0
    for x in (0.03, 0.045, -0.035, 0.06, 0.035):     # within tolerance + hysteresis
        t += 0.05
        assert planner.on_odom(t, x, 0.0) == []
        assert planner.mode == "holding"
    assert planner.set_goal(0.02) == []               # moved goal, still within tolerance
    assert planner.set_goal(0.02) == []               # the same goal again: nothing
    assert planner.mode == "holding"
    out = []
    for k in range(5):                                # pushed 0.07 m away: resumes
        out += planner.on_odom(t + 0.05 * (k + 1), -0.05, 0.0)
    assert out and out[0] > 0 and toy_step(out[0]) > 0
    assert planner.mode in ("settling", "driving_forward")


def test_goal_behind_without_a_backward_band_is_unreachable():
    table = toy_table(backward=False)
    planner = SteeringPlanner(table)
    planner.drain_log()
    plant = ToyPlant(lambda f: float(toy_step(f, backward=False)), x=0.0)
    run(planner, plant, [(0.2, -0.5)], 3.0)
    st = planner.status()
    assert st.mode == "unreachable" and st.level == 2
    assert "unreachable" in st.reason and "backward" in st.reason
    assert plant.commands == []                      # nothing pointless was commanded
    errors = [e for e in planner.drain_log() if e.level == "error"]
    assert len(errors) == 1 and "unreachable" in errors[0].text
    # a goal ahead is reachable and is driven to; behind again is refused again
    run(planner, plant, [(3.0, 0.2)], 40.0, t0=3.0)
    assert planner.mode == "holding" and abs(plant.x0 - 0.2) <= 0.03
    run(planner, plant, [(40.0, -0.3)], 41.0, t0=40.0)
    assert planner.mode == "unreachable"
    assert plant.commands[-1][1] == 0.0 and not any(
        t > 40.0 and f > 0 for t, f in plant.commands)


@pytest.mark.parametrize("fluid, beta, m1", [("newtonian", None, M1), ("power", 0.5, 2.0**-20)],
                         ids=["newtonian", "power-law, low Re"])
def test_scallop_fluids_are_unreachable_both_ways(fluid, beta, m1):
    from swimmer_sim.config import swimmer_config
    from swimmer_sim.nodes.steer_node import build_direction_map

    config = swimmer_config(dict(fluid=fluid, beta=beta if beta else math.nan, m1=m1))
    _, table = build_direction_map(config, MAX_FREQUENCY, samples=12)
    for goal in (0.5, -0.5):
        planner = SteeringPlanner(table)
        planner.on_odom(0.0, 0.0, 0.0)
        assert planner.set_goal(goal) == []
        st = planner.status()
        assert st.mode == "unreachable" and st.level == 2, st
        assert ("forward" if goal > 0 else "backward") in st.reason


@pytest.mark.parametrize("reported", [True, False], ids=["end velocity reported", "odom only"])
def test_nominal_model_reaches_both_goals_and_stays_on_the_model(synovial, reported):
    """The planner's own swimmer: no false mismatch; ahead (forward band), behind (backward).

    Also without the end velocity in the cycle summaries (bags of other publishers): then the
    planner reads it off odom.
    """
    dmap, table = synovial
    planner = SteeringPlanner(table)
    plant = StepperPlant("synovial", M1, report_end_velocity=reported)
    record = run(planner, plant, [(0.0, 0.5), (80.0, -0.5)], 90.0)
    assert planner.model_trusted and planner.status().model_source == "model"
    assert planner.mode == "holding" and abs(record[-1][1] + 0.5) <= 0.03
    first = [f for t, f in plant.commands if t < 80.0 and f > 0]
    second = [f for t, f in plant.commands if t >= 80.0 and f > 0]
    assert all(dmap.direction_at(f) > 0 for f in first)
    assert second and all(dmap.direction_at(f) < 0 for f in second)
    t1 = settle_time([r for r in record if r[0] < 80.0], 0.5, 0.03)
    assert t1 is not None and t1 < 80.0
    # measured steps at the frequencies it used agree with the model (same physics)
    for f, step in planner.measured("step").items():
        assert step == pytest.approx(float(np.interp(np.log(f), np.log(table.frequency),
                                                     table.step)), abs=2e-3)


@pytest.mark.parametrize("fluid, m1, goal", [("blood_tapered", M1, -0.5),
                                             ("synovial", 2.0**-9, -0.5),
                                             ("synovial", 2.0**-7, -0.5)],
                         ids=["blood_tapered", "m1=2^-9", "m1=2^-7"])
def test_learns_when_the_model_is_wrong(synovial, fluid, m1, goal):
    """Synovial m1 = 2^-8 kg model, another swimmer in the plant: the goal is still reached."""
    from swimmer_sim.config import swimmer_config
    from swimmer_sim.physics.gait import ReciprocalGait
    from swimmer_sim.physics.integrator import cycle_segment, integrate_segment
    from swimmer_sim.physics.steady import periodic_orbit

    _, table = synovial
    planner = SteeringPlanner(table)
    plant = StepperPlant(fluid, m1)
    record = run(planner, plant, [(0.0, goal)], 150.0)
    assert planner.mode == "holding", planner.status()
    assert abs(record[-1][1] - goal) <= 0.03
    st = planner.status()
    assert st.model_source == "measured" and st.level == 1
    assert "model disagrees with measurements" in st.reason
    # what it learned is the plant's physics, not the model's: first cycles from rest exactly,
    # steps per cycle with the sign of the plant's orbit (short runs: still transient)
    model = swimmer_config(dict(fluid=fluid, m1=m1)).model()
    firsts = planner.measured("first")
    assert firsts
    for f, first in firsts.items():
        gait = ReciprocalGait(1.0 / f, 1.0, 0.2)
        exact = float(integrate_segment(model, cycle_segment(gait), 0.0, 0.0).com_displacement)
        assert first == pytest.approx(exact, abs=2e-3)
        modelled = float(np.interp(np.log(f), np.log(table.frequency), table.first_step))
        assert abs(first - modelled) > 0.01           # and the model was wrong there
    for f, step in planner.measured("step").items():
        orbit = periodic_orbit(model, ReciprocalGait(1.0 / f, 1.0, 0.2), rtol=1e-8)
        assert np.sign(step) == np.sign(float(orbit.net_displacement_per_cycle))
    print(f"\n{fluid} m1 = {m1:g} kg with the synovial 2^-8 model: goal {goal} m reached at "
          f"t = {planner.goal_reached_at:.2f} s, {planner.moves} moves, "
          f"{len(planner.measured('first'))} frequencies measured")


def test_wrong_fluid_reaches_every_goal_behind_without_overshooting(synovial):
    """Synovial model, blood_tapered plant (its forward band: below 0.042 Hz, < 2 mm per cycle).

    Once the swimmer is past the goal the way back is practically gone, so the planner must
    approach from one side with what it measured: every goal from 0.25 m to 1 m behind is
    reached, and after the first move (the model's, before anything was measured) no rest
    position lies beyond the goal by more than the tolerance. Odom at 25 Hz of simulation
    time, as steer_node sees it in test_steer_node (50 Hz at real-time factor 2).
    """
    _, table = synovial
    tolerance = PlannerSettings().tolerance
    missed = []
    for goal in np.round(np.arange(-0.25, -1.0001, -0.05), 2):
        planner = SteeringPlanner(table)
        record = run(planner, StepperPlant("blood_tapered", M1), [(0.0, goal)], 150.0, dt=0.04)
        rests = [float(e.text.split()[3]) for e in planner.drain_log()
                 if e.text.startswith("at rest at")]
        beyond = [x for x in rests[1:] if x < goal - tolerance]
        if planner.mode != "holding" or abs(record[-1][1] - goal) > tolerance or beyond:
            missed.append((float(goal), planner.mode, round(record[-1][1], 4), beyond))
    assert not missed, missed


@pytest.mark.parametrize("m1", [2.0**-9, 2.0**-7, 2.0**-6], ids=["2^-9", "2^-7", "2^-6"])
def test_wrong_mass_reaches_goals_both_ways(synovial, m1):
    """Synovial m1 = 2^-8 kg model, synovial plant of another mass: the flip moves with the
    mass (to 0.2 Hz at 2^-6 kg: the model's fastest forward frequency, 0.24 Hz, then moves the
    swimmer backward), so forward goals need frequencies the model does not pick. Every goal,
    0.1 and 0.3 m ahead, 0.25 and 1 m behind, is reached within 200 s of simulation time."""
    _, table = synovial
    missed = []
    for goal in (0.1, 0.3, -0.25, -1.0):
        planner = SteeringPlanner(table)
        record = run(planner, StepperPlant("synovial", m1), [(0.0, goal)], 200.0, dt=0.04)
        if planner.mode != "holding" or abs(record[-1][1] - goal) > 0.03:
            missed.append((goal, planner.mode, round(record[-1][1], 4)))
    assert not missed, missed


def test_probes_when_no_measured_frequency_helps():
    """The model has the bands the wrong way round; the plant moves forward above 1 Hz."""
    table = toy_table()
    planner = SteeringPlanner(table)
    plant = ToyPlant(lambda f: -float(toy_step(f)) * 0.2)      # reversed and 5x smaller
    run(planner, plant, [(0.2, 0.3)], 120.0)
    log = [e.text for e in planner.drain_log()]
    assert any("probing" in text for text in log), log
    assert planner.mode == "holding" and abs(plant.x0 - 0.3) <= 0.03
    assert planner.status().model_source == "measured"
    # it ended up using frequencies the model calls backward, which move the plant forward
    used = [f for _, f in plant.commands if f > 0]
    assert any(toy_step(f) < 0 for f in used)


def test_pushed_away_while_holding_resumes(synovial):
    """A reset of the simulation (x -> 0) while holding at the goal: steering resumes."""
    _, table = synovial
    planner = SteeringPlanner(table)
    plant = StepperPlant("synovial", M1)
    run(planner, plant, [(0.0, -0.5)], 5.0)
    assert planner.mode == "holding"
    plant.stepper.reset()                          # back to x = 0, at rest
    record = run(planner, plant, [], 12.0, t0=5.0)
    assert planner.mode == "holding" and abs(record[-1][1] + 0.5) <= 0.03
    assert any(t > 5.0 and f > 0 for t, f in plant.commands)


def test_clearing_the_goal_stops_the_swimmer():
    table = toy_table()
    planner = SteeringPlanner(table)
    plant = ToyPlant(lambda f: float(toy_step(f)))
    run(planner, plant, [(0.1, -10.0)], 1.2)
    assert planner.mode.startswith("driving") or planner.mode == "settling"
    commands = planner.set_goal(math.nan)
    assert commands == [0.0] and planner.mode in ("settling", "idle")
    for f in commands:
        plant.command(f)
    run(planner, plant, [], 5.0, t0=1.2)
    assert planner.mode == "idle" and plant.cycle is None
