"""The reciprocal quintic-Hermite gait r*(t) (paper, eq. shape)."""

import numpy as np
import pytest
from scipy.integrate import quad

from swimmer_sim.physics import ReciprocalGait


@pytest.mark.parametrize("ratio", [0.2, 1.0, 3.0])
def test_stroke_ends_and_extent(ratio):
    gait = ReciprocalGait(period=2.0, amplitude=0.7, contraction_ratio=ratio)
    assert gait.contraction_time / gait.expansion_time == pytest.approx(ratio)
    assert gait.expansion_time + gait.contraction_time == pytest.approx(2.0)
    for t, r_expected in [(0.0, 0.0), (gait.expansion_time, 0.7), (2.0, 0.0)]:
        r, rdot, rddot = gait.shape_at_phase(t / 2.0)
        assert r == pytest.approx(r_expected, abs=1e-12)
        assert rdot == pytest.approx(0.0, abs=1e-12)
        assert rddot == pytest.approx(0.0, abs=1e-12)
    r = gait.shape(np.linspace(0, 2, 2001))[0]
    assert r.min() >= 0 and r.max() == pytest.approx(0.7, abs=1e-6)


def test_derivatives_are_exact():
    gait = ReciprocalGait(period=1.3, amplitude=1.0, contraction_ratio=0.2)
    t = np.linspace(0.01, 1.29, 97)
    h = 1e-6
    r_p, rd_p, _ = gait.shape(t + h)
    r_m, rd_m, _ = gait.shape(t - h)
    _, rdot, rddot = gait.shape(t)
    np.testing.assert_allclose(rdot, (r_p - r_m) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(rddot, (rd_p - rd_m) / (2 * h), atol=1e-5)


def test_reciprocal_cycle_returns_to_start():
    gait = ReciprocalGait(period=0.8, contraction_ratio=0.2)
    expansion, _ = quad(lambda t: gait.shape(t)[1], 0, gait.expansion_time, epsabs=1e-13)
    contraction, _ = quad(lambda t: gait.shape(t)[1], gait.expansion_time, 0.8, epsabs=1e-13)
    assert expansion == pytest.approx(1.0, rel=1e-12)
    assert expansion + contraction == pytest.approx(0.0, abs=1e-12)


def test_symmetric_gait_is_time_reversible():
    gait = ReciprocalGait(period=1.0, contraction_ratio=1.0)
    t = np.linspace(0, 1, 101)
    np.testing.assert_allclose(gait.shape(t)[0], gait.shape(1.0 - t)[0], atol=1e-14)
    # r'(t + T/2) = -r'(t): the property behind zero net motion of symmetric gaits.
    half = np.linspace(0, 0.5, 51)
    np.testing.assert_allclose(gait.shape(half + 0.5)[1], -gait.shape(half)[1], atol=1e-12)


def test_period_change_at_cycle_boundary_is_c2():
    slow, fast = ReciprocalGait(period=2.0), ReciprocalGait(period=0.3)
    end_of_slow = slow.shape_at_phase(1.0)
    start_of_fast = fast.shape_at_phase(0.0)
    for before, after in zip(end_of_slow, start_of_fast, strict=True):
        assert before == pytest.approx(0.0, abs=1e-12)
        assert after == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("kwargs", [
    dict(period=0.0), dict(period=-1.0), dict(period=np.nan), dict(period=1.0, amplitude=0.0),
    dict(period=1.0, amplitude=np.inf), dict(period=1.0, contraction_ratio=-0.2),
])
def test_bad_gait_parameters_raise(kwargs):
    with pytest.raises(ValueError):
        ReciprocalGait(**kwargs)
