"""Time series: reading, rendering and playing a 64-step series on P = 2 workers, 512^2.

One run on ``builtin:series@256:64`` (quick: ``builtin:series@32:6`` at 64^2),
prepared with ``npr-cluster prep SOURCE --workers 2 --brick native`` (full
resolution: each worker's brick is its half of the grid) into a scratch folder:

- **Bytes per step**: the per-step brick datasets' stored (compressed) bytes
  over the steps, beside the whole file's.
- **Read + decode**: each worker's brick of every step in turn, read and
  decoded alone through the worker's own loader
  (:class:`cluster.service.steps.StepWindow`, nothing prefetched; steps per
  second; the slower brick is the read rate). The
  file was just written, so its pages are in the OS cache: this is the
  decompression and copy a worker pays per step, not a cold disk.
- **Render, the step held still**: one brick's CPU renderer (the threads a
  worker gets, ``fair_threads``) rendering 512^2 drafts at the level the
  interactive policy's chooser (``cluster.host.policy.LevelChooser``, at
  ``serve``'s default interactive rate) picks from the frames' own times;
  frames per second after the chooser has settled. Each frame builds its
  palettes as a worker does. Reported beside the served figures, not barred.
- **Served** (:mod:`cluster.bench.series_play`), one service per prefetch
  depth in :data:`PREFETCH`: the served draft rate with playback paused and
  the step held still, the playback rate of the whole series in steps mode,
  the order of the steps shown, style-edit latency while playing, peak RSS
  of each worker.

The render rate the playback bar compares with is the **served** one with
playback paused, not the bare renderer's: the same host, compositing,
encoding and client as playback, so the bar asks only whether reading the
next steps hides behind rendering the current one. Bars (each prefetch run):
playback >= 0.8 x min(read rate, served held rate); every step shown in
order; playback >= 8 steps/s with drafts at 512^2; style-edit latency p50
<= 150 ms.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from cluster.bench import series_play
from cluster.bench.report import Headline, pyplot, save_figure, spread
from cluster.bench.series_layout import brick_bytes
from cluster.host.policy import DEFAULT_FPS, LevelChooser, draft
from cluster.node import create_renderer
from cluster.service.launch import fair_threads
from cluster.service.steps import StepWindow
from cluster.style import View, presets
from cluster.style.sampling import frame_inputs
from cluster.volume import open_prepared_series

SOURCE = "builtin:series@256:64"
QUICK_SOURCE = "builtin:series@32:6"
WORKERS = 2
IMAGE, QUICK_IMAGE = 512, 64
STYLE = "depth-cue"
#: Frames the bare renderer renders, and the first of them left out (the chooser settles).
RENDER_FRAMES, QUICK_RENDER_FRAMES = 60, 8
SETTLE_FRAMES = 4
#: Steps held ahead per worker (``serve --prefetch N``): one service each.
PREFETCH = (1, 4)
#: Playback rate asked for (the most a client may ask: the service sets the
#: pace) and the rate of the eye patches that keep the held step drafting.
RATE = 240.0
HELD_RATE = 120.0
HELD_S, QUICK_HELD_S = 4.0, 1.0
EDITS, QUICK_EDITS = 20, 3
#: Bars.
BAR_OVERLAP = 0.8
BAR_STEPS_PER_S = 8.0
BAR_EDIT_P50_S = 0.150


def view_document(image: int) -> dict[str, Any]:
    """The one view of every figure (the whole series in frame)."""
    return {"eye": [0, 0.6, 2.9], "center": [0, 0, 0], "up": [0, 1, 0], "size": [image, image]}


def load_step(window: StepWindow, t: int) -> Any:
    """The window's brick of step ``t``, read and decoded now, as a worker reads it
    (the window lets every other step go first)."""
    window.want([], shown=t)
    return window.get(t)


def prepare(source: str, folder: Path, quick: bool) -> dict[str, Any]:
    """``npr-cluster prep SOURCE --workers P`` into ``folder``; its time and sizes."""
    path = folder / "series.h5"
    cmd = [sys.executable, "-m", "cluster.cli", "prep", source, "--workers", str(WORKERS)]
    cmd += ["-o", str(path), "--quiet", "--brick", "native"]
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
        workers, steps = ps.meta.workers, ps.steps
    for k in range(workers):
        window = StepWindow(str(path), k, prefetch=1)
        times = []
        try:
            for t in range(steps):
                t0 = time.perf_counter()
                load_step(window, t)
                times.append(time.perf_counter() - t0)
        finally:
            window.close()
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
    window = StepWindow(str(path), 0, prefetch=1)
    try:
        meta = window.meta
        brick = load_step(window, window.steps // 2)
    finally:
        window.close()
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
        runs = [
            series_play.served(
                path,
                WORKERS,
                fair_threads(WORKERS),
                prefetch,
                view_document(image),
                f"preset:{STYLE}",
                prep["steps"],
                RATE,
                HELD_RATE,
                QUICK_HELD_S if quick else HELD_S,
                QUICK_EDITS if quick else EDITS,
            )
            for prefetch in PREFETCH
        ]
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
        "served": runs,
    }


def _texels(prep: dict[str, Any]) -> int:
    """Texels of the largest brick (a worker's decoded step is 3 bytes a texel)."""
    return max(int(np.prod(t)) for t in prep["brick_texels"])


def _served_headlines(results: dict[str, Any], where: str) -> list[Headline]:
    read = results["read"]["steps_per_s"]
    step_mb = 3 * _texels(results["prep"]) / 1e6
    heads = []
    for run in results["served"]:
        n, play, edits = run["prefetch"], run["playback"], run["edits"]
        held = run["held"]["frames_per_s"]
        floor = BAR_OVERLAP * min(read, held)
        rate = play["steps_per_s"]
        at = f"prefetch {n}, {where}"
        wrong = play["out_of_order"] + play["missing"]
        waited = (play["stats_playback"] or {}).get("waited", "?")
        heads += [
            Headline(
                name=f"playback, steps mode, drafts at {results['image']}^2, {at}",
                value=rate,
                unit="steps/s",
                baseline="min(read, served held)",
                baseline_value=min(read, held),
                bar=f">= {BAR_OVERLAP:g} x min ({floor:.1f})",
                passed=rate >= floor,
                note=f"served held {held:.1f} frames/s, read {read:.1f} steps/s; "
                f"host waited for {waited} steps",
            ),
            Headline(
                name=f"playback rate, steps mode, drafts at {results['image']}^2, {at}",
                value=rate,
                unit="steps/s",
                bar=f">= {BAR_STEPS_PER_S:g}",
                passed=rate >= BAR_STEPS_PER_S,
            ),
            Headline(
                name=f"steps shown in order of a {play['steps']}-step play, {at}",
                value=len(play["shown"]),
                unit="steps",
                baseline="steps",
                baseline_value=play["steps"],
                bar="every step, in order",
                passed=play["in_order"],
                note=f"out of order {play['out_of_order']}, missing {play['missing']}"
                if wrong
                else "",
            ),
            Headline(
                name=f"style edit to its first frame while playing, p50, {at}",
                value=edits["p50_s"] * 1e3,
                unit="ms",
                bar=f"<= {BAR_EDIT_P50_S * 1e3:g} ms",
                passed=edits["p50_s"] <= BAR_EDIT_P50_S,
                note=f"p95 {edits['p95_s'] * 1e3:.0f} ms over {edits['edits']} edits",
            ),
            Headline(
                name=f"peak worker RSS, {at}",
                value=max(run["worker_peak_rss_bytes"]) / 1e6,
                unit="MB",
                baseline="one decoded step of the brick",
                baseline_value=step_mb,
                note=_rss_note(results["served"][0], run),
            ),
        ]
    return heads


def _rss_note(first: dict[str, Any], run: dict[str, Any]) -> str:
    """The peak's growth per further step prefetched, against the first run's."""
    more = run["prefetch"] - first["prefetch"]
    if more <= 0:
        return ""
    grown = max(run["worker_peak_rss_bytes"]) - max(first["worker_peak_rss_bytes"])
    return f"{grown / more / 1e6:+.1f} MB per step prefetched beyond {first['prefetch']}"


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
            note=f"CPU backend, {render['threads']} thread(s); bare renderer, not barred",
        ),
        *_served_headlines(results, where),
    ]


def plot(results: dict[str, Any], out_dir: Path) -> list[Path]:
    plt = pyplot()
    runs = results["served"]
    fig, (ax, mem) = plt.subplots(1, 2, figsize=(10, 4), width_ratios=[2, 1])
    names = ["read +\ndecode", "render\n(bare)"]
    values = [results["read"]["steps_per_s"], results["render"]["frames_per_s"]]
    colours = ["tab:gray", "tab:gray"]
    for run in runs:
        names += [
            f"served held\nprefetch {run['prefetch']}",
            f"playback\nprefetch {run['prefetch']}",
        ]
        values += [run["held"]["frames_per_s"], run["playback"]["steps_per_s"]]
        colours += ["tab:blue", "tab:orange"]
    ax.bar(names, values, color=colours)
    ax.axhline(BAR_STEPS_PER_S, color="k", linestyle="--", label=f"bar {BAR_STEPS_PER_S:g} steps/s")
    floor = BAR_OVERLAP * min(
        [results["read"]["steps_per_s"], *(r["held"]["frames_per_s"] for r in runs)]
    )
    ax.axhline(floor, color="k", linestyle=":", label=f"bar {BAR_OVERLAP:g} x min(read, held)")
    ax.set_ylabel("steps (frames) per second")
    ax.set_title(f"{results['source']}, P={results['workers']}, {results['image']}^2")
    ax.tick_params(axis="x", labelsize=8)
    ax.set_ylim(0, 1.3 * max(values))  # room for the legend above the bars
    ax.legend(fontsize=8)
    prefetch = [run["prefetch"] for run in runs]
    for w in range(results["workers"]):
        rss = [run["worker_peak_rss_bytes"][w] / 1e6 for run in runs]
        mem.plot(prefetch, rss, marker="o", label=f"worker {w + 1}")
    mem.set_xlabel("steps prefetched per worker")
    mem.set_ylabel("peak RSS (MB)")
    mem.set_xticks(prefetch)
    mem.legend()
    fig.tight_layout()
    path = out_dir / "series.png"
    save_figure(fig, path)
    return [path]
