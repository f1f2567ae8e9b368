"""Latency: a 30 Hz drag with drafts and refinement, beside fixed-quality frames.

Two services in one run, one after the other, on the same prepared volume
(bunny_ct, P = 2, 512^2 with the bars and 1024^2 reported only): the
interactive mode (``serve --interactive-fps 15``: drafts while updates keep
arriving, then the still refined in passes) and the fixed-quality mode
(``--interactive-fps 0``: every frame a full still, then its passes). For
each, one Python client subscribed as the web page is (stills at JPEG 90,
drafts at JPEG 50):

- **One still frame**: ``set_view`` + ``frame`` of one full-size,
  full-spacing pass (``served.measure_orbit``), median over an orbit.
- **Drag**: a ``set_view`` patch (the next eye on a circle) every 1/30 s for
  ``seconds``, without waiting for frames, as a dragging mouse does. This
  client is the only writer, so the state version after its i-th update is
  ``v0 + i``; the latency of update i is the arrival of the first pushed
  frame (any quality) with ``version >= v0 + i`` minus the time it was
  sent. Frames per second = frames received between the first and the last
  input over that time. After the last input: the time to the first
  full-quality still of the last version (pass 1) and to its final pass.
- **Burst** (interactive mode, 512^2): 1,000 ``set_style`` patches back to
  back; frames rendered meanwhile, and the time until a frame shows the last.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

from cluster.bench import DATA
from cluster.bench.report import Headline, pyplot, save_figure, spread
from cluster.bench.served import ServiceRun, measure_orbit, orbit_views
from cluster.client import Client, ClientTimeout
from cluster.client.orbit import orbit_eye
from cluster.protocol import messages as P
from cluster.summary import percentile
from cluster.volume import resolve

VOLUME_FILE = "bunny_ct.h5"
FALLBACK_VOLUME = "builtin:phantom@256"
IMAGE = 512
REPORT_IMAGES = (1024,)
WORKERS = 2
RATE_HZ = 30.0
DRAG_S = 10.0
BURST = 1000
STYLE = "preset:depth-cue"
#: The web page's JPEG qualities (cluster.web.gateway defaults).
STILL_QUALITY, DRAFT_QUALITY = 90, 50
#: serve --interactive-fps of each mode, in the order they run.
MODES = (("interactive", 15), ("fixed", 0))
#: Bars, at IMAGE in the interactive mode.
BAR_FPS = 12.0
BAR_P50_S = 0.150
BAR_P95_S = 0.300
BAR_STILL_X = 1.5


def default_volume() -> str:
    """bunny_ct from ``../shared/data`` beside the checkout, else the built-in phantom."""
    path = DATA / VOLUME_FILE
    return str(path) if path.is_file() else FALLBACK_VOLUME


def _view(image: int) -> dict[str, Any]:
    return {"eye": [0, 0.6, 2.9], "center": [0, 0, 0], "up": [0, 1, 0], "size": [image, image]}


def _still_frame(client: Any, image: int, frames: int) -> dict[str, Any]:
    """One still frame's time: one full-size, full-spacing pass per request (``served``)."""
    one = measure_orbit(client, orbit_views(frames, image), STYLE)
    return {"frame_s": one["frame_s"], "stages": one["stages"]}


def measure_drag(client: Any, image: int, seconds: float, rate: float) -> dict[str, Any]:
    """The 30 Hz drag while subscribed; latencies, fps, times to the still after it."""
    base = client.set_view(_view(image))
    v0, start_view = base["version"], base["view"]
    client.subscribe("jpeg", STILL_QUALITY, draft_encoding="jpeg", draft_quality=DRAFT_QUALITY)
    client.wait_still(v0, final=True)  # at rest before the first input
    sent: list[float] = []
    arrivals: list[tuple[float, int, Any]] = []  # (time, version, FrameQuality)

    def take() -> None:
        frame = client.next_stream_frame()
        arrivals.append((time.perf_counter(), int(frame.header["version"]), frame.quality))

    saved_timeout = client.timeout
    t_end = time.perf_counter() + seconds
    next_send = time.perf_counter()
    try:
        while (now := time.perf_counter()) < t_end:
            if now >= next_send:
                eye = orbit_eye(start_view, 2 * math.pi * (len(sent) + 1) / 90)
                client.post(P.SET_VIEW, view={"eye": eye}, patch=True)
                sent.append(time.perf_counter())
                next_send += 1.0 / rate
                continue
            client.timeout = max(1e-3, min(next_send, t_end) - now)
            try:
                take()
            except ClientTimeout:
                continue
        client.timeout = saved_timeout
        last = v0 + len(sent)
        while not arrivals or not (arrivals[-1][1] >= last and arrivals[-1][2].is_final):
            take()
    finally:
        client.timeout = saved_timeout
        client.unsubscribe()
    return _drag_figures(sent, arrivals, v0, rate)


def _drag_figures(
    sent: list[float], arrivals: list[tuple[float, int, Any]], v0: int, rate: float
) -> dict[str, Any]:
    latencies = []
    j = 0
    for i, t_sent in enumerate(sent, start=1):
        while arrivals[j][1] < v0 + i:
            j += 1
        latencies.append(arrivals[j][0] - t_sent)
    t_first, t_last, last = sent[0], sent[-1], v0 + len(sent)
    during = [a for a in arrivals if t_first <= a[0] <= t_last]
    kinds: dict[str, int] = {}
    for _, _, q in during:
        kinds[q.label()] = kinds.get(q.label(), 0) + 1
    after = [a for a in arrivals if a[1] >= last]
    first_still = next(a for a in after if not a[2].is_draft)
    final = next(a for a in after if a[2].is_final)
    return {
        "inputs": len(sent),
        "rate_hz": rate,
        "drag_s": t_last - t_first,
        "frames_received": len(during),
        "fps": len(during) / (t_last - t_first) if t_last > t_first else 0.0,
        "drafts": sum(1 for a in during if a[2].is_draft),
        "labels": kinds,
        "latency_s": latencies,
        "p50_s": percentile(latencies, 50),
        "p95_s": percentile(latencies, 95),
        "latency": spread(latencies),
        "first_still_s": first_still[0] - t_last,
        "refined_s": final[0] - t_last,
        "passes": final[2].passes,
    }


def _burst(client: Any, image: int, updates: int) -> dict[str, Any]:
    client.set_view({"eye": [1.2, 0.8, 2.6], "size": [image, image]})
    client.set_style(STYLE)
    client.frame("jpeg")
    frames_before = client.stats()["frames"]
    v0 = client.hello()["version"]
    t0 = time.perf_counter()
    for i in range(updates):
        width = 0.05 + 0.4 * (i % 100) / 99
        client.post(P.SET_STYLE, style={"sets": [{"silhouette": {"width": width}}]}, patch=True)
    t_last = time.perf_counter()
    # One socket, handled in order: this request is answered after every update,
    # with a frame showing the state then or later (the protocol's guarantee).
    _, header = client.frame("jpeg")
    t_shown = time.perf_counter()
    stats = client.stats()
    final = v0 + updates
    if header["version"] < final:
        raise RuntimeError(f"burst: frame shows version {header['version']} < {final}")
    return {
        "updates": updates,
        "send_s": t_last - t0,
        "until_last_shown_s": t_shown - t_last,
        "frames_rendered": stats["frames"] - frames_before,
        "final_version": final,
        "shown_version": header["version"],
    }


def run(
    quick: bool = False,
    volume: str | None = None,
    workers: int = WORKERS,
    sizes: tuple[int, ...] | None = None,
    seconds: float | None = None,
    rate: float = RATE_HZ,
    updates: int | None = None,
) -> dict:
    """Both modes at every size; quick = a 32^3 phantom at 64^2, 2 s drags, 100 updates."""
    volume = volume or ("builtin:phantom@32" if quick else default_volume())
    sizes = sizes or ((64,) if quick else (IMAGE, *REPORT_IMAGES))
    seconds = seconds or (2.0 if quick else DRAG_S)
    updates = updates or (100 if quick else BURST)
    still_frames = 3 if quick else 8
    load_before = os.getloadavg()
    path = resolve(volume, workers, 256, progress=False)
    runs: dict[str, dict[str, Any]] = {str(size): {} for size in sizes}
    burst = None
    for mode, fps in MODES:
        options = ("--interactive-fps", str(fps))
        with (
            ServiceRun(path, workers, 1, options=options) as svc,
            Client(str(svc.address), timeout=120.0) as client,
        ):
            for size in sizes:
                still = _still_frame(client, size, still_frames)
                runs[str(size)][mode] = {
                    "interactive_fps": fps,
                    "still_frame_s": still["frame_s"],
                    "still_stages": still["stages"],
                    "drag": measure_drag(client, size, seconds, rate),
                }
            if mode == "interactive":
                burst = _burst(client, sizes[0], updates)
    return {
        # The file's name, not this machine's path to it.
        "volume": Path(volume).name if not volume.startswith("builtin:") else volume,
        "workers": workers,
        "sizes": list(sizes),
        "rate_hz": rate,
        "drag_s": seconds,
        "loadavg_before": list(load_before),
        "loadavg_after": list(os.getloadavg()),
        "runs": runs,
        "burst": burst,
    }


def headlines(results: dict) -> list[Headline]:
    heads: list[Headline] = []
    for i, size in enumerate(results["sizes"]):
        r = results["runs"][str(size)]
        on, off = r["interactive"], r["fixed"]
        d, b = on["drag"], off["drag"]
        still = on["still_frame_s"]["median"]
        barred = i == 0  # the first size carries the bars, the others are reported only
        where = f"P={results['workers']}, {Path(results['volume']).name} at {size}^2"
        fixed = "fixed quality (--interactive-fps 0)"

        def bar(text: str, ok: bool, barred: bool = barred) -> dict[str, Any]:
            return {"bar": text, "passed": ok} if barred else {}

        heads += [
            Headline(
                name=f"frames/s received during a {d['rate_hz']:g} Hz drag, {where}",
                value=d["fps"],
                unit="fps",
                baseline=fixed,
                baseline_value=b["fps"],
                note=f"{d['drafts']} of {d['frames_received']} frames were drafts",
                **bar(f">= {BAR_FPS:g} fps", d["fps"] >= BAR_FPS),
            ),
            *(
                Headline(
                    name=f"input-to-frame latency {q} during the drag, {where}",
                    value=d[f"{q}_s"] * 1e3,
                    unit="ms",
                    baseline=fixed,
                    baseline_value=b[f"{q}_s"] * 1e3,
                    **bar(f"<= {limit * 1e3:g} ms", d[f"{q}_s"] <= limit),
                )
                for q, limit in (("p50", BAR_P50_S), ("p95", BAR_P95_S))
            ),
            Headline(
                name=f"last input to the first full-quality still, {where}",
                value=d["first_still_s"] * 1e3,
                unit="ms",
                baseline=fixed,
                baseline_value=b["first_still_s"] * 1e3,
                note=f"one still frame: {still * 1e3:.0f} ms (same run)",
                **bar(
                    f"<= {BAR_STILL_X:g} x one still frame ({BAR_STILL_X * still * 1e3:.0f} ms)",
                    d["first_still_s"] <= BAR_STILL_X * still,
                ),
            ),
            Headline(
                name=f"last input to the end of refinement ({d['passes']} passes), {where}",
                value=d["refined_s"] * 1e3,
                unit="ms",
                baseline=fixed,
                baseline_value=b["refined_s"] * 1e3,
            ),
        ]
    burst = results.get("burst")
    if burst:
        heads.append(
            Headline(
                name=f"burst of {burst['updates']} style updates: frames rendered",
                value=burst["frames_rendered"],
                unit="frames",
                baseline="updates",
                baseline_value=burst["updates"],
                note=f"posted in {burst['send_s'] * 1e3:.0f} ms; last shown after "
                f"{burst['until_last_shown_s'] * 1e3:.0f} ms",
            )
        )
    return heads


def plot(results: dict, out_dir: Path) -> list[Path]:
    plt = pyplot()
    size = results["sizes"][0]
    runs = results["runs"][str(size)]
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for mode, colour in (("fixed", "tab:gray"), ("interactive", "tab:blue")):
        lat = [v * 1e3 for v in runs[mode]["drag"]["latency_s"]]
        ax.hist(lat, bins=30, color=colour, alpha=0.7, label=f"{mode} ({len(lat)} inputs)")
    for ms, style in ((BAR_P50_S * 1e3, "--"), (BAR_P95_S * 1e3, ":")):
        ax.axvline(ms, color="k", linestyle=style, label=f"bar {ms:g} ms")
    ax.set_xlabel("input-to-frame latency (ms)")
    ax.set_ylabel("inputs")
    ax.set_title(f"{results['rate_hz']:g} Hz drag, P={results['workers']}, {size}^2")
    ax.legend()
    fig.tight_layout()
    path = out_dir / "latency_orbit.png"
    save_figure(fig, path)
    return [path]
