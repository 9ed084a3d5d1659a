"""Compiled periodic collocation: the steady state of eq. dynamics_com as one boundary problem.

The periodic orbit v(t) = v(t + T) of ``M v' = F(t, v)`` is approximated on a mesh of pieces
[t_k, t_k+1] of [0, T] by polynomials of degree s in a piece variable tau in [0, 1], collocated
at the s right Radau points (Radau IIA: L-stable, stiffly accurate, order 2s - 1 at the mesh
points). The unknowns are the velocities at all collocation points; the last point of each
piece is the start of the next, and the last point of the last piece is v(T) = v(0). Newton's
method on all of them at once costs one drag evaluation per point and iteration; its linear
algebra is an s x s solve per piece plus a scalar periodic closure, because the pieces are
coupled only through their start values (a cyclic affine recursion, whose product of slopes
is the discrete cycle map's derivative P').

Where a body velocity u = x1' or x2' crosses zero, a power law (beta not an odd integer) is
not smooth: F has a term |u|^beta. There the mesh breaks at the crossing t*, and the two
pieces that meet there use t = t* +- H |tau'|^q (tau' the distance from t* in tau), with q
chosen so that |t - t*|^beta is a polynomial in tau: the orbit is then smooth in tau on both
sides, and collocation keeps its order. The crossing moves as the orbit converges; it is
re-located from the orbit (Newton's step on u(t*) = 0) until it stays put. The collocation
point at t* itself has zero weight (dt/dtau = 0), so the infinite drag slope there never
enters Newton's matrix.

At small Re a power law with beta < 1 (an orbit solved ``kinked``) crosses a body's zero
velocity with the orbit nearly at rest there: the body's velocity follows the quasi-static
balance, ~ |t - t*|^(1 / beta), and Newton's linear step in the value overshoots the
|u|^beta drag (for beta = 1/2 it alternates for good, for beta < 1/2 it diverges), and the
crossing moves with the orbit like a double root, which Newton's step on u(t*) = 0 chases
without end. There the mesh gets no breakpoint at the crossings (they are resolved by the
refinement, which splits a piece across one around it), no smeared slope, and where
the drag is stiff (w |F_v| / M > 1) and the step reaches a tenth of the way to a body's zero
velocity, Newton's step moves the drag by what it predicts and the value follows by
inverting the drag (a bracketed scalar root): the drag's inverse is smooth where the drag
has its infinite slope.

Each piece is checked by the Legendre coefficients of its polynomial (the two highest against
the velocity tolerance: the error of the interior values, which is what the net displacement
integrates) and by a Gauss quadrature of the drag along the polynomial against the Radau sum
(what the piece's end value misses, which the cycle map amplifies by 1 / (1 - P')); a piece
that fails either is split, and the orbit re-solved from its interpolant.

Units: SI; times in s, velocities in m/s, forces in N.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.special import roots_jacobi

from ._kernels import CARREAU, POWER, eta_slope, gait_shape, periodic, zero_re

#: Collocation points per piece (measured over the frozen orbits: 10 and 12 cost least,
#: 8 and 16 about 1.3x and 1.5x more).
STAGES = 10
#: The absolute floor of the target error of the net displacement, in units of the amplitude
#: and of rtol: at rtol 1e-9 the floor is 1e-12 A, a tenth of the accuracy claim's.
XFLOOR = 1e-3
#: Below this Re a Carreau-Yasuda orbit's body-velocity zeros get no breakpoint: the cycle map
#: amplifies what a piece misses there only by 1 / (1 - P') ~ Re.
CROSSING_REYNOLDS = 10.0
#: How much more of the Legendre check a smooth piece (plain, no body-velocity zero at its
#: points, in an orbit not solved ``kinked``) is allowed than the velocity tolerance. Its
#: interior error, O(h^(s+1)), which that check measures, reaches the net displacement only at
#: the order of the mesh points, 2s - 1: the net is the Radau collocation of x' = v along
#: with the orbit. But it is an estimate, not a bound: measured 2026-12-22 over the 514 frozen
#: orbits (the accuracy, benchmark, map and random sets), 30 leaves the worst error (0.43 of
#: the claim) and the change when rtol is tightened 100x (0.78 of it) as they were, 100 took
#: one orbit (synovial, Re 0.40) from 0.001 to 0.54 of the claim, and 1000 applied to every
#: piece, kinks included, missed the claim 29x at beta 0.25. 30 costs up to 22 % less at the
#: benchmark's large masses (synovial, m1 = 2 kg: 0.24 to 0.19 ms an orbit).
SMOOTH_ALLOWANCE = 30.0
#: Largest number of pieces of one orbit.
MAX_PIECES = 2048
#: Piece kinds: an ordinary piece, one that ends at a zero of a body velocity (t* at its
#: end), one that starts at one.
PLAIN, TO_KINK, FROM_KINK = 0, 1, 2
#: The order of accuracy a piece at a body-velocity zero shows when split (measured: about 6
#: where the crossing is near a stroke end, where u' is small, not STAGES): the number of
#: parts of a failing one is sized by it, which saves a pass there.
KINK_ORDER = 6.0
#: The same for a piece across a body-velocity zero without a breakpoint there (an orbit
#: solved ``kinked``): about 1 (measured 2026-12-22: its excess halves as it is halved).
CROSSING_ORDER = 1.0
#: The smallest middle part of such a piece split around its crossing, in units of the piece
#: (measured 2026-12-22 on the frozen orbits solved ``kinked``: 1/32 costs least, 1/16, 1/8
#: and 1/4 1.07x, 1.2x and 1.45x more; halving instead 1.5x more).
CROSSING_SPLIT = 1.0 / 32.0
#: A ``kinked`` Newton step moves a stiff value through the drag where it reaches this
#: fraction of the way to a body's zero velocity, elsewhere linearly (measured 2026-12-22 on
#: the frozen orbits solved ``kinked``: 0.1 costs 1.4x to 2.6x less than moving every stiff
#: value through the drag, 0.01 1.3x to 2.4x less).
NEAR_ZERO = 0.1

STATUS_OK, STATUS_NO_NEWTON, STATUS_MESH, STATUS_NONFINITE = 0, 1, 2, 3
#: (4, "not attempted", was a point left to shooting before collocation solved all of them)
STATUS_NO_SHOOTING = 5
STATUS_TEXT = {
    STATUS_OK: "ok",
    STATUS_NO_NEWTON: "Newton's method on the collocation equations did not converge",
    STATUS_MESH: "the mesh did not resolve the orbit within the piece and pass limits",
    STATUS_NONFINITE: "non-finite values in the collocation equations",
    STATUS_NO_SHOOTING: "Newton shooting on the cycle map did not converge",
}

_EPS = 2.220446049250313e-16


def radau_tableau(s: int):
    """Right Radau points ``c`` (c_s = 1), the Radau IIA matrix ``A``; the matrix taking the
    values at the s + 1 points (0, c_1, .., c_s) to Legendre coefficients on [0, 1]; s + 2
    Gauss-Legendre points and weights on [0, 1], and the matrix taking those values to the
    polynomial's values at the Gauss points."""
    x = roots_jacobi(s - 1, 1.0, 0.0)[0] if s > 1 else np.empty(0)
    c = np.concatenate([(x + 1.0) / 2.0, [1.0]])
    g, gw = np.polynomial.legendre.leggauss(s + 2)
    g, gw = (g + 1.0) / 2.0, gw / 2.0
    a = np.zeros((s, s))
    for i in range(s):
        tau = c[i] * g
        for j in range(s):
            basis = np.ones_like(tau)
            for k in range(s):
                if k != j:
                    basis *= (tau - c[k]) / (c[j] - c[k])
            a[i, j] = c[i] * gw @ basis
    points = np.concatenate([[0.0], c])
    vander = np.polynomial.legendre.legvander(2.0 * points - 1.0, s)
    to_legendre = np.linalg.inv(vander)
    gx, gw = np.polynomial.legendre.leggauss(s + 2)
    gx, gw = (gx + 1.0) / 2.0, gw / 2.0
    # values at the s + 1 points -> values at the Gauss points (Lagrange)
    to_gauss = np.ones((gx.size, s + 1))
    for j in range(s + 1):
        for k in range(s + 1):
            if k != j:
                to_gauss[:, j] *= (gx - points[k]) / (points[j] - points[k])
    return c, a, to_legendre, gx, gw, to_gauss


def kink_substitution(kind: int, dp) -> tuple[float, float]:
    """How the mesh meets a zero of a body velocity u: (q, p), the power q of the piece
    substitution there (0: no special piece) and the exponent p of the non-smooth term |u|^p
    of the drag.

    Power laws: p = beta, and q is the smallest integer up to 8 with q beta an integer (then
    |t - t*|^beta is a polynomial in the piece variable), else ceil(2 / beta); odd-integer
    exponents are polynomials (no special piece). Carreau-Yasuda: the term |u|^a u, p = 1 + a,
    only C^2 or smoother for a >= 1 but amplified by the cycle map at large Re, gets an
    aligned breakpoint (q = 1) unless a is an even integer (analytic, (0, 0)) or p > 4
    (q = 0: refinement alone resolves it, and a piece across a crossing is held to the
    velocity tolerance times 1 - P', :func:`solve_orbit`). Measured 2026-12-22: synovial
    (a = 4.775) 1.4x to 1.9x cheaper so at Re 10 to 100 and 1.7x above (195 random designs at
    Re 100 to 4e5), within 0.18 of the claim on its frozen orbits above Re 10 and 0.14 on the
    random ones; a = 1.5 and 2.5 cost about as much either way. Without the 1 - P' a piece
    across the crossing passed both checks by chance (synovial, Re 198: its quadrature check
    came out 0, the net 2.3 claims off).
    """
    if kind == POWER:
        beta = float(dp[0])
        if beta == round(beta) and round(beta) % 2 == 1:
            return 0.0, 0.0
        for q in range(1, 9):
            if abs(q * beta - round(q * beta)) < 1e-9:
                return float(q), beta
        return float(math.ceil(2.0 / beta)), beta
    if kind == CARREAU:
        a = float(dp[3])
        if a == round(a) and round(a) % 2 == 0:
            return 0.0, 0.0
        return (0.0 if 1.0 + a > 4.0 else 1.0), 1.0 + a
    return 0.0, 0.0


@njit(cache=True)
def _phi(kind, q, tau):
    """Time fraction of the piece at piece variable tau, and its derivative d/dtau."""
    # (q = 2, beta = 1/2's, by products: pow was a tenth of such an orbit's cost, in the
    # layouts and transfers of the pieces at its crossings)
    if kind == FROM_KINK:
        if q == 2.0:
            return tau * tau, 2.0 * tau
        return tau**q, q * tau ** (q - 1.0) if tau > 0.0 else (1.0 if q == 1.0 else 0.0)
    if kind == TO_KINK:
        r = 1.0 - tau
        if q == 2.0:
            return 1.0 - r * r, 2.0 * r
        return 1.0 - r**q, q * r ** (q - 1.0) if r > 0.0 else (1.0 if q == 1.0 else 0.0)
    return tau, 1.0


@njit(cache=True)
def _phi_inverse(kind, q, x):
    """Piece variable tau of the time fraction x in [0, 1]."""
    x = min(max(x, 0.0), 1.0)
    if kind == FROM_KINK:
        return math.sqrt(x) if q == 2.0 else x ** (1.0 / q)
    if kind == TO_KINK:
        return 1.0 - (math.sqrt(1.0 - x) if q == 2.0 else (1.0 - x) ** (1.0 / q))
    return x


@njit(cache=True)
def _solve_small(a, x, y, n):
    """Solve a X = x and a Y = y in place (n x n, Gaussian elimination with partial pivoting;
    ``a`` is destroyed, ``x`` and ``y`` become the solutions)."""
    for col in range(n):
        piv = col
        best = abs(a[col, col])
        for r in range(col + 1, n):
            if abs(a[r, col]) > best:
                best = abs(a[r, col])
                piv = r
        if piv != col:
            # (the columns left of col are eliminated: never read again)
            for cc in range(col, n):
                held = a[col, cc]
                a[col, cc] = a[piv, cc]
                a[piv, cc] = held
            held = x[col]
            x[col] = x[piv]
            x[piv] = held
            held = y[col]
            y[col] = y[piv]
            y[piv] = held
        d = a[col, col]
        xc = x[col]
        yc = y[col]
        for r in range(col + 1, n):
            f = a[r, col] / d
            if f != 0.0:
                for cc in range(col + 1, n):
                    a[r, cc] -= f * a[col, cc]
                x[r] -= f * xc
                y[r] -= f * yc
    for r in range(n - 1, -1, -1):
        sx = x[r]
        sy = y[r]
        for cc in range(r + 1, n):
            sx -= a[r, cc] * x[cc]
            sy -= a[r, cc] * y[cc]
        x[r] = sx / a[r, r]
        y[r] = sy / a[r, r]


@njit(cache=True)
def _layout(tb, kinds, qs, n_pieces, c, period, amplitude, ratio, weight, rd):
    """Collocation weights dt/dtau and shape rates r' at every point of the mesh."""
    s = c.size
    for k in range(n_pieces):
        h = tb[k + 1] - tb[k]
        for i in range(s):
            x, dx = _phi(kinds[k], qs[k], c[i])
            weight[k, i] = h * dx
            rd[k, i] = gait_shape((tb[k] + x * h) / period, period, amplitude, ratio)[1]


@njit(cache=True)
def _evaluate(kind, dp, mu1, mu2, l1, l2, vref, v, rd, n_pieces, force, slope, mag, smear):
    """Drag force F, its slope dF/dv and the size of its terms mu1|eta1| + mu2|eta2|, at the
    velocities vref + v.

    Within ``smear`` (m/s) of a body's zero velocity the slope is the secant over +-smear:
    an infinite slope there (a power law with beta < 1) would pin the value for good, where
    Newton has to move it across (0 turns this off).
    """
    s = v.shape[1]
    for k in range(n_pieces):
        for i in range(s):
            u1 = vref + v[k, i] + l1 * rd[k, i]
            u2 = vref + v[k, i] - l2 * rd[k, i]
            e1, s1 = eta_slope(kind, dp, u1)
            e2, s2 = eta_slope(kind, dp, u2)
            if abs(u1) < smear:
                s1 = (eta_slope(kind, dp, u1 + smear)[0]
                      - eta_slope(kind, dp, u1 - smear)[0]) / (2.0 * smear)
            if abs(u2) < smear:
                s2 = (eta_slope(kind, dp, u2 + smear)[0]
                      - eta_slope(kind, dp, u2 - smear)[0]) / (2.0 * smear)
            force[k, i] = -mu1 * e1 - mu2 * e2
            slope[k, i] = -mu1 * s1 - mu2 * s2
            mag[k, i] = mu1 * abs(e1) + mu2 * abs(e2)


@njit(cache=True)
def _residual(vref, v, force, mag, weight, n_pieces, a, total, res):
    """Collocation residuals E = V - v_start - A (w F) / M; returns max |E| over its rounding
    level (8 ulps of the terms that make it up): at or below 1 nothing more can be gained."""
    s = v.shape[1]
    worst = 0.0
    wforce = np.empty(s)
    wmag = np.empty(s)
    for k in range(n_pieces):
        start = v[k - 1, s - 1] if k > 0 else v[n_pieces - 1, s - 1]
        # (the weighted drag once per point, not per row: this runs at every evaluation; a
        # zero-weight point, where the drag slope may be infinite, adds nothing)
        for j in range(s):
            w = weight[k, j] / total
            wforce[j] = w * force[k, j] if w != 0.0 else 0.0
            wmag[j] = abs(w) * mag[k, j] if w != 0.0 else 0.0
        for i in range(s):
            acc = 0.0
            size = abs(v[k, i]) + abs(start) + abs(vref)
            for j in range(s):
                acc += a[i, j] * wforce[j]
                size += abs(a[i, j]) * wmag[j]
            e = v[k, i] - start - acc
            res[k, i] = e
            scaled = abs(e) / (8.0 * _EPS * size + 1e-300)
            if not scaled <= worst:
                worst = scaled if math.isfinite(scaled) else math.inf
    return worst


#: Largest elimination multiplier the lockstep solve of :func:`_newton_step` accepts for a
#: piece (else that piece is solved again with partial pivoting). Its matrices
#: diag(sigma) + A diag(1 - sigma), sigma in [0, 1] (the drag slope is never positive), need no
#: pivoting: measured over 40000 random sigma (uniform, 0 or 1, within 1e-12 of 0 or 1), the
#: multipliers stay below 3, the growth below 1.3, and the error within 3 ulps times the
#: condition number.
_MAX_MULTIPLIER = 4.0


# (error_model numpy: a division by a zero pivot gives inf, which flags the piece, where
# Python's check for it would keep the loops over pieces from vectorising)
@njit(cache=True, error_model="numpy")
def _newton_step(slope, res, weight, n_pieces, a, total, step, work_x, work_z, dforce,
                 force_x, force_z):
    """The Newton correction of all collocation values (cyclic affine recursion), and in
    ``dforce`` the change of the drag F_v dv it predicts (N; finite where the slope is
    infinite and the value pinned).

    Columns are scaled by sigma = 1 / (1 + w |F_v| / M), so that a large or infinite drag
    slope pins its value instead of overflowing. Returns the discrete cycle-map slope (the
    product of the pieces' end-value sensitivities).

    The pieces' s x s systems are eliminated in lockstep, without pivoting, in arrays with the
    piece index last: the loops over pieces are unit-stride and vectorise (the solves were a
    third of the time of a slow orbit). A piece whose multipliers exceed
    :data:`_MAX_MULTIPLIER` (none in that sampling) is solved again with partial pivoting.
    """
    s = slope.shape[1]
    # (padded to whole vectors of 8; to 16, LLVM's unrolled loop, idle lanes cost more than
    # a scalar rest: measured 2026-12-25, 1 to 4 % an orbit at 18 to 23 pieces)
    n = -(-n_pieces // 8) * 8
    # the augmented systems [m | x | z], piece index last
    g = np.empty((s, s + 2, n))
    sigma = np.empty((s, n))
    ds = np.empty((s, n))
    f = np.empty(n)
    growth = np.zeros(n)
    for j in range(s):
        sig, dsj, xj, zj = sigma[j], ds[j], g[j, s], g[j, s + 1]
        for k in range(n_pieces):
            w = weight[k, j]
            d = slope[k, j] / total
            sk = 1.0 / (1.0 + w * abs(d))
            dk = -w * (d * sk)
            if math.isinf(d):
                sk, dk = 0.0, -w * (-1.0 / w)
            if w == 0.0:
                sk, dk = 1.0, 0.0
            sig[k], dsj[k] = sk, dk
            xj[k] = -res[k, j]
            zj[k] = 1.0
        # (lanes past the last piece solve the identity)
        for k in range(n_pieces, n):
            sig[k], dsj[k], xj[k], zj[k] = 1.0, 0.0, 0.0, 1.0
    for i in range(s):
        for j in range(s):
            aij = a[i, j]
            row = g[i, j]
            dsj = ds[j]
            for k in range(n):
                row[k] = aij * dsj[k]
        row = g[i, i]
        sig = sigma[i]
        for k in range(n):
            row[k] += sig[k]
    # (the loops over pieces run on 1-d rows: the form LLVM vectorises)
    for col in range(s):
        pivot = g[col, col]
        for r in range(col + 1, s):
            below = g[r, col]
            for k in range(n):
                fk = below[k] / pivot[k]
                f[k] = fk
                growth[k] = max(growth[k], abs(fk))
            for cc in range(col + 1, s + 2):
                row = g[r, cc]
                upper = g[col, cc]
                for k in range(n):
                    row[k] -= f[k] * upper[k]
    for r in range(s - 1, -1, -1):
        xr, zr = g[r, s], g[r, s + 1]
        for cc in range(r + 1, s):
            coef, xc, zc = g[r, cc], g[cc, s], g[cc, s + 1]
            for k in range(n):
                xr[k] -= coef[k] * xc[k]
                zr[k] -= coef[k] * zc[k]
        diag = g[r, r]
        for k in range(n):
            xr[k] /= diag[k]
            zr[k] /= diag[k]
    for k in range(n_pieces):
        if not growth[k] <= _MAX_MULTIPLIER:
            mk = np.empty((s, s))
            for i in range(s):
                for j in range(s):
                    mk[i, j] = a[i, j] * ds[j, k]
                mk[i, i] += sigma[i, k]
                g[i, s, k] = -res[k, i]
                g[i, s + 1, k] = 1.0
            _solve_small(mk, g[:, s, k], g[:, s + 1, k], s)
    for j in range(s):
        sig, xj, zj = sigma[j], g[j, s], g[j, s + 1]
        for k in range(n_pieces):
            work_x[k, j] = sig[k] * xj[k]
            work_z[k, j] = sig[k] * zj[k]
            # w F_v dv / M is -(1 - sigma) times the scaled unknown
            w = weight[k, j]
            fj = -(1.0 - sig[k]) * total / w if w != 0.0 else 0.0
            force_x[k, j] = fj * xj[k]
            force_z[k, j] = fj * zj[k]
    # d_{k+1} = a_k + b_k d_k around the cycle; d_0 = d_K.
    alpha = 0.0
    beta = 1.0
    for k in range(n_pieces):
        alpha = work_x[k, s - 1] + work_z[k, s - 1] * alpha
        beta *= work_z[k, s - 1]
    d = alpha / (1.0 - beta)
    for k in range(n_pieces):
        for i in range(s):
            step[k, i] = work_x[k, i] + work_z[k, i] * d
            dforce[k, i] = force_x[k, i] + force_z[k, i] * d
        d = step[k, s - 1]
    return beta


@njit(cache=True)
def _velocity_at_force(kind, dp, mu1, mu2, l1, l2, rd, target, v, guess):
    """The velocity V whose drag F(V) is ``target`` (N) at shape rate ``rd``, starting from
    ``v`` and ``guess``: F decreases in V, so a bracket follows by widening steps from v and
    the root by safeguarded Newton (bisection where Newton leaves the bracket: at a body's
    zero velocity the slope is infinite)."""
    aim = -target
    e1 = eta_slope(kind, dp, v + l1 * rd)[0]
    e2 = eta_slope(kind, dp, v - l2 * rd)[0]
    g_v = mu1 * e1 + mu2 * e2 - aim
    if g_v == 0.0:
        return v
    direction = 1.0 if g_v < 0.0 else -1.0
    width = max(abs(guess - v), 4.0 * _EPS * abs(v) + 1e-300)
    other = v
    for _ in range(200):
        other = v + direction * width
        e1 = eta_slope(kind, dp, other + l1 * rd)[0]
        e2 = eta_slope(kind, dp, other - l2 * rd)[0]
        g_other = mu1 * e1 + mu2 * e2 - aim
        if g_other == 0.0:
            return other
        if (g_other > 0.0) == (g_v < 0.0):
            break
        v = other
        width *= 4.0
    lo, hi = (v, other) if direction > 0.0 else (other, v)
    w = guess if lo < guess < hi else 0.5 * (lo + hi)
    for _ in range(200):
        e1, s1 = eta_slope(kind, dp, w + l1 * rd)
        e2, s2 = eta_slope(kind, dp, w - l2 * rd)
        g = mu1 * e1 + mu2 * e2 - aim
        if g == 0.0:
            return w
        if g < 0.0:
            lo = w
        else:
            hi = w
        dg = mu1 * s1 + mu2 * s2
        new = w - g / dg if math.isfinite(dg) and dg > 0.0 else math.nan
        if not lo < new < hi:
            new = 0.5 * (lo + hi)
        if (abs(new - w) <= 2.0 * _EPS * abs(w)
                or hi - lo <= 4.0 * _EPS * max(abs(lo), abs(hi))):
            return new
        w = new
    return w


@njit(cache=True)
def _trial_values(kind, dp, mu1, mu2, l1, l2, vref, v, step, dforce, force, slope, weight, rd,
                  n_pieces, total, lam, trial):
    """Newton's values v + lam step, except where the drag is stiff (w |F_v| / M > 1) and the
    step reaches :data:`NEAR_ZERO` of the way to a body's zero velocity: there the drag moves by
    lam times the change Newton predicts and the value follows it. The
    drag's inverse is smooth where the drag has an infinite slope (a power law with beta < 1
    at a zero body velocity), where Newton's step in the value overshoots by a factor
    1 / beta - 1 or more (for ``|u|^beta``: Newton on it alternates or diverges)."""
    s = v.shape[1]
    for k in range(n_pieces):
        for i in range(s):
            linear = v[k, i] + lam * step[k, i]
            w = weight[k, i]
            # (a step within a tenth of the distance to the nearest body's zero velocity sees
            # the drag smooth: the linear update is good there, and costs no root)
            near = min(abs(vref + v[k, i] + l1 * rd[k, i]), abs(vref + v[k, i] - l2 * rd[k, i]))
            if (w != 0.0 and w * abs(slope[k, i]) > total
                    and not lam * abs(step[k, i]) < NEAR_ZERO * near):
                trial[k, i] = _velocity_at_force(kind, dp, mu1, mu2, l1, l2, rd[k, i],
                                                 force[k, i] + lam * dforce[k, i],
                                                 vref + v[k, i], vref + linear) - vref
            else:
                trial[k, i] = linear


@njit(cache=True)
def _settled(step, previous_step, tol, speed):
    """Whether a full Newton step of size ``step`` (m/s, largest over the values) leaves the
    iterate within ``tol``: it is within it itself, or Newton converges quadratically (the
    step fell 1000-fold, and is below 1e-6 of the stroke ``speed``) and the next step, ~ this
    one squared over the last, is within a hundredth of it."""
    return step <= tol or (step < 1e-3 * previous_step and step <= 1e-6 * speed
                           and step * (step / previous_step) ** 2 <= 1e-2 * tol)


@njit(cache=True)
def _legendre_coefficients(to_legendre, start, values, coef):
    """Legendre coefficients on [0, 1] of the polynomial through (0, start), (c_i, values_i)."""
    m = coef.size
    for q in range(m):
        acc = to_legendre[q, 0] * start
        for j in range(1, m):
            acc += to_legendre[q, j] * values[j - 1]
        coef[q] = acc


#: Legendre's three-term recurrence P_q+1 = UP_q x P_q + BACK_q P_q-1 (degrees up to 63).
_LEGENDRE_UP = np.array([(2.0 * q + 1.0) / (q + 1.0) for q in range(65)])
_LEGENDRE_BACK = np.array([-q / (q + 1.0) for q in range(65)])


@njit(cache=True)
def _legendre_value(coef, tau):
    """The Legendre series ``coef`` on [0, 1] at tau in [0, 1] (Clenshaw's recurrence: no
    division, where the barycentric form took one per node; the transfers of the orbit between
    meshes were a fifth of an orbit's cost at large mass)."""
    x = 2.0 * tau - 1.0
    b1 = 0.0
    b2 = 0.0
    for q in range(coef.size - 1, 0, -1):
        b0 = coef[q] + _LEGENDRE_UP[q] * x * b1 + _LEGENDRE_BACK[q + 1] * b2
        b2 = b1
        b1 = b0
    return coef[0] + x * b1 - 0.5 * b2


@njit(cache=True)
def _uniform_velocity(kind, dp, mu1, mu2, l1, l2, rd, weight, n_pieces, b):
    """The constant velocity whose cycle-mean drag is zero (the large-Re limit of the orbit)."""
    s = rd.shape[1]
    lo = math.inf
    hi = -math.inf
    for k in range(n_pieces):
        for i in range(s):
            a1 = -l1 * rd[k, i]
            a2 = l2 * rd[k, i]
            lo = min(lo, min(a1, a2))
            hi = max(hi, max(a1, a2))
    v = 0.5 * (lo + hi)
    for _ in range(100):
        g = 0.0
        dg = 0.0
        for k in range(n_pieces):
            for i in range(s):
                e1, s1 = eta_slope(kind, dp, v + l1 * rd[k, i])
                e2, s2 = eta_slope(kind, dp, v - l2 * rd[k, i])
                g += weight[k, i] * b[i] * (mu1 * e1 + mu2 * e2)
                dg += weight[k, i] * b[i] * (mu1 * s1 + mu2 * s2)
        if g == 0.0:
            return v
        if g > 0.0:
            hi = v
        else:
            lo = v
        new = v - g / dg if math.isfinite(dg) and dg > 0.0 else math.nan
        if not (lo < new < hi):
            new = 0.5 * (lo + hi)
        if abs(new - v) <= 4.0 * _EPS * abs(v) + 1e-300 or hi - lo <= 4.0 * _EPS * abs(v):
            return new
        v = new
    return v


@njit(cache=True)
def _initial_mesh(period, join, tau, n_initial, tb):
    """Breakpoints 0 < .. < join < .. < T; with a relaxation time ``tau`` << T, each stroke's
    first pieces grow geometrically from tau: the jump of the third derivative of r at a
    stroke start leaves a layer of that width in the orbit. Returns the number of pieces."""
    n = 0
    tb[0] = 0.0
    for half in range(2):
        t0 = 0.0 if half == 0 else join
        t1 = join if half == 0 else period
        length = t1 - t0
        pos = t0
        if 0.0 < tau < 0.05 * length:
            piece = tau
            while pos + 2.5 * piece < t0 + length / n_initial:
                n += 1
                pos += piece
                tb[n] = pos
                piece *= 4.0
        for k in range(n_initial):
            n += 1
            tb[n] = pos + (t1 - pos) * (k + 1) / n_initial
        tb[n] = t1
    return n


@njit(cache=True)
def _find_crossing(k, start, v, vref, rd, tb, kinds, qs, c, to_legendre, l1, l2, period,
                   amplitude, ratio):
    """Time in piece k where a body velocity changes sign (and which body: 1 or 2), or -1;
    the velocities are vref + v."""
    s = c.size
    h = tb[k + 1] - tb[k]
    rd_start = rd[k - 1, s - 1] if k > 0 else 0.0
    prev1 = vref + start + l1 * rd_start
    prev2 = vref + start - l2 * rd_start
    tau_prev = 0.0
    coef = np.empty(s + 1)
    for i in range(s):
        u1 = vref + v[k, i] + l1 * rd[k, i]
        u2 = vref + v[k, i] - l2 * rd[k, i]
        body = 0
        if prev1 * u1 < 0.0:
            body = 1
        elif prev2 * u2 < 0.0:
            body = 2
        if body > 0:
            lo, hi = tau_prev, c[i]
            ulo = prev1 if body == 1 else prev2
            _legendre_coefficients(to_legendre, start, v[k], coef)
            for _b in range(80):
                mid = 0.5 * (lo + hi)
                vm = vref + _legendre_value(coef, mid)
                x = _phi(kinds[k], qs[k], mid)[0]
                rdm = gait_shape((tb[k] + x * h) / period, period, amplitude, ratio)[1]
                um = vm + l1 * rdm if body == 1 else vm - l2 * rdm
                if um * ulo > 0.0:
                    lo, ulo = mid, um
                else:
                    hi = mid
                if hi - lo <= 4.0 * _EPS:
                    break
            x = _phi(kinds[k], qs[k], 0.5 * (lo + hi))[0]
            return tb[k] + x * h, body
        prev1, prev2, tau_prev = u1, u2, c[i]
    return -1.0, 0


@njit(cache=True)
def _crosses(k, start, v, vref, rd, l1, l2):
    """Whether a body velocity changes sign in piece k (at its points; vref + v)."""
    s = v.shape[1]
    rd_start = rd[k - 1, s - 1] if k > 0 else 0.0
    prev1 = vref + start + l1 * rd_start
    prev2 = vref + start - l2 * rd_start
    for i in range(s):
        u1 = vref + v[k, i] + l1 * rd[k, i]
        u2 = vref + v[k, i] - l2 * rd[k, i]
        if prev1 * u1 <= 0.0 or prev2 * u2 <= 0.0:
            return True
        prev1, prev2 = u1, u2
    return False


@njit(cache=True)
def _kink_shift(k, tb, v, vref, force, rd, bodies, qs, n, l1, l2, mu1, mu2, total, period,
                amplitude, ratio, closure, kink_power, budget):
    """How far the crossing at the end of TO_KINK piece k should move (Newton's step on
    u(t*) = 0, within a quarter of the neighbouring pieces), or 0 when where it is costs the net
    displacement less than ``budget`` (m) and is off by under 1e-4 of those pieces."""
    s = v.shape[1]
    t1 = tb[k + 1]
    body = bodies[k]
    lever = l1 if body == 1 else -l2
    u_end = vref + v[k, s - 1] + lever * rd[k, s - 1]
    rdd = gait_shape(t1 / period, period, amplitude, ratio)[2]
    rate = force[k, s - 1] / total + lever * rdd
    shift = -u_end / rate if rate != 0.0 else 0.0
    # (a quarter: the piece beyond may end at another crossing, moving towards this one)
    limit = 0.25 * min(t1 - tb[k], tb[k + 2] - t1)
    shift = min(max(shift, -limit), limit)
    # what a crossing off by |shift| costs the net displacement: the |u|^p term over that
    # stretch, carried around the cycle by 1 / (1 - P')
    mu_b = mu1 if body == 1 else mu2
    cost = (period / max(closure, 1e-300) * mu_b / total * abs(rate) ** kink_power
            * abs(shift) ** (1.0 + kink_power))
    if cost > budget or abs(shift) > 1e-4 * limit:
        return shift
    return 0.0


@njit(cache=True)
def _transfer(tb, kinds, qs, n, v, new_tb, new_kinds, new_qs, m, new_v, c, to_legendre):
    """The orbit's piece polynomials on mesh (tb, n) evaluated at the points of (new_tb, m)."""
    s = c.size
    coef = np.empty(s + 1)
    have = -1
    old = 0
    same = 0
    for k in range(m):
        # a piece both meshes share keeps its values: most do from one pass to the next
        while same < n - 1 and tb[same] < new_tb[k]:
            same += 1
        if (tb[same] == new_tb[k] and tb[same + 1] == new_tb[k + 1]
                and kinds[same] == new_kinds[k] and qs[same] == new_qs[k]):
            new_v[k, :] = v[same, :]
            continue
        h = new_tb[k + 1] - new_tb[k]
        for i in range(s):
            t = new_tb[k] + _phi(new_kinds[k], new_qs[k], c[i])[0] * h
            while old < n - 1 and t > tb[old + 1]:
                old += 1
            while old > 0 and t < tb[old]:
                old -= 1
            if old != have:
                start = v[old - 1, s - 1] if old > 0 else v[n - 1, s - 1]
                _legendre_coefficients(to_legendre, start, v[old], coef)
                have = old
            tau = _phi_inverse(kinds[old], qs[old], (t - tb[old]) / (tb[old + 1] - tb[old]))
            new_v[k, i] = _legendre_value(coef, tau)


@njit(cache=True)
def solve_orbit(kind, dp, mu1, mu2, m1, m2, period, amplitude, ratio, tau, stiff, v_guess,
                has_guess, rtol, xfloor, q_kink, kink_power, kinked, c, a, to_legendre,
                gx, gw, to_gauss,
                n_initial, max_newton, max_passes, work, mesh, ints, diag):
    """Periodic orbit of one swimmer by collocation; see the module docstring.

    Parameters: drag ``kind`` and parameters ``dp``; mu1, mu2 (N per unit eta); m1, m2 (kg);
    the gait's period (s), amplitude (m) and contraction ratio; the relaxation time ``tau`` (s)
    and whether the orbit is ``stiff`` (Re < 1: start from the zero-Re motion, grade the mesh
    at the stroke starts), else start from rest (the uniform motion for a power law with
    beta < 1), or from ``v_guess`` (m/s) with ``has_guess``; ``rtol`` and ``xfloor`` (m):
    the target error of the net displacement is about rtol (|net| + xfloor); ``q_kink`` and
    ``kink_power`` from
    :func:`kink_substitution`; ``kinked``: the stiff values of a Newton step follow the drag
    it predicts (:func:`_trial_values`; for power laws with beta < 1 at small Re); the tableau of
    :func:`radau_tableau`; ``n_initial`` pieces per stroke to start with; iteration limits.
    ``work``, ``mesh``, ``ints`` are scratch arrays of :func:`workspace`; ``diag`` (shape
    (MAX_PIECES + 1, 2)) receives the final mesh (column 0) and each piece's error over its
    allowance (column 1).

    Returns (v0, net, slope, status, n_pieces, newton_iterations, evaluations).
    """
    s = c.size
    total = m1 + m2
    l1, l2 = m2 / total, m1 / total
    b = a[s - 1].copy()
    join = period / (1.0 + ratio)
    cap = MAX_PIECES
    tb, new_tb = mesh[0], mesh[1]
    qs, new_qs = mesh[2], mesh[3]
    kinds, new_kinds = ints[0], ints[1]
    bodies, new_bodies = ints[2], ints[3]
    qs[:] = 1.0
    kinds[:] = PLAIN
    bodies[:] = 0
    n = _initial_mesh(period, join, tau if stiff else 0.0, n_initial, tb)
    v, rd, weight, force, slope, mag, res, step = (work[0], work[1], work[2], work[3], work[4],
                                                   work[5], work[6], work[7])
    wx, wz, trial, tforce, tslope, tmag, new_v = (work[8], work[9], work[10], work[11],
                                                  work[12], work[13], work[14])
    dforce, fx, fz = work[15], work[16], work[17]
    vals = np.empty(s + 1)
    _layout(tb, kinds, qs, n, c, period, amplitude, ratio, weight, rd)
    # The unknowns are departures from vref (the first guess, the uniform motion or rest at
    # first, then the orbit's mean velocity after every pass): where the cycle map
    # amplifies rounding by 1 / (1 - P') ~ Re, they keep their own precision.
    vref = 0.0
    if has_guess:
        vref = v_guess
        v[:n] = 0.0
    elif stiff:
        for k in range(n):
            for i in range(s):
                v[k, i] = zero_re(kind, dp, mu1, mu2, l1, l2, rd[k, i], 0.0)[0]
    else:
        # From rest both bodies stop at the stroke ends, where a power law with beta < 1
        # has its infinite slope: there Newton from rest took 1 to 3 more iterations than
        # from the uniform motion. Elsewhere it takes about one more, where the uniform
        # motion costs six evaluations of the first mesh's drag (Carreau-Yasuda, Re 2 to 20:
        # 20 % of an orbit; measured 2026-12-25, the frozen orbits' results unchanged).
        if kind == POWER and dp[0] < 1.0:
            vref = _uniform_velocity(kind, dp, mu1, mu2, l1, l2, rd, weight, n, b)
        v[:n] = 0.0
    # (Newton in the drag needs the true slope: an infinite one just pins the value)
    smear = 1e-6 * amplitude / period if kind == POWER and dp[0] < 1.0 and not kinked else 0.0
    evaluations = 0
    iterations = 0
    beta = 0.0
    net = 0.0
    status = STATUS_MESH
    for _ in range(max_passes):
        # ---- Newton on the current mesh
        _evaluate(kind, dp, mu1, mu2, l1, l2, vref, v, rd, n, force, slope, mag, smear)
        evaluations += n * s
        worst = _residual(vref, v, force, mag, weight, n, a, total, res)
        converged = False
        uphill = 0
        step_tol = 1e-2 * rtol * (abs(net) + xfloor) / period
        previous_step = math.inf
        for _it in range(max_newton):
            if not math.isfinite(worst):
                return math.nan, math.nan, math.nan, STATUS_NONFINITE, n, iterations, evaluations
            if worst <= 1.0:
                converged = True        # the residual is rounding: nothing more to gain
                break
            beta = _newton_step(slope, res, weight, n, a, total, step, wx, wz, dforce, fx,
                                fz)
            iterations += 1
            biggest = 0.0
            for k in range(n):
                for i in range(s):
                    biggest = max(biggest, abs(step[k, i]))
            lam = 1.0
            accepted = False
            new_worst = worst
            # The step Newton's convergence test (below) will call the last: take it without
            # evaluating the drag there (a quarter to a third of a pass's evaluations). What
            # the error estimate and the crossings need of the drag follows from the linear
            # model, off by O(step^2), where the test bounds the step by the tolerance.
            vmax = 0.0
            for k in range(n):
                for i in range(s):
                    vmax = max(vmax, abs(v[k, i] + step[k, i]))
            if q_kink > 0.0 and biggest <= 1e-4 * amplitude / period:
                # Move the crossings with the orbit while Newton converges, rather than a
                # pass (and a Newton solve) per move. The move follows from the step's values
                # and the drag its linear model predicts there (off by O(step^2)), so that the
                # drag is evaluated once, on the moved mesh, not also on the old one (a fifth
                # of the evaluations of power 0.5 at large mass); a step this short needs no
                # line search. (q_kink > 0: not ``kinked``, the step is the values'.)
                net = vref * period
                for k in range(n):
                    for i in range(s):
                        trial[k, i] = v[k, i] + step[k, i]
                        linear = force[k, i] + slope[k, i] * step[k, i]
                        tforce[k, i] = linear if math.isfinite(linear) else force[k, i]
                        net += b[i] * weight[k, i] * trial[k, i]
                closure = 1.0 - beta if 0.0 < beta < 1.0 else 1.0
                moved = False
                new_tb[:n + 1] = tb[:n + 1]
                for k in range(n - 1):
                    if kinds[k] == TO_KINK:
                        shift = _kink_shift(k, tb, trial, vref, tforce, rd, bodies, qs, n, l1,
                                            l2, mu1, mu2, total, period, amplitude, ratio,
                                            closure, kink_power,
                                            1e-3 * rtol * (abs(net) + xfloor))
                        if shift != 0.0:
                            new_tb[k + 1] = tb[k + 1] + shift
                            moved = True
                if moved:
                    _transfer(tb, kinds, qs, n, trial, new_tb, kinds, qs, n, new_v, c,
                              to_legendre)
                    tb[:n + 1] = new_tb[:n + 1]
                    v[:n] = new_v[:n]
                    _layout(tb, kinds, qs, n, c, period, amplitude, ratio, weight, rd)
                    _evaluate(kind, dp, mu1, mu2, l1, l2, vref, v, rd, n, force, slope, mag,
                              smear)
                    evaluations += n * s
                    worst = _residual(vref, v, force, mag, weight, n, a, total, res)
                    previous_step = biggest
                    uphill = 0
                    continue
            if _settled(biggest, previous_step, step_tol + 8.0 * _EPS * vmax,
                        amplitude / period):
                if kinked:
                    # (the stiff values where the drag is Newton's: no linear model there)
                    _trial_values(kind, dp, mu1, mu2, l1, l2, vref, v, step, dforce, force,
                                  slope, weight, rd, n, total, 1.0, trial)
                for k in range(n):
                    for i in range(s):
                        if not kinked:
                            trial[k, i] = v[k, i] + step[k, i]
                        tslope[k, i] = slope[k, i]
                        tmag[k, i] = mag[k, i]
                        linear = force[k, i] + (dforce[k, i] if kinked
                                                else slope[k, i] * step[k, i])
                        tforce[k, i] = linear if math.isfinite(linear) else force[k, i]
                accepted = True
            for _ls in range(0 if accepted else 30):
                if kinked:
                    _trial_values(kind, dp, mu1, mu2, l1, l2, vref, v, step, dforce, force,
                                  slope, weight, rd, n, total, lam, trial)
                else:
                    for k in range(n):
                        for i in range(s):
                            trial[k, i] = v[k, i] + lam * step[k, i]
                _evaluate(kind, dp, mu1, mu2, l1, l2, vref, trial, rd, n, tforce, tslope, tmag,
                          smear)
                evaluations += n * s
                new_worst = _residual(vref, trial, tforce, tmag, weight, n, a, total, res)
                if new_worst < worst or new_worst <= 1.0:
                    accepted = True
                    break
                lam *= 0.5
            if not accepted:
                if worst <= 100.0:
                    # no descent at the rounding level of the residual: close enough
                    converged = True
                    _residual(vref, v, force, mag, weight, n, a, total, res)
                    break
                if uphill >= 2:
                    break
                # Near a zero of a body velocity (an infinite drag slope) the linear model
                # can be wrong for every short step: take the full one, a bounded number of
                # times in a row.
                uphill += 1
                for k in range(n):
                    for i in range(s):
                        trial[k, i] = v[k, i] + step[k, i]
                _evaluate(kind, dp, mu1, mu2, l1, l2, vref, trial, rd, n, tforce, tslope, tmag,
                          smear)
                evaluations += n * s
                new_worst = _residual(vref, trial, tforce, tmag, weight, n, a, total, res)
                lam = 1.0
            else:
                uphill = 0
            v[:n] = trial[:n]
            force[:n] = tforce[:n]
            slope[:n] = tslope[:n]
            mag[:n] = tmag[:n]
            worst = new_worst
            vmax = 0.0
            for k in range(n):
                for i in range(s):
                    vmax = max(vmax, abs(v[k, i]))
            settled = (lam * biggest <= step_tol + 8.0 * _EPS * vmax
                       or (lam == 1.0 and _settled(biggest, previous_step,
                                                   step_tol + 8.0 * _EPS * vmax,
                                                   amplitude / period)))
            previous_step = lam * biggest
            if settled:
                converged = True
                break
        if not converged:
            status = STATUS_NO_NEWTON
            break
        # ---- error estimate and mesh refinement
        net = 0.0
        for k in range(n):
            for i in range(s):
                net += b[i] * weight[k, i] * v[k, i]
        net += vref * period
        # Departures from the orbit's mean velocity: what the estimates below count as the
        # values' rounding (16 s eps times the largest departure) then follows from the orbit,
        # not from where Newton started. It moved a piece's estimate by up to a quarter of its
        # allowance (synovial, Re 87), and the meshes of different first guesses parted at a
        # piece estimated at 0.99 of it. (Not ``kinked``: those start from the zero-Re motion
        # whatever the guess, and keep vref = 0, where a value at a body's zero velocity is
        # exactly that velocity: off it by vref's rounding, the |u|^beta drag there moves so
        # far that the orbit took 6x the evaluations, power 0.25 at Re 0.29.)
        if not kinked:
            shift = net / period - vref
            vref += shift
            for k in range(n):
                for i in range(s):
                    v[k, i] -= shift
        closure = 1.0 - beta if 0.0 < beta < 1.0 else 1.0
        vtol = rtol * (abs(net) + xfloor) / period
        min_width = 1e-13 * period
        m = 0
        new_tb[0] = 0.0
        changed = False
        overflow = False
        keep_next = False
        for k in range(n):
            if m + 8 >= cap:
                overflow = True
                break
            start = v[k - 1, s - 1] if k > 0 else v[n - 1, s - 1]
            t0, t1 = tb[k], tb[k + 1]
            h = t1 - t0
            diag[k, 0] = t0
            diag[k + 1, 0] = t1
            # a crossing at the end of a TO_KINK piece moves with the orbit: follow it
            if kinds[k] == TO_KINK and k + 1 < n:
                shift = _kink_shift(k, tb, v, vref, force, rd, bodies, qs, n, l1, l2, mu1, mu2,
                                    total, period, amplitude, ratio, closure, kink_power,
                                    1e-3 * rtol * (abs(net) + xfloor))
                if shift != 0.0:
                    changed = True
                    m += 1
                    new_tb[m] = t1 + shift
                    new_kinds[m - 1], new_qs[m - 1], new_bodies[m - 1] = (kinds[k], qs[k],
                                                                          bodies[k])
                    diag[k, 1] = math.inf
                    keep_next = True
                    continue
            if keep_next:
                # its start has just moved: keep it whole this pass
                keep_next = False
                m += 1
                new_tb[m] = t1
                new_kinds[m - 1], new_qs[m - 1], new_bodies[m - 1] = kinds[k], qs[k], bodies[k]
                continue
            vals[0] = start
            biggest = abs(start)
            for i in range(s):
                vals[i + 1] = v[k, i]
                biggest = max(biggest, abs(v[k, i]))
            top = 0.0
            for q in range(s - 1, s + 1):
                coef = 0.0
                for j in range(s + 1):
                    coef += to_legendre[q, j] * vals[j]
                top = max(top, abs(coef))
            # (what rounding of the values alone leaves in those coefficients is no error)
            top = max(0.0, top - 16.0 * s * _EPS * biggest)
            # A short piece's interior error reaches the net times its length only; but not a
            # piece across a body-velocity zero without a breakpoint in an orbit solved
            # ``kinked``: its error is the kink's, and its end value's carries on for the
            # relaxation time (power 0.2 at Re 0.49: one 5e-6 T long passed at 0.4 of
            # T / 64h times the tolerance, and the net was 54 times the claim off)
            allowed = vtol
            if not (kinked and _crosses(k, start, v, vref, rd, l1, l2)):
                allowed *= max(1.0, period / (64.0 * h))
            if kinds[k] != PLAIN:
                # A piece at a kink keeps only about KINK_ORDER: its end value is off by about
                # its interior error, which the cycle map amplifies by 1 / (1 - P'). (Without
                # this, beta 0.25 and 0.4 at Re 2e4 to 9e4 missed the claim by up to 606x at
                # rtol 1e-9, and agreed with rtol 1e-10 .. 1e-12 and with shooting at 1e-13;
                # 960 random power-law designs, 2026-12-25.)
                allowed *= closure
            if not kinked and kinds[k] == PLAIN:
                if not _crosses(k, start, v, vref, rd, l1, l2):
                    allowed *= SMOOTH_ALLOWANCE
                elif q_kink == 0.0 and kink_power > 0.0:
                    # A non-smooth term across the piece, no breakpoint: both checks can miss
                    # what the cycle map then amplifies by 1 / (1 - P') (see
                    # kink_substitution; it also saves a pass: synovial at 8 kg 0.20 to 0.17 ms)
                    allowed *= closure
            excess = top / allowed
            if excess <= 1.0:
                # The drag along the piece's polynomial, by Gauss quadrature against the Radau
                # sum: what collocation misses of the velocity change over the piece. A stiff
                # piece damps it (by about 1 + h |F_v| / M). (Not needed where the piece is
                # split anyway. Every pass, even for a piece that passed it on the last one and
                # is unchanged: where the cycle map amplifies by 1 / (1 - P'), a change
                # elsewhere moves its values by far more than its own error, and one such
                # piece, passed with a factor 2 to spare, left power 0.3 at Re 1.2e3 1.7
                # times the claim off; measured 2026-12-25, 3 to 5 % dearer.)
                quad = 0.0
                size = 0.0
                for g in range(gx.size):
                    vg = vref
                    for j in range(s + 1):
                        vg += to_gauss[g, j] * vals[j]
                    x, dx = _phi(kinds[k], qs[k], gx[g])
                    rdg = gait_shape((t0 + x * h) / period, period, amplitude, ratio)[1]
                    e1 = eta_slope(kind, dp, vg + l1 * rdg)[0]
                    e2 = eta_slope(kind, dp, vg - l2 * rdg)[0]
                    quad -= gw[g] * dx * (mu1 * e1 + mu2 * e2)
                    size += gw[g] * dx * (mu1 * abs(e1) + mu2 * abs(e2))
                evaluations += gx.size
                radau = 0.0
                stiffness = 0.0
                for i in range(s):
                    radau += b[i] * (weight[k, i] / h) * force[k, i]
                    size += b[i] * (weight[k, i] / h) * mag[k, i]
                    if math.isfinite(slope[k, i]):
                        # In an orbit solved ``kinked``, the piece's mean drag slope: next to
                        # a body's zero velocity without a breakpoint the slope of the
                        # |u|^beta drag grows without bound, where the piece as a whole
                        # relaxes far slower (its largest slope left power 0.2 at Re 0.20 59
                        # times the claim off). (Elsewhere too power 0.3 at Re 1.96 went
                        # from 1.2 times the claim to within it, but power 0.5 at 2^-5 and
                        # 2^-3 kg, Re 1 to 3, took 1.6x the evaluations: measured
                        # 2026-12-25.) (An infinite slope, a value exactly at a body's zero
                        # velocity where nothing smears it, is one point's.)
                        if kinked:
                            stiffness += b[i] * (weight[k, i] / h) * abs(slope[k, i])
                        else:
                            stiffness = max(stiffness, abs(slope[k, i]))
                # the two drag terms nearly cancel where the orbit is stiff: their rounding
                # is no error either, nor that of the values, which the slope carries into it
                qerr = (max(0.0, abs(quad - radau) - 16.0 * _EPS * size) * h / total
                        / (1.0 + h * stiffness / total))
                qerr = max(0.0, qerr - 16.0 * s * _EPS * biggest)
                # an end-value error e costs the net about e times how long it lasts: the
                # cycle map carries it for T / (1 - P'), but a stiff piece's relaxation
                # (M / |F_v|) forgets it sooner
                memory = (min(period / closure, total / stiffness) if stiffness > 0.0
                          else period / closure)
                qexcess = qerr / (vtol * h / memory)
                excess = max(excess, qexcess)
            diag[k, 1] = excess
            if excess <= 1.0 or h <= 64.0 * min_width:
                m += 1
                new_tb[m] = t1
                new_kinds[m - 1], new_qs[m - 1], new_bodies[m - 1] = kinds[k], qs[k], bodies[k]
                continue
            changed = True
            crossing = -1.0
            body = 0
            if q_kink > 0.0 and kinds[k] == PLAIN:
                crossing, body = _find_crossing(k, start, v, vref, rd, tb, kinds, qs, c,
                                                to_legendre, l1, l2, period, amplitude, ratio)
            if (crossing > t0 + 64.0 * min_width and crossing < t1 - 64.0 * min_width):
                m += 1
                new_tb[m] = crossing
                new_kinds[m - 1], new_qs[m - 1], new_bodies[m - 1] = TO_KINK, q_kink, body
                m += 1
                new_tb[m] = t1
                new_kinds[m - 1], new_qs[m - 1], new_bodies[m - 1] = FROM_KINK, q_kink, body
                continue
            # split in two (a piece at a crossing keeps its kind on its crossing's side)
            order = s if kinds[k] == PLAIN else KINK_ORDER
            if kinked and _crosses(k, start, v, vref, rd, l1, l2):
                # A piece across a body-velocity zero (no breakpoint there): its error is the
                # kink's, of order 1, so three parts, the middle one around the crossing as
                # small as its excess asks for (but 1/32 of the piece: the crossing moves as
                # the orbit converges), where halves would take a pass per halving.
                order = CROSSING_ORDER
                crossing = _find_crossing(k, start, v, vref, rd, tb, kinds, qs, c,
                                          to_legendre, l1, l2, period, amplitude, ratio)[0]
                half = 0.5 * h * max(1.0 / (1.3 * excess), CROSSING_SPLIT)
                if crossing - half > t0 + 0.05 * h and crossing + half < t1 - 0.05 * h:
                    for edge in (crossing - half, crossing + half, t1):
                        m += 1
                        new_tb[m] = edge
                        new_kinds[m - 1], new_qs[m - 1], new_bodies[m - 1] = PLAIN, 1.0, 0
                    continue
            parts = int(math.ceil(1.3 * excess ** (1.0 / order)))
            parts = max(2, min(parts, 4))
            for j in range(1, parts + 1):
                m += 1
                if kinds[k] == PLAIN:
                    new_tb[m] = t0 + h * j / parts
                    new_kinds[m - 1], new_qs[m - 1], new_bodies[m - 1] = PLAIN, 1.0, 0
                else:
                    # sub-pieces of a substituted piece: equal in the piece variable
                    x = _phi(kinds[k], qs[k], j / parts)[0]
                    new_tb[m] = t0 + h * x
                    at_kink = (j == 1 and kinds[k] == FROM_KINK) or (
                        j == parts and kinds[k] == TO_KINK)
                    new_kinds[m - 1] = kinds[k] if at_kink else PLAIN
                    new_qs[m - 1] = qs[k] if at_kink else 1.0
                    new_bodies[m - 1] = bodies[k] if at_kink else 0
        if not changed:
            status = STATUS_OK
            break
        if overflow:
            status = STATUS_MESH
            break
        # ---- interpolate the orbit onto the new mesh
        _transfer(tb, kinds, qs, n, v, new_tb, new_kinds, new_qs, m, new_v, c, to_legendre)
        n = m
        tb[:n + 1] = new_tb[:n + 1]
        kinds[:n] = new_kinds[:n]
        qs[:n] = new_qs[:n]
        bodies[:n] = new_bodies[:n]
        v[:n] = new_v[:n]
        _layout(tb, kinds, qs, n, c, period, amplitude, ratio, weight, rd)
        status = STATUS_MESH
    if status == STATUS_OK and not _within_anchors(vref, v, rd, n, l1, l2):
        status = STATUS_NO_NEWTON
    return vref + v[n - 1, s - 1], net, beta, status, n, iterations, evaluations


@njit(cache=True)
def _within_anchors(vref, v, rd, n_pieces, l1, l2):
    """Whether the velocities vref + v lie within the range the body anchor velocities
    -l1 r' and l2 r' span over the cycle (up to 1e-6 of it): above the largest both bodies
    move forward and the drag decelerates, below the smallest it accelerates, so a periodic
    orbit stays within it. Newton's method can settle on values outside (seen from a poor
    first guess); they are no orbit."""
    s = v.shape[1]
    lo = 0.0
    hi = 0.0
    for k in range(n_pieces):
        for i in range(s):
            lo = min(lo, min(-l1 * rd[k, i], l2 * rd[k, i]))
            hi = max(hi, max(-l1 * rd[k, i], l2 * rd[k, i]))
    margin = 1e-6 * (hi - lo)
    for k in range(n_pieces):
        for i in range(s):
            value = vref + v[k, i]
            if not (lo - margin <= value <= hi + margin):
                return False
    return True


def workspace(s: int = STAGES):
    """Scratch arrays of :func:`solve_orbit` (about 3 MB; reuse them: fresh pages cost more
    than a small orbit)."""
    return (np.empty((18, MAX_PIECES, s)), np.empty((4, MAX_PIECES + 1)),
            np.empty((4, MAX_PIECES), dtype=np.int64), np.empty((MAX_PIECES + 1, 2)))


#: The collocation tableau of :data:`STAGES` points (compile-time constants of the kernels).
_C, _A, _TO_LEGENDRE, _GX, _GW, _TO_GAUSS = radau_tableau(STAGES)
#: Columns of the ``setup`` array of :func:`solve_orbits`.
SETUP_COLUMNS = ("mu1", "mu2", "m1", "m2", "period", "amplitude", "ratio", "guess", "q_kink",
                 "kink_power")
#: Columns of its ``out`` array.
OUT_COLUMNS = ("v0", "net", "slope", "status", "iterations", "reynolds")


@njit(cache=True)
def reynolds_number(kind, dp, mu1, mu2, m1, m2, period, amplitude):
    """Re = M / (c_eff T), c_eff the drag slope at the bodies' mean stroke speeds
    (:func:`~swimmer_sim.physics.reynolds.effective_reynolds`)."""
    total = m1 + m2
    speed = 2.0 * amplitude / period
    c_eff = (mu1 * eta_slope(kind, dp, m2 / total * speed)[1]
             + mu2 * eta_slope(kind, dp, m1 / total * speed)[1])
    return total / (c_eff * period)


@njit(cache=True)
def solve_orbits(kind, dp, setup, has_guess, rtol, kink_reynolds, kink_reynolds_mild,
                 n_initial, max_newton, max_passes, work, mesh, ints, diag, out):
    """:func:`solve_orbit` for a batch: ``dp`` (n x 5) the drag parameters, ``setup`` (n x 10,
    :data:`SETUP_COLUMNS`) the rest, scratch arrays from :func:`workspace`, into ``out``
    (n x 6, :data:`OUT_COLUMNS`). The Reynolds number decides the start (below 1 the zero-Re
    motion and a mesh graded at the stroke starts, with tau = Re T); power laws with
    beta < 0.5 below ``kink_reynolds``, and with 0.5 <= beta < 1 below
    ``kink_reynolds_mild``, are solved ``kinked`` (:func:`solve_orbit`: Newton's stiff
    values follow the drag, no breakpoints at the body-velocity zeros; always from the zero-Re
    motion: from a first guess far off, Newton's method there was seen to settle on values
    of 1e20 m/s). Where a power law with beta < 1 is not resolved so, the other treatment is
    tried before the caller's shooting. Carreau-Yasuda crossings get their breakpoints
    (``q_kink``) only at Re >= :data:`CROSSING_REYNOLDS`, and a term smoother than C^4 none
    (:func:`kink_substitution`)."""
    for i in range(setup.shape[0]):
        row = setup[i]
        re = reynolds_number(kind, dp[i], row[0], row[1], row[2], row[3], row[4], row[5])
        out[i, 5] = re
        kinked = kind == POWER and dp[i, 0] < 1.0 and re < (
            kink_reynolds if dp[i, 0] < 0.5 else kink_reynolds_mild)
        q_kink = 0.0 if (kind == CARREAU and re < CROSSING_REYNOLDS) or kinked else row[8]
        guessed = has_guess and not kinked
        v0, net, slope, status, _, its, _ = solve_orbit(
            kind, dp[i], row[0], row[1], row[2], row[3], row[4], row[5], row[6], re * row[4],
            re < 1.0, row[7], guessed, rtol, XFLOOR * row[5], q_kink, row[9], kinked, _C, _A,
            _TO_LEGENDRE, _GX, _GW, _TO_GAUSS, n_initial, max_newton, max_passes, work, mesh,
            ints, diag)
        if guessed and status != STATUS_OK:
            # a first guess is a hint: where Newton gets lost from it, start as without one
            v0, net, slope, status, _, more, _ = solve_orbit(
                kind, dp[i], row[0], row[1], row[2], row[3], row[4], row[5], row[6],
                re * row[4], re < 1.0, row[7], False, rtol, XFLOOR * row[5], q_kink, row[9],
                kinked, _C, _A, _TO_LEGENDRE, _GX, _GW, _TO_GAUSS, n_initial,
                max_newton, max_passes, work, mesh, ints, diag)
            its += more
        if status != STATUS_OK and kind == POWER and dp[i, 0] < 1.0:
            # Near where one treatment of the kink stops converging the other still may
            # (measured: beta 0.25 at Re 0.49, not kinked, at Re 0.03 and 1.5 kinked).
            other = not kinked
            q_other = 0.0 if other else row[8]
            v0, net, slope, status, _, more, _ = solve_orbit(
                kind, dp[i], row[0], row[1], row[2], row[3], row[4], row[5], row[6],
                re * row[4], re < 1.0, row[7], False, rtol, XFLOOR * row[5], q_other, row[9],
                other, _C, _A, _TO_LEGENDRE, _GX, _GW, _TO_GAUSS, n_initial, max_newton,
                max_passes, work, mesh, ints, diag)
            its += more
        out[i, 0], out[i, 1], out[i, 2] = v0, net, slope
        out[i, 3], out[i, 4] = status, its


@njit(cache=True)
def shoot_orbits(kind, dp, mu1, mu2, m1, m2, period, amplitude, ratio, stiff, rtol,
                 vfloor, sfloor, out):
    """Newton shooting on the SDIRK cycle map (:func:`._kernels.periodic`) for a batch, into
    ``out`` like :func:`solve_orbits`: it brackets every stage, which a power law with
    beta < 1 needs at small Re, where the orbit sits on its infinite-slope kink.

    Every orbit starts from rest, whatever guess its caller has: the adaptive steps, and with
    them the discrete orbit, change with the cycle they are chosen on (measured: the step
    counts of cycles started 3e-13 apart differ by a few, and the net by 5e-11 relative at
    beta 0.75, Re 0.095), so one start makes the result a function of the swimmer alone."""
    for i in range(period.size):
        v0, net, slope, its, ok = periodic(
            kind, dp[i], mu1[i], mu2[i], m1[i], m2[i], period[i], amplitude[i], ratio[i],
            rtol, stiff[i], vfloor[i], sfloor[i], 0.0, 100)
        out[i, 0], out[i, 1], out[i, 2] = v0, net, slope
        out[i, 3], out[i, 4] = STATUS_OK if ok else STATUS_NO_SHOOTING, its
