"""Start-up in the page (headless Chromium, the real MPI service): with an empty
cache the page says what the service is doing (preparing the volume, loading
bricks, compiling kernels) within 3 s of loading, not only "connecting", and
then shows the first frame. After the service's clean stop the cache holds the
prepared file and no lock file.

The gateway runs first (in this process); the page is opened as soon as the
service's front is bound (its "starting at" line), as a user opens the URL
``npr-cluster launch`` prints at that moment."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest
from test_web_browser import CHROMIUM, CHROMIUM_ARGS, PageDriver, need_browser

from cluster.service.job import STARTING, ServiceJob
from cluster.service.launch import concrete_bind
from cluster.volume.cachefiles import entries
from cluster.web import BackgroundGateway, GatewayConfig
from testkit import need

pytestmark = [pytest.mark.browser, pytest.mark.mpi, pytest.mark.timeout(240)]

MPIEXEC = Path(sys.executable).parent / "mpiexec"
TOKEN = "startup-test-token"
BUSY = "['preparing', 'loading', 'compiling'].includes"


def test_the_page_shows_the_start_up_then_the_first_frame(tmp_path):
    if not MPIEXEC.is_file():
        need("mpi", "no mpiexec beside this Python")
    sync_playwright = need_browser()
    cache = tmp_path / "cache"  # empty: the service must prepare the volume
    address = concrete_bind("tcp://127.0.0.1:0")
    cfg = GatewayConfig(connect=address, port=0, token=TOKEN)
    with sync_playwright() as p, BackgroundGateway(cfg) as gw:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        svc = ServiceJob(
            "builtin:phantom@96", 2, "--brick", "32", bind=address, threads=1,
            env={"NPR_CLUSTER_CACHE": str(cache)},
        )  # fmt: skip
        try:
            svc.wait_for(STARTING, 60)
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            driver = PageDriver(page)
            t0 = time.monotonic()
            page.goto(gw.url + "&size=128x128")
            page.wait_for_function(
                f"window.__npr && __npr.progressStates.some(s => {BUSY}(s))", timeout=3000
            )
            shown = time.monotonic() - t0
            box = page.locator("[data-testid=startup]")
            text = page.locator("[data-testid=startup-text]").inner_text()
            conn = page.locator("[data-testid=conn]").inner_text()
            # Read after the status line: the list only grows, so what the line
            # showed is in it even if the service moved on meanwhile.
            states = page.evaluate("__npr.progressStates")
            print(f"start-up state shown {shown:.2f} s after load: {states} ({text!r})")
            assert box.is_visible() and "the service is starting" in text
            assert conn in states
            assert shown < 3.0
            h = driver.wait_frame(timeout_s=180)
            assert h["frameCount"] >= 1 and not box.is_visible()
            assert driver.pixel_stats()["std"] > 3  # the phantom, not a blank canvas
            assert page.evaluate("__npr.state") == "open"
            states = page.evaluate("__npr.progressStates")
            print(f"first frame {time.monotonic() - t0:.1f} s after load; states shown {states}")
        finally:
            browser.close()
            rc = svc.stop()
    assert rc == 0, svc.tail()
    assert [e.what.split(" ")[0] for e in entries(cache)] == ["builtin:phantom@96"]
    assert sorted(p.suffix for p in cache.iterdir()) == [".h5"]  # no lock after a clean exit
