"""The zero-Reynolds-number motility map of the inchworm and the net motion it gives.

With inertia dropped, eq. (dynamics_com) becomes the force balance

    mu1 eta(v + (m2/M) r') + mu2 eta(v - (m1/M) r') = 0,

one increasing scalar equation in v whose root lies between the body "anchor" velocities
-(m2/M) r' (body 1 at rest) and (m1/M) r' (body 2 at rest). Its solution v = A(r, r') is the
motility map (the paper's "local connection"). For an Ostwald-de Waele fluid it is homogeneous
of order 1 in r' (paper, sec. "Homogeneous Functions and Viscosity"), hence zero net motion for
any reciprocal gait (sec. "A(r, .) in H^1 implies the Scallop Theorem"); for linear drag it is
v = A r' with the paper's A = (mu2 m1 - mu1 m2) / ((mu1 + mu2)(m1 + m2)).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import _kernels
from ._batch import flatten_batch
from .gait import ReciprocalGait, smoothstep5
from .inchworm import Inchworm

__all__ = ["zero_re_velocity", "zero_re_net_displacement"]


@njit(cache=True)
def _zero_re_many(kind, dp, mu1, mu2, m1, m2, rdot):
    out = np.empty(rdot.size)
    for i in range(rdot.size):
        total = m1[i] + m2[i]
        out[i] = _kernels.zero_re_root(kind, dp[i], mu1[i], mu2[i], m2[i] / total, m1[i] / total,
                                  rdot[i], 0.0)[0]
    return out


def zero_re_velocity(model: Inchworm, shape_rate):
    """COM velocity v = A(r, r') in m/s at zero Reynolds number, for shape rate r' in m/s.

    ``shape_rate`` broadcasts against the model's parameters.
    """
    shape, dp, flat = flatten_batch(model, None, shape_rate)
    m1, mass_ratio, mu1, drag_ratio, _, _, _, rdot = flat
    return _zero_re_many(model.drag.kind, dp, mu1, drag_ratio * mu1, m1, mass_ratio * m1,
                         rdot).reshape(shape)


def zero_re_net_displacement(model: Inchworm, gait: ReciprocalGait, *, rtol=1e-13,
                             max_panels=1024):
    """Net COM displacement per cycle (m) of the zero-Re swimmer, int_0^T A(r'(t)) dt.

    Each stroke is integrated in its own stroke variable u (t = t_e u on expansion), where the
    integrand A(A_r s'(u) / t_e) t_e is smooth, by composite 32-point Gauss-Legendre
    quadrature; the number of panels doubles until two successive results agree to ``rtol``
    (relative to the stroke's own displacement scale). Parameters broadcast to a batch.
    """
    shape, _, _ = flatten_batch(model, gait)
    # A trailing axis on every parameter broadcasts the model over the quadrature nodes.
    batched = model.map_parameters(lambda value: np.broadcast_to(value, shape)[..., None])
    t_e = np.broadcast_to(gait.expansion_time, shape)[..., None]
    t_c = np.broadcast_to(gait.contraction_time, shape)[..., None]
    amp = np.broadcast_to(gait.amplitude, shape)[..., None]
    scale = np.broadcast_to(gait.amplitude, shape)
    previous = None
    panels = 4
    while True:
        u, weights = _composite_gauss_legendre(panels)
        _, ds, _ = smoothstep5(u)
        expansion = zero_re_velocity(batched, amp * ds / t_e) * t_e
        contraction = zero_re_velocity(batched, -amp * ds / t_c) * t_c
        net = np.sum((expansion + contraction) * weights, axis=-1)
        if previous is not None and np.all(np.abs(net - previous) <= rtol * scale):
            return net
        if panels >= max_panels:
            raise RuntimeError("zero_re_net_displacement: quadrature did not converge")
        previous, panels = net, 2 * panels


def _composite_gauss_legendre(panels, nodes=32):
    base_nodes, base_weights = np.polynomial.legendre.leggauss(nodes)
    edges = np.linspace(0.0, 1.0, panels + 1)
    half = 0.5 * np.diff(edges)
    u = (edges[:-1, None] + half[:, None] * (base_nodes[None, :] + 1.0)).ravel()
    return u, (half[:, None] * base_weights[None, :]).ravel()
