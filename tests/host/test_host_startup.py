"""The host while it starts (cluster/host/startup.py, cluster/protocol/startup.py):
its front answers from the first second with a status, refuses frames with
``not_ready``, hands the same front to the host loop once the workers are
ready, and tells its clients when the start fails. No MPI: a real front, the
real host loop over synthetic workers."""

from __future__ import annotations

import threading

import pytest

from cluster.client import Client, ClientError
from cluster.host.front import Front
from cluster.host.service import HostService
from cluster.host.startup import StartupResponder, StartupStatus
from cluster.host.state import State
from cluster.host.stats import FrameLog
from cluster.protocol import messages as P
from cluster.protocol import startup as S
from cluster.service.synthetic import SyntheticWorkers, sketch
from cluster.style import Style, View

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def starting():
    front = Front("tcp://127.0.0.1:0")
    lines: list[str] = []
    responder = StartupResponder(front, StartupStatus(lines.append), 2).start()
    responder.lines = lines
    try:
        yield responder
    finally:
        responder.stop()
        front.close()


def test_a_starting_host_answers_hello_and_stats_with_its_status(starting):
    starting.status.preparing(0.4, "preparing the volume: bricks")
    with Client(starting.front.address, timeout=5) as c:
        hello = c.hello()
        assert hello["ready"] is False and hello["workers"] == 2
        assert hello["status"]["state"] == "preparing" and hello["status"]["fraction"] == 0.4
        assert "view" not in hello  # nothing to show yet
        stats = c.stats()
        assert stats["ready"] is False and stats["status"]["state"] == "preparing"
        for call in (c.frame, lambda: c.set_view({"eye": [0, 0, 3]}), c.subscribe):
            with pytest.raises(ClientError) as info:
                call()
            assert info.value.code == P.E_NOT_READY
            assert "preparing the volume: bricks 40%" in str(info.value)
        # Bad requests get the usual errors, not not_ready.
        with pytest.raises(ClientError) as info:
            c.request("frame", encoding="gif")
        assert info.value.code == P.E_BAD_VALUE
        with pytest.raises(ClientError) as info:
            c.request("launch_missiles")
        assert info.value.code == P.E_UNKNOWN_REQUEST
        starting.status.workers({1: "compiling", 2: "loading"}, 2)
        assert c.hello()["status"]["message"] == "loading bricks (1 of 2 workers)"
        starting.status.workers({1: "compiling", 2: "ready"}, 2)
        status = c.hello()["status"]
        assert status["state"] == "compiling" and status["fraction"] == 0.5
    assert starting.lines[0].startswith("preparing the volume: bricks 40%")


def test_the_front_goes_to_the_host_loop_once_ready(starting):
    """The client that connected while the host started keeps its connection."""
    with Client(starting.front.address, timeout=10) as c:
        assert c.hello()["ready"] is False
        starting.stop()
        state = State(Style(passes=1), View.from_dict({"size": [16, 12]}))
        host = HostService(
            SyntheticWorkers(2, sketch),
            starting.front,
            state,
            {"name": "x"},
            "gather",
            FrameLog(None),
        )
        seen: list[dict] = []
        host.wait_ready(progress=seen.append)
        assert seen == [{1: "ready", 2: "ready"}]
        thread = threading.Thread(target=host.run, daemon=True)
        thread.start()
        try:
            statuses: list[dict] = []
            hello = c.wait_ready(10, on_status=statuses.append)
            assert hello["ready"] is True and hello["view"]["size"] == [16, 12]
            assert statuses[-1]["state"] == "ready"
            image, _ = c.frame("raw")
            assert image.shape == (12, 16, 3)
            assert c.stats()["ready"] is True
        finally:
            host.stop_reason = "test over"
            thread.join(10)


def test_a_failed_start_reaches_the_clients(starting):
    with Client(starting.front.address, timeout=5) as c:
        c.hello()
        starting.fail("prepared file x.h5: brick 1 is damaged")
        assert starting.status.state == S.FAILED
        with pytest.raises(ClientError) as info:
            c.hello()  # the broadcast arrives first
        assert info.value.code == P.E_SHUTDOWN and "brick 1 is damaged" in str(info.value)


def test_the_status_map_as_a_client_reads_it():
    ok = S.make_status(S.COMPILING, 0.5, "compiling kernels", 2.0)
    assert S.parse_status({"ready": False, "status": ok}) == ok
    assert S.describe(ok) == "compiling kernels"  # the workers' count says how far
    assert S.describe(S.make_status(S.PREPARING, 0.25, "bricks")) == "bricks 25%"
    assert S.parse_status({"type": "hello"})["state"] == S.READY  # an older host: ready
    assert S.is_ready({}) and not S.is_ready({"ready": False})
    hostile = {
        "ready": False,
        "status": {"state": "<b>", "fraction": float("nan"), "message": 7, "elapsed_s": "x"},
    }
    got = S.parse_status(hostile)
    assert got == {"state": S.STARTING, "fraction": None, "message": "starting", "elapsed_s": 0}
    long = S.parse_status({"status": {"state": "loading", "message": "m" * 10_000}})
    assert len(long["message"]) == S.MAX_MESSAGE_CHARS
    assert S.make_status(S.PREPARING, 7.0)["fraction"] == 1.0
    with pytest.raises(ValueError):
        S.make_status("dreaming")


def test_the_terminal_hears_each_state_and_every_tenth():
    lines: list[str] = []
    status = StartupStatus(lines.append)
    for i in range(101):
        status.preparing(i / 100, "preparing the volume: bricks")
    status.workers({1: "loading"}, 1)
    status.workers({1: "compiling"}, 1)
    status.set(S.READY)
    assert len(lines) == 11 + 3, lines
    assert lines[-3:] == [
        "loading bricks (0 of 1 workers)",
        "compiling kernels (0 of 1 workers ready)",
        "ready",
    ]
