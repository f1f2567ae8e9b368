"""Latency: input-to-frame while orbiting, and a burst of 1,000 style updates.

One service (P = 2 workers, ``builtin:phantom@256`` at 256^2 by default, so
that a frame takes a fraction of a second on llvmpipe and many inputs fit in
the run), one Python client subscribed to pushed frames.

- **Orbiting**: the client sends a ``set_view`` patch (the next eye on a
  circle) every ``1 / rate`` seconds, as a dragging mouse does, without
  waiting for frames. This client is the only writer, so the state version
  after its i-th update is ``v0 + i``; the latency of update i is the
  arrival time of the first pushed frame with ``version >= v0 + i`` minus
  the time it was sent. That includes the wait for a frame already being
  rendered (coalescing), so it lies between one and two frame times.
- **Burst**: 1,000 ``set_style`` merge patches (a silhouette width sweep)
  are posted back to back; reported: how many frames the service rendered
  meanwhile (its ``frames`` counter), and the time from the last update sent
  until a frame showing it (``version == v0 + 1000``) arrives.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from cluster.bench.report import Headline, percentile, pyplot, save_figure, spread

VOLUME = "builtin:phantom@256"
IMAGE = 256
WORKERS = 2
BURST = 1000


def _orbit_latency(client: Any, image: int, seconds: float, rate: float) -> dict[str, Any]:
    from cluster.client import ClientTimeout
    from cluster.client.orbit import orbit_eye
    from cluster.host import protocol as P

    base = client.set_view({"eye": [0, 0.6, 2.9], "size": [image, image]})
    v0 = base["version"]
    start_view = base["view"]
    client.subscribe("jpeg")
    client.next_frame()  # the current state, before any input
    sent: list[float] = []
    arrivals: list[tuple[float, int]] = []
    step = 1.0 / rate
    t_end = time.perf_counter() + seconds
    next_send = time.perf_counter()
    saved_timeout = client.timeout
    try:
        while True:
            now = time.perf_counter()
            if now >= t_end:
                break
            if now >= next_send:
                eye = orbit_eye(start_view, 2 * math.pi * (len(sent) + 1) / 90)
                client.post(P.SET_VIEW, view={"eye": eye}, patch=True)
                sent.append(time.perf_counter())
                next_send += step
                continue
            client.timeout = max(1e-3, min(next_send, t_end) - now)
            try:
                _, header = client.next_frame()
            except ClientTimeout:
                continue
            arrivals.append((time.perf_counter(), int(header["version"])))
        # Drain until the last input shows.
        client.timeout = saved_timeout
        while not arrivals or arrivals[-1][1] < v0 + len(sent):
            _, header = client.next_frame()
            arrivals.append((time.perf_counter(), int(header["version"])))
    finally:
        client.timeout = saved_timeout
        client.unsubscribe()
    latencies = []
    j = 0
    for i, t_sent in enumerate(sent, start=1):
        while arrivals[j][1] < v0 + i:
            j += 1
        latencies.append(arrivals[j][0] - t_sent)
    return {
        "inputs": len(sent),
        "rate_hz": rate,
        "frames_received": len(arrivals),
        "latency_s": latencies,
        "p50_s": percentile(latencies, 50),
        "p95_s": percentile(latencies, 95),
        "latency": spread(latencies),
        "frame_intervals_s": [b[0] - a[0] for a, b in zip(arrivals, arrivals[1:], strict=False)],
    }


def _burst(client: Any, image: int, updates: int) -> dict[str, Any]:
    from cluster.host import protocol as P

    client.set_view({"eye": [1.2, 0.8, 2.6], "size": [image, image]})
    client.set_style("preset:depth-cue")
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
    image: int | None = None,
    seconds: float | None = None,
    rate: float = 30.0,
    updates: int = BURST,
) -> dict:
    """Orbit latency p50/p95 and the burst; quick = a 32^3 volume at 64^2, 3 s."""
    import os

    from cluster.bench.served import ServiceRun, measure_orbit, orbit_views
    from cluster.client import Client
    from cluster.volume import resolve

    volume = volume or ("builtin:phantom@32" if quick else VOLUME)
    image = image or (64 if quick else IMAGE)
    seconds = seconds or (3.0 if quick else 20.0)
    load_before = os.getloadavg()
    path = resolve(volume, workers, 256, progress=False)
    with ServiceRun(path, workers, 1) as svc, Client(str(svc.address), timeout=120.0) as client:
        # The frame time of this configuration, measured as in scaling: the baseline.
        views = orbit_views(4 if quick else 8, image)
        frame = measure_orbit(client, views, "preset:depth-cue")
        orbit = _orbit_latency(client, image, seconds, rate)
        burst = _burst(client, image, updates)
    return {
        "volume": volume,
        "image": image,
        "workers": workers,
        "loadavg_before": list(load_before),
        "loadavg_after": list(os.getloadavg()),
        "frame_s": frame["frame_s"],
        "frame_stages": frame["stages"],
        "orbit": orbit,
        "burst": burst,
    }


def headlines(results: dict) -> list[Headline]:
    frame = results["frame_s"]["median"]
    o, b = results["orbit"], results["burst"]
    where = f"P={results['workers']}, {results['volume']} at {results['image']}^2"
    return [
        Headline(
            name=f"input-to-frame latency p50 while orbiting, {where}",
            value=o["p50_s"] * 1e3,
            unit="ms",
            baseline="frame time",
            baseline_value=frame * 1e3,
            note=f"{o['inputs']} inputs at {o['rate_hz']:g} Hz; between 1 and 2 frame times "
            "expected",
        ),
        Headline(
            name=f"input-to-frame latency p95 while orbiting, {where}",
            value=o["p95_s"] * 1e3,
            unit="ms",
            baseline="2 x frame time",
            baseline_value=2 * frame * 1e3,
        ),
        Headline(
            name=f"burst of {b['updates']} style updates: frames rendered",
            value=b["frames_rendered"],
            unit="frames",
            baseline="updates",
            baseline_value=b["updates"],
            note=f"posted in {b['send_s'] * 1e3:.0f} ms; coalesced",
        ),
        Headline(
            name=f"burst of {b['updates']} style updates: last update shown after",
            value=b["until_last_shown_s"] * 1e3,
            unit="ms",
            baseline="2 x frame time",
            baseline_value=2 * frame * 1e3,
        ),
    ]


def plot(results: dict, out_dir: Path) -> list[Path]:
    plt = pyplot()

    lat = [v * 1e3 for v in results["orbit"]["latency_s"]]
    frame = results["frame_s"]["median"] * 1e3
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(lat, bins=30, color="tab:blue", alpha=0.8)
    for mult, style in ((1, "--"), (2, ":")):
        ax.axvline(mult * frame, color="k", linestyle=style, label=f"{mult} x frame time")
    ax.set_xlabel("input-to-frame latency (ms)")
    ax.set_ylabel("inputs")
    ax.set_title(f"Orbit latency, P={results['workers']}, {results['image']}^2")
    ax.legend()
    fig.tight_layout()
    path = out_dir / "latency_orbit.png"
    save_figure(fig, path)
    return [path]
