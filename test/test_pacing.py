"""Pacing on a recorder's progress (ROS-free credit window) and throttled repeat warnings.

The end-to-end checks (a paced recording holds every message, a SIGKILLed recorder, an extra
subscriber) are in test_sim_node.py; here the logic is driven by hand with explicit times.
"""

from __future__ import annotations

import pytest

from swimmer_sim.recording.pacing import FREE, PACED, SYNC_TIMEOUT, SYNCING, RecorderPacer
from swimmer_sim.throttle import RepeatThrottle

TOPICS = ("/odom", "/joint_states", "/cycle", "/clock")


def synced(window=10, timeout=2.0, recorded=None):
    pacer = RecorderPacer(TOPICS, window, timeout, now=0.0)
    assert pacer.credit(0.0) == 0 and pacer.state == SYNCING    # nothing before the sync
    assert pacer.on_progress("/recorder", recorded or dict.fromkeys(TOPICS, 0), True,
                             0.1) == PACED
    return pacer


def test_nothing_is_published_before_the_recorder_is_matched():
    pacer = RecorderPacer(TOPICS, 10, 2.0, now=0.0)
    assert pacer.credit(0.0) == 0
    assert pacer.on_progress("/recorder", dict.fromkeys(TOPICS, 0), False, 0.5) is None
    assert pacer.credit(0.6) == 0 and pacer.state == SYNCING
    assert pacer.on_progress("/recorder", dict.fromkeys(TOPICS, 0), True, 0.7) == PACED
    assert pacer.credit(0.7) == 10 and pacer.syncs == 1


def test_credit_is_the_window_minus_the_unrecorded_messages():
    pacer = synced(window=10)
    pacer.note_published({"/odom": 7, "/joint_states": 7, "/clock": 7, "/cycle": 1})
    assert pacer.ahead() == {"/odom": 7, "/joint_states": 7, "/cycle": 1, "/clock": 7}
    assert pacer.credit(0.2) == 3
    pacer.note_published({"/odom": 3, "/joint_states": 3, "/clock": 3})
    assert pacer.credit(0.3) == 0
    pacer.on_progress("/recorder", {"/odom": 6, "/joint_states": 4, "/cycle": 1, "/clock": 10},
                      True, 0.4)
    assert pacer.credit(0.4) == 4           # the slowest topic decides (joint_states: 6 ahead)


def test_a_sample_with_several_cycles_counts_them_all():
    pacer = synced(window=10)
    pacer.note_published({"/cycle": 4})
    # 3 cycles per sample: (10 - 4) // 3 = 2 samples on the cycle topic
    assert pacer.credit(0.2, {"/cycle": 3}) == 2


def test_what_was_recorded_before_the_sync_is_the_baseline():
    pacer = RecorderPacer(TOPICS, 10, 2.0, now=0.0)
    pacer.note_published({"/odom": 500})    # published before pacing knew the recorder
    pacer.on_progress("/recorder", {"/odom": 20, "/joint_states": 0, "/cycle": 0,
                                    "/clock": 33}, True, 0.1)
    assert pacer.ahead() == dict.fromkeys(TOPICS, 0) and pacer.credit(0.1) == 10


def test_only_the_topics_the_recorder_records_are_paced():
    pacer = RecorderPacer(TOPICS, 10, 2.0, now=0.0)
    pacer.on_progress("/recorder", {"/odom": 0, "/steer_status": 5}, True, 0.1)
    assert pacer.paced_topics == ("/odom",)
    pacer.note_published({"/odom": 4, "/clock": 400})
    assert pacer.credit(0.2) == 6


def test_a_recorder_of_none_of_the_topics_means_free_running_once():
    pacer = RecorderPacer(TOPICS, 10, 2.0, now=0.0)
    assert pacer.on_progress("/recorder", {"/other": 1}, True, 0.1) == FREE
    assert pacer.credit(0.2) is None
    for k in range(5):                      # its later progress does not start a sync again
        assert pacer.on_progress("/recorder", {"/other": 1}, True, 0.3 + k) is None
    assert pacer.fallbacks == 1


def test_silence_while_waiting_means_free_running_after_the_timeout():
    pacer = synced(window=5, timeout=2.0)
    pacer.note_published(dict.fromkeys(TOPICS, 5))
    assert pacer.credit(1.0) == 0           # waits from t = 1 s (last progress at 0.1 s)
    assert pacer.credit(2.9) == 0
    assert pacer.credit(3.1) is None and pacer.state == FREE and pacer.fallbacks == 1
    assert "no recorder progress" in pacer.reason
    pacer.note_published(dict.fromkeys(TOPICS, 1000))   # free: no limit
    assert pacer.credit(4.0) is None


def test_progress_resets_the_timeout():
    pacer = synced(window=5, timeout=2.0)
    pacer.note_published(dict.fromkeys(TOPICS, 5))
    assert pacer.credit(1.0) == 0
    pacer.on_progress("/recorder", dict.fromkeys(TOPICS, 0), True, 2.5)  # alive, slow
    assert pacer.credit(3.5) == 0 and pacer.state == PACED
    assert pacer.credit(4.6) is None        # 2.1 s after the last progress


def test_pacing_resumes_when_progress_comes_back():
    pacer = synced(window=5, timeout=1.0)
    pacer.note_published(dict.fromkeys(TOPICS, 5))
    pacer.credit(0.2)
    assert pacer.credit(1.5) is None        # silent for 1.4 s
    pacer.note_published(dict.fromkeys(TOPICS, 300))
    assert pacer.on_progress("/recorder", dict.fromkeys(TOPICS, 40), True, 2.0) == PACED
    assert pacer.syncs == 2 and pacer.credit(2.0) == 5   # a new baseline


def test_a_sync_that_does_not_complete_ends_in_free_running():
    pacer = RecorderPacer(TOPICS, 10, 1.0, now=0.0)
    recorded = dict.fromkeys(TOPICS, 0)
    assert pacer.credit(5.0) == 0           # the wait starts with the first refusal
    pacer.on_progress("/recorder", recorded, False, 6.0)   # the recorder, not matched
    assert pacer.credit(5.0 + SYNC_TIMEOUT - 0.1) == 0
    assert pacer.credit(5.1 + SYNC_TIMEOUT) is None and pacer.state == FREE
    t = 6.0 + SYNC_TIMEOUT
    assert pacer.on_progress("/recorder", recorded, False, t) is None   # still not matched
    assert pacer.on_progress("/recorder", recorded, True, t + 1) == PACED  # now it is
    assert pacer.fallbacks == 1 and pacer.syncs == 1


def test_a_new_recorder_starts_a_new_sync():
    pacer = synced(window=10)
    pacer.note_published(dict.fromkeys(TOPICS, 8))
    pacer.on_progress("/recorder", dict.fromkeys(TOPICS, 8), True, 0.2)
    assert pacer.on_progress("/recorder", dict.fromkeys(TOPICS, 2), False, 0.3) == SYNCING
    assert pacer.credit(0.3) == 0
    assert pacer.on_progress("/recorder", dict.fromkeys(TOPICS, 2), True, 0.4) == PACED
    assert pacer.credit(0.4) == 10
    assert pacer.on_progress("/other_recorder", dict.fromkeys(TOPICS, 0), False,
                             0.5) == SYNCING


@pytest.mark.parametrize("window, timeout", [(0, 1.0), (10, 0.0)])
def test_bad_settings_are_refused(window, timeout):
    with pytest.raises(ValueError):
        RecorderPacer(TOPICS, window, timeout, now=0.0)


def test_repeat_throttle_logs_once_per_period_with_the_count():
    throttle = RepeatThrottle(period=10.0)
    assert throttle.check("nan", 0.0) == 0
    assert [throttle.check("nan", t) for t in (1.0, 2.0, 9.9)] == [None] * 3
    assert throttle.check("negative", 5.0) == 0         # another key is its own
    assert throttle.check("nan", 10.0) == 3             # three suppressed since
    assert throttle.check("nan", 10.5) is None
    assert (throttle.logged, throttle.suppressed) == (3, 4)


def test_repeat_throttle_forgets_the_oldest_key_beyond_its_size():
    throttle = RepeatThrottle(period=10.0, max_keys=2)
    for key in ("a", "b", "c"):
        assert throttle.check(key, 0.0) == 0
    assert throttle.check("a", 1.0) == 0                # forgotten: logged again
    assert throttle.check("c", 1.0) is None


def test_repeat_throttle_warn_logs_through_the_logger_and_says_how_many_were_held():
    class Logger:
        lines: list[str] = []

        def warning(self, text):
            self.lines.append(text)

    logger = Logger()
    throttle = RepeatThrottle(period=60.0)
    assert throttle.warn(logger, "inf", "refused inf")
    assert not throttle.warn(logger, "inf", "refused inf")
    assert throttle.warn(logger, "nan", "refused nan")
    assert logger.lines == ["refused inf", "refused nan"]
    throttle._keys["inf"][0] -= 61.0                    # its period is over
    assert throttle.warn(logger, "inf", "refused inf")
    assert logger.lines[-1] == "refused inf (1 more like it in the last 60 s, not logged)"
