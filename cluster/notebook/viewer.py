"""``Viewer``: the service's frames in a Jupyter notebook (a jupyter_rfb widget).

::

    Viewer(address | Client)
      stream client (thread) -- subscribe --> newest StreamFrame -> request_draw (kernel loop)
      command client (kernel) -- set_view / set_style (posted while dragging) --> host
      browser pointer / wheel events -> handle_event -> cluster.style.navigation
    play / pause / seek (a time series: cluster.notebook.series) --> host

Two clients, because a ZeroMQ socket belongs to one thread: the stream's lives
in the receiver thread, the commands' in the kernel's. While the pointer
drags, view updates are posted without waiting, so the host sends drafts;
when it stops, the refined passes follow and the final still stays on screen.
The camera maths is :mod:`cluster.style.navigation`, the web page's twin.
"""

from __future__ import annotations

import asyncio
import threading
import time
from typing import Any

import numpy as np

from cluster.errors import UserError
from cluster.notebook.panel import make_panel
from cluster.notebook.series import SeriesControls
from cluster.notebook.startup import placeholder
from cluster.notebook.transfer2d import Transfer2DControls

try:
    from jupyter_rfb import RemoteFrameBuffer
except ImportError:  # pragma: no cover - the message is the point
    raise ImportError(
        "the notebook viewer needs jupyter_rfb: pip install 'npr-cluster[notebook]'"
    ) from None

from cluster.client import Client, ClientError, ClientTimeout, StreamFrame
from cluster.protocol.startup import FAILED, describe, is_ready, make_status, parse_status
from cluster.style import merge_patch, navigation

#: Seconds the receiver waits per frame before it looks at its stop flag.
POLL_S = 0.25


class Viewer(RemoteFrameBuffer, SeriesControls, Transfer2DControls):
    """The newest frame of a subscription; drag orbits, shift-drag pans, wheel zooms.

    ``source`` is an address (``tcp://host:port``) or a :class:`Client` (its
    address is used for a second, streaming connection; pass ``keys`` for
    CURVE). ``size`` (width, height) sets the shared view's image size.
    A service that is still starting is shown as its state (``status``:
    preparing the volume, loading bricks, compiling kernels) until it is ready
    (``wait_ready()``); the frames follow.
    ``encoding`` applies to stills (``png``: exact), drafts travel as JPEG.
    A time series (``steps`` > 1, physical ``times``) plays with :meth:`play`,
    :meth:`pause` and :meth:`seek`; :attr:`step` is the step on screen.
    A set's 2-D transfer function: :meth:`set_primitives`, over the volume's
    :meth:`histogram2d` (cluster.notebook.transfer2d).
    """

    def __init__(
        self,
        source: str | Client,
        size: tuple[int, int] | None = (512, 512),
        encoding: str = "png",
        keys: Any = None,
        timeout: float = 30.0,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        self._own_client = not isinstance(source, Client)
        self.client: Client = (
            source if isinstance(source, Client) else Client(source, timeout=timeout, keys=keys)
        )
        self.address = self.client.address
        self._lock = threading.Lock()
        self._frame: StreamFrame | None = None
        self._image: np.ndarray | None = None
        self._changed = threading.Condition(self._lock)
        self._drag: dict[str, Any] | None = None
        self._no_series()
        #: Frames received so far by quality ("draft", "still"); the last one's header.
        self.counts = {"draft": 0, "still": 0}
        # A starting service answers at once; until it is ready the widget shows
        # its state (``status``) and the receiver thread waits for it.
        hello = self.client.hello()
        self._size = size
        self._ready = threading.Event()
        #: The service's start-up status (cluster/protocol/startup.py): state, fraction, message.
        self.status: dict[str, Any] = parse_status(hello)
        self._view: dict[str, Any] = {}
        self._placeholder: np.ndarray | None = None
        if is_ready(hello):
            self._view = self._sized(self.client, hello["view"])
            self._series(hello, time.monotonic())
            self._ready.set()
            w, h = self._view["size"]
        else:
            w, h = size or (512, 512)
            self._placeholder = placeholder(w, h, self.status)
        self.css_width, self.css_height = f"{w}px", f"{h}px"
        self.resizable = False
        try:
            self._loop: asyncio.AbstractEventLoop | None = asyncio.get_running_loop()
        except RuntimeError:
            self._loop = None  # outside a kernel: frames are still kept for snapshot()
        self._stop = threading.Event()
        self._error: str | None = None
        self._thread = threading.Thread(
            target=self._receive, args=(encoding, keys, timeout), daemon=True
        )
        self._thread.start()

    # ------------------------------------------------------------ frames

    def _sized(self, client: Client, view: dict[str, Any]) -> dict[str, Any]:
        """The shared view, at ``size`` if one was asked for."""
        size = self._size
        if size is not None and list(size) != list(view.get("size", [])):
            patch = {"size": [int(size[0]), int(size[1])]}
            view = client.set_view(patch, patch=True)["view"]
        return view

    def _until_ready(self, stream: Client) -> bool:
        """Show each start-up status until the service is ready; False if closed first."""
        while not self._ready.is_set():
            hello = stream.hello()
            self.status = parse_status(hello)
            if is_ready(hello):
                self._view = self._sized(stream, hello["view"])
                self._series(hello, time.monotonic())
                self._ready.set()
                break
            w, h = self._size or (512, 512)
            with self._changed:
                self._placeholder = placeholder(w, h, self.status)
            self._draw_soon()
            if self._stop.wait(POLL_S):
                return False
        return True

    def _draw_soon(self) -> None:
        if self._loop is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(self.request_draw)

    def wait_ready(self, timeout: float = 300.0) -> dict[str, Any]:
        """Block until the service is ready (it may still be starting); its status."""
        if not self._ready.wait(timeout):
            raise TimeoutError(f"the service is still starting after {timeout:g} s")
        return self.status

    def _receive(self, encoding: str, keys: Any, timeout: float) -> None:
        try:
            with Client(self.address, timeout=timeout, keys=keys) as stream:
                if not self._until_ready(stream):
                    return
                stream.subscribe(encoding, draft_encoding="jpeg", draft_quality="auto")
                stream.timeout = POLL_S
                while not self._stop.is_set():
                    try:
                        frame = stream.next_stream_frame()
                    except ClientTimeout:
                        continue
                    image = frame.full()
                    with self._changed:
                        before = self.step
                        self._frame, self._image = frame, image
                        self.counts[frame.quality.kind] += 1
                        self._changed.notify_all()
                    self._draw_soon()
                    self._follow(stream, frame, before != self.step, timeout)
        except ClientError as exc:
            self._error = str(exc)
            with self._changed:
                if not self._ready.is_set():  # it failed to start: say so in the widget
                    self.status = make_status(FAILED, None, str(exc))
                    self._placeholder = placeholder(*(self._size or (512, 512)), self.status)
                self._changed.notify_all()
            self._draw_soon()

    def get_frame(self) -> np.ndarray | None:
        with self._lock:
            return self._image if self._image is not None else self._placeholder

    def snapshot(self, pixel_ratio: Any = None) -> np.ndarray:
        """The frame on screen now: ``(H, W, 3)`` uint8 at the view's size (a copy)."""
        with self._lock:
            if self._image is None:
                starting = "" if self._ready.is_set() else f" ({describe(self.status)})"
                raise RuntimeError(self._error or f"no frame has arrived yet{starting}")
            return self._image.copy()

    def _repr_mimebundle_(self, **kwargs: Any) -> Any:
        # The base class would embed snapshot()'s IPython object; ours is an array.
        self._rfb_pending_display = None
        return super()._repr_mimebundle_(**kwargs)

    @property
    def frame_quality(self) -> Any:
        """The on-screen frame's :class:`~cluster.client.FrameQuality` (None before one)."""
        with self._lock:
            return None if self._frame is None else self._frame.quality

    def wait(self, timeout: float = 60.0) -> np.ndarray:
        """Block until the final still of the current state is on screen; return it."""
        self.wait_ready(timeout)
        version = int(self.client.hello()["version"])
        deadline = time.monotonic() + timeout
        with self._changed:
            while True:
                f = self._frame
                if f is not None and f.quality.is_final and f.header["version"] >= version:
                    return self._image.copy()  # type: ignore[union-attr]
                if self._error is not None:
                    raise RuntimeError(self._error)
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"no final still of version {version} in {timeout:g} s")
                self._changed.wait(left)

    # ------------------------------------------------------------ shared state

    def _shared(self) -> dict[str, Any]:
        """The host's hello; RuntimeError while the service is still starting."""
        hello = self.client.hello()
        if not is_ready(hello):
            raise RuntimeError(f"the service is still starting ({describe(parse_status(hello))})")
        return hello

    @property
    def view(self) -> dict[str, Any]:
        """The shared view document (read from the host)."""
        self._view = self._shared()["view"]
        return self._view

    @view.setter
    def view(self, patch: dict[str, Any]) -> None:
        """A merge patch over the shared view (``viewer.view = {"eye": [...]}``)."""
        self._view = self.client.set_view(patch, patch=True)["view"]

    @property
    def style(self) -> dict[str, Any]:
        """The shared style document (read from the host)."""
        return self._shared()["style"]

    @style.setter
    def style(self, patch: dict[str, Any] | str) -> None:
        """A merge patch over the shared style, or ``"preset:NAME"`` to replace it."""
        if isinstance(patch, str):
            self.client.set_style(patch)
        else:
            self.client.set_style(patch, patch=True)

    def patch_set(self, index: int, patch: dict[str, Any]) -> None:
        """Merge ``patch`` into rendering set ``index`` (sets are a list: patched here)."""
        style = self.style
        sets = style["sets"]
        if not 0 <= index < len(sets):
            raise UserError(f"style has {len(sets)} rendering sets, no set {index}")
        sets[index] = merge_patch(sets[index], patch)
        self.client.set_style({"sets": sets}, patch=True)

    def upload_sphere(self, png: bytes, index: int | None = None) -> str:
        """Upload a square PNG's bytes for a lit sphere (docs/protocol.md#upload_sphere);
        the name for ``lit_sphere.image``. With ``index``, set ``index`` is shaded by it."""
        name = self.client.upload_sphere(png)
        if index is not None:
            self.patch_set(index, {"lit_sphere": {"enabled": True, "image": name}})
        return name

    # ------------------------------------------------------------ pointer

    def _pixels_per_css(self) -> float:
        event = self._rfb_last_resize_event
        height = float(event["height"]) if event else float(self._view["size"][1])
        return float(self._view["size"][1]) / max(1.0, height)

    def handle_event(self, event: dict[str, Any]) -> None:
        kind = event.get("type") or event.get("event_type")
        if not self._ready.is_set():
            return  # nothing to navigate yet
        if kind == "pointer_down" and event.get("button") == 1:
            self._view = dict(self._view)
            self._drag = {"x": event["x"], "y": event["y"]}
        elif kind == "pointer_move" and self._drag is not None:
            k = self._pixels_per_css()
            dx, dy = (event["x"] - self._drag["x"]) * k, (event["y"] - self._drag["y"]) * k
            if dx == 0 and dy == 0:
                return
            self._drag = {"x": event["x"], "y": event["y"]}
            size = float(self._view["size"][1])
            if "Shift" in event.get("modifiers", ()):
                self._view = navigation.pan(self._view, dx, dy, size)
            else:
                self._view = navigation.orbit(self._view, dx, dy, size)
            self._post_view()
        elif kind == "pointer_up":
            self._drag = None
        elif kind == "wheel":
            self._view = navigation.zoom(self._view, float(event.get("dy", 0.0)))
            self._post_view()

    def _post_view(self) -> None:
        """Post without waiting (a drag: the host coalesces, sends drafts meanwhile).

        The camera only: the step is playback's or the time bar's, and a drag
        during playback must not pull it back to the one this view was read at.
        """
        camera = {k: v for k, v in self._view.items() if k != "time"}
        self.client.post("set_view", view=camera, patch=True)

    # ------------------------------------------------------------ panel, lifetime

    def panel(self) -> Any:
        """A small ipywidgets panel beside the frame (presets and the main NPR fields;
        for a time series, the time bar: :class:`~cluster.notebook.timebar.TimeBar`)."""

        return make_panel(self)

    def close(self, *args: Any, **kwargs: Any) -> None:
        """Stop the stream, close owned connections and the widget."""
        self._stop.set()
        self._thread.join(timeout=5)
        if self._own_client:
            self.client.close()
        super().close(*args, **kwargs)
