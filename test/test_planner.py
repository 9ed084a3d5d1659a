"""FleetPlanner, ROS-free: one planner for one swimmer (steer_node) and for fleets.

One swimmer (what steer_node did and still does): step fitting, cycle boundaries, hysteresis,
the unreachable case, learning from measurements when the model is wrong (another fluid,
another mass, both ways), probing. Fleets (fleet_steer_node): goals of opposite sign for the
pair, three goals for the trio, wrong models, the cone of an uncontrollable fleet. Plants
(:mod:`fleet_support`): :class:`ToyPlant` (cycles of prescribed net displacement) and
:class:`FleetPlant` (the physics of the simulation nodes, one SwimmerStepper per swimmer in
lockstep, possibly of other swimmers than the planner's model), driven closed loop with odom
at a fixed step of simulation time.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fleet_support import MAX_FREQUENCY, FleetPlant, ToyPlant, fleet_maps, run, settle_time

from swimmer_sim.control import MODES, FleetPlanner, FrequencyTable, PlannerSettings

M1 = 2.0**-8
FLEET_TOLERANCE = 0.05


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


def x_end(record, swimmer=0):
    return record[-1][1][swimmer]


@pytest.fixture(scope="module")
def synovial():
    """(DirectionMap, FrequencyTable) of the synovial swimmer at m1 = 2^-8 kg up to 5 Hz."""
    from swimmer_sim.config import swimmer_config
    from swimmer_sim.control.maps import build_direction_map

    return build_direction_map(swimmer_config(dict(fluid="synovial", m1=M1)), MAX_FREQUENCY)


def synovial_plant(fluid="synovial", m1=M1, report_end_velocity=True):
    return FleetPlant([dict(fluid=fluid, m1=m1)], report_end_velocity=report_end_velocity)


# ---------------------------------------------------------------------------------- one swimmer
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
    planner = FleetPlanner(table, PlannerSettings(tolerance=0.03))
    log = " ".join(e.text for e in planner.drain_log())
    assert "fastest forward" in log and "fastest backward" in log
    plant = ToyPlant(lambda f: float(toy_step(f)))
    record = run(planner, plant, [(0.5, -1.6)], 20.0)
    freqs = [f for _, f in plant.commands]
    best = planner.frequencies[np.argmax(-planner.model.step[0] * planner.frequencies)]
    assert freqs[0] == pytest.approx(best)            # far away: the fastest backward
    assert freqs[-1] == 0.0 and freqs.count(0.0) == 1  # one stop, at the end
    # the cycle before the stop was fitted: smaller than the fastest step
    fitted = [f for f in freqs if f > 0][-1]
    assert abs(float(toy_step(fitted))) < abs(float(toy_step(best)))
    assert planner.mode == "holding" and abs(x_end(record) + 1.6) <= 0.015 + 1e-9
    st = planner.status()
    assert st.mode == "holding" and st.level == 0 and st.model_source == "model"
    keys = dict(st.key_values())
    for key in ("goal", "position", "distance_to_goal", "commanded_frequency",
                "best_forward_frequency", "best_backward_frequency", "predicted_step",
                "measured_step", "model_source", "plan", "reason"):
        assert key in keys
    assert not any("." in key for key in keys)        # one swimmer: steer_node's keys
    assert st.mode in MODES and st.goal == -1.6


def test_commands_change_only_at_cycle_boundaries_and_rest():
    """A decision is made when a cycle ends (for the cycle after the running one) or at rest."""
    table = toy_table()
    planner = FleetPlanner(table)
    plant = ToyPlant(lambda f: float(toy_step(f)))
    boundaries = []
    original = plant.advance

    def advance(t):
        reports, x, v = original(t)
        boundaries.extend(start + period for start, _, period, _ in reports[0])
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
    planner = FleetPlanner(table, s)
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
    planner = FleetPlanner(table)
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
    from swimmer_sim.control.maps import build_direction_map

    config = swimmer_config(dict(fluid=fluid, beta=beta if beta else math.nan, m1=m1))
    _, table = build_direction_map(config, MAX_FREQUENCY, samples=12)
    for goal in (0.5, -0.5):
        planner = FleetPlanner(table)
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
    planner = FleetPlanner(table)
    plant = synovial_plant(report_end_velocity=reported)
    record = run(planner, plant, [(0.0, 0.5), (80.0, -0.5)], 90.0)
    assert planner.model_trusted and planner.status().model_source == "model"
    assert planner.mode == "holding" and abs(x_end(record) + 0.5) <= 0.03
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
    planner = FleetPlanner(table)
    record = run(planner, synovial_plant(fluid, m1), [(0.0, goal)], 150.0)
    assert planner.mode == "holding", planner.status()
    assert abs(x_end(record) - goal) <= 0.03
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
        planner = FleetPlanner(table)
        record = run(planner, synovial_plant("blood_tapered"), [(0.0, goal)], 150.0, dt=0.04,
                     until=lambda p: p.mode == "holding")
        rests = [float(e.text.split()[3]) for e in planner.drain_log()
                 if e.text.startswith("at rest at")]
        beyond = [x for x in rests[1:] if x < goal - tolerance]
        if planner.mode != "holding" or abs(x_end(record) - goal) > tolerance or beyond:
            missed.append((float(goal), planner.mode, round(x_end(record), 4), beyond))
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
        planner = FleetPlanner(table)
        record = run(planner, synovial_plant("synovial", m1), [(0.0, goal)], 200.0, dt=0.04,
                     until=lambda p: p.mode == "holding")
        if planner.mode != "holding" or abs(x_end(record) - goal) > 0.03:
            missed.append((goal, planner.mode, round(x_end(record), 4)))
    assert not missed, missed


def test_probes_when_no_measured_frequency_helps():
    """The model has the bands the wrong way round; the plant moves forward above 1 Hz."""
    table = toy_table()
    planner = FleetPlanner(table)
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
    planner = FleetPlanner(table)
    plant = synovial_plant()
    run(planner, plant, [(0.0, -0.5)], 5.0)
    assert planner.mode == "holding"
    plant.stepper.reset()                          # back to x = 0, at rest
    record = run(planner, plant, [], 12.0, t0=5.0)
    assert planner.mode == "holding" and abs(x_end(record) + 0.5) <= 0.03
    assert any(t > 5.0 and f > 0 for t, f in plant.commands)


def test_clearing_the_goal_stops_the_swimmer():
    table = toy_table()
    planner = FleetPlanner(table)
    plant = ToyPlant(lambda f: float(toy_step(f)))
    run(planner, plant, [(0.1, -10.0)], 1.2)
    assert planner.mode.startswith("driving") or planner.mode == "settling"
    commands = planner.set_goal(math.nan)
    assert commands == [0.0] and planner.mode in ("settling", "idle")
    for f in commands:
        plant.command(f)
    run(planner, plant, [], 5.0, t0=1.2)
    assert planner.mode == "idle" and plant.cycle is None


def test_late_commands_do_not_lock_out_the_fast_band(synovial):
    """A command that lands a cycle late restricts the planner to longer cycles; when only the
    shorter ones can help (the backward band, above 0.37 Hz) it uses them again instead of
    declaring the goal unreachable."""
    _, table = synovial
    planner = FleetPlanner(table)
    plant = synovial_plant()
    planner._min_period = 1.0 / 0.05                # as after a late cycle at 0.1 Hz
    record = run(planner, plant, [(0.0, -0.5)], 20.0, until=lambda p: p.mode == "holding")
    log = " ".join(e.text for e in planner.drain_log())
    assert "using the higher frequencies again" in log
    assert planner.mode == "holding" and abs(x_end(record) + 0.5) <= 0.03


def test_late_commands_and_a_distrusted_model_still_probe_the_fast_band(synovial):
    """The same with the model distrusted (CI, under load: a glide measured from a stop that
    landed late disagreed with it): the probes for the way back, all in the long-cycle range,
    used up the direction's probe budget, so that when the short cycles were allowed again no
    probe was left and the goal was declared unreachable."""
    _, table = synovial
    planner = FleetPlanner(table)
    plant = synovial_plant()
    planner.model_trusted = False
    planner._min_period = 1.0 / 0.1
    record = run(planner, plant, [(0.0, -0.5)], 900.0, until=lambda p: p.mode == "holding")
    log = " ".join(e.text for e in planner.drain_log())
    assert "using the higher frequencies again" in log
    assert planner.mode == "holding" and abs(x_end(record) + 0.5) <= 0.03, (planner.mode, log)


# ---------------------------------------------------------------------------------- fleets
def fleet_planner(name, tolerance=FLEET_TOLERANCE):
    fleet, maps = fleet_maps(name)
    return fleet, FleetPlanner(maps.tables, PlannerSettings(tolerance=tolerance),
                               names=fleet.names)


def boundaries_of(plant):
    """Wrap the plant's advance to collect the cycle boundaries (end times) of swimmer 0."""
    ends = []
    original = plant.advance

    def advance(t):
        reports, x, v = original(t)
        ends.extend(start + period for start, _, period, _ in reports[0])
        return reports, x, v

    plant.advance = advance
    return ends


def assert_all_within(planner, record, goals, tolerance):
    x = record[-1][1]
    assert planner.mode == "holding", planner.status()
    for i, goal in enumerate(goals):
        assert abs(x[i] - goal) <= tolerance, (i, x, goals)
    assert all(abs(v) < 1e-3 for v in record[-1][2])


def test_pair_reaches_goals_of_opposite_sign():
    """config/fleets/pair.yaml: s1 to +0.3 m, s2 to -0.2 m with one frequency sequence.

    Every command is decided at a cycle boundary (or at the start, from rest); the plan mixes
    frequencies of both signs of the flip band (the goals need both); the model is the plant's
    physics, so it stays trusted; the status has the fleet's keys and each swimmer's, prefixed.
    """
    fleet, planner = fleet_planner("pair")
    goals = list(fleet.goals)
    assert goals[0] > 0 > goals[1]
    plant = FleetPlant([s.config for s in fleet.swimmers])
    ends = boundaries_of(plant)
    record = run(planner, plant, [(0.0, goals)], 600.0, dt=0.04,
                 until=lambda p: p.mode == "holding")
    assert_all_within(planner, record, goals, FLEET_TOLERANCE)
    assert planner.model_trusted
    start = plant.commands[0][0]                  # from rest, once every swimmer was seen
    for t, f in plant.commands[1:]:
        assert t == start or any(0.0 <= t - b <= 0.04 + 1e-9 for b in ends), (t, f)
    used = {f for _, f in plant.commands if f > 0}
    flips = [t.flips[0] for t in planner.tables]
    assert any(f > max(flips) for f in used) and any(f < min(flips) for f in used)
    keys = dict(planner.status().key_values())
    for key in ("commanded_frequency", "model_source", "s1.goal", "s1.distance_to_goal",
                "s2.position", "s2.distance_to_goal"):
        assert key in keys
    assert float(keys["s1.goal"]) == goals[0] and keys["commanded_frequency"] == "0"


def test_trio_reaches_three_goals():
    """config/fleets/trio.yaml: three swimmers, three different goals, one frequency."""
    fleet, planner = fleet_planner("trio")
    goals = list(fleet.goals)
    assert len(set(goals)) == 3
    plant = FleetPlant([s.config for s in fleet.swimmers])
    record = run(planner, plant, [(0.0, goals)], 600.0, dt=0.04,
                 until=lambda p: p.mode == "holding")
    assert_all_within(planner, record, goals, FLEET_TOLERANCE)
    # then new goals from there: the trio goes on from where it came to rest
    goals2 = [g + d for g, d in zip(goals, (-0.2, 0.1, -0.1), strict=True)]
    t0 = record[-1][0]
    record = run(planner, plant, [(t0, goals2)], t0 + 600.0, dt=0.04, t0=t0,
                 until=lambda p: p.mode == "holding" and p.goals[0] == goals2[0])
    assert_all_within(planner, record, goals2, FLEET_TOLERANCE)


@pytest.mark.parametrize("name, goals, plant_changes", [
    ("pair", None, [dict(m1=2.0**-9), dict(m1=2.0**-9)]),
    ("trio", None, [dict(m1=2.0**-7)] * 3),
], ids=["pair, m1 = 2^-9 kg", "trio, m1 = 2^-7 kg"])
def test_fleet_learns_when_the_model_is_wrong(name, goals, plant_changes):
    """The planner believes m1 = 2^-8 kg, the plant's swimmers are lighter / heavier: the model
    is found wrong, the fleet steers on what it measured (per swimmer), and every swimmer
    reaches its goal."""
    import dataclasses

    fleet, planner = fleet_planner(name)
    goals = goals or list(fleet.goals)
    configs = [dataclasses.replace(s.config, **c) for s, c in zip(fleet.swimmers, plant_changes,
                                                                  strict=True)]
    plant = FleetPlant(configs)
    record = run(planner, plant, [(0.0, goals)], 1500.0, dt=0.04,
                 until=lambda p: p.mode == "holding")
    assert_all_within(planner, record, goals, FLEET_TOLERANCE)
    st = planner.status()
    assert st.model_source == "measured" and "model disagrees" in st.reason
    assert planner.measured("first", swimmer=len(goals) - 1)


def test_uncontrollable_fleet_outside_its_cone_is_unreachable_inside_reached():
    """config/fleets/mirrored_pair.yaml: d_2 = -d_1, the cone is the line x_2 = -x_1. Goals off
    it are unreachable: reported, with the direction, and nothing is commanded; goals on it
    are reached."""
    fleet, planner = fleet_planner("mirrored_pair")
    plant = FleetPlant([s.config for s in fleet.swimmers])
    planner.drain_log()
    run(planner, plant, [(0.0, [0.2, 0.2])], 2.0)
    st = planner.status()
    assert st.mode == "unreachable" and st.level == 2
    assert "outside the positive cone" in st.reason and "(+0.707, +0.707)" in st.reason
    assert plant.commands == []
    errors = [e for e in planner.drain_log() if e.level == "error"]
    assert len(errors) == 1
    goals = list(fleet.goals)                     # on the line: reachable
    assert goals[0] == -goals[1]
    record = run(planner, plant, [(2.0, goals)], 300.0, dt=0.04, t0=2.0,
                 until=lambda p: p.mode == "holding")
    assert_all_within(planner, record, goals, FLEET_TOLERANCE)
    t0 = record[-1][0]
    run(planner, plant, [(t0, [0.5, 0.0])], t0 + 2.0, t0=t0)     # off the line again
    assert planner.mode == "unreachable"
    assert not any(t > t0 and f > 0 for t, f in plant.commands)


def test_a_swimmer_without_a_goal_moves_freely():
    """Only s2 of the pair has a goal: the plan serves it alone (s1 goes where it goes)."""
    fleet, planner = fleet_planner("pair")
    plant = FleetPlant([s.config for s in fleet.swimmers])
    record = run(planner, plant, [(0.0, [None, -0.4])], 300.0, dt=0.04,
                 until=lambda p: p.mode == "holding")
    assert planner.mode == "holding" and abs(record[-1][1][1] + 0.4) <= FLEET_TOLERANCE
    st = planner.status()
    assert math.isnan(st.swimmers[0].goal) and math.isnan(st.swimmers[0].distance_to_goal)
    assert planner.set_goals([None, None]) == [] and planner.mode == "idle"


def test_set_goals_checks_its_input():
    fleet, planner = fleet_planner("pair")
    with pytest.raises(ValueError):
        planner.set_goals([0.1])
    with pytest.raises(ValueError):
        planner.set_goals([0.1, math.inf])


def test_time_to_go_is_the_linear_program():
    """TimeToGo (the gauge of the velocity hull) = min sum t_k s.t. sum t_k u_k = e, t >= 0."""
    from scipy.optimize import linprog

    from swimmer_sim.control.policy import TimeToGo

    rng = np.random.default_rng(3)
    for n in (1, 2, 3):
        u = rng.normal(size=(30, n))
        if n == 1:
            u = np.abs(u)                          # one side only: the other is unreachable
        ttg = TimeToGo(u, np.ones(30))
        e = rng.normal(size=(n, 40))
        time, _ = ttg(e)
        for k in range(40):
            res = linprog(np.ones(30), A_eq=u.T, b_eq=e[:, k], bounds=(0, None),
                          method="highs")
            want = res.fun if res.status == 0 else math.inf
            assert time[k] == pytest.approx(want, rel=1e-6, abs=1e-9), (n, k)
    # a degenerate set (a line): off the line is unreachable beyond the tolerance
    line = np.array([[1.0, -1.0], [-2.0, 2.0]])
    ttg = TimeToGo(line, np.ones(2), perpendicular=0.01)
    time, _ = ttg(np.array([[1.0, 1.0, 1.005], [-1.0, 1.0, -0.995]]))
    assert time[0] == pytest.approx(1.0) and math.isinf(time[1]) and math.isfinite(time[2])


# ---------------------------------------------------------------------------------- liveness
def test_lost_contact_stops_and_a_restart_replans_keeping_what_was_learned():
    """The simulation dies while driving (lose_contact), a new one starts at t = 0, x = 0."""
    table = toy_table()
    planner = FleetPlanner(table, PlannerSettings(tolerance=0.03))
    plant = ToyPlant(lambda f: float(toy_step(f)))
    run(planner, plant, [(0.1, -10.0)], 1.2)
    assert planner.mode == "driving_backward"
    learned = planner.measured("step")
    assert learned                                        # steady cycles at 5 Hz measured
    commands = planner.lose_contact("stale: no odom for 2.1 s")
    status = planner.status()
    assert commands == [0.0] and status.mode == "stale" and status.level == 3
    assert status.reason == "stale: no odom for 2.1 s" and status.commanded_frequency == 0.0
    assert planner.lose_contact("again") == []           # once
    assert planner.on_odom(3.1, -1.0, 0.0) == [] and planner.mode == "stale"
    assert planner.on_cycle(3.0, -0.4, 0.5, 0.0) == [] and planner.cycles_seen == status.cycles
    assert planner.set_goal(-2.0) == [] and planner.mode == "stale" and planner.goal == -2.0
    commands = planner.restart("simulation restarted")
    assert commands == [] and planner.mode == "waiting"   # 0 Hz is in force already
    assert math.isnan(planner.status().position)
    assert planner.measured("step") == learned
    fresh = ToyPlant(lambda f: float(toy_step(f)))        # from t = 0 at x = 0
    record = run(planner, fresh, [], 20.0, until=lambda p: p.mode == "holding")
    assert planner.mode == "holding" and abs(x_end(record) + 2.0) <= 0.03
    assert fresh.commands[0][1] > 0 and fresh.commands[-1][1] == 0.0
    log = " ".join(e.text for e in planner.drain_log())
    assert "commanding 0 Hz" in log and "simulation restarted; replanning" in log


def test_a_restart_while_driving_stops_first():
    planner = FleetPlanner(toy_table(), PlannerSettings(tolerance=0.03))
    plant = ToyPlant(lambda f: float(toy_step(f)))
    run(planner, plant, [(0.1, -10.0)], 1.2)
    assert planner.commanded > 0
    assert planner.restart("simulation restarted") == [0.0]
    assert planner.mode == "waiting" and planner.goal == -10.0


def test_state_liveness_stale_resumed_restart():
    from swimmer_sim.control import StateLiveness

    with pytest.raises(ValueError):
        StateLiveness(1, 0.0)
    live = StateLiveness(1, stale_timeout=2.0)
    assert not live.check(100.0) and math.isnan(live.silent_for(100.0))   # never heard
    for k in range(50):                           # 50 Hz wall, sim time at half speed
        assert live.heard(0, k * 0.02, k * 0.01) is None
    last = 49 * 0.02
    assert live.timeout(0) == 2.0                 # 5 spacings of 0.02 s are less
    assert not live.check(last + 1.99) and not live.stale
    assert live.check(last + 2.01) and live.stale and live.stale_count == 1
    assert live.stale_since == last and live.silent_for(last + 2.5) == pytest.approx(2.5)
    assert not live.check(last + 3.0)             # reported once
    assert live.heard(0, last + 3.0, 0.5) == "resumed" and not live.stale   # time goes on
    assert live.heard(0, last + 3.02, 0.0) == "restart"                     # time went back
    assert live.restarts == 1 and live.restart_jump == (0.5, 0.0)
    assert live.heard(0, last + 3.04, None) is None                 # a cycle summary
    # a new simulation that ran past the old one's time before its first message arrived:
    # the caller knows it from the graph
    assert live.check(last + 6.0)
    assert live.heard(0, last + 7.0, 40.0) == "resumed"
    live.declare_restart(0)
    assert live.restarts == 2 and live.restart_jump == (0.0, 40.0)
    assert live.heard(0, last + 7.02, 40.01) is None


def test_state_liveness_slow_simulation_and_fleet_restart_counted_once():
    from swimmer_sim.control import StateLiveness

    live = StateLiveness(2, stale_timeout=2.0)
    for k in range(10):                           # one sample a second (real-time factor 0.01)
        live.heard(0, float(k), k * 0.01)
        live.heard(1, float(k), k * 0.01)
    assert live.timeout(0) == pytest.approx(5.0)
    assert not live.check(9.0 + 4.9) and live.check(9.0 + 5.1)
    assert live.heard(0, 20.0, 0.0) == "restart"
    assert live.heard(1, 20.0, 0.0) is None       # one clock: the other swimmer's stamps
    assert live.restarts == 1                     # were forgotten with it
    assert live.silent_swimmer(21.0) is None
