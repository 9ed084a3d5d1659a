"""The axes of a sweep, validated, and its points with a stable grid index.

A :class:`Grid` holds one list of values per axis: the fluids (and, for the power law, its
flow indices ``beta``), ``m1``, the swimmer's ratios ``mass_ratio``, ``drag_ratio``, ``mu1``, the
gait's ``amplitude`` and ``contraction_ratio``, and the drive timing as periods, frequencies or
(Carreau-Yasuda fluids only) multiples of the fluid's relaxation time lambda. Numeric axes are
sorted ascending with duplicates dropped; fluids keep the order given.

The cases are each fluid (x each beta for ``power``); within a case the points are the product
``m1 x mass_ratio x drag_ratio x mu1 x amplitude x contraction_ratio x period`` in row-major
order (period fastest). The grid index of a point is ``case * case_size + local index``: the
same axes always give the same index, whatever runs the sweep.

Each case is cut into *blocks* of at most :data:`BLOCK_SIZE` consecutive points. A block is the
unit of every solver call (one :func:`~swimmer_sim.physics.periodic_orbit` call with array
parameters per block), and chunks of work are runs of whole blocks, so the numbers never depend
on how the work was chunked or spread over workers.

Pure: no I/O.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..physics import BIOFLUID_PRESETS, FLUID_NAMES, make_drag
from ..physics.drag import DragLaw

__all__ = ["BLOCK_SIZE", "MAX_ORBITS", "RATIO_AXES", "CASE_AXES", "PERIOD_KINDS", "GridError",
           "Case", "Grid"]

#: Points per block: the solver is called once per block (fixed, so that results never depend
#: on the chunking; 16 points amortise the per-call overhead of a batch solver).
BLOCK_SIZE = 16
#: The largest grid accepted.
MAX_ORBITS = 10**8
#: Axes common to every case besides m1 and the drive timing.
RATIO_AXES = ("mass_ratio", "drag_ratio", "mu1", "amplitude", "contraction_ratio")
#: Nesting order of the points of one case (the last varies fastest).
CASE_AXES = ("m1", *RATIO_AXES, "period")
#: How the drive timing is given.
PERIOD_KINDS = ("period", "frequency", "period_lambda")
#: The paper's set-up, the default of every axis but the fluids, m1 and the timing.
DEFAULTS = dict(mass_ratio=10.0, drag_ratio=0.1, mu1=1.0, amplitude=1.0, contraction_ratio=0.2)


class GridError(ValueError):
    """A bad axis; ``axis`` names it (``m1``, ``period_lambda``, ...)."""

    def __init__(self, axis: str, message: str):
        super().__init__(f"{axis}: {message}")
        self.axis = axis
        self.message = message


def _axis(name: str, values) -> tuple[float, ...]:
    if values is None:
        raise GridError(name, "missing")
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.ndim != 1:
        raise GridError(name, "must be a list of numbers")
    if arr.size == 0:
        raise GridError(name, "empty axis (needs at least one value)")
    bad = arr[~np.isfinite(arr) | (arr <= 0)]
    if bad.size:
        raise GridError(name, f"must be finite and > 0, got {float(bad[0])!r}")
    return tuple(float(v) for v in np.unique(arr))


@dataclass(frozen=True)
class Case:
    """One fluid (with its beta for the power law) and its drive timing."""

    index: int
    fluid: str
    beta: float | None
    periods: np.ndarray = field(repr=False)
    frequencies: np.ndarray = field(repr=False)

    @property
    def label(self) -> str:
        return self.fluid if self.beta is None else f"{self.fluid} beta={self.beta:g}"

    @property
    def drag(self) -> DragLaw:
        return make_drag(self.fluid, self.beta)


@dataclass(frozen=True)
class Grid:
    """The axes of a sweep (validated and normalised on construction).

    Build one with :meth:`make`; ``Grid(**grid.to_dict())`` gives the same grid back.
    """

    fluids: tuple[str, ...]
    beta: tuple[float, ...]
    m1: tuple[float, ...]
    mass_ratio: tuple[float, ...]
    drag_ratio: tuple[float, ...]
    mu1: tuple[float, ...]
    amplitude: tuple[float, ...]
    contraction_ratio: tuple[float, ...]
    period_kind: str
    period_values: tuple[float, ...]
    block_size: int = BLOCK_SIZE

    @classmethod
    def make(cls, fluids, *, m1, beta=None, mass_ratio=None, drag_ratio=None, mu1=None,
             amplitude=None, contraction_ratio=None, period=None, frequency=None,
             period_lambda=None, block_size: int = BLOCK_SIZE) -> Grid:
        """A grid from lists of values (scalars are one-value axes; None: the default).

        Exactly one of ``period`` (s), ``frequency`` (Hz) and ``period_lambda`` (multiples of a
        Carreau-Yasuda fluid's lambda) gives the drive timing.
        """
        given = [(k, v) for k, v in (("period", period), ("frequency", frequency),
                                     ("period_lambda", period_lambda)) if v is not None]
        if len(given) != 1:
            raise GridError("period", "give exactly one of period, frequency, period_lambda")
        kind, values = given[0]
        ratios = dict(mass_ratio=mass_ratio, drag_ratio=drag_ratio, mu1=mu1,
                      amplitude=amplitude, contraction_ratio=contraction_ratio)
        ratios = {k: DEFAULTS[k] if v is None else v for k, v in ratios.items()}
        return cls(fluids=tuple([fluids] if isinstance(fluids, str) else fluids),
                   beta=() if beta is None else beta, m1=m1, period_kind=kind,
                   period_values=values, block_size=block_size, **ratios)

    def __post_init__(self):
        fluids = tuple(dict.fromkeys(str(f) for f in self.fluids))
        if not fluids:
            raise GridError("fluid", "empty axis (needs at least one fluid)")
        for name in fluids:
            if name not in FLUID_NAMES:
                raise GridError("fluid", f"unknown fluid {name!r}; choose one of "
                                         + ", ".join(FLUID_NAMES))
        set_ = object.__setattr__
        set_(self, "fluids", fluids)
        beta = np.atleast_1d(np.asarray(self.beta, dtype=float))
        if "power" in fluids:
            if not beta.size:
                raise GridError("beta", "required with fluid power (its flow indices)")
            set_(self, "beta", _axis("beta", beta))
        elif beta.size:
            raise GridError("beta", "only applies to the power-law fluid 'power'")
        else:
            set_(self, "beta", ())
        for name in CASE_AXES[:-1]:
            set_(self, name, _axis(name, getattr(self, name)))
        if self.period_kind not in PERIOD_KINDS:
            raise GridError("period", f"period_kind must be one of {', '.join(PERIOD_KINDS)}, "
                                      f"got {self.period_kind!r}")
        set_(self, "period_values", _axis(self.period_kind, self.period_values))
        if self.period_kind == "period_lambda":
            bad = [f for f in fluids if f not in BIOFLUID_PRESETS]
            if bad:
                raise GridError("period_lambda",
                                f"only for Carreau-Yasuda fluids ({', '.join(BIOFLUID_PRESETS)}); "
                                f"{', '.join(bad)} has no lambda")
        if not isinstance(self.block_size, int | np.integer) or self.block_size < 1:
            raise GridError("block_size", f"must be an integer >= 1, got {self.block_size!r}")
        set_(self, "block_size", int(self.block_size))
        if self.size > MAX_ORBITS:
            raise GridError("grid", f"{self.size} orbits is too many (at most {MAX_ORBITS:.0e})")

    # -- structure ---------------------------------------------------------------------------

    @cached_property
    def cases(self) -> tuple[Case, ...]:
        """Each fluid, and for ``power`` each beta, in order."""
        out = []
        values = np.asarray(self.period_values)
        for fluid in self.fluids:
            betas = self.beta if fluid == "power" else (None,)
            for beta in betas:
                if self.period_kind == "period":
                    periods, freqs = values, 1.0 / values
                elif self.period_kind == "frequency":
                    periods, freqs = 1.0 / values, values
                else:
                    periods = values * float(BIOFLUID_PRESETS[fluid]["lam"])
                    freqs = 1.0 / periods
                out.append(Case(len(out), fluid, beta, periods, freqs))
        return tuple(out)

    @property
    def shape(self) -> tuple[int, ...]:
        """Points of one case along :data:`CASE_AXES`."""
        return (*(len(getattr(self, a)) for a in CASE_AXES[:-1]), len(self.period_values))

    @property
    def case_size(self) -> int:
        return math.prod(self.shape)

    @property
    def size(self) -> int:
        """Number of points (orbits) of the whole grid."""
        n_cases = len(self.fluids) - ("power" in self.fluids) + len(self.beta)
        return n_cases * self.case_size

    @property
    def blocks_per_case(self) -> int:
        return -(-self.case_size // self.block_size)

    @property
    def n_blocks(self) -> int:
        return len(self.cases) * self.blocks_per_case

    def block_range(self, block: int) -> tuple[int, int]:
        """Grid indices [start, stop) of a block."""
        if not 0 <= block < self.n_blocks:
            raise IndexError(f"block {block} out of range (0..{self.n_blocks - 1})")
        case, j = divmod(int(block), self.blocks_per_case)
        start = case * self.case_size + j * self.block_size
        return start, min(start + self.block_size, (case + 1) * self.case_size)

    def blocks_orbits(self, first: int, stop: int) -> int:
        """Number of points in blocks [first, stop)."""
        return self.block_range(stop - 1)[1] - self.block_range(first)[0]

    def points(self, start: int, stop: int) -> tuple[Case, dict[str, np.ndarray]]:
        """The case and the axis values (arrays, plus ``frequency``) of indices [start, stop).

        The range must lie within one case.
        """
        case_index, local = divmod(int(start), self.case_size)
        if not 0 <= start < stop <= self.size or stop > (case_index + 1) * self.case_size:
            raise IndexError(f"grid indices [{start}, {stop}) do not lie within one case")
        case = self.cases[case_index]
        idx = np.unravel_index(np.arange(local, local + stop - start), self.shape)
        out = {name: np.asarray(getattr(self, name))[i]
               for name, i in zip(CASE_AXES[:-1], idx[:-1], strict=True)}
        out["period"] = case.periods[idx[-1]]
        out["frequency"] = case.frequencies[idx[-1]]
        return case, out

    # -- identity ----------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """JSON-friendly axes (exact floats); ``Grid(**d)`` rebuilds the grid."""
        out = dict(fluids=list(self.fluids), beta=list(self.beta))
        for name in CASE_AXES[:-1]:
            out[name] = list(getattr(self, name))
        out.update(period_kind=self.period_kind, period_values=list(self.period_values),
                   block_size=self.block_size)
        return out

    def digest(self) -> str:
        """SHA-256 of the axes: equal for equal grids."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def describe(self) -> str:
        """E.g. ``3 cases x 40 m1 x 25 period = 3000 orbits``."""
        parts = [f"{len(self.cases)} case{'s' * (len(self.cases) != 1)}"]
        for name, n in zip(CASE_AXES, self.shape, strict=True):
            if n > 1:
                parts.append(f"{n} {self.period_kind if name == 'period' else name}")
        return " x ".join(parts) + f" = {self.size} orbits"
