"""Message definitions and type hashes for bag schemas, the way rosbag2 builds them.

rosbag2 (``rosbag2_cpp::LocalMessageDefinitionSource``) stores, for each topic type, the text of
the type's ``.msg`` file followed by every type it depends on, recursively: before each
dependency a line of 80 ``=`` and a line ``MSG: pkg/Type`` (no ``/msg/``). Dependencies of one
definition are visited in sorted order, depth first, each type once. When a type has no ``.msg``
file the ``.idl`` files are used the same way (``IDL: pkg/msg/Type`` headers, encoding
``ros2idl``). :func:`message_definition` reproduces that byte for byte from the ``.msg`` files the
ROS wheels install under ``<prefix>/share/<pkg>/msg/``.

The type hashes (``RIHS01_...``) come from the ``.json`` type descriptions installed next to the
``.msg`` files (``type_hashes``), the same value a publisher announces in the ROS graph.

Nothing here imports rclpy.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path

__all__ = [
    "DefinitionNotFoundError",
    "MessageDefinition",
    "DELIMITER",
    "find_interface_file",
    "message_definition",
    "normalize_type_name",
    "split_type_name",
    "type_hash",
]

DELIMITER = "=" * 80 + "\n"

# The regular expressions of rosbag2's LocalMessageDefinitionSource.
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_IDL_INCLUDE = re.compile(r"""(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)""")
_PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string",
})
_ROS_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_NO_NAMESPACE = re.compile(rf"^({_ROS_NAME})/({_ROS_NAME})$")
_WITH_NAMESPACE = re.compile(rf"^({_ROS_NAME})/({_ROS_NAME})/({_ROS_NAME})$")
_MAX_DEPTH = 50


class DefinitionNotFoundError(LookupError):
    """No ``.msg``/``.idl`` file for a type in any prefix searched."""


class MessageDefinition(tuple):
    """``(encoding, text)``: ``encoding`` is ``ros2msg``, ``ros2idl`` or ``unknown``."""

    __slots__ = ()

    def __new__(cls, encoding: str, text: str):
        return super().__new__(cls, (encoding, text))

    @property
    def encoding(self) -> str:
        return self[0]

    @property
    def text(self) -> str:
        return self[1]


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> ``(pkg, namespace, Type)``; ValueError otherwise."""
    match = _WITH_NAMESPACE.match(type_name)
    if match:
        return match.group(1), match.group(2), match.group(3)
    match = _NO_NAMESPACE.match(type_name)
    if match:
        return match.group(1), "msg", match.group(2)
    raise ValueError(f"not a ROS interface type name: {type_name!r}")


def normalize_type_name(type_name: str) -> str:
    """``pkg/Type`` -> ``pkg/msg/Type``; ``pkg/msg/Type`` unchanged."""
    pkg, namespace, name = split_type_name(type_name)
    return f"{pkg}/{namespace}/{name}"


def _prefixes() -> list[Path]:
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    # The ROS wheels do not set AMENT_PREFIX_PATH; their share/ lives in the venv prefix.
    for extra in (sys.prefix, sys.base_prefix):
        if Path(extra) not in prefixes:
            prefixes.append(Path(extra))
    return prefixes


def find_interface_file(pkg: str, namespace: str, name: str, extension: str) -> Path | None:
    """``<prefix>/share/<pkg>/<namespace>/<name><extension>`` in the first prefix that has it."""
    for prefix in _prefixes():
        candidate = prefix / "share" / pkg / namespace / f"{name}{extension}"
        if candidate.is_file():
            return candidate
    return None


@functools.cache
def _load(type_name: str, extension: str) -> tuple[str, tuple[str, ...]]:
    """The file text and its sorted dependency names (as rosbag2 spells them)."""
    pkg, namespace, name = split_type_name(type_name)
    path = find_interface_file(pkg, namespace, name, extension)
    if path is None:
        raise DefinitionNotFoundError(type_name)
    # rosbag2 reads the file as bytes; newline translation must not alter it.
    text = path.read_bytes().decode("utf-8")
    dependencies: set[str] = set()
    if extension == ".msg":
        for match in _MSG_FIELD_TYPE.finditer(text):
            dep = match.group(1)
            if dep in _PRIMITIVES:
                continue
            dependencies.add(dep if "/" in dep else f"{pkg}/{dep}")
    else:
        dependencies.update(match.group(1) for match in _IDL_INCLUDE.finditer(text))
    return text, tuple(sorted(dependencies))


def _full_text(root: str, extension: str, keyword: str) -> str:
    seen: set[str] = set()

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f"reached max recursion depth resolving definition of {root}")
        text, dependencies = _load(type_name, extension)
        parts = [text]
        for dep in dependencies:
            if dep not in seen:
                seen.add(dep)
                parts.append("\n" + DELIMITER + f"{keyword}: {dep}\n")
                parts.append(append(dep, depth - 1))
        return "".join(parts)

    return append(root, _MAX_DEPTH)


@functools.cache
def message_definition(type_name: str) -> MessageDefinition:
    """The schema rosbag2 stores for ``type_name`` (``pkg/msg/Type``).

    Falls back to the ``.idl`` files like rosbag2 does; a type found in neither form gives
    ``MessageDefinition("unknown", "")`` (rosbag2 then also leaves the definition empty).
    """
    try:
        split_type_name(type_name)
    except ValueError:
        return MessageDefinition("unknown", "")
    try:
        return MessageDefinition("ros2msg", _full_text(type_name, ".msg", "MSG"))
    except DefinitionNotFoundError:
        pass
    try:
        header = DELIMITER + f"IDL: {type_name}\n"
        return MessageDefinition("ros2idl", header + _full_text(type_name, ".idl", "IDL"))
    except DefinitionNotFoundError:
        return MessageDefinition("unknown", "")


@functools.cache
def type_hash(type_name: str) -> str | None:
    """The ``RIHS01_...`` hash of ``pkg/msg/Type`` from its installed ``.json``; None if absent."""
    try:
        pkg, namespace, name = split_type_name(type_name)
    except ValueError:
        return None
    path = find_interface_file(pkg, namespace, name, ".json")
    if path is None:
        return None
    try:
        hashes = json.loads(path.read_text(encoding="utf-8")).get("type_hashes", [])
    except (OSError, ValueError):
        return None
    wanted = f"{pkg}/{namespace}/{name}"
    for entry in hashes:
        if entry.get("type_name") == wanted:
            return entry.get("hash_string")
    return None
