"""Fuzz the real service (P = 2, tiny volume, 32x32 frames) with 10,000+ messages.

Hypothesis chooses, per burst, a seed and the kind of every message (see
``testkit/fuzz.py``: random maps, bad documents, mutated and truncated
msgpack, random bytes, oversized headers, deep nesting, wrong multipart
framing, and rare valid updates/frames). A burst is sent pipelined on one
DEALER, then the replies are collected. Bars:

- every message gets exactly one reply: non-frame replies come back in
  request order with the id and error code that ``protocol.parse_request``
  predicts; valid ``frame`` requests get one frame each (a frame of its own
  style or view, which the host may render or refuse by its state and its
  per-client limit, is sent as a plain frame request instead: those are
  tested in tests/host/test_host_overrides.py);
- the host never fails internally (``stats.internal_errors == 0``) and keeps
  serving a second client during the fuzz;
- after the fuzz, with the view and style restored, the frame equals the one
  rendered before it.
"""

from __future__ import annotations

import os
import random

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from testkit.fuzz import KINDS, rand_message
from testkit.services import feature_style

pytestmark = [pytest.mark.mpi, pytest.mark.gl, pytest.mark.slow, pytest.mark.timeout(240)]

VOLUME = "builtin:phantom@24"
SIZE = (32, 32)
BURST = 100
BURSTS = 110  # 11,000 messages
VALID_UPDATE_KIND = KINDS - 1


@pytest.fixture(scope="module")
def service(p2_service):
    """The folder's P = 2 service (conftest.py); the fuzz sets its own style and view."""
    return p2_service


def predict(frames: list[bytes]):
    """``("frame", None)`` for a valid frame request, else ``(id, kind-or-code)``."""
    from cluster.protocol import messages as P

    try:
        req = P.parse_request(frames)
    except P.ProtocolError as exc:
        return P.request_id_of(frames), exc.code
    if req.type == P.FRAME and "override" in req.body:
        return req.id, "override"
    if req.type == P.FRAME:
        return "frame", None
    if req.type in (P.SET_VIEW, P.SET_STYLE):
        return req.id, "update"  # ok, or bad_view/bad_style
    if req.type == P.SUBSCRIBE:
        return req.id, "subscribe"
    return req.id, {"hello": "hello", "stats": "stats", "unsubscribe": "ok"}[req.type]


def test_fuzz_keeps_serving_and_frames_unchanged(service):
    import msgpack
    import zmq

    from cluster.client import Client
    from cluster.protocol import messages as P

    with Client(service.address, timeout=60) as c:
        hello = c.hello()
        # Two refinement passes, not the default three: frames still finish
        # over more than one frame boundary (fuzz arrives between passes and
        # abandons a still half done) at two thirds of the render time.
        style = {**feature_style(hello["volume"]["value_range"]), "passes": 2}
        c.set_style(style)
        view = c.set_view({"eye": [1.0, 1.5, 2.5], "size": list(SIZE)})["view"]
        style = c.hello()["style"]
        before, _ = c.frame("raw")
    assert before.std() > 5

    ctx = zmq.Context()
    sock = ctx.socket(zmq.DEALER)
    sock.linger = 0
    sock.rcvhwm = sock.sndhwm = 0
    sock.connect(service.address)
    bystander = Client(service.address, timeout=60)
    counts = {"sent": 0, "valid_updates": 0, "frames": 0, "codes": set()}

    def recv() -> tuple[dict, int]:
        assert sock.poll(30_000), "no reply within 30 s"
        parts = sock.recv_multipart()
        header = msgpack.unpackb(parts[0], raw=False, strict_map_key=False)
        return header, len(parts)

    @settings(
        max_examples=BURSTS,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(
        seed=st.integers(0, 2**32 - 1),
        kinds=st.lists(st.integers(0, KINDS - 1), min_size=BURST, max_size=BURST).map(
            lambda ks: [k if k != VALID_UPDATE_KIND or i % 10 == 0 else 0 for i, k in enumerate(ks)]
        ),
    )
    def burst(seed, kinds):
        rng = random.Random(seed)
        msgs = [rand_message(rng, k, counts["sent"] + i, SIZE) for i, k in enumerate(kinds)]
        expected, frames_expected = [], 0
        for m in msgs:
            rid, what = predict(m)
            if what == "subscribe":  # pushed frames would blur the count: replace
                m[:] = [P.pack({"type": "stats", "id": rid})]
                rid, what = predict(m)
            if what == "override":  # a frame or a refusal, by the host's state: replace
                m[:] = [P.pack({"type": "frame", "id": rid, "encoding": "raw"})]
                rid, what = predict(m)
            if rid == "frame":
                frames_expected += 1
            else:
                expected.append((rid, what))
            if what == "update":
                counts["valid_updates"] += 1
        for m in msgs:
            sock.send_multipart(m)
        counts["sent"] += len(msgs)
        got, frames_got = [], 0
        while len(got) < len(expected) or frames_got < frames_expected:
            header, nparts = recv()
            if header.get("type") == "frame":
                assert nparts == 2
                frames_got += 1
            else:
                got.append(header)
        assert frames_got == frames_expected
        for (rid, what), header in zip(expected, got, strict=True):
            assert header.get("id") == rid, (rid, what, header)
            kind = header["type"]
            code = header.get("code")
            counts["codes"].add(code or kind)
            if what == "update":
                assert kind == "ok" or code in ("bad_view", "bad_style"), header
            elif what in P.ERROR_CODES:
                assert kind == "error" and code == what, (what, header)
                assert len(header["message"]) < 400
            else:
                assert kind == what, (what, header)
        counts["frames"] += frames_got
        # Somebody else is served all along.
        assert bystander.stats()["internal_errors"] == 0

    try:
        burst()
    finally:
        sock.close(0)
        ctx.term()
        bystander.close()
    print(f"fuzz: {counts['sent']} messages, {counts['frames']} frames, codes {counts['codes']}")
    assert counts["sent"] >= 10_000
    assert {"bad_message", "unknown_request", "bad_view", "bad_style"} <= counts["codes"]
    assert service.proc.poll() is None

    with Client(service.address, timeout=60) as c:
        c.set_style(style)
        c.set_view(view)
        after, _ = c.frame("raw")
        stats = c.stats()
    assert stats["internal_errors"] == 0
    assert np.array_equal(after, before)


def test_oversized_frame_drops_only_that_connection(service):
    """Above ZeroMQ's frame limit the host's socket drops the sender; others go on."""
    import zmq

    from cluster.client import Client
    from cluster.protocol import messages as P

    ctx = zmq.Context()
    s = ctx.socket(zmq.DEALER)
    s.linger = 0
    s.connect(service.address)
    try:
        s.send(b"\x80" + b" " * (4 * P.MAX_HEADER_BYTES))
        assert not s.poll(1000)
    finally:
        s.close(0)
        ctx.term()
    with Client(service.address, timeout=30) as c:
        assert c.hello()["workers"] == 2
    assert os.path.exists(f"/proc/{service.proc.pid}")
