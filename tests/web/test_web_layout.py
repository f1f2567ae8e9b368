"""The page's layout, keys, preset pictures and draft quality in headless Chromium
(Playwright), against the gateway and the real host loop with synthetic workers.

The page opens at 1440x900 without ``?size=``, so its render size follows the
image's box (docs/web.md, "The page")."""

from __future__ import annotations

import pytest
from test_web_browser import PageDriver, wait_until

from cluster.protocol.quality import draft_jpeg_quality
from cluster.service.local import LocalService
from cluster.style import Style, presets
from cluster.web import BackgroundGateway, GatewayConfig

TOKEN = "layout-test-token"
WINDOW = {"width": 1440, "height": 900}

pytestmark = [pytest.mark.browser, pytest.mark.timeout(120)]


@pytest.fixture(scope="module")
def gateway():
    # One pass per still: the stand-in workers draw 1000 x 866 in about a second.
    with LocalService(delay_s=0.01, style=Style(passes=1)) as host:
        with BackgroundGateway(GatewayConfig(connect=host.endpoint, port=0, token=TOKEN)) as gw:
            gw.host = host
            yield gw


def open_at(browser, url: str) -> PageDriver:
    driver = PageDriver(browser.new_page(viewport=dict(WINDOW)))
    driver.page.goto(url)
    driver.wait_frame()
    return driver


@pytest.fixture(scope="module")
def page(browser, gateway):
    driver = open_at(browser, gateway.url)
    yield driver
    driver.page.close()


def box(page: PageDriver, testid: str) -> dict:
    return page.page.locator(f"[data-testid={testid}]").bounding_box()


def still_size(page: PageDriver) -> tuple[int, int]:
    """The view size of the final still on screen (its frame header)."""
    h = page.settle()["lastFrame"]
    assert not h["draft"] and h["final"]
    return h["true_width"], h["true_height"]


def layout(page: PageDriver) -> dict:
    return page.page.evaluate("JSON.parse(JSON.stringify(__npr.layout))")


def sidebar_shown(page: PageDriver, shown: bool) -> None:
    if layout(page)["sidebar"] != shown:
        page.page.locator("[data-testid=sidebar-toggle]").click()
    page.page.wait_for_function(f"__npr.layout.sidebar === {str(shown).lower()}")


def set_max_size(page: PageDriver, value: int) -> None:
    page.page.fill("[data-testid=max-size]", str(value))
    page.page.locator("[data-testid=max-size]").press("Enter")


def test_render_size_follows_the_image_box_under_the_cap(page):
    """At 1440x900 the image covers at least half the window; its render size is
    the box's (device pixel ratio 1) under the 1024 cap; the cap setting caps it."""
    sidebar_shown(page, True)
    size = still_size(page)
    canvas, stage = box(page, "canvas"), box(page, "stage")
    assert canvas["width"] * canvas["height"] >= 0.5 * WINDOW["width"] * WINDOW["height"]
    assert size == tuple(layout(page)["wanted"]) and max(size) <= 1024
    assert abs(size[0] - stage["width"]) <= 1 and abs(size[1] - stage["height"]) <= 1
    # The cap: the longer side at most the setting, the aspect kept (the
    # remaining tests run at 256, which the stand-in workers draw quickly).
    set_max_size(page, 256)
    capped = wait_until(lambda: still_size(page), lambda s: max(s) == 256, timeout_s=20)
    assert abs(capped[0] / capped[1] - size[0] / size[1]) < 0.02
    same = box(page, "canvas")  # about the same box on screen
    assert all(abs(same[k] - canvas[k]) <= 2 for k in ("width", "height"))
    set_max_size(page, 5)  # refused: the last good value stays
    assert page.page.input_value("[data-testid=max-size]") == "256"


def test_hiding_the_sidebar_grows_the_image(page):
    sidebar_shown(page, True)
    size = still_size(page)
    canvas = box(page, "canvas")
    sidebar_shown(page, False)
    wider = wait_until(lambda: still_size(page), lambda s: s != size, timeout_s=20)
    grown = box(page, "canvas")
    assert grown["width"] * grown["height"] > 1.2 * canvas["width"] * canvas["height"]
    assert grown["width"] >= 0.95 * WINDOW["width"]
    assert wider[0] / wider[1] > size[0] / size[1] and wider == tuple(layout(page)["wanted"])
    sidebar_shown(page, True)
    wait_until(lambda: still_size(page), lambda s: s == size, timeout_s=20)


def test_resizing_the_window_changes_the_next_still(page, gateway):
    before = still_size(page)
    sent = layout(page)["sizesSent"]
    try:
        page.page.set_viewport_size({"width": 1100, "height": 800})
        after = wait_until(lambda: still_size(page), lambda s: s != before, timeout_s=20)
        assert after == tuple(layout(page)["wanted"])
        assert list(gateway.host.view.size) == list(after)  # the host renders at it
        assert layout(page)["sizesSent"] == sent + 1
        stage = box(page, "stage")
        assert abs(after[0] / after[1] - stage["width"] / stage["height"]) < 0.02
    finally:
        page.page.set_viewport_size(dict(WINDOW))
    wait_until(lambda: still_size(page), lambda s: s == before, timeout_s=20)
    # Changes closer together than the debounce send no size in between (other
    # messages, such as the periodic latency report, may go out meanwhile).
    n = layout(page)["sizesSent"]
    page.page.evaluate(
        """async () => {
            const b = document.querySelector('[data-testid=sidebar-toggle]');
            b.click();
            await new Promise((r) => setTimeout(r, 60));
            b.click();
            await new Promise((r) => setTimeout(r, 400));
        }"""
    )
    assert layout(page)["sizesSent"] == n and still_size(page) == before


def test_keys_and_the_help_overlay(page):
    page.settle()
    keyboard = page.page.keyboard
    page.page.locator("[data-testid=stage]").click(position={"x": 5, "y": 5})
    keyboard.press("?")
    help_box = page.page.locator("[data-testid=help]")
    assert help_box.is_visible()
    rows = page.page.locator("[data-testid=help-table] tr")
    text = help_box.inner_text()
    for needle in ("reset the view", "hide or show the panels", "capture", "undo", "redo"):
        assert needle in text, text
    actions = rows.evaluate_all("rs => rs.map(r => r.dataset.action).filter(Boolean)")
    assert {"resetView", "toggleSidebar", "capture", "undo", "redo", "help"} <= set(actions)
    keyboard.press("Escape")
    assert not help_box.is_visible()
    page.page.locator("[data-testid=help-button]").click()
    assert help_box.is_visible()
    page.page.locator("[data-testid=help-close]").click()
    assert not help_box.is_visible()
    # s hides and shows the panels, except while typing in a field.
    keyboard.press("s")
    page.page.wait_for_function("__npr.layout.sidebar === false")
    keyboard.press("s")
    page.page.wait_for_function("__npr.layout.sidebar === true")
    page.page.locator("[data-testid=set-name]").focus()
    keyboard.press("s")
    assert layout(page)["sidebar"] is True
    page.page.locator("[data-testid=set-name]").press("Escape")
    page.page.locator("[data-testid=stage]").click(position={"x": 5, "y": 5})
    # r resets the camera and keeps the render size.
    first = page.page.evaluate("__npr.view.eye")
    page.drag_canvas(80, 10)
    page.settle()
    assert page.page.evaluate("__npr.view.eye") != first
    size = page.page.evaluate("__npr.view.size")
    keyboard.press("r")
    page.settle()
    assert page.page.evaluate("__npr.view.eye") == first
    assert page.page.evaluate("__npr.view.size") == size
    # A panel folds when its legend is clicked.
    legend = page.page.locator("#sidebar fieldset legend", has_text="Silhouette")
    legend.click()
    assert not page.page.locator("[data-testid=sil-width]").is_visible()
    legend.click()
    assert page.page.locator("[data-testid=sil-width]").is_visible()


def test_drafts_carry_the_quality_of_their_size_and_are_drawn_smoothly(page):
    page.settle()
    page.drag_canvas(120, 40, steps=12)
    page.settle()
    shown = page.page.evaluate("__npr.qualities")
    drafts = [q for q in shown if q["kind"] == "draft"]
    assert drafts, shown[-5:]
    for q in drafts:
        assert q["jpeg"] == draft_jpeg_quality(q["width"] * q["height"]), q
    assert page.page.evaluate("__npr.smoothing") == "high"


def open_menu_and_wait(driver: PageDriver, count: int) -> list[dict]:
    driver.page.locator("[data-testid=preset-menu] summary").click()
    driver.page.wait_for_function(
        "document.querySelectorAll('[data-testid=preset-thumb] img[data-loaded]').length"
        f" === {count} && [...document.querySelectorAll('[data-testid=preset-thumb] img')]"
        ".every((i) => i.complete && i.naturalWidth > 0)",
        timeout=30_000,
    )
    return driver.page.locator("[data-testid=preset-thumb]").evaluate_all(
        "bs => bs.map(b => ({name: b.dataset.preset, w: b.querySelector('img').naturalWidth,"
        " h: b.querySelector('img').naturalHeight}))"
    )


def test_preset_menu_shows_one_picture_per_preset_rendered_once(browser, page, gateway):
    names = list(presets.names())
    page.settle()
    version = gateway.host.service.state.version
    shown = open_menu_and_wait(page, len(names))
    assert [s["name"] for s in shown] == names
    assert all((s["w"], s["h"]) == (96, 96) for s in shown)
    metrics = gateway.metrics()["thumbnails"]
    assert metrics["rendered"] == len(names)
    assert gateway.host.service.overrides.rendered == len(names)
    assert gateway.host.service.state.version == version  # the shared state untouched
    # Asked again (another page of the same gateway): from the cache, no render.
    other = open_at(browser, gateway.url)
    try:
        open_menu_and_wait(other, len(names))
        assert gateway.metrics()["thumbnails"] == {"rendered": len(names), "cached": len(names)}
        assert gateway.host.service.overrides.rendered == len(names)
    finally:
        other.page.close()
    # A picture applies its preset.
    page.page.locator("[data-testid=preset-thumb][data-preset=illustration]").click()
    wait_until(
        lambda: gateway.host.style.to_dict(),
        lambda s: s == presets.get("illustration", gateway.host.service.state.meta).to_dict(),
    )
    page.settle()
