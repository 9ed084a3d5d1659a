"""The zero-Re motility map (force balance of eq. dynamics_com without inertia)."""

import numpy as np
import pytest

from swimmer_sim.physics import (
    BIOFLUID_PRESETS,
    Inchworm,
    Linear,
    PowerLaw,
    ReciprocalGait,
    preset,
    zero_re_net_displacement,
    zero_re_velocity,
)

RATES = np.concatenate([-np.logspace(-4, 2, 25), np.logspace(-4, 2, 25)])


def test_linear_map_is_the_papers_closed_form():
    for m1, mu1 in [(1.0, 1.0), (2.0**-8, 3.0), (5.0, 0.2)]:
        model = Inchworm(Linear(), m1=m1, mu1=mu1)
        m2, mu2 = 10 * m1, 0.1 * mu1
        a_closed = (mu2 * m1 - mu1 * m2) / ((mu1 + mu2) * (m1 + m2))
        np.testing.assert_allclose(zero_re_velocity(model, RATES), a_closed * RATES, rtol=1e-13)


@pytest.mark.parametrize("drag", [PowerLaw(0.25), PowerLaw(0.5), PowerLaw(2.0), PowerLaw(3.0),
                                  *[preset(name) for name in BIOFLUID_PRESETS]],
                         ids=lambda d: d.describe()[:24])
def test_map_satisfies_the_force_balance(drag):
    model = Inchworm(drag, m1=1.0)
    v = zero_re_velocity(model, RATES)
    force = model.drag_force(v, RATES)
    scale = float(model.mu1) * np.abs(drag.eta(RATES))
    assert np.all(np.abs(force) <= 1e-12 * scale)


@pytest.mark.parametrize("beta", [0.25, 0.5, 0.75, 1.5, 2.0, 3.0])
def test_power_law_map_is_homogeneous_of_order_one(beta):
    model = Inchworm(PowerLaw(beta), m1=1.0)
    base = zero_re_velocity(model, RATES)
    for s in [-3.0, -1.0, -0.01, 0.5, 7.0]:
        np.testing.assert_allclose(zero_re_velocity(model, s * RATES), s * base, rtol=1e-12)


@pytest.mark.parametrize("ratio", [1.0, 0.2, 3.0])
@pytest.mark.parametrize("beta", [0.25, 0.5, 1.0, 2.0, 3.0])
def test_scallop_theorem_for_power_laws(beta, ratio):
    model = Inchworm(PowerLaw(beta), m1=1.0)
    gait = ReciprocalGait(period=0.7, contraction_ratio=ratio)
    assert abs(float(zero_re_net_displacement(model, gait))) < 1e-12


def test_carreau_yasuda_breaks_the_scallop_theorem():
    lam = BIOFLUID_PRESETS["synovial"]["lam"]
    model = Inchworm(preset("synovial"), m1=1.0)
    net = float(zero_re_net_displacement(model, ReciprocalGait(period=lam)))
    assert abs(net) > 1e-2  # a centimetre-scale step per 1 m stroke
    # ...but not with a time-symmetric gait, by the symmetry r'(t + T/2) = -r'(t).
    symmetric = ReciprocalGait(period=lam, contraction_ratio=1.0)
    assert abs(float(zero_re_net_displacement(model, symmetric))) < 1e-13


def test_quadrature_is_converged():
    model = Inchworm(preset("synovial"), m1=1.0)
    for period in [0.05, 5.395, 500.0]:
        gait = ReciprocalGait(period=period)
        default = zero_re_net_displacement(model, gait)
        tight = zero_re_net_displacement(model, gait, rtol=1e-15)
        assert float(default) == pytest.approx(float(tight), rel=1e-11, abs=1e-14)


def test_batched_map_equals_pointwise():
    model = Inchworm(preset("blood_tapered"), m1=np.array([0.5, 1.0, 2.0]))
    periods = np.array([[0.3], [3.0]])
    batch = zero_re_net_displacement(model, ReciprocalGait(periods))
    assert batch.shape == (2, 3)
    single = zero_re_net_displacement(Inchworm(preset("blood_tapered"), m1=2.0),
                                      ReciprocalGait(3.0))
    assert float(batch[1, 2]) == pytest.approx(float(single), rel=1e-14)
