"""The collocation Newton step: the correction solves the linearised collocation equations."""

import numpy as np
import pytest

from swimmer_sim.physics import _collocation


def linearised_residual(step, slope, res, weight, a, total):
    """What the step leaves of dv_ki - dv_start,k - sum_j a_ij w_kj F_v,kj dv_kj / M = -E_ki
    (the start of piece k is the end of piece k - 1, around the cycle)."""
    start = np.roll(step[:, -1], 1)[:, None]
    drag = (weight * slope / total * step) @ a.T
    return step - start - drag + res


@pytest.mark.parametrize("n_pieces", [1, 7, 16, 37])
@pytest.mark.parametrize("positive_slopes", [False, True])
def test_newton_step_solves_the_linearised_equations(n_pieces, positive_slopes):
    """Drag slopes from gentle to stiff (|F_v| w / M from 1e-3 to 1e6), and pieces of positive
    slope, which no drag has but whose systems need pivoting: the lockstep elimination, which
    does not pivot, must hand them to the pivoted solve."""
    rng = np.random.default_rng(n_pieces)
    s, a, total = _collocation.STAGES, _collocation._A, 1.7
    weight = rng.uniform(0.01, 0.2, (n_pieces, s))
    stiffness = 10.0 ** rng.uniform(-3, 6, (n_pieces, s))
    slope = -stiffness * total / weight
    if positive_slopes:
        slope[::3] = np.abs(slope[::3]) * rng.uniform(0.5, 2.0, (len(slope[::3]), s))
        # the first pivot of the last piece vanishes: sigma + a_00 (-w F_v / M) sigma = 0
        slope[-1, 0] = total / (a[0, 0] * weight[-1, 0])
    res = rng.normal(size=(n_pieces, s)) * 1e-3
    step, wx, wz, dforce, fx, fz = (np.zeros((n_pieces, s)) for _ in range(6))
    slope_map = _collocation._newton_step(slope, res, weight, n_pieces, a, total, step, wx, wz,
                                          dforce, fx, fz)
    scale = np.abs(step).max() * (1.0 + stiffness.max()) + np.abs(res).max()
    assert np.abs(linearised_residual(step, slope, res, weight, a, total)).max() <= 1e-9 * scale
    # (the predicted drag change is derived for the drag's own, negative, slopes)
    falling = slope < 0
    np.testing.assert_allclose(dforce[falling], (slope * step)[falling], rtol=1e-8,
                               atol=1e-12 * np.abs(slope * step).max())
    assert np.isfinite(slope_map)
