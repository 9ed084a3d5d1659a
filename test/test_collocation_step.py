"""The collocation kernels: the Newton correction solves the linearised collocation equations,
and the orbit moves between meshes as the polynomials it is."""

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


def mesh_points(tb, kinds, qs):
    """Times (s) of every collocation point of a mesh."""
    c = _collocation._C
    times = np.empty((len(kinds), c.size))
    for k in range(len(kinds)):
        for i in range(c.size):
            x = _collocation._phi(kinds[k], qs[k], c[i])[0]
            times[k, i] = tb[k] + x * (tb[k + 1] - tb[k])
    return times


def test_transfer_carries_polynomials_between_meshes_exactly():
    """A quintic in t is a polynomial of degree 10 = STAGES in the variable of every piece (t is
    linear in it on a plain piece, quadratic on one at a kink with q = 2): moved onto a mesh
    with other breakpoints, kinds and splits it is reproduced to rounding. (The first piece
    starts at the last one's end, v(0) = v(T): the quintic takes one value at 0 and 1.)"""
    plain, to_kink, from_kink = (_collocation.PLAIN, _collocation.TO_KINK,
                                 _collocation.FROM_KINK)
    poly = np.polynomial.Polynomial([0.3, -1.2, 2.0, 0.7, -2.5, 1.0])
    tb = np.array([0.0, 0.15, 0.32, 0.5, 0.71, 1.0])
    kinds = np.array([plain, to_kink, from_kink, to_kink, from_kink])
    qs = np.array([1.0, 2.0, 2.0, 2.0, 2.0])
    v = poly(mesh_points(tb, kinds, qs))
    # the crossings moved, a piece split in three, a kink piece split at its kink's side
    new_tb = np.array([0.0, 0.05, 0.1, 0.15, 0.3, 0.36, 0.5, 0.6, 0.69, 0.83, 1.0])
    new_kinds = np.array([plain, plain, plain, to_kink, from_kink, plain, plain, to_kink,
                          from_kink, plain])
    new_qs = np.where(new_kinds == plain, 1.0, 2.0)
    new_v = np.zeros((len(new_kinds), _collocation.STAGES))
    _collocation._transfer(tb, kinds, qs, len(kinds), v, new_tb, new_kinds, new_qs,
                           len(new_kinds), new_v, _collocation._C, _collocation._TO_LEGENDRE)
    exact = poly(mesh_points(new_tb, new_kinds, new_qs))
    assert np.abs(new_v - exact).max() <= 1e-13 * np.abs(exact).max()
