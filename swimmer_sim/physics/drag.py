"""Drag laws eta(v) of the paper and its biofluid presets.

Every law maps a body velocity ``v`` (m/s) to the dimensionless drag function ``eta(v)`` that
multiplies a body's drag coefficient ``mu`` (N per unit of eta) in eq. (dynamics):
``m_i x_i'' = +-f - mu_i eta(x_i')``. All laws are odd, ``eta(-v) = -eta(v)``, and
non-decreasing, which is what makes the centre-of-mass equation (eq. dynamics_com) have a unique,
globally attracting periodic orbit (the paper's uniqueness argument) and what lets every implicit
solve in this package bracket its root.

Parameters may be numpy arrays: they broadcast against ``v``, so one law object can describe a
whole grid of fluids for the batched solvers.

Following the paper, the Carreau-Yasuda law uses the body speed itself as the shear rate
(a unit length scale of 1 m is implied), so ``lambda |v|`` is dimensionless.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

__all__ = [
    "DragLaw",
    "Linear",
    "PowerLaw",
    "CarreauYasuda",
    "BIOFLUID_PRESETS",
    "preset",
    "make_drag",
    "FLUID_NAMES",
    "CUSTOM_CARREAU_YASUDA",
]


def _positive(name: str, value, *, allow_zero: bool = False) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if allow_zero and np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    if not allow_zero and np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return arr


class DragLaw:
    """Base class: an odd, non-decreasing drag function eta(v) with its slope d eta / dv."""

    #: True when eta is homogeneous, eta(s v) = |s|^beta sign(s) eta(v) (an Ostwald-de Waele
    #: fluid): then the zero-Re motility map is homogeneous of order 1 (paper, sec.
    #: "Homogeneous Functions and Viscosity") and the scallop theorem holds.
    homogeneous: bool = False
    #: Code of the law in the compiled kernels (:mod:`._kernels`).
    kind: int = -1

    def parameter_array(self) -> np.ndarray:
        """The law's parameters as an array of shape (..., 5) for the compiled kernels."""
        raise NotImplementedError

    def map_parameters(self, fn) -> DragLaw:
        """The same law with ``fn`` applied to each array-valued parameter (e.g. to pick one
        element of a batch, or to add an axis)."""
        return self

    def eta(self, v):
        """Drag function eta(v), dimensionless multiplier of mu; ``v`` in m/s."""
        raise NotImplementedError

    def slope(self, v):
        """d eta / dv in s/m; may be +inf where eta has a vertical tangent (power law at 0)."""
        raise NotImplementedError

    def eta_and_slope(self, v):
        """Both at once (subclasses share intermediate terms)."""
        return self.eta(v), self.slope(v)

    def describe(self) -> str:
        raise NotImplementedError


@dataclass(frozen=True)
class Linear(DragLaw):
    """Newtonian (linear) drag, eta(v) = v: the beta = 1 case of eq. (odw)."""

    homogeneous = True
    kind = 0

    def parameter_array(self) -> np.ndarray:
        return np.zeros(5)

    def eta(self, v):
        return np.asarray(v, dtype=float)

    def slope(self, v):
        return np.ones_like(np.asarray(v, dtype=float))

    def describe(self) -> str:
        return "newtonian (eta = v)"


@dataclass(frozen=True)
class PowerLaw(DragLaw):
    """Ostwald-de Waele drag, eq. (odw): eta(v) = v |v|^(beta - 1) = sign(v) |v|^beta.

    Parameters
    ----------
    beta : float or array, > 0
        Flow index. beta < 1 is shear thinning (the slope is infinite at v = 0), beta > 1 shear
        thickening, beta = 1 Newtonian.

    Notes
    -----
    As beta -> 0 the law tends pointwise to sign(v), dynamic Coulomb friction (the paper,
    sec. "Coulomb Friction is a limiting case of Power Law Friction"); beta = 0 itself is not
    accepted because the force balance then has no unique velocity (a static-friction set
    value), and eq. (dynamics_com) is no longer a Lipschitz ODE.
    """

    beta: np.ndarray | float = 1.0
    homogeneous = True
    kind = 1

    def __post_init__(self):
        object.__setattr__(self, "beta", _positive("beta", self.beta))

    def parameter_array(self) -> np.ndarray:
        beta = np.asarray(self.beta)
        if beta.ndim == 0:
            # (a single law, the common case: a fifth of the cost of stacking)
            return np.array([float(beta), 0.0, 0.0, 0.0, 0.0])
        return np.stack([beta, *[np.zeros_like(beta)] * 4], axis=-1)

    def map_parameters(self, fn) -> PowerLaw:
        return PowerLaw(fn(self.beta))

    def eta(self, v):
        v = np.asarray(v, dtype=float)
        return np.copysign(np.abs(v) ** self.beta, v)

    def slope(self, v):
        speed = np.abs(np.asarray(v, dtype=float))
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(speed > 0, self.beta * speed ** (self.beta - 1.0),
                            np.where(self.beta < 1, np.inf, np.where(self.beta == 1, 1.0, 0.0)))

    def eta_and_slope(self, v):
        v = np.asarray(v, dtype=float)
        speed = np.abs(v)
        with np.errstate(divide="ignore", invalid="ignore"):
            powered = speed ** self.beta
            slope = np.where(speed > 0, self.beta * powered / speed,
                             np.where(self.beta < 1, np.inf, np.where(self.beta == 1, 1.0, 0.0)))
        return np.copysign(powered, v), slope

    def describe(self) -> str:
        return f"power law (beta = {np.array2string(np.asarray(self.beta))})"


@dataclass(frozen=True)
class CarreauYasuda(DragLaw):
    """Carreau-Yasuda drag, eq. (carr).

    ``eta(v) = v (eta_inf + (eta0 - eta_inf) (1 + (lam |v|)^a)^((n - 1) / a))``

    Parameters
    ----------
    eta0 : zero-shear viscosity, Pa s (> 0)
    eta_inf : infinite-shear viscosity, Pa s (>= 0, <= eta0)
    lam : relaxation time lambda, s (> 0)
    a : Yasuda exponent (> 0)
    n : power-law index of the intermediate regime (0 < n <= 1, shear thinning; the paper's
        uniqueness argument needs eta monotone, which holds for n > 0)
    name : optional preset name, for messages
    source : optional citation of the parameter set
    """

    eta0: np.ndarray | float
    eta_inf: np.ndarray | float
    lam: np.ndarray | float
    a: np.ndarray | float
    n: np.ndarray | float
    name: str = ""
    source: str = field(default="", compare=False)
    kind = 2

    def parameter_array(self) -> np.ndarray:
        values = (self.eta0, self.eta_inf, self.lam, self.a, self.n)
        if all(np.ndim(value) == 0 for value in values):
            return np.array([float(value) for value in values])
        return np.stack(np.broadcast_arrays(*values), axis=-1)

    def map_parameters(self, fn) -> CarreauYasuda:
        return replace(self, eta0=fn(self.eta0), eta_inf=fn(self.eta_inf), lam=fn(self.lam),
                       a=fn(self.a), n=fn(self.n))

    def __post_init__(self):
        eta0 = _positive("eta0", self.eta0)
        eta_inf = _positive("eta_inf", self.eta_inf, allow_zero=True)
        if np.any(eta_inf > eta0):
            raise ValueError(f"eta_inf must be <= eta0, got {self.eta_inf!r} > {self.eta0!r}")
        n = _positive("n", self.n)
        if np.any(n > 1):
            raise ValueError(f"n must be in (0, 1] (shear thinning), got {self.n!r}")
        object.__setattr__(self, "eta0", eta0)
        object.__setattr__(self, "eta_inf", eta_inf)
        object.__setattr__(self, "lam", _positive("lam", self.lam))
        object.__setattr__(self, "a", _positive("a", self.a))
        object.__setattr__(self, "n", n)

    def _base(self, v):
        u_pow = (self.lam * np.abs(v)) ** self.a
        return u_pow, 1.0 + u_pow

    def eta(self, v):
        v = np.asarray(v, dtype=float)
        _, base = self._base(v)
        delta = self.eta0 - self.eta_inf
        return v * (self.eta_inf + delta * base ** ((self.n - 1.0) / self.a))

    def slope(self, v):
        return self.eta_and_slope(v)[1]

    def eta_and_slope(self, v):
        # d/dv [v g(lam|v|)] = eta_inf + delta (1 + u^a)^((n-1-a)/a) (1 + n u^a)
        v = np.asarray(v, dtype=float)
        u_pow, base = self._base(v)
        delta = self.eta0 - self.eta_inf
        thinning = base ** ((self.n - 1.0) / self.a)
        eta = v * (self.eta_inf + delta * thinning)
        slope = self.eta_inf + delta * thinning / base * (1.0 + self.n * u_pow)
        return eta, slope

    def describe(self) -> str:
        label = self.name or "carreau-yasuda"
        return (f"{label} (eta0 = {self.eta0} Pa s, eta_inf = {self.eta_inf} Pa s, "
                f"lambda = {self.lam} s, a = {self.a}, n = {self.n})")


# The paper's Table 1 (tab:carreau_biofluids), with the sources it cites.
BIOFLUID_PRESETS: dict[str, dict] = {
    "blood_tapered": dict(
        eta0=0.056, eta_inf=0.036, lam=3.313, a=2.0, n=0.3568,
        source="Blood (tapered arteries): Mekheimer et al. 2018, p. 6 (paper Table 1)"),
    "blood_large_artery": dict(
        eta0=0.161, eta_inf=0.00345, lam=39.418, a=2.0, n=0.48,
        source="Blood (large artery): Attia et al. 2020, Table 1 (paper Table 1)"),
    "synovial": dict(
        eta0=3.4, eta_inf=0.02, lam=5.395, a=4.775, n=0.47,
        source="Synovial fluid (bovine/human): Pan 2014, Tables 4.1 and 4.9 (paper Table 1)"),
    "synovial_ha": dict(
        eta0=0.08, eta_inf=0.003, lam=0.03, a=1.02, n=0.330,
        source="Synovial fluid (hyaluronic acid derivatives): Chernos et al. 2017, Table 2 "
               "(paper Table 1)"),
    "airway_mucus": dict(
        eta0=302.0, eta_inf=0.0, lam=8440.0, a=2.0, n=0.375,
        source="Airway mucus (lung airway mucosa): Bartlett et al. 2023, p. 5, Table 1 "
               "(paper Table 1)"),
}

#: A Carreau-Yasuda fluid of one's own: :func:`make_drag` needs all five parameters.
CUSTOM_CARREAU_YASUDA = "carreau_yasuda"

#: The named fluids (the command line's choices); :func:`make_drag` also takes
#: :data:`CUSTOM_CARREAU_YASUDA`.
FLUID_NAMES = ("newtonian", "power", *BIOFLUID_PRESETS)


def preset(name: str, **overrides) -> CarreauYasuda:
    """The Carreau-Yasuda law of one of the paper's Table 1 biofluids, by name.

    ``overrides`` replace single parameters (``eta0``, ``eta_inf``, ``lam``, ``a``, ``n``).
    """
    if name not in BIOFLUID_PRESETS:
        raise ValueError(f"unknown fluid preset {name!r}; choose one of "
                         f"{', '.join(BIOFLUID_PRESETS)}")
    params = dict(BIOFLUID_PRESETS[name])
    unknown = set(overrides) - {"eta0", "eta_inf", "lam", "a", "n"}
    if unknown:
        raise ValueError(f"unknown Carreau-Yasuda parameter(s) {sorted(unknown)}")
    params.update({k: v for k, v in overrides.items() if v is not None})
    return CarreauYasuda(name=name, **params)


def make_drag(fluid: str, beta=None, **overrides) -> DragLaw:
    """Drag law by fluid name: ``newtonian``, ``power`` (needs ``beta``), a Table 1 preset
    (``overrides`` replace its parameters) or ``carreau_yasuda`` (needs all of ``eta0, eta_inf,
    lam, a, n`` in ``overrides``)."""
    if fluid == CUSTOM_CARREAU_YASUDA:
        given = {k: v for k, v in overrides.items() if v is not None}
        missing = [k for k in ("eta0", "eta_inf", "lam", "a", "n") if k not in given]
        if missing or set(given) - {"eta0", "eta_inf", "lam", "a", "n"}:
            raise ValueError("fluid 'carreau_yasuda' needs eta0, eta_inf, lam, a and n "
                             f"(missing: {', '.join(missing) or 'none'})")
        return CarreauYasuda(name=CUSTOM_CARREAU_YASUDA, **given)
    if fluid == "newtonian":
        return Linear()
    if fluid == "power":
        if beta is None:
            raise ValueError("fluid 'power' needs beta (the flow index, > 0)")
        return PowerLaw(beta)
    if fluid in BIOFLUID_PRESETS:
        return preset(fluid, **overrides)
    raise ValueError(f"unknown fluid {fluid!r}; choose one of {', '.join(FLUID_NAMES)}")
