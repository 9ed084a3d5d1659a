"""Steering of the inchworm by its drive frequency alone: decision logic, free of ROS.

:mod:`.planner` turns a direction map (net displacement per cycle over drive frequency) and the
cycle summaries the swimmer reports into frequency commands; ``steer_node`` wraps it.
"""

from .planner import (
    MODES,
    FrequencyTable,
    LogEvent,
    PlannerSettings,
    PlannerStatus,
    SteeringPlanner,
)

__all__ = ["MODES", "FrequencyTable", "LogEvent", "PlannerSettings", "PlannerStatus",
           "SteeringPlanner"]
