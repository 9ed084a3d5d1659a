"""A recorded swimmer run as numpy arrays: frequency commands, COM trajectory, per-cycle table.

All functions take a :class:`~swimmer_sim.recording.reader.Bag` (or a path) and the swimmer's
namespace (None: the topic ``/name`` if recorded, else the one recorded topic ending in
``/name``), and return structured arrays of float64 fields, times in seconds:

- :func:`frequency_timeline` -> fields ``t``, ``frequency``: one row per ``drive_frequency``
  command (Hz), ``t`` = its log time mapped to simulation time (see :func:`sim_time`).
- :func:`com_trajectory` -> fields ``t``, ``x``, ``v``: ``odom`` COM position (m) and velocity
  (m/s) at ``header.stamp``.
- :func:`cycle_table` -> fields ``start``, ``frequency``, ``period``, ``displacement``,
  ``mean_speed``, ``end_velocity``: one row per completed cycle from ``cycle``
  (geometry_msgs/Vector3Stamped: stamp = cycle start, x = net displacement, y = period,
  z = COM velocity at the cycle's end); ``frequency = 1 / period``,
  ``mean_speed = displacement / period``.

Missing topics give empty arrays. ``numpy.lib.recfunctions.structured_to_unstructured`` turns a
table into a plain 2-D array. No rclpy import here.
"""

from __future__ import annotations

import numpy as np

from .reader import Bag, open_bag, resolve_topic

__all__ = [
    "FREQUENCY_DTYPE", "TRAJECTORY_DTYPE", "CYCLE_DTYPE",
    "clock_map", "sim_time", "frequency_timeline", "com_trajectory", "cycle_table",
]

FREQUENCY_DTYPE = np.dtype([("t", "f8"), ("frequency", "f8")])
TRAJECTORY_DTYPE = np.dtype([("t", "f8"), ("x", "f8"), ("v", "f8")])
CYCLE_DTYPE = np.dtype([("start", "f8"), ("frequency", "f8"), ("period", "f8"),
                        ("displacement", "f8"), ("mean_speed", "f8"), ("end_velocity", "f8")])


def _bag(bag) -> tuple[Bag, bool]:
    if isinstance(bag, Bag):
        return bag, False
    return open_bag(bag), True


def _stamp(stamp) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def clock_map(bag, namespace: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(log_time, clock)`` in s for every recorded ``/clock`` message (empty if none)."""
    bag, owned = _bag(bag)
    try:
        topic = resolve_topic(bag, "/clock") or resolve_topic(bag, "clock", namespace)
        if topic is None:
            return np.empty(0), np.empty(0)
        rows = [(m.log_time_ns * 1e-9, _stamp(m.message.clock)) for m in bag.messages(topic)]
    finally:
        if owned:
            bag.close()
    if not rows:
        return np.empty(0), np.empty(0)
    arr = np.asarray(rows, dtype=float)
    return arr[:, 0], arr[:, 1]


def sim_time(bag, log_times_s, namespace: str | None = None) -> np.ndarray:
    """Map log times (s) to simulation time through the recorded ``/clock``.

    Between two ``/clock`` messages the clock is interpolated linearly; before the first and
    after the last it is held. Without ``/clock`` the log times are returned unchanged (the bag
    was then stamped by a recorder whose clock is the only one available).
    """
    log_times_s = np.asarray(log_times_s, dtype=float)
    log, clock = clock_map(bag, namespace)
    if log.size == 0:
        return log_times_s
    order = np.argsort(log, kind="stable")
    log, clock = log[order], clock[order]
    # Keep the last clock value per log time so that interp sees increasing abscissae.
    keep = np.r_[log[1:] != log[:-1], True]
    return np.interp(log_times_s, log[keep], clock[keep])


def frequency_timeline(bag, namespace: str | None = None) -> np.ndarray:
    """Drive-frequency commands: fields ``t`` (s, simulation time) and ``frequency`` (Hz)."""
    bag, owned = _bag(bag)
    try:
        topic = resolve_topic(bag, "drive_frequency", namespace)
        if topic is None:
            return np.empty(0, dtype=FREQUENCY_DTYPE)
        rows = [(m.log_time_ns * 1e-9, float(m.message.data)) for m in bag.messages(topic)]
        out = np.array(rows, dtype=FREQUENCY_DTYPE) if rows else np.empty(0, FREQUENCY_DTYPE)
        if out.size:
            out["t"] = sim_time(bag, out["t"], namespace)
        return out
    finally:
        if owned:
            bag.close()


def com_trajectory(bag, namespace: str | None = None) -> np.ndarray:
    """COM trajectory from ``odom``: fields ``t`` (stamp, s), ``x`` (m), ``v`` (m/s)."""
    bag, owned = _bag(bag)
    try:
        topic = resolve_topic(bag, "odom", namespace)
        if topic is None:
            return np.empty(0, dtype=TRAJECTORY_DTYPE)
        rows = [(_stamp(m.message.header.stamp), float(m.message.pose.pose.position.x),
                 float(m.message.twist.twist.linear.x)) for m in bag.messages(topic)]
    finally:
        if owned:
            bag.close()
    out = np.array(rows, dtype=TRAJECTORY_DTYPE) if rows else np.empty(0, TRAJECTORY_DTYPE)
    return out[np.argsort(out["t"], kind="stable")]


def cycle_table(bag, namespace: str | None = None) -> np.ndarray:
    """Completed cycles from ``cycle``: ``start``, ``frequency``, ``period``, ``displacement``,
    ``mean_speed``, ``end_velocity`` (s, Hz, s, m, m/s, m/s), sorted by start."""
    bag, owned = _bag(bag)
    try:
        topic = resolve_topic(bag, "cycle", namespace)
        if topic is None:
            return np.empty(0, dtype=CYCLE_DTYPE)
        rows = []
        for m in bag.messages(topic):
            vec = m.message.vector
            period, displacement = float(vec.y), float(vec.x)
            ok = period > 0
            rows.append((_stamp(m.message.header.stamp),
                         1.0 / period if ok else float("nan"), period, displacement,
                         displacement / period if ok else float("nan"), float(vec.z)))
    finally:
        if owned:
            bag.close()
    out = np.array(rows, dtype=CYCLE_DTYPE) if rows else np.empty(0, CYCLE_DTYPE)
    return out[np.argsort(out["start"], kind="stable")]
