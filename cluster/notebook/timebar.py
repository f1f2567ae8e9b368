"""The time bar of a :class:`~cluster.notebook.Viewer` on a time series: the web
page's controls as ipywidgets.

::

    [step slider 0..T-1] [Play/Pause]
    [rate steps/s] [loop] [every step | real time]
    step i / T-1 · t = times[i]

Moving the slider seeks: each value is posted without waiting, the host
coalesces them and sends drafts meanwhile, the still follows when it stops
(the viewer's drags, the web page's slider). The button plays and pauses;
rate, mode and loop change the host's playback and keep it playing or paused.
Every control follows the host, whoever changed it: the frames on screen move
the slider and the label (``Viewer.on_step``), the host's playback state sets
the button, rate, mode and loop. A slider just moved stays where it was put
until a frame of that step (or a later final still) is on screen.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from cluster.protocol.playback import MAX_RATE, REALTIME, STEPS

#: Lowest rate the rate box takes (steps per second; the host takes any rate above 0).
MIN_RATE = 0.1
#: Seconds a moved slider waits for a frame of its step before frames move it again.
HOLD_S = 1.0
#: The mode menu: every step in order, or real time (skips late steps).
MODE_NAMES = (("every step", STEPS), ("real time", REALTIME))


def step_label(step: int | None, times: list[float]) -> str:
    """``step i / T-1 · t = times[i]`` (``step - / T-1`` before a frame)."""
    last = len(times) - 1
    if step is None or not 0 <= step <= last:
        return f"step - / {last}"
    return f"step {step} / {last} · t = {times[step]:g}"


class TimeBar:
    """The controls of ``viewer``'s series (``viewer.steps`` > 1); ``box`` shows them."""

    def __init__(self, viewer: Any) -> None:
        import ipywidgets as w

        self.viewer = viewer
        playback = viewer.playback
        shown = viewer.step if viewer.step is not None else playback["step"]
        self.slider = w.IntSlider(
            value=shown,
            min=0,
            max=viewer.steps - 1,
            description="step",
            continuous_update=True,
        )
        self.play = w.ToggleButton(value=bool(playback["playing"]), tooltip="play / pause")
        self.rate = w.BoundedFloatText(
            value=float(playback["rate"]),
            min=MIN_RATE,
            max=MAX_RATE,
            step=1.0,
            description="steps/s",
        )
        self.loop = w.Checkbox(value=bool(playback["loop"]), description="loop")
        self.mode = w.Dropdown(options=MODE_NAMES, value=playback["mode"], description="mode")
        self.label = w.Label(step_label(shown, viewer.times))
        self.box = w.VBox(
            [
                w.HBox([self.slider, self.play]),
                w.HBox([self.rate, self.loop, self.mode]),
                self.label,
            ]
        )
        self._following = False  # set while the bar copies the host's state
        # The step the slider was moved to, the newest frame version then, and when.
        self._moved: tuple[int, int, float] | None = None
        self._version = -1  # of the newest frame followed
        self._button()
        self.slider.observe(self._on_slider, names="value")
        self.play.observe(self._on_play, names="value")
        for name, kind in (("rate", float), ("loop", bool), ("mode", str)):
            getattr(self, name).observe(self._on_field(name, kind), names="value")
        viewer.on_step(self.follow)

    def _button(self) -> None:
        self.play.description = "Pause" if self.play.value else "Play"
        self.play.icon = "pause" if self.play.value else "play"

    # ------------------------------------------------------------ the user's edits

    def _on_slider(self, change: dict) -> None:
        if not self._following:
            step = int(change["new"])
            self.viewer.seek(step, wait=False)
            self._moved = (step, self._version, time.monotonic())

    def _on_play(self, change: dict) -> None:
        self._button()
        if self._following:
            return
        if change["new"]:
            self.viewer.play()
        else:
            self.viewer.pause()

    def _on_field(self, name: str, kind: Callable[[Any], Any]) -> Callable[[dict], None]:
        """The handler of the ``name`` control: the host's playback ``name`` follows it."""

        def changed(change: dict) -> None:
            if not self._following:
                self.viewer.set_playback(**{name: kind(change["new"])})

        return changed

    # ------------------------------------------------------------ the host's state

    def follow(self, step: int | None, version: int | None, playback: dict[str, Any]) -> None:
        """Show the frame's ``step`` and the host's ``playback`` (``Viewer.on_step``)."""
        self._following = True
        self._version = max(self._version, -1 if version is None else version)
        try:
            if playback:
                self.play.value = bool(playback["playing"])
                self.rate.value = float(playback["rate"])
                self.loop.value = bool(playback["loop"])
                self.mode.value = playback["mode"]
            if step is not None and not self._held(step, version):
                self.slider.value = step
            self.label.value = step_label(step, self.viewer.times)
        finally:
            self._following = False

    def _held(self, step: int, version: int | None) -> bool:
        """The slider was just moved and the frames have not caught up with it."""
        if self._moved is None:
            return False
        wanted, before, at = self._moved
        quality = self.viewer.frame_quality
        final = quality is not None and quality.is_final and (version or 0) > before
        if step == wanted or final or time.monotonic() - at > HOLD_S:
            self._moved = None
            return False
        return True
