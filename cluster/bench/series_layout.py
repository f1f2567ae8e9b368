"""Prepared time series: how well shared tables hold, and which brick layout to store.

``python -m cluster.bench.series_layout [--size N] [--steps T] [--workers P] [--brick B]``
prints two tables (the numbers of docs/format.md, "Prepared time series"):

- per step of ``builtin:series@N:T``: the quantisation MSE with the series'
  shared Lloyd-Max table against the step's own table, and the share of
  |grad| samples above the shared magnitude scale (clipped to byte 255)
  against the 0.1 % a step's own scale clips by design;
- per layout candidate (h5py's built-in filters: none, lzf, gzip level 1,
  and hdf5plugin's Blosc with LZ4; one step per chunk, whole bricks or
  32-row chunks): bytes per step on disk and
  the time to read and decode one step of one brick (best of several reads).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from cluster.volume.kdtree import World
from cluster.volume.quantize import mse
from cluster.volume.series import VolumeSeries
from cluster.volume.series_file import BLOSC_LZ4, Layout, open_prepared_series
from cluster.volume.series_prep import prepare_series, sample_steps, series_stats
from cluster.volume.seriesreaders import open_series
from cluster.volume.stream import count_pass, finish_stats, slab_ranges

CANDIDATES = {
    "none, whole brick": Layout(None, 1 << 30),
    "lzf, whole brick": Layout("lzf", 1 << 30),
    "lzf, 32 rows": Layout("lzf", 32),
    "gzip 1, whole brick": Layout("gzip", 1 << 30, 1),
    "gzip 1, 32 rows": Layout("gzip", 32, 1),
    "blosc lz4 5, 32 rows": Layout(BLOSC_LZ4, 32, 5),
}


def shared_tables(series: VolumeSeries) -> list[dict[str, float]]:
    """Per step: MSE with the shared table and with its own; clipped magnitudes."""
    sample = sample_steps(series.steps)
    _, shared, shared_scale = series_stats(series, sample)
    world = World(series.shape_zyx, series.spacing_zyx)
    slabs = slab_ranges(series.shape_zyx)
    base = float(np.iinfo(series.dtype).min)
    rows = []
    for t in range(series.steps):
        step = series.step(t)
        part = count_pass(step, slabs, world, None, lambda: None)
        assert part.counts is not None
        centres = base + np.arange(len(part.counts), dtype=np.float64)
        mags = np.concatenate(part.mags)
        _, own, own_scale = finish_stats(step, world, part)
        rows.append(
            {
                "step": t,
                "sampled": float(t in sample),
                "mse_own": own["mse_lloyd_max"],
                "mse_shared": mse(part.counts, centres, shared["levels"], shared["thresholds"]),
                "clipped_shared": float(np.mean(mags > shared_scale)),
                "scale_ratio": own_scale / shared_scale,
            }
        )
    return rows


def brick_bytes(path: Path) -> int:
    """Bytes the bricks' per-step datasets take in the file (their chunks, compressed)."""
    import h5py

    with h5py.File(path, "r") as fh:
        return sum(
            int(ds.id.get_storage_size()) for g in fh["bricks"].values() for ds in g.values()
        )


def layouts(
    source: str, workers: int, brick: int, folder: Path, rounds: int = 30
) -> list[dict[str, float | str]]:
    """Bytes per step and read + decode time of one step's brick, per candidate.

    The candidates take turns, one read each per round (the machine's noise falls
    on all alike); each read is of a brick and step not read just before.
    """
    series = open_series(source)
    assert series is not None
    steps = series.steps
    paths = {}
    for i, (name, layout) in enumerate(CANDIDATES.items()):
        paths[name] = folder / f"{i}.h5"
        prepare_series(series, paths[name], workers, brick, progress=False, layout=layout)
    opened = {name: open_prepared_series(p) for name, p in paths.items()}
    times: dict[str, list[float]] = {name: [] for name in paths}
    try:
        for r in range(rounds):
            t, k = (r * 7 + 1) % steps, r % workers
            for name, ps in opened.items():
                t0 = time.perf_counter()
                ps.brick(k, t)
                times[name].append(time.perf_counter() - t0)
    finally:
        for ps in opened.values():
            ps.close()
    return [
        {
            "layout": name,
            "bytes_per_step": brick_bytes(paths[name]) / steps,
            "read_ms": float(np.median(times[name])) * 1e3,
            "best_ms": float(np.min(times[name])) * 1e3,
        }
        for name in paths
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--steps", type=int, default=16)
    parser.add_argument("--no-tables", action="store_true", help="layouts only")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--brick", type=int, default=128)
    parser.add_argument("--source", default=None, help="another series (default: built-in)")
    args = parser.parse_args()
    source = args.source or f"builtin:series@{args.size}:{args.steps}"
    series = open_series(source)
    assert series is not None
    print(f"{source}: shared tables from steps {sample_steps(series.steps)}")
    print("step  sampled  rms_own  rms_shared  clipped_shared  own/shared scale")
    for r in [] if args.no_tables else shared_tables(series):
        print(
            f"{int(r['step']):4d}  {'yes' if r['sampled'] else 'no ':>7}"
            f"  {np.sqrt(r['mse_own']):7.3f}  {np.sqrt(r['mse_shared']):10.3f}"
            f"  {100 * r['clipped_shared']:13.3f}%  {r['scale_ratio']:16.3f}"
        )
    with tempfile.TemporaryDirectory() as tmp:
        print(f"layouts: {args.workers} bricks of {args.brick}^3 (3 uint8 fields each)")
        for row in layouts(source, args.workers, args.brick, Path(tmp)):
            print(
                f"  {row['layout']:22s} {float(row['bytes_per_step']) / 1e6:8.3f} MB/step"
                f"  read+decode median {float(row['read_ms']):7.2f} ms/brick"
                f" (best {float(row['best_ms']):6.2f})"
            )


if __name__ == "__main__":
    main()
