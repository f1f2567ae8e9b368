"""The served parts of the ``series`` suite: one service per prefetch depth, measured by a client.

Each run is ``serve SERIES --prefetch N`` under mpiexec (P = 2, the CPU
backend, ``fair_threads`` per worker), one Python client subscribed as the
web page is (stills at JPEG 90, drafts at JPEG 50):

- **Held**: playback paused, a stream of tiny eye patches (a turn of a
  thousandth of a radian back and forth, ``held_rate`` a second) keeps the
  host rendering drafts of the one step it holds, as it does while playing;
  frames per second received.
- **Playback**: seek to the first step, wait for its refined still, ``play``
  (mode steps, no loop, ``rate`` steps/s: more than the service delivers)
  and read frames until the last step shows. Steps per second = steps
  advanced over the time from ``play`` to the first frame of the last step;
  the steps the frames show, in arrival order, name any step out of order or
  missing; each frame's slowest-rank stage times (``step_swap``: the new
  step's voxels into the renderer); the ``stats`` playback map after it.
- **Style edits**: playback looping, ``edits`` ``set_style`` patches (a
  silhouette width each), each after a different pause; the latency of an
  edit is the arrival of the first frame whose state version is the edit's
  reply's version or later, minus the time the edit was sent.
- **Peak RSS**: ``VmHWM`` of each worker rank at the end of the run.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from cluster.bench.report import spread
from cluster.bench.served import ServiceRun
from cluster.bench.soak import peak_rss, ranks_of
from cluster.client import Client, ClientTimeout
from cluster.client.orbit import orbit_eye
from cluster.protocol import messages as P
from cluster.summary import percentile

PLAY = "play"
STILL_QUALITY, DRAFT_QUALITY = 90, 50
START_TIMEOUT_S = 600.0
#: The stages of each played frame kept (seconds, the slowest rank's).
STAGES = ("step_swap", "palette", "render", "compose", "host_gather", "total")
#: A turn small enough to leave every frame's work as it was.
JITTER_RAD = 1e-3


def held(client: Client, seconds: float, rate: float) -> dict[str, Any]:
    """Drafts of the held step while eye patches arrive at ``rate``; frames/s received."""
    view = client.hello()["view"]
    arrivals: list[tuple[float, str]] = []
    sent = 0
    saved = client.timeout
    t0 = time.perf_counter()
    next_send, t_end = t0, t0 + seconds
    try:
        while (now := time.perf_counter()) < t_end:
            if now >= next_send:
                turn = JITTER_RAD if sent % 2 == 0 else 0.0
                client.post(P.SET_VIEW, view={"eye": orbit_eye(view, turn)}, patch=True)
                sent += 1
                next_send += 1.0 / rate
                continue
            client.timeout = max(1e-3, min(next_send, t_end) - now)
            try:
                frame = client.next_stream_frame()
            except ClientTimeout:
                continue
            arrivals.append((time.perf_counter(), frame.quality.label()))
    finally:
        client.timeout = saved
    labels: dict[str, int] = {}
    for _, label in arrivals:
        labels[label] = labels.get(label, 0) + 1
    return {
        "seconds": seconds,
        "rate_hz": rate,
        "inputs": sent,
        "frames": len(arrivals),
        "frames_per_s": len(arrivals) / seconds,
        "labels": labels,
    }


def order_of(shown: list[int], first: int, last: int) -> dict[str, Any]:
    """Steps out of order (a step below one shown before it) and steps never shown."""
    out_of_order, top = [], -1
    for step in shown:
        if step < top:
            out_of_order.append(step)
        top = max(top, step)
    missing = sorted(set(range(first, last + 1)) - set(shown))
    return {
        "out_of_order": out_of_order,
        "missing": missing,
        "in_order": not (out_of_order or missing),
    }


def playback(client: Client, steps: int, rate: float) -> dict[str, Any]:
    """Play steps 0..steps-1 once from a still of step 0; rate, order, the stats map."""
    first, last = 0, steps - 1
    reply = client.patch_view({"time": first})
    client.wait_still(reply["version"], final=True)  # no pass of it left to render
    shown = [first]
    frames: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    ok = client.request(
        PLAY, playing=True, rate=rate, mode="steps", loop=False, steps=[first, last]
    )
    while True:
        frame = client.next_stream_frame()
        step = int(frame.header["step"])
        arrived = time.perf_counter() - t0
        stages = {k: v["max"] for k, v in frame.header.get("stats", {}).items() if k in STAGES}
        frames.append(
            {"t": arrived, "step": step, "quality": frame.quality.label(), "stages": stages}
        )
        shown.append(step)
        if step >= last:
            break
    elapsed = frames[-1]["t"]
    distinct = list(dict.fromkeys(shown))
    stats = client.stats()
    return {
        "steps": steps,
        "rate_asked": rate,
        "play_reply": ok.get("playback") if isinstance(ok, dict) else None,
        "frames": frames,
        "shown": distinct,
        **order_of(shown, first, last),
        "elapsed_s": elapsed,
        "steps_per_s": (last - first) / elapsed if elapsed > 0 else 0.0,
        "stats_playback": stats.get("playback"),
    }


def style_edits(client: Client, steps: int, rate: float, edits: int) -> dict[str, Any]:
    """``set_style`` patches while the series loops; edit-to-frame latencies."""
    client.request(PLAY, playing=True, rate=rate, mode="steps", loop=True, steps=[0, steps - 1])
    latencies, between, steps_at = [], [], []
    for i in range(edits):
        pause = time.perf_counter() + 0.04 * (i % 5)  # edits at different phases of a step
        while time.perf_counter() < pause:
            client.next_stream_frame()
        t0 = time.perf_counter()
        reply = client.patch_style({"sets": [{"silhouette": {"width": 0.1 + 0.02 * (i % 10)}}]})
        version, frames = int(reply["version"]), 0
        while True:
            frame = client.next_stream_frame()
            frames += 1
            if int(frame.header["version"]) >= version:
                latencies.append(time.perf_counter() - t0)
                steps_at.append(int(frame.header["step"]))
                break
        between.append(frames - 1)
    stats = client.stats()
    client.request(PLAY, playing=False)
    return {
        "edits": edits,
        "latency_s": latencies,
        "latency": spread(latencies),
        "p50_s": percentile(latencies, 50),
        "p95_s": percentile(latencies, 95),
        "older_frames_before": between,
        "steps": steps_at,
        "stats_playback": stats.get("playback"),
    }


def served(
    path: Path,
    workers: int,
    threads: int,
    prefetch: int,
    view: dict[str, Any],
    style: str,
    steps: int,
    rate: float,
    held_rate: float,
    held_s: float,
    edits: int,
) -> dict[str, Any]:
    """One service at ``--prefetch prefetch``: held, playback, style edits, worker peaks."""
    options = ("--backend", "cpu", "--prefetch", str(prefetch), "--style", style)
    t0 = time.perf_counter()
    with ServiceRun(path, workers, threads, options=options) as svc:
        started = time.perf_counter() - t0
        with Client(str(svc.address), timeout=120.0) as client:
            client.wait_ready(START_TIMEOUT_S)
            reply = client.set_view(view)
            client.subscribe(
                "jpeg", STILL_QUALITY, draft_encoding="jpeg", draft_quality=DRAFT_QUALITY
            )
            client.wait_still(reply["version"], final=True)
            out: dict[str, Any] = {"prefetch": prefetch, "start_s": started}
            out["held"] = held(client, held_s, held_rate)
            out["playback"] = playback(client, steps, rate)
            out["edits"] = style_edits(client, steps, rate, edits)
            ranks = ranks_of(svc.proc.pid)
            out["worker_peak_rss_bytes"] = [peak_rss(ranks[r]) for r in range(1, workers + 1)]
            out["host_peak_rss_bytes"] = peak_rss(ranks[0])
            out["stats"] = {k: v for k, v in client.stats().items() if k != "frames_log"}
            client.unsubscribe()
    return out
