"""The paper's claims, each computed from the model: shared by the tests and the Results table.

Every ``check_*`` function takes computed data (sweeps, orbits) and returns a :class:`Check`:
the numbers a claim rests on and whether they show it. :func:`compute_data` runs the sweeps
(at full resolution for ``make figures``, reduced for tests) and :func:`build_claims` turns
them into :class:`Claim` rows; :mod:`.results_report` writes the Results document from those.

Set-up (the paper's, :class:`Setup`): m2 = 10 m1, mu2 = mu1 / 10, mu1 = 1, m1 = 2^n kg, stroke
amplitude 1 m, contraction time 1/5 of expansion time. Power laws run at period T = 1 s: for
an Ostwald-de Waele fluid the net displacement per cycle (in units of the amplitude A) depends
on the masses and the period only through M A^(1 - beta) T^(beta - 2) / mu1 (rescale time by
T and length by A in eq. dynamics_com), so another period only shifts the curves along the
mass axis. Carreau-Yasuda runs use the synovial preset (lambda = 5.395 s) at periods
0.1 lambda, lambda and 10 lambda.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..physics import (
    DragLaw,
    Inchworm,
    Linear,
    PowerLaw,
    ReciprocalGait,
    cycle_segment,
    effective_reynolds,
    hermite_interpolate,
    integrate_cycles,
    integrate_segment,
    periodic_orbit,
    preset,
    zero_re_net_displacement,
    zero_re_velocity,
)
from ..physics.atlas import (
    DEFAULT_ZERO_TOL,
    Sweep,
    direction_of,
    refine_sign_change,
    sign_changes,
    sweep,
)
from ..physics.steady import DEFAULT_RTOL

__all__ = [
    "Setup", "Check", "Claim", "ReproductionData",
    "power_sweeps", "carreau_sweep", "linear_sweep", "orbit_loop",
    "check_linear_zero", "check_motility_convergence", "check_power_limits",
    "check_power_directions", "check_power_more_motion", "check_small_mass_slopes",
    "check_zero_re_scallop", "check_carreau_limit", "check_carreau_periods",
    "check_direction_switch", "check_carreau_reversals", "check_power_reversals",
    "check_symmetric_gait", "check_cycle_map", "from_rest_displacements", "fit_log_slope",
    "compute_data", "build_claims",
]

Progress = Callable[[int], None] | None


@dataclass(frozen=True)
class Setup:
    """The paper's set-up; every run of this module uses one."""

    mass_ratio: float = 10.0
    drag_ratio: float = 0.1
    mu1: float = 1.0
    amplitude: float = 1.0
    contraction_ratio: float = 0.2
    power_period: float = 1.0
    fluid: str = "synovial"
    period_multiples: tuple[float, ...] = (0.1, 1.0, 10.0)
    rtol: float = DEFAULT_RTOL

    @property
    def lam(self) -> float:
        """lambda of the Carreau-Yasuda fluid, s."""
        return float(preset(self.fluid).lam)

    @property
    def carreau_periods(self) -> np.ndarray:
        return np.asarray(self.period_multiples, dtype=float) * self.lam

    @property
    def gait_kwargs(self) -> dict:
        return dict(amplitude=self.amplitude, contraction_ratio=self.contraction_ratio)

    @property
    def zero_tol(self) -> float:
        """|net| at or below this (m) counts as no motion."""
        return DEFAULT_ZERO_TOL * self.amplitude

    def model(self, drag: DragLaw, m1=1.0) -> Inchworm:
        return Inchworm(drag, m1=m1, mass_ratio=self.mass_ratio, mu1=self.mu1,
                        drag_ratio=self.drag_ratio)

    def gait(self, period, contraction_ratio=None) -> ReciprocalGait:
        ratio = self.contraction_ratio if contraction_ratio is None else contraction_ratio
        return ReciprocalGait(period, self.amplitude, ratio)


@dataclass
class Check:
    """Numbers behind one claim and whether they show it (``ok``)."""

    ok: bool
    numbers: dict
    summary: str


@dataclass
class Claim:
    """One row of the Results table."""

    key: str
    paper: str
    status: str  # "reproduced", "not reproduced", "partly reproduced"
    numbers: str
    figure: str | None
    data: dict = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# Sweeps


def power_sweeps(setup: Setup, betas: Sequence[float], exponents, *,
                 progress: Progress = None) -> dict[float, Sweep]:
    """Power-law orbits at T = setup.power_period over m1 = 2^exponents, one Sweep per beta."""
    m1 = 2.0 ** np.asarray(exponents, dtype=float)
    return {float(b): sweep(setup.model(PowerLaw(b)), [1.0 / setup.power_period], m1,
                            setup.gait_kwargs, label=f"power beta={b:g}", rtol=setup.rtol,
                            progress=progress, chunk=4) for b in betas}


def carreau_sweep(setup: Setup, exponents, *, progress: Progress = None) -> Sweep:
    """Carreau-Yasuda orbits at the periods ``setup.carreau_periods`` over m1 = 2^exponents."""
    m1 = 2.0 ** np.asarray(exponents, dtype=float)
    return sweep(setup.model(preset(setup.fluid)), 1.0 / setup.carreau_periods, m1,
                 setup.gait_kwargs, label=setup.fluid, rtol=setup.rtol, progress=progress,
                 chunk=4)


def linear_sweep(setup: Setup, exponents, *, progress: Progress = None) -> Sweep:
    m1 = 2.0 ** np.asarray(exponents, dtype=float)
    return sweep(setup.model(Linear()), [1.0 / setup.power_period], m1, setup.gait_kwargs,
                 label="newtonian", rtol=setup.rtol, progress=progress, chunk=4)


def orbit_loop(model: Inchworm, gait: ReciprocalGait, *, samples: int = 400,
               rtol: float = 1e-11) -> dict:
    """One cycle of the periodic orbit sampled uniformly: t, x' (COM), r', and the zero-Re x'.

    Returns a dict of arrays ``t`` (s), ``v`` (m/s), ``rdot`` (m/s), ``v_zero_re`` (m/s), and
    the scalars ``reynolds`` and ``net`` (m).
    """
    orbit = periodic_orbit(model, gait, rtol=rtol)
    sol = integrate_segment(model, cycle_segment(gait), float(orbit.v0), 0.0, rtol=rtol,
                            dense=True)
    phase = np.linspace(0.0, 1.0, samples)
    v, _ = hermite_interpolate(sol.dense, float(gait.period), phase)
    rdot = gait.shape_rate_at_phase(phase)
    return dict(t=phase * float(gait.period), v=v, rdot=rdot,
                v_zero_re=zero_re_velocity(model, rdot), reynolds=float(orbit.reynolds),
                net=float(orbit.net_displacement_per_cycle))


def from_rest_displacements(model: Inchworm, gait: ReciprocalGait, n_cycles: int = 10, *,
                            rtol: float = 1e-10) -> np.ndarray:
    """Net displacement of each of ``n_cycles`` cycles started from rest (the paper's runs)."""
    return np.array([np.asarray(s.com_displacement, dtype=float)
                     for s in integrate_cycles(model, gait, n_cycles, rtol=rtol)])


def fit_log_slope(m1, net) -> float:
    """Least-squares slope of log|net| against log m1."""
    return float(np.polyfit(np.log(m1), np.log(np.abs(net)), 1)[0])


# --------------------------------------------------------------------------------------------
# Checks


def _n(m1):
    return float(np.log2(m1))


def check_linear_zero(lin: Sweep, setup: Setup) -> Check:
    """(a) Linear drag: zero net displacement per cycle at steady state, for every mass."""
    net = lin.net_displacement_per_cycle[0]
    worst = float(np.max(np.abs(net)))
    return Check(ok=worst <= setup.zero_tol, numbers=dict(
        m1=lin.m1.tolist(), net=net.tolist(), max_abs_net=worst),
        summary=f"max |net| = {worst:.1e} m over m1 = 2^{_n(lin.m1[0]):g}..2^{_n(lin.m1[-1]):g}"
                f" kg (amplitude {setup.amplitude:g} m)")


def check_motility_convergence(setup: Setup, drag: DragLaw, exponents, *,
                               period: float | None = None) -> Check:
    """Figs. n=1b, n=0.5b, n=2b: x'(r') tends to the zero-Re motility map as Re -> 0.

    The deviation is max |x' - A(r')| over the orbit divided by max |A(r')|; ``ok`` needs it to
    fall monotonically as the mass decreases, to below half its largest value. Also compares the
    zero-Re slope x'/r' with the paper's closed form A = (mu2 m1 - mu1 m2)/((mu1+mu2)(m1+m2)).
    """
    period = setup.power_period if period is None else period
    gait = setup.gait(period)
    deviations, reynolds = [], []
    for n in exponents:
        loop = orbit_loop(setup.model(drag, 2.0**n), gait, samples=300, rtol=setup.rtol)
        scale = np.max(np.abs(loop["v_zero_re"]))
        deviations.append(float(np.max(np.abs(loop["v"] - loop["v_zero_re"])) / scale))
        reynolds.append(loop["reynolds"])
    model = setup.model(drag, 1.0)
    kappa = float(zero_re_velocity(model, 1.0))
    paper_a = float(model.linear_motility_coefficient())
    order = np.argsort(exponents)
    dev_sorted = np.asarray(deviations)[order]
    decreasing = bool(np.all(np.diff(dev_sorted) > 0))
    return Check(ok=decreasing and dev_sorted[0] < 0.5 * dev_sorted[-1], numbers=dict(
        exponents=list(map(float, exponents)), reynolds=reynolds, deviation=deviations,
        zero_re_slope=kappa, paper_A=paper_a),
        summary=f"max|x'-A(r')|/max|A| = {dev_sorted[-1]:.2g} (Re {max(reynolds):.2g}) -> "
                f"{dev_sorted[0]:.1e} (Re {min(reynolds):.1e}); zero-Re slope x'/r' = "
                f"{kappa:.4f}, paper's A = {paper_a:.4f}")


def check_power_limits(sweeps: dict[float, Sweep], setup: Setup,
                       betas=(0.5, 2.0), small_below: float = -8) -> Check:
    """(b) beta = 0.5, 2: net motion at large mass, |net| decreasing to 0 as the mass -> 0."""
    rows, ok = {}, True
    for b in betas:
        s = sweeps[float(b)]
        net = s.net_displacement_per_cycle[0]
        n = np.log2(s.m1)
        small = n <= small_below
        ratio = float(abs(net[0]) / np.max(np.abs(net)))
        monotone = bool(np.all(np.diff(np.abs(net[small])) > 0))
        large = float(net[-1])
        ok &= abs(large) > 100 * setup.zero_tol and monotone and ratio < 1e-3
        rows[b] = dict(net_smallest=float(net[0]), m1_smallest=float(s.m1[0]), net_largest=large,
                       m1_largest=float(s.m1[-1]), ratio_smallest_to_max=ratio,
                       monotone_small_mass=monotone)
    text = "; ".join(
        f"beta={b:g}: {r['net_largest']:+.3g} m at 2^{_n(r['m1_largest']):g} kg, "
        f"{r['net_smallest']:+.2g} m at 2^{_n(r['m1_smallest']):g} kg"
        for b, r in rows.items())
    return Check(ok=bool(ok), numbers=rows, summary=text)


def check_power_directions(sweeps: dict[float, Sweep], setup: Setup) -> Check:
    """(b) beta < 1 and beta > 1 move in opposite directions (at every mass computed)."""
    signs = {}
    for b, s in sweeps.items():
        d = direction_of(s.net_displacement_per_cycle[0], setup.zero_tol)
        signs[b] = sorted({int(x) for x in np.atleast_1d(d)})
    below = {x for b, v in signs.items() if b < 1 for x in v}
    above = {x for b, v in signs.items() if b > 1 for x in v}
    ok = len(below) == 1 and len(above) == 1 and below == {-x for x in above} and 0 not in below
    word = {1: "forward (+x)", -1: "backward (-x)", 0: "none"}
    return Check(ok=ok, numbers={str(b): v for b, v in signs.items()},
                 summary=f"beta<1 ({', '.join(f'{b:g}' for b in signs if b < 1)}): "
                         f"{', '.join(word[x] for x in sorted(below))}; beta>1 "
                         f"({', '.join(f'{b:g}' for b in signs if b > 1)}): "
                         f"{', '.join(word[x] for x in sorted(above))}, at every mass")


def check_power_more_motion(sweeps: dict[float, Sweep]) -> Check:
    """|net| at the largest mass grows as beta moves away from 1, on either side."""
    betas = sorted(sweeps)
    large = {b: abs(float(sweeps[b].net_displacement_per_cycle[0, -1])) for b in betas}
    lower = [large[b] for b in betas if b < 1]  # increasing beta -> closer to 1
    upper = [large[b] for b in betas if b > 1]
    ok = bool(np.all(np.diff(lower) < 0) and np.all(np.diff(upper) > 0))
    m_big = float(sweeps[betas[-1]].m1[-1])
    return Check(ok=ok, numbers=dict(m1=m_big, abs_net={str(b): v for b, v in large.items()}),
                 summary=f"|net| at m1 = 2^{_n(m_big):g} kg: "
                         + ", ".join(f"beta={b:g}: {v:.3g}" for b, v in large.items()))


def check_small_mass_slopes(sweeps: dict[float, Sweep], window: tuple[float, float],
                            max_rel_spread: float = 0.1) -> Check:
    """(c) log|net| vs log m1 is a straight line of positive slope at small mass.

    The slope is fitted over ``window`` (exponents n of m1 = 2^n) and, for stability, over its
    lower and upper halves; ``ok`` needs every slope > 0 and the halves within
    ``max_rel_spread`` (relative) of the whole-window slope.
    """
    rows, ok = {}, True
    for b, s in sorted(sweeps.items()):
        n = np.log2(s.m1)
        sel = (n >= window[0]) & (n <= window[1])
        m, net = s.m1[sel], s.net_displacement_per_cycle[0, sel]
        half = m.size // 2
        slope = fit_log_slope(m, net)
        lower = fit_log_slope(m[:half + 1], net[:half + 1])
        upper = fit_log_slope(m[half:], net[half:])
        local = np.diff(np.log(np.abs(net))) / np.diff(np.log(m))
        spread = max(abs(lower - slope), abs(upper - slope)) / slope
        ok &= bool(slope > 0 and lower > 0 and upper > 0 and spread <= max_rel_spread)
        rows[b] = dict(slope=slope, lower_half=lower, upper_half=upper,
                       local_min=float(local.min()), local_max=float(local.max()),
                       relative_spread=float(spread), points=int(m.size))
    return Check(ok=bool(ok), numbers=dict(window=list(window), betas={str(b): r for b, r
                                                                        in rows.items()}),
                 summary="; ".join(f"beta={b:g}: {r['slope']:.3f} (halves {r['lower_half']:.3f}"
                                   f"/{r['upper_half']:.3f})" for b, r in rows.items())
                 + f" over m1 = 2^{window[0]:g}..2^{window[1]:g} kg")


def check_zero_re_scallop(setup: Setup, betas: Sequence[float]) -> Check:
    """Scallop theorem at Re = 0: zero net for power laws, non-zero for Carreau-Yasuda."""
    power = {float(b): float(zero_re_net_displacement(setup.model(PowerLaw(b)),
                                                      setup.gait(setup.power_period)))
             for b in betas}
    carreau = [float(x) for x in zero_re_net_displacement(
        setup.model(preset(setup.fluid)), setup.gait(setup.carreau_periods))]
    worst = max(abs(v) for v in power.values())
    ok = worst <= setup.zero_tol and min(abs(v) for v in carreau) > 1e3 * setup.zero_tol
    return Check(ok=ok, numbers=dict(power={str(b): v for b, v in power.items()},
                                     carreau=carreau),
                 summary=f"zero-Re net: power laws max |net| = {worst:.1e} m "
                         f"(beta = {', '.join(f'{b:g}' for b in power)}); {setup.fluid} at "
                         + ", ".join(f"{k:g} lambda: {v:+.4g} m"
                                     for k, v in zip(setup.period_multiples, carreau,
                                                     strict=True)))


def check_carreau_limit(cy: Sweep, setup: Setup) -> Check:
    """(d) Carreau-Yasuda: the net displacement tends to the non-zero zero-Re value as m -> 0."""
    rows, ok = [], True
    for i, k in enumerate(setup.period_multiples):
        net = cy.net_displacement_per_cycle[i]
        zero = float(cy.zero_re_net_displacement[i])
        err = np.abs(net - zero) / abs(zero)
        converging = bool(err[0] < 1e-2 and err[0] <= err[min(2, err.size - 1)])
        ok &= abs(zero) > 1e3 * setup.zero_tol and converging
        rows.append(dict(period_multiple=k, zero_re=zero, net_smallest=float(net[0]),
                         m1_smallest=float(cy.m1[0]), relative_difference=float(err[0])))
    return Check(ok=bool(ok), numbers=dict(rows=rows), summary="; ".join(
        f"T={r['period_multiple']:g} lambda: {r['net_smallest']:+.4g} m at "
        f"2^{_n(r['m1_smallest']):g} kg vs zero-Re {r['zero_re']:+.4g} m "
        f"(rel. diff. {r['relative_difference']:.0e})" for r in rows))


def check_carreau_periods(cy: Sweep, setup: Setup, *, grid_points: int = 241) -> Check:
    """(d) The small-mass net displacement is largest for the period nearest lambda.

    Also locates the period that maximises the zero-Re net displacement (the paper: "largest
    when the period is close to lambda, and decreases as the period moves away from lambda").
    """
    zero = np.abs(cy.zero_re_net_displacement)
    multiples = np.asarray(setup.period_multiples)
    nearest = int(np.argmin(np.abs(np.log(multiples))))
    ok = int(np.argmax(zero)) == nearest
    k = np.geomspace(1e-2, 1e2, grid_points)
    z = zero_re_net_displacement(setup.model(preset(setup.fluid)), setup.gait(k * setup.lam))
    k_best = float(k[np.argmax(z)])
    return Check(ok=bool(ok), numbers=dict(period_multiples=multiples.tolist(),
                                           abs_zero_re=zero.tolist(),
                                           zero_re_peak_period_multiple=k_best,
                                           zero_re_peak=float(np.max(z))),
                 summary=", ".join(f"|net|(Re->0) at {m:g} lambda = {v:.4g} m"
                                   for m, v in zip(multiples, zero, strict=True))
                 + f"; zero-Re maximum at T = {k_best:.2f} lambda ({np.max(z):.4g} m)")


def check_direction_switch(cy: Sweep, setup: Setup, n: float = -8) -> Check:
    """(e) At m1 = 2^n the swimmer moves oppositely at period lambda and at 0.1 lambda."""
    j = int(np.argmin(np.abs(np.log2(cy.m1) - n)))
    if abs(np.log2(cy.m1[j]) - n) > 1e-9:
        raise ValueError(f"the sweep has no m1 = 2^{n} kg")
    multiples = list(setup.period_multiples)
    i_fast, i_mid = multiples.index(0.1), multiples.index(1.0)
    fast = float(cy.net_displacement_per_cycle[i_fast, j])
    mid = float(cy.net_displacement_per_cycle[i_mid, j])
    ok = (direction_of(fast, setup.zero_tol) * direction_of(mid, setup.zero_tol)) < 0
    return Check(ok=bool(ok), numbers=dict(m1=float(cy.m1[j]), net_lambda=mid, net_fast=fast,
                                           magnitude_ratio=abs(fast / mid)),
                 summary=f"m1 = 2^{n:g} kg: {mid:+.4g} m per cycle at T = lambda, "
                         f"{fast:+.4g} m at T = 0.1 lambda (|ratio| {abs(fast / mid):.1f})")


def _mass_reversals(model: Inchworm, gait: ReciprocalGait, m1, net, setup: Setup, refine: bool):
    out = []
    for i in sign_changes(net, setup.zero_tol):
        if refine:
            def fn(m, gait=gait):
                return float(periodic_orbit(replace(model, m1=m), gait,
                                          rtol=setup.rtol).net_displacement_per_cycle)
            root = refine_sign_change(fn, m1[i], m1[i + 1], log=True, xtol=1e-5,
                                      fa=net[i], fb=net[i + 1])
        else:
            u0, u1 = np.log(m1[i]), np.log(m1[i + 1])
            root = float(np.exp(u0 - net[i] * (u1 - u0) / (net[i + 1] - net[i])))
        out.append(root)
    return out


def check_carreau_reversals(cy: Sweep, setup: Setup, *, refine: bool = True) -> Check:
    """(f) Carreau-Yasuda: the sign reverses along the mass axis, at larger mass for larger T."""
    model = setup.model(preset(setup.fluid))
    rows = []
    for i, k in enumerate(setup.period_multiples):
        gait = setup.gait(setup.carreau_periods[i])
        roots = _mass_reversals(model, gait, cy.m1, cy.net_displacement_per_cycle[i], setup,
                                refine)
        re = [float(effective_reynolds(replace(model, m1=m), gait)) for m in roots]
        rows.append(dict(period_multiple=k, reversal_m1=roots, reynolds=re))
    firsts = [r["reversal_m1"][0] if r["reversal_m1"] else math.nan for r in rows]
    ok = all(math.isfinite(x) for x in firsts) and bool(np.all(np.diff(firsts) > 0))
    return Check(ok=bool(ok), numbers=dict(rows=rows), summary="; ".join(
        f"T={r['period_multiple']:g} lambda: "
        + (", ".join(f"m1 = 2^{np.log2(m):.2f} kg (Re {q:.2g})"
                     for m, q in zip(r["reversal_m1"], r["reynolds"], strict=True))
           or "none") for r in rows))


def check_power_reversals(sweeps: dict[float, Sweep], setup: Setup) -> Check:
    """(f) Power laws: does the net displacement change sign along the mass axis?

    ``ok`` is True when a reversal is found for every beta > 1 (the paper's claim).
    """
    rows = {}
    for b, s in sorted(sweeps.items()):
        net = s.net_displacement_per_cycle[0]
        idx = sign_changes(net, setup.zero_tol)
        u = np.log(s.m1)
        roots = [float(np.exp(u[i] - net[i] * (u[i + 1] - u[i]) / (net[i + 1] - net[i])))
                 for i in idx]
        absnet = np.abs(net)
        interior_minima = [float(s.m1[i]) for i in range(1, net.size - 1)
                           if absnet[i] < absnet[i - 1] and absnet[i] < absnet[i + 1]]
        rows[b] = dict(reversal_m1=roots, signs=sorted({int(x) for x in np.atleast_1d(
            direction_of(net, setup.zero_tol))}), interior_minima_m1=interior_minima,
            points=int(net.size), n_min=float(np.log2(s.m1[0])), n_max=float(np.log2(s.m1[-1])),
            n_step=float(np.min(np.diff(np.log2(s.m1)))))
    above = [r for b, r in rows.items() if b > 1]
    ok = bool(above) and all(r["reversal_m1"] for r in above)
    any_s = next(iter(rows.values()))
    return Check(ok=ok, numbers={str(b): r for b, r in rows.items()}, summary=(
        f"over m1 = 2^{any_s['n_min']:g}..2^{any_s['n_max']:g} kg (step 2^{any_s['n_step']:g}): "
        + "; ".join(f"beta={b:g}: " + (", ".join(f"2^{np.log2(m):.2f}" for m in r["reversal_m1"])
                                       or "no sign change") for b, r in rows.items())))


def check_symmetric_gait(setup: Setup, drags: dict[str, DragLaw], exponents, *,
                         period: float = 1.0) -> Check:
    """Equal expansion and contraction times: zero net displacement for every drag law."""
    m1 = 2.0 ** np.asarray(exponents, dtype=float)
    rows = {}
    for name, drag in drags.items():
        sym = periodic_orbit(setup.model(drag, m1), setup.gait(period, contraction_ratio=1.0),
                           rtol=setup.rtol).net_displacement_per_cycle
        asym = periodic_orbit(setup.model(drag, m1), setup.gait(period),
                            rtol=setup.rtol).net_displacement_per_cycle
        rows[name] = dict(max_abs_symmetric=float(np.max(np.abs(sym))),
                          max_abs_asymmetric=float(np.max(np.abs(asym))))
    worst = max(r["max_abs_symmetric"] for r in rows.values())
    return Check(ok=worst <= setup.zero_tol, numbers=dict(m1=m1.tolist(), rows=rows),
                 summary=f"contraction ratio 1, m1 = 2^{_n(m1[0]):g}..2^{_n(m1[-1]):g} kg: "
                         + "; ".join(f"{k}: {r['max_abs_symmetric']:.1e} m "
                                     f"(ratio 1/5: {r['max_abs_asymmetric']:.2g} m)"
                                     for k, r in rows.items()))


def check_cycle_map(sweeps: Sequence[Sweep]) -> Check:
    """The periodic orbit is attracting: the cycle map's slope lies in [0, 1) everywhere."""
    slopes = np.concatenate([s.cycle_map_slope.ravel() for s in sweeps])
    ok = bool(np.all((slopes >= -1e-9) & (slopes < 1)))
    return Check(ok=ok, numbers=dict(min=float(slopes.min()), max=float(slopes.max()),
                                     orbits=int(slopes.size)),
                 summary=f"P'(v0) in [{max(slopes.min(), 0):.2g}, {slopes.max():.4f}] over "
                         f"{slopes.size} orbits")


# --------------------------------------------------------------------------------------------
# All data, claims and the Results document


@dataclass
class ReproductionData:
    """Everything the figures and the claims are computed from."""

    setup: Setup
    linear: Sweep
    power: dict[float, Sweep]
    carreau: Sweep
    power_reversal: dict[float, Sweep]
    from_rest: dict[float, list[dict]]
    tolerance: dict
    slope_window: tuple[float, float]
    convergence_exponents: tuple[float, ...]
    symmetric_exponents: tuple[float, ...]
    fast: bool


FULL = dict(exponents=np.arange(-20, 5), power_betas=(0.25, 0.5, 0.75, 1.5, 2.0, 3.0),
            reversal_betas=(1.25, 1.5, 2.0, 3.0, 4.0),
            reversal_exponents=np.arange(-20, 4.25, 0.5), slope_window=(-20.0, -14.0),
            convergence_exponents=(-16, -12, -8, -4, 0, 4), symmetric_exponents=(-12, -6, 0, 4),
            from_rest_betas=(1.5, 2.0, 3.0), tolerance_exponents=(-16, -8, -4, 0, 4))
FAST = dict(exponents=np.arange(-12, 5, 4), power_betas=(0.5, 0.75, 1.5, 2.0),
            reversal_betas=(1.5, 2.0), reversal_exponents=np.arange(-12, 5, 4),
            slope_window=(-12.0, -4.0), convergence_exponents=(-8, 0),
            symmetric_exponents=(-8, 0), from_rest_betas=(2.0,), tolerance_exponents=(0,))


def compute_data(setup: Setup | None = None, *, fast: bool = False,
                 progress: Progress = None) -> ReproductionData:
    """Run every sweep the figures and claims need (``fast``: coarse grids, for tests)."""
    setup = setup or Setup()
    cfg = FAST if fast else FULL
    exps = cfg["exponents"]
    lin = linear_sweep(setup, exps, progress=progress)
    power = power_sweeps(setup, cfg["power_betas"], exps, progress=progress)
    cy = carreau_sweep(setup, exps, progress=progress)
    reversal = power_sweeps(setup, cfg["reversal_betas"], cfg["reversal_exponents"],
                            progress=progress)
    gait = setup.gait(setup.power_period)
    from_rest = {}
    for b in cfg["from_rest_betas"]:
        model = setup.model(PowerLaw(b))
        rows = []
        for n in exps:
            d = from_rest_displacements(replace(model, m1=2.0**n), gait, 10)
            rows.append(dict(n=float(n), first=float(d[0]), tenth=float(d[-1])))
        from_rest[float(b)] = rows
        if progress is not None:
            progress(len(exps))
    # Tolerance sensitivity of the beta = 2 orbits (the reversal question).
    m1 = 2.0 ** np.asarray(cfg["tolerance_exponents"], dtype=float)
    model = setup.model(PowerLaw(2.0), m1)
    loose = periodic_orbit(model, gait, rtol=1e-9).net_displacement_per_cycle
    tight = periodic_orbit(model, gait, rtol=setup.rtol).net_displacement_per_cycle
    if progress is not None:
        progress(m1.size)
    tolerance = dict(beta=2.0, m1=m1.tolist(), rtol_loose=1e-9, rtol=setup.rtol,
                     max_relative_difference=float(np.max(np.abs(loose - tight) / np.abs(tight))))
    return ReproductionData(setup=setup, linear=lin, power=power, carreau=cy,
                            power_reversal=reversal, from_rest=from_rest, tolerance=tolerance,
                            slope_window=cfg["slope_window"],
                            convergence_exponents=tuple(cfg["convergence_exponents"]),
                            symmetric_exponents=tuple(cfg["symmetric_exponents"]), fast=fast)


def count_orbits(fast: bool = False) -> int:
    """Number of progress units :func:`compute_data` reports (for a progress bar's total)."""
    cfg = FAST if fast else FULL
    n = len(cfg["exponents"])
    n_periods = len(Setup().period_multiples)
    return (n * (1 + len(cfg["power_betas"]) + n_periods + len(cfg["from_rest_betas"]))
            + len(cfg["reversal_betas"]) * len(cfg["reversal_exponents"])
            + len(cfg["tolerance_exponents"]))


def _status(ok: bool, partial: bool = False) -> str:
    if ok and not partial:
        return "reproduced"
    return "partly reproduced" if ok or partial else "not reproduced"


def build_claims(data: ReproductionData) -> list[Claim]:
    """The Results table rows, computed from ``data`` (a few extra orbits are run here)."""
    s = data.setup
    claims = []

    a = check_linear_zero(data.linear, s)
    claims.append(Claim("a", "Linear drag: the net displacement per cycle at steady state is "
                        "zero for every mass (eq. linear_com, Fig. n=1).",
                        _status(a.ok), a.summary, "fig2_linear.png", a.numbers))

    conv = {name: check_motility_convergence(s, drag, data.convergence_exponents)
            for name, drag in (("linear", Linear()), ("beta=0.5", PowerLaw(0.5)),
                               ("beta=2", PowerLaw(2.0)))}
    conv_ok = all(c.ok for c in conv.values())
    a_matches = {k: abs(c.numbers["zero_re_slope"] - c.numbers["paper_A"]) < 1e-9
                 for k, c in conv.items()}
    claims.append(Claim(
        "a'", "As Re decreases, x' against r' approaches the motility map x' = A r' with "
        "A = (mu2 m1 - mu1 m2)/((mu1+mu2)(m1+m2)) (captions of Figs. n=1, n=0.5, n=2).",
        _status(conv_ok, partial=not all(a_matches.values())),
        " ".join(f"{k}: {c.summary}." for k, c in conv.items())
        + (" The map is linear for every power law, but its slope equals the caption's A only "
           "for beta = 1: for beta != 1 it is kappa = (rho m1 - m2)/(M (1 + rho)), "
           "rho = (mu2/mu1)^(1/beta)." if not all(a_matches.values()) else ""),
        "fig2_linear.png, fig3_power_0.5.png, fig3_power_2.png",
        {k: c.numbers for k, c in conv.items()}))

    b = check_power_limits(data.power, s)
    claims.append(Claim("b", "Power laws beta = 0.5 and 2: net motion at large mass, going to "
                        "zero as the mass (Re) goes to zero (Figs. n=0.5, n=2).",
                        _status(b.ok), b.summary, "fig3_power_0.5.png, fig3_power_2.png, "
                        "fig5_displacement_vs_mass.png", b.numbers))
    d_ = check_power_directions(data.power, s)
    claims.append(Claim("b'", "beta < 1 and beta > 1 move in opposite directions (Fig. n=2 "
                        "caption, Discussion).", _status(d_.ok), d_.summary,
                        "fig5_displacement_vs_mass.png", d_.numbers))
    mm = check_power_more_motion(data.power)
    claims.append(Claim("b''", "Both larger and smaller beta away from 1 produce more motion at "
                        "sufficient Re.", _status(mm.ok), mm.summary,
                        "fig5_displacement_vs_mass.png", mm.numbers))
    c = check_small_mass_slopes(data.power, data.slope_window)
    claims.append(Claim("c", "Power laws: at small mass |net| follows a straight line in "
                        "log-log of positive slope, so it goes to zero as Re -> 0 (Fig. disp a)."
                        , _status(c.ok), "fitted slopes " + c.summary,
                        "fig5_displacement_vs_mass.png", c.numbers))
    z = check_zero_re_scallop(s, sorted(data.power))
    claims.append(Claim("c'", "Scallop theorem for power laws at Re = 0 (homogeneous motility "
                        "map), violated by Carreau-Yasuda (Sec. homogeneous, Sec. pfScal).",
                        _status(z.ok), z.summary, "fig5_displacement_vs_mass.png", z.numbers))
    d = check_carreau_limit(data.carreau, s)
    claims.append(Claim("d", "Carreau-Yasuda (synovial): net displacement stays non-zero as the "
                        "mass -> 0 (Fig. disp b).", _status(d.ok), d.summary,
                        "fig5_displacement_vs_mass.png", d.numbers))
    dp = check_carreau_periods(data.carreau, s)
    peak = dp.numbers["zero_re_peak_period_multiple"]
    claims.append(Claim("d'", "...and among the periods 0.1, 1, 10 lambda it is largest for the "
                        "period nearest lambda (Fig. n=-1, Fig. disp b).", _status(dp.ok),
                        dp.summary.split("; zero-Re maximum")[0], "fig5_displacement_vs_mass.png",
                        dp.numbers))
    off = abs(math.log(peak)) > math.log(1.25)
    claims.append(Claim("d''", "\"The non-zero net displacement ... is the largest when the period "
                        "is close to lambda, and decreases as the period moves away from lambda "
                        "in either direction.\"", _status(not off, partial=off),
                        f"zero-Re net per cycle over T = 0.01..100 lambda: maximum "
                        f"{dp.numbers['zero_re_peak']:.4g} m at T = {peak:.2f} lambda"
                        + ("; so it still grows from lambda up to that period" if off else ""),
                        "fig6_direction_map.png", dp.numbers))
    e = check_direction_switch(data.carreau, s)
    claims.append(Claim("e", "At m1 = 2^-8 kg the Carreau-Yasuda swimmer moves in opposite "
                        "directions at period lambda and 0.1 lambda, with comparable "
                        "displacements per cycle (Fig. n=-1).",
                        _status(e.ok, partial=e.numbers["magnitude_ratio"] > 3
                                or e.numbers["magnitude_ratio"] < 1 / 3),
                        e.summary + (" (directions reproduced; magnitudes not comparable)"
                                     if not 1 / 3 < e.numbers["magnitude_ratio"] < 3 else ""),
                        "fig4_carreau.png, fig6_direction_map.png", e.numbers))
    f = check_carreau_reversals(data.carreau, s, refine=not data.fast)
    claims.append(Claim("f", "Carreau-Yasuda: the direction reverses along the mass axis (the "
                        "troughs of Fig. disp b), at higher Re for larger periods.",
                        _status(f.ok), "sign changes at " + f.summary,
                        "fig5_displacement_vs_mass.png", f.numbers))
    fp = check_power_reversals(data.power_reversal, s)
    claims.append(Claim("f'", "Power laws with beta > 1: the direction reverses along the mass "
                        "axis, at higher Re for larger beta (Fig. disp a).",
                        _status(fp.ok), fp.summary + " (see the evidence below)",
                        "fig5_displacement_vs_mass.png", fp.numbers))
    sym = check_symmetric_gait(s, {"newtonian": Linear(), "beta=0.5": PowerLaw(0.5),
                                   "beta=2": PowerLaw(2.0), s.fluid: preset(s.fluid)},
                               data.symmetric_exponents, period=s.power_period)
    claims.append(Claim("sym", "(Project) Equal expansion and contraction times: zero net "
                        "displacement for every drag law, at every mass.", _status(sym.ok),
                        sym.summary, None, sym.numbers))
    cm = check_cycle_map([data.linear, data.carreau, *data.power.values()])
    claims.append(Claim("orbit", "The periodic solution is a stable limit cycle (Sec. 'The "
                        "solution is periodic').", _status(cm.ok), cm.summary, None, cm.numbers))
    return claims
