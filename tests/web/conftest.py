"""The fixture the browser tests share: one headless Chromium per test module."""

from __future__ import annotations

import pytest
from test_web_browser import CHROMIUM, CHROMIUM_ARGS, need_browser


@pytest.fixture(scope="module")
def browser():
    """Chromium, launched once for the module and closed with it."""
    sync_playwright = need_browser()
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield b
        b.close()
