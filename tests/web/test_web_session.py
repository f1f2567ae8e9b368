"""Sessions, undo/redo and captures in headless Chromium (Playwright), on real pictures.

The host is the real host loop (cluster.service.local) whose synthetic
workers draw with the offline pipeline (cluster.offline, CPU backend) on
builtin:phantom@24 in 2 bricks, so frames are the rendering model's and clip
planes show; a capture is compared with ``npr-cluster render --session`` of
the session the page sent. Frames are 96x96, captures 120x80.
"""

from __future__ import annotations

import json
import zlib
from base64 import urlsafe_b64decode
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from test_web_browser import TOKEN, PageDriver, gateway_for

from cluster.cli import main as cli
from cluster.client import Client
from cluster.host.policy import DEFAULT_FPS, Policy
from cluster.offline import OfflineRenderer
from cluster.protocol.quality import Quality
from cluster.service.local import BRICK, VOLUME, WORKERS, LocalService
from cluster.style import View
from cluster.volume import resolve
from testkit import wait_until

pytestmark = [pytest.mark.browser, pytest.mark.timeout(180)]

SIZE = 96


@pytest.fixture(scope="module")
def offline():
    path = resolve(VOLUME, WORKERS, BRICK, progress=False)
    with OfflineRenderer(path, backend="cpu") as renderer:
        yield renderer


@pytest.fixture(scope="module")
def gateway(offline):
    """The real host with workers that render each pass with the offline pipeline."""

    def draw(view: View, style: Any, command: dict[str, Any]) -> np.ndarray:
        quality = Quality(**command["quality"])
        return offline.render_pass(style, View.from_dict(command["view"]), quality)[0]

    # Interactive (drafts while input moves), with a short idle gap: each edit settles fast.
    policy = Policy(DEFAULT_FPS, idle_gap_s=0.03)
    with LocalService(draw=draw, view=View(size=(SIZE, SIZE)), policy=policy) as host:
        with gateway_for(host) as gw:
            yield gw


def open_page(browser: Any, url: str) -> tuple[Any, PageDriver]:
    context = browser.new_context(viewport={"width": 1280, "height": 1000}, accept_downloads=True)
    driver = PageDriver(context.new_page())
    driver.page.goto(url)
    driver.wait_frame()
    return context, driver


@pytest.fixture()
def page(browser, gateway):
    context, driver = open_page(browser, f"{gateway.url}&size={SIZE}x{SIZE}")
    driver.settle()
    yield driver
    context.close()


def pixels(page: PageDriver) -> np.ndarray:
    """The canvas as (H, W, 4) uint8 (after the page has settled on the final still)."""
    data = page.page.evaluate(
        "(() => { const c = document.getElementById('view');"
        " return Array.from(c.getContext('2d').getImageData(0, 0, c.width, c.height).data); })()"
    )
    side = int(round((len(data) // 4) ** 0.5))
    return np.asarray(data, np.uint8).reshape(side, side, 4)


def settle_step(page: PageDriver) -> None:
    """Settle, and wait until the page's history has taken the settled session."""
    page.settle()
    page.page.wait_for_function("__npr.historyTaken()")


def same_frame(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal within 1/255 per channel."""
    return a.shape == b.shape and int(np.abs(a.astype(int) - b.astype(int)).max()) <= 1


def edit_style_view_clip(page: PageDriver, width: float, clip: float, dx: float) -> None:
    page.set_range("sil-width", width)
    page.settle()
    page.drag_canvas(dx, 10)
    page.settle()
    page.set_range("clip-x-max", clip)
    page.settle()


def save_session(page: PageDriver, path: Path) -> dict:
    with page.page.expect_download() as download:
        page.page.locator("[data-testid=save-session]").click()
    download.value.save_as(path)
    return json.loads(path.read_text())


def load_session(page: PageDriver, name: str, data: bytes) -> None:
    page.page.set_input_files(
        "[data-testid=load-session]",
        files=[{"name": name, "mimeType": "application/json", "buffer": data}],
    )


def last_error(page: PageDriver) -> dict | None:
    return page.page.evaluate("__npr.lastError")


def test_session_round_trip_and_bad_session_files(page, gateway, tmp_path):
    edit_style_view_clip(page, 0.45, 0.1, 50)
    host = gateway.host
    assert host.view.clip == ((1.0, 0.0, 0.0, 0.1),)
    saved_frame = pixels(page)
    doc = save_session(page, tmp_path / "session.json")
    assert doc["format"] == "npr-cluster-session" and doc["volume"]["id"]
    assert doc["view"] == host.view.to_dict() and doc["style"] == host.style.to_dict()
    # Move everything away, then reload the page: it shows the host's (changed) state.
    edit_style_view_clip(page, 0.1, 0.4, -80)
    page.page.reload()
    page.wait_frame()
    page.settle()
    assert not same_frame(pixels(page), saved_frame)
    # Bad files change nothing and say why.
    before = (host.view, host.style, pixels(page))
    bad_files = {
        "corrupt.json": (b"{ not json", "is not JSON"),
        "style.json": (json.dumps(host.style.to_dict()).encode(), "format must be"),
        "wrong.json": (
            json.dumps({**doc, "style": {"passes": 0}}).encode(),
            "style: passes must be in [1, 64]",
        ),
    }
    for name, (data, message) in bad_files.items():
        errors = len(page.page.evaluate("__npr.errors"))
        load_session(page, name, data)
        wait_until(lambda n=errors: len(page.page.evaluate("__npr.errors")) > n)
        err = last_error(page)
        assert err["request"] == "session" and message in err["message"], err
        assert name in err["message"] and "nothing loaded" in err["message"]
        page.settle()
        assert (host.view, host.style) == before[:2]
        assert same_frame(pixels(page), before[2])
    # The saved file brings the saved frame back.
    load_session(page, "session.json", (tmp_path / "session.json").read_bytes())
    assert wait_until(lambda: gateway.host.view.to_dict() == doc["view"])
    page.settle()
    assert host.view.to_dict() == doc["view"] and host.style.to_dict() == doc["style"]
    assert page.page.evaluate("__npr.view") == doc["view"]
    assert page.page.locator("[data-testid=clip-x-max]").input_value() == "0.1"
    assert same_frame(pixels(page), saved_frame)


def test_session_for_another_volume_loads_what_fits(page, gateway, tmp_path):
    page.settle()
    doc = save_session(page, tmp_path / "mine.json")
    other = dict(doc)
    other["volume"] = {"id": "0123456789abcdef", "name": "knee", "shape_zyx": [40, 80, 80],
                       "world_size_xyz": [1.0, 1.0, 0.5]}  # fmt: skip
    other["view"] = {**doc["view"], "eye": [2.0, 1.0, 2.0], "clip": [[0, 1, 0, 0.05]]}
    other["style"] = {**doc["style"], "background": [0.1, 0.2, 0.3]}
    host = gateway.host
    camera = host.view
    load_session(page, "knee.json", json.dumps(other).encode())
    page.page.wait_for_function("__npr.lastError && __npr.lastError.code === 'another_volume'")
    page.settle()
    message = last_error(page)["message"]
    assert "knee" in message and "loaded its style" in message and "kept the camera" in message
    assert host.style.background == (0.1, 0.2, 0.3)
    assert host.view == camera  # the camera and clip planes are this volume's
    # The same box: everything fits.
    other["volume"]["world_size_xyz"] = doc["volume"]["world_size_xyz"]
    load_session(page, "knee.json", json.dumps(other).encode())
    page.page.wait_for_function("__npr.lastError.message.includes('loaded it all')")
    page.settle()
    assert host.view.to_dict() == other["view"] | {"clip": [[0.0, 1.0, 0.0, 0.05]]}


def test_copied_link_opens_the_same_frame_in_another_context(browser, page, gateway):
    edit_style_view_clip(page, 0.6, 0.2, 40)
    frame = pixels(page)
    session = page.page.evaluate("__npr.actions.copyLink()")
    link = page.page.evaluate("__npr.link")
    assert session == link and "#session=" in link
    packed = link.split("#session=", 1)[1]
    sent = json.loads(zlib.decompress(urlsafe_b64decode(packed + "=" * (-len(packed) % 4)), -15))
    assert sent["view"] == gateway.host.view.to_dict()
    assert TOKEN not in link.split("#", 1)[1]  # the fragment carries no secret
    # Someone moves the shared state on; the link still opens the copied frame.
    with Client(gateway.host.endpoint) as other:
        other.patch_style({"background": [0.9, 0.5, 0.5]})
        other.patch_view({"clip": []})
    context, fresh = open_page(browser, link)
    try:
        assert wait_until(lambda: gateway.host.style.to_dict() == sent["style"])
        fresh.settle()
        assert gateway.host.view.to_dict() == sent["view"]
        assert "#" not in fresh.page.url  # loaded once: a reload shows the shared state
        assert same_frame(pixels(fresh), frame)
    finally:
        context.close()
    # Without the token the link is refused: the fragment opens nothing by itself.
    context = browser.new_context()
    try:
        bare = PageDriver(context.new_page())
        bare.page.goto(link.replace(f"token={TOKEN}", "token=wrong"))
        bare.page.wait_for_function("__npr.state === 'closed' || __npr.state === 'error'")
        assert bare.page.evaluate("__npr.frameCount") == 0
    finally:
        context.close()
    # A cut link changes nothing and says so.
    with Client(gateway.host.endpoint) as other:
        other.patch_style({"background": [0.9, 0.5, 0.5]})
    context, cut = open_page(browser, link[:-12] + "AAAA")
    try:
        cut.page.wait_for_function("__npr.lastError && __npr.lastError.request === 'session'")
        assert "cannot be read" in cut.page.evaluate("__npr.lastError.message")
        cut.settle()
        assert gateway.host.style.background == (0.9, 0.5, 0.5)
    finally:
        context.close()


def test_undo_redo_restore_the_exact_earlier_frames(page, gateway):
    settle_step(page)
    assert page.page.evaluate("__npr.history.index") == 0
    frames, states = [pixels(page)], [(gateway.host.view, gateway.host.style)]
    for width, clip, dx in ((0.5, 0.3, 40), (0.3, -0.1, -60)):
        page.set_range("sil-width", width)  # a style edit
        settle_step(page)
        frames.append(pixels(page))
        page.drag_canvas(dx, 0)  # a view edit
        settle_step(page)
        frames.append(pixels(page))
        page.set_range("clip-y-max", clip)  # a clip edit
        settle_step(page)
        frames.append(pixels(page))
        states += [None, None, (gateway.host.view, gateway.host.style)]
    assert all(not same_frame(a, b) for a, b in zip(frames, frames[1:], strict=False))
    body = page.page.locator("body")
    for i in range(len(frames) - 2, -1, -1):
        if i % 2:
            body.press("Control+z")
        else:
            page.page.locator("[data-testid=undo]").click()
        page.page.wait_for_function(f"__npr.history.index === {i}")
        page.settle()
        assert same_frame(pixels(page), frames[i]), i
    assert (gateway.host.view, gateway.host.style) == states[0]
    for i in range(1, len(frames)):
        if i % 2:
            body.press("Control+Shift+z")
        else:
            page.page.locator("[data-testid=redo]").click()
        page.page.wait_for_function(f"__npr.history.index === {i}")
        page.settle()
        assert same_frame(pixels(page), frames[i]), i
    assert (gateway.host.view, gateway.host.style) == states[-1]


def test_undo_goes_back_at_least_50_steps(page, gateway):
    page.settle()
    light = page.page.locator("[data-testid=light-x]")
    light.fill("0")
    light.press("Enter")
    settle_step(page)
    first = gateway.host.style
    for i in range(1, 51):  # 50 edits, each one step
        light.fill(f"{0.01 * i:.2f}")
        light.press("Enter")
        settle_step(page)
    assert gateway.host.style.light[0] == pytest.approx(0.5)
    assert page.page.evaluate("__npr.history.length") >= 51  # at most 100 kept
    index = page.page.evaluate("__npr.history.index")
    page.page.evaluate("for (let i = 0; i < 50; i++) __npr.actions.undo()")  # as fast as keys go
    page.page.wait_for_function(f"__npr.history.index === {index - 50}")
    page.settle()
    assert gateway.host.style == first
    page.page.evaluate("__npr.actions.redo()")
    page.page.wait_for_function(f"__npr.history.index === {index - 49}")
    page.settle()
    assert gateway.host.style.light[0] == pytest.approx(0.01)


def test_capture_during_a_drag_is_the_full_still_of_the_session(page, gateway, tmp_path):
    page.settle()
    p = page.page
    p.locator("[data-testid=capture-width]").fill("120")
    p.locator("[data-testid=capture-height]").fill("80")
    box = p.locator("[data-testid=canvas]").bounding_box()
    x0, y0 = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    drafts = p.evaluate("__npr.drafts")
    p.mouse.move(x0, y0)
    p.mouse.down()
    for i in range(1, 6):
        p.mouse.move(x0 + 8 * i, y0 + 3 * i)
    p.wait_for_function(f"__npr.drafts > {drafts}")  # the drag is on: drafts are coming
    with p.expect_download() as download:
        assert p.evaluate("__npr.actions.capture()") is not None
        for i in range(6, 12):
            p.mouse.move(x0 + 8 * i, y0 + 3 * i)
    p.mouse.up()
    download.value.save_as(tmp_path / "capture.png")
    shot = np.asarray(Image.open(tmp_path / "capture.png").convert("RGB"))
    capture = p.evaluate("__npr.captures[__npr.captures.length - 1]")
    assert capture["final"] and not capture["draft"] and shot.shape == (80, 120, 3)
    assert capture["session"]["view"]["size"] == [120, 80]
    page.settle()
    assert gateway.host.view.size == (SIZE, SIZE)  # the shared view kept its size
    session = tmp_path / "captured.json"
    session.write_text(json.dumps(capture["session"]))
    out = tmp_path / "offline.png"
    argv = ["render", "--session", str(session), "-o", str(out), "--workers", str(WORKERS)]
    assert cli([*argv, "--brick", str(BRICK), "--backend", "cpu", "--quiet"]) == 0
    offline_shot = np.asarray(Image.open(out).convert("RGB"))
    assert np.abs(shot.astype(int) - offline_shot.astype(int)).max() <= 1
    # Over the cap, or no passes: a clear message, nothing sent.
    for field, value, message in (
        ("capture-width", "5000", "at most 4096 on the longer side; got 5000x80"),
        ("capture-passes", "0", "passes must be an integer in [1, 64]; got 0"),
    ):
        old = p.locator(f"[data-testid={field}]").input_value()
        p.locator(f"[data-testid={field}]").fill(value)
        p.locator("[data-testid=capture]").click()
        err = last_error(page)
        assert err["request"] == "capture" and message in err["message"], err
        p.locator(f"[data-testid={field}]").fill(old)
    assert p.evaluate("__npr.captures.length") == 1
    # Empty fields: the view's size and the style's passes, as they are now.
    for field in ("capture-width", "capture-height", "capture-passes"):
        p.locator(f"[data-testid={field}]").fill("")
    with p.expect_download():
        p.locator("[data-testid=capture]").click()
    second = p.evaluate("__npr.captures[1]")
    assert (second["width"], second["height"]) == (SIZE, SIZE)
    assert second["session"]["style"]["passes"] == gateway.host.style.passes
