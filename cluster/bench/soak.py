"""Soak: thousands of frames with a changing view and style; memory and fds stay flat.

``run()`` starts ``mpiexec -n P+1 npr-cluster serve`` (P = 2, the tiny
``builtin:phantom@24`` with 16^3 bricks, 48x48 frames) in its own process
group, then a client orbits the camera and changes the style every few frames
(sampling, silhouette width, tone, background), asking for one raw frame per
change. Every ``sample_every`` frames it records, for every rank, the
resident set size (``VmRSS``) and the number of open file descriptors
(``/proc/PID/fd``). Ranks are told apart by ``PMI_RANK`` in their environment.

Bars: after the warm-up (the first ``warmup`` frames: shader compilation,
allocator pools, caches) every rank's RSS grows by at most 10 %, and no rank
holds more file descriptors at the end than after the warm-up.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

from cluster.bench.report import Headline, pyplot, save_figure
from cluster.client import Client
from cluster.client.orbit import orbit_eye
from cluster.service.job import ServiceJob, descendants

VOLUME = "builtin:phantom@24"
BRICK = 16
WORKERS = 2
SIZE = (48, 48)
FRAMES = 2000
QUICK_FRAMES = 200
RSS_GROWTH_BAR = 0.10
START_TIMEOUT_S = 180.0
#: Hard limit on the whole run (2,000 frames take well under a minute).
DEADLINE_S = 1800.0


# -- processes ---------------------------------------------------------------------


def mpi_rank(pid: int) -> int | None:
    """The MPI rank of a process started by hydra (``PMI_RANK``), else None."""
    try:
        env = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    except OSError:
        return None
    for item in env:
        if item.startswith(b"PMI_RANK="):
            return int(item[9:])
    return None


def ranks_of(pid: int) -> dict[int, int]:
    """``{rank: pid}`` of the MPI ranks below ``pid`` (python processes only)."""
    out = {}
    for p in descendants(pid):
        try:
            exe = os.readlink(f"/proc/{p}/exe")
        except OSError:
            continue
        rank = mpi_rank(p)
        if rank is not None and "python" in Path(exe).name:
            out[rank] = p
    return out


def _status_bytes(pid: int, field: str) -> int:
    """A ``/proc/PID/status`` size (``VmRSS``, ``VmHWM``) in bytes; 0 when absent."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) * 1024
    return 0


def rss_bytes(pid: int) -> int:
    return _status_bytes(pid, "VmRSS")


def peak_rss(pid: int) -> int:
    """``VmHWM`` of a live process: its peak resident set so far, in bytes."""
    return _status_bytes(pid, "VmHWM")


def fd_count(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/fd"))


# -- the soak ----------------------------------------------------------------------


def _style_patch(i: int) -> dict[str, Any]:
    """A different, valid style change for step ``i`` (cycles through features)."""
    k = i % 4
    if k == 0:
        return {"sampling": 1.0 + 0.25 * ((i // 4) % 3)}
    if k == 1:
        return {"sets": [{"silhouette": {"width": 0.1 + 0.05 * ((i // 4) % 5)}}]}
    if k == 2:
        return {"background": [1.0, 1.0, 0.9 + 0.02 * ((i // 4) % 5)]}
    return {"sets": [{"specular": {"enabled": bool((i // 4) % 2)}}]}


def soak(frames: int, sample_every: int = 20, style_every: int = 5) -> dict[str, Any]:
    """Run the soak for ``frames`` frames; raw series per rank."""
    job = ServiceJob(VOLUME, WORKERS, "--brick", str(BRICK), deadline_s=DEADLINE_S)
    samples: list[dict[str, Any]] = []
    try:
        address = job.wait_ready(START_TIMEOUT_S)
        ranks = ranks_of(job.proc.pid)
        if len(ranks) != WORKERS + 1:
            raise RuntimeError(f"found ranks {sorted(ranks)}, expected 0..{WORKERS}")
        t0 = time.perf_counter()
        with Client(address, timeout=60) as client:
            base = client.set_view({"eye": [0.0, 0.6, 3.0], "size": list(SIZE)})["view"]
            for i in range(frames):
                client.patch_view({"eye": orbit_eye(base, 2 * math.pi * i / 180)})
                if i % style_every == 0:
                    client.patch_style(_style_patch(i // style_every))
                _, header = client.frame("raw")
                if i % sample_every == 0 or i == frames - 1:
                    samples.append(
                        {
                            "frame": i + 1,
                            "seconds": time.perf_counter() - t0,
                            "rss": {r: rss_bytes(p) for r, p in ranks.items()},
                            "fds": {r: fd_count(p) for r, p in ranks.items()},
                        }
                    )
            stats = client.stats()
        elapsed = time.perf_counter() - t0
    finally:
        rc = job.stop()
    return {
        "frames": frames,
        "workers": WORKERS,
        "size": list(SIZE),
        "volume": VOLUME,
        "brick": BRICK,
        "seconds": elapsed,
        "fps": frames / elapsed if elapsed > 0 else 0.0,
        "rendered": stats["frames"],
        "samples": samples,
        "exit_status": rc,
    }


def summarise(results: dict[str, Any], warmup: int) -> dict[str, Any]:
    """Per rank: RSS and fds after the warm-up and at the end, growth, pass/fail."""
    samples = results["samples"]
    after = next((s for s in samples if s["frame"] > warmup), samples[0])
    last = samples[-1]
    ranks = sorted(int(r) for r in last["rss"])
    per_rank = {}
    for r in ranks:
        key = r if r in last["rss"] else str(r)
        rss0, rss1 = after["rss"][key], last["rss"][key]
        fd0, fd1 = after["fds"][key], last["fds"][key]
        per_rank[r] = {
            "rss_after_warmup": rss0,
            "rss_end": rss1,
            "rss_peak": max(s["rss"][key] for s in samples if s["frame"] >= after["frame"]),
            "rss_growth": (rss1 - rss0) / rss0 if rss0 else 0.0,
            "fds_after_warmup": fd0,
            "fds_end": fd1,
        }
    ok = all(
        v["rss_growth"] <= RSS_GROWTH_BAR and v["fds_end"] <= v["fds_after_warmup"]
        for v in per_rank.values()
    )
    return {"warmup_frames": warmup, "per_rank": per_rank, "passed": ok}


def run(quick: bool = False) -> dict[str, Any]:
    """The soak: 2,000 frames (``quick``: 200) at P = 2."""
    frames = QUICK_FRAMES if quick else FRAMES
    results = soak(frames)
    results["summary"] = summarise(results, warmup=max(50, frames // 10))
    return results


def headlines(results: dict[str, Any]) -> list:
    """RSS growth per rank and fd change, against the 10 % / no-leak bars."""
    rows = []
    for rank, v in sorted(results["summary"]["per_rank"].items(), key=lambda kv: int(kv[0])):
        who = "host" if int(rank) == 0 else f"worker {rank}"
        rows.append(
            Headline(
                name=f"soak RSS growth after warm-up, {who} ({results['frames']} frames, P=2)",
                value=round(100 * v["rss_growth"], 2),
                unit="%",
                baseline="RSS after warm-up (MB)",
                baseline_value=round(v["rss_after_warmup"] / 1e6, 1),
                bar=f"<= {100 * RSS_GROWTH_BAR:.0f} %",
                passed=v["rss_growth"] <= RSS_GROWTH_BAR,
            )
        )
        rows.append(
            Headline(
                name=f"soak open fds at the end, {who}",
                value=v["fds_end"],
                unit="fds",
                baseline="after warm-up",
                baseline_value=v["fds_after_warmup"],
                bar="no growth",
                passed=v["fds_end"] <= v["fds_after_warmup"],
            )
        )
    rows.append(
        Headline(
            name="soak frame rate (raw 48x48, view + style changes)",
            value=round(results["fps"], 1),
            unit="fps",
        )
    )
    return rows


def plot(results: dict[str, Any], out_dir: Path) -> list[Path]:
    """RSS over frames, one line per rank (and fds on a second axis panel)."""
    plt = pyplot()
    samples = results["samples"]
    xs = [s["frame"] for s in samples]
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for rank in sorted(samples[0]["rss"], key=int):
        label = "host (rank 0)" if int(rank) == 0 else f"worker rank {rank}"
        ax.plot(xs, [s["rss"][rank] / 1e6 for s in samples], label=label)
        bx.plot(xs, [s["fds"][rank] for s in samples], label=label)
    warm = results["summary"]["warmup_frames"]
    for a in (ax, bx):
        a.axvline(warm, color="gray", linestyle=":", linewidth=1)
        a.grid(alpha=0.3)
    ax.set_ylabel("RSS (MB)")
    bx.set_ylabel("open fds")
    bx.set_xlabel("frames")
    ax.legend()
    ax.set_title(f"soak: {results['frames']} frames, P={results['workers']}")
    fig.tight_layout()
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "soak.png"
    save_figure(fig, path, dpi=100)
    return [path]
