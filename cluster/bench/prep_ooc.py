"""Out-of-core and MPI-parallel prep against their bars, measured side by side in one run.

* ``big``: an N^3 uint16 volume (N = 1024; quick 128) that this bench writes
  chunked to HDF5 slab by slab (never held whole), prepared for 8 workers by
  one process and by ``mpiexec -n 2``: peak RSS per process / input size.
* ``mid``: N = 512 (quick 96) for 8 workers: the in-memory prep, the
  streaming prep and ``mpiexec -n 2`` prep; the three files must be identical
  and the two-rank wall time at most 0.65x the one-process one. Then the
  service (``serve`` under mpiexec, as ``launch`` starts it) on the same
  unprepared input, up to its first frame (the default 512^2 view; quick
  128^2): the largest rank's peak RSS.

Every measurement runs in a fresh wrapper process whose RUSAGE_CHILDREN peak
is the largest RSS of the command's processes (each rank, not their sum).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cluster.bench.report import Headline
from cluster.bench.soak import peak_rss, ranks_of
from cluster.client import Client
from cluster.service.job import ServiceJob

CHUNK = 64
#: The first frame's size in a quick run (a full run keeps the default view's).
QUICK_FRAME = 128
RSS_ONE, RSS_RANK, WALL_RATIO = 0.5, 0.35, 0.65

_WRAPPER = (
    "import json, resource, subprocess, sys, time\n"
    "t = time.perf_counter()\n"
    "rc = subprocess.run(sys.argv[1:]).returncode\n"
    "wall = time.perf_counter() - t\n"
    "ru = resource.getrusage(resource.RUSAGE_CHILDREN)\n"
    "print(json.dumps({'rc': rc, 'wall_s': wall, 'peak_rss_bytes': ru.ru_maxrss * 1024,"
    " 'cpu_s': ru.ru_utime + ru.ru_stime}))\n"
)

_IN_MEMORY = (
    "import sys\n"
    "from cluster.volume.fileformat import write_prepared\n"
    "from cluster.volume.prepare import prepare\n"
    "from cluster.volume.readers import load\n"
    "src, out, workers, brick = sys.argv[1:5]\n"
    "write_prepared(prepare(load(src), int(workers), int(brick), progress=False), out)\n"
)


def write_volume(path: Path, n: int) -> int:
    """An n^3 uint16 field (blobs, a shell, noise) written chunk row by chunk row; bytes."""
    import h5py

    axis = np.linspace(-1.0, 1.0, n, dtype=np.float32)
    y, x = axis[:, None], axis[None, :]
    with h5py.File(path, "w") as fh:
        c = min(CHUNK, n)
        ds = fh.create_dataset("volume", shape=(n, n, n), dtype=np.uint16, chunks=(c, c, c))
        for z0 in range(0, n, c):
            slab = np.empty((min(c, n - z0), n, n), np.uint16)
            for k in range(slab.shape[0]):
                z = axis[z0 + k]
                r = np.sqrt(x * x + y * y + z * z)
                f = 2400 * np.exp(-6 * ((x - 0.3) ** 2 + y * y + (z + 0.2) ** 2))
                f += 1500 * np.exp(-40 * (r - 0.7) ** 2) + 300 * (1 + np.sin(9 * x) * np.cos(7 * y))
                rng = np.random.default_rng(z0 + k)
                f += rng.normal(0, 40, size=f.shape).astype(np.float32)
                slab[k] = np.clip(f, 0, 65535).astype(np.uint16)
            ds[z0 : z0 + slab.shape[0]] = slab
    return n**3 * 2


def measure(cmd: list[str], timeout: float) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(
        [sys.executable, "-c", _WRAPPER, *cmd],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )
    lines = proc.stdout.strip().splitlines()
    if proc.returncode or not lines:
        raise RuntimeError(f"{' '.join(cmd)} failed: {proc.stderr.strip()[-500:]}")
    result = json.loads(lines[-1])
    if result["rc"]:
        raise RuntimeError(f"{' '.join(cmd)} exited {result['rc']}: {proc.stderr.strip()[-500:]}")
    return result


def _prep(src: Path, out: Path, workers: int, brick: int, ranks: int = 0) -> list[str]:
    cmd = [sys.executable, "-m", "cluster.cli", "prep", str(src), "-o", str(out)]
    cmd += ["--workers", str(workers), "--brick", str(brick), "--quiet"]
    if ranks:
        mpiexec = str(Path(sys.executable).parent / "mpiexec")
        cmd = [mpiexec, "-launcher", "fork", "-n", str(ranks), *cmd]
    return cmd


def run(quick: bool = False, workers: int = 8, timeout: float = 7200.0) -> dict:
    big_n, mid_n = (128, 96) if quick else (1024, 512)
    brick = 32 if quick else 256
    out: dict = {"workers": workers, "brick": brick, "loadavg_before": list(os.getloadavg())}
    with tempfile.TemporaryDirectory(prefix="npr-bench-prep-") as tmp:
        d = Path(tmp)
        t = time.perf_counter()
        big_bytes = write_volume(d / "big.h5", big_n)
        big: dict = {"size": big_n, "input_bytes": big_bytes}
        big["write_s"] = time.perf_counter() - t
        for key, ranks in (("one_process", 0), ("two_ranks", 2)):
            m = measure(_prep(d / "big.h5", d / f"big-{key}.h5", workers, brick, ranks), timeout)
            m["rss_ratio"] = m["peak_rss_bytes"] / big_bytes
            big[key] = m
        (d / "big.h5").unlink()
        mid_bytes = write_volume(d / "mid.h5", mid_n)
        mid: dict = {"size": mid_n, "input_bytes": mid_bytes}
        files = {}
        for key, ranks in (("in_memory", -1), ("streaming", 0), ("two_ranks", 2)):
            target = d / f"mid-{key}.h5"
            if ranks < 0:
                cmd = [sys.executable, "-c", _IN_MEMORY, str(d / "mid.h5"), str(target)]
                cmd += [str(workers), str(brick)]
            else:
                cmd = _prep(d / "mid.h5", target, workers, brick, ranks)
            m = measure(cmd, timeout)
            m["rss_ratio"] = m["peak_rss_bytes"] / mid_bytes
            mid[key] = m
            files[key] = target.read_bytes()
        frame = QUICK_FRAME if quick else None
        launch = launch_unprepared(d / "mid.h5", d / "cache", workers, brick, timeout, frame)
        launch["rss_ratio"] = launch["max_rank_peak_rss_bytes"] / mid_bytes
        cached = list((d / "cache").glob("*.h5"))
        launch["cache_identical"] = (
            len(cached) == 1 and cached[0].read_bytes() == files["in_memory"]
        )
        mid["streaming_identical"] = files["streaming"] == files["in_memory"]
        mid["two_ranks_identical"] = files["two_ranks"] == files["in_memory"]
        mid["two_rank_wall_ratio"] = mid["two_ranks"]["wall_s"] / mid["streaming"]["wall_s"]
    out.update(big=big, mid=mid, launch_unprepared=launch, loadavg_after=list(os.getloadavg()))
    return out


def launch_unprepared(
    src: Path, cache: Path, workers: int, brick: int, timeout: float, frame: int | None = None
) -> dict:
    """The service (as ``launch`` starts it) on an unprepared input, up to its first frame.

    ``frame``: that frame's side in pixels (else the default view's).
    """
    t = time.perf_counter()
    env = {"NPR_CLUSTER_CACHE": str(cache)}
    svc = ServiceJob(src, workers, "--brick", str(brick), deadline_s=timeout, env=env)
    try:
        address = svc.wait_ready(timeout_s=timeout)
        with Client(address, timeout=timeout) as client:
            if frame is not None:
                client.set_view({"size": [frame, frame]}, patch=True)
            client.frame()
        first = time.perf_counter() - t
        peaks = {rank: peak_rss(pid) for rank, pid in ranks_of(svc.pid).items()}
    finally:
        if svc.proc.poll() is None:
            svc.stop()
    return {
        "first_frame_s": first,
        "rank_peak_rss_bytes": {str(k): v for k, v in sorted(peaks.items())},
        "max_rank_peak_rss_bytes": max(peaks.values()),
    }


def headlines(r: dict) -> list:
    big, mid, launch = r["big"], r["mid"], r["launch_unprepared"]
    where = f"{big['size']}^3 uint16 chunked HDF5 into {r['workers']} x {r['brick']}^3"
    scope = "" if big["size"] == 1024 else "; the bars are stated for 1024^3"
    mscope = "" if mid["size"] == 512 else "; the bars are stated for 512^3"
    return [
        *(
            Headline(
                name=f"out-of-core prep peak RSS {what}, {where}",
                value=big[run]["rss_ratio"],
                unit="x",
                baseline="input MB",
                baseline_value=big["input_bytes"] / 1e6,
                bar=f"<= {limit:g} x",
                passed=big[run]["rss_ratio"] <= limit,
                note=f"wall {big[run]['wall_s']:.0f} s" + scope,
            )
            for run, what, limit in (
                ("one_process", "/ input, one process", RSS_ONE),
                ("two_ranks", "per rank / input, mpiexec -n 2", RSS_RANK),
            )
        ),
        Headline(
            name=f"prep {mid['size']}^3: streaming and 2-rank files identical to in-memory",
            value=float(mid["streaming_identical"] and mid["two_ranks_identical"]),
            unit="bool",
            baseline="in-memory wall s",
            baseline_value=mid["in_memory"]["wall_s"],
            bar="== 1",
            passed=bool(mid["streaming_identical"] and mid["two_ranks_identical"]),
            note=f"in-memory RSS {mid['in_memory']['rss_ratio']:.2f} x input" + mscope,
        ),
        Headline(
            name=f"prep {mid['size']}^3 wall, mpiexec -n 2 / one process (streaming)",
            value=mid["two_rank_wall_ratio"],
            unit="x",
            baseline="one-process wall s",
            baseline_value=mid["streaming"]["wall_s"],
            bar=f"<= {WALL_RATIO:g} x",
            passed=mid["two_rank_wall_ratio"] <= WALL_RATIO,
            note="2 cores shared with other work: rerun on a quiet machine" + mscope,
        ),
        Headline(
            name=f"serve (as launch starts it) on unprepared {mid['size']}^3, {r['workers']} "
            "workers: largest rank peak RSS / input, at the first frame",
            value=launch["rss_ratio"],
            unit="x",
            baseline="first frame s",
            baseline_value=launch["first_frame_s"],
            bar=f"<= {RSS_RANK:g} x",
            passed=launch["rss_ratio"] <= RSS_RANK,
            note=f"cache file identical to in-memory prep: {launch['cache_identical']}" + mscope,
        ),
    ]
