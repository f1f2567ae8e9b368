"""The browser tests' Chromium: one for the folder.

Playwright's sync API runs one instance per thread, so every module of this
folder takes this ``browser`` (none starts Playwright itself). Each module
opens its own pages or contexts on it and closes them, so no page outlives
its module.
"""

from __future__ import annotations

import pytest
from test_web_browser import CHROMIUM, CHROMIUM_ARGS, need_browser


@pytest.fixture(scope="package")
def browser():
    sync_playwright = need_browser()
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield b
        b.close()
