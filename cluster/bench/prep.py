"""Benchmark of ``prep``: seconds per stage and peak RSS, measured in a fresh process.

``run(quick=False, size=512, workers=8, brick=256)`` (quick: a 128^3 volume
into 64^3 bricks) prepares ``builtin:phantom@size`` into a
temporary file in a child process (so the peak RSS is the preparation's own)
and returns a dict of stage wall seconds, ``cpu_seconds`` (the machine may be
shared), ``peak_rss_bytes``, ``input_bytes`` and
``rss_ratio`` (peak / input size).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import sys
import tempfile
from pathlib import Path
from queue import Empty
from typing import Any

from cluster.bench import prep_ooc
from cluster.bench.prep_child import prepare_timed
from cluster.bench.report import Headline, pyplot, save_figure


def run(
    quick: bool = False,
    size: int | None = None,
    workers: int = 8,
    brick: int | None = None,
    *,
    out_of_core: bool = True,
) -> dict:
    """Prepare builtin:phantom@size for ``workers`` bricks in a child process; stage timings.

    ``out_of_core``: also the out-of-core / MPI bars (:mod:`cluster.bench.prep_ooc`).
    """
    size = size or (128 if quick else 512)
    brick = brick or (64 if quick else 256)
    load_before = os.getloadavg()
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    with tempfile.TemporaryDirectory() as tmp:
        proc = ctx.Process(
            target=prepare_timed, args=(size, workers, brick, Path(tmp) / "bench.h5", queue)
        )
        proc.start()
        result = _result_of(proc, queue)
        proc.join()
    result["loadavg_before"] = list(load_before)
    result["loadavg_after"] = list(os.getloadavg())
    if out_of_core:
        # (quick: 2 workers, so the smoke run starts 3 ranks rather than 9)
        result["out_of_core"] = prep_ooc.run(quick=quick, workers=2 if quick else workers)
    return result


def _result_of(proc: Any, queue: Any) -> dict:
    """The child's result from ``queue``; an error if the child ends without one."""
    while True:
        try:
            return queue.get(timeout=1.0)
        except Empty:
            if not proc.is_alive() and queue.empty():
                raise RuntimeError(
                    f"bench prep: the prep child ended (exit {proc.exitcode}) without a result"
                ) from None


#: The bars of in-memory prep, stated for a 512^3 volume into 8 bricks.
BAR_TOTAL_S = 60.0
BAR_RSS_RATIO = 4.0
BAR_SIZE = 512


def headlines(results: dict) -> list:
    """Wall time against <= 60 s and peak RSS against <= 4 x the input's size."""
    s = results["seconds"]
    where = f"phantom@{results['size']} into {results['workers']} x {results['brick']}^3"
    scope = "" if results["size"] == BAR_SIZE else f"; the bars are stated for {BAR_SIZE}^3"
    extra = []
    if results.get("out_of_core"):
        extra = prep_ooc.headlines(results["out_of_core"])
    rss = results.get("peak_rss_bytes")
    peak = f"peak RSS {rss / 1e6:.0f} MB" if rss is not None else "peak RSS not recorded"
    return [
        Headline(
            name=f"prep wall time, {where}",
            value=s["total"],
            unit="s",
            baseline="CPU seconds",
            baseline_value=results["cpu_seconds"],
            bar=f"<= {BAR_TOTAL_S:g} s",
            passed=s["total"] <= BAR_TOTAL_S,
            note="shared machine: CPU time is the steadier figure" + scope,
        ),
        Headline(
            name=f"prep peak RSS / input size, {where}",
            value=results["rss_ratio"],
            unit="x",
            baseline="input MB",
            baseline_value=results["input_bytes"] / 1e6,
            bar=f"<= {BAR_RSS_RATIO:g} x",
            passed=results["rss_ratio"] <= BAR_RSS_RATIO,
            note=peak + scope,
        ),
        *extra,
    ]


def plot(results: dict, out_dir: Path) -> list[Path]:
    plt = pyplot()
    stages = [k for k in results["seconds"] if k != "total"]
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    ax.barh(stages, [results["seconds"][k] for k in stages], color="tab:green")
    ax.set_xlabel("seconds (wall)")
    ax.set_title(f"prep phantom@{results['size']}, {results['workers']} bricks")
    fig.tight_layout()
    path = out_dir / "prep_stages.png"
    save_figure(fig, path)
    return [path]


if __name__ == "__main__":
    args = [int(a) for a in sys.argv[1:]]
    print(json.dumps(run(False, *args), indent=2))
