"""Scaling: the whole service under mpiexec for P = 1, 2, 4, 8 workers.

For each P the volume (``builtin:phantom@512``) is prepared into P bricks
through the cache (:func:`cluster.volume.resolve`; the first time ~40 s per
P), the service is started with one llvmpipe thread per rank
(``LP_NUM_THREADS=1``: a rank stands for one node with one core), and a
client renders the same fixed orbit of N frames at 512^2 with one set (the
``depth-cue`` preset: two passes) and with two sets (``illustration``: four
passes, as in the paper). Per frame: the client's wall time (set_view +
frame) and the host's stage breakdown. Speed-up is against P = 1, beside
the core-limited ideal ``min(P, cores)``: with more ranks than cores the
ranks take turns on the cores, so more ranks cannot render faster than the
cores allow.

A reference row, P = 1 with llvmpipe threads on every core
(``LP_NUM_THREADS=cores``), shows what one rank gets from llvmpipe's own
threading, side by side.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from cluster.bench.report import Headline, pyplot, save_figure
from cluster.bench.served import ServiceRun, measure_orbit, orbit_views
from cluster.client import Client
from cluster.volume import resolve

VOLUME = "builtin:phantom@512"
IMAGE = 512
WORKERS = (1, 2, 4, 8)
STYLES = {"one_set": "preset:depth-cue", "two_sets": "preset:illustration"}
PASSES = {"one_set": 2, "two_sets": 4}
#: Bar: compositing + gather share of the frame at the largest P.
COMPOSITE_SHARE_BAR = 0.10
SPEEDUP_BARS = {2: 0.8, 8: 0.6}


def cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def measure_config(
    volume: str,
    workers: int,
    threads: int,
    frames: int,
    image: int,
    styles: dict[str, str] | None = None,
    brick: int = 256,
    warmup: int = 1,
) -> dict[str, Any]:
    """Prepare (cached), serve and orbit one configuration; results per style."""
    t0 = time.perf_counter()
    path = resolve(volume, workers, brick, progress=False)
    prep_s = time.perf_counter() - t0
    views = orbit_views(frames, image)
    out: dict[str, Any] = {"workers": workers, "threads": threads, "prep_or_cache_s": prep_s}
    t0 = time.perf_counter()
    with ServiceRun(path, workers, threads) as svc:
        out["start_s"] = time.perf_counter() - t0
        assert svc.address is not None
        with Client(svc.address, timeout=600.0) as client:
            for key, style in (styles or STYLES).items():
                out[key] = measure_orbit(client, views, style, warmup=warmup, cpu=svc.cpu_seconds)
    return out


def run(
    quick: bool = False,
    volume: str | None = None,
    workers: tuple[int, ...] | None = None,
    frames: int | None = None,
    image: int | None = None,
    reference: bool = True,
) -> dict:
    """Every P, one and two sets; quick = a 64^3 volume at 128^2, 3 frames."""
    volume = volume or ("builtin:phantom@64" if quick else VOLUME)
    workers = workers or ((1, 2, 4) if quick else WORKERS)
    frames = frames or (3 if quick else 8)
    image = image or (128 if quick else IMAGE)
    n_cores = cores()
    load_before = os.getloadavg()
    configs = []
    for p in workers:
        configs.append(measure_config(volume, p, 1, frames, image))
    ref = measure_config(volume, 1, n_cores, frames, image) if reference else None
    base = configs[0]
    for c in configs:
        for key in STYLES:
            if key in c and key in base:
                c[key]["speedup"] = c[key]["fps_median"] / base[key]["fps_median"]
                c[key]["ideal"] = min(c["workers"], n_cores) / min(base["workers"], n_cores)
    single = {}
    if base["workers"] == 1:
        single = {key: base[key]["stages"]["render"]["max"]["median"] for key in STYLES}
    return {
        "volume": volume,
        "image": image,
        "frames": frames,
        "workers": list(workers),
        "cores": n_cores,
        "styles": STYLES,
        "passes": PASSES,
        "loadavg_before": list(load_before),
        "loadavg_after": list(os.getloadavg()),
        "configs": configs,
        "reference_threads": ref,
        # For the projection suite: the whole volume rendered by one rank on one core.
        "single_node_render_s": single,
    }


def composite_share(style_result: dict[str, Any]) -> float:
    """Exposed compositing + gather as a share of the median frame time."""
    st = style_result["stages"]
    exposed = st.get("exposed_composite", {}).get("max", {}).get("median", 0.0)
    return exposed / style_result["frame_s"]["median"]


def _frame_note(r: dict[str, Any]) -> str:
    fs = r["frame_s"]
    note = f"frame {fs['median']:.2f} s (min {fs['min']:.2f}, max {fs['max']:.2f})"
    if "cpu_s_per_frame" in r:
        note += f"; job CPU {r['cpu_s_per_frame']:.2f} s/frame"
    if "loadavg_1min" in r:
        note += f"; load avg {r['loadavg_1min'][0]:.1f}"
    return note


def headlines(results: dict) -> list[Headline]:
    rows: list[Headline] = []
    n_cores = results["cores"]
    configs = results["configs"]
    big = configs[-1]
    for key in STYLES:
        label = f"{'one set' if key == 'one_set' else 'two sets'} ({PASSES[key]} passes)"
        for c in configs:
            r = c[key]
            p = c["workers"]
            rows.append(
                Headline(
                    name=f"fps, P={p}, {label}, {results['image']}^2",
                    value=r["fps_median"],
                    unit="fps",
                    note=_frame_note(r),
                )
            )
            if p == configs[0]["workers"]:
                continue
            bar = SPEEDUP_BARS.get(p)
            rows.append(
                Headline(
                    name=f"speed-up vs P=1, P={p}, {label}",
                    value=r["speedup"],
                    unit="x",
                    baseline="ideal min(P, cores)",
                    baseline_value=r["ideal"],
                    bar=f">= {bar} x ideal" if bar else "",
                    passed=(r["speedup"] >= bar * r["ideal"]) if bar else None,
                    note=f"{n_cores} cores, one llvmpipe thread per rank",
                )
            )
        share = composite_share(big[key])
        compose_max = big[key]["stages"].get("compose", {}).get("max", {}).get("median", 0.0)
        rows.append(
            Headline(
                name=f"compositing + gather share, P={big['workers']}, {label}",
                value=100 * share,
                unit="% of frame",
                baseline="compose max over ranks (incl. waiting)",
                baseline_value=100 * compose_max / big[key]["frame_s"]["median"],
                bar=f"<= {100 * COMPOSITE_SHARE_BAR:.0f} %",
                passed=share <= COMPOSITE_SHARE_BAR if big["workers"] >= 8 else None,
                note="host wait beyond the slowest render",
            )
        )
        ref = results.get("reference_threads")
        if ref and key in ref:
            rows.append(
                Headline(
                    name=f"fps, P=1 with {ref['threads']} llvmpipe threads, {label}",
                    value=ref[key]["fps_median"],
                    unit="fps",
                    baseline="P=1, 1 thread",
                    baseline_value=configs[0][key]["fps_median"],
                    note="llvmpipe's own threading, same machine, same run",
                )
            )
    return rows


STACK = [
    ("palette", "palette"),
    ("render", "render (slowest rank)"),
    ("exposed_composite", "compose + gather (exposed)"),
    ("host_convert", "host: over bg, 8 bit"),
    ("encode", "host: JPEG"),
]


def breakdown_rows(style_result: dict[str, Any]) -> list[tuple[str, float]]:
    """Median seconds per stacked stage; 'other' = frame time not in any stage."""
    st = style_result["stages"]
    rows = [(label, st.get(name, {}).get("max", {}).get("median", 0.0)) for name, label in STACK]
    other = style_result["frame_s"]["median"] - sum(v for _, v in rows)
    rows.append(("other (client, request, queueing)", max(0.0, other)))
    return rows


def plot(results: dict, out_dir: Path) -> list[Path]:
    plt = pyplot()
    paths = []
    configs = results["configs"]
    ps = [c["workers"] for c in configs]
    fig, axes = plt.subplots(1, len(STYLES), figsize=(11, 4.2), sharey=False)
    for ax, key in zip(np.atleast_1d(axes), STYLES, strict=False):
        bottoms = np.zeros(len(configs))
        for i, label in enumerate([label for label, _ in breakdown_rows(configs[0][key])]):
            vals = np.array([breakdown_rows(c[key])[i][1] for c in configs])
            ax.bar([str(p) for p in ps], vals, bottom=bottoms, label=label)
            bottoms += vals
        lo = [c[key]["frame_s"]["median"] - c[key]["frame_s"]["min"] for c in configs]
        hi = [c[key]["frame_s"]["max"] - c[key]["frame_s"]["median"] for c in configs]
        med = [c[key]["frame_s"]["median"] for c in configs]
        ax.errorbar([str(p) for p in ps], med, yerr=[lo, hi], fmt="none", color="k", capsize=4)
        ax.set_xlabel("workers P")
        ax.set_ylabel("seconds per frame (median, min-max)")
        ax.set_title(f"{key.replace('_', ' ')} ({PASSES[key]} passes)")
    np.atleast_1d(axes)[0].legend(fontsize=7)
    fig.suptitle(f"{results['volume']} at {results['image']}^2, {results['cores']} cores")
    fig.tight_layout()
    path = out_dir / "scaling_breakdown.png"
    save_figure(fig, path)
    paths.append(path)

    fig, ax = plt.subplots(figsize=(5.5, 4))
    for key in STYLES:
        ax.plot(ps, [c[key]["speedup"] for c in configs], marker="o", label=key.replace("_", " "))
    ax.plot(ps, [c["one_set"]["ideal"] for c in configs], "k--", label="ideal")
    ax.set_xlabel("workers P")
    ax.set_ylabel("speed-up vs P=1")
    ax.set_xscale("log", base=2)
    ax.legend()
    fig.tight_layout()
    path = out_dir / "scaling_speedup.png"
    save_figure(fig, path)
    paths.append(path)
    return paths
