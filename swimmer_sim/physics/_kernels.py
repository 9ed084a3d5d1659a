"""Compiled scalar kernels: drag, gait, stage solves, the SDIRK stepper and periodic shooting.

These are numba-compiled, one swimmer at a time, and looped over a batch; the public,
documented API around them is in :mod:`~swimmer_sim.physics.integrator` and
:mod:`~swimmer_sim.physics.steady`. The drag and gait formulas are the same equations as the
numpy classes of :mod:`drag` and :mod:`gait`, which serve as the reference they are tested
against.

Method: the L-stable, stiffly accurate SDIRK of order 4 of Hairer and Wanner (Solving ODEs II,
Table IV.6.5, gamma = 1/4) with its embedded order-3 solution. The COM equation
M v' = F(t, v) has F decreasing in v, so each stage ``w = c + h gamma F(t_i, w) / M`` is one
increasing scalar equation whose root lies between the explicit part and the zero-Re velocity,
itself between the body "anchor" velocities -(m2/M) r' and (m1/M) r'. The bracketed Newton
solve converges there even where a power law with beta < 1 has its infinite-slope kink.
Where the effective Reynolds number is below 1 the unknown is the departure from the zero-Re
velocity (the slow manifold), whose quasi-static part is O(Re): the stiff error terms of the
SDIRK (stage order 1) then shrink with the mass instead of forcing ever smaller steps.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

LINEAR, POWER, CARREAU = 0, 1, 2
MODE_GAIT, MODE_HOLD = 0, 1

_GAMMA = 0.25
_A = np.array([
    [1 / 4, 0, 0, 0, 0],
    [1 / 2, 1 / 4, 0, 0, 0],
    [17 / 50, -1 / 25, 1 / 4, 0, 0],
    [371 / 1360, -137 / 2720, 15 / 544, 1 / 4, 0],
    [25 / 24, -49 / 48, 125 / 16, -85 / 12, 1 / 4],
])
_C = np.array([1 / 4, 3 / 4, 11 / 20, 1 / 2, 1.0])
_B = _A[-1].copy()
_E = _B - np.array([59 / 48, -17 / 96, 225 / 32, -85 / 12, 0.0])
_EPS = 2.220446049250313e-16
KINK_SAFETY = 1000.0


@njit(cache=True)
def eta_slope(kind, dp, v):
    """eta(v) and d eta/dv for drag ``kind`` with parameters ``dp`` (see drag.py)."""
    if kind == LINEAR:
        return v, 1.0
    if kind == POWER:
        beta = dp[0]
        speed = abs(v)
        if speed == 0.0:
            if beta < 1.0:
                return 0.0, math.inf
            return 0.0, 1.0 if beta == 1.0 else 0.0
        # sqrt and a product cost a sixth of pow, which was most of an orbit's cost for these
        # two exponents (the benchmark's shear-thinning and quadratic laws)
        if beta == 0.5:
            powered = math.sqrt(speed)
        elif beta == 2.0:
            powered = speed * speed
        else:
            powered = speed**beta
        return math.copysign(powered, v), beta * powered / speed
    eta0, eta_inf, lam, a, n = dp[0], dp[1], dp[2], dp[3], dp[4]
    u_pow = (lam * abs(v)) ** a
    base = 1.0 + u_pow
    thinning = base ** ((n - 1.0) / a)
    delta = eta0 - eta_inf
    return v * (eta_inf + delta * thinning), eta_inf + delta * thinning / base * (1.0 + n * u_pow)


@njit(cache=True)
def force_slope(kind, dp, mu1, mu2, l1, l2, v, rdot):
    """Drag force F (N) on the swimmer and dF/dv, eq. dynamics_com."""
    e1, s1 = eta_slope(kind, dp, v + l1 * rdot)
    e2, s2 = eta_slope(kind, dp, v - l2 * rdot)
    return -mu1 * e1 - mu2 * e2, -mu1 * s1 - mu2 * s2


@njit(cache=True)
def gait_shape(phase, period, amplitude, ratio):
    """r, r', r'' of the quintic-Hermite reciprocal gait at cycle phase in [0, 1]."""
    t = phase * period
    t_e = period / (1.0 + ratio)
    if t <= t_e:
        duration, sign, u = t_e, 1.0, t / t_e
    else:
        t_c = period - t_e
        duration, sign, u = t_c, -1.0, (t - t_e) / t_c
    u = min(max(u, 0.0), 1.0)
    s = u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
    ds = 30.0 * u * u * (1.0 - u) ** 2
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
    r = amplitude * s if sign > 0 else amplitude * (1.0 - s)
    return r, sign * amplitude * ds / duration, sign * amplitude * dds / duration**2


@njit(cache=True)
def solve_increasing(kind, dp, mu1, mu2, l1, l2, rdot, base, shifted, coef, lower, upper, guess,
                     wtol):
    """Root w in [lower, upper] of G(w) = w - shifted - coef F(base + w), increasing in w.

    The unknown is the departure w from a reference velocity ``base``, so that w keeps its own
    relative precision (the rounding of base + w enters only through F). With coef = 0 the
    zero-Re balance -F(base + w) = 0 is solved instead. Converged to 4 ulps of w plus ``wtol``.

    Next to a body's zero velocity a power law with beta < 1 has a slope that is (nearly)
    infinite, so Newton's step there is (nearly) zero wherever the root is: the root a step
    predicts is taken only once G changes sign just beyond it. (A guess clipped to a bracket
    end, which is such a zero, returned that end for a root 0.3 m/s away.)
    """
    w = min(max(guess, lower), upper)
    lo, hi = lower, upper
    kinked = kind == POWER and dp[0] < 1.0
    for _ in range(200):
        force, slope = force_slope(kind, dp, mu1, mu2, l1, l2, base + w, rdot)
        if coef == 0.0:
            g, dg = -force, -slope
        else:
            g, dg = w - shifted - coef * force, 1.0 - coef * slope
        if g == 0.0:
            return w
        if g < 0.0:
            lo = w
        else:
            hi = w
        xtol = 4.0 * _EPS * abs(w) + wtol
        step = g / dg
        if abs(step) <= xtol:
            root = min(max(w - step, lo), hi)
            # (a kink closer than the step allows for: beta |u| <= |step| there)
            near = 4.0 * (abs(step) + xtol) + 8.0 * _EPS * abs(base)
            if not kinked or min(abs(base + w + l1 * rdot), abs(base + w - l2 * rdot)) > near:
                return root
            probe = min(max(root - math.copysign(xtol, g), lo), hi)
            force = force_slope(kind, dp, mu1, mu2, l1, l2, base + probe, rdot)[0]
            g_probe = -force if coef == 0.0 else probe - shifted - coef * force
            if g_probe == 0.0:
                return probe
            if (g_probe > 0.0) != (g > 0.0):
                return root
            if g_probe < 0.0:
                lo = probe
            else:
                hi = probe
            w = 0.5 * (lo + hi)
            if hi - lo <= xtol:
                return w
            continue
        newton = w - step
        if lo < newton < hi:
            w = newton
        else:
            w = 0.5 * (lo + hi)
        if hi - lo <= xtol:
            return w
    return w


@njit(cache=True)
def zero_re_root(kind, dp, mu1, mu2, l1, l2, rdot, rddot):
    """Zero-Re COM velocity v_A(r') as the bracketed root of the force balance, and dv_A/dt.

    dv_A/dt = -(dF/dr') / (dF/dv) r'' by the implicit function theorem.
    """
    a1, a2 = -l1 * rdot, l2 * rdot
    v_a = solve_increasing(kind, dp, mu1, mu2, l1, l2, rdot, 0.0, 0.0, 0.0,
                           min(a1, a2), max(a1, a2), 0.0, 1e-300)
    if rddot == 0.0:
        return v_a, 0.0
    _, s1 = eta_slope(kind, dp, v_a + l1 * rdot)
    _, s2 = eta_slope(kind, dp, v_a - l2 * rdot)
    s1 *= mu1
    s2 *= mu2
    return v_a, (l2 * s2 - l1 * s1) / (s1 + s2) * rddot


@njit(cache=True)
def zero_re(kind, dp, mu1, mu2, l1, l2, rdot, rddot):
    """v_A and dv_A/dt; closed form v_A = kappa r' for homogeneous (power-law) drag.

    kappa = (rho m1 - m2) / (M (1 + rho)), rho = (mu2 / mu1)^(1 / beta), solves
    mu1 |kappa + m2/M|^beta = mu2 |kappa - m1/M|^beta.
    """
    if kind == LINEAR or kind == POWER:
        beta = 1.0 if kind == LINEAR else dp[0]
        rho = (mu2 / mu1) ** (1.0 / beta)
        kappa = (rho * l2 - l1) / (1.0 + rho)
        return kappa * rdot, kappa * rddot
    return zero_re_root(kind, dp, mu1, mu2, l1, l2, rdot, rddot)


@njit(cache=True)
def _motion(mode, phase, period, amplitude, ratio):
    if mode == MODE_HOLD:
        return 0.0, 0.0, 0.0
    return gait_shape(phase, period, amplitude, ratio)


@njit(cache=True)
def integrate(kind, dp, mu1, mu2, m1, m2, mode, duration, amplitude, ratio, p0, p1, v0, x0,
              rtol, vfloor, xfloor, lscale, stiff, sensitivity, dense, grid):
    """Integrate one swimmer over phases [p0, p1] of a gait cycle (or a hold) of ``duration``.

    The integrated unknowns are small departures, so that error control and rounding act on
    what actually varies: w = v - v_A(t) and xi = x - X_A(t) with X_A' = v_A when ``stiff``
    (the slow manifold; X_A = kappa (r - r(p0)) exactly for power laws), otherwise
    w = v - v0 and xi = x - x0 - v0 (t - t0). The local error of w is held below
    ``rtol (vfloor + |w|)``, that of xi below ``rtol (xfloor + |xi|)`` and that of a quadrature
    X_A below ``rtol (lscale + |X_A|)``.

    A non-empty ``grid`` (increasing phases from p0 to p1, e.g. the first column of an earlier
    dense table) is followed step by step without error control, which makes the result a
    smooth function of v0 (for Newton's method on the cycle map).

    Returns (v, x, dv/dv0, dx/dv0, n_steps, n_rejected, dense_table) with dense_table rows
    (phase, v, x, v') at every accepted step (a 0 x 4 array unless ``dense``).
    """
    total = m1 + m2
    fixed = grid.size > 0
    grid_index = 1
    l1, l2 = m2 / total, m1 / total
    homogeneous = kind == LINEAR or kind == POWER
    kinked = kind == POWER and dp[0] < 1.0
    kappa = zero_re(kind, dp, mu1, mu2, l1, l2, 1.0, 0.0)[0] if homogeneous else 0.0
    span = p1 - p0
    join = 1.0 / (1.0 + ratio)
    n_stops = 2
    stops = np.empty(3)
    stops[0] = p0
    if mode == MODE_GAIT and p0 < join < p1:
        stops[1] = join
        stops[2] = p1
        n_stops = 3
    else:
        stops[1] = p1

    h = min(1e-2, 0.1 * rtol**0.25) * span
    vtol = 1e-3 * rtol * vfloor
    r_start, rd, rdd = _motion(mode, p0, duration, amplitude, ratio)
    v_ref = v0
    if stiff:
        w = v0 - zero_re(kind, dp, mu1, mu2, l1, l2, rd, rdd)[0]
    else:
        w = 0.0
    xi = 0.0
    x_a = 0.0
    v, x, dv, dx = v0, x0, 1.0, 0.0
    cap = 256 if dense else 0
    table = np.empty((cap, 4))
    n_dense = 0
    if dense:
        table[0, 0], table[0, 1], table[0, 2] = p0, v, x
        table[0, 3] = force_slope(kind, dp, mu1, mu2, l1, l2, v, rd)[0] / total
        n_dense = 1

    vs = np.empty(5)
    ws = np.empty(5)
    vas = np.empty(5)
    k = np.empty(5)
    slopes = np.empty(5)
    ys = np.empty(5)
    ks = np.empty(5)
    k_prev = 0.0
    n_steps = 0
    n_rejected = 0
    for seg in range(n_stops - 1):
        p = stops[seg]
        p_stop = stops[seg + 1]
        while p < p_stop:
            if n_steps + n_rejected > 10_000_000:
                raise RuntimeError("integrate: too many steps")
            if fixed:
                target = min(grid[grid_index], p_stop)
                last = target >= p_stop
                hp = target - p
            else:
                last = p + h >= p_stop - 1e-14 * span
                hp = (p_stop - p) if last else h
            ht = hp * duration
            hg = ht * _GAMMA
            coef = hg / total
            rd_start = _motion(mode, p, duration, amplitude, ratio)[1]
            for i in range(5):
                c = w
                for j in range(i):
                    c += ht * _A[i, j] * k[j]
                _, rd, rdd = _motion(mode, p + _C[i] * hp, duration, amplitude, ratio)
                if stiff:
                    v_a, dv_a = zero_re(kind, dp, mu1, mu2, l1, l2, rd, rdd)
                else:
                    v_a, dv_a = v_ref, 0.0
                vas[i] = v_a
                # Stage: w = c + hg (F(v_a + w) / M - dv_a). Its root lies between the
                # explicit part and the zero-Re velocity, which the body anchors bracket.
                shifted = c - hg * dv_a
                a1, a2 = -l1 * rd - v_a, l2 * rd - v_a
                lower = min(min(a1, a2), shifted)
                upper = max(max(a1, a2), shifted)
                guess = c + hg * (k[i - 1] if i > 0 else k_prev)
                ws[i] = solve_increasing(kind, dp, mu1, mu2, l1, l2, rd, v_a, shifted, coef,
                                         lower, upper, guess, vtol)
                vs[i] = v_a + ws[i]
                k[i] = (ws[i] - c) / hg
                slopes[i] = force_slope(kind, dp, mu1, mu2, l1, l2, vs[i], rd)[1] / total
            xi_new = xi
            x_a_new = x_a
            err_w = 0.0
            err_xi = 0.0
            err_xa = 0.0
            for i in range(5):
                xi_new += ht * _B[i] * ws[i]
                err_w += ht * _E[i] * k[i]
                err_xi += ht * _E[i] * ws[i]
                if stiff and not homogeneous:
                    x_a_new += ht * _B[i] * vas[i]
                    err_xa += ht * _E[i] * vas[i]
            p_new = p_stop if last else p + hp
            if stiff and homogeneous:
                r_new = _motion(mode, p_new, duration, amplitude, ratio)[0]
                x_a_new = kappa * (r_new - r_start)
            # Shampine's filter: the raw embedded estimate overstates stiff-mode errors.
            filt = 1.0 - hg * slopes[4]
            err_w = 0.0 if not math.isfinite(filt) else err_w / filt
            if kinked:
                # A body speed crossing zero within the step meets the infinite-slope kink of
                # a power law with beta < 1: the solution is only C^1 there and the embedded
                # pair, built for smooth solutions, underestimates the error; be strict.
                crossed = False
                for i in range(5):
                    _, rd_i, _ = _motion(mode, p + _C[i] * hp, duration, amplitude, ratio)
                    if ((vs[i] + l1 * rd_i) * (v + l1 * rd_start) <= 0.0
                            or (vs[i] - l2 * rd_i) * (v - l2 * rd_start) <= 0.0):
                        crossed = True
                if crossed:
                    err_w *= KINK_SAFETY
                    err_xi *= KINK_SAFETY
            # Never ask for more than rounding of v and x themselves allows.
            ratio_err = max(abs(err_w) / (rtol * (vfloor + abs(ws[4])) + 16 * _EPS * abs(vs[4])),
                            abs(err_xi) / (rtol * (xfloor + abs(xi_new))
                                           + 16 * _EPS * (abs(x) + abs(x_a_new))))
            if stiff and not homogeneous:
                ratio_err = max(ratio_err, abs(err_xa) / (rtol * (lscale + abs(x_a_new))))
            if not math.isfinite(ratio_err):
                raise FloatingPointError("integrate: non-finite error estimate")
            if ratio_err <= 1.0 or fixed:
                if fixed and p + hp >= grid[grid_index]:
                    grid_index += 1
                if sensitivity:
                    for i in range(5):
                        rhs = dv
                        for j in range(i):
                            rhs += ht * _A[i, j] * ks[j]
                        # An infinite slope (power-law kink) pins the stage: Y_i = 0.
                        ys[i] = rhs / (1.0 - hg * slopes[i])
                        ks[i] = (ys[i] - rhs) / hg
                    for i in range(5):
                        dx += ht * _B[i] * ys[i]
                    dv = ys[4]
                w, xi, x_a = ws[4], xi_new, x_a_new
                v = vs[4]
                if stiff:
                    x = x0 + x_a + xi
                else:
                    x = x0 + v_ref * (p_new - p0) * duration + xi
                k_prev = k[4]
                p = p_new
                n_steps += 1
                if dense:
                    if n_dense == cap:
                        bigger = np.empty((2 * cap, 4))
                        bigger[:cap] = table
                        table = bigger
                        cap *= 2
                    table[n_dense, 0], table[n_dense, 1], table[n_dense, 2] = p, v, x
                    table[n_dense, 3] = force_slope(kind, dp, mu1, mu2, l1, l2, v, rd)[0] / total
                    n_dense += 1
                factor = 0.9 * ratio_err ** -0.25 if ratio_err > 0 else 5.0
                h = max(h, hp) if last else hp * min(5.0, max(0.2, factor))
            else:
                n_rejected += 1
                h = hp * max(0.1, 0.9 * ratio_err ** -0.25)
    return v, x, dv, dx, n_steps, n_rejected, table[:n_dense].copy()


@njit(cache=True)
def periodic(kind, dp, mu1, mu2, m1, m2, period, amplitude, ratio, rtol, stiff, vfloor,
             xfloor, v_guess, max_cycles):
    """Newton shooting on the cycle map; returns (v0, net, slope, cycles, converged).

    Adaptive cycles bring v0 to the level where the cycle map's residual is rounding and
    step-selection noise; then the step grid of the last adaptive cycle is frozen, and the
    (now continuous) discrete fixed-point equation is solved to rounding, so the noise is not
    amplified by 1 / (1 - P') when transients decay slowly (large mass). The residual
    g(v) = P(v) - v decreases (P' < 1), so that root is bracketed: Newton's step where it
    gains, the bracket's secant or midpoint where it does not (on a frozen grid a stage near a
    power law's infinite-slope kink makes P only piecewise smooth; measured: Newton alone
    cycled between two points at beta 0.25, Re 44). A fixed point found on a grid chosen by
    a cycle that started away from it is not accepted: the grid is chosen again on a cycle
    from there (measured: a grid chosen on the second cycle from rest, far off, gave the net
    2e-3 relative off at beta 0.25, Re 44, reported converged).
    """
    tol = 1e-3 * rtol * vfloor
    v0 = v_guess
    grid = np.empty(0)
    grid_start = math.nan
    previous = math.inf
    regrid = False
    lo, hi, g_lo, g_hi = -math.inf, math.inf, 0.0, 0.0
    for cycle in range(1, max_cycles + 1):
        adaptive = grid.size == 0
        v1, x1, dv1, dx1, _, _, table = integrate(
            kind, dp, mu1, mu2, m1, m2, MODE_GAIT, period, amplitude, ratio, 0.0, 1.0, v0, 0.0,
            rtol, vfloor, xfloor, amplitude, stiff, True, adaptive, grid)
        residual = v1 - v0
        correction = -residual / (dv1 - 1.0)
        if not math.isfinite(correction):
            break
        if adaptive:
            if abs(correction) <= tol:
                # Add back the last correction's first-order effect on the displacement.
                return v0 + correction, x1 + dx1 * correction, dv1, cycle, True
            noise = 10.0 * (rtol * vfloor + 16 * _EPS * abs(v0))
            if regrid or (cycle > 1 and (abs(residual) <= noise
                                         or abs(correction) >= 0.5 * previous)):
                # At the noise level of the adaptive steps, or no longer gaining (that is the
                # step-selection noise, which can exceed rtol where the cycle ends on a power
                # law's kink): freeze this cycle's step grid.
                grid = table[:, 0].copy()
                grid_start = v0
                regrid = False
                lo, hi = -math.inf, math.inf
                previous = math.inf
        if grid.size > 0:
            if residual > 0.0:
                lo, g_lo = v0, residual
            else:
                hi, g_hi = v0, residual
            # A cycle's rounding (~1e3 steps), amplified in the fixed point by 1 / (1 - P').
            rounding = 1e3 * _EPS * (abs(v0) + vfloor) / max(1.0 - dv1, _EPS)
            step_tol = max(tol, rounding)
            if abs(correction) <= step_tol or hi - lo <= step_tol:
                if residual == 0.0 or abs(correction) <= step_tol:
                    v_star, net = v0 + correction, x1 + dx1 * correction
                else:
                    v_star, net = v0, x1
                if abs(v_star - grid_start) <= 1e-6 * (abs(v_star) + vfloor):
                    return v_star, net, dv1, cycle, True
                # The grid was chosen on a cycle away from this fixed point: choose again.
                grid = np.empty(0)
                regrid = True
                v0 = v_star
                continue
            target = v0 + correction
            bracketed = math.isfinite(lo) and math.isfinite(hi)
            if bracketed and (not lo < target < hi or abs(correction) >= 0.5 * previous):
                target = lo - g_lo * (hi - lo) / (g_hi - g_lo)
                if not lo < target < hi or abs(target - v0) >= 0.5 * previous:
                    target = 0.5 * (lo + hi)
            previous = abs(target - v0)
            v0 = target
            continue
        previous = abs(correction)
        v0 += correction
    return v0, math.nan, math.nan, max_cycles, False
