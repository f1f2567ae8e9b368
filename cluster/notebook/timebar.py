"""The time bar of a :class:`~cluster.notebook.Viewer` on a time series: the web
page's controls as ipywidgets.

::

    [step slider 0..T-1] [Play/Pause] [rate steps/s] [loop]
    step i / T-1 · t = times[i]

The slider seeks on release (like the panel's other sliders); the button plays
and pauses; rate and loop change the host's playback and keep it playing or
paused. Every control follows the host: the frames on screen move the slider
and the label (``Viewer.on_step``), the host's playback state sets the button,
rate and loop, whoever changed it.
"""

from __future__ import annotations

from typing import Any

from cluster.protocol.playback import MAX_RATE

#: Lowest rate the rate box takes (steps per second; the host takes any rate above 0).
MIN_RATE = 0.01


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
            continuous_update=False,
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
        self.label = w.Label(step_label(shown, viewer.times))
        self.box = w.VBox(
            [w.HBox([self.slider, self.play]), w.HBox([self.rate, self.loop]), self.label]
        )
        self._following = False  # set while the bar copies the host's state
        self._seeked = -1  # the view version of the last seek from the slider
        self._button()
        self.slider.observe(self._on_slider, names="value")
        self.play.observe(self._on_play, names="value")
        self.rate.observe(self._on_rate, names="value")
        self.loop.observe(self._on_loop, names="value")
        viewer.on_step(self.follow)

    def _button(self) -> None:
        self.play.description = "Pause" if self.play.value else "Play"
        self.play.icon = "pause" if self.play.value else "play"

    # ------------------------------------------------------------ the user's edits

    def _on_slider(self, change: dict) -> None:
        if not self._following:
            self._seeked = self.viewer.seek(int(change["new"]))

    def _on_play(self, change: dict) -> None:
        self._button()
        if self._following:
            return
        if change["new"]:
            self.viewer.play()
        else:
            self.viewer.pause()

    def _on_rate(self, change: dict) -> None:
        if not self._following:
            self.viewer.set_playback(rate=float(change["new"]))

    def _on_loop(self, change: dict) -> None:
        if not self._following:
            self.viewer.set_playback(loop=bool(change["new"]))

    # ------------------------------------------------------------ the host's state

    def follow(self, step: int | None, version: int | None, playback: dict[str, Any]) -> None:
        """Show the frame's ``step`` and the host's ``playback`` (``Viewer.on_step``)."""
        self._following = True
        try:
            if playback:
                self.play.value = bool(playback["playing"])
                self.rate.value = float(playback["rate"])
                self.loop.value = bool(playback["loop"])
            # A frame older than the slider's last seek would pull it back.
            if step is not None and (version is None or version >= self._seeked):
                self.slider.value = step
            self.label.value = step_label(step, self.viewer.times)
        finally:
            self._following = False
