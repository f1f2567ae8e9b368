"""The notebook Viewer (jupyter_rfb) against the real host loop with synthetic
workers: frames, pointer navigation through jupyter_rfb's event path (the web
page's camera maths), drafts while dragging, shared style/view, the panel."""

from __future__ import annotations

import contextlib
import io
import threading

import numpy as np
import pytest
from PIL import Image

from cluster.client import Client
from cluster.host.service import HostService
from cluster.host.state import State
from cluster.notebook import Viewer
from cluster.service.synthetic import SyntheticWorkers, sketch
from cluster.style import Style, View, navigation
from testkit.hosting import running_host

pytestmark = pytest.mark.timeout(60)

SIZE = (40, 30)


def serving(delay_s: float = 0.02) -> contextlib.AbstractContextManager[HostService]:
    state = State(Style(passes=2), View.from_dict({"size": [16, 12]}))
    return running_host(SyntheticWorkers(2, sketch, delay_s=delay_s), state)


@pytest.fixture
def viewer():
    with serving() as svc:
        v = Viewer(svc.front.address, size=SIZE)
        try:
            yield v
        finally:
            v.close()


def _send(viewer, **event):
    # The path a browser event takes: jupyter_rfb's message handler, then handle_event.
    viewer._rfb_handle_msg(viewer, dict(event), [])


def test_frames_and_snapshot(viewer):
    assert viewer.view["size"] == list(SIZE)  # size= set the shared view
    still = viewer.wait()
    assert still.shape == (SIZE[1], SIZE[0], 3) and still.dtype == np.uint8
    np.testing.assert_array_equal(viewer.snapshot(), still)
    assert viewer.frame_quality.is_final
    # The frame equals what a plain client's snapshot (the final still) of this state shows.
    with Client(viewer.address) as other:
        image, header = other.frame("png")
    np.testing.assert_array_equal(still, image)
    assert viewer.get_frame() is not None


def test_drag_orbits_pans_and_zooms_like_the_page(viewer):
    viewer.wait()
    start = viewer.view
    _send(viewer, type="pointer_down", x=10, y=10, button=1, buttons=[1], modifiers=[])
    expected = dict(start)
    path = [(10, 10), (14, 11), (20, 13), (27, 13)]
    for x, y in path[1:]:
        _send(viewer, type="pointer_move", x=x, y=y, button=1, buttons=[1], modifiers=[])
    # No resize event: CSS pixels are image pixels (k = 1).
    for (x0, y0), (x1, y1) in zip(path, path[1:], strict=False):
        expected = navigation.orbit(expected, x1 - x0, y1 - y0, SIZE[1])
    _send(viewer, type="pointer_up", x=27, y=13, button=1, buttons=[], modifiers=[])
    assert viewer.view["eye"] == pytest.approx(expected["eye"], abs=1e-6)
    assert viewer.view["up"] == pytest.approx(expected["up"], abs=1e-6)

    _send(viewer, type="pointer_down", x=5, y=5, button=1, buttons=[1], modifiers=["Shift"])
    _send(viewer, type="pointer_move", x=9, y=2, button=1, buttons=[1], modifiers=["Shift"])
    _send(viewer, type="pointer_up", x=9, y=2, button=1, buttons=[], modifiers=["Shift"])
    panned = navigation.pan(expected, 4, -3, SIZE[1])
    assert viewer.view["center"] == pytest.approx(panned["center"], abs=1e-6)

    _send(viewer, type="wheel", x=5, y=5, dx=0, dy=120, buttons=[], modifiers=[])
    zoomed = navigation.zoom(panned, 120)
    assert viewer.view["ortho_height"] == pytest.approx(zoomed["ortho_height"])
    # A right-button drag does nothing (like the page).
    before = viewer.view
    _send(viewer, type="pointer_down", x=5, y=5, button=2, buttons=[2], modifiers=[])
    _send(viewer, type="pointer_move", x=25, y=5, button=2, buttons=[2], modifiers=[])
    assert viewer.view == before


def test_drafts_while_dragging_then_the_final_still(viewer):
    viewer.wait()
    drafts_before = viewer.counts["draft"]
    _send(viewer, type="pointer_down", x=0, y=0, button=1, buttons=[1], modifiers=[])
    for i in range(1, 30):
        _send(viewer, type="pointer_move", x=i, y=0, button=1, buttons=[1], modifiers=[])
        threading.Event().wait(0.01)
    _send(viewer, type="pointer_up", x=29, y=0, button=1, buttons=[], modifiers=[])
    final = viewer.wait()
    assert viewer.counts["draft"] > drafts_before, viewer.counts
    assert viewer.frame_quality.is_final and final.shape == (SIZE[1], SIZE[0], 3)


def test_style_and_view_patch_the_shared_state(viewer):
    viewer.style = {"depth_cue": {"enabled": False}}
    assert viewer.style["depth_cue"]["enabled"] is False
    viewer.patch_set(0, {"silhouette": {"width": 0.42}})
    assert viewer.style["sets"][0]["silhouette"]["width"] == pytest.approx(0.42)
    viewer.view = {"eye": [0.0, 2.0, 2.0]}
    with Client(viewer.address) as other:
        hello = other.hello()
    assert hello["view"]["eye"] == [0.0, 2.0, 2.0]  # another client sees it
    assert hello["style"]["depth_cue"]["enabled"] is False
    with pytest.raises(Exception, match="no set 3"):
        viewer.patch_set(3, {})


def test_viewer_from_a_client_and_the_panel():
    with serving() as svc, Client(svc.front.address) as client:
        v = Viewer(client, size=None)
        try:
            assert v.view["size"] == [16, 12]
            box = v.panel()
            controls = box.children[1].children
            width = controls[1]
            width.value = 0.33  # the slider patches set 0's silhouette
            assert v.style["sets"][0]["silhouette"]["width"] == pytest.approx(0.33)
            controls[4].value = not controls[4].value  # depth cue toggles
            assert v.style["depth_cue"]["enabled"] is controls[4].value
            menu = controls[5]  # the classification, shown as the shared style has it
            assert menu.value == v.style["classification"]
            menu.value = next(name for name in menu.options if name != menu.value)
            assert v.style["classification"] == menu.value  # patched at the top level
            controls[6].value = 3  # toon bands on set 0; below 2 is off
            assert v.style["sets"][0]["tone"]["bands"] == 3
            controls[6].value = 1
            assert v.style["sets"][0]["tone"]["bands"] == 0
            controls[7].value = "metal"  # a built-in lit sphere on set 0; "(off)" off
            lit = v.style["sets"][0]["lit_sphere"]
            assert lit == {"enabled": True, "image": "metal", "pixels": None}
            controls[7].value = "(off)"
            assert v.style["sets"][0]["lit_sphere"]["enabled"] is False
            controls[8].value = 5  # depth halos, 5 pixels wide; 0 off
            assert v.style["halo"]["enabled"] is True and v.style["halo"]["width"] == 5
            controls[8].value = 0
            assert v.style["halo"]["enabled"] is False and v.style["halo"]["width"] == 5
            png = io.BytesIO()
            Image.new("RGB", (16, 16), (9, 99, 199)).save(png, format="PNG")
            name = v.upload_sphere(png.getvalue(), 0)
            assert v.style["sets"][0]["lit_sphere"]["image"] == name
            v.wait()
        finally:
            v.close()
        assert client.hello()["workers"] == 2  # a passed-in client stays open
