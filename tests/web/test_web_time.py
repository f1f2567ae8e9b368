"""The time bar in headless Chromium (Playwright) against the gateway and the
real host loop with synthetic workers serving a pretend 12-step series
(cluster.service.local, ``steps=12``): shown for a series and not for a 3-D
volume, play in order, pause, seek, rate, loop, mode and space reaching the
host (docs/web.md, "Time")."""

from __future__ import annotations

import json

import pytest
from test_web_browser import (
    PageDriver,
    open_page,
    wait_until,
)

from cluster.client import Client
from cluster.service.local import LocalService
from cluster.web import BackgroundGateway, GatewayConfig

TOKEN = "time-test-token"
STEPS = 12

pytestmark = [pytest.mark.browser, pytest.mark.timeout(120)]


def _gateway(steps: int):
    host = LocalService(delay_s=0.005, steps=steps)
    return host, BackgroundGateway(GatewayConfig(connect=host.endpoint, port=0, token=TOKEN))


@pytest.fixture(scope="module")
def series():
    host, gateway = _gateway(STEPS)
    with host, gateway as gw:
        gw.host = host
        yield gw


@pytest.fixture(scope="module")
def page(browser, series):
    driver = open_page(browser, series.url + "&size=96x96")
    driver.wait_frame()
    yield driver
    driver.page.close()


def playback(gw) -> dict:
    """The host's playback settings and counters, read in the host's own process."""
    p = gw.host.service.player.playback
    fields = ("playing", "rate", "mode", "loop", "shown")
    return {**{k: getattr(p, k) for k in fields}, "step": gw.host.view.time}


def readout(page: PageDriver) -> str:
    return page.page.locator("[data-testid=time-readout]").inner_text()


def wait_js(page: PageDriver, condition: str, timeout_s: float = 10) -> None:
    try:
        page.page.wait_for_function(condition, timeout=timeout_s * 1000)
    except Exception as exc:
        raise AssertionError(f"{condition}: {exc}\n" + "\n".join(page.console)) from exc


def pause(page: PageDriver, gw) -> None:
    """Paused on the page and on the host, the final still on screen."""
    if playback(gw)["playing"]:
        page.page.locator("[data-testid=time-play]").click()
    wait_js(page, "__npr.playback && __npr.playback.playing === false")
    assert playback(gw)["playing"] is False
    page.settle()


def test_the_time_bar_shows_for_a_series_and_not_for_a_3d_volume(browser, page):
    bar = page.page.locator("[data-testid=timebar]")
    assert bar.is_visible()
    assert page.page.locator("[data-testid=time-slider]").get_attribute("max") == str(STEPS - 1)
    page.settle()
    assert readout(page) == "step 0 / 11 \u00b7 t = 0"
    assert page.page.evaluate("__npr.lastFrame.step") == 0
    host, gateway = _gateway(1)
    with host, gateway as flat:
        other = open_page(browser, flat.url + "&size=96x96")
        try:
            other.wait_frame()
            assert not other.page.locator("[data-testid=timebar]").is_visible()
            assert other.page.evaluate("__npr.timebar") == {"shown": False, "steps": 1}
            assert other.page.evaluate("__npr.lastFrame.step") == 0
            # Space has nothing to play there: the help says so, and no play is sent.
            other.page.keyboard.press("?")
            row = other.page.locator("[data-testid=help-table] tr[data-action=togglePlay]")
            assert "not available" in row.inner_text()
            other.page.keyboard.press("Escape")
            other.page.locator("[data-testid=stage]").click(position={"x": 5, "y": 5})
            other.page.keyboard.press(" ")
            assert host.service.player.playback.playing is False
        finally:
            other.page.close()


def test_rate_loop_and_mode_reach_the_host(page, series):
    page.settle()
    page.page.locator("[data-testid=time-rate]").fill("40")
    page.page.locator("[data-testid=time-rate]").dispatch_event("change")
    wait_until(lambda: playback(series)["rate"], lambda r: r == 40.0)
    page.page.locator("[data-testid=time-loop]").uncheck()
    wait_until(lambda: playback(series)["loop"], lambda loop: loop is False)
    page.page.locator("[data-testid=time-mode]").select_option("realtime")
    wait_until(lambda: playback(series)["mode"], lambda m: m == "realtime")
    page.page.locator("[data-testid=time-mode]").select_option("steps")
    wait_until(lambda: playback(series)["mode"], lambda m: m == "steps")
    wait_js(page, "__npr.playback.mode === 'steps' && __npr.playback.loop === false")
    assert playback(series)["playing"] is False  # settings alone do not start playing
    # A rate the host refuses: the error line names it, the field shows the host's again.
    page.page.locator("[data-testid=time-rate]").fill("0")
    page.page.locator("[data-testid=time-rate]").dispatch_event("change")
    wait_js(page, "__npr.lastError && __npr.lastError.request === 'play'")
    assert "rate must be" in page.error_text()
    assert page.page.locator("[data-testid=time-rate]").input_value() == "40"
    assert playback(series)["rate"] == 40.0


def test_play_shows_every_step_in_order_to_the_end(page, series):
    pause(page, series)
    page.set_range("time-slider", 0)
    wait_js(page, "__npr.lastFrame.step === 0 && __npr.idle()")
    page.page.evaluate("__npr.steps.length = 0")
    page.page.locator("[data-testid=time-play]").click()  # 40 steps/s, no loop (above)
    # The end without loop: the host stops, the page hears of it from the gateway.
    wait_js(page, "__npr.playback.playing === false && __npr.lastFrame.step === 11")
    shown = page.page.evaluate("__npr.steps")
    assert shown == sorted(shown) and shown[-1] == STEPS - 1, shown
    assert len(set(shown)) >= 4, shown  # the page saw it move (the newest frame wins)
    assert playback(series)["shown"] == STEPS  # the host showed every step
    assert readout(page) == "step 11 / 11 \u00b7 t = 5.5"
    assert page.page.locator("[data-testid=time-play]").inner_text() == "play"


def test_pause_stops_and_the_slider_seeks(page, series):
    pause(page, series)
    page.page.locator("[data-testid=time-loop]").check()
    page.page.locator("[data-testid=time-rate]").fill("20")
    page.page.locator("[data-testid=time-rate]").dispatch_event("change")
    wait_until(lambda: playback(series), lambda p: p["loop"] and p["rate"] == 20.0)
    page.page.locator("[data-testid=stage]").click(position={"x": 5, "y": 5})
    page.page.evaluate("__npr.steps.length = 0")
    page.page.keyboard.press(" ")  # space plays ...
    wait_js(page, "new Set(__npr.steps).size >= 4")
    assert page.page.locator("[data-testid=time-play]").inner_text() == "pause"
    page.page.keyboard.press(" ")  # ... and pauses
    wait_js(page, "__npr.playback.playing === false")
    page.settle()
    state = playback(series)
    version = series.host.service.state.version
    step = page.page.evaluate("__npr.lastFrame.step")
    assert state["playing"] is False and step == state["step"] == series.host.view.time
    assert readout(page).startswith(f"step {step} / 11")
    with Client(series.host.endpoint) as c:  # still paused a round trip later
        assert c.stats()["playback"]["step"] == step and c.stats()["version"] == version
    # The slider seeks: a view patch {"time": t}; the next frame shows that step.
    target = (step + 5) % STEPS
    page.page.evaluate("__npr.steps.length = 0")
    page.set_range("time-slider", target)
    page.settle()
    assert series.host.view.time == target
    assert set(page.page.evaluate("__npr.steps")) == {target}
    assert readout(page) == f"step {target} / 11 \u00b7 t = {target * 0.5:g}"
    # A drag turns the camera and keeps the step.
    eye = series.host.view.eye
    page.drag_canvas(40, 10)
    page.settle()
    assert series.host.view.eye != eye and series.host.view.time == target
    assert page.page.evaluate("__npr.view.time") == target


def test_another_clients_play_shows_on_the_page(page, series):
    pause(page, series)
    wait_js(page, "__npr.historyTaken()")  # the settled session is the history's step
    history = page.page.evaluate("__npr.history.length")
    with Client(series.host.endpoint) as c:
        c.play(True)
        wait_js(page, "__npr.playback.playing === true")
        assert page.page.locator("[data-testid=time-play]").inner_text() == "pause"
        c.pause()
    wait_js(page, "__npr.playback.playing === false")
    page.settle()
    # The steps played are no other client's state, and no steps of the undo history.
    assert page.page.evaluate("__npr.external") == 0
    wait_js(page, "__npr.historyTaken()")
    assert page.page.evaluate("__npr.history.length") == history


def test_a_session_keeps_the_step_shown_but_not_the_play_state(page, series, tmp_path):
    pause(page, series)
    page.set_range("time-slider", 3)
    page.settle()
    with page.page.expect_download() as download:
        page.page.locator("[data-testid=save-session]").click()
    path = tmp_path / "session.json"
    download.value.save_as(path)
    doc = json.loads(path.read_text())
    assert doc["time"] == doc["view"]["time"] == 3
    assert not {"playing", "rate", "loop", "mode", "playback"} & set(doc)
    page.set_range("time-slider", 8)
    page.settle()
    load = page.page.locator("[data-testid=load-session]")
    load.set_input_files(
        files=[{"name": "s.json", "mimeType": "application/json", "buffer": path.read_bytes()}]
    )
    wait_js(page, "__npr.lastFrame.step === 3 && __npr.idle()")
    assert series.host.view.time == 3 and readout(page).startswith("step 3 / 11")
    # A step this series lacks: the rest loads at step 0, and the error line says so.
    doc["time"] = doc["view"]["time"] = 14
    load.set_input_files(
        files=[
            {"name": "far.json", "mimeType": "application/json", "buffer": json.dumps(doc).encode()}
        ]
    )
    wait_js(page, "__npr.lastFrame.step === 0 && __npr.idle()")
    assert "its step 14 is not in this volume (steps 0..11): showing step 0" in page.error_text()
    assert playback(series)["playing"] is False
