"""Scale: full resolution on CPU nodes, native bricks against the fixed 256^3.

One run, each configuration a service of its own (``scale_parts.served``),
taking turns so the shared machine's noise falls on all alike:

- **Frames**: the same ``builtin:phantom@512`` prepared at 256^3 bricks and
  at native bricks (``--brick native``: 512^3 plus ghosts on one worker,
  two 256 x 512 x 512 halves on two), P = 1 and P = 2: the time of one
  still pass at 512^2, median over an orbit (``served.measure_orbit``).
- **Drag** (P = 2, both brick sizes): the 30 Hz drag of
  :mod:`cluster.bench.latency` at 512^2: frames received per second and the
  input-to-frame latency.
- **1024^3**: a uint16 volume generated and written chunked to HDF5
  (``prep_ooc.write_volume``, never held whole), prepared by
  ``mpiexec -n 2 prep --workers 8 --brick native``, served on 8 workers
  (oversubscribed: 9 ranks on this machine's cores): its frame time.
- **Memory**: every worker's peak RSS against the bytes its bricks take in
  a worker (7 a texel), beside the fixed footprint (a worker of a 32^3
  volume at the same image size).
- **Prep footprint**: ``mpiexec -n 2 prep builtin:phantom@64``: the largest
  rank's peak RSS.

``run(quick=True)``: a 32^3 phantom at 16^3 and native bricks, 64^2 frames,
1 s drags, a 48^3 volume on 2 workers, a 32^3 prep footprint.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

from cluster.bench import prep_ooc
from cluster.bench.report import Headline, pyplot, save_figure
from cluster.bench.scale_parts import describe, prep_footprint, prep_native, read_meta, served
from cluster.volume import resolve
from cluster.volume.bricksize import DEFAULT_MEMORY, brick_size, requested

FULL: dict[str, Any] = {
    "volume": "builtin:phantom@512",
    "fixed_brick": 256,
    "image": 512,
    "frames": 8,
    "drag_s": 10.0,
    "big_n": 1024,
    "big_workers": 8,
    "big_frames": 3,
    "footprint_n": 64,
    "ps": (1, 2),
    "warmup": True,
}
QUICK: dict[str, Any] = {
    "volume": "builtin:phantom@32",
    "fixed_brick": 16,
    "image": 64,
    "frames": 2,
    "drag_s": 1.0,
    "big_n": 48,
    "big_workers": 2,
    "big_frames": 1,
    "footprint_n": 32,
    "ps": (2,),
    "warmup": False,
}
#: The volume whose worker stands for the fixed footprint (its brick is a few KB).
SMALL_VOLUME, SMALL_BRICK = "builtin:phantom@32", 16
#: Bars (issue 21), stated for the full run.
BAR_NATIVE_X = 1.5
BAR_FPS, BAR_P50_S = 12.0, 0.150
BAR_RSS_X = 1.3
BAR_PREP_MB = 200.0


def _native() -> Any:
    return requested(brick_size("native", DEFAULT_MEMORY))


def run(quick: bool = False) -> dict:
    c = QUICK if quick else FULL
    load_before = os.getloadavg()
    t_start = time.perf_counter()
    image, frames = c["image"], c["frames"]
    fixed_path = resolve(SMALL_VOLUME, 1, SMALL_BRICK, progress=False)
    small = served(fixed_path, 1, image, max(1, frames // 4))
    if c["warmup"]:  # the first may have compiled the kernels (the compiler's memory)
        small = served(fixed_path, 1, image, max(1, frames // 4))
    configs: list[dict[str, Any]] = []
    for workers in c["ps"]:  # 256^3 then native at each P, in turn
        for label, spec in ((str(c["fixed_brick"]), c["fixed_brick"]), ("native", _native())):
            t = time.perf_counter()
            path = resolve(c["volume"], workers, spec, progress=False)
            prep_s = time.perf_counter() - t
            drag_s = c["drag_s"] if workers == 2 else None
            meta = read_meta(path)
            result = served(path, workers, image, frames, drag_s, meta=meta)
            configs.append(
                {"brick": label, "prep_s": prep_s, **describe(path, meta), **result, "P": workers}
            )
    with tempfile.TemporaryDirectory(prefix="npr-bench-scale-") as tmp:
        d = Path(tmp)
        n, workers = c["big_n"], c["big_workers"]
        t = time.perf_counter()
        input_bytes = prep_ooc.write_volume(d / "big.h5", n)
        big: dict[str, Any] = {"size": n, "input_bytes": input_bytes}
        big["write_s"] = time.perf_counter() - t
        big["prep"] = prep_native(d / "big.h5", d / "big-native.h5", workers, 7200.0)
        (d / "big.h5").unlink()
        meta = read_meta(d / "big-native.h5")
        big.update(describe(d / "big-native.h5", meta))
        big.update(served(d / "big-native.h5", workers, image, c["big_frames"], meta=meta))
        footprint = prep_footprint(c["footprint_n"], 2, d)
    return {
        "volume": c["volume"],
        "image": image,
        "frames": frames,
        "rate_hz": 30.0,
        "quick": quick,
        "loadavg_before": list(load_before),
        "loadavg_after": list(os.getloadavg()),
        "elapsed_s": time.perf_counter() - t_start,
        "fixed_footprint": small,
        "configs": configs,
        "big": big,
        "prep_footprint": footprint,
    }


def _config(results: dict, brick: str, workers: int) -> dict:
    return next(x for x in results["configs"] if x["brick"] == brick and x["P"] == workers)


def fixed_bytes(results: dict) -> int:
    """A worker's footprint besides its bricks: the small volume's worker."""
    return max(results["fixed_footprint"]["worker_peak_rss_bytes"])


def rss_excess(entry: dict, fixed: int) -> float:
    """The worst worker's (peak RSS - fixed footprint) / its bricks' bytes."""
    pairs = zip(entry["worker_peak_rss_bytes"], entry["worker_brick_bytes"], strict=True)
    return max((rss - fixed) / brick for rss, brick in pairs)


def headlines(results: dict) -> list[Headline]:
    full = not results.get("quick")
    scope = "" if full else "; the bars are stated for the full run (512^3, 1024^3 on 8)"
    fixed = results["configs"][0]["brick"]
    image, vol = results["image"], results["volume"]
    heads = []
    for workers in sorted({x["P"] for x in results["configs"]}):
        base, native = _config(results, fixed, workers), _config(results, "native", workers)
        ratio = native["frame_s"]["median"] / base["frame_s"]["median"]
        heads.append(
            Headline(
                name=f"frame time at {image}^2, {vol} at native / {fixed}^3 bricks, P={workers}",
                value=ratio,
                unit="x",
                baseline=f"{fixed}^3 frame ms",
                baseline_value=base["frame_s"]["median"] * 1e3,
                bar=f"<= {BAR_NATIVE_X:g} x",
                passed=ratio <= BAR_NATIVE_X,
                note=f"native {native['frame_s']['median'] * 1e3:.0f} ms" + scope,
            )
        )
    base, native = _config(results, fixed, 2)["drag"], _config(results, "native", 2)["drag"]
    where = f"{results['rate_hz']:g} Hz drag at {image}^2, native bricks of {vol}, P=2"
    heads += [
        Headline(
            name=f"frames/s received during a {where}",
            value=native["fps"],
            unit="fps",
            baseline=f"{fixed}^3 bricks",
            baseline_value=base["fps"],
            bar=f">= {BAR_FPS:g} fps",
            passed=native["fps"] >= BAR_FPS,
            note=f"{native['drafts']} of {native['frames_received']} frames were drafts" + scope,
        ),
        Headline(
            name=f"input-to-frame latency p50 during a {where}",
            value=native["p50_s"] * 1e3,
            unit="ms",
            baseline=f"{fixed}^3 bricks",
            baseline_value=base["p50_s"] * 1e3,
            bar=f"<= {BAR_P50_S * 1e3:g} ms",
            passed=native["p50_s"] <= BAR_P50_S,
            note=f"p95 {native['p95_s'] * 1e3:.0f} ms" + scope,
        ),
    ]
    big, fixed_rss = results["big"], fixed_bytes(results)
    n, workers = big["size"], big["workers"]
    excess = rss_excess(big, fixed_rss)
    heads += [
        Headline(
            name=f"{n}^3 uint16 at native bricks on {workers} workers (oversubscribed): "
            f"frame time at {image}^2",
            value=big["frame_s"]["median"] * 1e3,
            unit="ms",
            baseline="prep s (mpiexec -n 2)",
            baseline_value=big["prep"]["wall_s"],
            bar="serves frames",
            passed=big["frame_s"]["n"] > 0,
            note=f"largest brick {' x '.join(map(str, big['largest_brick_xyz']))} texels" + scope,
        ),
        Headline(
            name=f"{n}^3 on {workers} workers: worst worker's (peak RSS - fixed footprint) "
            "/ its brick's bytes",
            value=excess,
            unit="x",
            baseline="brick MB",
            baseline_value=max(big["worker_brick_bytes"]) / 1e6,
            bar=f"<= {BAR_RSS_X:g} x",
            passed=excess <= BAR_RSS_X,
            note=f"fixed footprint {fixed_rss / 1e6:.0f} MB (a 32^3 volume's worker)" + scope,
        ),
    ]
    fp = results["prep_footprint"]
    mb = max(fp["rank_peak_rss_bytes"]) / 1e6
    heads.append(
        Headline(
            name=f"prep footprint per rank, mpiexec -n 2 prep builtin:phantom@{fp['size']}",
            value=mb,
            unit="MB",
            baseline="ranks",
            baseline_value=fp["ranks"],
            bar=f"<= {BAR_PREP_MB:g} MB",
            passed=mb <= BAR_PREP_MB,
            note=f"default --brick, {fp['workers']} bricks; VmHWM of each rank"
            + ("" if fp["size"] == 64 else "; the bar is stated for 64^3"),
        )
    )
    return heads


def plot(results: dict, out_dir: Path) -> list[Path]:
    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    entries = [*results["configs"], {**results["big"], "brick": "native", "P": None}]
    labels, times = [], []
    for e in entries:
        vol = results["volume"].split("@")[-1] if e["P"] is not None else e["size"]
        labels.append(f"{vol}^3, {e['brick']}, P={e['P'] or e['workers']}")
        times.append(e["frame_s"]["median"] * 1e3)
    left.barh(labels, times, color="tab:blue")
    left.set_xlabel(f"still pass at {results['image']}^2 (ms, median)")
    left.invert_yaxis()
    fixed = fixed_bytes(results) / 1e6
    for e, label in zip(entries, labels, strict=True):
        brick = [b / 1e6 for b in e["worker_brick_bytes"]]
        rss = [r / 1e6 for r in e["worker_peak_rss_bytes"]]
        right.scatter(brick, rss, label=label, s=18)
    top = max(max(e["worker_brick_bytes"]) for e in entries) / 1e6
    right.plot([0, top], [fixed, fixed + BAR_RSS_X * top], "k--", label="bar: 1.3 x brick + fixed")
    right.plot([0, top], [fixed, fixed + top], "k:", label="brick + fixed")
    right.set_xlabel("worker's brick bytes (MB, 7 a texel)")
    right.set_ylabel("worker's peak RSS (MB)")
    right.legend(fontsize=7)
    fig.tight_layout()
    path = out_dir / "scale.png"
    save_figure(fig, path)
    return [path]
