"""Workers in the host's own process: the real frame commands, no MPI, no GL.

:class:`SyntheticWorkers` implements :class:`~cluster.host.workers.Workers`
the way ``worker_rank.py`` reads the commands (the style arrives only when it
changed, a frame whose style version the workers never got is an error) and
answers with a picture drawn by a function of the view and style:

- :func:`sketch` (the default): a shaded ball tinted by world octant with a
  silhouette ring of the first set's width and colour, one small ball per
  further set. Cheap (a millisecond at 160x160), so a browser test can drive
  the real host at interactive rates. Not the rendering model of docs/contract.md.
- :func:`reference_draw`: the numpy reference renderer of a prepared volume,
  brick by brick in visibility order (slow; small images only).
"""

from __future__ import annotations

import dataclasses
import os
import socket
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from cluster.compositing import composite_serial, visibility_order
from cluster.host.workers import CMD_FRAME, Rendered
from cluster.protocol.quality import Quality
from cluster.reference import render_brick
from cluster.style import Camera, Style, View
from cluster.style.sampling import frame_inputs, reduced_size

#: ``draw(view, style, command)`` -> ``(H, W, 4)`` float32 premultiplied RGBA.
Draw = Callable[[View, Style, dict[str, Any]], np.ndarray]


def sketch(view: View, style: Style, command: dict[str, Any] | None = None) -> np.ndarray:
    """The stand-in picture of ``view`` and ``style`` (premultiplied, alpha 0 or 1)."""
    cam = Camera.from_view(view)
    w, h = view.size
    half_h = view.ortho_height / 2
    half_w = half_h * w / h
    xs = (np.arange(w) + 0.5) / w * 2 - 1
    ys = 1 - (np.arange(h) + 0.5) / h * 2
    sx, sy = np.meshgrid(xs * half_w, ys * half_h)
    img = np.zeros((h, w, 4), np.float32)
    light = np.asarray(style.light, np.float64)
    light /= np.linalg.norm(light)
    balls = [(np.zeros(3), 0.35 + 0.01 * (view.time % 8))]  # a series' step shows
    balls += [(np.array([0.3 * i - 0.15, -0.3, 0.2]), 0.12) for i in range(1, len(style.sets))]
    for k, (centre, r) in enumerate(balls):
        rs = style.sets[min(k, len(style.sets) - 1)]
        if not rs.enabled:
            continue
        c_view = cam.rotation @ (centre - cam.center)
        dx, dy = sx - c_view[0], sy - c_view[1]
        d2 = dx * dx + dy * dy
        inside = d2 < r * r
        dz = np.sqrt(np.maximum(r * r - d2, 0))
        n = np.stack([dx, dy, dz], -1) / r
        world = centre + n @ cam.rotation  # view -> world for the ball's surface
        octant = (np.sign(world[..., 0]) * np.sign(world[..., 1]) * np.sign(world[..., 2])) > 0
        tf = np.asarray(rs.transfer.points[-1][1:4], np.float32)
        shade = 0.45 + 0.55 * np.clip(n @ light, 0, 1)
        col = tf * shade[..., None] * np.where(octant, 1.0, 0.7)[..., None]
        if rs.silhouette.enabled:
            ring = n[..., 2] < rs.silhouette.width
            col = np.where(ring[..., None], np.asarray(rs.silhouette.color, np.float32), col)
        rgba = np.concatenate([np.clip(col, 0, 1), np.ones((h, w, 1))], axis=-1)
        img = np.where(inside[..., None], rgba, img).astype(np.float32)
    return img


def reference_draw(meta: Any, bricks: list[Any]) -> Draw:
    """A :data:`Draw` that renders ``bricks`` with the numpy reference renderer."""

    def draw(view: View, style: Style, command: dict[str, Any]) -> np.ndarray:
        # frame_inputs reduces the command's (true) view for a draft itself.
        quality = Quality(**command.get("quality", {}))
        pal, cam = frame_inputs(style, View.from_dict(command["view"]), meta, quality)
        images = [render_brick(b, meta, pal, cam, seed=quality.seed) for b in bricks]
        return composite_serial(images, visibility_order(meta.tree, cam)).to_full()

    return draw


class SyntheticWorkers:
    """``count`` pretend workers that share one :data:`Draw` call per frame.

    Tests steer them with ``error`` (returned once by :meth:`poll_error`, as if
    a worker had failed between frames), ``render_error`` (worker rank 1
    reports it for every frame until cleared) and ``delay_s`` (added to each frame);
    ``commands`` records every frame command, ``shutdown_status`` the status
    of the shutdown (None until then). ``times``, when given, is the fixed
    per-worker report (stage -> seconds), so a test can check the host's
    aggregation; otherwise every worker reports the measured ``render`` time.

    Serving a time series (commands with a ``window``), they hold steps as the
    MPI workers do, with a pretend loader: each step takes ``load_s`` seconds
    (plus ``slow_steps[step]``) after the one before it, in window order, and
    at most ``prefetch`` steps ahead are held; a frame of a step not yet held
    waits for it.
    """

    def __init__(
        self,
        count: int = 2,
        draw: Draw = sketch,
        delay_s: float = 0.0,
        times: list[dict[str, float]] | None = None,
        load_s: float = 0.0,
        prefetch: int = 4,
    ) -> None:
        if count < 1:
            raise ValueError(f"count must be at least 1, got {count}")
        if times is not None and len(times) != count:
            raise ValueError(f"times must have one entry per worker ({count}), got {len(times)}")
        self._count = count
        self.draw = draw
        self.delay_s = delay_s
        self.times = times
        self.commands: list[dict[str, Any]] = []
        self.error: str | None = None
        self.render_error: str | None = None
        self.shutdown_status: int | None = None
        self._style: Style | None = None
        self._style_version: Any = None
        self.load_s = load_s
        self.prefetch = prefetch
        self.slow_steps: dict[int, float] = {}
        self.bad_steps: dict[int, str] = {}  # steps the pretend loader cannot read
        self._ready: dict[int, float] = {}  # step -> when the pretend loader has it
        self._loaded_until = 0.0

    @property
    def count(self) -> int:
        return self._count

    def ready(
        self, timeout: float | None = None, progress: Any = None
    ) -> dict[int, tuple[str, int]]:
        me = (socket.gethostname(), os.getpid())
        ranks = range(1, self._count + 1)
        if progress is not None:
            progress({rank: "ready" for rank in ranks})
        return {rank: me for rank in ranks}

    def _load(self, step: int, now: float) -> float:
        """When the pretend loader holds ``step`` (queued after the ones before it)."""
        if step not in self._ready:
            start = max(now, self._loaded_until)
            self._loaded_until = start + self.load_s + self.slow_steps.get(step, 0.0)
            self._ready[step] = self._loaded_until
        return self._ready[step]

    def _window(self, current: int | None, window: list[int]) -> set[int]:
        now = time.monotonic()
        keep = window[: self.prefetch]
        for step in keep:
            self._load(step, now)
        for step in list(self._ready):
            if step not in keep and step != current:
                del self._ready[step]
        return {s for s, t in self._ready.items() if t <= now}

    def _failed(self, window: list[int]) -> dict[int, str]:
        return {s: m for s, m in self.bad_steps.items() if s in window[: self.prefetch]}

    def hold(self, window: list[int]) -> tuple[set[int], dict[int, str]]:
        current = self.commands[-1]["view"].get("time", 0) if self.commands else None
        held = self._window(current, list(window)) - set(self.bad_steps)
        return held, self._failed(list(window))

    def render(self, command: dict[str, Any]) -> Rendered:
        if command.get("cmd") != CMD_FRAME:
            raise ValueError(f"not a frame command: {command.get('cmd')!r}")
        self.commands.append(command)
        t0 = time.perf_counter()
        view = View.from_dict(command["view"])
        held = None
        if "window" in command:  # a time series: the step is read before it is drawn
            ready = self._load(view.time, time.monotonic())
            time.sleep(max(0.0, ready - time.monotonic()))
            window = list(command["window"])
            held = sorted(self._window(view.time, window) - set(self.bad_steps))
        if "quality" in command:  # a draft is drawn on its reduced grid, as worker_rank.py does
            ratio = Quality(**command["quality"]).ratio
            view = dataclasses.replace(view, size=reduced_size(view.width, view.height, ratio))
        error, failing = self.render_error, [1]
        if "style" in command:  # sent only when it changed, as to the MPI workers
            self._style = Style.from_dict(command["style"])
            self._style_version = command["style_version"]
        if self._style is None or command["style_version"] != self._style_version:
            error = f"no style for style version {command['style_version']}"
            failing = list(range(1, self._count + 1))
        if error is None:
            assert self._style is not None
            image = np.asarray(self.draw(view, self._style, command), np.float32)
        else:
            w, h = view.size
            image = np.zeros((h, w, 4), np.float32)
        if self.delay_s:
            time.sleep(self.delay_s)
        elapsed = time.perf_counter() - t0
        reports = {}
        for rank in range(1, self._count + 1):
            times = dict(self.times[rank - 1]) if self.times else {"render": elapsed}
            message = f"worker rank {rank}: {error}" if error and rank in failing else None
            reports[rank] = {"rank": rank, "seq": command["seq"], "times": times, "error": message}
            if held is not None:
                failed = self._failed(window)
                reports[rank].update(held=held, step=view.time, failed=failed)
                if view.time in self.bad_steps:
                    reports[rank]["step_error"] = self.bad_steps[view.time]
        return Rendered(image, reports)

    def poll_error(self) -> str | None:
        error, self.error = self.error, None
        return error

    def shutdown(self, status: int, timeout: float) -> None:
        self.shutdown_status = status

    def abort(self, status: int) -> None:
        raise SystemExit(status)
