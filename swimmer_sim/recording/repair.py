"""Repair a bag whose recorder was killed: rebuild the MCAP summary and metadata.yaml.

A recorder stopped by SIGKILL (or a power cut, or a full disk: ``BagWriter.abort``) leaves
``<name>_0.mcap`` without its summary section and footer, and no ``metadata.yaml``. The chunks
written before the kill are intact (the recorder flushes a chunk at least every ``flush_period``
s), and :func:`repair_bag`:

1. scans each ``.mcap`` of the bag up to the first incomplete or corrupt record
   (:func:`swimmer_sim.recording.reader.scan_mcap`; chunk CRCs are checked);
2. writes the schemas, channels (with their ``offered_qos_profiles`` and ``topic_type_hash``)
   and every salvaged message, bytes and times unchanged, into a new complete file
   (chunk indexes, statistics, the ``rosbag2`` metadata record) that replaces the original;
   the original is kept beside it as ``<name>_0.mcap.truncated`` unless ``backup=False``;
3. writes ``metadata.yaml`` (keeping ``custom_data`` of an existing one; otherwise the last
   MCAP ``custom_data`` record of the file: the sim_node parameters and the recorder's loss
   counts ``<topic>.lost`` as of its last flush).

A complete file is left untouched; a missing metadata.yaml is still (re)written. From the
command line: ``swimmer-sim bag-repair BAG``. Without repairing, :mod:`.reader` reads the same
messages directly; repairing makes the bag readable by rosbag2, rosbags and Foxglove as well.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from .metadata import METADATA_FILENAME, parse_qos_profiles, read_metadata, write_metadata
from .reader import Bag, scan_mcap
from .writer import CUSTOM_DATA_RECORD, BagWriter

__all__ = ["FileRepair", "RepairReport", "repair_bag", "repair_mcap"]


@dataclass
class FileRepair:
    """What happened to one ``.mcap`` file."""

    path: Path
    was_complete: bool
    messages: int = 0
    salvaged_bytes: int = 0
    lost_bytes: int = 0
    backup: Path | None = None
    error: str = ""


@dataclass
class RepairReport:
    """The outcome of :func:`repair_bag`."""

    bag: Path
    files: list[FileRepair] = field(default_factory=list)
    metadata_written: bool = False

    @property
    def repaired(self) -> bool:
        return any(not f.was_complete for f in self.files)

    @property
    def message_count(self) -> int:
        return sum(f.messages for f in self.files)


def repair_mcap(path, *, backup: bool = True, custom_data: dict[str, str] | None = None,
                ros_distro: str | None = None) -> FileRepair:
    """Rewrite one incomplete ``.mcap`` file into a complete one (a complete one is kept)."""
    path = Path(path)
    scan = scan_mcap(path)
    size = path.stat().st_size
    report = FileRepair(path=path, was_complete=scan.complete, messages=len(scan.messages),
                        salvaged_bytes=scan.good_bytes, lost_bytes=size - scan.good_bytes,
                        error=scan.error)
    if scan.complete:
        return report
    if custom_data is None:
        custom_data = {}
        for record in scan.metadata:
            if record.name == CUSTOM_DATA_RECORD:
                custom_data.update(record.metadata)
    work = path.parent / f".{path.name}.repair"
    if work.exists():
        shutil.rmtree(work)
    writer = BagWriter(work, file_name=path.name, custom_data=custom_data,
                       ros_distro=ros_distro).open()
    try:
        for channel in scan.channels.values():
            schema = scan.schemas.get(channel.schema_id)
            definition = ((schema.encoding, schema.data.decode("utf-8")) if schema is not None
                          else ("unknown", ""))
            writer.add_topic(
                channel.topic, schema.name if schema is not None else "unknown/msg/Unknown",
                offered_qos_profiles=parse_qos_profiles(
                    channel.metadata.get("offered_qos_profiles", "")),
                type_description_hash=channel.metadata.get("topic_type_hash", ""),
                definition=definition, serialization_format=channel.message_encoding)
        topic_of = {cid: channel.topic for cid, channel in scan.channels.items()}
        for _, _, message in scan.messages:  # file order
            writer.write(topic_of[message.channel_id], message.data, message.log_time,
                         message.publish_time, message.sequence)
        writer.close()
        if backup:
            report.backup = path.with_name(path.name + ".truncated")
            os.replace(path, report.backup)
        os.replace(writer.mcap_path, path)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return report


def repair_bag(path, *, backup: bool = True) -> RepairReport:
    """Repair every ``.mcap`` of a bag directory (or one ``.mcap`` file) and its metadata.yaml.

    For a single file, metadata.yaml is written next to it only when it is the only ``.mcap``
    in its directory (so the directory is a bag).
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such bag: {path}")
    bag_dir = path if path.is_dir() else path.parent
    files = sorted(bag_dir.glob("*.mcap")) if path.is_dir() else [path]
    if not files:
        raise FileNotFoundError(f"no .mcap file in bag directory {bag_dir}")
    old = None
    if (bag_dir / METADATA_FILENAME).is_file():
        try:
            old = read_metadata(bag_dir)
        except (OSError, ValueError):
            old = None
    custom = dict(old.custom_data) if old is not None else None
    distro = old.ros_distro if old is not None and old.ros_distro else None
    report = RepairReport(bag=bag_dir)
    for f in files:
        report.files.append(repair_mcap(f, backup=backup, custom_data=custom, ros_distro=distro))
    if path.is_dir() or len(list(bag_dir.glob("*.mcap"))) == 1:
        # Build metadata.yaml from the (now complete) files themselves.
        with Bag(bag_dir, use_metadata_yaml=False) as bag:
            metadata = bag.metadata
        if old is not None and old.custom_data:
            metadata.custom_data = dict(old.custom_data)
            metadata.ros_distro = old.ros_distro or metadata.ros_distro
        if not metadata.ros_distro:
            metadata.ros_distro = os.environ.get("ROS_DISTRO") or "jazzy"
        write_metadata(bag_dir, metadata)
        report.metadata_written = True
    return report
