"""The measurements of the ``scale`` suite: one served configuration, the prep footprint.

:func:`served` starts ``serve`` on a prepared file (``ServiceRun``, the
threads ``launch`` would give each rank), times one still pass per view of
an orbit, optionally runs the 30 Hz drag of :mod:`cluster.bench.latency`,
and reads every worker's peak RSS (``VmHWM``) beside the bytes its bricks
take in a worker (:data:`cluster.volume.bricksize.BYTES_PER_TEXEL` a texel).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from cluster.bench import latency
from cluster.bench.prep_ooc import measure
from cluster.bench.served import ServiceRun, measure_orbit, orbit_views
from cluster.bench.soak import peak_rss, ranks_of
from cluster.client import Client
from cluster.compositing import assign_bricks
from cluster.service.launch import fair_threads
from cluster.volume import open_prepared
from cluster.volume.bricksize import BYTES_PER_TEXEL, texels_zyx
from cluster.volume.types import VolumeMeta

STYLE = latency.STYLE
RATE_HZ = latency.RATE_HZ


def read_meta(path: str | Path) -> VolumeMeta:
    """The prepared file's metadata (the file opened once, for all that follows)."""
    with open_prepared(path) as pf:
        return pf.meta


def worker_brick_bytes(meta: VolumeMeta, workers: int) -> list[int]:
    """Per worker (rank 1..P in order): the bytes its bricks take in memory."""
    per_brick = [int(np.prod(texels_zyx(meta, b))) * BYTES_PER_TEXEL for b in meta.bricks]
    owned = assign_bricks(meta.tree, workers).bricks
    return [sum(per_brick[i] for i in mine) for mine in owned]


def describe(path: str | Path, meta: VolumeMeta) -> dict[str, Any]:
    """The prepared file's shape, brick count and largest brick (texels, x y z)."""
    texels = [texels_zyx(meta, b) for b in meta.bricks]
    big = max(texels, key=lambda t: int(np.prod(t)))
    return {
        "shape_zyx": [int(n) for n in meta.shape_zyx],
        "bricks": len(meta.bricks),
        "largest_brick_xyz": [big[2], big[1], big[0]],
        "file_bytes": Path(path).stat().st_size,
    }


def served(
    path: str | Path,
    workers: int,
    image: int,
    frames: int,
    drag_s: float | None = None,
    timeout_s: float = 1800.0,
    meta: VolumeMeta | None = None,
) -> dict[str, Any]:
    """One configuration: still frame times over an orbit, the drag, workers' peak RSS.

    ``meta``: the file's (:func:`read_meta`) when the caller has it.
    """
    t0 = time.perf_counter()
    out: dict[str, Any] = {"workers": workers, "threads_per_rank": fair_threads(workers)}
    with ServiceRun(path, workers, fair_threads(workers), deadline_s=timeout_s) as svc:
        out["start_s"] = time.perf_counter() - t0
        with Client(str(svc.address), timeout=timeout_s) as client:
            views = orbit_views(frames, image)
            orbit = measure_orbit(client, views, STYLE, cpu=svc.cpu_seconds)
            out["frame_s"] = orbit["frame_s"]
            out["cpu_s_per_frame"] = orbit.get("cpu_s_per_frame")
            out["loadavg_1min"] = orbit["loadavg_1min"]
            if drag_s:
                drag = latency.measure_drag(client, image, drag_s, RATE_HZ)
                drag.pop("latency_s")  # the spread stays; the raw list is long
                out["drag"] = drag
        peaks = {rank: peak_rss(pid) for rank, pid in ranks_of(svc.pid).items()}
    out["worker_peak_rss_bytes"] = [peaks.get(r, 0) for r in range(1, workers + 1)]
    out["host_peak_rss_bytes"] = peaks.get(0, 0)
    meta = meta if meta is not None else read_meta(path)
    out["worker_brick_bytes"] = worker_brick_bytes(meta, workers)
    return out


#: Run in each rank of the prep footprint: the command, then the process's own
#: VmHWM (not ru_maxrss, which survives exec and would count a forking parent).
_PROBE = (
    "import json, os, sys\n"
    "from cluster import cli\n"
    "rc = cli.main(sys.argv[2:])\n"
    "status = open('/proc/self/status').read().split('VmHWM:')[1]\n"
    "rank = os.environ.get('PMI_RANK', '0')\n"
    "with open(os.path.join(sys.argv[1], rank + '.json'), 'w') as fh:\n"
    "    json.dump({'rc': rc, 'peak': int(status.split()[0]) * 1024}, fh)\n"
    "sys.exit(rc)\n"
)


def prep_footprint(size: int, workers: int, tmp: Path, timeout_s: float = 600.0) -> dict:
    """``mpiexec -n 2 prep builtin:phantom@size --workers P``: each rank's peak RSS."""
    records = tmp / "footprint"
    records.mkdir()
    mpiexec = str(Path(sys.executable).parent / "mpiexec")
    cmd = [mpiexec, "-launcher", "fork", "-n", "2", sys.executable, "-c", _PROBE, str(records)]
    cmd += ["prep", f"builtin:phantom@{size}", "-o", str(tmp / "footprint.h5")]
    cmd += ["--workers", str(workers), "--quiet"]
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    wall = time.perf_counter() - t
    if proc.returncode:
        raise RuntimeError(f"prep footprint: exit {proc.returncode}: {proc.stderr[-500:]}")
    peaks = [json.loads(p.read_text())["peak"] for p in sorted(records.iterdir())]
    return {
        "size": size,
        "workers": workers,
        "ranks": 2,
        "wall_s": wall,
        "rank_peak_rss_bytes": peaks,
    }


def prep_native(src: Path, out: Path, workers: int, timeout_s: float) -> dict:
    """``mpiexec -n 2 prep SRC --workers P --brick native``: wall time and peak RSS."""
    mpiexec = str(Path(sys.executable).parent / "mpiexec")
    cmd = [mpiexec, "-launcher", "fork", "-n", "2", sys.executable, "-m", "cluster.cli", "prep"]
    cmd += [str(src), "-o", str(out), "--workers", str(workers), "--brick", "native", "--quiet"]
    return {"ranks": 2, **measure(cmd, timeout_s)}
