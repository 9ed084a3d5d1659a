"""rosbag2 bag metadata: the ``metadata.yaml`` of a bag directory and the QoS profile records.

Format: rosbag2 metadata version 9 (ROS 2 Jazzy), as ``rosbag2_storage`` writes it:

- ``metadata.yaml`` has one root key ``rosbag2_bagfile_information`` with, in this order,
  ``version``, ``storage_identifier``, ``duration.nanoseconds``,
  ``starting_time.nanoseconds_since_epoch``, ``message_count``, ``topics_with_message_count``
  (each a ``topic_metadata`` {name, type, serialization_format, offered_qos_profiles,
  type_description_hash} and a ``message_count``), ``compression_format``, ``compression_mode``,
  ``relative_file_paths``, ``files`` (path, starting_time, duration, message_count per file),
  ``custom_data`` and ``ros_distro``.
- From version 9 on, ``offered_qos_profiles`` in metadata.yaml is a YAML list of profiles, and
  the policies are spelled as rmw's names (``reliable``, ``keep_last``, ``unknown``, ...), not
  integers. Durations are ``{sec, nsec}``; "infinite" is sec 9223372036, nsec 854775807.
- In the MCAP file the same profiles are the YAML text of that list, stored as the channel
  metadata ``offered_qos_profiles`` (the ros2 profile of MCAP); ``topic_type_hash`` holds the
  RIHS01 type hash. rosbags matches metadata.yaml topics to channels by these parsed profiles,
  so both places are generated from the same :class:`QosProfile` objects.

The YAML is emitted in yaml-cpp's block layout (sequences indented under their key, ``~`` for
an empty map) so the file reads like one written by rosbag2 itself, and it parses with any YAML
reader. No rclpy import here.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml

__all__ = [
    "METADATA_FILENAME",
    "METADATA_VERSION",
    "INFINITE_DURATION",
    "QosProfile",
    "TopicInfo",
    "FileInfo",
    "BagMetadata",
    "dump_qos_profiles",
    "parse_qos_profiles",
    "read_metadata",
    "write_metadata",
    "to_yaml",
    "LOST_SUFFIX",
    "lost_key",
    "lost_counts",
]

METADATA_FILENAME = "metadata.yaml"
#: The suffix of the custom_data key ``<topic>.lost`` in which the recorder stores how many
#: messages of a topic it was told it lost (the reader's ``message_lost`` QoS event).
LOST_SUFFIX = ".lost"
METADATA_VERSION = 9
INFINITE_DURATION = (9223372036, 854775807)

_HISTORY = ("system_default", "keep_last", "keep_all", "unknown")
_RELIABILITY = ("system_default", "reliable", "best_effort", "unknown", "best_available")
_DURABILITY = ("system_default", "transient_local", "volatile", "unknown", "best_available")
_LIVELINESS = ("system_default", "automatic", "manual_by_node", "manual_by_topic", "unknown",
               "best_available")


def _policy_name(value, names: tuple[str, ...]) -> str:
    """rmw policy name from an int (rmw enum value), an enum or a name; 'unknown' otherwise."""
    if isinstance(value, str):
        value = value.lower()
        return value if value in names else "unknown"
    try:
        index = int(getattr(value, "value", value))
    except (TypeError, ValueError):
        return "unknown"
    return names[index] if 0 <= index < len(names) else "unknown"


def _duration(value) -> tuple[int, int]:
    if isinstance(value, dict):
        return int(value["sec"]), int(value["nsec"])
    sec, nsec = value
    return int(sec), int(nsec)


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile as rosbag2 records it (rmw policy names, ``(sec, nsec)`` times)."""

    history: str = "unknown"
    depth: int = 0
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline: tuple[int, int] = INFINITE_DURATION
    lifespan: tuple[int, int] = INFINITE_DURATION
    liveliness: str = "automatic"
    liveliness_lease_duration: tuple[int, int] = INFINITE_DURATION
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self):
        object.__setattr__(self, "history", _policy_name(self.history, _HISTORY))
        object.__setattr__(self, "reliability", _policy_name(self.reliability, _RELIABILITY))
        object.__setattr__(self, "durability", _policy_name(self.durability, _DURABILITY))
        object.__setattr__(self, "liveliness", _policy_name(self.liveliness, _LIVELINESS))
        object.__setattr__(self, "depth", int(self.depth))
        for name in ("deadline", "lifespan", "liveliness_lease_duration"):
            object.__setattr__(self, name, _duration(getattr(self, name)))
        object.__setattr__(self, "avoid_ros_namespace_conventions",
                           bool(self.avoid_ros_namespace_conventions))

    def to_dict(self) -> dict:
        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": {"sec": self.deadline[0], "nsec": self.deadline[1]},
            "lifespan": {"sec": self.lifespan[0], "nsec": self.lifespan[1]},
            "liveliness": self.liveliness,
            "liveliness_lease_duration": {"sec": self.liveliness_lease_duration[0],
                                          "nsec": self.liveliness_lease_duration[1]},
            "avoid_ros_namespace_conventions": self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_dict(cls, item: dict) -> QosProfile:
        """From a metadata dict; integer policies (metadata version <= 8) are understood too."""
        return cls(
            history=item.get("history", "unknown"),
            depth=item.get("depth", 0),
            reliability=item.get("reliability", "unknown"),
            durability=item.get("durability", "unknown"),
            deadline=item.get("deadline", INFINITE_DURATION),
            lifespan=item.get("lifespan", INFINITE_DURATION),
            liveliness=item.get("liveliness", "unknown"),
            liveliness_lease_duration=item.get("liveliness_lease_duration", INFINITE_DURATION),
            avoid_ros_namespace_conventions=item.get("avoid_ros_namespace_conventions", False),
        )


def parse_qos_profiles(value) -> list[QosProfile]:
    """Profiles from channel metadata text, a metadata.yaml list, or '' / None (none)."""
    if not value:
        return []
    if isinstance(value, str):
        value = yaml.safe_load(value)
        if not value:
            return []
    return [QosProfile.from_dict(item) for item in value]


def dump_qos_profiles(profiles) -> str:
    """The channel-metadata text of a list of profiles (yaml-cpp ``Dump`` layout, no newline)."""
    return to_yaml([p.to_dict() for p in profiles]).rstrip("\n")


@dataclass
class TopicInfo:
    """A topic of the bag: ``topic_metadata`` plus ``message_count``."""

    name: str
    type: str
    serialization_format: str = "cdr"
    offered_qos_profiles: list[QosProfile] = field(default_factory=list)
    type_description_hash: str = ""
    message_count: int = 0

    def to_dict(self) -> dict:
        return {
            "topic_metadata": {
                "name": self.name,
                "type": self.type,
                "serialization_format": self.serialization_format,
                "offered_qos_profiles": [p.to_dict() for p in self.offered_qos_profiles],
                "type_description_hash": self.type_description_hash,
            },
            "message_count": int(self.message_count),
        }


@dataclass
class FileInfo:
    """One storage file of the bag."""

    path: str
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0

    def to_dict(self) -> dict:
        return {
            "path": self.path,
            "starting_time": {"nanoseconds_since_epoch": int(self.starting_time_ns)},
            "duration": {"nanoseconds": int(self.duration_ns)},
            "message_count": int(self.message_count),
        }


@dataclass
class BagMetadata:
    """The content of metadata.yaml (rosbag2 ``BagMetadata``)."""

    topics: list[TopicInfo] = field(default_factory=list)
    files: list[FileInfo] = field(default_factory=list)
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0
    relative_file_paths: list[str] = field(default_factory=list)
    version: int = METADATA_VERSION
    storage_identifier: str = "mcap"
    compression_format: str = ""
    compression_mode: str = ""
    custom_data: dict[str, str] = field(default_factory=dict)
    ros_distro: str = "jazzy"

    @property
    def end_time_ns(self) -> int:
        return self.starting_time_ns + self.duration_ns

    def topic(self, name: str) -> TopicInfo | None:
        for topic in self.topics:
            if topic.name == name:
                return topic
        return None

    def to_dict(self) -> dict:
        return {
            "version": self.version,
            "storage_identifier": self.storage_identifier,
            "duration": {"nanoseconds": int(self.duration_ns)},
            "starting_time": {"nanoseconds_since_epoch": int(self.starting_time_ns)},
            "message_count": int(self.message_count),
            "topics_with_message_count": [t.to_dict() for t in self.topics],
            "compression_format": self.compression_format,
            "compression_mode": self.compression_mode,
            "relative_file_paths": list(self.relative_file_paths),
            "files": [f.to_dict() for f in self.files],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": self.ros_distro,
        }

    def to_yaml(self, *, root: bool = True) -> str:
        """metadata.yaml text (``root``) or the bare map rosbag2 stores in the MCAP file."""
        data = self.to_dict()
        return to_yaml({"rosbag2_bagfile_information": data} if root else data)

    @classmethod
    def from_dict(cls, data: dict) -> BagMetadata:
        info = data.get("rosbag2_bagfile_information", data)
        version = int(info.get("version", 0))
        topics = []
        for entry in info.get("topics_with_message_count") or []:
            meta = entry.get("topic_metadata", {})
            topics.append(TopicInfo(
                name=meta.get("name", ""),
                type=meta.get("type", ""),
                serialization_format=meta.get("serialization_format", "cdr"),
                offered_qos_profiles=parse_qos_profiles(meta.get("offered_qos_profiles")),
                type_description_hash=meta.get("type_description_hash") or "",
                message_count=int(entry.get("message_count", 0)),
            ))
        files = [
            FileInfo(
                path=item.get("path", ""),
                starting_time_ns=int((item.get("starting_time") or {})
                                     .get("nanoseconds_since_epoch", 0)),
                duration_ns=int((item.get("duration") or {}).get("nanoseconds", 0)),
                message_count=int(item.get("message_count", 0)),
            )
            for item in info.get("files") or []
        ]
        return cls(
            topics=topics,
            files=files,
            starting_time_ns=int((info.get("starting_time") or {})
                                 .get("nanoseconds_since_epoch", 0)),
            duration_ns=int((info.get("duration") or {}).get("nanoseconds", 0)),
            message_count=int(info.get("message_count", 0)),
            relative_file_paths=list(info.get("relative_file_paths") or []),
            version=version,
            storage_identifier=info.get("storage_identifier", ""),
            compression_format=info.get("compression_format") or "",
            compression_mode=info.get("compression_mode") or "",
            custom_data={str(k): str(v) for k, v in (info.get("custom_data") or {}).items()},
            ros_distro=info.get("ros_distro") or "",
        )

    @classmethod
    def from_yaml(cls, text: str) -> BagMetadata:
        data = yaml.safe_load(text)
        if not isinstance(data, dict):
            raise ValueError("metadata.yaml: not a YAML mapping")
        return cls.from_dict(data)


def read_metadata(bag_dir) -> BagMetadata:
    """Parse ``bag_dir/metadata.yaml``."""
    path = Path(bag_dir) / METADATA_FILENAME
    return BagMetadata.from_yaml(path.read_text(encoding="utf-8"))


def write_metadata(bag_dir, metadata: BagMetadata) -> Path:
    """Write ``bag_dir/metadata.yaml`` atomically (temporary file, then rename)."""
    path = Path(bag_dir) / METADATA_FILENAME
    tmp = path.with_name(METADATA_FILENAME + ".tmp")
    with open(tmp, "w", encoding="utf-8") as stream:
        stream.write(metadata.to_yaml())
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(tmp, path)
    return path


# --- a small YAML emitter in yaml-cpp's block layout --------------------------------------------

_PLAIN = re.compile(r"^[A-Za-z0-9_/][A-Za-z0-9_/.\-]*$")
_SPECIAL = {"true", "false", "yes", "no", "on", "off", "null", "y", "n", "~"}


def _scalar(value) -> str:
    if value is None:
        return "~"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    text = str(value)
    if text and _PLAIN.match(text) and text.lower() not in _SPECIAL and not _numeric(text):
        return text
    return json.dumps(text)  # a JSON string is a valid YAML double-quoted scalar


def _numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return text.lower().startswith(("0x", "0o", ".inf", "-.inf", ".nan"))
    return True


def _empty(value) -> bool:
    return isinstance(value, dict | list) and not value


def _lines(value, indent: int) -> list[str]:
    pad = " " * indent
    out: list[str] = []
    if isinstance(value, dict):
        for key, item in value.items():
            if isinstance(item, dict | list) and item:
                out.append(f"{pad}{_scalar(key)}:")
                out.extend(_lines(item, indent + 2))
            elif isinstance(item, list):
                out.append(f"{pad}{_scalar(key)}: []")
            elif isinstance(item, dict):
                out.append(f"{pad}{_scalar(key)}: ~")
            else:
                out.append(f"{pad}{_scalar(key)}: {_scalar(item)}")
    elif isinstance(value, list):
        for item in value:
            if isinstance(item, dict | list) and item:
                inner = _lines(item, indent + 2)
                first = inner[0][indent + 2:]
                out.append(f"{pad}- {first}")
                out.extend(inner[1:])
            elif _empty(item):
                out.append(f"{pad}- {'[]' if isinstance(item, list) else '{}'}")
            else:
                out.append(f"{pad}- {_scalar(item)}")
    else:
        out.append(pad + _scalar(value))
    return out


def to_yaml(value) -> str:
    """Block YAML of dicts/lists/scalars, key order kept, ending in a newline."""
    if _empty(value):
        return ("[]" if isinstance(value, list) else "{}") + "\n"
    return "\n".join(_lines(value, 0)) + "\n"


def lost_key(topic: str) -> str:
    """The custom_data key of the lost-message count of ``topic`` (an absolute name)."""
    return f"{topic}{LOST_SUFFIX}"


def lost_counts(custom_data: dict[str, str]) -> dict[str, int]:
    """The recorder's lost-message counts per topic stored in a bag's custom_data.

    Keys ``<topic>.lost`` with an absolute topic name (topic names hold no ``.``) and a
    non-negative integer value; other keys, such as ``sim_node.<parameter>``, are not counts.
    A topic without a key was not counted (a bag of another recorder, or an older one); a
    count of 0 means none was lost.
    """
    counts = {}
    for key, value in custom_data.items():
        if not (key.startswith("/") and key.endswith(LOST_SUFFIX)):
            continue
        try:
            count = int(str(value).strip())
        except ValueError:
            continue
        if count >= 0:
            counts[key[:-len(LOST_SUFFIX)]] = count
    return dict(sorted(counts.items()))
