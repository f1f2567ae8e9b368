"""The real host playing a pretend time series (synthetic workers, no MPI), through a client."""

from __future__ import annotations

import time

import pytest

from cluster.client import Client, ClientError
from cluster.service.local import LocalService

STEPS = 12


@pytest.fixture
def local():
    with LocalService(steps=STEPS, load_s=0.002) as service:
        yield service


def _until(client, done, timeout_s=20.0):
    """Pushed frames until ``done(frame, playback)``; the frames seen."""
    frames = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        frames.append(client.next_stream_frame())
        playback = client.stats()["playback"]
        if done(frames[-1], playback):
            return frames, playback
    raise AssertionError(f"not done in {timeout_s} s: steps {[f.header['step'] for f in frames]}")


def _steps(local):
    """The step of every frame command the workers got, in order."""
    return [c["view"]["time"] for c in local.workers.commands]


def test_a_play_shows_every_step_in_order_as_drafts_then_refines_the_last(local):
    with Client(local.endpoint) as client:
        client.subscribe("raw")
        reply = client.request("play", playing=True, rate=40, loop=False)
        assert reply["playback"]["playing"] and reply["playback"]["steps"] == [0, STEPS - 1]
        frames, playback = _until(
            client, lambda f, p: not p["playing"] and f.quality.final and f.header["step"] == 11
        )
    steps = _steps(local)
    assert steps == sorted(steps) and set(steps) == set(range(STEPS))
    assert playback["shown"] == STEPS and playback["skipped"] == 0
    # while playing every frame is a draft; the still comes once it stops
    playing = [c for c in local.workers.commands if 0 < c["view"]["time"] < STEPS - 1]
    assert len(playing) >= STEPS - 2
    assert all(c["quality"]["kind"] == "draft" for c in playing)
    assert frames[-1].header["render"]["final"]


def test_steps_mode_waits_for_a_slow_step_and_realtime_skips_it(local):
    local.workers.slow_steps[5] = 0.6
    with Client(local.endpoint) as client:
        client.subscribe("raw")
        client.request("play", playing=True, rate=30, loop=False)
        _, playback = _until(client, lambda f, p: not p["playing"])
        assert playback["waited"] >= 1 and playback["skipped"] == 0
        assert 5 in _steps(local)
        client.patch_view({"time": 0})
        local.workers.commands.clear()
        client.request("play", playing=True, rate=30, mode="realtime")
        _, playback = _until(client, lambda f, p: not p["playing"])
    assert 5 in playback["skipped_steps"] and playback["skipped"] >= 1
    steps = _steps(local)
    assert 5 not in steps and steps == sorted(steps) and steps[-1] == STEPS - 1


def test_a_style_edit_while_playing_shows_in_the_next_frame_and_play_goes_on(local):
    with Client(local.endpoint) as client:
        client.subscribe("raw")
        client.request("play", playing=True, rate=20, loop=True)
        _until(client, lambda f, p: f.header["step"] >= 2)
        reply = client.patch_style({"sets": [{"silhouette": {"width": 0.05}}]})
        frames, playback = _until(client, lambda f, p: f.header["version"] >= reply["version"])
        edited = frames[-1]
        assert playback["playing"]
        later, _ = _until(client, lambda f, p: f.header["step"] != edited.header["step"])
        assert later[-1].header["version"] > reply["version"]  # time moved on, edit kept
        assert local.style.sets[0].silhouette.width == 0.05
        client.request("play", playing=False)


def test_bad_requests_while_playing_are_refused_and_play_goes_on(local):
    with Client(local.endpoint) as client:
        client.subscribe("raw")
        client.request("play", playing=True, rate=20, loop=True)
        _until(client, lambda f, p: f.header["step"] >= 1)
        for fields, field in (
            ({"playing": True, "rate": 0}, "rate"),
            ({"playing": True, "steps": [0, STEPS]}, "steps"),
            ({"playing": True, "mode": "fast"}, "mode"),
        ):
            with pytest.raises(ClientError) as info:
                client.request("play", **fields)
            assert info.value.field == field
        outside = r"time index 12 is outside the series \(steps 0 \.\. 11\)"
        with pytest.raises(ClientError, match=outside):
            client.patch_view({"time": STEPS})
        playback = client.stats()["playback"]
        assert playback["playing"] and playback["rate"] == 20 and playback["mode"] == "steps"
        step = playback["step"]
        _until(client, lambda f, p: p["step"] != step)


def test_a_seek_while_playing_goes_on_from_the_new_step(local):
    with Client(local.endpoint) as client:
        client.subscribe("raw")
        client.request("play", playing=True, rate=20, loop=False)
        _until(client, lambda f, p: f.header["step"] >= 1)
        client.patch_view({"time": 8})
        frames, _ = _until(client, lambda f, p: not p["playing"])
    after = [f.header["step"] for f in frames if f.header["step"] >= 8]
    assert after[0] == 8 and after == sorted(after) and after[-1] == STEPS - 1


def test_a_3d_volume_refuses_play_and_frames_say_step_0():
    with LocalService() as local, Client(local.endpoint) as client:
        hello = client.hello()
        assert hello["volume"]["steps"] == 1 and hello["volume"]["times"] == [0.0]
        with pytest.raises(ClientError, match="is not a time series") as info:
            client.request("play", playing=True)
        assert info.value.field == "playing"
        _, header = client.frame("raw")
        assert header["step"] == 0 and not client.stats()["playback"]["playing"]


def test_an_unreadable_step_is_skipped_the_service_goes_on_and_says_why(local):
    local.workers.bad_steps[6] = "prepared series 'x.h5' is damaged: cannot read brick 0 of step 6"
    with Client(local.endpoint) as client:
        client.subscribe("raw")
        client.request("play", playing=True, rate=40, loop=False)
        frames, playback = _until(client, lambda f, p: not p["playing"])
        shown = [f.header["step"] for f in frames]
        assert 6 not in shown and shown[-1] == STEPS - 1 and shown == sorted(shown)
        assert 6 in playback["skipped_steps"] and "damaged" in playback["unreadable"]["6"]
        # a seek to it is refused, naming the field; the view stays where it was
        with pytest.raises(ClientError, match="time 6: that step cannot be read") as info:
            client.patch_view({"time": 6})
        assert info.value.field == "time" and client.hello()["view"]["time"] == STEPS - 1


def test_a_step_found_unreadable_by_a_frame_goes_back_to_the_last_good_one(local):
    local.workers.bad_steps[3] = "cannot read brick 1 of step 3"
    local.workers.prefetch = 0  # nothing read ahead: the frame of step 3 finds it
    with Client(local.endpoint) as client:
        client.subscribe("raw")
        client.patch_view({"time": 2})
        _until(client, lambda f, p: f.header["step"] == 2 and f.quality.final)
        client.patch_view({"time": 3})  # accepted: nobody knew yet
        frames, _ = _until(client, lambda f, p: "3" in p["unreadable"] and f.quality.final)
        assert all(f.header["step"] != 3 for f in frames)
        assert client.hello()["view"]["time"] == 2 and client.stats()["internal_errors"] == 0
