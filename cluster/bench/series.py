"""Time series: reading, rendering and playing a 64-step series on P = 2 workers, 512^2.

One run on ``builtin:series@256:64`` (quick: ``builtin:series@32:6`` at 64^2),
prepared with ``npr-cluster prep SOURCE --workers 2`` into a scratch folder
(quick: ``--brick native``):

- **Bytes per step**: the per-step brick datasets' stored (compressed) bytes
  over the steps, beside the whole file's.
- **Read + decode**: each worker's brick of every step in turn, read and
  decoded alone (steps per second; the slower brick is the read rate). The
  file was just written, so its pages are in the OS cache: this is the
  decompression and copy a worker pays per step, not a cold disk.
- **Render, the step held still**: one brick's CPU renderer (the threads a
  worker gets, ``fair_threads``) rendering 512^2 drafts at the level the
  interactive policy's chooser (``cluster.host.policy.LevelChooser``, at
  ``serve``'s default interactive rate) picks from the frames' own times;
  frames per second after the chooser has settled. Each frame builds its
  palettes as a worker does.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from cluster.bench.report import Headline, pyplot, save_figure, spread
from cluster.bench.series_layout import brick_bytes
from cluster.host.policy import DEFAULT_FPS, LevelChooser, draft
from cluster.node import create_renderer
from cluster.service.launch import fair_threads
from cluster.style import View, presets
from cluster.style.sampling import frame_inputs
from cluster.volume import open_prepared_series
from cluster.volume.series_file import PreparedSeries

SOURCE = "builtin:series@256:64"
QUICK_SOURCE = "builtin:series@32:6"
WORKERS = 2
IMAGE, QUICK_IMAGE = 512, 64
STYLE = "depth-cue"
#: Frames the bare renderer renders, and the first of them left out (the chooser settles).
RENDER_FRAMES, QUICK_RENDER_FRAMES = 60, 8
SETTLE_FRAMES = 4
#: Bars.
BAR_OVERLAP = 0.8
BAR_STEPS_PER_S = 8.0
BAR_EDIT_P50_S = 0.150


def view_document(image: int) -> dict[str, Any]:
    """The one view of every figure (the whole series in frame)."""
    return {"eye": [0, 0.6, 2.9], "center": [0, 0, 0], "up": [0, 1, 0], "size": [image, image]}


def load_step(series: PreparedSeries, k: int, t: int) -> Any:
    """Brick ``k`` of step ``t``, read and decoded into what a renderer takes."""
    return series.brick(k, t)


def prepare(source: str, folder: Path, quick: bool) -> dict[str, Any]:
    """``npr-cluster prep SOURCE --workers P`` into ``folder``; its time and sizes."""
    path = folder / "series.h5"
    cmd = [sys.executable, "-m", "cluster.cli", "prep", source, "--workers", str(WORKERS)]
    cmd += ["-o", str(path), "--quiet", *(["--brick", "native"] if quick else [])]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"prep of {source} exited {proc.returncode}: {proc.stderr.strip()}")
    with open_prepared_series(path) as ps:
        steps = ps.steps
        texels = [list(ps.brick(k, 0).scalar.shape) for k in range(ps.meta.workers)]
    stored = brick_bytes(path)
    return {
        "path": path,
        "prep_s": seconds,
        "steps": steps,
        "brick_texels": texels,
        "file_bytes": path.stat().st_size,
        "bytes_per_step": stored / steps,
        "file_bytes_per_step": path.stat().st_size / steps,
    }


def read_rates(path: Path) -> dict[str, Any]:
    """Each brick of every step in order, read and decoded alone; steps/s per brick."""
    per_brick: list[dict[str, Any]] = []
    with open_prepared_series(path) as ps:
        for k in range(ps.meta.workers):
            times = []
            for t in range(ps.steps):
                t0 = time.perf_counter()
                load_step(ps, k, t)
                times.append(time.perf_counter() - t0)
            per_brick.append(
                {
                    "brick": k,
                    "step_s": times,
                    "read_s": spread(times),
                    "steps_per_s": len(times) / sum(times),
                }
            )
    return {"bricks": per_brick, "steps_per_s": min(b["steps_per_s"] for b in per_brick)}


def render_rate(path: Path, image: int, frames: int) -> dict[str, Any]:
    """Drafts of one step's brick 0 at the policy's level; frames/s once it settles."""
    with open_prepared_series(path) as ps:
        meta = ps.meta
        brick = load_step(ps, 0, ps.steps // 2)
    threads = fair_threads(WORKERS)
    renderer = create_renderer(brick, meta, "cpu", threads=threads)
    style = presets.get(STYLE, meta)
    view = View.from_dict(view_document(image))
    pixels = image * image
    chooser = LevelChooser(DEFAULT_FPS)
    times, levels = [], []
    try:
        for i in range(frames):
            level = chooser.choose(pixels)
            quality = draft(level, seed=1 + i % 8)
            t0 = time.perf_counter()
            palettes, camera = frame_inputs(style, view, meta, quality)
            renderer.render(palettes, camera, seed=quality.seed)
            seconds = time.perf_counter() - t0
            chooser.observe(level.work, pixels, seconds)
            times.append(seconds)
            levels.append(level.to_dict())
    finally:
        renderer.release()
    kept = times[SETTLE_FRAMES:] or times
    return {
        "backend": "cpu",
        "threads": threads,
        "image": image,
        "interactive_fps": DEFAULT_FPS,
        "frame_s": times,
        "levels": levels,
        "frame": spread(kept),
        "frames_per_s": len(kept) / sum(kept),
    }


def run(quick: bool = False, source: str | None = None) -> dict[str, Any]:
    """Every figure of the suite in one run (quick: a 32^3 x 6 series at 64^2)."""
    source = source or (QUICK_SOURCE if quick else SOURCE)
    image = QUICK_IMAGE if quick else IMAGE
    load_before = list(os.getloadavg())
    with tempfile.TemporaryDirectory(prefix="npr-bench-series-") as tmp:
        prep = prepare(source, Path(tmp), quick)
        path = prep.pop("path")
        reading = read_rates(path)
        rendering = render_rate(path, image, QUICK_RENDER_FRAMES if quick else RENDER_FRAMES)
    return {
        "source": source,
        "workers": WORKERS,
        "image": image,
        "style": f"preset:{STYLE}",
        "loadavg_before": load_before,
        "loadavg_after": list(os.getloadavg()),
        "prep": prep,
        "read": reading,
        "render": rendering,
    }


def headlines(results: dict[str, Any]) -> list[Headline]:
    prep, read, render = results["prep"], results["read"], results["render"]
    where = f"P={results['workers']}, {results['source']}"
    size = f"{results['image']}^2"
    return [
        Headline(
            name=f"bytes per step on disk (bricks), {where}",
            value=prep["bytes_per_step"] / 1e6,
            unit="MB",
            baseline="whole file per step",
            baseline_value=prep["file_bytes_per_step"] / 1e6,
            note=f"bricks of {' and '.join('x'.join(map(str, t)) for t in prep['brick_texels'])}",
        ),
        Headline(
            name=f"read + decode of a worker's brick, successive steps alone, {where}",
            value=read["steps_per_s"],
            unit="steps/s",
            note="the slower brick; file pages in the OS cache",
        ),
        Headline(
            name=f"render of one brick, step held still, policy's drafts at {size}, {where}",
            value=render["frames_per_s"],
            unit="frames/s",
            note=f"CPU backend, {render['threads']} thread(s)",
        ),
    ]


def plot(results: dict[str, Any], out_dir: Path) -> list[Path]:
    plt = pyplot()
    names = ["read + decode", "render (held)"]
    values = [results["read"]["steps_per_s"], results["render"]["frames_per_s"]]
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.bar(names, values, color=["tab:gray", "tab:blue"])
    ax.axhline(BAR_STEPS_PER_S, color="k", linestyle="--", label=f"{BAR_STEPS_PER_S:g} steps/s")
    ax.set_ylabel("steps (frames) per second")
    ax.set_title(f"{results['source']}, P={results['workers']}, {results['image']}^2")
    ax.legend()
    fig.tight_layout()
    path = out_dir / "series.png"
    save_figure(fig, path)
    return [path]
