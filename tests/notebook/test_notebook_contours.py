"""The notebook panel's curvature-contour slider (``silhouette.thickness`` of set 0)."""

from __future__ import annotations

import pytest

from cluster.host.state import State
from cluster.notebook import Viewer
from cluster.service.synthetic import SyntheticWorkers, sketch
from cluster.style import Style, View
from testkit.hosting import running_host

pytestmark = pytest.mark.timeout(60)


def test_the_contour_slider_patches_set_0():
    state = State(Style(), View.from_dict({"size": [16, 12]}))
    with running_host(SyntheticWorkers(1, sketch, delay_s=0.01), state) as svc:
        v = Viewer(svc.front.address, size=None)
        try:
            slider = v.panel().children[1].children[9]
            assert slider.description == "contour px" and slider.value == 0
            slider.value = 2.5  # lines 2.5 pixels wide
            assert v.style["sets"][0]["silhouette"]["thickness"] == 2.5
            slider.value = 0  # off: null in the document
            assert v.style["sets"][0]["silhouette"]["thickness"] is None
        finally:
            v.close()
