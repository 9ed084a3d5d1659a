"""swimmer_sim: a reciprocal inchworm microswimmer in non-Newtonian fluids, for ROS 2 Jazzy."""

__version__ = "0.1.0"
