"""Is the simulation still there, and did it restart? A ROS-free watch over the state messages.

The steering nodes plan from the swimmers' state messages (odom samples and cycle summaries).
A simulation that dies (SIGKILL, a crash, a paused clock) just stops sending them; one that is
started again begins at simulation time 0 and position 0. :class:`StateLiveness` tells both
apart from the arrival times (wall clock, s) and the stamps (simulation time, s):

* **stale**: a swimmer that was heard from has sent nothing for longer than the timeout, wall
  clock: ``max(stale_timeout, spacing_factor * typical spacing of its messages)`` (the second
  term keeps a slow simulation, e.g. a real-time factor of 0.01, from looking dead). Before the
  first message of a swimmer nothing is stale: the planner is still ``waiting``.
* **restart**: an odom stamp earlier than the swimmer's last one (simulation time went
  backwards: a new simulation from t = 0). Every swimmer's last stamp is forgotten then (one
  simulation, one clock), so a fleet's restart counts once.
* **resumed**: messages again after ``stale``, with time going on (the same simulation, e.g.
  resumed after a pause) - unless the caller knows better: a simulation restarted fast can
  run past the old one's last time before its first message arrives, so the nodes also look
  for a new publisher in the ROS graph and then call :meth:`StateLiveness.declare_restart`.

Cycle summaries refresh the arrival time only: their stamp is the start of the cycle, earlier
than the latest odom sample by design.
"""

from __future__ import annotations

import math

__all__ = ["StateLiveness"]

_SPACING_WEIGHT = 0.1      # weight of a new gap in the moving average of message spacing


class StateLiveness:
    """Arrival watch over N swimmers' state messages.

    Parameters
    ----------
    swimmers : int
    stale_timeout : float
        s (wall clock, > 0): silence after which a swimmer that was heard from is stale.
    spacing_factor : float
        The timeout is at least this many typical message spacings (wall clock).

    Attributes
    ----------
    stale : bool
        True from :meth:`check` finding a silent swimmer until the next message.
    restarts : int
        Restarts detected (simulation time went backwards).
    restart_jump : (float, float) or None
        The last restart's stamps (s): the last one before it and the first after.
    stale_count : int
        Times the simulation went stale.
    """

    def __init__(self, swimmers: int, stale_timeout: float, spacing_factor: float = 5.0):
        if swimmers < 1:
            raise ValueError("StateLiveness needs at least one swimmer")
        self.stale_timeout = self._checked_timeout(stale_timeout)
        self.spacing_factor = float(spacing_factor)
        self.n = int(swimmers)
        self._wall: list[float | None] = [None] * self.n      # last arrival, s (wall)
        self._stamp: list[float | None] = [None] * self.n     # last odom stamp, s (sim)
        self._spacing: list[float] = [math.nan] * self.n      # typical wall gap, s
        self.stale = False
        self.stale_since: float | None = None                 # wall time of the last message
        self.restarts = 0
        self.stale_count = 0
        self.restart_jump: tuple[float, float] | None = None   # (last stamp, new stamp), s
        self._jump: tuple[float | None, float | None] = (None, None)   # of the last odom

    @staticmethod
    def _checked_timeout(value) -> float:
        value = float(value)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"stale_timeout must be finite and > 0 s, got {value!r}")
        return value

    def set_timeout(self, stale_timeout: float) -> None:
        """Change ``stale_timeout`` (s)."""
        self.stale_timeout = self._checked_timeout(stale_timeout)

    def timeout(self, swimmer: int) -> float:
        """The silence (s, wall clock) after which ``swimmer`` is stale."""
        spacing = self._spacing[swimmer]
        if math.isnan(spacing):
            return self.stale_timeout
        return max(self.stale_timeout, self.spacing_factor * spacing)

    def heard(self, swimmer: int, wall_time: float, stamp: float | None = None) -> str | None:
        """A state message of ``swimmer`` arrived at ``wall_time`` (s); ``stamp`` is an odom
        sample's simulation time (s), None for a cycle summary.

        Returns "restart" (the stamp went backwards), "resumed" (the first message after
        stale, time going on) or None.
        """
        i = int(swimmer)
        wall_time = float(wall_time)
        event = None
        if stamp is not None:
            stamp = float(stamp)
            last = self._stamp[i]
            self._jump = (last, stamp)
            if last is not None and stamp < last:
                event = "restart"
                self._forget(i)
            self._stamp[i] = stamp
        previous = self._wall[i]
        if previous is not None and not self.stale:
            gap = wall_time - previous
            old = self._spacing[i]
            self._spacing[i] = gap if math.isnan(old) else (
                (1.0 - _SPACING_WEIGHT) * old + _SPACING_WEIGHT * gap)
        self._wall[i] = wall_time
        if self.stale:
            self.stale = False
            self.stale_since = None
            event = event or "resumed"
        return event

    def _forget(self, swimmer: int):
        """A restart: count it, forget every swimmer's stamps and arrivals but this one's."""
        self.restarts += 1
        self.restart_jump = self._jump
        wall = self._wall[swimmer]
        self._stamp = [None] * self.n
        self._wall = [None] * self.n
        self._spacing = [math.nan] * self.n
        self._wall[swimmer] = wall

    def declare_restart(self, swimmer: int) -> None:
        """The message :meth:`heard` just reported as "resumed" came from a new simulation
        after all (known otherwise, e.g. a new publisher in the ROS graph: a simulation
        restarted fast runs past the old one's last time before its first message arrives)."""
        self._forget(int(swimmer))
        self._stamp[int(swimmer)] = self._jump[1]

    def silent_for(self, wall_time: float) -> float:
        """The longest silence (s) among the swimmers heard from; NaN before any message."""
        ages = [wall_time - w for w in self._wall if w is not None]
        return max(ages) if ages else math.nan

    def silent_swimmer(self, wall_time: float) -> int | None:
        """A swimmer silent for longer than its timeout (the longest), or None."""
        worst, worst_age = None, -math.inf
        for i, w in enumerate(self._wall):
            if w is None:
                continue
            age = wall_time - w
            if age > self.timeout(i) and age > worst_age:
                worst, worst_age = i, age
        return worst

    def check(self, wall_time: float) -> bool:
        """Look for silence at ``wall_time`` (s); True when the simulation just went stale."""
        if self.stale:
            return False
        i = self.silent_swimmer(wall_time)
        if i is None:
            return False
        self.stale = True
        self.stale_since = self._wall[i]
        self.stale_count += 1
        return True
