"""Drag laws: oddness, monotonicity, slopes, limits, presets, and the compiled kernels."""

import numpy as np
import pytest

from swimmer_sim.physics import (
    BIOFLUID_PRESETS,
    CarreauYasuda,
    Linear,
    PowerLaw,
    _kernels,
    make_drag,
    preset,
)

SPEEDS = np.concatenate([-np.logspace(-6, 2, 41)[::-1], [0.0], np.logspace(-6, 2, 41)])
LAWS = [Linear(), PowerLaw(0.25), PowerLaw(0.5), PowerLaw(2.0), PowerLaw(3.0),
        *[preset(name) for name in BIOFLUID_PRESETS]]


@pytest.mark.parametrize("law", LAWS, ids=lambda law: law.describe()[:30])
def test_odd_and_non_decreasing(law):
    eta = law.eta(SPEEDS)
    np.testing.assert_allclose(law.eta(-SPEEDS), -eta, rtol=0, atol=0)
    assert np.all(np.diff(eta) >= 0)


@pytest.mark.parametrize("law", LAWS, ids=lambda law: law.describe()[:30])
def test_slope_matches_central_difference(law):
    v = SPEEDS[SPEEDS != 0]
    step = 1e-6 * np.abs(v)
    numeric = (law.eta(v + step) - law.eta(v - step)) / (2 * step)
    np.testing.assert_allclose(law.slope(v), numeric, rtol=1e-6)
    eta, slope = law.eta_and_slope(v)
    np.testing.assert_array_equal(eta, law.eta(v))
    np.testing.assert_allclose(slope, law.slope(v), rtol=1e-14)


def test_power_law_limits():
    # beta = 1 is Newtonian; the slope at 0 is infinite below 1 and zero above.
    np.testing.assert_allclose(PowerLaw(1.0).eta(SPEEDS), SPEEDS, rtol=1e-15)
    assert PowerLaw(0.5).slope(0.0) == np.inf
    assert PowerLaw(2.0).slope(0.0) == 0.0
    # Coulomb limit beta -> 0: eta -> sign(v) away from 0.
    v = np.array([-2.0, -0.3, 0.4, 5.0])
    np.testing.assert_allclose(PowerLaw(1e-9).eta(v), np.sign(v), rtol=1e-8)


def test_carreau_yasuda_newtonian_limits():
    law = preset("synovial")
    # eta'(v) -> eta0 at low shear and -> eta_inf at very high shear, eq. carr.
    assert law.slope(1e-9) == pytest.approx(law.eta0, rel=1e-9)
    assert law.slope(1e12) == pytest.approx(law.eta_inf, rel=1e-3)
    # n = 1 makes the law Newtonian with viscosity eta0 whatever lambda and a.
    newtonian = CarreauYasuda(eta0=2.5, eta_inf=0.1, lam=3.0, a=2.0, n=1.0)
    np.testing.assert_allclose(newtonian.eta(SPEEDS), 2.5 * SPEEDS, rtol=1e-14)


def test_presets_match_the_paper_table():
    # Table 1 of the paper, typed in independently.
    table = {
        "blood_tapered": (0.056, 0.036, 3.313, 2, 0.3568),
        "blood_large_artery": (0.161, 0.00345, 39.418, 2, 0.48),
        "synovial": (3.4, 0.02, 5.395, 4.775, 0.47),
        "synovial_ha": (0.08, 0.003, 0.03, 1.02, 0.330),
        "airway_mucus": (302, 0, 8440, 2, 0.375),
    }
    assert set(table) == set(BIOFLUID_PRESETS)
    for name, values in table.items():
        law = preset(name)
        assert (law.eta0, law.eta_inf, law.lam, law.a, law.n) == pytest.approx(values)
        assert BIOFLUID_PRESETS[name]["source"]


@pytest.mark.parametrize("law", LAWS, ids=lambda law: law.describe()[:30])
def test_compiled_kernel_matches_numpy_reference(law):
    params = law.parameter_array()
    for v in SPEEDS:
        eta, slope = _kernels.eta_slope(law.kind, params, float(v))
        assert eta == pytest.approx(float(law.eta(v)), rel=1e-13, abs=1e-300)
        assert slope == pytest.approx(float(law.slope(v)), rel=1e-13)


@pytest.mark.parametrize("bad", [
    lambda: PowerLaw(0.0), lambda: PowerLaw(-1.0), lambda: PowerLaw(np.nan),
    lambda: make_drag("power"), lambda: make_drag("honey"),
    lambda: preset("synovial", eta0=-1.0), lambda: preset("synovial", lam=np.inf),
    lambda: preset("synovial", eta_inf=10.0), lambda: preset("synovial", n=1.5),
    lambda: preset("synovial", viscosity=1.0),
])
def test_bad_parameters_raise_clear_errors(bad):
    with pytest.raises(ValueError) as info:
        bad()
    assert str(info.value)
