"""Periodic steady state: closed forms, brute force, frozen reference, convergence, symmetry."""

import json
from pathlib import Path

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


#: Points of a 10^5-orbit sweep (power law, beta 0.5, Re ~ 0.008) where the cycle map's slope is
#: 0 and Newton shooting once alternated between two step grids whose end velocities differ by
#: 8e-12 m/s (the adaptive steps' noise, above rtol where the cycle ends on the kink). They are
#: collocated (kinked) now; the check against cycles from rest stays.
@pytest.mark.parametrize("m1,frequency", [(0.0257, 0.0572), (0.1119, 0.02154), (0.3209, 0.01072)])
def test_orbit_converges_where_shooting_step_selection_noise_exceeded_the_tolerance(m1,
                                                                                  frequency):
    model = Inchworm(PowerLaw(0.5), m1=m1)
    gait = ReciprocalGait(1.0 / frequency)
    orbit = periodic_orbit(model, gait)
    assert float(orbit.cycle_map_slope) < 1e-6
    # The slope is ~0: the second cycle from rest is already the periodic one.
    cycles = integrate_cycles(model, gait, 2, rtol=1e-12)
    assert float(orbit.net_displacement_per_cycle) == pytest.approx(
        float(cycles[-1].com_displacement), rel=1e-9)


REFERENCE = json.loads((Path(__file__).parent / "data" / "orbit_reference.json").read_text())

#: Above this effective Reynolds number the cycle map's slope is 1 - O(1/Re) and rounding errors
#: are amplified by ~Re; the accuracy statement below is made up to it.
MAX_REYNOLDS = 1e5


def reference_rows(section):
    rows = REFERENCE[section]
    if section == "maps":
        rows = [row for case in rows for row in case["rows"]]
    return [row for row in rows if row["reynolds"] <= MAX_REYNOLDS]


def batch_of(rows):
    """One batched model and gait for frozen rows of one fluid (and beta)."""
    first = rows[0]
    column = {key: np.array([row[key] for row in rows]) for key in first if key != "fluid"}
    model = Inchworm(make_drag(first["fluid"], first["beta"]), m1=column["m1"],
                     mass_ratio=column["mass_ratio"], mu1=column["mu1"],
                     drag_ratio=column["drag_ratio"])
    return model, ReciprocalGait(column["period"], column["amplitude"],
                                 column["contraction_ratio"])


def by_fluid(rows):
    groups = {}
    for row in rows:
        groups.setdefault((row["fluid"], row["beta"]), []).append(row)
    return groups


def contract(net, amplitude):
    """The accuracy claim: 1e-9 |net| + 1e-11 A (double precision over a 1 m stroke)."""
    return 1e-9 * np.abs(net) + 1e-11 * amplitude


@pytest.mark.slow
@pytest.mark.parametrize("section", ["accuracy", "bench", "mixed", "maps"])
def test_orbits_agree_with_the_frozen_tight_reference(section):
    """Every frozen orbit (the grid of the accuracy claim, the benchmark grid, the direction
    maps and 200 random designs; Re <= 1e5) within 1e-9 |net| + 1e-11 A of the reference, whose
    own uncertainty (its change from rtol 1e-12 to 1e-13, ``reference_spread``) is allowed for:
    it exceeds the claim only where Re approaches 1e5."""
    for (fluid, beta), rows in by_fluid(reference_rows(section)).items():
        model, gait = batch_of(rows)
        net = periodic_orbit(model, gait).net_displacement_per_cycle
        ref = np.array([row["net_displacement_per_cycle"] for row in rows])
        spread = np.array([row["reference_spread"] for row in rows])
        bound = contract(ref, gait.amplitude) + 2 * spread
        bad = np.abs(net - ref) > bound
        assert not bad.any(), (f"{fluid} {beta}: {np.abs(net - ref)[bad]} > {bound[bad]} at "
                               f"m1 {model.m1[bad]}, T {gait.period[bad]}")


@pytest.mark.slow
@pytest.mark.parametrize("section", ["accuracy", "mixed"])
def test_tightening_the_tolerance_100x_changes_net_by_less_than_the_claim(section):
    for (fluid, beta), rows in by_fluid(reference_rows(section)).items():
        model, gait = batch_of(rows)
        default = periodic_orbit(model, gait).net_displacement_per_cycle
        tight = periodic_orbit(model, gait, rtol=1e-11).net_displacement_per_cycle
        bound = contract(tight, gait.amplitude)
        bad = np.abs(default - tight) > bound
        assert not bad.any(), (f"{fluid} {beta}: {np.abs(default - tight)[bad]} > {bound[bad]}")


@pytest.mark.slow
@pytest.mark.parametrize("beta", [0.25, 0.4, 0.5, 0.75])
def test_tightening_100x_on_random_designs_at_large_re(beta):
    """Seeded random designs at Re 1e3 to 1e5, where the cycle map amplifies an end-value
    error by 1 / (1 - P') ~ Re and the frozen sets have few power laws: the tightening part
    of the claim, per design."""
    rng = np.random.default_rng(round(100 * beta))
    n = 40
    model = Inchworm(PowerLaw(beta), m1=2.0 ** rng.uniform(6, 11, n),
                     mass_ratio=10 ** rng.uniform(-1, 1.3, n),
                     drag_ratio=10 ** rng.uniform(-1.3, 0.8, n))
    gait = ReciprocalGait(10 ** rng.uniform(-1.5, -0.4, n), 1.0, 10 ** rng.uniform(-1, 0.5, n))
    default = periodic_orbit(model, gait)
    tight = periodic_orbit(model, gait, rtol=1e-11).net_displacement_per_cycle
    within = (default.reynolds >= 1e3) & (default.reynolds <= MAX_REYNOLDS)
    assert within.sum() >= 20
    bad = within & (np.abs(default.net_displacement_per_cycle - tight) > contract(tight, 1.0))
    assert not bad.any(), (default.reynolds[bad], np.abs(default.net_displacement_per_cycle
                                                          - tight)[bad] / contract(tight, 1.0)[bad])


@pytest.mark.parametrize("beta,m1,period,mass_ratio,drag_ratio,contraction_ratio,reynolds", [
    # Re 4e4 to 9e4: pieces at the body-velocity zeros passed their checks at rtol 1e-9 with an
    # end-value error the cycle map amplifies by 1 / (1 - P') ~ 1e4 (606, 15, 11 and 3.7
    # times the claim off)
    (0.25, 1012.0, 0.1376, 0.1095, 0.07529, 0.4967, (1e4, MAX_REYNOLDS)),
    (0.25, 368.6, 0.3518, 7.324, 0.07901, 0.1325, (1e4, MAX_REYNOLDS)),
    (0.4, 394.3, 0.04992, 0.2363, 2.39, 1.421, (1e4, MAX_REYNOLDS)),
    (0.25, 620.2, 0.1941, 15.39, 3.363, 0.1018, (1e4, MAX_REYNOLDS)),
    # solved ``kinked`` (no breakpoints at the body-velocity zeros), 59 and 54 times off: a
    # piece across a crossing passed because the drag slope next to the zero counted as the
    # whole piece's stiffness (Re 0.20) or because it was short (Re 0.49)
    (0.2, 25.628300840886844, 10.347559448478865, 0.032054179067302874, 0.6860182525328888,
     0.315573900487627, (0.1, 0.5)),
    (0.2, 2.4298297703826397, 16.53012621163823, 10.052011808658895, 0.2915446083329191,
     1.3669935625158132, (0.1, 0.5)),
    # Re 1.2e3, 1 - P' = 1.4e-3, 1.7 times off: a piece that had passed its quadrature check
    # with a factor 2 to spare kept that result on the next pass, while the pieces refined
    # elsewhere moved its values by up to 1 / (1 - P') times their own error
    (0.3, 10.22, 0.03811, 0.04681, 3.603, 0.4396, (1e3, MAX_REYNOLDS)),
])
def test_tightening_100x_on_random_designs_that_missed_the_claim(
        beta, m1, period, mass_ratio, drag_ratio, contraction_ratio, reynolds):
    """Seeded random designs whose net at rtol 1e-9 was off its rtol 1e-11 result (which
    agreed with shooting at rtol 1e-13) by more than the claim, each for its reason above."""
    model = Inchworm(PowerLaw(beta), m1=m1, mass_ratio=mass_ratio, drag_ratio=drag_ratio)
    gait = ReciprocalGait(period, 1.0, contraction_ratio)
    default = periodic_orbit(model, gait)
    assert reynolds[0] < float(default.reynolds) <= reynolds[1]
    tight = float(periodic_orbit(model, gait, rtol=1e-11).net_displacement_per_cycle)
    assert abs(float(default.net_displacement_per_cycle) - tight) <= contract(tight, 1.0)


@pytest.mark.parametrize("fluid,beta,m1,period", [
    ("synovial", None, 2.0**-8, 5.395), ("synovial", None, 1.0, 0.2), ("power", 2.0, 2.0**-4, 1.0),
    ("power", 0.5, 1.0, 1.0), ("blood_tapered", None, 2.0**-12, 3.313),
    # where the error estimates counted rounding in the departures from where Newton started,
    # and the meshes parted at a piece estimated at 0.99 of its allowance (up to 1.7e-9 off)
    ("synovial", None, 2.0**-4, 0.11158839925077492), ("synovial", None, 1.0, 0.334048498),
    ("synovial", None, 64.0, 0.05395),
])
def test_result_does_not_depend_on_the_first_guess(fluid, beta, m1, period):
    model = Inchworm(make_drag(fluid, beta), m1=m1)
    gait = ReciprocalGait(period)
    auto = periodic_orbit(model, gait)
    scale = float(gait.amplitude / gait.period)
    for guess in (-2.0 * scale, 0.0, 0.7 * scale):
        other = periodic_orbit(model, gait, v0_guess=guess)
        assert float(other.net_displacement_per_cycle) == pytest.approx(
            float(auto.net_displacement_per_cycle), rel=1e-12, abs=1e-15)
        assert float(other.v0) == pytest.approx(float(auto.v0), rel=1e-12, abs=1e-15 * scale)


@pytest.mark.parametrize("beta,m1", [(0.25, 1.0), (0.25, 2.0**6), (0.5, 2.0**-4)])
def test_a_wild_first_guess_gives_the_orbit_not_another_solution(beta, m1):
    """A guess 50 stroke speeds off: Newton's method from it settled on values of 1e17 m/s
    at beta 0.25, m1 = 1 kg (reported converged); the orbit must come out all the same,
    within the accuracy claim (the departures from a far-off guess keep less precision)."""
    model = Inchworm(PowerLaw(beta), m1=m1)
    gait = ReciprocalGait(1.0)
    auto = float(periodic_orbit(model, gait).net_displacement_per_cycle)
    for guess in (-50.0, 5.0, 50.0):
        net = float(periodic_orbit(model, gait, v0_guess=guess).net_displacement_per_cycle)
        assert abs(net - auto) <= contract(auto, 1.0), (guess, net, auto)


@pytest.mark.parametrize("fluid", ["power", "synovial_ha"])
def test_the_shooting_fallback_alone_finds_the_frozen_orbits_within_the_claim(monkeypatch,
                                                                             fluid):
    """Collocation made to fail everywhere: shooting must still give every frozen orbit of the
    accuracy grid and the random sample (here the power laws, and the fluid where a looser
    shooting tolerance missed the claim by most, 5.8x at Re 62). It froze its step grid on the
    second cycle from rest, far from the orbit, and stopped where Newton on that grid stopped
    gaining: beta 0.25 at m1 = 1 kg (Re 44) came out 1.7 m for 0.6 m, reported converged."""
    from swimmer_sim.physics import _collocation

    solve = _collocation.solve_orbits

    def collocation_fails(*args):
        solve(*args)
        args[-1][:, :3] = 0.0
        args[-1][:, 3] = _collocation.STATUS_NO_NEWTON

    monkeypatch.setattr(_collocation, "solve_orbits", collocation_fails)
    rows = [row for section in ("accuracy", "mixed") for row in reference_rows(section)
            if row["fluid"] == fluid]
    assert len(rows) >= 30
    for group in by_fluid(rows).values():
        model, gait = batch_of(group)
        orbit = periodic_orbit(model, gait)
        for row, net, v0 in zip(group, orbit.net_displacement_per_cycle, orbit.v0,
                                strict=True):
            ref = row["net_displacement_per_cycle"]
            bound = contract(ref, row["amplitude"]) + 2 * row["reference_spread"]
            assert abs(net - ref) <= bound, (row, abs(net - ref) / bound)
            assert v0 == pytest.approx(row["v0"], rel=1e-7, abs=1e-11 * row["amplitude"])


@pytest.mark.parametrize("beta,log2_m1", [(0.25, -6.5), (0.25, -29 / 6), (0.3, -5.0),
                                           (0.4, -3.0)])
def test_where_one_kink_treatment_fails_the_other_collocates_the_orbit(monkeypatch, beta,
                                                                      log2_m1):
    """Re 0.49 (beta 0.25, kinked: Newton does not converge) and Re 1.2 to 3.5 (with breakpoints
    at the crossings: nor there) went to shooting, 20 to 40 times the cost; the other treatment
    converges. Against shooting alone at rtol 1e-11."""
    from swimmer_sim.physics import _collocation

    model, gait = Inchworm(PowerLaw(beta), m1=2.0**log2_m1), ReciprocalGait(1.0)
    solve = _collocation.solve_orbits

    def collocation_fails(*args):
        solve(*args)
        args[-1][:, 3] = _collocation.STATUS_NO_NEWTON

    def no_shooting(*args):
        raise AssertionError("went to shooting")

    monkeypatch.setattr(_collocation, "solve_orbits", collocation_fails)
    shot = float(periodic_orbit(model, gait, rtol=1e-11).net_displacement_per_cycle)
    monkeypatch.setattr(_collocation, "solve_orbits", solve)
    monkeypatch.setattr(_collocation, "shoot_orbits", no_shooting)
    net = float(periodic_orbit(model, gait).net_displacement_per_cycle)
    assert abs(net - shot) <= contract(shot, 1.0)


@pytest.mark.parametrize("a", [3.5, 4.775, 7.0])
def test_a_smooth_carreau_kink_is_resolved_without_a_breakpoint(monkeypatch, a):
    """Where the Carreau-Yasuda term |u|^a u is C^4 or smoother (a > 3; synovial fluid), the
    mesh gets no breakpoint at a body's zero velocity at Re >= 10 either, where the cycle map
    amplifies what a piece misses there by ~Re: refinement alone must resolve it. Against the
    aligned breakpoints (q = 1) such a law got before, at rtol 1e-12, Re 14 to 1e4. (A frozen
    map orbit, Re 198, missed the claim 2.3x without holding a piece across the crossing to
    the tolerance times 1 - P'.)"""
    from swimmer_sim.physics import _collocation, steady

    law = make_drag("synovial", a=a)
    assert _collocation.kink_substitution(law.kind, law.parameter_array())[0] == 0.0
    model = Inchworm(law, m1=2.0 ** np.array([3.5, 4.5, 5.5, 6.0, 8.0, 10.0, 13.0]))
    gait = ReciprocalGait(5.395)
    orbit = periodic_orbit(model, gait)
    assert (orbit.reynolds >= _collocation.CROSSING_REYNOLDS).all()
    assert orbit.reynolds.max() > 1e3
    monkeypatch.setattr(steady, "_kink_of_law", lambda kind, dp: (1.0, 1.0 + dp[3]))
    aligned = periodic_orbit(model, gait, rtol=1e-12).net_displacement_per_cycle
    assert np.all(np.abs(orbit.net_displacement_per_cycle - aligned) <= contract(aligned, 1.0))


def kinked_low_reynolds_rows():
    """Frozen power laws with beta < 1 at Re < 0.5 (the accuracy grid and the random sample):
    the orbit on the infinite-slope kink."""
    rows = [row for section in ("accuracy", "mixed") for row in reference_rows(section)
            if row["fluid"] == "power" and row["beta"] < 1.0 and row["reynolds"] < 0.5]
    assert len({row["beta"] for row in rows}) == 3
    return rows


def test_kinked_low_reynolds_orbits_meet_a_tightened_claim_at_a_tightened_tolerance():
    """rtol 1e-11 brings them within a hundredth of the claim of the reference (its own
    spread allowed for): the tolerance reaches whichever solver finds them."""
    for row in kinked_low_reynolds_rows():
        model, gait = batch_of([row])
        net = periodic_orbit(model, gait, rtol=1e-11).net_displacement_per_cycle[0]
        ref = row["net_displacement_per_cycle"]
        bound = 1e-2 * contract(ref, row["amplitude"]) + 2 * row["reference_spread"]
        assert abs(net - ref) <= bound, (row, abs(net - ref) / bound)


def test_kinked_low_reynolds_orbits_do_not_depend_on_the_first_guess():
    """Whatever path Newton's method takes from there (shooting's adaptive steps changed with
    the cycle they were chosen on), the orbit must not."""
    for row in kinked_low_reynolds_rows():
        model, gait = batch_of([row])
        auto = periodic_orbit(model, gait)
        scale = row["amplitude"] / row["period"]
        for guess in (-2.0 * scale, 0.7 * scale, auto.v0[0] * (1 + 1e-9)):
            other = periodic_orbit(model, gait, v0_guess=guess)
            assert other.net_displacement_per_cycle[0] == pytest.approx(
                auto.net_displacement_per_cycle[0], rel=1e-12, abs=1e-15), row
            assert other.v0[0] == pytest.approx(auto.v0[0], rel=1e-12, abs=1e-15 * scale), row


#: Power laws with beta < 1 at small Re (beta < 0.5 below Re 0.5, 0.5 <= beta < 1 below Re
#: 0.15): the orbit crosses a body's zero velocity, where the drag's slope is infinite, and
#: collocation Newton did not converge there until its stiff values followed the drag.
LOW_RE_KINKED = [row for section in ("accuracy", "bench", "mixed")
                 for row in reference_rows(section)
                 if row["fluid"] == "power" and row["beta"] < 1
                 and row["reynolds"] < (0.5 if row["beta"] < 0.5 else 0.15)]


@pytest.mark.parametrize("row", LOW_RE_KINKED, ids=lambda row: (
    f"beta{row['beta']}-Re{row['reynolds']:.2g}"))
def test_low_reynolds_kinked_orbits_are_collocated_within_the_claim(monkeypatch, row):
    from swimmer_sim.physics import _collocation

    def no_shooting(*args):
        raise AssertionError("went to shooting")

    monkeypatch.setattr(_collocation, "shoot_orbits", no_shooting)
    model, gait = batch_of([row])
    orbit = periodic_orbit(model, gait)
    ref = row["net_displacement_per_cycle"]
    bound = contract(ref, row["amplitude"]) + 2 * row["reference_spread"]
    assert abs(float(orbit.net_displacement_per_cycle[0]) - ref) <= bound
    assert float(orbit.v0[0]) == pytest.approx(row["v0"], rel=1e-8, abs=1e-12)


@pytest.mark.parametrize("beta,m1", [(0.5, 2.0**-10), (0.25, 2.0**-8)])
def test_low_reynolds_kinked_orbit_agrees_with_cycles_from_rest(beta, m1):
    """The cycle map's slope is ~0 there: the second cycle from rest is the periodic one."""
    model = Inchworm(PowerLaw(beta), m1=m1)
    gait = ReciprocalGait(1.0)
    orbit = periodic_orbit(model, gait)
    assert float(orbit.cycle_map_slope) < 1e-6
    cycles = integrate_cycles(model, gait, 2, rtol=1e-12)
    assert float(orbit.net_displacement_per_cycle) == pytest.approx(
        float(cycles[-1].com_displacement), rel=1e-9)
    assert float(orbit.v0) == pytest.approx(float(cycles[-1].com_velocity), rel=1e-8,
                                            abs=1e-12)


def test_failed_points_are_nan_with_a_reason_and_the_others_kept(monkeypatch):
    """A point that neither collocation nor the shooting fallback resolves (forced here)."""
    from swimmer_sim.physics import _collocation

    solve = _collocation.solve_orbits

    def failing_second(*args):
        solve(*args)
        args[-1][1, :3] = 0.0
        args[-1][1, 3] = _collocation.STATUS_NO_NEWTON

    def shooting_fails_too(*args):
        args[-1][:, :3] = 0.0
        args[-1][:, 3] = _collocation.STATUS_NO_SHOOTING

    monkeypatch.setattr(_collocation, "solve_orbits", failing_second)
    monkeypatch.setattr(_collocation, "shoot_orbits", shooting_fails_too)
    model = Inchworm(preset("synovial"), m1=np.array([2.0**-4, 2.0**-3, 2.0**-2]))
    orbit = periodic_orbit(model, ReciprocalGait(1.0), on_failure="nan")
    assert list(orbit.converged) == [True, False, True]
    assert np.isnan(orbit.net_displacement_per_cycle[1]) and np.isnan(orbit.v0[1])
    assert np.isfinite(orbit.net_displacement_per_cycle[[0, 2]]).all()
    assert orbit.messages()[1] == _collocation.STATUS_TEXT[_collocation.STATUS_NO_SHOOTING]
    assert orbit.messages()[0] is None
    with pytest.raises(RuntimeError, match="did not converge.*m1 = 0.125 kg"):
        periodic_orbit(model, ReciprocalGait(1.0))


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


@pytest.mark.parametrize("drag", [PowerLaw(0.5), preset("synovial")], ids=["power0.5", "synovial"])
def test_batch_equals_single_orbits(drag):
    masses = np.array([2.0**-12, 2.0**-3, 2.0**2])
    periods = np.array([0.5, 1.0, 7.0])
    batch = periodic_orbit(Inchworm(drag, m1=masses[:, None]), ReciprocalGait(periods[None, :]))
    for i, m1 in enumerate(masses):
        for j, period in enumerate(periods):
            single = periodic_orbit(Inchworm(drag, m1=m1), ReciprocalGait(period))
            assert float(batch.net_displacement_per_cycle[i, j]) == pytest.approx(
                float(single.net_displacement_per_cycle), rel=1e-12, abs=1e-16)


def test_reynolds_number_definition_for_linear_drag():
    model = Inchworm(Linear(), m1=0.5)
    # Re = tau / T with tau = M / (mu1 + mu2), the exact time constant of eq. (linear_com).
    assert float(effective_reynolds(model, ReciprocalGait(2.0))) == pytest.approx(5.5 / 1.1 / 2.0)


def test_bad_tolerance_is_refused():
    with pytest.raises(ValueError):
        periodic_orbit(Inchworm(Linear(), m1=1.0), ReciprocalGait(1.0), rtol=0.0)


def test_each_kernel_compiles_once_whatever_the_arrays_layout():
    """Scalars, read-only broadcast views, Fortran-ordered and strided parameter arrays all
    reach the compiled kernels as the same array types: one compilation per kernel, not one
    per layout (each extra one costs ~15 s on a cold numba cache, in every node process)."""
    from swimmer_sim.physics import _collocation, _kernels, motility
    from swimmer_sim.physics.integrator import cycle_segment, integrate_segment

    drag = preset("synovial")
    periods = np.asfortranarray(np.geomspace(0.5, 2.0, 4).reshape(2, 2))
    cases = [
        (Inchworm(drag, m1=2.0**-4), ReciprocalGait(1.0)),
        (Inchworm(drag, m1=np.broadcast_to(2.0**-4, (3,))), ReciprocalGait(1.0)),
        (Inchworm(drag, m1=2.0**-4), ReciprocalGait(periods)),
        (Inchworm(drag, m1=np.geomspace(2.0**-6, 1.0, 6)[::2]), ReciprocalGait(1.0)),
    ]
    for model, gait in cases:
        periodic_orbit(model, gait)
        zero_re_net_displacement(model, gait)
        integrate_segment(model, cycle_segment(gait), 0.0, 0.0)
    assert len(_collocation.solve_orbits.signatures) == 1
    assert len(motility._zero_re_many.signatures) == 1
    assert len({sig[1] for sig in _kernels.integrate.signatures}) == 1   # the dp row's type
