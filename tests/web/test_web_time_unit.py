"""The gateway's side of the time bar without a browser: the page's ``play``
messages parsed and checked, the playback helpers, and ``play`` through the
gateway to the real host loop with synthetic workers (a 3-D volume's refusal,
a series' reply, frames' ``step``)."""

from __future__ import annotations

import asyncio
import json
import struct

import aiohttp
import pytest

from cluster.client import Client
from cluster.service.local import LocalService
from cluster.style import View
from cluster.style.session import Session
from cluster.web import BackgroundGateway, GatewayConfig
from cluster.web.messages import PageError, page_hello, parse_page_message
from cluster.web.playback import PagePlayback, controls, only_time_moved, without_time
from cluster.web.sessions import session_input

pytestmark = pytest.mark.timeout(60)

TOKEN = "time-unit-token"


def play(**fields) -> str:
    return json.dumps({"type": "play", "n": 3, "t": 1.5, **fields})


def test_a_play_message_keeps_the_fields_it_gives():
    msg = parse_page_message(play(playing=True))
    assert msg["play"] == {"playing": True}
    msg = parse_page_message(
        play(playing=False, rate=2.5, mode="realtime", loop=False, steps=[2, 9])
    )
    assert msg["play"] == {
        "playing": False,
        "rate": 2.5,
        "mode": "realtime",
        "loop": False,
        "steps": [2, 9],
    }


@pytest.mark.parametrize(
    ("fields", "field", "says"),
    [
        ({}, "playing", "needs a field 'playing'"),
        ({"playing": "yes"}, "playing", "playing must be true or false"),
        ({"playing": True, "rate": 0}, "rate", "rate must be"),
        ({"playing": True, "rate": 241}, "rate", "(0, 240]"),
        ({"playing": True, "rate": True}, "rate", "rate must be"),
        ({"playing": True, "rate": "fast"}, "rate", "rate must be"),
        ({"playing": True, "mode": "skip"}, "mode", "mode must be one of steps, realtime"),
        ({"playing": True, "loop": 1}, "loop", "loop must be true or false"),
        ({"playing": True, "steps": [5, 2]}, "steps", "first <= last"),
        ({"playing": True, "steps": [0, -1]}, "steps", "steps must be"),
        ({"playing": True, "steps": [1]}, "steps", "steps must be"),
    ],
)
def test_a_bad_play_message_names_its_field(fields, field, says):
    with pytest.raises(PageError) as info:
        parse_page_message(play(**fields))
    assert info.value.request == "play" and info.value.field == field
    assert says in str(info.value)


def test_rate_infinity_is_refused_without_crashing_the_parser():
    text = '{"type": "play", "playing": true, "rate": Infinity}'
    with pytest.raises(PageError) as info:
        parse_page_message(text)
    assert info.value.field == "rate"


def test_only_time_moved_and_controls():
    view = {"eye": [0, 0, 2], "size": [64, 64], "time": 3}
    style = {"passes": 2}
    assert without_time(view) == {"eye": [0, 0, 2], "size": [64, 64]}
    assert only_time_moved((view, style), {**view, "time": 7}, style)
    assert not only_time_moved((view, style), {**view, "eye": [0, 1, 2]}, style)
    assert not only_time_moved((view, style), view, {"passes": 3})
    state = {"playing": True, "rate": 10.0, "mode": "steps", "loop": True, "steps": [0, 9]}
    assert controls({**state, "step": 4, "shown": 17}) == state
    assert controls(None) is None


def test_the_page_hello_carries_the_playback():
    hello = {"server": "s", "volume": {"steps": 4}, "playback": {"playing": False}}
    out = page_hello(hello, ["tone"], 90, "auto")
    assert out["type"] == "hello" and out["volume"] == {"steps": 4}
    assert out["playback"] == {"playing": False}
    assert out["presets"] == ["tone"] and out["quality"] == {"full": 90, "draft": "auto"}


# ---------------------------------------------------------------- through the gateway


async def _session(gw, texts):
    """Send ``texts`` after the hello; the JSON messages and frame headers that came back
    (until each text is answered and a frame has come)."""
    got: list[dict] = []
    url = f"ws://127.0.0.1:{gw.port}/ws?token={TOKEN}"
    async with aiohttp.ClientSession() as s, s.ws_connect(url) as ws:

        async def until(done):
            while not done():
                msg = await asyncio.wait_for(ws.receive(), 10)
                if msg.type == aiohttp.WSMsgType.BINARY:
                    (n,) = struct.unpack("<I", msg.data[:4])
                    head = json.loads(msg.data[4 : 4 + n])
                    got.append({"type": "frame", **head})
                    await ws.send_str(json.dumps({"type": "ack", "seq": head["seq"]}))
                elif msg.type == aiohttp.WSMsgType.TEXT:
                    got.append(json.loads(msg.data))
                else:
                    raise AssertionError(f"socket ended: {msg.type}")

        await until(lambda: any(m["type"] == "hello" for m in got))
        await ws.send_str(json.dumps({"type": "still"}))
        for text in texts:
            await ws.send_str(text)
        wanted = len(texts)
        await until(
            lambda: (
                sum(m["type"] in ("playback", "error") for m in got) >= wanted
                and any(m["type"] == "frame" for m in got)
            )
        )
        return got


def _gateway(steps):
    host = LocalService(delay_s=0.005, steps=steps)
    gw = BackgroundGateway(GatewayConfig(connect=host.endpoint, port=0, token=TOKEN))
    return host, gw


def test_play_on_a_3d_volume_is_refused_and_the_gateway_goes_on():
    host, gateway = _gateway(1)
    with host, gateway as gw:
        texts = ['{"type": "play"}', play(playing=True), play(playing=True, rate=-1)]
        got = asyncio.run(_session(gw, texts))
        hello = next(m for m in got if m["type"] == "hello")
        assert hello["volume"]["steps"] == 1 and hello["playback"]["playing"] is False
        errors = [m for m in got if m["type"] == "error"]
        assert all(e["request"] == "play" for e in errors)
        # The gateway's own checks answer at once; the host's refusal follows.
        mine = [(e["code"], e["field"]) for e in errors if e["code"] == "bad_message"]
        assert mine == [("bad_message", "playing"), ("bad_message", "rate")], errors
        (host_error,) = [e for e in errors if e["code"] == "bad_value"]
        assert host_error["field"] == "playing"
        assert "not a time series" in host_error["message"]
        assert host.service.player.playback.playing is False
        # Still serving: another page gets its hello and frames.
        again = asyncio.run(_session(gw, [play(playing=False)]))
        assert any(m["type"] == "frame" and m["step"] == 0 for m in again)


def test_play_on_a_series_answers_with_the_playback_and_frames_carry_the_step():
    host, gateway = _gateway(6)
    with host, gateway as gw:
        texts = [play(playing=False, rate=30, loop=False, steps=[2, 4])]
        got = asyncio.run(_session(gw, texts))
        (reply,) = [m for m in got if m["type"] == "playback"]
        assert reply["reply"] is True and isinstance(reply["version"], int)
        pb = reply["playback"]
        assert (pb["playing"], pb["rate"], pb["loop"], pb["steps"]) == (False, 30.0, False, [2, 4])
        assert pb["step"] == 2  # outside the range: seeks to its first step
        assert host.view.time == 2
        assert all("step" in m for m in got if m["type"] == "frame")


def test_a_session_of_a_step_the_volume_lacks_loads_step_0_and_says_so():
    doc = Session(view=View(time=5)).to_dict()
    out = session_input({"type": "session", "session": doc, "origin": "file s.json"}, None, 4)
    assert out["view"]["time"] == 0 and out["view_patch"] is False
    assert (
        out["note"] == "file s.json: its step 5 is not in this volume (steps 0..3): showing step 0"
    )
    out = session_input({"type": "session", "session": doc}, None, 1)
    assert out["view"]["time"] == 0 and "a 3-D volume has only step 0" in out["note"]
    kept = session_input({"type": "session", "session": doc}, None, 6)
    assert kept["view"]["time"] == 5 and kept["note"] == ""


def test_advanced_is_one_version_on_at_the_next_step_of_the_playback():
    player = PagePlayback(None, None, None, None)  # type: ignore[arg-type]
    hello = {"volume": {"steps": 6}, "view": {"time": 3}}
    state = {"playing": True, "rate": 10.0, "mode": "steps", "loop": True, "steps": [2, 4]}
    player.seen({**hello, "playback": state})

    def frame(version, step):
        return {"version": version, "step": step}

    assert player.advanced(frame(8, 4), 7)  # 3 -> 4
    assert player.advanced(frame(9, 2), 8)  # 4 -> 2: the loop wraps to the range's first
    assert not player.advanced(frame(11, 3), 9)  # two versions on: ask the host
    assert not player.advanced(frame(12, 3), 11)  # the same step: someone else's update
    assert not player.advanced(frame(13, 1), 12)  # elsewhere: a seek
    assert not player.advanced(frame(10, 2), 12)  # an older version moves nothing
    assert player.advanced(frame(13, 2), 12)  # 1 is outside [2, 4]: the next is 2
    player.seen({**hello, "playback": {**state, "loop": False}})
    assert player.advanced(frame(2, 4), 1)
    assert not player.advanced(frame(3, 2), 2)  # the end without loop: no next step
    player.seen({**hello, "playback": {**state, "playing": False}})
    assert not player.advanced(frame(2, 4), 1)  # paused: every version asks


def test_another_clients_style_reaches_a_page_while_the_series_plays():
    host, gateway = _gateway(8)
    with host, gateway as gw:

        async def go():
            url = f"ws://127.0.0.1:{gw.port}/ws?token={TOKEN}"
            async with aiohttp.ClientSession() as s, s.ws_connect(url) as ws:
                steps, states = [], []
                await ws.send_str(json.dumps({"type": "still"}))
                await ws.send_str(play(playing=True, rate=40))
                while len(set(steps)) < 4 or not states:
                    msg = await asyncio.wait_for(ws.receive(), 10)
                    if msg.type == aiohttp.WSMsgType.BINARY:
                        (n,) = struct.unpack("<I", msg.data[:4])
                        head = json.loads(msg.data[4 : 4 + n])
                        steps.append(head["step"])
                        await ws.send_str(json.dumps({"type": "ack", "seq": head["seq"]}))
                        if len(set(steps)) == 3:
                            with Client(host.endpoint) as c:
                                c.patch_style({"background": [0.25, 0.5, 0.75]})
                    elif json.loads(msg.data)["type"] == "state":
                        states.append(json.loads(msg.data))
                return states

        (state,) = asyncio.run(asyncio.wait_for(go(), 30))
        assert state["style"]["background"] == [0.25, 0.5, 0.75]
