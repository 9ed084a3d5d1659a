"""Periodic steady state: closed forms, brute force, convergence, symmetry, accuracy grid."""

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from swimmer_sim.physics import (
    BIOFLUID_PRESETS,
    Inchworm,
    Linear,
    PowerLaw,
    ReciprocalGait,
    effective_reynolds,
    integrate_cycles,
    make_drag,
    periodic_orbit,
    preset,
    zero_re_net_displacement,
)

MASSES = 2.0 ** np.arange(-16, 7, 2)


def linear_orbit_closed_form(m1, period, mass_ratio=10.0, mu1=1.0, drag_ratio=0.1):
    """v0 and P' of eq. (linear_com): v' = -k v + b r'(t).

    k = (mu1 + mu2) / M and b = (mu2 m1 - mu1 m2) / M^2.
    The periodic solution starts at v0 = b int_0^T exp(-k (T - s)) r'(s) ds / (1 - exp(-k T)).
    """
    m2, mu2 = mass_ratio * m1, drag_ratio * mu1
    total = m1 + m2
    k = (mu1 + mu2) / total
    b = (mu2 * m1 - mu1 * m2) / total**2
    gait = ReciprocalGait(period)

    def integrand(s):
        return np.exp(-k * (period - s)) * gait.shape(s)[1]

    t_e = float(gait.expansion_time)
    forced = sum(quad(integrand, lo, hi, epsabs=0, epsrel=1e-13, limit=400)[0]
                 for lo, hi in [(0, t_e), (t_e, period)])
    return b * forced / -np.expm1(-k * period), np.exp(-k * period)


def test_linear_drag_has_zero_net_displacement_at_every_mass():
    orbit = periodic_orbit(Inchworm(Linear(), m1=MASSES), ReciprocalGait(1.0))
    assert np.all(np.abs(orbit.net_displacement_per_cycle) < 1e-10)


@pytest.mark.parametrize("m1", [2.0**-16, 2.0**-8, 1.0, 2.0**6])
def test_linear_orbit_matches_closed_form(m1):
    orbit = periodic_orbit(Inchworm(Linear(), m1=m1), ReciprocalGait(1.0))
    v0, slope = linear_orbit_closed_form(m1, 1.0)
    assert float(orbit.v0) == pytest.approx(v0, rel=1e-9, abs=1e-11)
    assert float(orbit.cycle_map_slope) == pytest.approx(slope, rel=1e-9, abs=1e-300)


def com_rhs(model, gait):
    def rhs(t, y):
        return [float(model.com_acceleration(y[0], gait.shape(t)[1])), y[0]]
    return rhs


@pytest.mark.parametrize("fluid,beta,m1,period", [
    ("power", 0.5, 2.0**-4, 1.0), ("power", 2.0, 2.0**-3, 1.0), ("synovial", None, 2.0**-4, 5.395),
])
def test_orbit_agrees_with_brute_force_integration_from_rest(fluid, beta, m1, period):
    model = Inchworm(make_drag(fluid, beta), m1=m1)
    gait = ReciprocalGait(period)
    orbit = periodic_orbit(model, gait)
    slope = float(orbit.cycle_map_slope)
    assert 0 < slope < 0.5
    n_cycles = int(np.ceil(np.log(1e-13) / np.log(slope)))  # transients decay like slope^n
    t_e = float(gait.expansion_time)
    v = 0.0
    for cycle in range(n_cycles):
        x = 0.0  # each cycle's displacement from its own start
        # One stroke at a time: the third derivative of r jumps at the join.
        for lo, hi in [(0.0, t_e), (t_e, period)]:
            sol = solve_ivp(com_rhs(model, gait), (cycle * period + lo, cycle * period + hi),
                            [v, x], method="DOP853", rtol=1e-12, atol=1e-14)
            v, x = sol.y[:, -1]
    assert x == pytest.approx(float(orbit.net_displacement_per_cycle), rel=1e-7)
    # The same from this package's own stepper, cycle by cycle from rest.
    cycles = integrate_cycles(model, gait, n_cycles, rtol=1e-12)
    assert float(cycles[-1].com_displacement) == pytest.approx(
        float(orbit.net_displacement_per_cycle), rel=1e-9)
    assert float(cycles[-1].com_velocity) == pytest.approx(float(orbit.v0), rel=1e-8, abs=1e-12)


def accuracy_cases():
    masses = 2.0 ** np.array([-16.0, -8.0, 0.0, 6.0])
    for name, params in BIOFLUID_PRESETS.items():
        yield name, preset(name), masses, params["lam"] * np.array([0.01, 1.0, 100.0])
    for beta in [0.25, 0.5, 2.0, 3.0]:
        yield f"power{beta}", PowerLaw(beta), masses, np.array([1.0])


#: Above this effective Reynolds number the cycle map's slope is 1 - O(1/Re) and rounding errors
#: are amplified by ~Re; the accuracy statement below is made up to it.
MAX_REYNOLDS = 1e5


@pytest.mark.slow
@pytest.mark.parametrize("label,drag,masses,periods", list(accuracy_cases()),
                         ids=[case[0] for case in accuracy_cases()])
def test_tightening_tolerances_100x_changes_net_by_less_than_1e9(label, drag, masses, periods):
    """The accuracy claim: |change| <= 1e-9 |net| + 1e-11 A (1e-11 m: double precision over a
    1 m stroke), for every case with Re <= 1e5."""
    model = Inchworm(drag, m1=masses[:, None])
    gait = ReciprocalGait(periods[None, :])
    default = periodic_orbit(model, gait).net_displacement_per_cycle
    tight = periodic_orbit(model, gait, rtol=1e-13).net_displacement_per_cycle
    reynolds = effective_reynolds(model, gait)
    bound = 1e-9 * np.abs(tight) + 1e-11 * 1.0
    ok = (np.abs(default - tight) <= bound) | (reynolds > MAX_REYNOLDS)
    assert ok.all(), (f"{label}: changes {np.abs(default - tight)[~ok]} at "
                      f"Re {reynolds[~ok]}, nets {tight[~ok]}")


@pytest.mark.parametrize("drag", [PowerLaw(0.5), PowerLaw(2.0), preset("synovial"),
                                  preset("blood_tapered")], ids=lambda d: d.describe()[:20])
def test_symmetric_gait_gives_zero_net_displacement_at_finite_mass(drag):
    model = Inchworm(drag, m1=2.0 ** np.array([-10.0, -4.0, 0.0]))
    gait = ReciprocalGait(1.0, contraction_ratio=1.0)
    orbit = periodic_orbit(model, gait)
    assert np.all(np.abs(orbit.net_displacement_per_cycle) < 1e-10)
    # ...whereas the paper's asymmetric gait moves (at these masses).
    moving = periodic_orbit(model, ReciprocalGait(1.0)).net_displacement_per_cycle
    assert np.all(np.abs(moving) > 1e-4)


def test_small_mass_orbit_tends_to_zero_re_limit():
    lam = BIOFLUID_PRESETS["synovial"]["lam"]
    gait = ReciprocalGait(lam)
    limit = float(zero_re_net_displacement(Inchworm(preset("synovial")), gait))
    nets = periodic_orbit(Inchworm(preset("synovial"), m1=2.0 ** np.array([-12.0, -14.0, -16.0])),
                          gait).net_displacement_per_cycle
    gaps = np.abs(nets - limit)
    assert np.all(np.diff(gaps) < 0)  # closer as the mass falls
    assert gaps[-1] < 1e-3 * abs(limit)


def test_batch_equals_single_orbits():
    masses = np.array([2.0**-12, 2.0**-3, 2.0**2])
    batch = periodic_orbit(Inchworm(PowerLaw(0.5), m1=masses), ReciprocalGait(1.0))
    for i, m1 in enumerate(masses):
        single = periodic_orbit(Inchworm(PowerLaw(0.5), m1=m1), ReciprocalGait(1.0))
        assert float(batch.net_displacement_per_cycle[i]) == float(
            single.net_displacement_per_cycle)


def test_reynolds_number_definition_for_linear_drag():
    model = Inchworm(Linear(), m1=0.5)
    # Re = tau / T with tau = M / (mu1 + mu2), the exact time constant of eq. (linear_com).
    assert float(effective_reynolds(model, ReciprocalGait(2.0))) == pytest.approx(5.5 / 1.1 / 2.0)


def test_shooting_terminates_where_the_residual_sits_above_the_noise_estimate():
    """Regression: power law 2 at m1 = 2^-6, 2^-5 kg (v0 ~ 3 m/s) once stalled at rtol 1e-11."""
    model = Inchworm(PowerLaw(2.0), m1=2.0 ** np.array([-6.0, -5.0]))
    tight = periodic_orbit(model, ReciprocalGait(1.0), rtol=1e-11)
    loose = periodic_orbit(model, ReciprocalGait(1.0), rtol=1e-9)
    np.testing.assert_allclose(tight.net_displacement_per_cycle,
                               loose.net_displacement_per_cycle, rtol=1e-7)


def test_bad_tolerance_is_refused():
    with pytest.raises(ValueError):
        periodic_orbit(Inchworm(Linear(), m1=1.0), ReciprocalGait(1.0), rtol=0.0)
