"""The Results document (docs/RESULTS.md) from the computed claims: tables and prose.

:mod:`.claims` computes the numbers and decides each claim; this module only writes them up.
"""

from __future__ import annotations

import numpy as np

from ..physics.atlas import direction_of, sign_changes
from .claims import Claim, ReproductionData

__all__ = ["results_markdown"]


def _table(claims: list[Claim]) -> str:
    lines = ["| # | Paper's claim | Project's numbers | Status | Figure |",
             "|---|---|---|---|---|"]
    for c in claims:
        fig = ", ".join(f"[{x.strip()}](figures/{x.strip()})"
                        for x in c.figure.split(",")) if c.figure else "—"
        mark = {"reproduced": "**reproduced**", "not reproduced": "**not reproduced**",
                "partly reproduced": "**partly**"}[c.status]
        cells = [c.key, c.paper, c.numbers]
        cells = [x.replace("|", "\\|") for x in cells]
        lines.append(f"| {cells[0]} | {cells[1]} | {cells[2]} | {mark} | {fig} |")
    return "\n".join(lines)


def _signs_text(signs) -> str:
    return ", ".join("+" if x > 0 else "-" if x < 0 else "0" for x in signs)


def _power_evidence(data: ReproductionData) -> tuple[str, dict]:
    """Table of the power-law reversal search, and facts the prose depends on."""
    rows = ["| beta | sign(s) of net over the range | sign changes | interior local minima of "
            "\\|net\\| | \\|net\\| monotone in m1 |", "|---|---|---|---|---|"]
    facts = dict(any_change=False, all_monotone=True, signs=set())
    for b, s in sorted(data.power_reversal.items()):
        net = s.net_displacement_per_cycle[0]
        signs = sorted({int(x) for x in np.atleast_1d(direction_of(net, data.setup.zero_tol))})
        changes = sign_changes(net, data.setup.zero_tol)
        absnet = np.abs(net)
        minima = [f"2^{np.log2(s.m1[i]):g}" for i in range(1, net.size - 1)
                  if absnet[i] < absnet[i - 1] and absnet[i] < absnet[i + 1]]
        monotone = bool(np.all(np.diff(absnet) > 0))
        facts["any_change"] |= len(changes) > 0
        facts["all_monotone"] &= monotone
        facts["signs"] |= set(signs)
        rows.append(f"| {b:g} | {_signs_text(signs)} | {len(changes)} | "
                    f"{', '.join(minima) or 'none'} | {'yes' if monotone else 'no'} |")
    return "\n".join(rows), facts


def _from_rest_evidence(data: ReproductionData) -> tuple[str, dict]:
    rows = ["| beta | m1 (kg) | cycle 1 from rest (m) | cycle 10 from rest (m) | "
            "periodic orbit (m) |", "|---|---|---|---|---|"]
    facts = dict(first_opposite=True, tenth_sign_change=False, tenth_hump=False)
    for b, rws in sorted(data.from_rest.items()):
        orbit = data.power.get(b) or data.power_reversal.get(b)
        tenth = np.array([r["tenth"] for r in rws])
        orbit_net = []
        for r in rws:
            j = int(np.argmin(np.abs(np.log2(orbit.m1) - r["n"])))
            orbit_net.append(float(orbit.net_displacement_per_cycle[0, j]))
        orbit_net = np.asarray(orbit_net)
        first = np.array([r["first"] for r in rws])
        small = np.array([r["n"] for r in rws]) <= -8
        facts["first_opposite"] &= bool(np.all(np.sign(first[small]) != np.sign(orbit_net[small])))
        facts["tenth_sign_change"] |= len(sign_changes(tenth, data.setup.zero_tol)) > 0
        facts["tenth_hump"] |= bool(np.argmax(np.abs(tenth)) < tenth.size - 1)
        for r, on in zip(rws, orbit_net, strict=True):
            if r["n"] % 4 != 0:
                continue
            rows.append(f"| {b:g} | 2^{r['n']:g} | {r['first']:+.3g} | {r['tenth']:+.3g} | "
                        f"{on:+.3g} |")
    return "\n".join(rows), facts


def results_markdown(data: ReproductionData, claims: list[Claim], *, command: str) -> str:
    """The Results document (docs/RESULTS.md); every number is computed in this run."""
    s = data.setup
    rev_table, rev = _power_evidence(data)
    rest_table, rest = _from_rest_evidence(data)
    some = next(iter(data.power_reversal.values()))
    n_lo, n_hi = np.log2(some.m1[0]), np.log2(some.m1[-1])
    step = float(np.min(np.diff(np.log2(some.m1))))
    counts = {k: sum(c.status == k for c in claims)
              for k in ("reproduced", "partly reproduced", "not reproduced")}
    mode = " (FAST MODE: coarse grids, not the published table)" if data.fast else ""
    cy = data.carreau
    cy_small = _signs_text([direction_of(x, s.zero_tol) for x in
                            cy.net_displacement_per_cycle[:, 0]])
    cy_large = _signs_text([direction_of(x, s.zero_tol) for x in
                            cy.net_displacement_per_cycle[:, -1]])
    f_claim = next(c for c in claims if c.key == "f")
    fp_claim = next(c for c in claims if c.key == "f'")
    if rev["any_change"]:
        power_text = ("The model **does** give sign changes for some beta > 1 (table below); "
                      "compare their masses with the paper's Fig. disp a.")
    else:
        power_text = ("The model gives **no** reversal for beta > 1: the signed net "
                      "displacement keeps one sign ("
                      + _signs_text(sorted(rev["signs"])) + ") at every mass sampled"
                      + (", and |net| grows monotonically with the mass up to its large-mass "
                         "plateau, so the curves of fig5 (left) have no troughs."
                         if rev["all_monotone"] else "."))
    rest_text = []
    if rest["first_opposite"]:
        rest_text.append("The first cycle from rest has the opposite sign to the steady state at "
                         "every small mass (m1 <= 2^-8 kg).")
    if rest["tenth_hump"] and not rest["tenth_sign_change"]:
        rest_text.append("The 10th cycle from rest keeps one sign, but its magnitude falls again "
                         "at large mass, where 10 cycles are far from the steady state (a hump, "
                         "not a sign change).")
    elif rest["tenth_sign_change"]:
        rest_text.append("The 10th cycle from rest **does** change sign along the mass axis: "
                         "a from-rest transient can make a trough that the steady state lacks.")
    tol = data.tolerance
    return f"""# Reproducing "Linear Motility Maps in Nonlinear Viscous Fluids"{mode}

Generated by `{command}`; every number below is computed in that run (nothing is copied from
the paper or from earlier runs). Set-up, as in the paper: m2 = {s.mass_ratio:g} m1,
mu2 = {s.drag_ratio:g} mu1, mu1 = {s.mu1:g}, m1 = 2^n kg, stroke amplitude {s.amplitude:g} m,
contraction time {s.contraction_ratio:g} of the expansion time. Power laws run at period
T = {s.power_period:g} s (for an Ostwald-de Waele fluid the net displacement depends on mass
and period only through M A^(1-beta) T^(beta-2) / mu1, so another period only slides the
curves along the mass axis). Carreau-Yasuda: the {s.fluid} preset of Table 1
(lambda = {s.lam:g} s) at periods {', '.join(f'{k:g}' for k in s.period_multiples)} lambda.
Net displacements are per cycle on the periodic orbit (`periodic_orbit`: collocation of the
whole cycle, Newton shooting where collocation does not converge; relative tolerance
{s.rtol:g}); positive means towards body 1 (+x). |net| <= {s.zero_tol:g} m
counts as no motion. Effective Reynolds number Re = M / (c_eff T), c_eff the drag slope at the
bodies' mean stroke speeds (`swimmer_sim.physics.reynolds`).

Summary: {counts['reproduced']} reproduced, {counts['partly reproduced']} partly,
{counts['not reproduced']} not reproduced.

## Results

{_table(claims)}

## Evidence for (f): sign reversals along the mass axis

**Carreau-Yasuda.** At the smallest mass the signs at {', '.join(f'{k:g}' for k in
s.period_multiples)} lambda are {cy_small}; at the largest mass they are {cy_large}. Where the
signed net displacement crosses zero, |net| has a trough (fig5, right). Crossings, refined by
Brent's method on log m1: {f_claim.numbers}.

**Power laws.** {power_text} Periodic orbits over m1 = 2^{n_lo:g} .. 2^{n_hi:g} kg in steps
of 2^{step:g}:

{rev_table}

The period does not matter here (a different period is a shift along the mass axis, and the
{n_hi - n_lo:g} octaves covered run from |net| ~ 0 up to the large-mass plateau), nor does the
solver tolerance: for beta = {tol['beta']:g} the orbits at rtol {tol['rtol_loose']:g} and
{tol['rtol']:g} differ by at most {tol['max_relative_difference']:.1e} (relative). Row (f'):
{fp_claim.status}.

A possible source of the paper's troughs is the transient: the paper ran 10 cycles per
simulation, and at large mass the cycle map's slope approaches 1 (transients decay like P'^k),
so 10 cycles from rest are far from the steady state. Per-cycle displacement from rest:

{rest_table}

{' '.join(rest_text)}

## Why a symmetric gait gives zero net displacement for every drag law

With equal expansion and contraction times t_e = t_c = T/2 the quintic strokes give
r(t + T/2) = A - r(t), hence r'(t + T/2) = -r'(t). Let v(t) solve eq. (dynamics_com),
M v' = -mu1 eta(v + (m2/M) r') - mu2 eta(v - (m1/M) r'), and set u(t) = -v(t + T/2). Then

    M u'(t) = -M v'(t + T/2)
            = mu1 eta(v(t+T/2) + (m2/M) r'(t+T/2)) + mu2 eta(v(t+T/2) - (m1/M) r'(t+T/2))
            = mu1 eta(-u - (m2/M) r') + mu2 eta(-u + (m1/M) r')
            = -mu1 eta(u + (m2/M) r') - mu2 eta(u - (m1/M) r'),

using only that eta is odd (true of the linear, power-law and Carreau-Yasuda laws). So u solves
the same equation. If v is the periodic orbit, u is T-periodic too, and the periodic orbit is
unique (the right-hand side decreases in v, so the cycle map is a contraction: row "orbit"),
hence u = v, i.e. v(t + T/2) = -v(t), and the net displacement is
int_0^T v dt = int_0^(T/2) [v(t) + v(t + T/2)] dt = 0, at any mass and for any odd drag law:
inertia does not break this symmetry. This is a different argument from the scallop theorem:
that one needs only a reciprocal gait (the same path out and back, at any rates, which every
contraction ratio gives) but holds only at Re = 0, where a motility map homogeneous of order 1
makes the rates irrelevant. At finite mass the rates matter, and it is the half-period
antisymmetry r'(t + T/2) = -r'(t), true only for equal stroke times, that forces zero net
motion for every odd drag law (linear drag is the exception that gives zero for every ratio,
by eq. linear_com). Row "sym" checks this numerically.

## Figures

- [fig1_gait.png](figures/fig1_gait.png): the gait r*(t) and r'(t).
- [fig2_linear.png](figures/fig2_linear.png): linear drag; positions from rest over 10 cycles,
  and x' against r' on the periodic orbit with the zero-Re motility map in grey.
- [fig3_power_0.5.png](figures/fig3_power_0.5.png), [fig3_power_2.png](figures/fig3_power_2.png):
  the same for beta = 0.5 and beta = 2.
- [fig4_carreau.png](figures/fig4_carreau.png): {s.fluid} at 0.1, 1, 10 lambda, several masses.
- [fig5_displacement_vs_mass.png](figures/fig5_displacement_vs_mass.png): |net| against m1,
  small-mass fits with their slopes, forward/backward marked.
- [fig6_direction_map.png](figures/fig6_direction_map.png): net displacement against drive
  frequency (beyond the paper), flips marked.
- `figures/figure5_sweep.csv`, `figures/figure5_sweep.json`: the numbers behind fig5;
  `figures/claims.json`: the numbers behind this table.
"""
