"""Write rosbag2-compatible MCAP bags: a directory with ``metadata.yaml`` and ``<name>_0.mcap``.

The MCAP file is written with the ``mcap`` library (``mcap.writer.Writer``) and laid out the way
rosbag2's MCAP storage plugin does it:

- header profile ``ros2``; one schema per message type, named ``pkg/msg/Type``, encoding
  ``ros2msg`` with the full definition (:mod:`swimmer_sim.recording.schemas`); one channel per
  topic with message encoding ``cdr`` and the channel metadata ``offered_qos_profiles`` (YAML
  text) and ``topic_type_hash`` (RIHS01);
- messages carry the bytes exactly as given (CDR with its 4-byte encapsulation header), log time
  = receive time, publish time = the publisher's source timestamp;
- chunked, uncompressed by default (rosbag2's default), with message indexes, chunk indexes,
  statistics, summary offsets, and before the summary a metadata record ``rosbag2`` whose
  ``serialized_metadata`` is the bag metadata, as rosbag2 writes it when it closes a file;
- after closing the MCAP file, ``metadata.yaml`` (:mod:`swimmer_sim.recording.metadata`).

A chunk is finished when it exceeds ``chunk_size`` bytes or when :meth:`BagWriter.flush` is
called (the recorder calls it periodically), and finished chunks are handed to the operating
system at once, so a process killed with SIGKILL leaves a file whose chunks up to the last flush
are intact; :func:`swimmer_sim.recording.repair.repair_bag` rebuilds the summary and
metadata.yaml of such a file, and :mod:`swimmer_sim.recording.reader` reads it even unrepaired.

``custom_data`` (metadata.yaml) is also written as an MCAP metadata record ``custom_data``
whenever it changes, so it survives a SIGKILL (the recorder keeps its loss counts there). After
a write error :meth:`BagWriter.abort` closes the file as it is, for ``bag-repair``.

Channels are registered lazily, before the first message of a topic (or at close for topics that
never got a message, in a last chunk of their own), so a channel record always precedes its
messages in the same chunk, and every schema and channel of the summary is also in the data
section, as the MCAP specification requires.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import os
from dataclasses import dataclass
from pathlib import Path

from mcap import __version__ as _mcap_version
from mcap.writer import CompressionType, Writer

from .metadata import (
    BagMetadata,
    FileInfo,
    QosProfile,
    TopicInfo,
    dump_qos_profiles,
    write_metadata,
)
from .schemas import MessageDefinition, message_definition, normalize_type_name, type_hash

__all__ = ["BagWriter", "CUSTOM_DATA_RECORD", "DEFAULT_CHUNK_SIZE", "default_bag_path",
           "mcap_filename"]

CUSTOM_DATA_RECORD = "custom_data"  # MCAP metadata record holding the bag's custom_data so far
DEFAULT_CHUNK_SIZE = 768 * 1024  # rosbag2's MCAP default (mcap::McapWriterOptions::chunkSize)

_COMPRESSION = {
    "none": CompressionType.NONE,
    "": CompressionType.NONE,
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
}


class _Writer(Writer):
    """mcap's Writer, except that ``finish`` writes a last chunk that holds Schema and Channel
    records but no message instead of dropping it.

    mcap-python writes a chunk only if it holds a message, so the channel of a topic that never
    got one, registered at close, ended up in the summary only; the MCAP specification has the
    summary's Schema and Channel records duplicate data-section records (rosbag2's C++ writer
    writes such a chunk). Its message times are 0, as the specification has them for a chunk
    without messages. Overrides the name-mangled ``Writer.__finalize_chunk``; BagWriter's tests
    (and the MCAP checker of the test suite) fail if mcap renames it.
    """

    _finishing = False

    def finish(self):
        self._finishing = True
        super().finish()

    def _Writer__finalize_chunk(self):  # noqa: N802 - Writer.__finalize_chunk, name-mangled
        builder = self._Writer__chunk_builder
        if self._finishing and builder is not None and builder.num_messages == 0 \
                and builder.count > 0:
            builder.num_messages = 1        # only the "has a message" test reads it
        super()._Writer__finalize_chunk()


def default_bag_path(root="bags", now: _dt.datetime | None = None) -> Path:
    """``bags/<UTC timestamp>``, e.g. ``bags/rosbag2_2025_06_01-12_00_00``, rosbag2's naming."""
    now = now or _dt.datetime.now(_dt.UTC)
    return Path(root) / now.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


def mcap_filename(bag_dir) -> str:
    """The storage file name rosbag2 uses in a bag directory: ``<dir name>_0.mcap``."""
    return f"{Path(bag_dir).resolve().name}_0.mcap"


@dataclass
class _Topic:
    info: TopicInfo
    definition: MessageDefinition
    channel_id: int | None = None
    sequence: int = 0


class BagWriter:
    """Writes one rosbag2 bag directory (storage ``mcap``, metadata version 9).

    ``path`` must not exist yet (rosbag2 refuses to overwrite a bag too). The storage file is
    ``<dir name>_0.mcap`` unless ``file_name`` is given. Use as a context manager or call
    :meth:`open` and :meth:`close`. Not thread-safe: call it from one thread.
    """

    def __init__(self, path, *, chunk_size: int = DEFAULT_CHUNK_SIZE, compression: str = "none",
                 ros_distro: str | None = None, custom_data: dict[str, str] | None = None,
                 library: str | None = None, file_name: str | None = None):
        if compression not in _COMPRESSION:
            raise ValueError(f"compression: expected one of none, zstd, lz4; got {compression!r}")
        if chunk_size <= 0:
            raise ValueError(f"chunk_size: must be > 0, got {chunk_size}")
        self.path = Path(path)
        self.chunk_size = int(chunk_size)
        self.compression = "" if compression in ("", "none") else compression
        self._compression_type = _COMPRESSION[compression]
        self.ros_distro = ros_distro or os.environ.get("ROS_DISTRO") or "jazzy"
        self.custom_data = dict(custom_data or {})
        self.library = library or f"swimmer_sim recorder; mcap-python/{_mcap_version}"
        self.file_name = file_name
        self.mcap_path = self.path / (file_name or mcap_filename(self.path))
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._writer: _Writer | None = None
        self._stream = None
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._count = 0
        self.closed = False

    # -- life cycle -----------------------------------------------------------------------------

    def open(self) -> BagWriter:
        if self._writer is not None:
            return self
        if self.path.exists():
            raise FileExistsError(f"bag directory {self.path} exists already, not overwriting")
        self.path.mkdir(parents=True)
        self.mcap_path = self.path / (self.file_name or mcap_filename(self.path))
        self._stream = open(self.mcap_path, "xb")  # noqa: SIM115 - closed by close()
        self._writer = _Writer(self._stream, chunk_size=self.chunk_size,
                               compression=self._compression_type, enable_crcs=True)
        self._writer.start(profile="ros2", library=self.library)
        if self.custom_data:
            self._writer.add_metadata(CUSTOM_DATA_RECORD, dict(self.custom_data))
        self._stream.flush()
        return self

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    # -- topics ---------------------------------------------------------------------------------

    def add_topic(self, name: str, type_name: str, *, offered_qos_profiles=(),
                  type_description_hash: str | None = None,
                  definition: MessageDefinition | tuple[str, str] | None = None,
                  serialization_format: str = "cdr") -> TopicInfo:
        """Declare a topic (fully qualified name) of type ``pkg/msg/Type``.

        The schema defaults to the definition built from the installed ``.msg`` files and the
        type hash to the installed one. Declaring a topic twice with the same type is a no-op.
        """
        type_name = normalize_type_name(type_name)
        existing = self._topics.get(name)
        if existing is not None:
            if existing.info.type != type_name:
                raise ValueError(f"topic {name}: already recorded as {existing.info.type}, "
                                 f"not {type_name}")
            return existing.info
        if definition is None:
            definition = message_definition(type_name)
        elif not isinstance(definition, MessageDefinition):
            definition = MessageDefinition(*definition)
        if type_description_hash is None:
            type_description_hash = type_hash(type_name) or ""
        info = TopicInfo(name=name, type=type_name, serialization_format=serialization_format,
                         offered_qos_profiles=[p if isinstance(p, QosProfile)
                                               else QosProfile.from_dict(p)
                                               for p in offered_qos_profiles],
                         type_description_hash=type_description_hash)
        self._topics[name] = _Topic(info=info, definition=definition)
        return info

    @property
    def topics(self) -> dict[str, TopicInfo]:
        return {name: topic.info for name, topic in self._topics.items()}

    def _channel(self, topic: _Topic) -> int:
        if topic.channel_id is None:
            assert self._writer is not None
            info = topic.info
            schema_id = self._schemas.get(info.type)
            if schema_id is None:
                schema_id = self._writer.register_schema(
                    name=info.type, encoding=topic.definition.encoding,
                    data=topic.definition.text.encode("utf-8"))
                self._schemas[info.type] = schema_id
            topic.channel_id = self._writer.register_channel(
                topic=info.name, message_encoding=info.serialization_format,
                schema_id=schema_id,
                metadata={
                    "offered_qos_profiles": dump_qos_profiles(info.offered_qos_profiles),
                    "topic_type_hash": info.type_description_hash,
                })
        return topic.channel_id

    # -- messages -------------------------------------------------------------------------------

    def write(self, topic: str, data, log_time_ns: int, publish_time_ns: int | None = None,
              sequence: int | None = None) -> None:
        """Append one serialized message (bytes as received) to a declared topic."""
        if self._writer is None:
            raise RuntimeError("bag is not open")
        entry = self._topics.get(topic)
        if entry is None:
            raise KeyError(f"topic {topic} was not declared with add_topic")
        channel_id = self._channel(entry)
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            log_time_ns = 0
        publish = log_time_ns if publish_time_ns is None else max(0, int(publish_time_ns))
        entry.sequence += 1
        seq = entry.sequence if sequence is None else int(sequence)
        self._writer.add_message(channel_id=channel_id, log_time=log_time_ns, data=bytes(data),
                                 publish_time=publish, sequence=seq & 0xFFFFFFFF)
        entry.info.message_count += 1
        self._count += 1
        self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns,
                                                                        log_time_ns)
        self._end_ns = log_time_ns if self._end_ns is None else max(self._end_ns, log_time_ns)

    def update_custom_data(self, items: dict[str, str]) -> None:
        """Add ``custom_data`` entries; they are also written at once as an MCAP metadata
        record ``custom_data`` so that a repaired bag (after SIGKILL) still has them."""
        self.custom_data.update({str(k): str(v) for k, v in items.items()})
        if self._writer is not None:
            self._writer.add_metadata(CUSTOM_DATA_RECORD, dict(self.custom_data))
            self._stream.flush()

    def flush(self) -> None:
        """Finish the chunk in progress (if it has messages) and hand it to the OS."""
        if self._writer is not None:
            self._writer.flush()

    @property
    def message_count(self) -> int:
        return self._count

    # -- closing --------------------------------------------------------------------------------

    def abort(self) -> None:
        """Stop writing after a write error (a full disk, an I/O error): close the file without
        a summary or metadata.yaml, which could not be written either. What reached the file
        stays there for :func:`swimmer_sim.recording.repair.repair_bag`. Never raises."""
        if self.closed:
            return
        self.closed = True
        self._writer = None
        stream, self._stream = self._stream, None
        if stream is not None:
            with contextlib.suppress(OSError):
                stream.close()      # flushes what is buffered (may fail again), closes the fd

    def metadata(self) -> BagMetadata:
        """The bag metadata as it stands (what close() writes)."""
        start = self._start_ns or 0
        duration = 0 if self._start_ns is None else self._end_ns - self._start_ns
        name = self.mcap_path.name
        return BagMetadata(
            topics=[TopicInfo(**vars(t.info)) for t in self._topics.values()],
            files=[FileInfo(path=name, starting_time_ns=start, duration_ns=duration,
                            message_count=self._count)],
            starting_time_ns=start,
            duration_ns=duration,
            message_count=self._count,
            relative_file_paths=[name],
            compression_format="",
            compression_mode="",
            custom_data=dict(self.custom_data),
            ros_distro=self.ros_distro,
        )

    def close(self) -> BagMetadata | None:
        """Write the summary (indexes, statistics), the metadata record and metadata.yaml."""
        if self.closed or self._writer is None:
            return None
        try:
            # Topics that never got a message are listed too (count 0), like rosbag2 does.
            for topic in self._topics.values():
                self._channel(topic)
            self._writer.flush()
            metadata = self.metadata()
            self._writer.add_metadata(
                "rosbag2", {"serialized_metadata": metadata.to_yaml(root=False).rstrip("\n")})
            self._writer.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
        finally:
            self.closed = True
            self._writer = None
            self._stream.close()
        write_metadata(self.path, metadata)
        return metadata
