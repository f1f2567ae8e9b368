"""The 2-D transfer function panel in headless Chromium (Playwright) against the
gateway and the real host loop with synthetic workers (cluster.service.local),
whose hello carries the phantom's real 2-D histogram: switching a set to 2-D,
the histogram drawn, add, move, reshape, colour, opacity, remove, undo, back
to 1-D (docs/web.md, "2-D transfer functions")."""

from __future__ import annotations

import numpy as np
import pytest
from test_web_browser import gateway_for, open_page, wait_until

from cluster.service.local import VOLUME, LocalService
from cluster.volume import load, prepare
from cluster.volume.joint import compact

TOKEN = "tf2d-test-token"

pytestmark = [pytest.mark.browser, pytest.mark.timeout(120)]


@pytest.fixture(scope="module")
def page(browser):
    counts = prepare(load(VOLUME), 2, 16, progress=False).meta.histogram2d
    with LocalService(delay_s=0.01) as host:
        host.service.info["histogram2d"] = compact(counts)  # the hello's, as serve sends it
        with gateway_for(host, TOKEN) as gw:
            driver = open_page(browser, gw.url + "&size=96x96")
            driver.wait_frame()
            driver.host = host
            yield driver


def _prims(page) -> list[dict]:
    doc = page.page.evaluate("JSON.parse(JSON.stringify(__npr.style))")
    return doc["sets"][0]["transfer"].get("primitives") or []


def _settled(page) -> None:
    page.settle()
    page.page.wait_for_function("__npr.historyTaken()")


def _drag(page, x0: float, y0: float, x1: float, y1: float) -> None:
    """A pointer drag on the 2-D editor between fractions of its box."""
    canvas = page.page.locator("[data-testid=tf2d-editor]")
    canvas.scroll_into_view_if_needed()
    box = canvas.bounding_box()
    at = lambda fx, fy: (box["x"] + fx * box["width"], box["y"] + fy * box["height"])  # noqa: E731
    page.page.mouse.move(*at(x0, y0))
    page.page.mouse.down()
    for i in range(1, 7):
        page.page.mouse.move(*at(x0 + (x1 - x0) * i / 6, y0 + (y1 - y0) * i / 6))
    page.page.mouse.up()


def _frac(value: float, gradient: float) -> tuple[float, float]:
    """Where (index value, gradient) lies on the 420 x 180 canvas (6 px padding)."""
    return (6 + value / 255 * 408) / 420, (6 + (1 - gradient) * 168) / 180


def test_primitives_edited_over_the_histogram_reach_the_host_and_undo(page, artifacts):
    loc = page.page.locator
    _settled(page)
    assert loc("[data-testid=tf2d-panel]").is_hidden()
    page.page.select_option("[data-testid=tf-space]", "index")
    _settled(page)
    loc("[data-testid=tf2d-enabled]").check()
    _settled(page)
    assert loc("[data-testid=tf2d-panel]").is_visible()
    assert loc("[data-testid=tf-editor]").is_hidden()
    (rect,) = _prims(page)
    assert rect["shape"] == "rectangle" and rect["gradient"] == [0.3, 0.9]
    assert page.host.style.sets[0].transfer.primitives[0].value == tuple(rect["value"])

    # The log histogram is drawn: grey cells where the phantom's texels lie, none elsewhere.
    grey = page.page.evaluate(
        """() => { const c = document.querySelector('[data-testid=tf2d-editor]');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; let n = 0;
        for (let i = 0; i < d.length; i += 4)
          if (d[i] === d[i + 1] && d[i] === d[i + 2] && d[i] < 236 && d[i] > 30) n++;
        return n; }"""
    )
    assert grey > 200

    # Drag the body: it moves by the drag, keeping its size.
    v0, v1 = rect["value"]
    mid = _frac((v0 + v1) / 2, 0.6)
    _drag(page, *mid, mid[0] - 0.1, mid[1] + 0.1)
    _settled(page)
    (moved,) = _prims(page)
    shift = -0.1 * 420 / 408 * 255
    assert moved["value"] == pytest.approx([v0 + shift, v1 + shift], abs=2)
    dg = 0.1 * 180 / 168
    assert moved["gradient"] == pytest.approx([0.3 - dg, 0.9 - dg], abs=0.02)
    # Drag its upper right corner: the opposite corner stays.
    corner = _frac(moved["value"][1], moved["gradient"][1])
    _drag(page, *corner, corner[0] + 0.05, _frac(0, 0.95)[1])
    _settled(page)
    (shaped,) = _prims(page)
    assert (shaped["value"][0], shaped["gradient"][0]) == (moved["value"][0], moved["gradient"][0])
    assert shaped["gradient"][1] == pytest.approx(0.95, abs=0.02)
    assert shaped["value"][1] > moved["value"][1]

    # A triangle; its opacity and colour; then remove it and undo the removal.
    loc("[data-testid=tf2d-add-tri]").click()
    _settled(page)
    page.set_range("tf2d-opacity", 0.3)
    _settled(page)
    page.page.evaluate(
        """() => { const el = document.querySelector('[data-testid=tf2d-color]');
        el.value = '#00ff00'; el.dispatchEvent(new Event('change', {bubbles: true})); }"""
    )
    _settled(page)
    tri = _prims(page)[1]
    assert tri["shape"] == "triangle" and tri["opacity"] == 0.3 and tri["color"] == [0, 1, 0]
    host_tri = page.host.style.sets[0].transfer.primitives[1]
    assert host_tri.opacity == 0.3 and np.allclose(host_tri.vertices, tri["vertices"])
    artifacts.joinpath("web-tf2d.png").write_bytes(loc("[data-testid=tf2d-panel]").screenshot())
    loc("[data-testid=tf2d-remove]").click()
    _settled(page)
    assert [p["shape"] for p in _prims(page)] == ["rectangle"]
    loc("[data-testid=undo]").click()
    wait_until(lambda: len(page.host.style.sets[0].transfer.primitives), lambda n: n == 2)
    page.settle()
    assert _prims(page)[1]["opacity"] == 0.3

    # Value space: the primitives move to the levels and stay in [levels[0], levels[255]].
    levels = page.page.evaluate("__npr.hello.volume.levels")
    before = _prims(page)[0]["value"]
    page.page.select_option("[data-testid=tf-space]", "value")
    _settled(page)
    rect = _prims(page)[0]
    after = rect["value"]
    assert after == [levels[int(np.floor(v + 0.5))] for v in before]
    lo, hi = levels[0], levels[-1]
    x = (6 + ((after[0] + after[1]) / 2 - lo) / (hi - lo) * 408) / 420
    y = _frac(0, rect["gradient"][1] - 0.03)[1]  # above the triangle
    _drag(page, x, y, 0.0, y)  # past the left end
    _settled(page)
    assert page.host.style.sets[0].transfer.primitives[0].value[0] == lo
    assert not page.error_text()

    # Unticking 2-D: the set's 1-D transfer again, on the host too.
    loc("[data-testid=tf2d-enabled]").uncheck()
    _settled(page)
    assert _prims(page) == [] and page.host.style.sets[0].transfer.primitives == ()
    assert loc("[data-testid=tf2d-panel]").is_hidden()
    assert loc("[data-testid=tf-editor]").is_visible()
    assert not page.hooks()["errors"], page.console
