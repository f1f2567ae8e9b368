"""GPU run: the service on a GPU machine, P = 1 and P = 4 workers sharing it.

Run by ``bench/gpu.sh`` (which sets up the Python path from a wheel folder)
or as ``npr-cluster bench gpu``. It renders ``builtin:phantom@SIZE`` at
IMAGE^2 with one set (two passes) and two sets (four passes) over a fixed
orbit, exactly as the scaling suite does, and writes fps and the per-stage
breakdown, with the ``GL_RENDERER`` string of the device, as JSON. It works
on llvmpipe too (that is how it is tested); the renderer string says which
one it was.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

from cluster.bench.report import Headline, suite_document, write_document
from cluster.bench.scaling import PASSES, STYLES, measure_config
from cluster.node import create_context
from cluster.service.launch import fair_threads

DEFAULTS: dict[str, Any] = {"size": 512, "image": 512, "frames": 8, "workers": (1, 4), "brick": 256}


def run(
    quick: bool = False,
    size: int | None = None,
    image: int | None = None,
    frames: int | None = None,
    workers: tuple[int, ...] | None = None,
    brick: int | None = None,
) -> dict:
    """Measure each worker count; quick = a 64^3 volume at 128^2, 3 frames."""
    size = size or (64 if quick else DEFAULTS["size"])
    image = image or (128 if quick else DEFAULTS["image"])
    frames = frames or (3 if quick else DEFAULTS["frames"])
    workers = workers or DEFAULTS["workers"]
    brick = brick or (64 if quick else DEFAULTS["brick"])
    renderer = gl_renderer()
    t0 = time.perf_counter()
    configs = []
    for p in workers:
        volume = f"builtin:phantom@{size}"
        configs.append(measure_config(volume, p, fair_threads(p), frames, image, brick=brick))
    base = configs[0]
    for c in configs:
        for key in STYLES:
            c[key]["speedup"] = c[key]["fps_median"] / base[key]["fps_median"]
    single = {}
    if base["workers"] == 1:
        single = {key: base[key]["stages"]["render"]["max"]["median"] for key in STYLES}
    return {
        "gl_renderer": renderer,
        "volume": f"builtin:phantom@{size}",
        "size": size,
        "image": image,
        "frames": frames,
        "brick": brick,
        "workers": list(workers),
        "cores": os.cpu_count(),
        "wall_s": time.perf_counter() - t0,
        "configs": configs,
        "single_node_render_s": single,
    }


def gl_renderer() -> str:
    """The GL_RENDERER string of a context like the workers' (asks the renderer package)."""
    ctx = create_context()
    try:
        return str(ctx.info.get("GL_RENDERER", "unknown"))
    finally:
        ctx.release()


def headlines(results: dict) -> list[Headline]:
    rows = []
    where = f"{results['volume']} at {results['image']}^2"
    for key in STYLES:
        for c in results["configs"]:
            r = c[key]
            rows.append(
                Headline(
                    name=f"GPU run fps, P={c['workers']}, {PASSES[key]} passes, {where}",
                    value=r["fps_median"],
                    unit="fps",
                    baseline="P=1" if c is not results["configs"][0] else "",
                    baseline_value=(
                        results["configs"][0][key]["fps_median"]
                        if c is not results["configs"][0]
                        else None
                    ),
                    note=f"GL_RENDERER {results['gl_renderer']}",
                )
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cluster.bench.gpu", description=__doc__)
    parser.add_argument("--size", type=int, default=DEFAULTS["size"], help="volume edge N")
    parser.add_argument("--image", type=int, default=DEFAULTS["image"], help="image edge")
    parser.add_argument("--frames", type=int, default=DEFAULTS["frames"], help="orbit frames")
    parser.add_argument("--workers", default="1,4", help="worker counts, comma separated")
    parser.add_argument("--brick", type=int, default=DEFAULTS["brick"], help="brick resolution")
    parser.add_argument("--out", type=Path, default=Path("bench/results/gpu.json"))
    args = parser.parse_args(argv)
    for name in ("size", "image", "frames", "brick"):
        if getattr(args, name) < (8 if name != "frames" else 1):
            parser.error(f"--{name} is too small: {getattr(args, name)}")
    try:
        workers = tuple(int(p) for p in args.workers.split(","))
    except ValueError:
        parser.error(f"--workers must be integers separated by commas, got {args.workers!r}")
    if not workers or min(workers) < 1:
        parser.error(f"--workers must all be >= 1, got {args.workers!r}")
    results = run(
        size=args.size, image=args.image, frames=args.frames, workers=workers, brick=args.brick
    )
    heads = headlines(results)
    path = write_document(suite_document("gpu", results, heads), args.out)
    for h in heads:
        print(f"  {h.name}: {h.value:.3g} {h.unit}")
    print(f"gpu: {results['gl_renderer']}; wrote {path} in {results['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
