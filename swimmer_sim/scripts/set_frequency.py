"""Command the swimmer's drive frequency, and optionally watch the cycles that follow.

    python -m swimmer_sim.scripts.set_frequency 1.5               # 1.5 Hz (backward in synovial)
    python -m swimmer_sim.scripts.set_frequency 0.25 --cycles 3   # then print 3 cycle reports
    python -m swimmer_sim.scripts.set_frequency 0                 # finish the cycle, then hold
    python -m swimmer_sim.scripts.set_frequency 1.0 --namespace /swimmer1

It publishes one std_msgs/Float64 on ``drive_frequency`` (reliable), after waiting (bounded by
``--timeout``) for sim_node to subscribe, and waits until it is acknowledged. sim_node applies
a new frequency at the next cycle boundary (at once from a hold); it refuses NaN, negative
values and values above its ``max_frequency`` with a warning in its log. With ``--cycles N`` it
then prints the next N ``cycle`` messages (start time, period, net displacement, COM velocity
at the cycle's end).

The same with the ROS 2 command line::

    ros2 topic pub --once /drive_frequency std_msgs/msg/Float64 "{data: 1.5}"
    ros2 topic echo /cycle          # vector.x: net displacement (m), y: period (s), z: speed
"""

from __future__ import annotations

import argparse
import math
import sys

from ._common import (
    ScriptNode,
    add_common_arguments,
    command_qos,
    run_main,
    state_qos,
    topic,
)

__all__ = ["main", "set_frequency"]


def set_frequency(script: ScriptNode, frequency: float, namespace: str = "",
                  timeout: float = 10.0) -> bool:
    """Publish one drive-frequency command; False if no subscriber appeared in time."""
    from std_msgs.msg import Float64

    pub = script.create_publisher(Float64, topic(namespace, "drive_frequency"), command_qos())
    try:
        if not script.wait_for_subscribers(pub, timeout):
            return False
        script.publish_reliably(pub, Float64(data=float(frequency)))
        return True
    finally:
        script.node.destroy_publisher(pub)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m swimmer_sim.scripts.set_frequency",
        description=__doc__.splitlines()[0])
    parser.add_argument("frequency", type=float, help="drive frequency in Hz (0 = stop)")
    parser.add_argument("--cycles", type=int, default=0, metavar="N",
                        help="then print the next N cycle messages (default 0)")
    add_common_arguments(parser)
    args = parser.parse_args(argv)
    if not math.isfinite(args.frequency) or args.frequency < 0:
        # sim_node would refuse it too; say so here rather than sending it.
        parser.error(f"argument frequency: must be a finite number >= 0, got {args.frequency}")
    return run_main(lambda: _run(args))


def _run(args) -> int:
    from geometry_msgs.msg import Vector3Stamped

    with ScriptNode("set_frequency") as script:
        cycles = []
        if args.cycles > 0:
            script.node.create_subscription(Vector3Stamped, topic(args.namespace, "cycle"),
                                            cycles.append, state_qos())
        if not set_frequency(script, args.frequency, args.namespace, args.timeout):
            print(f"set_frequency: no subscriber on {topic(args.namespace, 'drive_frequency')} "
                  f"after {args.timeout:g} s (is sim_node running, in this ROS_DOMAIN_ID?)",
                  file=sys.stderr)
            return 1
        print(f"sent drive_frequency {args.frequency:g} Hz")
        if args.cycles > 0:
            print(f"{'start [s]':>12} {'period [s]':>11} {'net [m]':>13} {'v end [m/s]':>13}")
            shown = 0
            while shown < args.cycles:
                if not script.spin_until(lambda n=shown: len(cycles) > n, args.timeout):
                    print(f"set_frequency: no cycle message within {args.timeout:g} s",
                          file=sys.stderr)
                    return 1
                c = cycles[shown]
                start = c.header.stamp.sec + 1e-9 * c.header.stamp.nanosec
                print(f"{start:12.3f} {c.vector.y:11.4f} {c.vector.x:+13.6f} "
                      f"{c.vector.z:+13.6f}")
                shown += 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
