"""Frames of their own style or view (preset thumbnails, captures) and the draft JPEG rule,
through the real host loop with synthetic workers."""

from __future__ import annotations

import numpy as np
import pytest
import zmq

from cluster.client import Client, ClientError
from cluster.host.overrides import MAX_WAITING_PER_CLIENT
from cluster.host.policy import Policy
from cluster.host.state import State
from cluster.protocol import messages as P
from cluster.protocol.quality import draft_jpeg_quality
from cluster.service.local import phantom_meta
from cluster.service.synthetic import SyntheticWorkers
from cluster.style import Style, View
from testkit.hosting import running_host

pytestmark = pytest.mark.timeout(60)


class Subscriber:
    """A raw DEALER subscription (any fields), frames decoded to RGB8."""

    def __init__(self, address: str, **fields) -> None:
        self.sock = zmq.Context.instance().socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.connect(address)
        self.sock.send_multipart(P.make_request(P.SUBSCRIBE, "sub", None, **fields))
        assert self.header()["type"] == P.OK

    def header(self) -> dict:
        assert self.sock.poll(10_000), "no message from the host"
        header, payload = P.parse_reply(self.sock.recv_multipart())
        self.image = None if payload is None else Client._decode(header, payload)
        return header

    def until_final(self, version: int) -> list[dict]:
        got = []
        while not got or got[-1]["version"] < version or not got[-1]["render"]["final"]:
            got.append(self.header())
        return got


def by_style(view, style, command) -> np.ndarray:
    """Red = the background's red (so a frame shows which style drew it); green = the seed."""
    w, h = view.size
    img = np.ones((h, w, 4), np.float32)
    img[..., 0] = style.background[0]
    img[..., 1] = command["quality"]["seed"] * 16 / 255
    img[..., 2] = 0.5
    return img


def test_rule_gives_small_drafts_a_high_quality_and_large_ones_less():
    assert draft_jpeg_quality(64 * 64) == draft_jpeg_quality(128 * 128) == 90
    assert draft_jpeg_quality(256 * 256) == 80
    assert draft_jpeg_quality(512 * 512) == 70
    assert draft_jpeg_quality(4096 * 4096) == 60  # the floor
    sizes = [32, 100, 128, 200, 300, 500, 700, 1024, 2048]
    qs = [draft_jpeg_quality(n * n) for n in sizes]
    assert qs == sorted(qs, reverse=True)  # never more for more pixels


def test_subscribe_takes_auto_draft_quality_only_for_drafts():
    r = P.parse_request(P.make_request(P.SUBSCRIBE, 1, draft_quality="auto"))
    assert r.body["draft_quality"] == "auto"
    for key in ("quality", "draft_quality"):
        bad = "best" if key == "draft_quality" else "auto"
        with pytest.raises(P.ProtocolError) as info:
            P.parse_request(P.make_request(P.SUBSCRIBE, 1, **{key: bad}))
        assert info.value.field == key and info.value.code == P.E_BAD_VALUE


def test_frame_override_fields_are_checked():
    r = P.parse_request(P.make_request(P.FRAME, 1, style="preset:plain", view={"size": [8, 8]}))
    assert r.body["override"] == {"style": "preset:plain", "view": {"size": [8, 8]}}
    assert "override" not in P.parse_request(P.make_request(P.FRAME, 1)).body
    cases = [
        ({"style": 5}, P.E_BAD_MESSAGE, "style"),
        ({"style": "plain"}, P.E_BAD_STYLE, "style"),
        ({"view": [1, 2]}, P.E_BAD_MESSAGE, "view"),
        ({"view": {}, "render": {"quality": "draft"}}, P.E_BAD_VALUE, "render.quality"),
    ]
    for fields, code, field in cases:
        with pytest.raises(P.ProtocolError) as info:
            P.parse_request(P.make_request(P.FRAME, 1, **fields))
        assert (info.value.code, info.value.field) == (code, field), fields


def test_override_frame_leaves_the_shared_state_and_subscribers_alone():
    state = State(Style(passes=2), View.from_dict({"size": [40, 30]}), phantom_meta())
    workers = SyntheticWorkers(2, by_style, delay_s=0.005)
    with running_host(workers, state, Policy(0)) as host:
        sub = Subscriber(host.address, encoding="raw")
        sub.until_final(0)
        first = sub.image
        with Client(host.address, timeout=10) as c:
            before = c.hello()
            other = Style(passes=3, background=(0.2, 0.0, 0.0)).to_dict()
            image, header = c.frame("raw", style=other, view={"size": [12, 10]})
            assert header["override"] is True and header["render"]["final"]
            assert header["render"]["passes"] == 3 and header["version"] == before["version"]
            assert image.shape == (10, 12, 3)
            assert image[0, 0, 0] == 51 and first[0, 0, 0] == 255  # the override's style
            # green = 16 * mean(seeds 1..3): the mean of all three passes
            assert abs(int(image[0, 0, 1]) - 32) <= 1
            after = c.hello()
            assert after["version"] == before["version"]
            assert after["style"] == before["style"] and after["view"] == before["view"]
            # The next ordinary frame is drawn with the shared style again.
            plain, h = c.frame("raw")
            assert plain.shape == (30, 40, 3) and "override" not in h
            assert np.array_equal(plain, first)
            # A preset by name; a refused style or view changes nothing.
            image, header = c.frame("raw", style="preset:plain", view={"size": [8, 8]})
            assert header["override"] and image.shape == (8, 8, 3)
            with pytest.raises(ClientError) as info:
                c.frame("raw", style="preset:no-such-preset")
            assert info.value.code == P.E_BAD_STYLE
            with pytest.raises(ClientError) as info:
                c.frame("raw", view={"size": [0, 8]})
            assert info.value.code == P.E_BAD_VIEW and "size" in str(info.value)
            assert c.hello()["version"] == before["version"]
        # The subscriber saw no override frame.
        assert sub.sock.poll(300) == 0
        sub.sock.close()
    assert host.result.get("rc") == 0


def test_auto_draft_quality_follows_each_drafts_pixels():
    state = State(Style(passes=1), View.from_dict({"size": [256, 128]}))
    workers = SyntheticWorkers(2, by_style, delay_s=0.005)
    with running_host(workers, state, Policy(15, idle_gap_s=1.0)) as host:
        sub = Subscriber(host.address, encoding="png", draft_encoding="jpeg", draft_quality="auto")
        sub.header()
        with Client(host.address, timeout=10) as c:
            v = c.patch_view({"eye": [0.5, 0, 3]})["version"]
        frames = sub.until_final(v)
        drafts = [h for h in frames if h["render"]["quality"] == "draft"]
        assert drafts
        for h in drafts:
            assert h["encoding"] == "jpeg"
            assert h["quality"] == draft_jpeg_quality(h["width"] * h["height"])
        assert frames[-1]["encoding"] == "png"
        sub.sock.close()


def test_overrides_render_a_pass_per_step_and_each_client_has_a_few_waiting():
    """A long override does not stop the host answering; a flood of them is refused."""
    state = State(Style(passes=1), View.from_dict({"size": [16, 16]}), phantom_meta())
    workers = SyntheticWorkers(2, by_style, delay_s=0.05)  # 50 ms a pass
    with running_host(workers, state, Policy(0)) as host:
        flood = zmq.Context.instance().socket(zmq.DEALER)
        flood.setsockopt(zmq.LINGER, 0)
        flood.connect(host.address)
        many = Style(passes=20).to_dict()  # 20 passes: about a second each
        for i in range(MAX_WAITING_PER_CLIENT + 3):
            flood.send_multipart(P.make_request(P.FRAME, i, None, encoding="raw", style=many))
        refused = []
        while len(refused) < 3:
            assert flood.poll(10_000), "the host did not refuse the extra overrides"
            header, _ = P.parse_reply(flood.recv_multipart())
            assert header["type"] == P.ERROR and header["code"] == P.E_BAD_VALUE
            refused.append(header["id"])
        assert sorted(refused) == list(range(MAX_WAITING_PER_CLIENT, MAX_WAITING_PER_CLIENT + 3))
        # While the waiting overrides render, pass by pass, the host still answers.
        with Client(host.address, timeout=5) as c:
            for _ in range(3):
                assert c.hello()["version"] == 0
        flood.close()
