"""``swimmer-sim fleet-check FILE``: can one shared drive frequency steer this fleet?

For the swimmers of a fleet file (``config/fleets/*.yaml``, see :mod:`swimmer_sim.fleet`) it
computes every swimmer's direction map from ``--fmin`` to ``--fmax`` (periodic orbits, batched
over swimmers x frequencies; flips refined, frequencies either side of every flip sampled) and
reports: the net displacement per cycle of each swimmer at the sampled frequencies, the sign
patterns the frequencies give (which swimmers move which way, and where), the controllability
margin (min over unit directions u of max over f of u . d(f)/|d(f)|, in [-1, 1]) with the
verdict ``controllable`` when it exceeds the stated threshold, a direction no frequency moves
the fleet along when it is not, and, for the file's goals (positions from rest at x = 0),
whether the goal vector lies in the positive cone of the steps, with the fastest steady plan
(cycles per frequency, a linear program; transients and glides not included).

``--json`` prints one JSON object with the keys ``controllable``, ``margin``,
``margin_threshold``, ``rank``, ``swimmers`` (name, design, goal, bands, flips, fastest
frequencies), ``frequencies`` (Hz), ``net_displacement_per_cycle`` (m, an object of one list
per swimmer name), ``sign_patterns`` (pattern and [low, high] Hz bands),
``unreachable_direction`` (a unit vector, or null when controllable), ``goals`` (m, by name),
``goals_reachable`` (null without goals), ``goal_plan`` ([frequency Hz, cycles] pairs),
``goal_time`` (s), ``fmin`` and ``fmax``.

A bad fleet file gets one line naming the field and exit status 2.
"""

from __future__ import annotations

import json
import math

import numpy as np

from ._common import fail, integer_in, positive_float

NAME = "fleet-check"
HELP = "direction maps of a fleet's swimmers and whether one shared frequency steers them"


def add_arguments(parser):
    parser.add_argument("file", metavar="FILE", help="fleet file (YAML, config/fleets/)")
    parser.add_argument("--fmin", type=positive_float, default=0.01,
                        help="lowest drive frequency in Hz (default 0.01)")
    parser.add_argument("--fmax", type=positive_float, default=5.0,
                        help="highest drive frequency in Hz (default 5)")
    parser.add_argument("--samples", type=integer_in(2, 1000), default=24,
                        help="log-spaced frequencies sampled before refinement (default 24)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _design(config) -> dict:
    return {k: getattr(config, k) for k in ("m1", "mass_ratio", "mu1", "drag_ratio",
                                            "amplitude", "contraction_ratio")}


def check(fleet, fmin: float, fmax: float, samples: int = 24) -> dict:
    """The fleet-check result of a :class:`~swimmer_sim.fleet.Fleet` (what ``--json`` prints)."""
    from ..control.controllability import analyse, check_goal
    from ..control.maps import build_fleet_maps

    maps = build_fleet_maps([s.config for s in fleet.swimmers], fmax, names=fleet.names,
                            min_frequency=fmin, samples=samples)
    steps = maps.net_displacement_per_cycle
    verdict = analyse(maps.frequencies, steps, maps.atol)
    swimmers = []
    for s, dmap in zip(fleet.swimmers, maps.direction_maps, strict=True):
        best = {}
        for word, b in (("forward", dmap.best_forward), ("backward", dmap.best_backward)):
            best[f"best_{word}"] = None if b is None else b.frequency
            best[f"best_{word}_net_displacement_per_cycle"] = (
                None if b is None else b.net_displacement_per_cycle)
        swimmers.append({"name": s.name, **_design(s.config), "goal": s.goal,
                         "flip_frequencies": [float(f) for f in dmap.flips],
                         "forward_bands": [list(b) for b in dmap.forward_bands],
                         "backward_bands": [list(b) for b in dmap.backward_bands], **best})
    goals = {s.name: s.goal for s in fleet.swimmers if s.goal is not None}
    result = {
        "file": fleet.source,
        "fluid": fleet.swimmers[0].config.drag().describe(),
        "fmin": fmin, "fmax": fmax,
        "controllable": verdict.controllable,
        "margin": verdict.margin,
        "margin_threshold": verdict.threshold,
        "rank": verdict.rank,
        "swimmers": swimmers,
        "frequencies": maps.frequencies.tolist(),
        "net_displacement_per_cycle": {name: row.tolist()
                                       for name, row in zip(fleet.names, steps, strict=True)},
        "sign_patterns": [p.to_dict() for p in verdict.patterns],
        "unreachable_direction": (None if verdict.unreachable_direction is None
                                  else [float(x) for x in verdict.unreachable_direction]),
        "goals": goals,
        "goals_reachable": None, "goal_plan": [], "goal_time": None,
    }
    if goals:
        rows = [i for i, s in enumerate(fleet.swimmers) if s.goal is not None]
        g = np.array([fleet.swimmers[i].goal for i in rows])
        goal = check_goal(maps.frequencies, steps[rows], g)
        result["goals_reachable"] = bool(goal.reachable)
        result["goal_plan"] = [list(p) for p in goal.plan]
        result["goal_time"] = None if not math.isfinite(goal.time) else goal.time
        if not goal.reachable:
            result["goal_residual"] = goal.residual.tolist()
    return result


def _vector(values) -> str:
    return "(" + ", ".join(f"{v:+.4g}" for v in values) + ")"


def format_text(result: dict) -> str:
    """The human-readable report of a :func:`check` result."""
    names = [s["name"] for s in result["swimmers"]]
    freqs = result["frequencies"]
    lines = [f"fleet {result['file']}: {len(names)} swimmer{'s' * (len(names) > 1)} in "
             f"{result['fluid']}; drive frequencies {result['fmin']:g}..{result['fmax']:g} Hz "
             f"({len(freqs)} sampled)"]
    for s in result["swimmers"]:
        design = ", ".join(f"{k} {s[k]:g}" for k in ("m1", "mass_ratio", "mu1", "drag_ratio",
                                                      "amplitude", "contraction_ratio"))
        bands = "; ".join(
            [f"forward {lo:.4g}-{hi:.4g} Hz" for lo, hi in s["forward_bands"]]
            + [f"backward {lo:.4g}-{hi:.4g} Hz" for lo, hi in s["backward_bands"]]) or (
            "no motion")
        flips = ", ".join(f"{f:.4g}" for f in s["flip_frequencies"]) or "none"
        best = []
        for word in ("forward", "backward"):
            f = s[f"best_{word}"]
            if f is not None:
                best.append(f"{word} {f:.4g} Hz "
                            f"({s[f'best_{word}_net_displacement_per_cycle']:+.4g} m/cycle)")
        lines.append(f"  {s['name']}: {design}")
        lines.append(f"      {bands}; flips at {flips} Hz; fastest " + (", ".join(best) or "-"))
    lines.append("net displacement per cycle, m:")
    lines.append("  " + f"{'f [Hz]':>10}" + "".join(f"{n:>13}" for n in names))
    net = result["net_displacement_per_cycle"]
    for j, f in enumerate(freqs):
        lines.append("  " + f"{f:>10.5g}" + "".join(f"{net[n][j]:>+13.5e}" for n in names))
    lines.append("sign patterns (" + "".join(names[:1]) + ("..." + names[-1] if len(names) > 1
                                                             else "") + "):")
    for p in result["sign_patterns"]:
        bands = ", ".join(f"{lo:.4g}-{hi:.4g} Hz" for lo, hi in p["bands"])
        lines.append(f"  {p['pattern']}  {bands}")
    verdict = "controllable" if result["controllable"] else "NOT controllable"
    lines.append(f"margin: {result['margin']:+.6g} (threshold {result['margin_threshold']:g}, "
                 f"directions span {result['rank']} of {len(names)} dimensions): {verdict}")
    u = result["unreachable_direction"]
    lines.append("unreachable direction: " + ("none" if u is None else
                                              f"{_vector(u)} (no frequency moves the fleet "
                                              "along it)"))
    if result["goals_reachable"] is None:
        lines.append("goals: none in the file")
    else:
        goals = ", ".join(f"{n} {g:g} m" for n, g in result["goals"].items())
        if result["goals_reachable"]:
            plan = ", ".join(f"{f:.4g} Hz x {n:.3g}" for f, n in result["goal_plan"])
            time = result["goal_time"]
            lines.append(f"goals ({goals}, from rest at 0): in the positive cone: reachable"
                         + (f"; fastest steady plan {plan} cycles ({time:.4g} s)" if plan
                            else ""))
        else:
            lines.append(f"goals ({goals}, from rest at 0): outside the positive cone: "
                         f"unreachable (residual {_vector(result['goal_residual'])} m)")
    return "\n".join(lines)


def run(args) -> int:
    from ..fleet import load_fleet

    if args.fmin >= args.fmax:
        fail(f"argument --fmin: must be < --fmax ({args.fmax:g} Hz), got {args.fmin:g}")
    fleet = load_fleet(args.file)          # FleetFileError: one line naming the field, exit 2
    result = check(fleet, args.fmin, args.fmax, args.samples)
    if args.json:
        print(json.dumps(result))
    else:
        print(format_text(result))
    return 0


__all__ = ["NAME", "HELP", "add_arguments", "run", "check", "format_text"]
