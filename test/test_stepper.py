"""SwimmerStepper: cycle-boundary switching, steady state, holds, reset, determinism."""

import math

import numpy as np
import pytest

from swimmer_sim.physics import Inchworm, ReciprocalGait, make_drag, periodic_orbit
from swimmer_sim.physics.stepper import SwimmerStepper

LAMBDA_SYNOVIAL = 5.395


def synovial(m1=2.0**-8):
    return Inchworm(make_drag("synovial"), m1=m1)


def test_frequency_change_lands_on_cycle_boundary_and_shape_stays_c2():
    f1, f2 = 1.0, 2.5
    stepper = SwimmerStepper(synovial(), frequency=f1)
    stepper.advance_to(0.4)                     # mid-cycle
    stepper.request_frequency(f2)
    assert stepper.frequency == f1 and stepper.requested_frequency == f2
    assert stepper.next_boundary == pytest.approx(1.0)
    eps = 1e-4
    times = np.array([0.5, 1.0 - eps, 1.0, 1.0 + eps, 1.2, 1.4 - eps, 1.4, 1.4 + eps])
    samples, cycles = stepper.advance(times)
    assert [c.period for c in cycles] == [pytest.approx(1.0), pytest.approx(0.4)]
    assert cycles[1].start_time == pytest.approx(1.0)
    assert stepper.frequency == f2
    # Next to a boundary every stroke is a quintic with r = r' = r'' = 0 at its ends: with u the
    # distance over the shortest stroke time, |r| <= 10 u^3 A, |r'| <= 30 u^2 A / t,
    # |r''| <= 60 u A / t^2, so r, r', r'' are continuous (C2) across the change of period.
    t_min = min(1.0 / f1, 1.0 / f2) / 6.0
    u = eps / t_min
    for k in (1, 2, 3, 5, 6, 7):
        assert abs(samples.shape[k]) <= 10 * u**3 * 1.01
        assert abs(samples.shape_rate[k]) <= 30 * u**2 / t_min * 1.01
        assert abs(samples.shape_accel[k]) <= 60 * u / t_min**2 * 1.01
    assert samples.shape[2] == 0 and samples.shape_rate[2] == 0 and samples.shape[6] == 0
    # the shape of the second cycle is the 2.5 Hz gait, from its own start
    gait2 = ReciprocalGait(0.4)
    r, rd, rdd = gait2.shape(np.array([0.2]))
    assert samples.shape[4] == pytest.approx(r[0], rel=1e-12)
    assert samples.shape_rate[4] == pytest.approx(rd[0], rel=1e-12)


def test_steady_displacement_matches_periodic_orbit():
    model = synovial()
    f = 1.0 / LAMBDA_SYNOVIAL
    orbit = periodic_orbit(model, ReciprocalGait(1.0 / f))
    stepper = SwimmerStepper(model, frequency=f)
    cycles = []
    for _ in range(4):
        cycles += stepper.advance_to(stepper.next_boundary)
    assert len(cycles) == 4 and stepper.time == cycles[-1].end_time
    net = float(orbit.net_displacement_per_cycle)
    for cycle in cycles[2:]:   # the cycle map slope is ~0: transients gone after 2 cycles
        assert cycle.displacement == pytest.approx(net, rel=1e-6)
        assert cycle.mean_speed == pytest.approx(net * f, rel=1e-6)
    # the position is the sum of the cycles' displacements
    x = stepper.state().position[0]
    assert x == pytest.approx(sum(c.displacement for c in cycles), rel=1e-9, abs=1e-12)


def test_steady_displacement_stiff_mass():
    model = synovial(2.0**-14)
    f = 1.0 / LAMBDA_SYNOVIAL
    orbit = periodic_orbit(model, ReciprocalGait(1.0 / f))
    stepper = SwimmerStepper(model, frequency=f)
    cycles = stepper.advance_to(3 / f + 1e-6)
    assert cycles[-1].displacement == pytest.approx(float(orbit.net_displacement_per_cycle),
                                                    rel=1e-6)


def test_cycle_cache_agrees_with_integrating_every_cycle():
    model = Inchworm(make_drag("blood_tapered"), m1=2.0**-6)   # cycle-map slope 0.37
    f = 1.0 / 3.313
    cached = SwimmerStepper(model, frequency=f, cycle_cache=True)
    plain = SwimmerStepper(model, frequency=f, cycle_cache=False)
    a, b = cached.advance_to(40 / f + 1e-6), plain.advance_to(40 / f + 1e-6)
    assert len(a) == len(b) == 40
    assert cached.cache_hits > 0 and plain.cache_hits == 0
    assert cached.cycles_integrated < 30
    for ca, cb in zip(a, b, strict=True):
        assert ca.displacement == pytest.approx(cb.displacement, rel=1e-11)
        assert ca.end_velocity == pytest.approx(cb.end_velocity, rel=1e-11)
    orbit = periodic_orbit(model, ReciprocalGait(1.0 / f))
    assert a[-1].displacement == pytest.approx(float(orbit.net_displacement_per_cycle),
                                               rel=1e-6)


def test_zero_frequency_finishes_cycle_then_coasts_and_decays():
    # Newtonian drag: during the hold M v' = -(mu1 + mu2) v exactly.
    model = Inchworm(make_drag("newtonian"), m1=2.0**-4)
    stepper = SwimmerStepper(model, frequency=2.0)
    stepper.advance_to(0.2)
    stepper.request_frequency(0.0)
    assert not stepper.holding                  # the cycle in progress finishes
    cycles = stepper.advance_to(0.5)
    assert len(cycles) == 1 and cycles[0].period == pytest.approx(0.5)
    assert stepper.holding and stepper.frequency == 0.0
    v_end, x_end = cycles[0].end_velocity, cycles[0].start_position + cycles[0].displacement
    assert abs(v_end) > 1e-3
    times = 0.5 + np.linspace(0.0, 3.0, 31)
    samples, more = stepper.advance(times)
    assert more == []
    assert np.all(samples.shape == 0) and np.all(samples.shape_rate == 0)
    rate = (model.mu1 + float(model.mu2)) / float(model.total_mass)
    expected_v = v_end * np.exp(-rate * (times - 0.5))
    expected_x = x_end + v_end / rate * (1.0 - np.exp(-rate * (times - 0.5)))
    np.testing.assert_allclose(samples.velocity, expected_v, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(samples.position, expected_x, rtol=1e-9, atol=1e-9)
    assert np.all(np.diff(np.abs(samples.velocity)) <= 0)    # decays
    # the force holding r = 0 while coasting is the plant inversion with r' = r'' = 0
    np.testing.assert_allclose(samples.force,
                               model.actuator_force(samples.velocity, 0.0, 0.0), rtol=1e-12)


def test_frequency_during_hold_starts_cycle_at_once():
    stepper = SwimmerStepper(synovial(), frequency=0.0)
    samples, _ = stepper.advance(np.linspace(0.0, 0.37, 10))
    assert np.all(samples.position == 0) and np.all(samples.velocity == 0)
    stepper.request_frequency(2.0)
    assert stepper.cycle_start_time == pytest.approx(0.37)
    assert stepper.phase == 0.0 and stepper.frequency == 2.0
    cycles = stepper.advance_to(0.37 + 0.5)
    assert len(cycles) == 1 and cycles[0].start_time == pytest.approx(0.37)


def test_bad_frequency_is_refused_and_changes_nothing():
    stepper = SwimmerStepper(synovial(), frequency=1.0)
    stepper.advance_to(0.3)
    for bad in (math.nan, math.inf, -math.inf, -1.0, "fast", None):
        with pytest.raises(ValueError):
            stepper.request_frequency(bad)
        assert stepper.requested_frequency == 1.0 and stepper.frequency == 1.0
    assert stepper.next_boundary == pytest.approx(1.0)


def test_reset_returns_to_rest_at_phase_zero():
    model = synovial()
    stepper = SwimmerStepper(model, frequency=1.0)
    stepper.advance_to(2.3)
    assert stepper.cycles_completed == 2
    stepper.reset()
    state = stepper.state()
    assert state.position[0] == 0.0 and state.velocity[0] == 0.0 and state.shape[0] == 0.0
    assert stepper.phase == 0.0 and stepper.cycle_start_time == pytest.approx(2.3)
    assert stepper.cycles_completed == 0
    cycles = stepper.advance_to(3.3)
    fresh = SwimmerStepper(model, frequency=1.0).advance_to(1.0)
    assert cycles[0].index == 0 and cycles[0].start_time == pytest.approx(2.3)
    assert cycles[0].displacement == fresh[0].displacement      # same cycle from rest
    # reset during a hold stays at rest
    stepper.request_frequency(0.0)
    stepper.advance_to(5.0)
    stepper.reset()
    assert stepper.holding and stepper.state().velocity[0] == 0.0


def _scripted_run(stepper, sample_times, script):
    """Sample at ``sample_times``, applying ``script`` {time: frequency} exactly at its time."""
    out, cycles = [], []
    pending = sorted(script.items())
    times = np.asarray(sample_times)
    i = 0
    for t_cmd, f in [*pending, (math.inf, None)]:
        j = int(np.searchsorted(times, t_cmd, side="left"))
        if j > i:
            samples, done = stepper.advance(times[i:j])
            out.append(samples)
            cycles += done
        i = j
        if f is None:
            break
        cycles += stepper.advance_to(t_cmd)
        stepper.request_frequency(f)
    return out, cycles


def test_deterministic_whatever_the_sampling():
    model = synovial()
    script = {0.25: 1.5, 1.9: 0.0, 3.05: 3.0, 4.2: 2.0}
    fine = np.round(np.arange(0, 6.0, 0.01), 12)
    coarse = fine[::7]
    a_out, a_cycles = _scripted_run(SwimmerStepper(model, frequency=0.0), fine, script)
    b_out, b_cycles = _scripted_run(SwimmerStepper(model, frequency=0.0), coarse, script)
    assert [c.start_time for c in a_cycles] == [c.start_time for c in b_cycles]
    assert [c.displacement for c in a_cycles] == [c.displacement for c in b_cycles]
    a = {name: np.concatenate([getattr(s, name) for s in a_out]) for name in
         ("time", "position", "velocity", "shape", "force")}
    b = {name: np.concatenate([getattr(s, name) for s in b_out]) for name in
         ("time", "position", "velocity", "shape", "force")}
    idx = np.searchsorted(a["time"], b["time"])
    np.testing.assert_array_equal(a["time"][idx], b["time"])
    for name in ("position", "velocity", "shape", "force"):
        np.testing.assert_array_equal(a[name][idx], b[name])   # bit for bit
    # the 0 command finished its cycle (1.5 Hz from 1.0 s, so a boundary at 2.333 s) then held;
    # 3 Hz at 3.05 s started a cycle at once; 2 Hz at 4.2 s waited for the boundary at 4.3833
    starts = [round(c.start_time, 6) for c in a_cycles]
    assert starts[:3] == [0.25, round(0.25 + 1 / 1.5, 6), round(0.25 + 2 / 1.5, 6)]
    assert round(3.05, 6) in starts
    after = [c for c in a_cycles if c.start_time > 4.2]
    assert after[0].start_time == pytest.approx(3.05 + 4 / 3.0)
    assert after[0].period == pytest.approx(0.5)


def test_model_change_waits_for_boundary():
    stepper = SwimmerStepper(synovial(), frequency=1.0)
    stepper.advance_to(0.5)
    heavy = synovial(2.0**-2)
    stepper.set_model(heavy)
    assert stepper.model.m1 == 2.0**-8
    stepper.advance_to(1.5)
    assert stepper.model.m1 == 2.0**-2


def test_advance_refuses_going_back():
    stepper = SwimmerStepper(synovial(), frequency=1.0)
    stepper.advance_to(0.5)
    with pytest.raises(ValueError):
        stepper.advance(np.array([0.4]))
