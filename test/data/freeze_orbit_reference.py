"""Freeze today's periodic-orbit results at tight tolerance as test data (issue "Fast maps").

Run once, with the Newton-shooting SDIRK solver of commit 0e5edd4, before that solver is
replaced:  .venv/bin/python test/data/freeze_orbit_reference.py
It writes test/data/orbit_reference.json: every orbit at rtol 1e-13 on
- "accuracy": the grid of test/test_steady.py (presets at 0.01, 1, 100 lambda; power laws
  0.25, 0.5, 2, 3 at T = 1 s; m1 = 2^-16, 2^-8, 1, 2^6 kg);
- "bench": power 0.5, power 2 (T = 1 s) and synovial (T = lambda), m1 = 2^-12 .. 2^4 kg;
- "maps": synovial, 64 log-spaced frequencies 0.01..10 Hz, m1 = 2^-8, 2^-4, 1 kg, with
  every flip refined by Brent's method in log f to a 1e-10 bracket (orbits at rtol 1e-13);
- "mixed": 200 random designs (seeded): fluid, beta, m1, period, mass/drag ratios, mu1,
  amplitude, contraction ratio.
"""

import json
import math
import time
from pathlib import Path

import numpy as np
from scipy import optimize

from swimmer_sim.physics import (
    BIOFLUID_PRESETS,
    Inchworm,
    ReciprocalGait,
    effective_reynolds,
    make_drag,
    periodic_orbit,
)

RTOL = 1e-13
OUT = Path(__file__).with_name("orbit_reference.json")


def orbit_row(fluid, beta, m1, period, mass_ratio=10.0, drag_ratio=0.1, mu1=1.0,
              amplitude=1.0, contraction_ratio=0.2):
    model = Inchworm(make_drag(fluid, beta), m1=m1, mass_ratio=mass_ratio, mu1=mu1,
                     drag_ratio=drag_ratio)
    gait = ReciprocalGait(period, amplitude, contraction_ratio)
    orbit = periodic_orbit(model, gait, rtol=RTOL)
    return dict(fluid=fluid, beta=beta, m1=m1, period=period, mass_ratio=mass_ratio,
                drag_ratio=drag_ratio, mu1=mu1, amplitude=amplitude,
                contraction_ratio=contraction_ratio,
                net_displacement_per_cycle=float(orbit.net_displacement_per_cycle),
                v0=float(orbit.v0), cycle_map_slope=float(orbit.cycle_map_slope),
                reynolds=float(orbit.reynolds))


def accuracy_rows():
    masses = 2.0 ** np.array([-16.0, -8.0, 0.0, 6.0])
    for name, params in BIOFLUID_PRESETS.items():
        for m1 in masses:
            for k in (0.01, 1.0, 100.0):
                yield orbit_row(name, None, float(m1), params["lam"] * k)
    for beta in (0.25, 0.5, 2.0, 3.0):
        for m1 in masses:
            yield orbit_row("power", beta, float(m1), 1.0)


def bench_rows():
    for fluid, beta, period in (("power", 0.5, 1.0), ("power", 2.0, 1.0),
                                ("synovial", None, BIOFLUID_PRESETS["synovial"]["lam"])):
        for n in range(-12, 5):
            yield orbit_row(fluid, beta, 2.0**n, period)


def map_case(m1):
    freqs = np.geomspace(0.01, 10.0, 64)
    rows = [orbit_row("synovial", None, m1, 1.0 / f) for f in freqs]
    net = np.array([r["net_displacement_per_cycle"] for r in rows])
    model = Inchworm(make_drag("synovial"), m1=m1)

    def g(u):
        return float(periodic_orbit(model, ReciprocalGait(math.exp(-u)),
                                    rtol=RTOL).net_displacement_per_cycle)

    flips = []
    atol = 1e-9
    sign = np.where(net > atol, 1, np.where(net < -atol, -1, 0))
    for i in np.flatnonzero(sign[:-1] * sign[1:] < 0):
        root = optimize.brentq(g, math.log(freqs[i]), math.log(freqs[i + 1]), xtol=1e-10,
                               rtol=4 * np.finfo(float).eps)
        flips.append(math.exp(root))
    return dict(m1=m1, frequencies=freqs.tolist(), rows=rows, flips=flips)


def mixed_rows(count=200, seed=20261215):
    rng = np.random.default_rng(seed)
    fluids = ["newtonian", "power", *BIOFLUID_PRESETS]
    rows = []
    while len(rows) < count:
        fluid = fluids[rng.integers(len(fluids))]
        beta = float(rng.choice([0.25, 0.5, 0.75, 1.5, 2.0, 3.0])) if fluid == "power" else None
        m1 = float(2.0 ** rng.uniform(-14, 4))
        if fluid in BIOFLUID_PRESETS:
            period = float(BIOFLUID_PRESETS[fluid]["lam"] * 10 ** rng.uniform(-2, 1.5))
        else:
            period = float(10 ** rng.uniform(-1, 1))
        kw = dict(mass_ratio=float(10 ** rng.uniform(-0.5, 1.5)),
                  drag_ratio=float(10 ** rng.uniform(-1.5, 0.5)),
                  mu1=float(10 ** rng.uniform(-0.5, 0.5)),
                  amplitude=float(10 ** rng.uniform(-1, 0.3)),
                  contraction_ratio=float(10 ** rng.uniform(-1, 0.3)))
        model = Inchworm(make_drag(fluid, beta), m1=m1, mass_ratio=kw["mass_ratio"],
                         mu1=kw["mu1"], drag_ratio=kw["drag_ratio"])
        gait = ReciprocalGait(period, kw["amplitude"], kw["contraction_ratio"])
        if float(effective_reynolds(model, gait)) > 1e5:
            continue
        rows.append(orbit_row(fluid, beta, m1, period, **kw))
    return rows


def main():
    started = time.time()
    data = dict(
        provenance=("periodic_orbit (Newton shooting, SDIRK4) of swimmer_sim commit 0e5edd4 at "
                    f"rtol {RTOL:g}; flips by Brent in log f to a 1e-10 bracket"),
        rtol=RTOL,
        accuracy=list(accuracy_rows()),
        bench=list(bench_rows()),
        maps=[map_case(m1) for m1 in (2.0**-8, 2.0**-4, 1.0)],
        mixed=mixed_rows(),
    )
    OUT.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {OUT} in {time.time() - started:.0f} s")


if __name__ == "__main__":
    main()
