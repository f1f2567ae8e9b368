"""The notebook Viewer on a service that is still starting: it shows the
service's state (the web page's states, drawn into the widget) and then the
frames, once the host is ready. A real front: the start-up responder, then
the real host loop over synthetic workers on the same socket."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from cluster.host.front import Front
from cluster.host.service import HostService
from cluster.host.startup import StartupResponder, StartupStatus
from cluster.host.state import State
from cluster.host.stats import FrameLog
from cluster.notebook import Viewer
from cluster.service.synthetic import SyntheticWorkers, sketch
from cluster.style import Style, View
from testkit import wait_until

pytestmark = pytest.mark.timeout(60)


def test_the_viewer_shows_the_start_up_then_the_frames():
    front = Front("tcp://127.0.0.1:0")
    status = StartupStatus(lambda line: None)
    responder = StartupResponder(front, status, 2).start()
    status.preparing(0.25, "preparing the volume: bricks")
    viewer = Viewer(front.address, size=(40, 30))
    thread = None
    try:
        assert viewer.status["state"] == "preparing"
        shown = viewer.get_frame()
        assert shown is not None and shown.shape == (30, 40, 3)
        assert len(np.unique(shown.reshape(-1, 3), axis=0)) > 2  # text and a bar, not blank
        with pytest.raises(RuntimeError, match="still starting"):
            viewer.view  # noqa: B018 - the property asks the host
        with pytest.raises(RuntimeError, match="preparing the volume"):
            viewer.snapshot()
        status.workers({1: "compiling", 2: "compiling"}, 2)
        assert wait_until(lambda: viewer.status["state"] == "compiling", 10)
        responder.stop()
        state = State(Style(passes=1), View.from_dict({"size": [16, 12]}))
        host = HostService(
            SyntheticWorkers(2, sketch), front, state, {"name": "x"}, "gather", FrameLog(None)
        )
        host.wait_ready()
        thread = threading.Thread(target=host.run, daemon=True)
        thread.start()
        assert viewer.wait_ready(10)["state"] == "ready"
        still = viewer.wait(20)
        assert still.shape == (30, 40, 3)  # size= reached the shared view once it was ready
        assert viewer.view["size"] == [40, 30]
    finally:
        viewer.close()
        if thread is not None:
            host.stop_reason = "test over"
            thread.join(10)
        responder.stop()
        front.close()
