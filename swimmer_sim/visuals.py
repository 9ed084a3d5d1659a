"""The fleet drawn for a 3-D viewer: every swimmer's two bodies as spheres (ROS-free).

These machines have no TF, so the drawing lives in one frame, ``world``: swimmer ``i`` of the
fleet file swims along x in its own lane ``y = i * lane_spacing`` (z = 0). Its bodies are where
the model puts them (the paper's convention, r = x1 - x2):

    x1 = x + (m2/M) r,    x2 = x - (m1/M) r       (Inchworm.body_positions)

from the COM position x and the shape r of the same state sample. At rest (r = 0) both spheres
share the COM; at full stroke they are ``amplitude`` apart.

Styles: swimmer ``i`` has the colour ``PALETTE[i % 10]`` (matplotlib's tab10, the same ``Ci``
colours as the fleet figure's curves), body 2 (the heavy one) in that colour, body 1 (light)
in a paler tint of it. Diameters grow with the cube root of the body's mass (equal densities):
the lightest body of the fleet is ``0.2 * lane_spacing`` across, and if the heaviest would be
wider than ``0.9 * lane_spacing`` every sphere shrinks by the same factor, so lanes never
overlap. Identifiers are stable: namespace = swimmer name, id 1 = body 1, id 2 = body 2.

:class:`FleetDrawing` holds the geometry and styles, :class:`WallRate` decides when a drawing is
due (the node publishes at a bounded rate of wall time). The ROS message is built from these in
:mod:`swimmer_sim.nodes.fleet_markers`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["WORLD_FRAME", "PALETTE", "BodyStyle", "FleetDrawing", "fleet_drawing", "WallRate"]

#: The one frame of the drawing.
WORLD_FRAME = "world"

#: matplotlib's tab10 (C0 ... C9), RGB in [0, 1].
PALETTE: tuple[tuple[float, float, float], ...] = tuple(
    tuple(int(h[i:i + 2], 16) / 255.0 for i in (0, 2, 4)) for h in (
        "1f77b4", "ff7f0e", "2ca02c", "d62728", "9467bd",
        "8c564b", "e377c2", "7f7f7f", "bcbd22", "17becf"))

_LIGHT_BODY_TINT = 0.45       # body 1: this fraction of the way from the colour to white
_BASE_DIAMETER = 0.2          # lightest body, in lane spacings
_MAX_DIAMETER = 0.9           # heaviest body at most, in lane spacings


@dataclass(frozen=True)
class BodyStyle:
    """How one body is drawn: marker namespace and id, lane, sphere diameter (m), RGBA."""

    namespace: str
    id: int
    lane_y: float
    diameter: float
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class FleetDrawing:
    """Geometry and styles of a fleet's drawing.

    ``names``: the swimmers in fleet-file order; ``levers``: (m2/M, m1/M) per swimmer;
    ``bodies``: (body 1 style, body 2 style) per swimmer.
    """

    names: tuple[str, ...]
    levers: tuple[tuple[float, float], ...]
    bodies: tuple[tuple[BodyStyle, BodyStyle], ...]
    lane_spacing: float
    frame_id: str = WORLD_FRAME

    def body_positions(self, positions: Sequence[float], shapes: Sequence[float]) -> np.ndarray:
        """x1, x2 (m) of every swimmer, shape (N, 2), from the COM positions and shapes of one
        state sample (one value per swimmer, fleet order)."""
        x = np.asarray(positions, dtype=float)
        r = np.asarray(shapes, dtype=float)
        if x.shape != (len(self.names),) or r.shape != x.shape:
            raise ValueError(f"need one position and one shape per swimmer ({len(self.names)}), "
                             f"got {x.shape} and {r.shape}")
        lever1 = np.array([a for a, _ in self.levers])
        lever2 = np.array([b for _, b in self.levers])
        # the same arithmetic as Inchworm.body_positions, swimmer by swimmer
        return np.stack([x + lever1 * r, x - lever2 * r], axis=1)


def fleet_drawing(swimmers, lane_spacing: float = 0.5) -> FleetDrawing:
    """The :class:`FleetDrawing` of ``swimmers``: a :class:`~swimmer_sim.fleet.Fleet`, or a
    sequence of ``(name, SwimmerConfig)`` pairs."""
    lane_spacing = float(lane_spacing)
    if not (np.isfinite(lane_spacing) and lane_spacing > 0):
        raise ValueError(f"lane_spacing must be a finite number > 0, got {lane_spacing!r}")
    pairs = ([(s.name, s.config) for s in swimmers.swimmers] if hasattr(swimmers, "swimmers")
             else [(name, config) for name, config in swimmers])
    if not pairs:
        raise ValueError("a fleet drawing needs at least one swimmer")
    models = [config.model() for _, config in pairs]
    masses = np.array([(m.m1, m.m2) for m in models], dtype=float)
    diameters = _BASE_DIAMETER * lane_spacing * np.cbrt(masses / masses.min())
    widest = diameters.max()
    if widest > _MAX_DIAMETER * lane_spacing:
        diameters *= _MAX_DIAMETER * lane_spacing / widest
    bodies = []
    for i, (name, _) in enumerate(pairs):
        colour = np.array(PALETTE[i % len(PALETTE)])
        pale = colour + _LIGHT_BODY_TINT * (1.0 - colour)
        lane = i * lane_spacing
        bodies.append(tuple(
            BodyStyle(namespace=name, id=k + 1, lane_y=lane, diameter=float(diameters[i, k]),
                      rgba=(*(float(c) for c in rgb), 1.0))
            for k, rgb in enumerate((pale, colour))))
    return FleetDrawing(names=tuple(n for n, _ in pairs),
                        levers=tuple((float(m.lever1), float(m.lever2)) for m in models),
                        bodies=tuple(bodies), lane_spacing=lane_spacing)


class WallRate:
    """At most ``rate`` events per second of ``clock`` (wall time; 0 = never).

    :meth:`due` is True on the first call and then whenever at least ``1 / rate`` s have
    passed since the last True.
    """

    def __init__(self, rate: float, clock: Callable[[], float] = time.monotonic):
        self.clock = clock
        self.rate = float(rate)
        self._last: float | None = None

    @property
    def rate(self) -> float:
        return self._rate

    @rate.setter
    def rate(self, value: float):
        value = float(value)
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"rate must be a finite number >= 0, got {value!r}")
        self._rate = value

    def due(self) -> bool:
        if self._rate <= 0:
            return False
        now = self.clock()
        if self._last is None or now - self._last >= 1.0 / self._rate:
            self._last = now
            return True
        return False
