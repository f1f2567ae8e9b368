"""Load and slow clients against the real service (P = 2, tiny volume).

- A subscriber that never reads cannot stall another client, and the host's
  memory stays bounded (stale frames are dropped, replies are capped).
- A client that disconnects mid-stream is forgotten.
- A burst of 1,000 updates from one client is coalesced into far fewer
  frames, and the last frame shows the last update.
- The short soak (200 frames, changing view and style): RSS and fds flat.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from testkit import wait_until
from testkit.services import feature_style

pytestmark = [pytest.mark.mpi, pytest.mark.gl, pytest.mark.slow, pytest.mark.timeout(240)]

VOLUME = "builtin:phantom@24"
#: Host RSS growth allowed while a subscriber of 256x256 raw frames never reads
#: (each frame is 196 KB; unbounded queueing of 100 frames would be 20 MB).
RSS_BOUND_BYTES = 12 << 20


@pytest.fixture(scope="module")
def service(p2_service):
    """The folder's P = 2 service (conftest.py) with this module's style."""
    svc = p2_service
    with_client(svc, lambda c: c.set_style(feature_style(c.hello()["volume"]["value_range"])))
    return svc


def with_client(svc, fn, timeout=60.0):
    from cluster.client import Client

    with Client(svc.address, timeout=timeout) as c:
        return fn(c)


def host_pid(svc) -> int:
    from cluster.bench.soak import ranks_of

    return ranks_of(svc.proc.pid)[0]


def rss(pid: int) -> int:
    from cluster.bench.soak import rss_bytes

    return rss_bytes(pid)


def test_subscriber_that_never_reads_cannot_stall_others(service):
    import zmq

    from cluster.client import Client
    from cluster.client.orbit import orbit_eye
    from cluster.protocol import messages as P

    ctx = zmq.Context()
    stalled = ctx.socket(zmq.DEALER)
    stalled.linger = 0
    stalled.rcvhwm = 1
    stalled.setsockopt(zmq.RCVBUF, 4096)
    stalled.connect(service.address)
    pid = host_pid(service)
    try:
        with Client(service.address, timeout=60) as c:
            # One refinement pass per still: each frame request renders and
            # pushes one 256x256 frame (the bound below is stated per frame)
            # instead of three passes' worth; the module's style comes back after.
            passes = c.hello()["style"]["passes"]
            c.patch_style({"passes": 1})
            base = c.set_view({"eye": [0.5, 0.8, 3.0], "size": [256, 256]})["view"]
            stalled.send_multipart(P.make_request(P.SUBSCRIBE, 1, encoding="raw"))
            assert wait_until(lambda: c.stats()["subscribers"] == 1, 10)
            dropped0 = c.stats()["dropped"]  # the service is shared: count this test's drops
            for i in range(30):  # warm-up: the stalled peer's buffers fill
                c.patch_view({"eye": orbit_eye(base, 0.02 * i)})
                c.frame("raw")
            rss0 = rss(pid)
            for i in range(100):
                c.patch_view({"eye": orbit_eye(base, 0.6 + 0.02 * i)})
                image, header = c.frame("raw")
                assert image.shape == (256, 256, 3)
            rss1 = rss(pid)
            stats = c.stats()
            c.patch_style({"passes": passes})
    finally:
        stalled.close(0)
        ctx.term()
    print(
        f"stalled subscriber: host RSS {rss0 / 1e6:.1f} -> {rss1 / 1e6:.1f} MB, "
        f"dropped {stats['dropped'] - dropped0} frames"
    )
    assert stats["dropped"] - dropped0 >= 60, (stats["dropped"], dropped0)
    assert stats["queued_bytes"] < 4 * 256 * 256 * 3
    assert rss1 - rss0 < RSS_BOUND_BYTES


def test_disconnected_subscriber_is_forgotten(service):
    from cluster.client import Client

    with Client(service.address, timeout=60) as c:
        c.set_view({"size": [24, 24]})
        gone = Client(service.address, timeout=60)
        gone.subscribe("raw")
        gone.next_frame()
        assert c.stats()["subscribers"] >= 1
        gone.close()  # mid-stream, without unsubscribing
        deadline = time.monotonic() + 20
        while c.stats()["subscribers"] and time.monotonic() < deadline:
            c.patch_view({"eye": [0.1 * time.monotonic() % 1, 0.5, 3.0]})
            c.frame("raw")
        assert c.stats()["subscribers"] == 0


def test_burst_of_1000_updates_is_coalesced(service):
    """1,000 view patches posted at once: far fewer frames rendered and pushed,
    the host keeps the last update, and the last frame (non-square) is what
    another client gets asked fresh for that view."""
    from cluster.client import Client
    from cluster.client.orbit import orbit_eye
    from cluster.protocol import messages as P

    n = 1000
    with Client(service.address, timeout=60) as c, Client(service.address, timeout=60) as probe:
        base = c.set_view({"eye": [0.0, 0.5, 3.0], "size": [48, 40]})["view"]
        c.subscribe("raw")
        c.next_frame()
        frames_before = c.stats()["frames"]
        for i in range(1, n + 1):
            c.post(P.SET_VIEW, view={"eye": orbit_eye(base, 0.003 * i)}, patch=True)
        final = c.hello()["version"]
        received = []
        while True:
            image, header = c.next_frame()
            received.append(image)
            if header["version"] == final and header["render"]["final"]:
                break  # drafts and earlier passes of the final version came before
        rendered = c.stats()["frames"] - frames_before
        c.unsubscribe()
        last_eye = orbit_eye(base, 0.003 * n)
        assert probe.hello()["view"]["eye"] == pytest.approx(last_eye)
        expected, _ = probe.frame("raw")
    print(f"burst of {n} updates: {rendered} frames rendered, {len(received)} pushed")
    assert rendered < n / 10 and len(received) < n / 10
    assert received[-1].shape == (40, 48, 3)
    assert np.array_equal(received[-1], expected)


def test_short_soak_keeps_memory_and_fds_flat(tmp_path, monkeypatch):
    """200 frames of the soak benchmark (its own service): the same bars as the full run."""
    from cluster.bench import soak

    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(tmp_path))
    results = soak.run(quick=True)
    summary = results["summary"]
    for rank, v in summary["per_rank"].items():
        print(
            f"soak rank {rank}: RSS {v['rss_after_warmup'] / 1e6:.1f} -> "
            f"{v['rss_end'] / 1e6:.1f} MB, fds {v['fds_after_warmup']} -> {v['fds_end']}"
        )
    assert results["exit_status"] == 0 and results["rendered"] >= 200
    assert len(summary["per_rank"]) == 3
    assert summary["passed"], summary
