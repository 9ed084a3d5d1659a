"""Steering swimmers by their drive frequency alone: decision logic, free of ROS.

One frequency drives every swimmer of a fleet (N = 1: one swimmer), and each swimmer's net
displacement per cycle d_i(f) depends on it; these modules turn the swimmers' direction maps
and the cycle summaries they report into frequency commands. One idea per module:

* :mod:`.settings` - every tuning number, named and documented (:class:`PlannerSettings`,
  :class:`MapSettings`, :class:`ControllabilitySettings`).
* :mod:`.tables` - a swimmer's step table over frequency (:class:`FrequencyTable`), the glide
  after a stop (:class:`CoastFunction`) and the per-cycle model of N swimmers
  (:class:`CycleModel`).
* :mod:`.maps` - the direction maps and tables of N swimmers from periodic orbits, batched
  (:func:`build_fleet_maps`, :func:`build_direction_map`).
* :mod:`.learning` - what measured cycles teach (:class:`Measurements`, :func:`believe`).
* :mod:`.controllability` - margin, sign patterns, unreachable direction, cone membership
  (``swimmer-sim fleet-check``).
* :mod:`.policy` - choosing the next frequency for the fleet's remaining vector, probing and
  scouting when the model is wrong.
* :mod:`.planner` - the event-driven :class:`FleetPlanner` (set_goals / on_odom / on_cycle ->
  commands, status) of ``fleet_steer_node`` and, with one swimmer, ``steer_node``.
* :mod:`.liveness` - is the simulation still sending state, did it restart
  (:class:`StateLiveness`).
"""

from .controllability import Controllability, analyse, check_goal
from .liveness import StateLiveness
from .maps import FleetMaps, build_direction_map, build_fleet_maps
from .planner import MODES, FleetPlanner, LogEvent, PlannerStatus, SwimmerStatus
from .settings import ControllabilitySettings, MapSettings, PlannerSettings
from .tables import CoastFunction, CycleModel, FrequencyTable

__all__ = ["MODES", "CoastFunction", "Controllability", "ControllabilitySettings",
           "CycleModel", "FleetMaps", "FleetPlanner", "FrequencyTable", "LogEvent",
           "MapSettings", "PlannerSettings", "PlannerStatus", "StateLiveness", "SwimmerStatus",
           "analyse", "build_direction_map", "build_fleet_maps", "check_goal"]
