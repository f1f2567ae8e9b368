"""Orbit the camera N frames and summarise fps and the stage breakdown."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from cluster.client.client import Client, ClientTimeout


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
    """Spin the camera once around in ``frames`` steps while subscribed; fps per quality.

    ``mode`` says what one step waits for:

    - ``still``: each step sets the next view, then waits for the first
      full-quality still of it (pass 1; a fixed-quality host's every frame);
    - ``draft``: each step waits for the first frame of its view, whatever its
      quality (an interactive host sends drafts while steps keep coming);
    - ``auto``: the steps are posted at ``rate`` Hz without waiting, as a
      dragging mouse does, then the final refined still is awaited.

    Returns the step count, seconds, fps (steps per second; for ``auto``,
    frames received during the drag per second), the frames received per
    quality (``by_quality``: frames and fps of drafts and stills, ``levels``:
    counts per draft level / pass label) and the mean stage breakdown.
    """
    from cluster.host import protocol as P

    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    start_view = client.hello()["view"]
    client.subscribe(encoding, quality)
    client.next_frame()  # the current state, before any step
    received: list[tuple[float, Any]] = []  # (arrival, StreamFrame)

    def take() -> Any:
        frame = client.next_stream_frame()
        received.append((time.perf_counter(), frame))
        return frame

    t0 = time.perf_counter()
    try:
        if mode == "auto":
            step = 1.0 / rate
            saved = client.timeout
            version = -1
            try:
                for i in range(frames):
                    due = t0 + i * step
                    while (now := time.perf_counter()) < due:
                        client.timeout = max(1e-3, due - now)
                        try:
                            take()
                        except ClientTimeout:
                            pass
                    eye = orbit_eye(start_view, 2 * math.pi * (i + 1) / frames)
                    client.post(P.SET_VIEW, view={"eye": eye}, patch=True)
            finally:
                client.timeout = saved
            t_drag = time.perf_counter()
            version = client.hello()["version"]  # answered after every step (one socket)
            while not (received and _is_final_of(received[-1][1], version)):
                take()
            elapsed = t_drag - t0
            in_drag = [f for t, f in received if t <= t_drag]
        else:
            for i in range(frames):
                eye = orbit_eye(start_view, 2 * math.pi * (i + 1) / frames)
                version = client.patch_view({"eye": eye})["version"]
                while True:
                    frame = take()
                    if frame.header["version"] < version:
                        continue
                    if mode == "draft" or not frame.quality.is_draft:
                        break
            elapsed = time.perf_counter() - t0
            in_drag = [f for _, f in received]
    finally:
        client.unsubscribe()
    client.set_view(start_view)
    return _summary(mode, encoding, frames, elapsed, in_drag, [f for _, f in received])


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
