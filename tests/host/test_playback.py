"""Playback of a time series on the host (cluster/host/playback.py), on a clock the test sets."""

from __future__ import annotations

import pytest

from cluster.host.playback import Playback
from cluster.protocol.errors import ProtocolError
from cluster.protocol.playback import play_request

ALL = set(range(100))


def _play(pb, now=0.0, current=0, **fields):
    return pb.request(play_request({"playing": True, **fields}), current, now)


def test_steps_mode_advances_one_step_per_period_in_order():
    pb = Playback(6)
    _play(pb, rate=10, loop=False)
    assert pb.next_step(0, 0.05, ALL) is None  # not due yet
    shown, now, current = [], 0.0, 0
    while pb.playing and now < 5:
        now += 0.01
        step = pb.next_step(current, now, ALL)
        if step is not None:
            shown.append((round(now, 2), step))
            current = step
    assert [s for _, s in shown] == [1, 2, 3, 4, 5]
    assert [t for t, _ in shown] == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5], abs=0.011)
    assert not pb.playing  # the end without loop: paused on the last step
    state = pb.state(current, now)
    assert state["shown"] == 6 and state["skipped"] == 0 and state["waited"] == 0


def test_steps_mode_waits_for_a_step_not_held_and_never_skips_it():
    pb = Playback(5)
    _play(pb, rate=10, loop=False)
    assert pb.next_step(0, 0.1, {0, 2, 3}) is None  # step 1 late: wait
    assert pb.next_step(0, 0.2, {0, 2, 3}) is None
    assert pb.waited == 1  # one late step, however long
    assert pb.next_step(0, 0.7, {1, 2}) == 1
    # a late step restarts the clock: no burst to catch up
    assert pb.next_step(1, 0.75, ALL) is None
    assert pb.next_step(1, 0.81, ALL) == 2
    assert pb.skipped == 0


def test_a_stale_view_of_the_held_steps_counts_no_wait():
    pb = Playback(5)
    _play(pb, rate=10)
    assert pb.next_step(0, 0.1, set(), late=False) is None
    assert pb.waited == 0
    assert pb.next_step(0, 0.1, {1}) == 1


def test_loop_wraps_inside_the_range():
    pb = Playback(10)
    seek = _play(pb, current=0, rate=10, steps=[3, 5], loop=True)
    assert seek == 3  # outside the range: start at its first step
    steps, current, now = [], 3, 0.0
    for _ in range(5):
        now += 0.1
        current = pb.next_step(current, now, ALL)
        steps.append(current)
    assert steps == [4, 5, 3, 4, 5]
    assert pb.window(5, now) == [3, 4]  # what the workers read next, in playback order


def test_realtime_skips_what_is_late_and_says_which():
    pb = Playback(10)
    _play(pb, rate=10, mode="realtime", loop=False)
    assert pb.next_step(0, 0.1, ALL) == 1
    # at 0.45 s wall-clock time has reached step 4; 2 and 3 are passed over
    assert pb.next_step(1, 0.45, ALL) == 4
    assert pb.skipped == 2 and list(pb.skipped_steps) == [2, 3]
    # the due step is not held: the furthest held one up to it
    assert pb.next_step(4, 0.72, {5, 6, 9}) == 6
    assert list(pb.skipped_steps) == [2, 3, 5]
    # nothing held up to the due step: wait (counted once)
    assert pb.next_step(6, 0.81, {9}) is None and pb.waited == 1


def test_realtime_window_starts_where_time_has_reached_and_ends_at_the_last_step():
    pb = Playback(8)
    _play(pb, rate=10, mode="realtime", loop=False)
    assert pb.window(0, 0.0) == [1, 2, 3, 4, 5, 6, 7]
    assert pb.window(0, 0.35)[:2] == [3, 4]
    # long past the end: the last step is still to be shown, so it is still wanted
    assert pb.window(0, 9.0) == [7]
    assert pb.next_step(0, 9.0, {7}) == 7
    assert pb.next_step(7, 9.2, ALL) is None and not pb.playing


def test_paused_wants_nothing_and_advances_nothing():
    pb = Playback(5)
    assert pb.window(0, 1.0) == [] and pb.next_step(0, 1.0, ALL) is None
    _play(pb, rate=10)
    pb.request(play_request({"playing": False}), 0, 0.05)
    assert not pb.playing and pb.due_in(1.0) is None and pb.window(0, 1.0) == []


def test_a_seek_while_playing_goes_on_from_there():
    pb = Playback(10)
    _play(pb, rate=10)
    pb.seeked(7, 0.03)
    assert pb.next_step(7, 0.1, ALL) is None  # due 0.1 s after the seek
    assert pb.next_step(7, 0.14, ALL) == 8


def test_rate_and_mode_change_while_playing():
    pb = Playback(10)
    _play(pb, rate=10)
    pb.request(play_request({"playing": True, "rate": 2}), 0, 0.05)
    assert pb.next_step(0, 0.3, ALL) is None and pb.next_step(0, 0.56, ALL) == 1
    state = pb.state(1, 0.56)
    assert state["rate"] == 2 and state["playing"] and state["steps"] == [0, 9]


def test_a_3d_volume_has_nothing_to_play():
    pb = Playback(1, "'phantom'")
    with pytest.raises(ProtocolError, match="'phantom' is not a time series") as info:
        _play(pb)
    assert info.value.field == "playing" and not pb.playing


def test_steps_outside_the_series_change_nothing():
    pb = Playback(6)
    with pytest.raises(ProtocolError, match=r"steps must lie in 0..5, got \[2, 6\]") as info:
        _play(pb, steps=[2, 6], rate=3)
    assert info.value.field == "steps"
    assert not pb.playing and pb.rate == 10 and (pb.first, pb.last) == (0, 5)


@pytest.mark.parametrize(
    ("fields", "field"),
    [
        ({}, "playing"),
        ({"playing": "yes"}, "playing"),
        ({"playing": True, "rate": 0}, "rate"),
        ({"playing": True, "rate": -1}, "rate"),
        ({"playing": True, "rate": 1000}, "rate"),
        ({"playing": True, "rate": True}, "rate"),
        ({"playing": True, "mode": "fast"}, "mode"),
        ({"playing": True, "loop": 1}, "loop"),
        ({"playing": True, "steps": [5, 2]}, "steps"),
        ({"playing": True, "steps": [1]}, "steps"),
        ({"playing": True, "steps": [-1, 2]}, "steps"),
        ({"playing": True, "steps": [0.5, 2]}, "steps"),
    ],
)
def test_bad_play_fields_name_the_field(fields, field):
    with pytest.raises(ProtocolError) as info:
        play_request(fields)
    assert info.value.field == field and info.value.code == "bad_value"


def test_realtime_late_by_laps_skips_each_step_once_and_never_shows_the_current_as_new():
    pb = Playback(12)
    pb.request(play_request({"playing": True, "rate": 20, "mode": "realtime", "loop": True,
                             "steps": [2, 9]}), 4, 0.0)  # fmt: skip
    # 0.41 s at 20 steps/s is past a whole lap of 8; only step 4 (shown) is held
    assert pb.next_step(4, 0.41, {4}) is None and pb.shown == 1
    assert pb.next_step(4, 0.42, {4, 6}) == 6
    assert len(pb.skipped_steps) == len(set(pb.skipped_steps)) <= 8


def test_the_last_step_ends_playing_at_once():
    for mode in ("steps", "realtime"):
        pb = Playback(3)
        _play(pb, rate=10, mode=mode, loop=False)
        assert pb.next_step(0, 0.1, ALL) == 1 and pb.playing
        assert pb.next_step(1, 0.2, ALL) == 2
        assert not pb.playing, mode


def test_play_at_the_last_step_without_loop_starts_over():
    pb = Playback(4)
    assert _play(pb, current=3, loop=False) == 0
    pb = Playback(4)
    assert _play(pb, current=3, loop=True) is None  # a loop goes on to the first step
