"""The fleet's markers (issue 14, item 7): the drawing ROS-free (bodies where the physics puts
them, lanes, stable ids, styles, the wall-clock rate), the MarkerArray field by field, and
fleet_sim_node publishing it in process. The recorded markers against the recorded states are
checked on the fleet demo's bag (test_fleet_demo.py)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import wait_for

from swimmer_sim import supervisor as sv
from swimmer_sim.fleet import load_fleet
from swimmer_sim.visuals import PALETTE, WORLD_FRAME, WallRate, fleet_drawing


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


@pytest.fixture(scope="module")
def trio():
    return load_fleet(sv.fleet_file("trio"))


def test_bodies_where_the_physics_puts_them(trio):
    drawing = fleet_drawing(trio)
    rng = np.random.default_rng(3)
    x, r = rng.normal(size=3), rng.uniform(0, 1, size=3)
    bodies = drawing.body_positions(x, r)
    assert bodies.shape == (3, 2)
    for i, s in enumerate(trio.swimmers):
        x1, x2 = s.config.model().body_positions(x[i], r[i])
        assert bodies[i].tolist() == [x1, x2]             # the same arithmetic, exactly
    # r = x1 - x2, and the mass-weighted mean is the COM
    model = trio.swimmers[0].config.model()
    assert bodies[0, 0] - bodies[0, 1] == pytest.approx(r[0], rel=1e-14)
    com = (model.m1 * bodies[0, 0] + model.m2 * bodies[0, 1]) / model.total_mass
    assert com == pytest.approx(x[0], abs=1e-14)
    with pytest.raises(ValueError, match="one position and one shape per swimmer"):
        drawing.body_positions([0.0, 0.0], [0.0, 0.0])


def test_lanes_ids_and_styles(trio):
    drawing = fleet_drawing(trio, lane_spacing=0.8)
    assert drawing.frame_id == WORLD_FRAME == "world" and drawing.names == ("s1", "s2", "s3")
    keys = [(b.namespace, b.id) for pair in drawing.bodies for b in pair]
    assert keys == [(n, k) for n in ("s1", "s2", "s3") for k in (1, 2)]
    for i, (light, heavy) in enumerate(drawing.bodies):
        assert light.lane_y == heavy.lane_y == pytest.approx(0.8 * i)
        assert heavy.rgba[:3] == pytest.approx(PALETTE[i]) and heavy.rgba[3] == 1.0
        assert all(p >= c for p, c in zip(light.rgba[:3], heavy.rgba[:3], strict=True))
        # equal densities: diameter ~ mass^(1/3); the lightest body is 0.2 lane spacings
        assert light.diameter == pytest.approx(0.16)
        assert heavy.diameter / light.diameter == pytest.approx(10 ** (1 / 3))
    assert len({pair[1].rgba for pair in drawing.bodies}) == 3


def test_spheres_never_wider_than_a_lane():
    from swimmer_sim.config import swimmer_config

    light, heavy = swimmer_config({"m1": 2.0**-8}), swimmer_config({"m1": 2.0**4})
    drawing = fleet_drawing([("a", light), ("b", heavy)], lane_spacing=0.5)
    diameters = [b.diameter for pair in drawing.bodies for b in pair]
    assert max(diameters) == pytest.approx(0.45)
    assert diameters[1] / diameters[0] == pytest.approx(10 ** (1 / 3))
    with pytest.raises(ValueError, match="lane_spacing"):
        fleet_drawing([("a", light)], lane_spacing=0.0)


def test_wall_rate():
    clock = FakeClock()
    rate = WallRate(10.0, clock)
    assert rate.due() and not rate.due()                  # the first at once, then 0.1 s
    clock.now += 0.099
    assert not rate.due()
    clock.now += 0.002
    assert rate.due() and not rate.due()
    rate.rate = 0.0
    clock.now += 10.0
    assert not rate.due()
    with pytest.raises(ValueError):
        rate.rate = -1.0


def test_marker_array_fields(trio):
    from visualization_msgs.msg import Marker

    from swimmer_sim.nodes.fleet_markers import marker_array

    drawing = fleet_drawing(trio)
    x, r = [0.1, -0.2, 0.3], [0.5, 0.0, 1.0]
    msg = marker_array(drawing, 12_345_678_901, x, r)
    bodies = drawing.body_positions(x, r)
    assert len(msg.markers) == 6
    for k, m in enumerate(msg.markers):
        style = drawing.bodies[k // 2][k % 2]
        assert (m.header.frame_id, m.ns, m.id) == ("world", style.namespace, style.id)
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (12, 345_678_901)
        assert m.type == Marker.SPHERE and m.action == Marker.ADD and not m.frame_locked
        assert (m.lifetime.sec, m.lifetime.nanosec) == (0, 0)
        assert (m.pose.position.x, m.pose.position.y, m.pose.position.z) == (
            bodies[k // 2, k % 2], style.lane_y, 0.0)
        assert m.pose.orientation.w == 1.0
        assert m.scale.x == m.scale.y == m.scale.z == style.diameter
        assert [m.color.r, m.color.g, m.color.b, m.color.a] == pytest.approx(style.rgba)
    again = marker_array(drawing, 2_000_000_000, [0.0] * 3, [0.0] * 3, msg)
    assert again is msg and msg.markers[0].header.stamp.sec == 2
    assert [m.pose.position.x for m in msg.markers] == [0.0] * 6


@pytest.mark.ros
def test_fleet_sim_node_publishes_markers_at_its_wall_rate(rclpy_context):
    """In process: the first batch is drawn at once, later ones when ``marker_rate`` (wall
    time) says so; the array draws the batch's last sample; marker_rate and lane_spacing change
    at run time, bad values are refused."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from visualization_msgs.msg import MarkerArray

    from swimmer_sim.nodes.fleet_sim_node import FleetSimNode

    ns = "/markers_in_process"
    sim = FleetSimNode(context=rclpy_context, autostart=False, namespace=ns, cli_args=[
        "--ros-args", "-p", f"fleet_file:={sv.fleet_file('pair')}", "-p", "publish_rate:=20.0",
        "-p", "drive_frequency:=1.0", "-p", "marker_rate:=5.0"])
    clock = FakeClock()
    sim.markers.limiter.clock = clock
    listener = rclpy.create_node("marker_listener", context=rclpy_context, namespace=ns)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(sim.node)
    executor.add_node(listener)
    got = []
    listener.create_subscription(MarkerArray, "fleet_markers", got.append, 100)

    def spin(t):
        executor.spin_once(timeout_sec=t)

    try:
        assert sim.markers.rate == 5.0 and sim.markers.lane_spacing == 0.5
        wait_for(lambda: sim.markers.publisher.get_subscription_count() == 1, 10.0, spin=spin,
                 message="the listener to match fleet_markers")
        sim.advance_samples(10)            # t = 0 .. 0.45 s: drawn (the first)
        sim.advance_samples(10)            # same wall instant: not drawn
        clock.now += 0.2
        sim.advance_samples(10)            # 0.2 s later: drawn, t = 1.45 s
        wait_for(lambda: len(got) == 2, 10.0, spin=spin, message="two marker arrays")
        assert sim.markers.published == 2
        stamps = [(m.markers[0].header.stamp.sec, m.markers[0].header.stamp.nanosec)
                  for m in got]
        assert stamps == [(0, 450_000_000), (1, 450_000_000)]
        assert [m.ns for m in got[-1].markers] == ["s1", "s1", "s2", "s2"]
        assert [m.pose.position.y for m in got[-1].markers] == [0.0, 0.0, 0.5, 0.5]
        results = sim.node.set_parameters([Parameter("lane_spacing", value=2.0),
                                           Parameter("marker_rate", value=0.0)])
        assert all(r.successful for r in results)
        clock.now += 10.0
        sim.advance_samples(10)
        assert sim.markers.published == 2 and sim.markers.drawing.lane_spacing == 2.0
        for name, value in (("marker_rate", -1.0), ("lane_spacing", 0.0)):
            (result,) = sim.node.set_parameters([Parameter(name, value=value)])
            assert not result.successful and name in result.reason
    finally:
        executor.shutdown(timeout_sec=1.0)
        listener.destroy_node()
        sim.destroy()
