"""The notebook Viewer on a time series: play, pause, seek and the time bar's
widgets (driven in Python, as a browser would set their values) against the real
host loop serving a pretend 12-step series (LocalService, synthetic workers)."""

from __future__ import annotations

import asyncio
import threading
from types import SimpleNamespace

import pytest

from cluster.client import Client, ClientError
from cluster.notebook import Viewer
from cluster.notebook.timebar import step_label
from cluster.service.local import LocalService
from cluster.style import Style, View
from testkit import wait_until

pytestmark = pytest.mark.timeout(60)

STEPS = 12
TIMES = [0.5 * t for t in range(STEPS)]


@pytest.fixture
def series():
    state = {"view": View(size=(16, 12)), "style": Style(passes=2)}
    with LocalService(steps=STEPS, delay_s=0.005, **state) as local:
        viewer = Viewer(local.endpoint, size=None)
        try:
            yield local, viewer
        finally:
            viewer.close()


def _time_bars(controls: tuple) -> list:
    """The panel's controls that are a time bar: a box of (slider, play), (rate, loop,
    mode) and a label."""
    return [c for c in controls if len(getattr(c, "children", ())) == 3 and
            [len(getattr(b, "children", ())) for b in c.children[:2]] == [2, 3]]  # fmt: skip


def _bar(viewer: Viewer) -> SimpleNamespace:
    """The time bar's widgets, found as a page's user sees them: below the panel's others."""
    controls = viewer.panel().children[1].children
    assert _time_bars(controls) == [controls[-1]]
    (slider, play), (rate, loop, mode) = (box.children for box in controls[-1].children[:2])
    return SimpleNamespace(
        slider=slider, play=play, rate=rate, loop=loop, mode=mode, label=controls[-1].children[2]
    )


def test_a_3d_volume_has_no_time_controls():
    with LocalService(view=View(size=(16, 12))) as local:
        viewer = Viewer(local.endpoint, size=None)
        try:
            assert viewer.steps == 1 and viewer.times == [0.0]
            assert _time_bars(viewer.panel().children[1].children) == []
            assert viewer.wait() is not None and viewer.step == 0
            with pytest.raises(ClientError, match="not a time series") as error:
                viewer.play()
            assert error.value.field == "playing"
        finally:
            viewer.close()


def test_play_shows_the_steps_in_order_then_stops(series):
    local, viewer = series
    assert viewer.steps == STEPS and viewer.times == pytest.approx(TIMES)
    viewer.wait()
    assert viewer.step == 0
    seen: list[int | None] = []
    viewer.on_step(lambda step, version, playback: seen.append(step))
    playback = viewer.play(rate=60.0, loop=False)
    assert playback["playing"] and playback["rate"] == 60.0 and playback["loop"] is False
    # Without loop, playback stops at the last step and the host refines the still.
    assert wait_until(lambda: not local.service.player.playback.playing, 10)
    final = viewer.wait()
    assert final is not None and viewer.step == STEPS - 1
    assert viewer.playback["shown"] == STEPS and viewer.playback["skipped"] == 0
    steps = [s for s in seen if s is not None]
    assert steps == sorted(steps) and steps[-1] == STEPS - 1, steps  # never backwards
    assert len(set(steps)) > 1, steps  # the frames on screen moved through the series


def test_pause_stops_at_the_step_shown(series):
    local, viewer = series
    viewer.play(rate=40.0, loop=True)
    assert wait_until(lambda: (viewer.step or 0) >= 3, 10), viewer.step
    playback = viewer.pause()
    assert playback["playing"] is False
    version = local.service.state.version
    still = viewer.wait()  # the refined still of the paused step
    assert still is not None and viewer.frame_quality.is_final
    assert viewer.step == playback["step"] == local.view.time
    assert local.service.state.version == version  # nothing advanced while it refined
    assert viewer.playback["playing"] is False


def test_seek_and_its_errors(series):
    local, viewer = series
    version = viewer.seek(7)
    assert local.view.time == 7 and viewer.view["time"] == 7
    viewer.wait()
    assert viewer.step == 7 and viewer.frame_quality.is_final
    assert viewer._frame.header["version"] >= version
    with pytest.raises(ClientError, match="time") as error:
        viewer.seek(STEPS)
    assert error.value.code == "bad_view" and local.view.time == 7  # unchanged
    with pytest.raises(ClientError) as error:
        viewer.play(rate=0)
    assert error.value.field == "rate" and not local.service.player.playback.playing
    with pytest.raises(ClientError) as error:
        viewer.set_playback(steps=(3, STEPS))
    assert error.value.field == "steps" and local.service.player.playback.last == STEPS - 1
    assert viewer.set_playback(steps=(3, 8))["steps"] == [3, 8]
    assert not local.service.player.playback.playing  # paused as it was
    with pytest.raises(TypeError):
        viewer.seek(2.5)  # type: ignore[arg-type]


def test_the_time_bar_drives_the_host(series):
    local, viewer = series
    viewer.wait()
    bar = _bar(viewer)
    player = local.service.player.playback
    assert (bar.slider.min, bar.slider.max, bar.slider.value) == (0, STEPS - 1, 0)
    assert bar.slider.continuous_update is True  # seeks while it moves (the host coalesces)
    assert bar.label.value == "step 0 / 11 · t = 0"
    assert bar.play.value is False and bar.play.description == "Play"

    bar.slider.value = 5  # seeks: the host shows step 5, the label follows the frame
    assert wait_until(lambda: viewer.step == 5 and bar.label.value == "step 5 / 11 · t = 2.5", 10)
    assert local.view.time == 5 and bar.slider.value == 5

    bar.mode.value = "realtime"  # reaches the host; still paused
    assert player.mode == "realtime" and not player.playing
    bar.mode.value = "steps"

    bar.rate.value = 33.0  # reaches the host; still paused
    assert player.rate == 33.0 and not player.playing
    bar.loop.value = False
    assert player.loop is False and not player.playing

    labels: list[str] = []
    bar.play.observe(lambda change: labels.append(change["new"]), names="description")
    bar.play.value = True  # plays from step 5 at 33 steps/s without loop
    # At the end the host stops; the button follows the host by itself.
    assert wait_until(lambda: bar.play.value is False, 10), bar.play.value
    assert labels == ["Pause", "Play"] and not player.playing
    assert local.service.player.state_map()["shown"] == STEPS - 5  # steps 5..11, at 33/s
    assert wait_until(lambda: bar.slider.value == STEPS - 1, 10), bar.slider.value
    assert bar.label.value == f"step 11 / 11 · t = {TIMES[-1]:g}"


def test_the_time_bar_follows_another_client(series):
    local, viewer = series
    viewer.wait()
    bar = _bar(viewer)
    with Client(local.endpoint) as other:
        other.play(rate=25.0, loop=True)
        assert wait_until(lambda: bar.play.value is True and bar.rate.value == 25.0, 10)
        assert wait_until(lambda: bar.slider.value >= 2, 10), bar.slider.value
        bar.play.value = False  # the bar pauses what another client started
        assert not local.service.player.playback.playing
        # A change while paused (no new step) shows with the next final still.
        other.play(False, loop=False, rate=7.0)
        other.patch_style({"depth_cue": {"enabled": False}})
        assert wait_until(lambda: bar.loop.value is False and bar.rate.value == 7.0, 10)
        assert bar.play.value is False


def test_step_label():
    assert step_label(None, TIMES) == "step - / 11"
    assert step_label(3, TIMES) == "step 3 / 11 · t = 1.5"
    assert step_label(0, [0.0]) == "step 0 / 0 · t = 0"


def test_in_a_kernel_the_callbacks_run_on_its_loop():
    # A kernel runs cells inside its asyncio loop; widgets are touched there only.
    async def session(local: LocalService) -> tuple[set[int], int]:
        viewer = Viewer(local.endpoint, size=None)
        threads: set[int] = set()
        viewer.on_step(lambda step, version, playback: threads.add(threading.get_ident()))
        try:
            viewer.play(rate=60.0, loop=False)
            for _ in range(400):
                if viewer.step == STEPS - 1 and threads:
                    break
                await asyncio.sleep(0.025)
            return threads, viewer.step
        finally:
            viewer.close()

    with LocalService(steps=STEPS, view=View(size=(16, 12))) as local:
        threads, step = asyncio.run(session(local))
    assert step == STEPS - 1
    assert threads == {threading.get_ident()}


def test_dragging_the_slider_seeks_and_stays_where_it_is_put(series):
    local, viewer = series
    viewer.wait()
    bar = _bar(viewer)
    drafts = viewer.counts["draft"]
    for step in [*range(1, 10), 8, 9, 10, 9]:  # a drag, as the browser sends its values
        bar.slider.value = step
    moved: list[int] = []
    bar.slider.observe(lambda change: moved.append(change["new"]), names="value")
    assert wait_until(lambda: viewer.step == 9 and viewer.frame_quality.is_final, 10)
    # Frames of the steps passed over never pulled the slider back while it waited for 9.
    assert moved == [] and bar.slider.value == 9 and local.view.time == 9
    assert bar.label.value == "step 9 / 11 · t = 4.5"
    assert viewer.counts["draft"] > drafts  # drafts while it moved, then the still
    # A drag of the camera while playing leaves the step to playback (the viewer's
    # own copy of the view is at step 0, outside the range played).
    viewer.play(rate=30.0, loop=True, steps=(2, 11))
    seen: list[int | None] = []
    viewer.on_step(lambda step, version, playback: seen.append(step))
    _send(viewer, type="pointer_down", x=0, y=0, button=1, modifiers=[])
    for x in range(1, 16):
        _send(viewer, type="pointer_move", x=x, y=0, button=1, modifiers=[])
        frames = sum(viewer.counts.values())
        assert wait_until(lambda n=frames: sum(viewer.counts.values()) > n, 10)
    _send(viewer, type="pointer_up", x=16, y=0, button=1, modifiers=[])
    viewer.pause()
    assert local.view.eye != [0.0, 0.0, 3.0]  # the drag orbited
    assert seen and all(2 <= s <= 11 for s in seen), seen
    assert len(set(seen)) > 2, seen  # playing went on through the drag


def _send(viewer, **event):
    # The path a browser event takes: jupyter_rfb's message handler, then handle_event.
    viewer._rfb_handle_msg(viewer, dict(event), [])
