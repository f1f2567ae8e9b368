"""Drafts from level 0 against drafts from pre-filtered coarser levels: error and cost.

The question a level-of-detail pyramid answers on CPU nodes: a draft samples
at ``spacing`` times the still's step on a ``ratio`` grid; sampling level 0
that sparsely aliases, a pre-filtered coarser level does not. This builds the
coarser levels of one brick in memory with prep's own level builder
(cluster.volume.pyramid: the input pre-filtered with a Gaussian of
``sigma * 2^(k-1)`` voxels, ``sigma`` the pyramid's 0.5 unless given,
resampled on level ``k``'s lattice over the same world box, ghosts included,
quantised with level 0's Lloyd-Max table, codebook and magnitude scale), and
renders each draft of the host's ladder twice: from level 0 and from level
``k``, with level 0's palettes (the same opacity per unit length). Every
draft, scaled up bicubically to the view's size, is compared with the
refined still from level 0 (RMSE and 99th percentile of |difference| in
8-bit levels), and timed (the two taking turns, view by view).

``python -m cluster.bench.draft_levels [--size 512] [--image 512] [--views 3] [--memory 2G]``
prints a JSON record (one process, the CPU backend, one brick: P = 1).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from contextlib import ExitStack
from typing import Any

from cluster import node
from cluster.bench.draft_quality import error, upscale
from cluster.bench.report import spread
from cluster.bench.served import orbit_views
from cluster.offline import OfflineRenderer
from cluster.protocol.pixels import to_rgb8
from cluster.protocol.quality import Quality
from cluster.style import View, presets
from cluster.volume import resolve
from cluster.volume.bricksize import DEFAULT_MEMORY, brick_size, requested
from cluster.volume.prepare import SLAB_TEXELS, quantise_texels
from cluster.volume.pyramid import PREFILTER, level_brick_of, level_meta
from cluster.volume.readers import load
from cluster.volume.types import Volume

#: (ratio, spacing) of the drafts compared: the host's ladder levels with spacing >= 2.
DRAFTS = ((1.0, 2.0), (0.5, 2.0), (0.25, 2.0), (0.125, 2.0), (0.125, 4.0))
PRESET = "tone-silhouette"


def coarse_level(volume: Volume, meta0: Any, k: int, sigma: float = PREFILTER) -> tuple[Any, Any]:
    """Level ``k`` of a one-brick file, as ``prep --levels`` builds it: its meta and brick."""
    brick = level_brick_of(volume, meta0, 0, k, quantise_texels, SLAB_TEXELS, sigma)
    return level_meta(meta0, k), brick


def run(
    size: int = 512,
    image: int = 512,
    views: int = 3,
    levels: tuple[int, ...] = (1, 2),
    sigma: float = PREFILTER,
    memory: str = DEFAULT_MEMORY,
) -> dict:
    load_before = os.getloadavg()
    path = resolve(f"builtin:phantom@{size}", 1, requested(brick_size("native", memory)),
                   progress=False)  # fmt: skip
    volume = load(f"builtin:phantom@{size}")
    rows: dict[str, dict[str, Any]] = {}
    with ExitStack() as stack:  # every renderer released, on every path
        off = stack.enter_context(OfflineRenderer(path, backend="cpu"))
        level0 = list(off.renderers)
        # (unwound in reverse: level 0's renderers handed back before off releases them)
        stack.callback(setattr, off, "renderers", level0)
        coarse = {}
        t = time.perf_counter()
        for k in levels:
            meta_k, brick_k = coarse_level(volume, off.meta, k, sigma)
            coarse[k] = stack.enter_context(node.create_renderer(brick_k, meta_k, "cpu"))
        build_s = time.perf_counter() - t
        del volume
        style = presets.get(PRESET, off.meta)
        for view_doc in orbit_views(views, image):
            view = View.from_dict(view_doc)
            off.renderers = level0
            still_img, pal = off.render(style, view)
            still = to_rgb8(still_img, pal.background)
            for ratio, spacing in DRAFTS:
                quality = Quality("draft", ratio=ratio, spacing=spacing, seed=1)
                finest = int(math.log2(spacing / ratio))
                for k in (0, *[k for k in levels if k <= finest]):
                    off.renderers = level0 if k == 0 else [coarse[k]]
                    t = time.perf_counter()
                    draft, _ = off.render_pass(style, view, quality)
                    dt = time.perf_counter() - t
                    err = error(upscale(to_rgb8(draft, pal.background), (image, image)), still)
                    row = rows.setdefault(
                        f"{ratio:g}/{spacing:g}/L{k}", {"s": [], "rmse": [], "p99": []}
                    )
                    row["s"].append(dt)
                    row["rmse"].append(err["rmse"])
                    row["p99"].append(err["p99"])
    return {
        "size": size,
        "image": image,
        "views": views,
        "preset": PRESET,
        "sigma": sigma,
        "memory": memory,
        "levels_built_s": build_s,
        "loadavg_before": list(load_before),
        "loadavg_after": list(os.getloadavg()),
        "drafts": {
            key: {"frame_s": spread(r["s"]), "rmse": spread(r["rmse"]), "p99": spread(r["p99"])}
            for key, r in rows.items()
        },
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--image", type=int, default=512)
    ap.add_argument("--views", type=int, default=3)
    ap.add_argument(
        "--sigma", type=float, default=PREFILTER, help="pre-filter width factor (at level 1)"
    )
    ap.add_argument(
        "--memory", default=DEFAULT_MEMORY, help="the native brick's budget (1022^3: 8G)"
    )
    args = ap.parse_args(argv)
    record = run(args.size, args.image, args.views, sigma=args.sigma, memory=args.memory)
    print(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
