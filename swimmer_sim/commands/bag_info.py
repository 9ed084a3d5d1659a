"""``swimmer-sim bag-info BAG``: files, size, duration, topics, types and counts of a bag.

The layout follows ``ros2 bag info``. BAG is a bag directory or a ``.mcap`` file. A file
without its summary (a recorder killed with SIGKILL) is read as far as it is intact and the
output says so; ``swimmer-sim bag-repair`` makes it complete. ``Lost messages`` is the
recorder's count of messages it was told it lost (custom_data ``<topic>.lost``, shown there
instead of under ``Custom data``), when the bag has counts.
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

from ..recording.metadata import LOST_SUFFIX, lost_counts
from ..recording.reader import open_bag

NAME = "bag-info"
HELP = "topics, types, message counts and duration of a bag (like ros2 bag info)"


def add_arguments(parser):
    parser.add_argument("bag", metavar="BAG", help="bag directory or .mcap file")


def format_size(size: int) -> str:
    """rosbag2's size format: B, KiB, MiB, GiB with one decimal."""
    units = ["B", "KiB", "MiB", "GiB", "TiB"]
    value = float(size)
    for unit in units:
        if value < 1024 or unit == units[-1]:
            return f"{int(value)} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    raise AssertionError("unreachable")


def format_duration(ns: int) -> str:
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}s"


def format_time(ns: int) -> str:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    stamp = _dt.datetime.fromtimestamp(sec).strftime("%b %e %Y %H:%M:%S")
    return f"{stamp}.{nsec:09d} ({sec}.{nsec:09d})"


def format_lost(counts: dict[str, int]) -> str:
    """``N`` (the sum), then the topics that lost any: ``3 (/a: 1, /b: 2)``."""
    lossy = ", ".join(f"{topic}: {n}" for topic, n in counts.items() if n)
    total = sum(counts.values())
    return f"{total} ({lossy})" if lossy else f"{total}"


def info_text(path) -> str:
    """The bag-info report of a bag as text."""
    with open_bag(path) as bag:
        meta = bag.metadata
        lines = []
        label = "Files:"
        for f in bag.files:
            lines.append(f"{label:<19}{f.path.name}")
            label = ""
        lines += [
            f"{'Bag size:':<19}{format_size(bag.size)}",
            f"{'Storage id:':<19}{meta.storage_identifier}",
            f"{'ROS Distro:':<19}{meta.ros_distro or 'unknown'}",
            f"{'Duration:':<19}{format_duration(meta.duration_ns)}",
            f"{'Start:':<19}{format_time(meta.starting_time_ns)}",
            f"{'End:':<19}{format_time(meta.end_time_ns)}",
            f"{'Messages:':<19}{meta.message_count}",
        ]
        label = "Topic information:"
        if not meta.topics:
            lines.append(label)
        for topic in meta.topics:
            lines.append(f"{label:<19}Topic: {topic.name} | Type: {topic.type} | "
                         f"Count: {topic.message_count} | "
                         f"Serialization Format: {topic.serialization_format}")
            label = ""
        lines.append(f"{'Service:':<19}0")
        lines.append("Service information: ")
        if not bag.complete:
            broken = [f"{f.path.name}: {f.error}" for f in bag.files if not f.complete]
            lines.append(f"{'Status:':<19}INCOMPLETE ({'; '.join(broken)}); "
                         f"read {format_size(bag.salvaged_bytes)} intact, "
                         f"{format_size(bag.lost_bytes)} unreadable at the end. "
                         f"Run: swimmer-sim bag-repair {Path(path)}")
        lost = lost_counts(meta.custom_data)
        if lost:
            lines.append(f"{'Lost messages:':<19}{format_lost(lost)}")
        custom = {k: v for k, v in meta.custom_data.items()
                  if not (k.endswith(LOST_SUFFIX) and k[:-len(LOST_SUFFIX)] in lost)}
        if custom:
            lines.append(f"{'Custom data:':<19}" + ", ".join(
                f"{k}={v}" for k, v in sorted(custom.items())))
    return "\n".join(lines)


def run(args) -> int:
    path = Path(args.bag)
    if not path.exists():
        raise ValueError(f"argument BAG: no such file or directory: {path}")
    try:
        text = info_text(path)
    except (FileNotFoundError, OSError) as exc:
        raise ValueError(f"argument BAG: {exc}") from None
    print()
    print(text)
    return 0


__all__ = ["NAME", "HELP", "add_arguments", "run", "info_text", "format_lost"]
