"""The two-body model (eq. dynamics), plant inversion, and the COM integrator against scipy."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from swimmer_sim.physics import (
    Inchworm,
    Linear,
    PowerLaw,
    ReciprocalGait,
    cycle_segment,
    hermite_interpolate,
    integrate_segment,
    preset,
)


def two_body_rhs(model, gait):
    """Eq. (dynamics) for state (x1, x1', x2, x2') with the plant-inversion force f(t)."""
    m1, m2 = float(model.m1), float(model.m2)
    mu1, mu2 = float(model.mu1), float(model.mu2)

    def rhs(t, state):
        _, v1, _, v2 = state
        rddot = gait.shape(t)[2]
        # f from the current body velocities (feedback), as in the paper.
        f = (m1 * m2 * rddot + m2 * mu1 * model.drag.eta(v1) - m1 * mu2 * model.drag.eta(v2)) / (
            m1 + m2)
        return [v1, (f - mu1 * model.drag.eta(v1)) / m1, v2, (-f - mu2 * model.drag.eta(v2)) / m2]

    return rhs


@pytest.mark.parametrize("drag", [Linear(), PowerLaw(0.5), PowerLaw(2.0), preset("synovial")],
                         ids=["linear", "power0.5", "power2", "synovial"])
def test_plant_inversion_tracks_the_prescribed_shape(drag):
    model = Inchworm(drag, m1=2.0**-2)
    gait = ReciprocalGait(period=1.0)
    v_com0 = 0.1
    v1_0, v2_0 = model.body_velocities(v_com0, 0.0)
    times = np.linspace(0, 3, 601)
    sol = solve_ivp(two_body_rhs(model, gait), (0, 3), [0.0, float(v1_0), 0.0, float(v2_0)],
                    method="DOP853", rtol=1e-12, atol=1e-13, t_eval=times)
    x1, _, x2, _ = sol.y
    r_star = np.array([gait.shape(t)[0] for t in times])
    np.testing.assert_allclose(x1 - x2, r_star, atol=1e-8)

    # The COM of the two-body run is what the COM integrator (eq. dynamics_com) predicts.
    com = (float(model.m1) * x1 + float(model.m2) * x2) / float(model.total_mass)
    x0, v0, predicted = 0.0, v_com0, []
    for cycle in range(3):
        seg = integrate_segment(model, cycle_segment(gait), v0, x0, rtol=1e-12, dense=True)
        in_cycle = (times >= cycle) & (times <= cycle + 1)
        predicted.append((times[in_cycle],
                          hermite_interpolate(seg.dense, 1.0, times[in_cycle] - cycle)[1]))
        x0, v0 = float(seg.com_displacement), float(seg.com_velocity)
    for t, x in predicted:
        np.testing.assert_allclose(x, np.interp(t, times, com), atol=1e-8)


def test_body_positions_and_levers():
    model = Inchworm(Linear(), m1=0.5, mass_ratio=4.0)
    x1, x2 = model.body_positions(2.0, 1.0)
    assert x1 - x2 == pytest.approx(1.0)
    assert (0.5 * x1 + 2.0 * x2) / 2.5 == pytest.approx(2.0)
    assert float(model.m2) == 2.0 and float(model.mu2) == pytest.approx(0.1)


@pytest.mark.parametrize("kwargs", [dict(m1=-1.0), dict(m1=0.0), dict(m1=np.nan),
                                    dict(mass_ratio=np.inf), dict(mu1=-2.0),
                                    dict(drag_ratio=0.0)])
def test_bad_swimmer_parameters_raise(kwargs):
    with pytest.raises(ValueError):
        Inchworm(Linear(), **kwargs)
