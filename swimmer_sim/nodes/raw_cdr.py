"""Pre-serialized CDR messages: publish a batch of messages without rclpy's conversion.

A stream of tens of thousands of small messages per second (the state samples of the
simulation nodes) spends most of its time in rclpy's per-message conversion from Python
objects to CDR. :class:`RawTemplate` serializes a message once, finds where its few changing
fields sit in the bytes, and writes a whole batch of messages column-wise into copies of those
bytes; ``publisher.publish(bytes)`` then sends them as they are. Used by ``sim_node`` and
``fleet_sim_node``.

Setters name the changing fields: ``field_setter("header.stamp.sec")`` sets an attribute path,
``item_setter("position")`` the first element of a sequence field; each comes with its CDR kind
(``"i"`` int32, ``"I"`` uint32, ``"d"`` float64).
"""

from __future__ import annotations

import struct

import numpy as np

__all__ = ["RawTemplate", "field_setter", "item_setter"]


class RawTemplate:
    """A message serialized once, whose few changing fields are patched in, a batch at a time.

    Publishing these bytes skips rclpy's per-message conversion (the bulk of the cost of a
    20 kHz stream): a batch of messages is one numpy array of template copies whose fields are
    written column-wise. Field offsets are found by serializing sentinel values; the result is
    checked by deserializing, and :attr:`ok` is False (use message objects) if anything fails.

    Parameters
    ----------
    msg : an rclpy message instance with the constant fields already set (frame ids, names).
    setters : list of (kind, setter) pairs, kind ``"i"``, ``"I"`` or ``"d"``, setter(msg, value).
    """

    _DTYPES = {"i": "<i4", "I": "<u4", "d": "<f8"}

    def __init__(self, msg, setters):
        from rclpy.serialization import deserialize_message, serialize_message

        self.ok = False
        kinds = [kind for kind, _ in setters]
        sentinels = [self._sentinel(kind, i) for i, kind in enumerate(kinds)]
        try:
            for (_, setter), value in zip(setters, sentinels, strict=True):
                setter(msg, value)
            data = bytes(serialize_message(msg))
            if data[:2] != b"\x00\x01":   # little-endian CDR
                return
            self._fields = []
            for kind, value in zip(kinds, sentinels, strict=True):
                packed = struct.pack("<" + kind, value)
                at = data.find(packed)
                if at < 0 or data.find(packed, at + 1) >= 0:
                    return
                self._fields.append((at, len(packed), np.dtype(self._DTYPES[kind])))
            self._template = np.frombuffer(data, dtype=np.uint8)
            self.size = len(data)
            probe = [self._sentinel(kind, i + 17) for i, kind in enumerate(kinds)]
            packed = self.batch([np.array([value]) for value in probe])[0]
            decoded = deserialize_message(packed, type(msg))
            for (_, setter), value in zip(setters, probe, strict=True):
                setter(msg, value)
            self.ok = decoded == msg
        except Exception:  # noqa: BLE001 - any failure means: publish message objects
            self.ok = False

    @staticmethod
    def _sentinel(kind, i):
        if kind == "d":
            return (1.0 + 0.0123456789 * (i + 1)) * 2.0**-37
        if kind == "i":
            return 0x1357_2468 + 977 * (i + 1)
        return 0x2468_ACE0 + 991 * (i + 1)   # uint32

    def batch(self, columns) -> list[bytes]:
        """One serialized message per row of ``columns`` (one array per field, in order)."""
        n = len(columns[0])
        rows = np.tile(self._template, (n, 1))
        for (offset, size, dtype), column in zip(self._fields, columns, strict=True):
            rows[:, offset:offset + size].view(dtype)[:, 0] = column
        blob = rows.tobytes()
        size = self.size
        return [blob[k:k + size] for k in range(0, n * size, size)]


def field_setter(path: str):
    """A setter of the (nested) attribute ``path`` of a message, e.g. ``"header.stamp.sec"``."""
    *head, last = path.split(".")

    def setter(msg, value):
        for attr in head:
            msg = getattr(msg, attr)
        setattr(msg, last, value)
    return setter


def item_setter(path: str, index: int = 0):
    """A setter of element ``index`` of the sequence field ``path`` (which must have it)."""
    def setter(msg, value):
        seq = getattr(msg, path)
        seq[index] = value
    return setter
