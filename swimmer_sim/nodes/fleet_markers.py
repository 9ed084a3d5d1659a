"""fleet_sim_node's ``fleet_markers``: the fleet as a visualization_msgs/MarkerArray.

For each swimmer two SPHERE markers (namespace = the swimmer's name, id 1 = body 1, id 2 =
body 2) in frame ``world`` (there is no TF here), its lane along y; positions, sizes and
colours from :mod:`swimmer_sim.visuals`. Every MarkerArray draws one published state sample:
``header.stamp`` of each marker is that sample's stamp (simulation time), the same as the
swimmers' ``odom`` and ``joint_states`` at that instant, so a bag can be checked against the
physics sample by sample. Markers have no lifetime (each new array replaces the last) and
``action`` ADD.

Rate: at most ``marker_rate`` arrays per second of *wall* time (the latest sample of a batch
when one is due). Wall time, not simulation time: what the markers cost (building,
serialising, recording, drawing) is paid per wall second, and a viewer plays a bag by its log
time, which is wall time too; a rate in simulation time would grow with the real-time factor
(at 40x, 10 Hz of simulation time is 400 arrays per wall second). Which samples get drawn
therefore depends on the machine's timing; each array still draws one sample exactly.
"""

from __future__ import annotations

import time

from ..config import ParamSpec
from ..visuals import FleetDrawing, WallRate, fleet_drawing

__all__ = ["MARKER_PARAMETERS", "MARKER_TOPIC", "FleetMarkers", "marker_array"]

NS_PER_S = 1_000_000_000
#: The topic (relative: in fleet_sim_node's namespace).
MARKER_TOPIC = "fleet_markers"

#: fleet_sim_node's marker parameters (both may change at run time).
MARKER_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("marker_rate", 10.0, "fleet_markers (visualization_msgs/MarkerArray) "
              "publications per second of wall time, each drawing the latest state sample; "
              "0 = none", unit="Hz", range=(0.0, 1000.0)),
    ParamSpec("lane_spacing", 0.5, "Distance along y between the swimmers' lanes in the "
              "world frame of fleet_markers (swimmer i at y = i * lane_spacing); sphere sizes "
              "scale with it", unit="m", range=(1e-3, 1e3), positive=True),
)


def marker_array(drawing: FleetDrawing, stamp_ns: int, positions, shapes, msg=None):
    """The MarkerArray of ``drawing`` for one state sample (COM positions and shapes, one per
    swimmer) at ``stamp_ns`` (simulation time, ns). ``msg``: an array built by this function
    before for the same drawing, updated in place (positions and stamps only)."""
    from visualization_msgs.msg import Marker, MarkerArray

    bodies = drawing.body_positions(positions, shapes)
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    if msg is None:
        msg = MarkerArray()
        for styles in drawing.bodies:
            for style in styles:
                marker = Marker()
                marker.header.frame_id = drawing.frame_id
                marker.ns = style.namespace
                marker.id = style.id
                marker.type = Marker.SPHERE
                marker.action = Marker.ADD
                marker.pose.position.y = style.lane_y
                marker.pose.orientation.w = 1.0
                marker.scale.x = marker.scale.y = marker.scale.z = style.diameter
                marker.color.r, marker.color.g, marker.color.b, marker.color.a = style.rgba
                msg.markers.append(marker)
    for k, marker in enumerate(msg.markers):
        marker.header.stamp.sec, marker.header.stamp.nanosec = sec, nanosec
        marker.pose.position.x = float(bodies[k // 2, k % 2])
    return msg


class FleetMarkers:
    """Publishes ``fleet_markers`` for a fleet on ``node`` (reliable, depth 10).

    Feed it every batch of state samples (:meth:`on_states`); it publishes the latest sample of
    a batch when :class:`~swimmer_sim.visuals.WallRate` says one is due. ``clock``: wall clock
    (s), for tests.
    """

    def __init__(self, node, fleet, *, rate: float = 10.0, lane_spacing: float = 0.5,
                 topic: str = MARKER_TOPIC, clock=time.monotonic):
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from visualization_msgs.msg import MarkerArray

        self.fleet = fleet
        self.drawing = fleet_drawing(fleet, lane_spacing)
        self.limiter = WallRate(rate, clock)
        self.publisher = node.create_publisher(
            MarkerArray, topic, QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                                           reliability=ReliabilityPolicy.RELIABLE))
        self._msg = None
        self.published = 0

    @property
    def rate(self) -> float:
        return self.limiter.rate

    @rate.setter
    def rate(self, value: float):
        self.limiter.rate = value

    @property
    def lane_spacing(self) -> float:
        return self.drawing.lane_spacing

    @lane_spacing.setter
    def lane_spacing(self, value: float):
        self.drawing = fleet_drawing(self.fleet, value)
        self._msg = None

    def on_states(self, times, samples) -> bool:
        """A batch of state samples (``times`` s; one StateSamples per swimmer): publish its
        last sample if one is due. True if published."""
        if len(times) == 0 or not self.limiter.due():
            return False
        self.publish(round(float(times[-1]) * NS_PER_S), [s.position[-1] for s in samples],
                     [s.shape[-1] for s in samples])
        return True

    def publish(self, stamp_ns: int, positions, shapes):
        self._msg = marker_array(self.drawing, stamp_ns, positions, shapes, self._msg)
        self.publisher.publish(self._msg)
        self.published += 1
