"""Read rosbag2 MCAP bags: a bag directory or a bare ``.mcap`` file, complete or not.

    from swimmer_sim.recording.reader import open_bag, read_messages

    with open_bag("bags/run1") as bag:             # directory (metadata.yaml) or file.mcap
        print(bag.topics)                          # name -> TopicInfo (type, count, QoS, hash)
        for m in bag.messages(["/odom"]):          # log-time order, decoded with mcap_ros2
            print(m.log_time_ns, m.message.pose.pose.position.x)

    for m in read_messages("bags/run1", topics=["/cycle"]):   # the same, one call
        ...

A complete file (summary section present) is read through its chunk indexes. A file whose
summary is missing or truncated, e.g. a recorder killed with SIGKILL, is *salvaged*: it is scanned
from the start and every record up to the first incomplete or corrupt one is used, so all chunks
written before the kill are read (``bag.complete`` is then False and ``bag.salvaged_bytes`` /
``bag.lost_bytes`` say how much of the file was usable). ``swimmer-sim bag-repair`` rewrites such
a bag into a complete one (see :mod:`swimmer_sim.recording.repair`) so other tools read it too.

Decoding uses ``mcap_ros2`` (the ``ros2msg`` schemas stored in the file); nothing here imports
rclpy, so offline analysis works without ROS.
"""

from __future__ import annotations

import heapq
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory

from .metadata import (
    METADATA_FILENAME,
    BagMetadata,
    FileInfo,
    TopicInfo,
    parse_qos_profiles,
    read_metadata,
)
from .writer import CUSTOM_DATA_RECORD

__all__ = ["Bag", "BagMessage", "McapFile", "open_bag", "read_messages", "resolve_topic"]


@dataclass
class BagMessage:
    """One message of a bag; ``message`` is the decoded object (None with ``decode=False``)."""

    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes
    message: object = None

    @property
    def log_time(self) -> float:
        """Log time in s."""
        return self.log_time_ns * 1e-9


@dataclass
class _Scan:
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[tuple[int, int, Message]] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    statistics: Statistics | None = None
    good_bytes: int = 0
    complete: bool = False
    error: str = ""


_READ_ERRORS = (McapError, EOFError, struct.error, ValueError, OSError, KeyError, IndexError,
                UnicodeDecodeError, MemoryError)


def scan_mcap(path) -> _Scan:
    """Read an MCAP file record by record, stopping at the first incomplete/corrupt record.

    Returns the schemas, channels, messages (``(log_time, file order, Message)``), metadata
    records and statistics seen; ``good_bytes`` is the file offset up to which every record was
    intact and ``complete`` says whether the footer and the closing magic were reached.
    """
    scan = _Scan()
    with open(path, "rb") as stream:
        records = StreamReader(stream, skip_magic=False, emit_chunks=True,
                               validate_crcs=False).records
        order = 0
        while True:
            try:
                record = next(records)
                items = (breakup_chunk(record, validate_crc=True) if isinstance(record, Chunk)
                         else [record])
            except StopIteration:
                scan.complete = True
                scan.good_bytes = stream.tell()
                break
            except _READ_ERRORS as exc:
                scan.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
                break
            scan.good_bytes = stream.tell()
            for item in items:
                if isinstance(item, Schema):
                    scan.schemas.setdefault(item.id, item)
                elif isinstance(item, Channel):
                    scan.channels.setdefault(item.id, item)
                elif isinstance(item, Message):
                    scan.messages.append((item.log_time, order, item))
                    order += 1
                elif isinstance(item, Metadata):
                    scan.metadata.append(item)
                elif isinstance(item, Statistics):
                    scan.statistics = item
    # Only messages whose channel made it into the file are usable.
    scan.messages = [m for m in scan.messages if m[2].channel_id in scan.channels]
    return scan


class McapFile:
    """One ``.mcap`` file: its summary if it has one, else a salvage scan."""

    def __init__(self, path):
        self.path = Path(path)
        self.size = self.path.stat().st_size
        self._stream = open(self.path, "rb")  # noqa: SIM115 - closed by close()
        self._scan: _Scan | None = None
        self.error = ""
        self.summary = None
        self.header = None
        self._reader = None
        try:
            reader = SeekingReader(self._stream, validate_crcs=True)
            self.header = reader.get_header()
            self.summary = reader.get_summary()
            if self.summary is None or self.summary.statistics is None:
                raise McapError("no summary section")
            records = list(reader.iter_metadata())
            self.complete = True
            self._reader = reader
        except _READ_ERRORS:
            self.summary = None
            self.complete = False
            self._scan = scan_mcap(self.path)
            # The footer check failing only says "not finished"; the scan says where it broke.
            self.error = "no summary section, recording not finished"
            if self._scan.good_bytes < self.size:
                self.error += f"; stops at byte {self._scan.good_bytes}: {self._scan.error}"
            records = self._scan.metadata
        self.rosbag2_metadata = [m for m in records if m.name == "rosbag2"]
        self.custom_data_records = [m for m in records if m.name == CUSTOM_DATA_RECORD]
        self._factory = DecoderFactory()
        self._decoders: dict[int, object] = {}

    def close(self) -> None:
        self._stream.close()

    @property
    def salvaged_bytes(self) -> int:
        return self.size if self._scan is None else self._scan.good_bytes

    @property
    def schemas(self) -> dict[int, Schema]:
        return self.summary.schemas if self.summary is not None else self._scan.schemas

    @property
    def channels(self) -> dict[int, Channel]:
        return self.summary.channels if self.summary is not None else self._scan.channels

    def channel_counts(self) -> dict[int, int]:
        if self.summary is not None:
            counts = dict(self.summary.statistics.channel_message_counts)
        else:
            counts: dict[int, int] = {}
            for _, _, msg in self._scan.messages:
                counts[msg.channel_id] = counts.get(msg.channel_id, 0) + 1
        return {cid: counts.get(cid, 0) for cid in self.channels}

    def time_range(self) -> tuple[int, int] | None:
        if self.summary is not None:
            stats = self.summary.statistics
            if stats.message_count == 0:
                return None
            return stats.message_start_time, stats.message_end_time
        if not self._scan.messages:
            return None
        times = [m[0] for m in self._scan.messages]
        return min(times), max(times)

    def topics(self) -> list[TopicInfo]:
        counts = self.channel_counts()
        topics = []
        for cid, channel in self.channels.items():
            schema = self.schemas.get(channel.schema_id)
            topics.append(TopicInfo(
                name=channel.topic,
                type=schema.name if schema is not None else "",
                serialization_format=channel.message_encoding,
                offered_qos_profiles=parse_qos_profiles(
                    channel.metadata.get("offered_qos_profiles", "")),
                type_description_hash=channel.metadata.get("topic_type_hash", ""),
                message_count=counts.get(cid, 0),
            ))
        return topics

    def _decode(self, schema: Schema | None, channel: Channel, message: Message):
        decoder = self._decoders.get(channel.id)
        if decoder is None:
            decoder = self._factory.decoder_for(channel.message_encoding, schema)
            if decoder is None:
                encoding = schema.encoding if schema is not None else "no schema"
                raise ValueError(f"topic {channel.topic}: cannot decode {encoding!r} / "
                                 f"{channel.message_encoding!r} messages")
            self._decoders[channel.id] = decoder
        return decoder(message.data)

    def iter_raw(self, topics: set[str] | None = None,
                 ) -> Iterator[tuple[Schema | None, Channel, Message]]:
        """``(schema, channel, message)`` in log-time order (ties: file order)."""
        if self.summary is not None:
            yield from self._reader.iter_messages(topics=sorted(topics) if topics else None,
                                            log_time_order=True)
            return
        channels = self._scan.channels
        for _, _, msg in sorted(self._scan.messages, key=lambda m: (m[0], m[1])):
            channel = channels[msg.channel_id]
            if topics and channel.topic not in topics:
                continue
            yield self._scan.schemas.get(channel.schema_id), channel, msg

    def messages(self, topics: set[str] | None = None, *, decode: bool = True,
                 start_ns: int | None = None, end_ns: int | None = None,
                 ) -> Iterator[BagMessage]:
        for schema, channel, msg in self.iter_raw(topics):
            if start_ns is not None and msg.log_time < start_ns:
                continue
            if end_ns is not None and msg.log_time > end_ns:
                continue
            yield BagMessage(
                topic=channel.topic,
                type=schema.name if schema is not None else "",
                log_time_ns=msg.log_time,
                publish_time_ns=msg.publish_time,
                sequence=msg.sequence,
                data=msg.data,
                message=self._decode(schema, channel, msg) if decode else None,
            )


class Bag:
    """A bag directory (``metadata.yaml`` + ``.mcap`` files) or a single ``.mcap`` file.

    In a directory the files are those metadata.yaml lists (all ``*.mcap`` without one, or with
    ``use_metadata_yaml=False``). Topics, counts and times always come from the files (summary
    or salvage scan); metadata.yaml contributes custom_data and ros_distro.
    """

    def __init__(self, path, *, use_metadata_yaml: bool = True):
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"no such bag: {path}")
        self.path = path
        self.yaml_metadata: BagMetadata | None = None
        if path.is_dir():
            self.directory = path
            files: list[Path] = []
            if use_metadata_yaml and (path / METADATA_FILENAME).is_file():
                self.yaml_metadata = read_metadata(path)
                files = [path / p for p in self.yaml_metadata.relative_file_paths
                         if (path / p).is_file()]
            if not files:
                files = sorted(path.glob("*.mcap"))
            if not files:
                raise FileNotFoundError(f"no .mcap file in bag directory {path}")
        else:
            self.directory = None
            files = [path]
        self.files = [McapFile(p) for p in files]
        self.metadata = self._build_metadata()

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        for f in self.files:
            f.close()

    @property
    def complete(self) -> bool:
        """Every file has its summary (a finished recording)."""
        return all(f.complete for f in self.files)

    @property
    def salvaged_bytes(self) -> int:
        return sum(f.salvaged_bytes for f in self.files)

    @property
    def lost_bytes(self) -> int:
        return sum(f.size - f.salvaged_bytes for f in self.files)

    @property
    def size(self) -> int:
        return sum(f.size for f in self.files)

    def _build_metadata(self) -> BagMetadata:
        """Metadata from the files themselves (counts as read), completed from metadata.yaml
        or the ``rosbag2`` metadata record (custom_data, ros_distro)."""
        topics: dict[str, TopicInfo] = {}
        file_infos = []
        start, end = None, None
        for f in self.files:
            for topic in f.topics():
                if topic.name in topics:
                    topics[topic.name].message_count += topic.message_count
                else:
                    topics[topic.name] = topic
            span = f.time_range()
            count = sum(f.channel_counts().values())
            if span is not None:
                start = span[0] if start is None else min(start, span[0])
                end = span[1] if end is None else max(end, span[1])
            file_infos.append(FileInfo(path=f.path.name,
                                       starting_time_ns=span[0] if span else 0,
                                       duration_ns=(span[1] - span[0]) if span else 0,
                                       message_count=count))
        custom: dict[str, str] = {}
        for f in self.files:
            for record in f.custom_data_records:
                custom.update(record.metadata)
        stored = self.yaml_metadata
        if stored is None:
            for f in self.files:
                for record in f.rosbag2_metadata:
                    text = record.metadata.get("serialized_metadata", "")
                    if text:
                        try:
                            stored = BagMetadata.from_yaml(text)
                        except ValueError:
                            stored = None
        metadata = BagMetadata(
            topics=list(topics.values()),
            files=file_infos,
            starting_time_ns=start or 0,
            duration_ns=(end - start) if start is not None else 0,
            message_count=sum(t.message_count for t in topics.values()),
            relative_file_paths=[f.path.name for f in self.files],
            ros_distro="",
            custom_data=custom,
        )
        if stored is not None:
            metadata.custom_data = dict(stored.custom_data)
            metadata.ros_distro = stored.ros_distro
            metadata.compression_format = stored.compression_format
            metadata.compression_mode = stored.compression_mode
            metadata.version = stored.version or metadata.version
        return metadata

    @property
    def topics(self) -> dict[str, TopicInfo]:
        return {t.name: t for t in self.metadata.topics}

    @property
    def start_ns(self) -> int:
        return self.metadata.starting_time_ns

    @property
    def end_ns(self) -> int:
        return self.metadata.end_time_ns

    @property
    def duration_ns(self) -> int:
        return self.metadata.duration_ns

    @property
    def message_count(self) -> int:
        return self.metadata.message_count

    def messages(self, topics: Iterable[str] | str | None = None, *, decode: bool = True,
                 start_ns: int | None = None, end_ns: int | None = None,
                 ) -> Iterator[BagMessage]:
        """Messages of ``topics`` (all if None) in log-time order, decoded unless ``decode``
        is False; ``start_ns``/``end_ns`` bound the log time (inclusive)."""
        if isinstance(topics, str):
            topics = [topics]
        wanted = set(topics) if topics is not None else None
        if wanted is not None and not wanted:
            return iter(())
        streams = [f.messages(wanted, decode=decode, start_ns=start_ns, end_ns=end_ns)
                   for f in self.files]
        if len(streams) == 1:
            return streams[0]
        return heapq.merge(*streams, key=lambda m: m.log_time_ns)


def open_bag(path) -> Bag:
    """Open a bag directory or a ``.mcap`` file for reading (use as a context manager)."""
    return Bag(path)


def read_messages(path, topics: Iterable[str] | str | None = None, *, decode: bool = True,
                  ) -> Iterator[BagMessage]:
    """Iterate the (decoded) messages of a bag in log-time order, closing it at the end."""
    with open_bag(path) as bag:
        yield from bag.messages(topics, decode=decode)


def resolve_topic(bag: Bag, name: str, namespace: str | None = None) -> str | None:
    """The recorded topic for a relative swimmer topic name, or None if the bag has none.

    ``/name`` is taken literally; with a namespace, ``<namespace>/name``; otherwise ``/name`` if
    recorded, else the single recorded topic ending in ``/name`` (several: ValueError).
    """
    topics = bag.topics
    if name.startswith("/"):
        return name if name in topics else None
    if namespace is not None:
        full = "/" + "/".join(p for p in (namespace.strip("/"), name) if p)
        return full if full in topics else None
    if "/" + name in topics:
        return "/" + name
    matches = sorted(t for t in topics if t.endswith("/" + name))
    if len(matches) > 1:
        raise ValueError(f"argument --namespace: several topics named {name} in the bag "
                         f"({', '.join(matches)}); choose one namespace")
    return matches[0] if matches else None
