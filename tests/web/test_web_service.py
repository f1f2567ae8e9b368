"""The page in headless Chromium against the real service: ``npr-cluster
serve`` under mpiexec (P = 2 workers, builtin:phantom@32, 16^3 bricks) and the
``npr-cluster web`` command as a subprocess, at 256x256. (The gateway's
refusals of a wrong token or Origin: test_web_gateway.py.)"""

from __future__ import annotations

import json
import re
import sys
import urllib.request
from pathlib import Path

import pytest
from test_web_browser import (
    CHROMIUM,
    CHROMIUM_ARGS,
    SIL_WIDTH,
    PageDriver,
    check_status_draft_while_dragging_still_at_rest,
    need_browser,
    open_page,
    wait_until,
)

from cluster.client import Client
from cluster.service.job import Job, ServiceJob
from testkit import need

MPIEXEC = Path(sys.executable).parent / "mpiexec"
TOKEN = "service-test-token"
SIZE = "256x256"

pytestmark = [pytest.mark.browser, pytest.mark.mpi, pytest.mark.slow, pytest.mark.timeout(240)]


@pytest.fixture(scope="module")
def service():
    if not MPIEXEC.exists():
        need("mpi", "mpiexec (the mpich wheel) is not installed beside this Python")
    proc = ServiceJob("builtin:phantom@32", 2, "--brick", "16", threads=1)
    try:
        yield proc.wait_ready(180)
    finally:
        proc.stop()


@pytest.fixture(scope="module")
def gateway(service):
    cmd = [sys.executable, "-m", "cluster.cli", "web", "--connect", service]
    cmd += ["--port", "0", "--token", TOKEN]
    proc = Job(cmd)
    try:
        url = proc.wait_for(r"open (http://\S+)", 60).group(1)
        yield url
    finally:
        proc.stop()


@pytest.fixture(scope="module")
def page(gateway):
    sync_playwright = need_browser()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        driver = open_page(browser, f"{gateway}&size={SIZE}")
        driver.wait_frame(timeout_s=120)
        driver.settle(timeout_s=120)
        yield driver
        browser.close()


def base(url: str) -> str:
    return url.split("/?", 1)[0]


def test_page_shows_a_rendered_frame(page: PageDriver):
    h = page.settle()
    assert h["state"] == "open" and h["frameCount"] >= 1
    stats = page.pixel_stats()
    assert (stats["width"], stats["height"]) == (256, 256)
    assert stats["std"] > 3 and stats["distinct"] > 50, stats  # the phantom, not a blank canvas
    timings = page.page.locator("[data-testid=timings]").inner_text()
    assert "render" in timings and "compose" in timings


def test_drag_gives_newer_version_and_different_image(page: PageDriver):
    before = page.settle()
    page.drag_canvas(70, 20)
    after = page.settle()
    assert after["stateVersion"] > before["stateVersion"]
    assert after["lastFrame"]["version"] > before["lastFrame"]["version"]
    assert after["lastFrameHash"] != before["lastFrameHash"]
    assert not after["lastFrame"]["draft"]


def test_status_shows_draft_while_dragging_and_the_final_still_at_rest(page: PageDriver):
    """The service's own drafts (reduced grid, pushed) while dragging, then its passes."""
    check_status_draft_while_dragging_still_at_rest(page)
    last = page.hooks()["lastFrame"]
    assert (last["true_width"], last["true_height"]) == (256, 256)
    assert last["passes"] >= 1 and last["pass"] == last["passes"]


HALVES = """() => {
  const c = document.querySelector('[data-testid=canvas]');
  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  const half = (x0, x1) => {
    let s = 0, s2 = 0, n = 0;
    for (let y = 0; y < c.height; y++) for (let x = x0; x < x1; x++) {
      const i = 4 * (y * c.width + x), g = (d[i] + d[i + 1] + d[i + 2]) / 3;
      s += g; s2 += g * g; n += 1;
    }
    const m = s / n;
    return Math.sqrt(Math.max(0, s2 / n - m * m));
  };
  const w = c.width;
  return {left: half(0, Math.floor(w / 2) - 3), right: half(Math.ceil(w / 2) + 3, w)};
}"""


def test_clip_handles_send_planes_and_change_the_frame(page: PageDriver, service):
    page.page.locator("[data-testid=canvas]").dblclick()  # the first view: +x to the right
    before = page.settle()
    assert page.page.evaluate(HALVES)["right"] > 3, "the right half shows the phantom"

    def host_clip():
        with Client(service, timeout=60) as c:
            return c.hello()["view"]["clip"]

    page.set_range("clip-x-max", 0.0)  # keep x <= 0: the left half
    after = page.settle()
    assert host_clip() == [[1, 0, 0, 0]]
    assert after["lastFrameHash"] != before["lastFrameHash"]
    halves = page.page.evaluate(HALVES)
    assert halves["right"] < 2 and halves["left"] > 3, halves  # background only on the right
    page.set_range("clip-x-min", -0.1)  # and x >= -0.1
    page.settle()
    (lo, hi) = host_clip()
    assert lo[:3] == [-1, 0, 0] and lo[3] == pytest.approx(0.1) and hi == [1, 0, 0, 0]
    page.page.locator("[data-testid=clip-reset]").click()
    page.page.locator("[data-testid=clip-view]").click()  # eye on +z: keep z <= 0
    page.settle()
    assert host_clip() == [[0, 0, 1, 0]]
    assert page.page.locator("[data-testid=clip-view-state]").inner_text() == "on"
    page.page.locator("[data-testid=clip-reset]").click()
    final = page.settle()
    assert host_clip() == []
    assert final["lastFrameHash"] != after["lastFrameHash"]


def test_silhouette_width_changes_image(page: PageDriver):
    before = page.settle()
    width = before["style"]["sets"][0]["silhouette"]["width"]
    page.set_range("sil-width", 0.9 if width < 0.5 else 0.05)
    after = page.settle()
    assert after["style"]["sets"][0]["silhouette"]["width"] != width
    assert after["lastFrameHash"] != before["lastFrameHash"]


def test_adding_a_second_set_changes_image(page: PageDriver):
    before = page.settle()
    n = len(before["style"]["sets"])
    page.page.locator("[data-testid=set-add]").click()
    after = page.settle()
    assert len(after["style"]["sets"]) == n + 1
    assert after["lastFrameHash"] != before["lastFrameHash"]


def test_style_from_a_python_client_reaches_the_panels(page: PageDriver, service):
    """Another client of the real service changes the silhouette width: the
    idle page's slider follows and it shows a frame of that version."""
    before = page.settle()
    width = 0.37 if abs(page.page.evaluate(SIL_WIDTH) - 0.37) > 0.05 else 0.61
    with Client(service, timeout=60) as other:
        style = other.hello()["style"]
        for s in style["sets"]:  # the slider shows whichever set is selected
            s["silhouette"]["width"] = width
        version = other.set_style(style)["version"]
    page.page.wait_for_function(f"{SIL_WIDTH} === {width}", timeout=10_000)
    page.page.wait_for_function(
        f"__npr.lastFrame.version >= {version} && !__npr.lastFrame.draft", timeout=60_000
    )
    after = page.settle()
    assert all(s["silhouette"]["width"] == pytest.approx(width) for s in after["style"]["sets"])
    assert after["lastFrameHash"] != before["lastFrameHash"]


def test_saved_preset_json_loads_back(page: PageDriver, tmp_path):
    page.settle()
    page.page.select_option("[data-testid=preset-select]", "illustration")
    illustration = page.settle()["style"]
    with page.page.expect_download() as dl:
        page.page.locator("[data-testid=save-style]").click()
    saved = tmp_path / "illustration.json"
    dl.value.save_as(saved)
    assert json.loads(saved.read_text()) == illustration
    page.page.select_option("[data-testid=preset-select]", "plain")
    plain = page.settle()
    assert plain["style"] != illustration
    page.upload("illustration.json", saved.read_bytes())
    after = page.settle()
    assert after["style"] == illustration
    assert after["lastFrameHash"] != plain["lastFrameHash"]


def test_invalid_uploads_show_error_and_keep_frame(page: PageDriver):
    before = page.settle()
    n_err = len(before["errors"])
    page.upload("broken.json", b'{"sets": [')
    page.page.wait_for_function(f"__npr.errors.length > {n_err}")
    assert "not JSON" in page.error_text()
    bad = json.loads(json.dumps(before["style"]))
    bad["sets"][0]["silhouette"]["opacity"] = 3.5
    page.upload("out-of-range.json", json.dumps(bad).encode())
    page.page.wait_for_function(f"__npr.errors.length > {n_err + 1}")
    after = page.settle()
    text = page.error_text()
    assert "sets[0].silhouette.opacity" in text and "3.5" in text
    assert after["frameCount"] == before["frameCount"]
    assert after["lastFrameHash"] == before["lastFrameHash"]
    assert after["style"] == before["style"]


def metrics(gateway: str) -> dict:
    with urllib.request.urlopen(base(gateway) + f"/metrics?token={TOKEN}", timeout=10) as r:
        return json.load(r)


def test_latency_readout_and_gateway_metrics(page: PageDriver, gateway):
    page.settle()
    reported = metrics(gateway)["latency_ms"]["total"]
    page.drag_canvas(-50, -30)
    after = page.settle()
    assert after["latency"]["count"] >= 1 and after["latency"]["p50"] > 0
    assert re.search(r"p50 \d", page.page.locator("[data-testid=latency]").inner_text())
    # The page reports its new samples once a second.
    snap = wait_until(lambda: metrics(gateway), lambda m: m["latency_ms"]["total"] > reported)
    assert snap["latency_ms"]["count"] >= 1
    assert snap["latency_ms"]["p95"] >= snap["latency_ms"]["p50"] > 0


def test_screenshot(page: PageDriver, artifacts):
    page.page.select_option("[data-testid=preset-select]", "illustration")
    page.settle()
    page.drag_canvas(45, -35)
    page.settle()
    path = artifacts / "web-service.png"
    page.page.screenshot(path=str(path), full_page=True)
    assert path.stat().st_size > 20_000
