"""The curvature-contour slider in headless Chromium (Playwright) against the gateway
and the real host loop with synthetic workers (cluster.service.local): the slider
sets ``sets[0].silhouette.thickness`` at the host, 0 sets it back to null, and on
a volume prepared without curvatures the host refuses it and keeps its style."""

from __future__ import annotations

import pytest
from test_web_browser import gateway_for, open_page, wait_until

from cluster.service.local import LocalService

TOKEN = "contours-test-token"

pytestmark = [pytest.mark.browser, pytest.mark.timeout(120)]


@pytest.fixture(scope="module")
def page(browser):
    with LocalService(delay_s=0.01) as host:
        with gateway_for(host, TOKEN) as gw:
            driver = open_page(browser, gw.url + "&size=64x64")
            driver.wait_frame()
            driver.host = host
            yield driver


def _thickness(host):
    return host.style.sets[0].silhouette.thickness


def test_the_slider_sets_the_thickness_and_a_volume_without_curvatures_refuses_it(page):
    meta = page.host.service.state.meta
    meta.curvature = True  # as if prepared with --curvature
    try:
        page.set_range("sil-thickness", 2.5)
        wait_until(lambda: _thickness(page.host), lambda t: t == 2.5)
        page.set_range("sil-thickness", 0)
        wait_until(lambda: _thickness(page.host), lambda t: t is None)
        page.settle()  # (the slider's input and change both sent)
    finally:
        meta.curvature = False
    version = page.host.service.state.style_version
    page.set_range("sil-thickness", 3)
    page.settle()
    assert _thickness(page.host) is None
    assert page.host.service.state.style_version == version
