"""Compositing benchmark: time per frame and bytes per rank, per strategy.

``run()`` starts ``mpiexec -n P`` for each worker count with this module as
the MPI program (``--worker``). Each rank makes a premultiplied image of the
frame, dense (every pixel) or sparse (the rank's own tile of the frame grown
by a quarter on each side, like a brick's footprint on screen; ranks next
to each other in the visibility order get neighbouring tiles), and every
strategy composites ``repeats`` frames after one warm-up. Per frame the
slowest rank's ``compose`` time counts (and, separately, compose plus
collection on rank 0). Each record keeps every repeat (``compose_s_raw``,
``frame_s_raw``) beside its median (``compose_s``, ``frame_s``) and min-max
(``*_min``, ``*_max``). Bytes are per rank, headers included, beside binary
swap's bound of ``(1 - 1/P)`` images per rank for dense images.

Timings on an oversubscribed machine (more ranks than cores) measure CPU
sharing as much as communication; the byte counts do not depend on it.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from cluster.bench.report import Headline, pyplot, save_figure
from cluster.compositing import STRATEGIES, SparseImage, compose, gather, split_rect
from cluster.compositing.binary_swap import radices

DEFAULT_SIZES = (512, 1024)
DEFAULT_WORKERS = (2, 3, 4, 5, 8)
STRATEGY_NAMES = tuple(STRATEGIES)
DENSITIES = ("dense", "sparse")
TIMEOUT_S = 600


# -- the MPI side ----------------------------------------------------------------


def rank_image(rank: int, position: int, size: int, workers: int, density: str, seed: int) -> Any:
    """Rank ``rank``'s premultiplied image, dense or on its tile (``position``: its place
    in the visibility order), the same for a given seed."""
    rng = np.random.default_rng([seed, rank, size])
    frame = np.zeros((size, size, 4), np.float32)
    if density == "dense":
        x0, y0, w, h = 0, 0, size, size
    else:
        # The tile of the rank's place in the visibility order: neighbours in
        # the order get neighbouring tiles, as the screen footprints of k-d
        # subtrees are (split_rect halves recursively, like the tree).
        tx, ty, tw, th = split_rect((0, 0, size, size), workers)[position]
        x0, y0 = max(0, tx - tw // 4), max(0, ty - th // 4)
        w = min(size, tx + tw + tw // 4) - x0
        h = min(size, ty + th + th // 4) - y0
    alpha = rng.uniform(0.05, 1.0, (h, w, 1)).astype(np.float32)
    frame[y0 : y0 + h, x0 : x0 + w, :3] = rng.uniform(0, 1, (h, w, 3)) * alpha
    frame[y0 : y0 + h, x0 : x0 + w, 3:] = alpha
    return SparseImage.from_full(frame)


def _spread(key: str, values: list[float]) -> dict[str, Any]:
    """``key`` (the median), ``key_min``, ``key_max`` and every repeat as ``key_raw``."""
    return {
        key: statistics.median(values),
        f"{key}_min": min(values),
        f"{key}_max": max(values),
        f"{key}_raw": list(values),
    }


def _worker(sizes: list[int], repeats: int, seed: int) -> None:
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    rank, workers = comm.Get_rank(), comm.Get_size()
    order = [int(v) for v in np.random.default_rng([seed, workers]).permutation(workers)]
    records = []
    for size in sizes:
        for density in DENSITIES:
            image = rank_image(rank, order.index(rank), size, workers, density, seed)
            for strategy in STRATEGY_NAMES:
                compose_s: list[float] = []
                total_s: list[float] = []
                sent: Any = []
                for frame in range(repeats + 1):
                    stats: dict[str, Any] = {}
                    comm.Barrier()
                    piece = compose(comm, image, order, strategy, stats)
                    gather(comm, piece, 0, stats)
                    local = np.array([stats["compose_s"], stats["compose_s"] + stats["gather_s"]])
                    times = np.empty(2)
                    comm.Allreduce(local, times, op=MPI.MAX)
                    if frame:  # the first frame is a warm-up
                        compose_s.append(float(times[0]))
                        total_s.append(float(times[1]))
                    sent = comm.gather(stats["bytes_sent"], 0)
                if rank == 0:
                    image_bytes = size * size * 16
                    records.append(
                        {
                            "size": size,
                            "workers": workers,
                            "strategy": strategy,
                            "density": density,
                            **_spread("compose_s", compose_s),
                            **_spread("frame_s", total_s),
                            "bytes_per_rank_mean": float(np.mean(sent)),
                            "bytes_per_rank_max": int(max(sent)),
                            "bound_bytes": (1 - 1 / workers) * image_bytes,
                            "image_bytes": image_bytes,
                        }
                    )
    if rank == 0:
        print("RESULT " + json.dumps(records), flush=True)


# -- the launching side ----------------------------------------------------------


def _launch(workers: int, sizes: tuple[int, ...], repeats: int, seed: int) -> list[dict]:
    mpiexec = Path(sys.executable).parent / "mpiexec"
    if not mpiexec.exists():
        raise RuntimeError(f"no mpiexec beside {sys.executable}")
    root = Path(__file__).resolve().parents[2]
    cmd = [
        str(mpiexec),
        "-launcher",
        "fork",
        "-n",
        str(workers),
        sys.executable,
        "-m",
        "mpi4py",
        "-m",
        "cluster.bench.composite",
        "--worker",
        "--sizes",
        ",".join(str(s) for s in sizes),
        "--repeats",
        str(repeats),
        "--seed",
        str(seed),
    ]
    path = os.environ.get("PYTHONPATH")
    env = dict(os.environ, PYTHONPATH=str(root) + (os.pathsep + path if path else ""))
    proc = subprocess.Popen(
        cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        out, err = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        message = f"compositing bench with {workers} ranks ran over {TIMEOUT_S} s"
        raise RuntimeError(message) from None
    lines = [line for line in out.splitlines() if line.startswith("RESULT ")]
    if proc.returncode != 0 or len(lines) != 1:
        raise RuntimeError(f"compositing bench with {workers} ranks failed:\n{err[-2000:]}")
    return json.loads(lines[0][len("RESULT ") :])


def run(
    quick: bool = False,
    sizes: tuple[int, ...] | None = None,
    workers: tuple[int, ...] | None = None,
    repeats: int | None = None,
    seed: int = 0,
) -> dict:
    """Measure every strategy for each worker count and frame size.

    quick: 128^2 only, P = 2, 3, 4, 3 frames.
    """
    sizes = sizes or ((128,) if quick else DEFAULT_SIZES)
    workers = workers or ((2, 3, 4) if quick else DEFAULT_WORKERS)
    if repeats is None:
        repeats = 3 if quick else 10
    records: list[dict] = []
    load_before = os.getloadavg()
    for count in workers:
        records += _launch(count, tuple(sizes), repeats, seed)
    return {
        "loadavg_before": list(load_before),  # other work on the machine
        "loadavg_after": list(os.getloadavg()),
        "sizes": list(sizes),
        "workers": list(workers),
        "repeats": repeats,
        "cores": os.cpu_count(),
        "records": records,
    }


#: The bars are stated at this frame size (the smallest measured one if absent).
BAR_SIZE = 512
BAR_WORKERS = 8


def find(results: dict, strategy: str, density: str, size: int, p: int) -> dict | None:
    """The record of one (strategy, density, size, P), or None."""
    for r in results["records"]:
        if (r["strategy"], r["density"], r["size"], r["workers"]) == (strategy, density, size, p):
            return r
    return None


def _range_ms(record: dict) -> str:
    lo, hi = record.get("frame_s_min"), record.get("frame_s_max")
    if lo is None or hi is None:  # a record without min-max
        return "?"
    return f"{lo * 1e3:.1f}-{hi * 1e3:.1f} ms"


def headlines(results: dict) -> list:
    """Binary swap's bytes against the (1-1/P) bound, sparse against dense, and speed."""
    rows = []
    size = BAR_SIZE if BAR_SIZE in results["sizes"] else min(results["sizes"])
    for p in results["workers"]:
        bs = find(results, "binary-swap", "dense", size, p)
        sp = find(results, "binary-swap", "sparse", size, p)
        if bs is None:
            continue
        rounds = " x ".join(str(k) for k in radices(p))
        ratio_mean = bs["bytes_per_rank_mean"] / bs["bound_bytes"]
        rows.append(
            Headline(
                name=f"binary swap bytes/rank (max over ranks), dense {size}^2, P={p}",
                value=bs["bytes_per_rank_max"] / 1e6,
                unit="MB",
                baseline="(1-1/P) image bound",
                baseline_value=bs["bound_bytes"] / 1e6,
                bar="<= 1.05 x bound",
                passed=bs["bytes_per_rank_max"] <= 1.05 * bs["bound_bytes"],
                note=f"mean over ranks = {ratio_mean:.3f} x bound; groups of {rounds}",
            )
        )
        if sp is not None:
            rows.append(
                Headline(
                    name=f"binary swap bytes/rank (max), sparse {size}^2, P={p}",
                    value=sp["bytes_per_rank_max"] / 1e6,
                    unit="MB",
                    baseline="dense",
                    baseline_value=bs["bytes_per_rank_max"] / 1e6,
                    bar="< dense",
                    passed=sp["bytes_per_rank_max"] < bs["bytes_per_rank_max"],
                )
            )
    p = BAR_WORKERS if BAR_WORKERS in results["workers"] else max(results["workers"])
    for density in DENSITIES:
        bs = find(results, "binary-swap", density, size, p)
        ds = find(results, "direct-send", density, size, p)
        ga = find(results, "gather", density, size, p)
        if bs is None or ds is None or ga is None:
            continue
        for other, rec in (("direct send", ds), ("gather-to-root", ga)):
            rows.append(
                Headline(
                    name=f"binary swap compose+collect, {density} {size}^2, P={p}",
                    value=bs["frame_s"] * 1e3,
                    unit="ms/frame",
                    baseline=other,
                    baseline_value=rec["frame_s"] * 1e3,
                    bar=f"< {other}" if p == BAR_WORKERS else "",
                    passed=(bs["frame_s"] < rec["frame_s"]) if p == BAR_WORKERS else None,
                    note=f"median of {results['repeats']} (min-max {_range_ms(bs)} vs "
                    f"{_range_ms(rec)}); {results.get('cores')} cores, {p} ranks",
                )
            )
    return rows


def plot(results: dict, out_dir: Path) -> list[Path]:
    """Time per frame and bytes per rank against P, per strategy, size and density."""
    plt = pyplot()
    paths = []
    sizes, ps = results["sizes"], results["workers"]
    for what, key, ylabel in (
        ("time", "frame_s", "compose + collect, ms/frame (median, min-max)"),
        ("bytes", "bytes_per_rank_max", "MB sent per rank (max over ranks)"),
    ):
        fig, axes = plt.subplots(
            len(DENSITIES), len(sizes), figsize=(4.5 * len(sizes), 7), squeeze=False
        )
        for i, density in enumerate(DENSITIES):
            for j, size in enumerate(sizes):
                ax = axes[i][j]
                for strategy in STRATEGY_NAMES:
                    recs = [find(results, strategy, density, size, p) for p in ps]
                    xs = [p for p, r in zip(ps, recs, strict=True) if r]
                    found = [r for r in recs if r]
                    scale = 1e3 if what == "time" else 1e-6
                    ys = [r[key] * scale for r in found]
                    if what == "time" and all(f"{key}_min" in r for r in found):
                        err = [
                            [(r[key] - r[f"{key}_min"]) * scale for r in found],
                            [(r[f"{key}_max"] - r[key]) * scale for r in found],
                        ]
                        ax.errorbar(xs, ys, yerr=err, marker="o", capsize=3, label=strategy)
                    else:
                        ax.plot(xs, ys, marker="o", label=strategy)
                if what == "bytes":
                    bound = [(1 - 1 / p) * size * size * 16 / 1e6 for p in ps]
                    ax.plot(ps, bound, "k--", label="(1-1/P) image")
                ax.set_title(f"{density}, {size}^2", fontsize=9)
                ax.set_xlabel("ranks P")
                ax.set_ylabel(ylabel, fontsize=8)
        axes[0][0].legend(fontsize=7)
        fig.tight_layout()
        path = out_dir / f"composite_{what}.png"
        save_figure(fig, path)
        paths.append(path)
    return paths


def table(results: dict) -> str:
    """A markdown table of every record."""
    lines = [
        "| size | P | strategy | density | compose ms | +collect ms | +collect min-max ms "
        "| MB/rank mean | MB/rank max | bound MB |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results["records"]:
        lines.append(
            f"| {r['size']} | {r['workers']} | {r['strategy']} | {r['density']} "
            f"| {r['compose_s'] * 1e3:.1f} | {r['frame_s'] * 1e3:.1f} "
            f"| {_range_ms(r).removesuffix(' ms')} "
            f"| {r['bytes_per_rank_mean'] / 1e6:.2f} | {r['bytes_per_rank_max'] / 1e6:.2f} "
            f"| {r['bound_bytes'] / 1e6:.2f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cluster.bench.composite")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--sizes", default=",".join(str(s) for s in DEFAULT_SIZES))
    parser.add_argument("--workers", default=",".join(str(p) for p in DEFAULT_WORKERS))
    parser.add_argument("--repeats", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = parser.parse_args(argv)
    sizes = tuple(int(s) for s in args.sizes.split(","))
    if args.worker:
        _worker(list(sizes), args.repeats or 1, args.seed)
        return 0
    workers = tuple(int(p) for p in args.workers.split(","))
    results = run(sizes=sizes, workers=workers, repeats=args.repeats, seed=args.seed)
    print(table(results))
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
