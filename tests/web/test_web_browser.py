"""The page in headless Chromium (Playwright) against the gateway and the real
host loop with synthetic workers (cluster.service.local): fast checks of
every interaction. The same
flows against the real MPI service are in test_web_service.py, which imports
the helpers below."""

from __future__ import annotations

import contextlib
import io
import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from PIL import Image

from cluster.client import Client
from cluster.service.local import LocalService, phantom_meta
from cluster.style import presets
from cluster.web import BackgroundGateway, GatewayConfig
from testkit import need

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
TOKEN = "browser-test-token"

pytestmark = [pytest.mark.browser, pytest.mark.timeout(120)]


# ---------------------------------------------------------------- helpers (shared)


def need_browser():
    """Playwright's sync API, or skip when Chromium or Playwright is missing."""
    if not CHROMIUM.exists():
        need(
            "browser",
            "Debian chromium (/usr/bin/chromium) is not installed; `make test` installs it",
        )
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        need("browser", "playwright is not installed in this environment")
    return sync_playwright


class PageDriver:
    """A page of the web client with waits on its test hooks (window.__npr)."""

    def __init__(self, page: Any) -> None:
        self.page = page
        self.console: list[str] = []
        page.on("console", lambda m: self.console.append(f"{m.type}: {m.text}"))
        page.on("pageerror", lambda e: self.console.append(f"pageerror: {e}"))

    def hooks(self) -> dict[str, Any]:
        return self.page.evaluate(
            "JSON.parse(JSON.stringify({state: __npr.state, stateVersion: __npr.stateVersion,"
            " frameCount: __npr.frameCount, lastFrameHash: __npr.lastFrameHash,"
            " lastFrame: __npr.lastFrame, style: __npr.style, errors: __npr.errors,"
            " latency: __npr.latency, drafts: __npr.drafts, stills: __npr.stills}))"
        )

    def wait_frame(self, after: int = 0, still: bool = True, timeout_s: float = 60) -> dict:
        """Wait for frame number > ``after`` (a full-quality one if ``still``)."""
        cond = f"__npr.frameCount > {after}"
        if still:
            cond += " && __npr.lastFrame && !__npr.lastFrame.draft"
        self.page.wait_for_function(f"window.__npr && {cond}", timeout=timeout_s * 1000)
        return self.hooks()

    def settle(self, timeout_s: float = 60) -> dict:
        """Wait until every input sent is handled and the still frame is shown."""
        try:
            self.page.wait_for_function("window.__npr && __npr.idle()", timeout=timeout_s * 1000)
        except Exception as exc:
            raise AssertionError(f"page did not settle: {exc}\n" + "\n".join(self.console)) from exc
        return self.hooks()

    def pixel_stats(self) -> dict[str, Any]:
        return self.page.evaluate("__npr.pixelStats()")

    def set_range(self, testid: str, value: float) -> None:
        self.page.evaluate(
            """([id, v]) => {
                const el = document.querySelector(`[data-testid=${id}]`);
                el.value = v;
                el.dispatchEvent(new Event('input', {bubbles: true}));
                el.dispatchEvent(new Event('change', {bubbles: true}));
            }""",
            [testid, value],
        )

    def drag_canvas(self, dx: float, dy: float, steps: int = 8, shift: bool = False) -> None:
        box = self.page.locator("[data-testid=canvas]").bounding_box()
        x0, y0 = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        if shift:
            self.page.keyboard.down("Shift")
        self.page.mouse.move(x0, y0)
        self.page.mouse.down()
        for i in range(1, steps + 1):
            self.page.mouse.move(x0 + dx * i / steps, y0 + dy * i / steps)
            time.sleep(0.02)
        self.page.mouse.up()
        if shift:
            self.page.keyboard.up("Shift")

    def upload(self, name: str, data: bytes) -> None:
        self.page.set_input_files(
            "[data-testid=load-style]",
            files=[{"name": name, "mimeType": "application/json", "buffer": data}],
        )

    def error_text(self) -> str:
        loc = self.page.locator("[data-testid=error]")
        return loc.inner_text() if loc.is_visible() else ""


def wait_until(read: Any, done: Any, timeout_s: float = 10.0, every_s: float = 0.05) -> Any:
    """Call ``read()`` until ``done(value)`` holds; that value (AssertionError on timeout)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = read()
        if done(value):
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"not reached within {timeout_s:g} s: {value!r}")
        time.sleep(every_s)


def open_page(browser: Any, url: str) -> PageDriver:
    page = browser.new_page(viewport={"width": 1280, "height": 1000})
    driver = PageDriver(page)
    page.goto(url)
    return driver


def preset_style(name: str):
    """The real preset, as the host resolves ``preset:NAME`` for its volume."""
    return presets.get(name, phantom_meta())


# ---------------------------------------------------------------- fixtures


@contextlib.contextmanager
def gateway_for(host: LocalService, token: str = TOKEN) -> Iterator[Any]:
    """A gateway in front of ``host`` on a free port (``gw.host`` is ``host``)."""
    with BackgroundGateway(GatewayConfig(connect=host.endpoint, port=0, token=token)) as gw:
        gw.host = host
        yield gw


@pytest.fixture(scope="module")
def fake_gateway():
    with LocalService(delay_s=0.01) as host, gateway_for(host) as gw:
        yield gw


@pytest.fixture(scope="module")
def page(browser, fake_gateway):
    """One page for the module (opening one costs seconds); tests start from
    whatever state the previous one left and settle first."""
    driver = open_page(browser, fake_gateway.url + "&size=160x160")
    driver.wait_frame()
    yield driver
    driver.page.close()


# ---------------------------------------------------------------- tests


def test_page_loads_and_shows_a_frame(page):
    h = page.hooks()
    assert h["state"] == "open" and h["frameCount"] >= 1
    stats = page.pixel_stats()
    assert (stats["width"], stats["height"]) == (160, 160)
    assert stats["std"] > 10 and stats["distinct"] > 20  # not a blank canvas
    assert "160x160" in page.page.locator("[data-testid=frame-info]").inner_text()
    assert "render" in page.page.locator("[data-testid=timings]").inner_text()


def test_drag_gives_newer_version_different_image_then_a_still(page):
    before = page.settle()
    page.drag_canvas(60, 25)
    after = page.settle()
    assert after["stateVersion"] > before["stateVersion"]
    assert after["lastFrameHash"] != before["lastFrameHash"]
    assert after["drafts"] > before["drafts"]  # drafts while dragging ...
    assert not after["lastFrame"]["draft"]  # ... then one full-quality still
    assert after["lastFrame"]["quality"] == 90


def check_status_draft_while_dragging_still_at_rest(page: PageDriver) -> None:
    """Shared with test_web_service.py: the status line's quality during and after a drag."""
    page.settle()
    page.page.evaluate("__npr.qualities.length = 0")
    page.drag_canvas(90, 30, steps=16)
    last = page.settle()["lastFrame"]
    shown = page.page.evaluate("__npr.qualities")
    during = [q for q in shown if q["busy"]]
    # Drafts while the pointer is down (an interactive host may slip in a still
    # pass when the pointer pauses longer than its idle gap: most are drafts).
    drafts = [q for q in during if q["kind"] == "draft" and q["label"].startswith("draft")]
    assert drafts and len(drafts) * 2 >= len(during), shown
    assert shown[-1]["kind"] == "still" and not shown[-1]["busy"], shown
    status = page.page.locator("[data-testid=quality]").inner_text()
    # At rest: the final still, every refinement pass done.
    assert not last["draft"] and last["final"] and last["pass"] == last["passes"]
    assert status == f"still {last['passes']}/{last['passes']}"


def test_status_shows_draft_while_dragging_and_still_at_rest(page):
    check_status_draft_while_dragging_still_at_rest(page)


RECORD_SENT = """() => {
  if (!window.__sent) {
    window.__sent = [];
    const send = WebSocket.prototype.send;
    WebSocket.prototype.send = function (data) {
      window.__sent.push(data);
      return send.call(this, data);
    };
  }
  window.__sent.length = 0;
}"""


def last_view_message(page: PageDriver) -> dict:
    sent = [json.loads(m) for m in page.page.evaluate("window.__sent")]
    views = [m for m in sent if m["type"] == "view"]
    assert views, sent
    return views[-1]


def test_clip_handles_and_view_plane_send_view_patches(page, fake_gateway):

    page.settle()
    page.page.evaluate(RECORD_SENT)
    page.set_range("clip-x-max", 0.25)  # the fake volume is the unit cube: faces at +-0.5
    page.settle()
    msg = last_view_message(page)
    assert msg["patch"] is True and msg["view"] == {"clip": [[1, 0, 0, 0.25]]}
    page.set_range("clip-y-min", -0.2)
    page.settle()
    assert last_view_message(page)["view"]["clip"] == [[1, 0, 0, 0.25], [0, -1, 0, 0.2]]
    assert fake_gateway.host.view.to_dict()["clip"] == [[1, 0, 0, 0.25], [0, -1, 0, 0.2]]
    page.page.locator("[data-testid=clip-reset]").click()
    page.page.locator("[data-testid=clip-view]").click()
    page.settle()
    view = page.page.evaluate("__npr.view")
    f = [c - e for c, e in zip(view["center"], view["eye"], strict=True)]
    norm = sum(v * v for v in f) ** 0.5
    f = [v / norm for v in f]
    d = sum(a * b for a, b in zip(f, view["center"], strict=True))
    (plane,) = last_view_message(page)["view"]["clip"]
    assert plane == pytest.approx([-f[0], -f[1], -f[2], -d], abs=1e-6)
    page.page.locator("[data-testid=clip-reset]").click()
    page.settle()
    assert last_view_message(page)["view"]["clip"] == []
    assert fake_gateway.host.view.to_dict()["clip"] == []


def test_wheel_and_double_click_reset(page, fake_gateway):
    start = page.settle()
    page.page.mouse.move(*_canvas_centre(page))
    page.page.mouse.wheel(0, 300)
    zoomed = page.settle()
    assert fake_gateway.host.view.ortho_height > 1.2 + 1e-6
    assert zoomed["lastFrameHash"] != start["lastFrameHash"]
    page.page.locator("[data-testid=canvas]").dblclick()
    page.settle()
    assert fake_gateway.host.view.ortho_height == pytest.approx(1.2)


def _canvas_centre(page: PageDriver) -> tuple[float, float]:
    box = page.page.locator("[data-testid=canvas]").bounding_box()
    return box["x"] + box["width"] / 2, box["y"] + box["height"] / 2


def test_silhouette_width_changes_image(page, fake_gateway):
    before = page.settle()
    page.set_range("sil-width", 0.7)
    after = page.settle()
    assert after["style"]["sets"][0]["silhouette"]["width"] == pytest.approx(0.7)
    assert fake_gateway.host.style.sets[0].silhouette.width == pytest.approx(0.7)
    assert after["lastFrameHash"] != before["lastFrameHash"]


def test_add_rename_reorder_disable_remove_sets(page, fake_gateway):
    before = page.settle()
    page.page.locator("[data-testid=set-add]").click()
    two = page.settle()
    assert len(two["style"]["sets"]) == 2
    assert two["lastFrameHash"] != before["lastFrameHash"]
    page.page.locator("[data-testid=set-name]").fill("skin")
    page.page.locator("[data-testid=set-name]").press("Enter")
    page.settle()
    assert [s.name for s in fake_gateway.host.style.sets][1] == "skin"
    page.page.locator("[data-testid=set-up]").click()
    page.settle()
    assert [s.name for s in fake_gateway.host.style.sets][0] == "skin"
    page.page.locator("[data-testid=set-enabled-0]").uncheck()
    page.settle()
    assert fake_gateway.host.style.sets[0].enabled is False
    page.page.locator("[data-testid=set-remove]").click()
    one = page.settle()
    assert len(one["style"]["sets"]) == 1


def test_transfer_editor_add_and_remove_points(page, fake_gateway):
    page.settle()
    n0 = len(fake_gateway.host.style.sets[0].transfer.points)
    tf = page.page.locator("[data-testid=tf-editor]")
    box = tf.bounding_box()
    tf.dblclick(position={"x": box["width"] * 0.3, "y": box["height"] * 0.3})
    page.settle()
    pts = fake_gateway.host.style.sets[0].transfer.points
    assert len(pts) == n0 + 1
    added = [p for p in pts if abs(p[4] - 0.7) < 0.1]
    assert added, pts  # height on the canvas is opacity (0.3 from the top = ~0.7)
    # Right-click the new point removes it again.
    tf.click(position={"x": box["width"] * 0.3, "y": box["height"] * 0.3}, button="right")
    page.settle()
    assert len(fake_gateway.host.style.sets[0].transfer.points) == n0


def test_scene_specular_gradient_and_position_controls_reach_the_host(page, fake_gateway):
    page.settle()
    p = page.page
    p.locator("[data-testid=background]").fill("#336699")
    p.locator("[data-testid=depth-enabled]").uncheck()
    p.locator("[data-testid=depth-far]").fill("#ff0000")
    p.locator("[data-testid=light-x]").fill("0.25")
    p.locator("[data-testid=light-x]").press("Enter")
    page.set_range("sampling", 2)
    page.set_range("spec-strength", 1.5)
    page.set_range("spec-shininess", 64)
    p.locator("[data-testid=spec-color]").fill("#00ff00")
    p.locator("[data-testid=pos-enabled]").check()
    p.select_option("[data-testid=pos-space]", "object")
    p.locator("[data-testid=pos-ay]").fill("1")
    p.locator("[data-testid=pos-ay]").press("Enter")
    p.locator("[data-testid=pos-az]").fill("0")
    p.locator("[data-testid=pos-az]").press("Enter")
    # Drag the last G2 point down to half height.
    g2 = p.locator("[data-testid=g2-editor]")
    box = g2.bounding_box()
    last = fake_gateway.host.style.sets[0].gradient.outline[-1]
    y_of = lambda f: box["y"] + 6 + (1 - f / 2) * (box["height"] - 12)  # noqa: E731 (yMax 2)
    p.mouse.move(box["x"] + box["width"] - 6, y_of(last[1]))
    p.mouse.down()
    p.mouse.move(box["x"] + box["width"] - 6, y_of(0.5), steps=4)
    p.mouse.up()
    page.settle()
    st = fake_gateway.host.style
    assert st.background == pytest.approx((0.2, 0.4, 0.6))
    assert st.depth_cue.enabled is False and st.depth_cue.far == (1.0, 0.0, 0.0)
    assert st.light[0] == pytest.approx(0.25) and st.sampling == 2
    s0 = st.sets[0]
    assert (s0.specular.strength, s0.specular.shininess) == (1.5, 64)
    assert s0.specular.color == (0.0, 1.0, 0.0)
    assert s0.position.enabled and s0.position.space == "object"
    assert s0.position.axis == pytest.approx((0.0, 1.0, 0.0))
    assert s0.gradient.outline[-1][1] == pytest.approx(0.5, abs=0.05)


def test_classification_menu_sets_the_field_and_follows_the_host(page, fake_gateway):
    page.settle()
    menu = page.page.locator("[data-testid=classification]")
    assert menu.input_value() == fake_gateway.host.style.classification
    menu.select_option("interpolated")
    after = page.settle()
    assert fake_gateway.host.style.classification == "interpolated"
    assert after["style"]["classification"] == "interpolated"
    menu.select_option("corners")
    page.settle()
    assert fake_gateway.host.style.classification == "corners"
    # Another client's choice reaches the idle page's menu.
    with Client(fake_gateway.host.endpoint) as other:
        other.patch_style({"classification": "interpolated"})
    page.page.wait_for_function(
        "document.querySelector('[data-testid=classification]').value === 'interpolated'",
        timeout=5000,
    )
    menu.select_option("corners")
    page.settle()
    assert fake_gateway.host.style.classification == "corners"


def test_cel_toggle_moves_tone_keys_close(page, fake_gateway):
    page.settle()
    page.page.locator("[data-testid=tone-cel]").check()
    page.settle()
    keys = fake_gateway.host.style.sets[0].tone.keys
    gaps = [b[0] - a[0] for a, b in zip(keys, keys[1:], strict=False)]
    assert len(keys) == 4 and min(gaps) < 0.1  # an abrupt step at N.L = 0
    page.page.locator("[data-testid=tone-cel]").uncheck()
    page.settle()
    keys = fake_gateway.host.style.sets[0].tone.keys
    assert [k[0] for k in keys] == [-1.0, 1.0]


def test_tone_bands_slider_sets_bands_and_1_means_off(page, fake_gateway):
    page.settle()
    page.page.locator("[data-testid=tone-bands]").fill("4")
    page.settle()
    assert fake_gateway.host.style.sets[0].tone.bands == 4
    page.page.locator("[data-testid=tone-bands]").fill("1")
    page.settle()
    assert fake_gateway.host.style.sets[0].tone.bands == 0


def test_halo_controls_set_the_frame_wide_halo(page, fake_gateway):
    page.settle()
    page.page.locator("[data-testid=halo-enabled]").check()
    page.settle()
    page.page.locator("[data-testid=halo-width]").fill("9")
    page.settle()
    page.page.locator("[data-testid=halo-strength]").fill("0.8")
    page.settle()
    halo = fake_gateway.host.style.halo
    assert (halo.enabled, halo.width, halo.strength) == (True, 9, 0.8)
    page.page.locator("[data-testid=halo-enabled]").uncheck()
    page.settle()
    assert not fake_gateway.host.style.halo.enabled


def _png(w: int, h: int) -> bytes:
    out = io.BytesIO()
    Image.new("RGB", (w, h), (200, 120, 40)).save(out, format="PNG")
    return out.getvalue()


def test_sphere_picker_built_ins_and_uploads_reach_the_host(page, fake_gateway):
    page.settle()
    sphere = lambda: fake_gateway.host.style.sets[0].lit_sphere  # noqa: E731
    page.page.select_option("[data-testid=sphere-image]", "metal")
    page.page.locator("[data-testid=sphere-enabled]").check()
    page.settle()
    assert (sphere().enabled, sphere().image) == (True, "metal")
    files = [{"name": "s.png", "mimeType": "image/png", "buffer": _png(48, 48)}]
    page.page.set_input_files("[data-testid=sphere-file]", files=files)
    wait_until(lambda: sphere().image, lambda image: image.startswith("upload:"))
    page.settle()
    assert sphere().enabled and sphere().pixels is not None
    assert page.page.locator("[data-testid=sphere-image]").input_value() == sphere().image
    kept = fake_gateway.host.style
    files = [{"name": "wide.png", "mimeType": "image/png", "buffer": _png(64, 32)}]
    page.page.set_input_files("[data-testid=sphere-file]", files=files)
    wait_until(page.error_text, lambda text: "not square" in text)
    assert fake_gateway.host.style == kept
    page.page.locator("[data-testid=sphere-enabled]").uncheck()
    page.settle()
    assert not sphere().enabled


def test_preset_menu_and_preset_json_upload_change_the_style(page, fake_gateway):
    page.settle()
    page.page.select_option("[data-testid=preset-select]", "illustration")
    after = page.settle()
    assert after["style"] == preset_style("illustration").to_dict()
    doc = preset_style("depth-cue").to_dict()
    page.upload("depth-cue.json", json.dumps(doc).encode())
    after = page.settle()
    assert after["style"] == doc
    assert fake_gateway.host.style.to_dict() == doc


def test_bad_uploads_show_errors_and_keep_frame_and_style(page, fake_gateway):
    before = page.settle()
    page.upload("broken.json", b"{ not json")
    page.page.wait_for_function("__npr.errors.length > 0")
    assert "not JSON" in page.error_text()
    bad = json.loads(json.dumps(before["style"]))
    bad["sets"][0]["silhouette"]["width"] = 5
    page.upload("bad.json", json.dumps(bad).encode())
    page.page.wait_for_function("__npr.errors.length > 1")
    text = page.error_text()
    assert "sets[0].silhouette.width" in text and "5" in text  # the host's own message
    after = page.settle()  # every input answered: no frame is on its way
    assert after["frameCount"] == before["frameCount"]
    assert after["lastFrameHash"] == before["lastFrameHash"]
    assert after["style"] == before["style"]
    slider = page.page.locator("[data-testid=sil-width]").input_value()
    assert float(slider) == pytest.approx(before["style"]["sets"][0]["silhouette"]["width"])


def test_latency_readout_and_metrics(page, fake_gateway):
    page.settle()
    reported = fake_gateway.metrics()["latency_ms"]["total"]
    page.drag_canvas(-40, 30)
    after = page.settle()
    lat = after["latency"]
    assert lat["count"] >= 1 and lat["p50"] > 0 and lat["p95"] >= lat["p50"]
    text = page.page.locator("[data-testid=latency]").inner_text()
    assert "p50" in text and any(ch.isdigit() for ch in text)
    # The page reports its new samples once a second.
    snap = wait_until(lambda: fake_gateway.metrics(), lambda m: m["latency_ms"]["total"] > reported)
    assert snap["latency_ms"]["count"] >= 1 and snap["latency_ms"]["p95"] is not None


def test_wrong_token_is_refused_and_shown(browser, fake_gateway):
    driver = open_page(browser, fake_gateway.base + "/?token=not-the-token")
    driver.page.wait_for_function("__npr.state === 'closed' || __npr.state === 'error'")
    driver.page.wait_for_function("__npr.errors.length > 0")
    assert driver.hooks()["frameCount"] == 0
    assert driver.error_text()
    driver.page.close()


def test_screenshot_artifact(page, artifacts):
    page.settle()
    path = artifacts / "web-fake-host.png"
    page.page.screenshot(path=str(path), full_page=True)
    assert path.stat().st_size > 10_000


# ---------------------------------------------------------------- other clients, reconnecting

SIL_WIDTH = "Number(document.querySelector('[data-testid=sil-width]').value)"


def test_style_and_view_from_another_client_reach_the_panels(page, fake_gateway):
    """A second client (the Python client, straight to the host) sets the
    silhouette width and the view: the idle page's slider and camera follow
    within a few seconds, and a frame of that version is shown."""
    before = page.settle()
    page.page.locator("[data-testid=sil-width]").focus()  # focus alone is not editing
    style = fake_gateway.host.style.to_dict()
    width = 0.42 if abs(style["sets"][0]["silhouette"]["width"] - 0.42) > 0.05 else 0.63
    for s in style["sets"]:  # the slider shows whichever set is selected
        s["silhouette"]["width"] = width
    with Client(fake_gateway.host.endpoint) as other:
        version = other.set_style(style)["version"]
        version = other.patch_view({"ortho_height": 0.95})["version"]
    page.page.wait_for_function(f"{SIL_WIDTH} === {width}", timeout=5000)
    page.page.wait_for_function(
        f"__npr.lastFrame.version >= {version} && !__npr.lastFrame.draft", timeout=5000
    )
    after = page.settle()
    assert after["style"]["sets"][0]["silhouette"]["width"] == pytest.approx(width)
    assert after["lastFrameHash"] != before["lastFrameHash"]
    assert page.page.evaluate("__npr.view.ortho_height") == pytest.approx(0.95)
    out = page.page.locator("#sil-width-out").inner_text()
    assert float(out) == pytest.approx(width)
    # The page's next zoom starts from the other client's camera, not its own old one.
    page.page.mouse.move(*_canvas_centre(page))
    page.page.mouse.wheel(0, 100)
    page.settle()
    assert 0.95 < fake_gateway.host.view.ortho_height < 1.2


def test_another_clients_style_waits_while_the_user_drags(page, fake_gateway):
    """While a pointer is held on the page, another client's state is kept
    pending; it is applied once the pointer is released."""
    page.settle()
    width = page.page.evaluate(SIL_WIDTH)
    new = 0.15 if width > 0.3 else 0.55
    page.page.mouse.move(*_canvas_centre(page))
    page.page.mouse.down()  # holding, not moving: no input sent, but busy
    try:
        style = fake_gateway.host.style.to_dict()
        for s in style["sets"]:
            s["silhouette"]["width"] = new
        with Client(fake_gateway.host.endpoint) as other:
            other.set_style(style)
        page.page.wait_for_function("__npr.statePending()", timeout=5000)
        deferred = page.page.evaluate("__npr.stateDeferrals")
        # Two more retries of the settle timer, each finding the pointer held.
        page.page.wait_for_function(f"__npr.stateDeferrals >= {deferred + 2}", timeout=5000)
        assert page.page.evaluate(SIL_WIDTH) == pytest.approx(width)
        assert page.page.evaluate("__npr.statePending()")
    finally:
        page.page.mouse.up()
    page.page.wait_for_function(f"{SIL_WIDTH} === {new}", timeout=5000)
    assert page.settle()["style"]["sets"][0]["silhouette"]["width"] == pytest.approx(new)


def test_page_reconnects_after_the_gateway_restarts(browser):
    """The gateway goes away (closing the page's WebSocket with 1001) and comes
    back on the same port: the page counts down, reports each failure, then
    reconnects, reloads the hello and shows frames again."""
    with LocalService() as host:
        cfg = GatewayConfig(connect=host.endpoint, port=0, token=TOKEN)
        gw = BackgroundGateway(cfg)
        driver = open_page(browser, gw.url + "&size=96x96")
        try:
            first = driver.wait_frame()
            driver.settle()
            gw.close()
            driver.page.wait_for_function("__npr.state === 'reconnecting'", timeout=10_000)
            conn = driver.page.locator("[data-testid=conn]")
            counting = "document.querySelector('[data-testid=conn]').textContent"
            driver.page.wait_for_function(f"{counting}.startsWith('reconnecting in')", timeout=5000)
            # Down for long enough that at least one retry fails (1 s, then 2 s).
            driver.page.wait_for_function(
                "__npr.errors.some(e => e.message.startsWith('reconnect attempt'))", timeout=10_000
            )
            text = conn.inner_text()
            assert text.startswith("reconnecting in") and text.endswith(" s")
            assert driver.page.evaluate("__npr.connected") is False
            errors = [e["message"] for e in driver.hooks()["errors"]]
            assert any("connection closed (code 1001" in m for m in errors), errors
            with Client(host.endpoint) as other:  # changed while the page was away
                other.set_style("preset:illustration")
            gw = BackgroundGateway(GatewayConfig(connect=host.endpoint, port=gw.port, token=TOKEN))
            driver.page.wait_for_function(
                "__npr.reconnects >= 1 && __npr.state === 'open'", timeout=20_000
            )
            back = driver.wait_frame(after=first["frameCount"])
            assert back["style"] == preset_style("illustration").to_dict()
            width = preset_style("illustration").sets[0].silhouette.width
            assert page_width(driver) == pytest.approx(width)
            assert conn.inner_text() == "open"
            assert driver.error_text() == ""  # cleared on reconnect, kept in __npr.errors
            settled = driver.settle()
            driver.set_range("sil-width", 0.3)  # inputs work again
            after = driver.settle()
            assert host.style.sets[0].silhouette.width == pytest.approx(0.3)
            assert after["frameCount"] > settled["frameCount"]
            assert after["lastFrameHash"] != settled["lastFrameHash"]
        finally:
            driver.page.close()
            gw.close()


def page_width(driver: PageDriver) -> float:
    return driver.page.evaluate(SIL_WIDTH)


def test_page_stops_retrying_when_the_restarted_gateway_refuses_its_token(browser):
    """A gateway back with another token answers the retry with 403: the page
    says so and stops (no silent loop)."""
    with LocalService() as host:
        gw = BackgroundGateway(GatewayConfig(connect=host.endpoint, port=0, token=TOKEN))
        driver = open_page(browser, gw.url)
        try:
            driver.wait_frame()
            gw.close()
            driver.page.wait_for_function("__npr.state === 'reconnecting'", timeout=10_000)
            cfg = GatewayConfig(connect=host.endpoint, port=gw.port, token="another-token-entirely")
            gw = BackgroundGateway(cfg)
            driver.page.wait_for_function("__npr.state === 'refused'", timeout=20_000)
            assert "refuses this page's token" in driver.error_text()
            rejected = gw.metrics()["rejected_connections"]
            # No retry is scheduled (a pending one would show its delay), and none went out.
            assert driver.page.evaluate("__npr.retryInMs") is None
            assert driver.page.evaluate("__npr.state") == "refused"
            assert gw.metrics()["rejected_connections"] == rejected
        finally:
            driver.page.close()
            gw.close()
