"""Pure numerics of the inchworm swimmer: drag laws, gait, dynamics, periodic orbits, sweeps.

Nothing here imports ROS or does I/O. Equation names refer to the paper
``linear_motility_maps.tex`` (Zhou and Revzen).
"""

from .drag import (
    BIOFLUID_PRESETS,
    FLUID_NAMES,
    CarreauYasuda,
    DragLaw,
    Linear,
    PowerLaw,
    make_drag,
    preset,
)
from .gait import ReciprocalGait
from .inchworm import Inchworm
from .integrator import (
    Segment,
    SegmentSolution,
    cycle_segment,
    hermite_interpolate,
    hold_segment,
    integrate_segment,
)
from .motility import zero_re_net_displacement, zero_re_velocity
from .reynolds import effective_reynolds
from .steady import STATUS_OK, PeriodicOrbit, integrate_cycles, periodic_orbit

__all__ = [
    "BIOFLUID_PRESETS", "FLUID_NAMES", "CarreauYasuda", "DragLaw", "Linear", "PowerLaw",
    "make_drag", "preset", "ReciprocalGait", "Inchworm", "Segment", "SegmentSolution",
    "integrate_segment", "hermite_interpolate", "zero_re_net_displacement", "zero_re_velocity",
    "effective_reynolds", "PeriodicOrbit", "cycle_segment", "hold_segment", "integrate_cycles",
    "periodic_orbit", "STATUS_OK",
]
