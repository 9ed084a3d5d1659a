"""The implicit stage equation of the SDIRK integrator: its bracketed root against bisection."""

import numpy as np
import pytest

from swimmer_sim.physics import PowerLaw, _kernels, preset

MU1, MU2 = 1.0, 0.1
L1, L2 = 10.0 / 11.0, 1.0 / 11.0      # m2 / M and m1 / M at mass ratio 10


def stage_residual(law, w, base, shifted, coef, rdot):
    """G(w) = w - shifted - coef F(base + w), F from the law's numpy eta (not the kernel)."""
    force = -MU1 * law.eta(base + w + L1 * rdot) - MU2 * law.eta(base + w - L2 * rdot)
    return w - shifted - coef * force


def bisected_root(law, base, shifted, coef, rdot, lower, upper):
    lo, hi = lower, upper
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if stage_residual(law, mid, base, shifted, coef, rdot) < 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("law", [PowerLaw(0.25), PowerLaw(0.5), PowerLaw(0.75), PowerLaw(2.0),
                                 preset("synovial")], ids=lambda law: law.describe()[:30])
def test_stage_root_is_the_root_whatever_the_guess(law):
    """Roots next to a body's zero velocity (a bracket end, where a power law with beta < 1
    has an infinite slope), from guesses inside and outside the bracket (clipped to its ends).
    Newton's step at such an end is zero, and the end came back for a root 0.3 m/s away."""
    params = np.asarray(law.parameter_array(), dtype=float).reshape(-1)
    rng = np.random.default_rng(7)
    for _ in range(60):
        rdot = rng.uniform(-1.0, 1.0)
        base = rng.choice([0.0, rng.uniform(-0.5, 0.5)])
        coef = 10.0 ** rng.uniform(-6, 0)
        a1, a2 = -L1 * rdot - base, L2 * rdot - base
        anchor = rng.choice([a1, a2])
        shifted = anchor + rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-9, -0.5)
        lower, upper = min(a1, a2, shifted), max(a1, a2, shifted)
        expected = bisected_root(law, base, shifted, coef, rdot, lower, upper)
        for guess in (lower - 1.0, upper + 1.0, 0.5 * (lower + upper), anchor):
            root = _kernels.solve_increasing(law.kind, params, MU1, MU2, L1, L2, rdot, base,
                                             shifted, coef, lower, upper, guess, 0.0)
            assert root == pytest.approx(expected, rel=1e-13, abs=1e-15), (
                rdot, base, coef, shifted - anchor, guess)
