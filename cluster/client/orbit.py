"""Orbit the camera N frames and summarise fps and the stage breakdown."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from cluster.client.client import Client, ClientTimeout
from cluster.protocol import messages as P
from cluster.protocol.quality import StreamFrame, quality_of


def orbit_eye(view: dict[str, Any], angle: float) -> list[float]:
    """``view``'s eye turned by ``angle`` radians about the up axis through center."""
    eye = np.asarray(view.get("eye", [0, 0, 3]), float)
    center = np.asarray(view.get("center", [0, 0, 0]), float)
    up = np.asarray(view.get("up", [0, 1, 0]), float)
    k = up / np.linalg.norm(up)
    v = eye - center
    c, s = math.cos(angle), math.sin(angle)
    # Rodrigues' rotation of v about k.
    rotated = v * c + np.cross(k, v) * s + k * np.dot(k, v) * (1 - c)
    return [float(x) for x in center + rotated]


MODES = ("still", "draft", "auto")


def orbit(
    client: Client,
    frames: int,
    encoding: str = "jpeg",
    quality: int = 85,
    mode: str = "still",
    rate: float = 30.0,
) -> dict[str, Any]:
    """Spin the camera once around in ``frames`` steps; fps per quality.

    ``mode`` says what one step waits for:

    - ``still``: each step sets the next view and asks for its frame: the
      final refined still (every pass);
    - ``draft``: the same, asking for one draft at the host's current level;
    - ``auto``: subscribed, the steps are posted at ``rate`` Hz without
      waiting, as a dragging mouse does, then the final still is awaited;
      the frames pushed meanwhile are counted by quality.

    Returns the step count, seconds, fps (steps per second; for ``auto``,
    frames received during the drag per second), the frames received per
    quality (``by_quality``: frames and fps of drafts and stills, ``levels``:
    counts per label such as ``draft 1/4 · s2``) and the mean stage breakdown.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    start_view = client.hello()["view"]
    try:
        if mode == "auto":
            elapsed, window, everything = _drag(client, start_view, frames, rate, encoding, quality)
        else:
            # One request per step: the final still, or one draft at the host's level.
            render = {"quality": "draft"} if mode == "draft" else None
            window = []
            t0 = time.perf_counter()
            for i in range(frames):
                eye = orbit_eye(start_view, 2 * math.pi * (i + 1) / frames)
                version = client.patch_view({"eye": eye})["version"]
                image, header = client.frame(encoding, quality, render=render)
                if header["version"] < version:
                    raise RuntimeError(f"frame shows version {header['version']} < {version}")
                window.append(StreamFrame(image, header, quality_of(header)))
            elapsed = time.perf_counter() - t0
            everything = window
    finally:
        client.set_view(start_view)
    return _summary(mode, encoding, frames, elapsed, window, everything)


def _drag(
    client: Client, start_view: dict, steps: int, rate: float, encoding: str, quality: int
) -> tuple[float, list[StreamFrame], list[StreamFrame]]:
    """Post ``steps`` view patches at ``rate`` Hz while subscribed, then await the final still.

    Returns the drag's duration, the frames received during it, and every
    frame received (up to the final still).
    """

    received: list[tuple[float, StreamFrame]] = []

    def take() -> None:
        received.append((time.perf_counter(), client.next_stream_frame()))

    version = client.hello()["version"]
    client.subscribe(encoding, quality)
    try:
        client.wait_still(version, final=True)  # at rest before the first step
        saved = client.timeout
        t0 = time.perf_counter()
        try:
            for i in range(steps):
                due = t0 + i / rate
                while (now := time.perf_counter()) < due:
                    client.timeout = max(1e-3, due - now)
                    try:
                        take()
                    except ClientTimeout:
                        pass
                eye = orbit_eye(start_view, 2 * math.pi * (i + 1) / steps)
                client.post(P.SET_VIEW, view={"eye": eye}, patch=True)
        finally:
            client.timeout = saved
        t_drag = time.perf_counter()
        version = client.hello()["version"]  # answered after every step (one socket)
        while not (received and _is_final_of(received[-1][1], version)):
            take()
    finally:
        client.unsubscribe()
    window = [f for t, f in received if t <= t_drag]
    return t_drag - t0, window, [f for _, f in received]


def _is_final_of(frame: Any, version: int) -> bool:
    return frame.header["version"] >= version and frame.quality.is_final


def _summary(
    mode: str, encoding: str, steps: int, elapsed: float, window: list[Any], everything: list[Any]
) -> dict[str, Any]:
    stages: dict[str, list[tuple[float, float]]] = {}
    for frame in everything:
        for name, agg in frame.header.get("stats", {}).items():
            stages.setdefault(name, []).append((agg["max"], agg["mean"]))
    by_quality: dict[str, dict[str, float]] = {}
    levels: dict[str, int] = {}
    for frame in window:
        entry = by_quality.setdefault(frame.quality.kind, {"frames": 0, "fps": 0.0})
        entry["frames"] += 1
        label = frame.quality.label()
        levels[label] = levels.get(label, 0) + 1
    for entry in by_quality.values():
        entry["fps"] = entry["frames"] / elapsed if elapsed > 0 else 0.0
    rate = len(window) if mode == "auto" else steps
    return {
        "mode": mode,
        "frames": steps,
        "seconds": elapsed,
        "fps": rate / elapsed if elapsed > 0 else 0.0,
        "encoding": encoding,
        "by_quality": by_quality,
        "levels": levels,
        "stages": {
            name: {
                "max": sum(v[0] for v in vals) / len(vals),
                "mean": sum(v[1] for v in vals) / len(vals),
            }
            for name, vals in stages.items()
        },
    }


def format_table(result: dict[str, Any]) -> str:
    """The orbit result as a plain-text table (milliseconds; bytes as is)."""
    mode = result.get("mode", "still")
    lines = [
        f"{result['frames']} steps ({mode}) in {result['seconds']:.2f} s: {result['fps']:.2f} fps "
        f"({result['encoding']})",
    ]
    for kind, entry in sorted(result.get("by_quality", {}).items()):
        lines.append(f"  {kind:<6} {entry['frames']:>5} frames  {entry['fps']:>7.2f} fps")
    for label, count in sorted(result.get("levels", {}).items()):
        lines.append(f"    {label:<16} {count:>5}")
    lines.append(f"{'stage':<14}{'max over ranks':>16}{'mean over ranks':>17}")
    for name, agg in sorted(result["stages"].items()):
        if "bytes" in name:
            lines.append(f"{name:<14}{agg['max']:>14.0f} B{agg['mean']:>15.0f} B")
        else:
            lines.append(f"{name:<14}{agg['max'] * 1e3:>13.2f} ms{agg['mean'] * 1e3:>14.2f} ms")
    return "\n".join(lines)
