"""The 30 Hz drag of :mod:`cluster.bench.latency` with and without ``serve --draft-levels``.

One file of ``builtin:phantom@SIZE`` prepared with ``--brick native --levels 2``
for P workers is served twice per round, without and with
``--draft-levels`` (the order alternating round by round, so the load falls
on both alike); each service gets the same drag at ``IMAGE^2``. Per run: draft
frames a second during the drag, latency p50 / p95, the draft levels the
host chose, time to the final still after it.

``python -m cluster.bench.draft_levels_drag [--size 512] [--image 512] [--workers 2]
[--seconds 8] [--rounds 2]`` prints a JSON record.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

from cluster.bench import latency
from cluster.bench.served import ServiceRun
from cluster.client import Client
from cluster.service.launch import fair_threads
from cluster.volume.bricksize import DEFAULT_MEMORY, brick_size, requested
from cluster.volume.readers import load
from cluster.volume.stream import prepare_file

KEEP = ("fps", "drafts", "labels", "p50_s", "p95_s", "first_still_s", "refined_s")


def run(size: int = 512, image: int = 512, workers: int = 2, seconds: float = 8.0,
        rounds: int = 2) -> dict[str, Any]:  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="npr-drag-levels-") as tmp:
        path = Path(tmp) / "pyramid.h5"
        t0 = time.perf_counter()
        volume = load(f"builtin:phantom@{size}")
        spec = requested(brick_size("native", DEFAULT_MEMORY))
        prepare_file(volume, path, workers, spec, progress=False, levels=2)
        prep_s = time.perf_counter() - t0
        del volume
        runs: dict[str, list[dict[str, Any]]] = {"level 0": [], "draft levels": []}
        for r in range(rounds):
            order = [(), ("--draft-levels",)]
            for options in order if r % 2 == 0 else order[::-1]:
                key = "draft levels" if options else "level 0"
                runs[key].append(_drag(path, workers, image, seconds, options))
    return {
        "size": size,
        "image": image,
        "workers": workers,
        "seconds": seconds,
        "prep_with_levels_s": prep_s,
        "runs": runs,
    }


def _drag(path: Path, workers: int, image: int, seconds: float, options: tuple[str, ...]
          ) -> dict[str, Any]:  # fmt: skip
    load_before = os.getloadavg()[0]
    with (
        ServiceRun(path, workers, fair_threads(workers), options=options) as svc,
        Client(str(svc.address), timeout=600) as client,
    ):
        drag = latency.measure_drag(client, image, seconds, latency.RATE_HZ)
    out = {k: drag[k] for k in KEEP}
    out["loadavg_1min"] = [load_before, os.getloadavg()[0]]
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--image", type=int, default=512)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args(argv)
    record = run(args.size, args.image, args.workers, args.seconds, args.rounds)
    print(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
