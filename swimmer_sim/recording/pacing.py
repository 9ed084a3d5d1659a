"""Pacing a publisher on a recorder's progress: a credit window, ROS-free.

A reliable keep-last writer overwrites samples that its readers have not acknowledged once its
history (depth) is full, so a simulation that publishes faster than the recorder takes its
messages loses them for the bag. :class:`RecorderPacer` keeps the publisher at most ``window``
messages per topic ahead of what the recorder reports as recorded (its ``recorder_progress``,
:mod:`swimmer_sim.nodes.recorder`); with ``window`` below the writer's depth nothing can be
overwritten.

States (:attr:`RecorderPacer.state`):

- ``syncing``: nothing may be published until the recorder's progress shows every paced topic
  subscribed and matched (:meth:`RecorderPacer.on_progress` with ``ready=True``); then the
  counts of both ends are taken as the baseline (what was published before is not expected in
  the bag) and the state is ``paced``. At start nothing has been published yet, so the bag
  holds everything from the first message.
- ``paced``: :meth:`RecorderPacer.credit` is how many more samples may be published now.
- ``free``: no limit. Entered when the recorder's progress stops for ``timeout`` wall seconds
  while the publisher waits (a SIGKILLed recorder stays matched in DDS until its lease expires,
  so nothing else would tell), after :data:`SYNC_TIMEOUT` s of syncing, or when the recorder
  records none of the paced topics. After a silence, the next progress message starts a new
  sync (from the counts at that moment); after a failed sync, a progress message that shows
  the paced topics matched, or one from a recorder of another name.

A progress message from a recorder of another name, or with a count that went down (a new
recorder), also starts a new sync.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

__all__ = ["RecorderPacer", "SYNCING", "PACED", "FREE", "SYNC_TIMEOUT"]

SYNCING, PACED, FREE = "syncing", "paced", "free"
#: Wall seconds a sync may take (at least; ``timeout`` if longer): the recorder subscribing and
#: matching, which on a loaded machine takes seconds.
SYNC_TIMEOUT = 20.0


class RecorderPacer:
    """Credit window of one publisher on one recorder's progress.

    Parameters
    ----------
    topics : the publisher's topics (absolute names, as the recorder reports them).
    window : messages per topic the publisher may be ahead of the recorded count (>= 1; keep it
        below the writer's history depth).
    timeout : wall seconds without progress while waiting before :data:`FREE` (> 0).
    now : wall time of creation, s (monotonic).
    """

    def __init__(self, topics: Iterable[str], window: int, timeout: float, now: float):
        self.topics = tuple(topics)
        self.window = int(window)
        self.timeout = float(timeout)
        if self.window < 1:
            raise ValueError(f"window must be >= 1, got {window!r}")
        if not self.timeout > 0:
            raise ValueError(f"timeout must be > 0, got {timeout!r}")
        self.state = SYNCING
        self.published: dict[str, int] = dict.fromkeys(self.topics, 0)
        self.recorded: dict[str, int] = {}
        self.recorder = ""                 # the recorder's name (its progress message's)
        self.paced_topics: tuple[str, ...] = ()
        self._base_published: dict[str, int] = {}
        self._base_recorded: dict[str, int] = {}
        self._waiting_since: float | None = None   # out of credit (or syncing) since when
        self._last_progress = now
        self.syncs = 0                     # times a sync completed
        self.fallbacks = 0                 # times the pacer went free (after a timeout)
        self.reason = ""                   # why the last state change happened
        self._silenced = False             # free because the progress stopped
        self.longest_silence = 0.0         # longest wall time between two progress messages
        #                                    while paced

    # ------------------------------------------------------------------ inputs
    def note_published(self, counts: Mapping[str, int]) -> None:
        """Count messages just published, by topic."""
        published = self.published
        for topic, n in counts.items():
            if topic in published:
                published[topic] += n

    def on_progress(self, recorder: str, recorded: Mapping[str, int], ready: bool,
                    now: float) -> str | None:
        """Take a progress message: the recorder's name, its recorded count per topic (every
        topic it records, absolute names) and whether every paced topic is subscribed and
        matched at both ends (the caller's check). Returns the new state when it changed."""
        if self.state == PACED:
            self.longest_silence = max(self.longest_silence, now - self._last_progress)
        self._last_progress = now
        previous = self.state
        if self.state == PACED and (recorder != self.recorder or any(
                recorded.get(t, 0) < self.recorded.get(t, 0) for t in self.paced_topics)):
            self._start_sync(now, f"a new recorder {recorder}")
        elif self.state == FREE and any(t in recorded for t in self.topics) and (
                self._silenced or recorder != self.recorder or ready):
            # Progress again after a silence, another recorder, or the one of a failed sync
            # now matched: pace again. (Not a sync bound to fail again: it would warn each
            # time.)
            self._start_sync(now, f"progress from {recorder}")
        self.recorder = recorder
        self.recorded = dict(recorded)
        if self.state == SYNCING:
            paced = tuple(t for t in self.topics if t in recorded)
            if not paced:
                self._go_free(f"{recorder} records none of {', '.join(self.topics)}")
            elif ready:
                self.paced_topics = paced
                self._base_published = {t: self.published[t] for t in paced}
                self._base_recorded = {t: int(recorded[t]) for t in paced}
                self.state = PACED
                self.syncs += 1
                self._waiting_since = None
                self.reason = f"recording by {recorder}: {', '.join(paced)}"
        return self.state if self.state != previous else None

    # ------------------------------------------------------------------ outputs
    def ahead(self) -> dict[str, int]:
        """Per paced topic: messages published since the sync and not yet recorded."""
        return {t: (self.published[t] - self._base_published[t])
                - (self.recorded.get(t, 0) - self._base_recorded[t]) for t in self.paced_topics}

    def credit(self, now: float, per_sample: Mapping[str, int] | None = None) -> int | None:
        """Samples that may be published now (None: no limit), each sample publishing at most
        ``per_sample[topic]`` messages of a topic (default 1). Out of credit for ``timeout``
        s without progress (or syncing that long), the pacer goes :data:`FREE` (None)."""
        if self.state == FREE:
            return None
        if self.state == SYNCING:
            credit = 0
        else:
            ahead = self.ahead()
            credit = min((self.window - ahead[t]) // max(1, int((per_sample or {}).get(t, 1)))
                         for t in self.paced_topics)
        if credit > 0:
            self._waiting_since = None
            return credit
        # The timeouts count from the first refusal of credit: a node that did not ask
        # (paused) has not waited.
        if self._waiting_since is None:
            self._waiting_since = now
        if self.state == SYNCING and now - self._waiting_since > max(self.timeout,
                                                                     SYNC_TIMEOUT):
            self._go_free(f"{self.recorder or 'no recorder'} did not record the paced "
                          f"topics within {max(self.timeout, SYNC_TIMEOUT):g} s")
            return None
        if (self.state == PACED
                and now - max(self._waiting_since, self._last_progress) > self.timeout):
            self._go_free(f"no recorder progress for {self.timeout:g} s while "
                          f"{max(ahead.values())} messages ahead", silenced=True)
            return None
        return 0

    def describe(self) -> str:
        if self.state == PACED:
            return f"paced on {self.recorder}, ahead {self.ahead()}"
        return f"{self.state} ({self.reason})" if self.reason else self.state

    # ------------------------------------------------------------------ transitions
    def _start_sync(self, now: float, reason: str) -> None:
        self.state = SYNCING
        self.paced_topics = ()
        self._waiting_since = None
        self.reason = reason

    def _go_free(self, reason: str, silenced: bool = False) -> None:
        self._silenced = silenced
        self.state = FREE
        self.paced_topics = ()
        self._waiting_since = None
        self.fallbacks += 1
        self.reason = reason
