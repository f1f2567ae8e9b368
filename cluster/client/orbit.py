"""Orbit the camera N frames and summarise fps and the stage breakdown."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from cluster.client.client import Client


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


def orbit(client: Client, frames: int, encoding: str = "jpeg", quality: int = 85) -> dict[str, Any]:
    """Spin the camera once around over ``frames`` frames; fps and mean breakdown."""
    start_view = client.hello()["view"]
    stages: dict[str, list[tuple[float, float]]] = {}
    versions = []
    t0 = time.perf_counter()
    for i in range(frames):
        eye = orbit_eye(start_view, 2 * math.pi * (i + 1) / frames)
        reply = client.patch_view({"eye": eye})
        _, header = client.frame(encoding, quality)
        if header["version"] < reply["version"]:
            raise RuntimeError(f"frame shows version {header['version']} < {reply['version']}")
        versions.append(header["version"])
        for name, agg in header.get("stats", {}).items():
            stages.setdefault(name, []).append((agg["max"], agg["mean"]))
    elapsed = time.perf_counter() - t0
    client.set_view(start_view)
    return {
        "frames": frames,
        "seconds": elapsed,
        "fps": frames / elapsed if elapsed > 0 else 0.0,
        "encoding": encoding,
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
    lines = [
        f"{result['frames']} frames in {result['seconds']:.2f} s: {result['fps']:.2f} fps "
        f"({result['encoding']})",
        f"{'stage':<14}{'max over ranks':>16}{'mean over ranks':>17}",
    ]
    for name, agg in sorted(result["stages"].items()):
        if "bytes" in name:
            lines.append(f"{name:<14}{agg['max']:>14.0f} B{agg['mean']:>15.0f} B")
        else:
            lines.append(f"{name:<14}{agg['max'] * 1e3:>13.2f} ms{agg['mean'] * 1e3:>14.2f} ms")
    return "\n".join(lines)
