"""Throttling of repeated warnings, ROS-free: a flood of one bad command logs a line per period.

:class:`RepeatThrottle` decides whether a warning with a given key (e.g. the refused value and
its reason) is logged now: the first time, and then at most once per ``period`` wall seconds,
with the number of repeats suppressed since the last line. Counters say how many were logged
and suppressed, so tests and status read numbers, not log text.
"""

from __future__ import annotations

import time
from collections.abc import Hashable

__all__ = ["RepeatThrottle"]


class RepeatThrottle:
    """Once per ``period`` s per key.

    Parameters
    ----------
    period : wall seconds between two lines of the same key (> 0).
    max_keys : keys remembered; the oldest is forgotten beyond (a flood of distinct values must
        not grow memory without bound).
    """

    def __init__(self, period: float = 10.0, max_keys: int = 64):
        if not period > 0:
            raise ValueError(f"period must be > 0, got {period!r}")
        self.period = float(period)
        self.max_keys = int(max_keys)
        self._keys: dict[Hashable, list] = {}     # key: [time of its last line, suppressed]
        self.logged = 0
        self.suppressed = 0

    def check(self, key: Hashable, now: float) -> int | None:
        """None: do not log now (counted as suppressed); else log, and the int is how many of
        this key were suppressed since its last line (0 the first time)."""
        entry = self._keys.get(key)
        if entry is not None and now - entry[0] < self.period:
            entry[1] += 1
            self.suppressed += 1
            return None
        repeats = 0 if entry is None else entry[1]
        self._keys.pop(key, None)
        self._keys[key] = [now, 0]
        if len(self._keys) > self.max_keys:
            del self._keys[next(iter(self._keys))]
        self.logged += 1
        return repeats

    def warn(self, logger, key: Hashable, text: str) -> bool:
        """Log ``text`` through ``logger.warning`` unless ``key`` was logged less than
        ``period`` s ago (steady clock); True if logged. A line after held-back ones says how
        many."""
        repeats = self.check(key, time.monotonic())
        if repeats is None:
            return False
        if repeats:
            text += f" ({repeats} more like it in the last {self.period:g} s, not logged)"
        logger.warning(text)
        return True
