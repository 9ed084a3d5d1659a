"""A command flood for test_flood.py: ``python flood_publisher.py NAMESPACE SECONDS RATE``.

Publishes std_msgs/Float64 on ``drive_frequency`` (0.0, the frequency in force: valid and
repeated) and on ``goal`` (alternately 0.0, valid and repeated, and inf, refused), RATE messages
per second on each (paced in blocks; reliable, keep-last 10), for SECONDS once both topics have
two matched subscriptions (the simulation or steering node and the recorder; at most 30 s of
waiting). Prints one JSON line: the counts published, the start and end (time.monotonic, the
system-wide monotonic clock, s) and the rate reached per topic (Hz).
"""

from __future__ import annotations

import json
import math
import sys
import time


def main(namespace: str, seconds: float, rate: float) -> int:
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    rclpy.init()
    node = rclpy.create_node("flood_publisher", namespace=namespace)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    frequency_pub = node.create_publisher(Float64, "drive_frequency", qos)
    goal_pub = node.create_publisher(Float64, "goal", qos)
    deadline = time.monotonic() + 30.0
    while (frequency_pub.get_subscription_count() < 2 or goal_pub.get_subscription_count() < 2):
        if time.monotonic() > deadline:
            print(json.dumps({"error": "subscriptions not matched"}), flush=True)
            return 1
        time.sleep(0.01)
    frequency, valid, refused = Float64(data=0.0), Float64(data=0.0), Float64(data=math.inf)
    block = 50                      # messages per topic between looks at the clock
    sent = 0
    start = time.monotonic()
    end = start + seconds
    while True:
        for k in range(block):
            frequency_pub.publish(frequency)
            goal_pub.publish(refused if k % 2 else valid)
        sent += block
        now = time.monotonic()
        if now >= end:
            break
        ahead = start + sent / rate - now
        if ahead > 0:
            time.sleep(ahead)
    stop = time.monotonic()
    print(json.dumps({"sent_per_topic": sent, "start": start, "end": stop,
                      "rate_per_topic": sent / (stop - start)}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], float(sys.argv[2]), float(sys.argv[3])))
