"""The paper's claims, asserted from numbers computed here (coarse grids; `make figures` runs the
full ones). Expected behaviour comes from the paper's qualitative statements or from closed
forms, never from numbers of earlier runs.

Set-up: the paper's (m2 = 10 m1, mu2 = mu1/10, amplitude 1 m, contraction 1/5 of expansion);
power laws at T = 1 s, the synovial Carreau-Yasuda preset at 0.1, 1, 10 lambda.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, optimize

from swimmer_sim.analysis import claims as cl
from swimmer_sim.physics import (
    Inchworm,
    Linear,
    PowerLaw,
    ReciprocalGait,
    periodic_orbit,
    preset,
    zero_re_net_displacement,
    zero_re_velocity,
)
from swimmer_sim.physics.atlas import direction_of, sign_changes

SETUP = cl.Setup()
EXPONENTS = np.arange(-20, 5, 2)  # m1 = 2^n kg
POWER_BETAS = (0.5, 0.75, 1.5, 2.0, 3.0)


@pytest.fixture(scope="module")
def power():
    return cl.power_sweeps(SETUP, POWER_BETAS, EXPONENTS)


@pytest.fixture(scope="module")
def carreau():
    return cl.carreau_sweep(SETUP, EXPONENTS)


@pytest.fixture(scope="module")
def linear():
    return cl.linear_sweep(SETUP, np.arange(-20, 5, 4))


def net_row(sw):
    return sw.net_displacement_per_cycle[0]


# --- (a) linear drag ------------------------------------------------------------------------


def test_a_linear_drag_has_zero_net_displacement_at_every_mass(linear, power):
    check = cl.check_linear_zero(linear, SETUP)
    assert check.ok, check.summary
    # "zero" is meaningful: the same masses in a beta = 0.5 fluid move by >= 1e5 times more.
    assert np.max(np.abs(net_row(linear))) < 1e-5 * np.max(np.abs(net_row(power[0.5])))


def test_a_linear_motility_map_is_the_papers_closed_form():
    model = SETUP.model(Linear(), 2.0**-3)
    a = (model.mu2 * model.m1 - model.mu1 * model.m2) / ((model.mu1 + model.mu2)
                                                        * model.total_mass)
    assert float(zero_re_velocity(model, 1.7)) == pytest.approx(1.7 * float(a), rel=1e-12)


@pytest.mark.parametrize("beta", [1.0, 0.5, 2.0])
def test_a_orbit_approaches_the_motility_map_as_re_decreases(beta):
    drag = Linear() if beta == 1.0 else PowerLaw(beta)
    check = cl.check_motility_convergence(SETUP, drag, (-12, -8, -4, 0))
    assert check.ok, check.summary
    dev = dict(zip(check.numbers["exponents"], check.numbers["deviation"], strict=True))
    assert dev[-12] < dev[-8] < dev[-4] < dev[0]


def test_power_law_motility_slope_is_not_the_captions_linear_a():
    """For beta != 1 the zero-Re map is x' = kappa r', kappa = (rho m1 - m2)/(M(1 + rho)),
    rho = (mu2/mu1)^(1/beta) (solving mu1 |kappa + m2/M|^beta = mu2 |kappa - m1/M|^beta):
    linear in r', but not the caption's A (which is the beta = 1 value)."""
    for beta in (0.5, 2.0):
        model = SETUP.model(PowerLaw(beta), 1.0)
        rho = (model.mu2 / model.mu1) ** (1.0 / beta)
        kappa = (rho * model.m1 - model.m2) / (model.total_mass * (1.0 + rho))
        rdot = np.array([-3.0, -0.2, 0.5, 4.0])
        assert np.allclose(zero_re_velocity(model, rdot), kappa * rdot, rtol=1e-12)
        assert abs(kappa - float(model.linear_motility_coefficient())) > 0.05


# --- (b) power laws: large-mass motion, vanishing at small mass, opposite directions ---------


def test_b_power_laws_move_at_large_mass_and_stop_as_mass_vanishes(power):
    check = cl.check_power_limits(power, SETUP, betas=(0.5, 2.0))
    assert check.ok, check.summary
    for beta in (0.5, 2.0):
        net = np.abs(net_row(power[beta]))
        assert net[-1] > 0.1 * SETUP.amplitude  # "net motion is produced" at large mass
        assert net[0] < 1e-3 * net[-1]  # -> 0 as the mass -> 0
        small = EXPONENTS <= -8
        assert np.all(np.diff(net[small]) > 0)  # monotone approach to zero


def test_b_opposite_directions_below_and_above_beta_1(power):
    check = cl.check_power_directions(power, SETUP)
    assert check.ok, check.summary
    assert np.all(net_row(power[0.5]) < 0) and np.all(net_row(power[2.0]) > 0)
    assert direction_of(net_row(power[0.5])[-1]) == -direction_of(net_row(power[2.0])[-1])


def test_b_more_motion_further_from_beta_1(power):
    check = cl.check_power_more_motion(power)
    assert check.ok, check.summary


def test_power_law_results_depend_on_mass_and_period_only_through_m_t_beta_minus_2():
    """Rescaling time by T in eq. dynamics_com: net(m1, T) = net(m1 T^(beta-2), 1 s)."""
    for beta, period in ((0.5, 0.3), (2.5, 3.0)):
        a = periodic_orbit(SETUP.model(PowerLaw(beta), 2.0**-5), SETUP.gait(period))
        b = periodic_orbit(SETUP.model(PowerLaw(beta), 2.0**-5 * period ** (beta - 2.0)),
                           SETUP.gait(1.0))
        assert float(a.net_displacement_per_cycle) == pytest.approx(
            float(b.net_displacement_per_cycle), rel=1e-7)


# --- (c) small-mass power law ---------------------------------------------------------------


def test_c_small_mass_trend_is_a_stable_positive_power_of_m1(power):
    check = cl.check_small_mass_slopes({b: power[b] for b in (0.5, 0.75, 1.5, 2.0)},
                                       window=(-20.0, -14.0), max_rel_spread=0.1)
    assert check.ok, check.summary
    for row in check.numbers["betas"].values():
        assert row["slope"] > 0
        assert row["local_min"] > 0
        assert (row["local_max"] - row["local_min"]) < 0.2 * row["slope"]


def test_power_laws_obey_the_scallop_theorem_at_zero_re():
    check = cl.check_zero_re_scallop(SETUP, (0.3, 0.5, 1.0, 2.0, 3.0))
    assert check.ok, check.summary


# --- (d) Carreau-Yasuda at small mass -------------------------------------------------------


def _independent_zero_re_net(model: Inchworm, gait: ReciprocalGait) -> float:
    """int_0^T A(r'(t)) dt with A from a bracketed root of the force balance (scipy only)."""
    drag = model.drag

    def velocity(t):
        rdot = float(gait.shape_rate_at_phase(t / float(gait.period)))
        if rdot == 0.0:
            return 0.0

        def balance(v):
            return float(model.mu1 * drag.eta(v + model.lever1 * rdot)
                         + model.mu2 * drag.eta(v - model.lever2 * rdot))

        a1, a2 = -float(model.lever1) * rdot, float(model.lever2) * rdot
        return optimize.brentq(balance, min(a1, a2), max(a1, a2), xtol=1e-15, rtol=1e-14)

    t_e = float(gait.expansion_time)
    total = 0.0
    for lo, hi in ((0.0, t_e), (t_e, float(gait.period))):
        total += integrate.quad(velocity, lo, hi, epsabs=1e-13, epsrel=1e-11, limit=200)[0]
    return total


def test_d_zero_re_limit_matches_an_independent_quadrature():
    model = SETUP.model(preset("synovial"))
    for period in SETUP.carreau_periods:
        gait = SETUP.gait(period)
        assert float(zero_re_net_displacement(model, gait)) == pytest.approx(
            _independent_zero_re_net(model, gait), rel=1e-6)


def test_d_carreau_net_stays_nonzero_and_tends_to_the_zero_re_value(carreau):
    check = cl.check_carreau_limit(carreau, SETUP)
    assert check.ok, check.summary
    for i in range(len(SETUP.period_multiples)):
        net, zero = carreau.net_displacement_per_cycle[i], carreau.zero_re_net_displacement[i]
        assert abs(zero) > 1e-3 * SETUP.amplitude
        err = np.abs(net - zero)
        assert err[0] < 1e-2 * abs(zero)
        assert err[0] < err[np.flatnonzero(EXPONENTS == -14)[0]]  # converging as m1 -> 0


def test_d_small_mass_displacement_is_largest_near_lambda(carreau):
    check = cl.check_carreau_periods(carreau, SETUP, grid_points=41)
    assert check.ok, check.summary
    small = np.abs(carreau.net_displacement_per_cycle[:, 0])
    assert np.argmax(small) == list(SETUP.period_multiples).index(1.0)


# --- (e) direction switching by frequency ----------------------------------------------------


def test_e_intermediate_mass_switches_direction_with_period(carreau):
    check = cl.check_direction_switch(carreau, SETUP, n=-8)
    assert check.ok, check.summary
    assert check.numbers["net_lambda"] * check.numbers["net_fast"] < 0


# --- (f) sign reversals along the mass axis -------------------------------------------------


def test_f_carreau_reverses_at_larger_mass_for_larger_period(carreau):
    check = cl.check_carreau_reversals(carreau, SETUP, refine=False)
    assert check.ok, check.summary
    firsts = [row["reversal_m1"][0] for row in check.numbers["rows"]]
    assert firsts[0] < firsts[1] < firsts[2]
    reynolds = [row["reynolds"][0] for row in check.numbers["rows"]]
    assert reynolds[0] < reynolds[1] < reynolds[2]  # "at higher Re for larger periods"
    # The reversal is from forward (zero-Re side) to backward (inertial side).
    for i in range(3):
        net = carreau.net_displacement_per_cycle[i]
        assert net[0] > 0 and net[-1] < 0


def test_f_power_laws_with_beta_above_1_do_not_reverse(power):
    """The paper reports reversals for beta > 1; the model shows none over 2^-20 .. 2^4 kg
    (this pins the computed behaviour; the evidence is in docs/RESULTS.md)."""
    above = {b: power[b] for b in POWER_BETAS if b > 1}
    check = cl.check_power_reversals(above, SETUP)
    assert not check.ok
    for beta, sw in above.items():
        net = net_row(sw)
        assert len(sign_changes(net, SETUP.zero_tol)) == 0, beta
        assert np.all(net > 0), beta
        assert np.all(np.diff(np.abs(net)) > 0), beta  # no trough either


# --- symmetric gait ---------------------------------------------------------------------------


def test_symmetric_gait_gives_zero_net_for_every_drag_law():
    drags = {"newtonian": Linear(), "beta=0.5": PowerLaw(0.5), "beta=2": PowerLaw(2.0),
             "synovial": preset("synovial")}
    check = cl.check_symmetric_gait(SETUP, drags, (-12, -4, 0, 4))
    assert check.ok, check.summary
    for row in check.numbers["rows"].values():
        assert row["max_abs_symmetric"] <= SETUP.zero_tol
    # The 1/5 gait moves in the nonlinear fluids, so the zero above is the symmetry's doing.
    for name in ("beta=0.5", "beta=2", "synovial"):
        assert check.numbers["rows"][name]["max_abs_asymmetric"] > 1e-2


def test_symmetric_gait_velocity_is_half_period_antisymmetric():
    """v(t + T/2) = -v(t) on the orbit (the reason for the zero above)."""
    model = SETUP.model(preset("synovial"), 2.0**-4)
    gait = SETUP.gait(SETUP.lam, contraction_ratio=1.0)
    loop = cl.orbit_loop(model, gait, samples=201)
    v = loop["v"]
    half = 100
    assert np.allclose(v[half:], -v[:half + 1], atol=1e-7 * np.max(np.abs(v)))
    rdot = loop["rdot"]
    assert np.allclose(rdot[half:], -rdot[:half + 1], atol=1e-9 * np.max(np.abs(rdot)))


def test_periodic_orbit_is_attracting(power, carreau):
    check = cl.check_cycle_map([carreau, *power.values()])
    assert check.ok, check.summary


def test_from_rest_runs_settle_on_the_orbit_at_small_mass(power):
    model = SETUP.model(PowerLaw(2.0), 2.0**-8)
    d = cl.from_rest_displacements(model, SETUP.gait(1.0), 6)
    orbit = periodic_orbit(model, SETUP.gait(1.0))
    assert d[-1] == pytest.approx(float(orbit.net_displacement_per_cycle), rel=1e-6)
    assert math.copysign(1, d[0]) != math.copysign(1, d[-1])  # the first cycle goes backward
