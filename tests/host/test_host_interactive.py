"""Drafts, refinement passes and newest-wins through the real host loop (synthetic workers).

The synthetic workers draw a picture that encodes the frame command: red =
the jitter seed * 16, green = the state version, at the frame's (reduced)
size, so the tests can tell which frame is which and check the host's
running mean of still passes: pass k of a still shows red = 16 * mean(1..k).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator

import msgpack
import numpy as np
import pytest
import zmq

from cluster.client import Client, ClientError
from cluster.host.policy import Policy
from cluster.host.service import HostService
from cluster.host.state import State
from cluster.protocol import messages as P
from cluster.service.synthetic import SyntheticWorkers
from cluster.style import Style, View
from cluster.style.sampling import reduced_size
from testkit.hosting import running_host

pytestmark = pytest.mark.timeout(60)

SIZE = (32, 24)


def coded(view, style, command) -> np.ndarray:
    w, h = view.size
    q = command["quality"]
    img = np.ones((h, w, 4), np.float32)
    img[..., 0] = q["seed"] * 16 / 255
    img[..., 1] = (command["version"] % 256) / 255
    img[..., 2] = 0.0 if q["kind"] == "draft" else 1.0
    return img


@contextlib.contextmanager
def serving(policy: Policy, passes: int, delay_s: float = 0.01) -> Iterator[HostService]:
    state = State(Style(passes=passes), View.from_dict({"size": list(SIZE)}))
    with running_host(SyntheticWorkers(2, coded, delay_s=delay_s), state, policy) as svc:
        yield svc
    assert svc.result.get("rc") == 0


class Subscriber:
    """A raw DEALER subscription (any fields), frames decoded to RGB8."""

    def __init__(self, address: str, **fields) -> None:
        self.sock = zmq.Context.instance().socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.connect(address)
        self.sock.send_multipart(P.make_request(P.SUBSCRIBE, "sub", None, **fields))
        header, _ = self.receive()
        assert header["type"] == P.OK, header

    def receive(self, timeout_s: float = 10.0) -> tuple[dict, bytes | None]:
        assert self.sock.poll(int(timeout_s * 1000)), "no message from the host"
        return P.parse_reply(self.sock.recv_multipart())

    def frame(self) -> tuple[np.ndarray, dict]:
        header, payload = self.receive()
        assert header["type"] == P.FRAME, header
        return Client._decode(header, payload), header

    def until_final(self, version: int) -> list[tuple[np.ndarray, dict]]:
        got = []
        while True:
            image, header = self.frame()
            got.append((image, header))
            if header["version"] >= version and header["render"]["final"]:
                return got

    def close(self) -> None:
        self.sock.close()


def key(header: dict) -> tuple[int, int]:
    r = header["render"]
    return header["version"], (r["pass"] if r["quality"] == "still" else 0)


def test_drag_gets_drafts_then_the_refined_still():
    # A long idle gap makes "updates keep arriving" certain on a loaded machine.
    with serving(Policy(15, idle_gap_s=1.0), passes=3) as host:
        sub = Subscriber(host.address, encoding="raw")
        image, header = sub.frame()  # the state at subscribe time: idle, so a still
        assert header["render"]["quality"] == "still" and header["render"]["pass"] == 1
        with Client(host.address, timeout=10) as c:
            for i in range(8):
                last = c.patch_view({"eye": [0.1 * (i + 1), 0, 3]})["version"]
                time.sleep(0.03)
        frames = [(image, header), *sub.until_final(last)]
        keys = [key(h) for _, h in frames]
        assert keys == sorted(set(keys)), f"frames out of order: {keys}"
        drafts = [(im, h) for im, h in frames if h["render"]["quality"] == "draft"]
        assert drafts, "no draft while the view was moving"
        for im, h in drafts:
            r = h["render"]
            w, hh = reduced_size(*SIZE, r["ratio"])
            assert im.shape == (hh, w, 3) and (h["width"], h["height"]) == (w, hh)
            assert r["size"] == list(SIZE) and r["passes"] == 1 and not r["final"]
            assert im[0, 0, 1] == h["version"] and im[0, 0, 2] == 0  # its own version, a draft
        tail = [(im, h) for im, h in frames if h["version"] == last]
        passes = [(im, h) for im, h in tail if h["render"]["quality"] == "still"]
        assert [h["render"]["pass"] for _, h in passes] == [1, 2, 3]
        for k, (im, _) in enumerate(passes, start=1):
            assert im.shape == (SIZE[1], SIZE[0], 3)
            mean_seed = (k + 1) / 2  # seeds 1..k
            assert im[0, 0, 0] == round(16 * mean_seed), (k, im[0, 0])
        assert passes[-1][1]["render"]["final"]
        stats = Client(host.address, timeout=5).stats()
        assert stats["render"]["final"] and stats["policy"]["mode"] == "interactive"
        assert stats["policy"]["frames"]["draft"] >= 1 and stats["policy"]["frames"]["still"] >= 4
        sub.close()


def test_newest_wins_and_an_update_abandons_the_remaining_passes():
    passes = 8
    with serving(Policy(15, idle_gap_s=0.01), passes=passes, delay_s=0.05) as host:
        sub = Subscriber(host.address, encoding="raw")
        seen = [key(sub.frame()[1])]
        versions = []
        with Client(host.address, timeout=10) as c:
            for i in range(4):
                v = c.patch_view({"eye": [0.2 * (i + 1), 0, 3]})["version"]
                versions.append(v)
                while True:  # wait for pass 1 of this version, then move on at once
                    _, h = sub.frame()
                    seen.append(key(h))
                    if key(h) == (v, 1):
                        break
            seen += [key(h) for _, h in sub.until_final(versions[-1])]
        assert seen == sorted(set(seen)), f"a frame arrived out of order: {seen}"
        commands = host.workers.commands
        cmd_versions = [c["version"] for c in commands]
        assert cmd_versions == sorted(cmd_versions), "an older state was rendered after a newer"
        for v in versions[:-1]:
            done = [c["quality"]["pass_index"] for c in commands if c["version"] == v]
            assert max(done) < passes, f"version {v}: all passes rendered despite the update"
        last = [c["quality"] for c in commands if c["version"] == versions[-1]]
        still = [q["pass_index"] for q in last if q["kind"] == "still"]
        # Pass 1 is not rendered when a full-size draft of the version stands in for it.
        assert still in (list(range(1, passes + 1)), list(range(2, passes + 1))), still
        sub.close()


def test_frame_request_gets_the_final_still_even_while_the_view_moves():
    with serving(Policy(15, idle_gap_s=1.0), passes=3) as host:
        stop = threading.Event()

        def drag() -> None:
            with Client(host.address, timeout=10) as d:
                i = 0
                while not stop.is_set():
                    i += 1
                    d.patch_view({"eye": [0.01 * i, 0, 3]})
                    time.sleep(0.02)

        dragger = threading.Thread(target=drag, daemon=True)
        dragger.start()
        try:
            with Client(host.address, timeout=10) as c:
                time.sleep(0.1)
                before = c.hello()["version"]
                image, header = c.frame("raw", t=7.0)
                r = header["render"]
                assert r["final"] and r["quality"] == "still" and (r["pass"], r["passes"]) == (3, 3)
                assert header["version"] >= before and header["t"] == 7.0
                assert image.shape == (SIZE[1], SIZE[0], 3) and image[0, 0, 0] == 32
        finally:
            stop.set()
            dragger.join(timeout=10)


def test_draft_requests_at_a_level_and_the_hosts_choice():
    with serving(Policy(15), passes=2) as host:
        with Client(host.address, timeout=10) as c:
            render = {"quality": "draft", "ratio": 0.25, "spacing": 2}
            image, header = c.request(P.FRAME, encoding="raw", render=render)
            r = header["render"]
            assert (r["quality"], r["ratio"], r["spacing"], r["size"]) == (
                "draft",
                0.25,
                2.0,
                [32, 24],
            )
            assert image.shape == (6, 8, 3) and (header["width"], header["height"]) == (8, 6)
            q = host.workers.commands[-1]["quality"]
            assert (q["kind"], q["ratio"], q["spacing"]) == ("draft", 0.25, 2.0)
            image, header = c.request(P.FRAME, encoding="raw", render={"quality": "draft"})
            level = c.stats()["policy"]["level"]
            assert header["render"]["quality"] == "draft" and header["render"]["seed"] >= 1
            assert image.shape[1] == reduced_size(*SIZE, header["render"]["ratio"])[0]
            assert set(level) == {"ratio", "spacing"}
            hello = c.hello()
            assert hello["render"]["interactive_fps"] == 15 and 0.125 in hello["render"]["ratios"]


def test_bad_quality_ratio_and_pass_count_name_the_field_and_change_nothing():
    with serving(Policy(15), passes=2) as host:
        with Client(host.address, timeout=10) as c:
            before = c.hello()
            cases = [
                ({"quality": "preview"}, "render.quality"),
                ({"quality": "draft", "ratio": 0.3}, "render.ratio"),
                ({"quality": "draft", "spacing": 100}, "render.spacing"),
            ]
            for render, field in cases:
                with pytest.raises(ClientError) as info:
                    c.request(P.FRAME, encoding="raw", render=render)
                assert info.value.code == P.E_BAD_VALUE and info.value.field == field
                assert field in str(info.value)
            for passes in (0, 65, 2.5):
                with pytest.raises(ClientError) as info:
                    c.patch_style({"passes": passes})
                assert info.value.code == P.E_BAD_STYLE and "passes" in str(info.value)
            with pytest.raises(ClientError) as info:
                c.request(P.SUBSCRIBE, encoding="png", draft_quality=0)
            assert info.value.field == "draft_quality"
            after = c.hello()
            assert after["version"] == before["version"] and after["style"] == before["style"]
            image, header = c.frame("raw")  # still serving
            assert header["render"]["final"] and image.shape == (SIZE[1], SIZE[0], 3)


def test_drafts_use_the_subscriptions_draft_encoding():
    with serving(Policy(15, idle_gap_s=1.0), passes=1) as host:
        sub = Subscriber(host.address, encoding="png", draft_encoding="jpeg", draft_quality=40)
        _, header = sub.frame()
        assert header["encoding"] == "png" and header["render"]["quality"] == "still"
        with Client(host.address, timeout=10) as c:
            v = c.patch_view({"eye": [0.5, 0, 3]})["version"]
        frames = sub.until_final(v)
        draft = next(h for _, h in frames if h["render"]["quality"] == "draft")
        assert draft["encoding"] == "jpeg" and draft["quality"] == 40
        assert frames[-1][1]["encoding"] == "png"
        sub.close()


def test_fixed_mode_renders_every_frame_as_a_still():
    with serving(Policy(0), passes=2) as host:
        sub = Subscriber(host.address, encoding="raw")
        with Client(host.address, timeout=10) as c:
            for i in range(3):
                v = c.patch_view({"eye": [0.3 * (i + 1), 0, 3]})["version"]
        frames = sub.until_final(v)
        assert all(h["render"]["quality"] == "still" for _, h in frames)
        assert all(q["quality"]["kind"] == "still" for q in host.workers.commands)
        assert Client(host.address, timeout=5).stats()["policy"]["mode"] == "fixed"
        sub.close()


def test_raw_header_is_msgpack_with_the_render_map():
    """The render map is plain msgpack (other clients, the web gateway, decode it as is)."""
    with serving(Policy(0), passes=1) as host:
        sock = zmq.Context.instance().socket(zmq.DEALER)
        sock.setsockopt(zmq.LINGER, 0)
        sock.connect(host.address)
        sock.send_multipart(P.make_request(P.FRAME, 1, encoding="raw"))
        assert sock.poll(10000)
        header = msgpack.unpackb(sock.recv_multipart()[0], raw=False)
        assert header["render"]["size"] == list(SIZE) and header["render"]["final"] is True
        sock.close()


def test_a_full_size_draft_is_shown_again_as_still_pass_1():
    """A draft at ratio 1, spacing 1 with seed 1 samples exactly as still pass 1
    does, so the host shows it as pass 1 and renders only passes 2..N."""
    with serving(Policy(1.0, idle_gap_s=0.3), passes=3) as host:  # 1 fps: any level fits
        sub = Subscriber(host.address, encoding="raw")
        sub.frame()
        with Client(host.address, timeout=10) as c:
            v = c.patch_view({"eye": [0.4, 0, 3]})["version"]
        frames = [(im, h) for im, h in sub.until_final(v) if h["version"] == v]
        kinds = [(h["render"]["quality"], h["render"]["pass"]) for _, h in frames]
        assert kinds == [("draft", 1), ("still", 1), ("still", 2), ("still", 3)], kinds
        assert frames[0][1]["render"]["ratio"] == 1 and frames[0][1]["render"]["spacing"] == 1
        assert np.array_equal(frames[0][0][..., 0], frames[1][0][..., 0])  # the same pixels (red)
        rendered = [c["quality"] for c in host.workers.commands if c["version"] == v]
        assert [(q["kind"], q["pass_index"]) for q in rendered] == [
            ("draft", 1),
            ("still", 2),
            ("still", 3),
        ]
        assert frames[-1][0][0, 0, 0] == 32  # mean of seeds 1, 2, 3 (x 16)
        sub.close()
