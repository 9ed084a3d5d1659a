"""Analysis of a recorded run against the offline physics: per-cycle table and figure.

:func:`analyze_bag` reads the frequency commands, the COM trajectory and the completed cycles
of a bag (:mod:`swimmer_sim.recording.tables`) and computes, for every drive frequency that was
used, the offline prediction of the net displacement per cycle: the periodic steady state
``periodic_orbit(Inchworm(...), ReciprocalGait(1/f, amplitude, contraction_ratio))`` of the
swimmer the run simulated (frequency 0: no motion). :func:`plot_analysis` draws

1. the COM position over time with, for each run of cycles at one frequency, the predicted
   position (starting at the measured position of the run's first cycle and advancing by the
   predicted displacement per cycle; without cycle records, each command segment at the
   predicted mean speed);
2. the net displacement of each cycle, measured and predicted;
3. the drive frequency: the commands (step line) and each cycle's 1 / period.

The swimmer's parameters come from :class:`SwimmerParams` (the paper's defaults: synovial
fluid, m1 = 2^-8 kg, m2 = 10 m1, mu2 = mu1 / 10, amplitude 1 m, contraction ratio 1/5),
overridden by the bag's metadata ``custom_data``: ``sim_node.<name>`` (the recorder copies
sim_node's parameters there when it appears) and then ``swimmer.<name>`` (the recorder's
``custom_data`` parameter), and finally by explicit values (``swimmer-sim analyze`` options).

:attr:`BagAnalysis.lost` holds the recorder's counts of messages it lost per topic
(custom_data ``<topic>.lost``): a table of a run with losses has gaps the bag cannot show.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from ..physics import (
    BIOFLUID_PRESETS,
    FLUID_NAMES,
    Inchworm,
    ReciprocalGait,
    make_drag,
    periodic_orbit,
)
from ..recording.metadata import lost_counts
from ..recording.reader import Bag, open_bag
from ..recording.tables import com_trajectory, cycle_table, frequency_timeline

__all__ = ["SwimmerParams", "BagAnalysis", "analyze_bag", "plot_analysis", "format_table",
           "CUSTOM_DATA_PREFIXES"]

# custom_data prefixes read, later ones winning: the recorder's snapshot of sim_node's
# parameters, then explicit swimmer.* entries.
CUSTOM_DATA_PREFIXES = ("sim_node.", "swimmer.")
_OVERRIDES = ("eta0", "eta_inf", "lam", "a", "n")


def _unset(value) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


@dataclass(frozen=True)
class SwimmerParams:
    """The swimmer and gait a run used (defaults: the paper's set-up).

    ``eta0, eta_inf, lam, a, n`` override the Carreau-Yasuda preset's values (None: preset).
    """

    fluid: str = "synovial"
    beta: float | None = None
    m1: float = 2.0 ** -8
    mass_ratio: float = 10.0
    drag_ratio: float = 0.1
    mu1: float = 1.0
    amplitude: float = 1.0
    contraction_ratio: float = 0.2
    eta0: float | None = None
    eta_inf: float | None = None
    lam: float | None = None
    a: float | None = None
    n: float | None = None

    def __post_init__(self):
        if self.fluid not in FLUID_NAMES:
            raise ValueError(f"fluid: unknown {self.fluid!r}; expected one of "
                             f"{', '.join(FLUID_NAMES)}")
        for name in ("beta", *_OVERRIDES):
            if _unset(getattr(self, name)):
                object.__setattr__(self, name, None)
        if self.fluid == "power" and self.beta is None:
            raise ValueError("beta: required with fluid power")
        if self.fluid != "power" and self.beta is not None:
            raise ValueError(f"beta: only applies to fluid power, not {self.fluid}")
        given = [name for name in _OVERRIDES if getattr(self, name) is not None]
        if given and self.fluid not in BIOFLUID_PRESETS:
            raise ValueError(f"{given[0]}: only applies to a Carreau-Yasuda preset fluid, "
                             f"not {self.fluid}")
        numbers = ["m1", "mass_ratio", "drag_ratio", "mu1", "amplitude", "contraction_ratio"]
        numbers += [name for name in ("beta", "eta0", "lam", "a", "n")
                    if getattr(self, name) is not None]
        for name in numbers:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
        if self.eta_inf is not None and not (math.isfinite(self.eta_inf) and self.eta_inf >= 0):
            raise ValueError(f"eta_inf: must be a finite number >= 0, got {self.eta_inf!r}")

    @classmethod
    def from_custom_data(cls, custom: dict[str, str], base: SwimmerParams | None = None,
                         ) -> SwimmerParams:
        """``base`` with a bag's custom_data applied: ``sim_node.<field>`` (the recorder's copy
        of sim_node's parameters), then ``swimmer.<field>``. NaN or empty means unset; a
        ``beta`` or preset override that does not apply to the fluid is ignored, as sim_node
        ignores it."""
        base = base or cls()
        updates: dict = {}
        for prefix in CUSTOM_DATA_PREFIXES:
            for f in fields(cls):
                key = prefix + f.name
                if key not in custom:
                    continue
                text = str(custom[key]).strip()
                if f.name == "fluid":
                    updates[f.name] = text
                elif text.lower() in ("", "none", "null", "~", "nan"):
                    updates[f.name] = None
                else:
                    try:
                        updates[f.name] = float(text)
                    except ValueError:
                        raise ValueError(f"bag custom_data {key}: not a number: "
                                         f"{text!r}") from None
        fluid = updates.get("fluid", base.fluid)
        if fluid != "power":
            updates["beta"] = None
        if fluid not in BIOFLUID_PRESETS:
            updates.update(dict.fromkeys(_OVERRIDES))
        return replace(base, **updates)

    @property
    def overrides(self) -> dict[str, float]:
        return {name: getattr(self, name) for name in _OVERRIDES
                if getattr(self, name) is not None}

    def model(self) -> Inchworm:
        return Inchworm(make_drag(self.fluid, self.beta, **self.overrides), m1=self.m1,
                        mass_ratio=self.mass_ratio, mu1=self.mu1, drag_ratio=self.drag_ratio)

    def predicted_displacement(self, frequency: float, model: Inchworm | None = None) -> float:
        """Steady-state net displacement per cycle (m) at ``frequency`` Hz; 0 for f <= 0."""
        if not frequency > 0:
            return 0.0
        gait = ReciprocalGait(1.0 / frequency, self.amplitude, self.contraction_ratio)
        return float(periodic_orbit(model or self.model(), gait).net_displacement_per_cycle)


def _key(frequency: float) -> float:
    return float(f"{frequency:.9g}")


@dataclass
class BagAnalysis:
    """Arrays of one run and the offline predictions."""

    params: SwimmerParams
    timeline: np.ndarray          # FREQUENCY_DTYPE
    trajectory: np.ndarray        # TRAJECTORY_DTYPE
    cycles: np.ndarray            # CYCLE_DTYPE
    predicted: np.ndarray         # per cycle, predicted net displacement (m)
    predictions: dict[float, float] = field(default_factory=dict)  # frequency -> displacement
    #: messages the recorder lost, per topic ({}: the bag has no counts)
    lost: dict[str, int] = field(default_factory=dict)

    def table(self) -> np.ndarray:
        """The per-cycle table with a ``predicted`` column (m)."""
        dtype = self.cycles.dtype.descr + [("predicted", "f8")]
        out = np.empty(self.cycles.shape, dtype=dtype)
        for name in self.cycles.dtype.names:
            out[name] = self.cycles[name]
        out["predicted"] = self.predicted
        return out


def _snap(frequency: float, commanded: np.ndarray) -> float:
    """A measured 1/period snapped to the commanded frequency it came from (if one is close)."""
    if commanded.size and math.isfinite(frequency):
        nearest = commanded[np.argmin(np.abs(commanded - frequency))]
        if abs(nearest - frequency) <= 1e-6 * max(abs(nearest), 1e-12):
            return float(nearest)
    return frequency


def analyze_bag(bag, params: SwimmerParams | None = None, *, namespace: str | None = None,
                predict: bool = True) -> BagAnalysis:
    """Tables of a run (a Bag or path) and the offline prediction for each frequency used.

    ``params`` None: the paper's defaults overridden by the bag's ``swimmer.*`` custom_data.
    """
    owned = not isinstance(bag, Bag)
    bag = open_bag(bag) if owned else bag
    try:
        if params is None:
            params = SwimmerParams.from_custom_data(bag.metadata.custom_data)
        timeline = frequency_timeline(bag, namespace)
        trajectory = com_trajectory(bag, namespace)
        cycles = cycle_table(bag, namespace)
        lost = lost_counts(bag.metadata.custom_data)
    finally:
        if owned:
            bag.close()
    commanded = np.unique(timeline["frequency"]) if timeline.size else np.empty(0)
    snapped = np.array([_snap(f, commanded) for f in cycles["frequency"]])
    predictions: dict[float, float] = {}
    predicted = np.full(cycles.shape, np.nan)
    if predict:
        model = params.model()
        wanted = {_key(f) for f in np.concatenate([commanded, snapped]) if math.isfinite(f)}
        for f in sorted(wanted):
            predictions[f] = params.predicted_displacement(f, model)
        predicted = np.array([predictions.get(_key(f), np.nan) if math.isfinite(f) else np.nan
                              for f in snapped])
    return BagAnalysis(params=params, timeline=timeline, trajectory=trajectory, cycles=cycles,
                       predicted=predicted, predictions=predictions, lost=lost)


def format_table(analysis: BagAnalysis) -> str:
    """The per-cycle table as aligned text."""
    lines = [f"{'cycle':>5}  {'start [s]':>12}  {'frequency [Hz]':>14}  "
             f"{'displacement [m]':>17}  {'mean speed [m/s]':>17}  {'predicted [m]':>14}"]
    for i, row in enumerate(analysis.table()):
        predicted = "" if math.isnan(row["predicted"]) else f"{row['predicted']:+.6e}"
        lines.append(f"{i:5d}  {row['start']:12.6f}  {row['frequency']:14.6g}  "
                     f"{row['displacement']:+17.6e}  {row['mean_speed']:+17.6e}  "
                     f"{predicted:>14}")
    return "\n".join(lines)


def _runs(analysis: BagAnalysis) -> list[np.ndarray]:
    """Index arrays of consecutive cycles at one frequency."""
    cycles = analysis.cycles
    if cycles.size == 0:
        return []
    keys = [_key(f) if math.isfinite(f) else None for f in cycles["frequency"]]
    runs, start = [], 0
    for i in range(1, len(keys) + 1):
        if i == len(keys) or keys[i] != keys[start]:
            runs.append(np.arange(start, i))
            start = i
    return runs


def plot_analysis(analysis: BagAnalysis, path, *, title: str | None = None):
    """Save the three-panel figure (COM, displacement per cycle, frequency) to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    traj, cycles, timeline = analysis.trajectory, analysis.cycles, analysis.timeline
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True,
                             gridspec_kw={"height_ratios": [3, 2, 2]})
    ax_x, ax_d, ax_f = axes
    if traj.size:
        ax_x.plot(traj["t"], traj["x"], color="C0", lw=1.2, label="COM x (recorded)")
    labelled = False
    if traj.size and cycles.size and analysis.predictions:
        for run in _runs(analysis):
            starts = cycles["start"][run]
            d = analysis.predicted[run[0]]
            if not math.isfinite(d):
                continue
            t = np.append(starts, starts[-1] + cycles["period"][run[-1]])
            x0 = float(np.interp(starts[0], traj["t"], traj["x"]))
            ax_x.plot(t, x0 + d * np.arange(t.size), "--", color="C3", lw=1.2,
                      label=None if labelled else "offline prediction (steady state)")
            labelled = True
    if traj.size and not cycles.size and timeline.size and analysis.predictions:
        # No cycle records: predict each command segment at the steady-state mean speed.
        t_end = float(traj["t"][-1])
        for k, (t0, f) in enumerate(timeline):
            t1 = float(timeline["t"][k + 1]) if k + 1 < timeline.size else t_end
            d = analysis.predictions.get(_key(float(f)))
            if d is None or t1 <= t0:
                continue
            x0 = float(np.interp(t0, traj["t"], traj["x"]))
            ax_x.plot([t0, t1], [x0, x0 + d * f * (t1 - t0)], "--", color="C3", lw=1.2,
                      label=None if labelled else "offline prediction (steady state)")
            labelled = True
    ax_x.set_ylabel("COM position x [m]")
    ax_x.legend(loc="best", fontsize="small")
    ax_x.grid(alpha=0.3)

    if cycles.size:
        ax_d.plot(cycles["start"], cycles["displacement"], "o", color="C0", ms=4,
                  label="recorded")
        if np.isfinite(analysis.predicted).any():
            ax_d.hlines(analysis.predicted, cycles["start"], cycles["start"] + cycles["period"],
                        colors="C3", lw=2, label="offline prediction")
        ax_d.legend(loc="best", fontsize="small")
    ax_d.axhline(0.0, color="0.5", lw=0.6)
    ax_d.set_ylabel("net displacement\nper cycle [m]")
    ax_d.grid(alpha=0.3)

    if timeline.size:
        t_end = max(float(timeline["t"][-1]),
                    float(traj["t"][-1]) if traj.size else -np.inf,
                    float(cycles["start"][-1] + cycles["period"][-1]) if cycles.size
                    else -np.inf)
        ax_f.step(np.append(timeline["t"], t_end), np.append(timeline["frequency"],
                  timeline["frequency"][-1]), where="post", color="C2", label="commanded")
    if cycles.size:
        ax_f.plot(cycles["start"], cycles["frequency"], "x", color="C1", ms=5,
                  label="cycle 1 / period")
    if timeline.size or cycles.size:
        ax_f.legend(loc="best", fontsize="small")
    ax_f.set_ylabel("drive frequency [Hz]")
    ax_f.set_xlabel("simulation time [s]")
    ax_f.grid(alpha=0.3)
    p = analysis.params
    beta = f", beta {p.beta:g}" if p.beta is not None else ""
    fig.suptitle(title or f"{p.fluid}{beta}, m1 = {p.m1:g} kg, amplitude {p.amplitude:g} m, "
                          f"contraction ratio {p.contraction_ratio:g}", fontsize="medium")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
