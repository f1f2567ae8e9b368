"""MPI check of the compositing strategies (run under mpiexec by pytest).

Every rank builds seeded random premultiplied images (the same generator on
every rank, so rank 0 can rebuild all of them for the serial reference),
composites them with each strategy and collects the frame on rank 0, in two
layouts:

- ``all``: every world rank is a worker and the root (rank 0) holds a piece;
- ``host``: world rank 0 is a host with no image (piece None) and ranks
  1..N-1 are the workers, composited on a split communicator.

Rank 0 prints one line ``RESULT {json}`` with, per case, the largest
difference from :func:`composite_serial` and every rank's bytes sent.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from mpi4py import MPI

from cluster.compositing import (
    STRATEGIES,
    SparseImage,
    compose,
    composite_serial,
    gather,
)


def make_image(seed: int, index: int, shape: tuple[int, int], density: str) -> SparseImage:
    """Rank ``index``'s image: dense everywhere, or a random sparse patch."""
    rng = np.random.default_rng([seed, index, shape[0], shape[1], density == "dense"])
    height, width = shape
    if density == "dense":
        alpha = rng.uniform(0.05, 1.0, (height, width, 1)).astype(np.float32)
        rgb = rng.uniform(0.0, 1.0, (height, width, 3)).astype(np.float32) * alpha
        return SparseImage.from_full(np.concatenate([rgb, alpha], axis=2))
    if rng.uniform() < 0.2:
        return SparseImage.empty(shape)
    w = int(rng.integers(1, max(1, width // 2) + 1))
    h = int(rng.integers(1, max(1, height // 2) + 1))
    x0 = int(rng.integers(0, width - w + 1))
    y0 = int(rng.integers(0, height - h + 1))
    alpha = rng.uniform(0.0, 1.0, (h, w, 1)).astype(np.float32)
    alpha[rng.uniform(size=(h, w, 1)) < 0.3] = 0.0  # holes of fully clear pixels
    rgb = rng.uniform(0.0, 1.0, (h, w, 3)).astype(np.float32) * alpha
    data = np.concatenate([rgb, alpha], axis=2)
    # A frame-sized array with a margin of zeros: bounding() must find the patch.
    frame = np.zeros((height, width, 4), np.float32)
    frame[y0 : y0 + h, x0 : x0 + w] = data
    return SparseImage.from_full(frame)


def run_case(world, workers, layout: str, shape, density: str, seed: int, strategies) -> list[dict]:
    """One frame size and density, every strategy, in one layout."""
    first_worker = 1 if layout == "host" else 0
    count = world.Get_size() - first_worker
    order = [int(v) for v in np.random.default_rng([seed, 99, count]).permutation(count)]
    image = None
    if workers is not None:
        image = make_image(seed, workers.Get_rank(), shape, density)
    reference = None
    if world.Get_rank() == 0:
        images = [make_image(seed, i, shape, density) for i in range(count)]
        reference = composite_serial(images, order).to_full()
    out = []
    for strategy in strategies:
        stats: dict = {}
        piece = None
        if workers is not None:
            piece = compose(workers, image, order, strategy, stats)
        frame = gather(world, piece, 0, stats)
        sent = world.gather(stats.get("bytes_sent", None) if workers is not None else None, 0)
        if world.Get_rank() == 0:
            assert frame is not None and frame.full_shape == shape
            diff = float(np.abs(frame.to_full() - reference).max()) if reference.size else 0.0
            out.append(
                {
                    "layout": layout,
                    "shape": list(shape),
                    "density": density,
                    "strategy": strategy,
                    "workers": count,
                    "max_diff": diff,
                    "bytes_sent": [b for b in sent if b is not None],
                    "image_bytes": shape[0] * shape[1] * 16,
                }
            )
        else:
            assert frame is None
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sizes", default="509x503,1x1,997x1", help="WxH,WxH,...")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--strategies", default=",".join(STRATEGIES))
    args = parser.parse_args()
    world = MPI.COMM_WORLD
    sizes = []
    for text in args.sizes.split(","):
        w, h = (int(v) for v in text.lower().split("x"))
        sizes.append((h, w))
    strategies = args.strategies.split(",")

    results = []
    layouts = ["all"] + (["host"] if world.Get_size() >= 2 else [])
    for layout in layouts:
        if layout == "all":
            workers = world
        else:
            color = MPI.UNDEFINED if world.Get_rank() == 0 else 1
            workers = world.Split(color, world.Get_rank())
            if workers == MPI.COMM_NULL:
                workers = None
        for shape in sizes:
            for density in ("dense", "sparse"):
                results += run_case(world, workers, layout, shape, density, args.seed, strategies)
        if layout == "host" and workers is not None:
            workers.Free()
    if world.Get_rank() == 0:
        print("RESULT " + json.dumps(results), flush=True)


if __name__ == "__main__":
    main()
