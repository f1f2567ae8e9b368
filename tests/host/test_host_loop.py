"""The host loop over real ZeroMQ sockets, with synthetic in-process workers.

``SyntheticWorkers`` replace the MPI job (same frame commands, same reports)
and draw a deterministic picture of the command (so a frame can be checked
against the view it claims to show), which makes coalescing, versions,
several clients, slow subscribers and error replies testable in one process
in a second.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import zmq

from cluster.client import Client, ClientError
from cluster.host.policy import Policy
from cluster.host.state import State
from cluster.protocol import messages as P
from cluster.service.synthetic import SyntheticWorkers
from cluster.style import Style, View
from testkit.hosting import running_host

pytestmark = pytest.mark.timeout(60)

RENDER_S = 0.02


def picture(view, style, command) -> np.ndarray:
    """Opaque RGBA that encodes the command: size, the eye's x in red, the version in green."""
    w, h = view.size
    rgb = np.zeros((h, w, 3), np.float32)
    rgb[..., 0] = int(round(view.eye[0] * 10)) % 256
    rgb[..., 1] = command["version"] % 256
    rgb[..., 2] = 255 * np.arange(w)[None, :] // max(1, w - 1)
    return np.concatenate([rgb / 255, np.ones((h, w, 1), np.float32)], axis=-1)


@pytest.fixture
def host():
    # Fixed-quality mode with one pass per still: one frame per state version,
    # which is what these tests count (drafts and passes: test_host_interactive.py).
    state = State(Style(passes=1), View.from_dict({"size": [8, 6]}))
    times = [{"render": RENDER_S}, {"render": RENDER_S / 2}]
    workers = SyntheticWorkers(2, picture, delay_s=RENDER_S, times=times)
    with running_host(workers, state, Policy(0)) as svc:
        yield svc


def exit_status(host, timeout_s: float = 5.0) -> int:
    """What the host loop returned, waiting up to ``timeout_s`` for it to stop."""
    for _ in range(int(timeout_s / 0.05)):
        if "rc" in host.result:
            break
        time.sleep(0.05)
    return host.result["rc"]


def rendered_versions(host) -> list[int]:
    return [c["version"] for c in host.workers.commands]


def test_hello_frame_and_versions(host):
    with Client(host.address, timeout=5) as c:
        hello = c.hello()
        assert hello["protocol"] == P.PROTOCOL_VERSION and hello["workers"] == 2
        assert hello["version"] == 0 and hello["view"]["size"] == [8, 6]
        reply = c.patch_view({"eye": [1.5, 0, 3], "size": [9, 4]})
        assert reply["version"] == 1 and reply["view"]["eye"] == [1.5, 0, 3]
        image, header = c.frame("raw", t=42.0)
        assert header["version"] == 1 and header["t"] == 42.0
        assert image.shape == (4, 9, 3) and image[0, 0, 0] == 15
        assert header["stats"]["render"] == {"max": RENDER_S, "mean": RENDER_S * 0.75}
        png, h2 = c.frame("png")
        assert np.array_equal(png, image) and h2["seq"] == header["seq"]  # cached frame
        jpeg, h3 = c.frame("jpeg", quality=90)
        assert jpeg.shape == image.shape and h3["quality"] == 90
        assert rendered_versions(host) == [1]
        stats = c.stats()
        assert stats["frames"] == 1 and stats["version"] == 1 and "render" in stats["last"]


def test_error_replies_name_the_problem(host):
    with Client(host.address, timeout=5) as c:
        with pytest.raises(ClientError) as info:
            c.patch_style({"sets": [{"silhouette": {"width": 1.7}}]})
        assert info.value.code == P.E_BAD_STYLE and "silhouette.width" in str(info.value)
        with pytest.raises(ClientError) as info:
            c.set_view({"eye": [0, 0, 0], "center": [0, 0, 0]})
        assert info.value.code == P.E_BAD_VIEW and "eye" in str(info.value)
        with pytest.raises(ClientError) as info:
            c.request("teleport")
        assert info.value.code == P.E_UNKNOWN_REQUEST and "teleport" in str(info.value)
        with pytest.raises(ClientError) as info:
            c.frame("bmp")
        assert info.value.code == P.E_BAD_VALUE and info.value.field == "encoding"
        assert c.hello()["version"] == 0  # nothing was applied

        # An undecodable message gets an error with id nil; the host lives on.
        raw = zmq.Context.instance().socket(zmq.DEALER)
        raw.setsockopt(zmq.LINGER, 0)
        raw.connect(host.address)
        raw.send(b"\xc1 not msgpack")
        assert raw.poll(5000)
        header, _ = P.parse_reply(raw.recv_multipart())
        assert header["type"] == P.ERROR and header["code"] == P.E_BAD_MESSAGE
        assert header["id"] is None
        raw.close()
        assert c.hello()["protocol"] == 1


def test_burst_of_updates_is_coalesced(host):
    with Client(host.address, timeout=5) as c:
        c.subscribe("raw")
        first, h0 = c.next_frame()
        assert h0["version"] == 0
        n = 60
        for i in range(1, n + 1):
            c.post(P.SET_VIEW, view={"eye": [i / 10, 0, 3]}, patch=True)
        frames = []
        while True:
            image, header = c.next_frame()
            frames.append((image, header))
            if header["version"] == n:
                break
        assert len(frames) < n / 4, f"{len(frames)} frames for {n} updates"
        versions = [h["version"] for _, h in frames]
        assert versions == sorted(versions)
        last_image, last = frames[-1]
        assert last_image[0, 0, 0] == 60  # eye x = 6.0 -> 60: the last update
        assert c.hello()["version"] == n


def test_clients_share_state_and_all_subscribers_get_frames(host):
    with Client(host.address, timeout=5) as a, Client(host.address, timeout=5) as b:
        a.subscribe("raw")
        b.subscribe("raw")
        a.next_frame()
        b.next_frame()
        a.patch_view({"eye": [2.0, 0, 3]}, t=7.0)
        _, ha = a.next_frame()
        _, hb = b.next_frame()
        assert ha["version"] == hb["version"] == 1
        assert ha["t"] == 7.0 and "t" not in hb  # t only echoes to its own client
        b.patch_view({"eye": [3.0, 0, 3]})  # last writer wins
        img_a, ha = a.next_frame()
        assert ha["version"] == 2 and img_a[0, 0, 0] == 30
        assert a.hello()["view"]["eye"] == [3.0, 0, 3]
        _, hb = b.next_frame()
        assert hb["version"] == 2 and "t" not in hb
        a.unsubscribe()
        b.patch_view({"eye": [4.0, 0, 3]})
        _, hb = b.next_frame()
        assert hb["version"] == 3


def test_slow_subscriber_neither_stalls_others_nor_grows(host):
    slow = zmq.Context.instance().socket(zmq.DEALER)
    slow.setsockopt(zmq.LINGER, 0)
    slow.setsockopt(zmq.RCVHWM, 1)
    slow.connect(host.address)
    slow.send_multipart(P.make_request(P.SUBSCRIBE, 1, encoding="raw"))
    with Client(host.address, timeout=5) as c:
        big = {"size": [256, 256]}
        c.set_view(big)
        for i in range(40):
            c.patch_view({"eye": [i / 10, 0, 3]})
            _, header = c.frame("raw")  # the reader is served every time
            assert header["version"] == i + 2
        peer = next(p for p in host.peers.values() if p.subscription and p.subscription.id == 1)
        assert len(peer.control) <= 1 and (peer.frame is None or len(peer.frame) == 2)
        assert c.stats()["dropped"] > 10
        # Reading now, the slow one gets fewer than the 41 versions (stale ones
        # were dropped; what it does get was bounded by ZeroMQ's HWM and the
        # kernel's socket buffers), and the newest one last.
        got = []
        while slow.poll(500):
            got.append(P.parse_reply(slow.recv_multipart())[0])
        frames = [h for h in got if h["type"] == P.FRAME]
        assert 1 <= len(frames) < 41
        assert frames[-1]["version"] == 41
    slow.close()


def test_worker_failure_reaches_clients_and_stops(host):
    with Client(host.address, timeout=5) as c:
        c.hello()
        host.workers.error = "worker rank 2: RuntimeError: boom"
        with pytest.raises(ClientError) as info:
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline:  # until the host has seen the failure
                c.stats()
                time.sleep(0.02)
        assert info.value.code == P.E_WORKER and "boom" in str(info.value)
    assert exit_status(host) == 1 and host.workers.shutdown_status == 1


def test_style_travels_only_when_it_changed_and_the_float_frame_is_kept(host):
    with Client(host.address, timeout=5) as c:
        c.frame("raw")
        c.patch_view({"eye": [1.0, 0, 3]})
        image, _ = c.frame("raw")
        c.patch_style({"background": [0.5, 0.5, 0.5]})
        c.frame("raw")
    commands = host.workers.commands
    assert [c["version"] for c in commands] == [0, 1, 2]
    assert ["style" in c for c in commands] == [True, False, True]
    assert commands[2]["style"]["background"] == [0.5, 0.5, 0.5]
    assert [c["seq"] for c in commands] == [1, 2, 3]
    # The cache keeps the composited float frame the RGB8 was made from.
    rgba = host.latest.rgba
    assert rgba is not None and rgba.shape == (6, 8, 4) and rgba.dtype == np.float32
    assert np.array_equal(np.rint(rgba[..., :3] * 255).astype(np.uint8), host.latest.rgb)
    assert not np.array_equal(host.latest.rgb, image)  # version 2 is in green


def test_error_reported_by_a_rendering_worker_stops_the_service(host):
    with Client(host.address, timeout=5) as c:
        c.hello()
        host.workers.render_error = "RuntimeError: shader exploded"
        with pytest.raises(ClientError) as info:
            c.frame("raw")
        assert info.value.code == P.E_WORKER and "worker rank 1" in str(info.value)
        assert "shader exploded" in str(info.value)
    assert exit_status(host) == 1 and host.workers.shutdown_status == 1


def test_a_subscriber_evicted_for_a_newer_client_is_told(host):
    host.outbox.max_peers = 2
    with Client(host.address, timeout=5) as a, Client(host.address, timeout=5) as b:
        a.subscribe("raw")
        a.next_frame()
        b.subscribe("raw")  # b is now more recent than a; both subscribe
        b.next_frame()
        with Client(host.address, timeout=5) as c:
            c.hello()  # a third client: the least recently seen subscriber (a) goes
            with pytest.raises(ClientError) as info:
                a.next_frame()
            assert info.value.code == P.E_EVICTED and "subscribe again" in str(info.value)
            assert c.stats()["evicted_subscribers"] == 1
        a.subscribe("raw")  # and may come back
        _, header = a.next_frame()
        assert header["version"] == 0
