"""The notebook's 2-D transfer functions: set_primitives through the host, histogram2d."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cluster.client import ClientError
from cluster.errors import UserError
from cluster.host.state import State
from cluster.notebook import Viewer
from cluster.service.options import volume_info
from cluster.service.synthetic import SyntheticWorkers, sketch
from cluster.style import Style, View
from testkit.hosting import running_host

pytestmark = pytest.mark.timeout(60)

RECT = {"shape": "rectangle", "value": [40, 120], "gradient": [0.5, 1.0],
        "color": [1.0, 0.2, 0.1], "opacity": 0.8}  # fmt: skip
TRI = {"shape": "triangle", "vertices": [[10, 0.0], [90, 0.0], [50, 0.4]],
       "color": [0.1, 0.3, 1.0], "opacity": 0.5}  # fmt: skip


def test_primitives_go_through_the_host_and_the_histogram_comes_back():
    counts = np.zeros((256, 256), np.int64)
    counts[30, 200] = 99  # index 30, magnitude byte 200 -> row 50
    counts[31, 2] = 5
    meta = SimpleNamespace(name="joint", levels=np.arange(256.0), histogram2d=counts)
    state = State(Style(passes=1), View.from_dict({"size": [16, 12]}), meta)
    with running_host(SyntheticWorkers(1, sketch), state, info=volume_info(meta, "joint")) as svc:
        viewer = Viewer(svc.front.address, size=(32, 24))
        try:
            hist = viewer.histogram2d()
            assert hist["log"].shape == (64, 256) and (hist["max"], hist["total"]) == (99, 104)
            assert hist["log"][50, 30] == 255 and 0 < hist["log"][0, 31] < 255
            assert np.count_nonzero(hist["log"]) == 2 and hist["levels"][255] == 255

            assert viewer.primitives(0) == []
            doc = {"transfer": {"space": "index"}}
            viewer.patch_set(0, doc)
            viewer.set_primitives(0, [RECT, TRI])
            got = viewer.primitives(0)
            assert [p["shape"] for p in got] == ["rectangle", "triangle"]
            assert got[0]["value"] == [40, 120] and got[1]["vertices"][2] == [50, 0.4]
            before = viewer.style
            bad = {**RECT, "gradient": [0.5, 1.5]}
            with pytest.raises(ClientError, match=r"sets\[0\]\.transfer\.primitives\[1\]"):
                viewer.set_primitives(0, [TRI, bad])
            assert viewer.style == before  # refused: the host kept its style
            with pytest.raises(UserError, match="a list of primitive maps"):
                viewer.set_primitives(0, RECT)  # type: ignore[arg-type]
            viewer.set_primitives(0, None)  # back to the 1-D transfer function
            assert viewer.primitives(0) == []
        finally:
            viewer.close()
