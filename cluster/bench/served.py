"""The whole service under mpiexec, for the service-level suites (scaling, latency, gpu).

::

    resolve(volume, P)  --(prepared file, cached per P)-->  ServiceRun(path, P)
        mpiexec -n P+1 python -m cluster.cli serve PATH --bind tcp://127.0.0.1:PORT
        <-- cluster.client.Client: measure_orbit() / latency probes

The service runs in its own process group under a hard deadline; leaving the
``with`` block (or an error) sends SIGTERM (mpiexec forwards it, the host
shuts the workers down) and kills the group if it has not exited after a
grace period, so a benchmark never leaves ranks behind.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

from cluster.bench.report import spread
from cluster.protocol import messages as P
from cluster.service.job import GRACE_S, ROOT, ServiceJob, cpu_seconds
from cluster.service.launch import concrete_bind


def orbit_views(frames: int, size: int, distance: float = 3.0, elevation: float = 0.35) -> list:
    """A fixed orbit: ``frames`` eyes evenly spaced around the vertical axis.

    The same views for every configuration, so frame times compare like for
    like. ``elevation`` (radians) lifts the eye off the equator so no split
    plane is seen exactly edge-on.
    """
    views = []
    for i in range(frames):
        a = 2 * math.pi * (i + 0.5) / frames
        eye = [
            distance * math.cos(elevation) * math.sin(a),
            distance * math.sin(elevation),
            distance * math.cos(elevation) * math.cos(a),
        ]
        views.append({"eye": eye, "center": [0, 0, 0], "up": [0, 1, 0], "size": [size, size]})
    return views


class ServiceRun(ServiceJob):
    """``mpiexec -n P+1 ... serve PATH`` with ``LP_NUM_THREADS=threads`` per rank.

    A ``ServiceJob`` on a port chosen up front, with the repository first on
    ``PYTHONPATH``; entering the ``with`` block waits until it listens.
    ``options`` are further ``serve`` arguments (e.g. ``--interactive-fps 0``).
    """

    def __init__(
        self,
        path: str | Path,
        workers: int,
        threads: int = 1,
        strategy: str = "binary-swap",
        deadline_s: float = 1800.0,
        mpiexec: str | None = None,
        env: dict[str, str] | None = None,
        options: tuple[str, ...] = (),
    ) -> None:
        py_path = os.environ.get("PYTHONPATH")
        py_path = str(ROOT) + (os.pathsep + py_path if py_path else "")
        super().__init__(
            path,
            workers,
            "--strategy",
            strategy,
            *options,
            bind=concrete_bind("tcp://127.0.0.1:0"),
            mpiexec=mpiexec,
            threads=threads,
            deadline_s=deadline_s,
            env={"PYTHONPATH": py_path, **(env or {})},
        )
        self.threads = threads

    def wait_ready(self, timeout_s: float = 300.0, grace_s: float = GRACE_S) -> str:
        """The service's address once the host prints it; RuntimeError if it dies."""
        return super().wait_ready(timeout_s, grace_s)

    def cpu_seconds(self) -> float:
        """User + system CPU seconds of every live process of the job (ranks, mpiexec).

        On a shared machine the wall time depends on what else runs; the CPU
        time the job itself used per frame does not (much).
        """
        return cpu_seconds(self.pids())

    def __enter__(self) -> ServiceRun:
        self.wait_ready()
        return self


def stage_values(header: dict[str, Any]) -> dict[str, dict[str, float]]:
    """The ``{stage: {max, mean}}`` breakdown of a frame header, plus derived stages.

    ``exposed_composite`` is the part of the host's wait that is not the
    slowest renderer: ``host_gather - max(palette) - max(render)``. A rank's
    ``compose`` time (max over ranks) also holds the time it waited for a
    slower partner to finish rendering; this figure does not.
    """
    stats = {k: dict(v) for k, v in header.get("stats", {}).items()}

    def mx(name: str) -> float:
        return float(stats.get(name, {}).get("max", 0.0))

    if "host_gather" in stats:
        exposed = mx("host_gather") - mx("palette") - mx("render")
        stats["exposed_composite"] = {"max": max(0.0, exposed), "mean": max(0.0, exposed)}
    if "total" in stats and "host_gather" in stats:
        conv = max(0.0, mx("total") - mx("host_gather"))
        stats["host_convert"] = {"max": conv, "mean": conv}
    return stats


def measure_orbit(
    client: Any,
    views: list[dict[str, Any]],
    style: str | dict[str, Any],
    warmup: int = 1,
    encoding: str = "jpeg",
    cpu: Any = None,
) -> dict[str, Any]:
    """Set ``style``, render ``warmup`` frames, then one frame (one pass) per view.

    Per frame: the client's wall time of ``set_view`` + ``frame`` (what a
    user waits for) and the host's stage breakdown. Returns the raw frames
    and medians / min-max of each figure; with ``cpu`` (a callable giving the
    job's CPU seconds) also the CPU seconds the job used per frame and the
    load average around the orbit.
    """
    # One frame = one full-size, full-spacing pass (a plain frame request
    # waits for all of the style's refinement passes): the finest draft level
    # renders exactly what still pass 1 does.
    one_pass = {"quality": P.DRAFT, "ratio": 1.0, "spacing": 1.0}
    client.set_style(style)
    for view in views[:warmup]:
        client.set_view(view)
        client.request(P.FRAME, encoding=encoding, render=one_pass)
    frames = []
    load = os.getloadavg()[0]
    cpu0 = cpu() if cpu else None
    t_start = time.perf_counter()
    for view in views:
        t0 = time.perf_counter()
        reply = client.set_view(view)
        _, header = client.request(P.FRAME, encoding=encoding, render=one_pass)
        dt = time.perf_counter() - t0
        if header["version"] < reply["version"]:
            raise RuntimeError(f"frame shows version {header['version']} < {reply['version']}")
        frames.append({"frame_s": dt, "stages": stage_values(header)})
    elapsed = time.perf_counter() - t_start
    out = summarise(frames, elapsed)
    out["loadavg_1min"] = [load, os.getloadavg()[0]]
    if cpu0 is not None:
        out["cpu_s_per_frame"] = (cpu() - cpu0) / len(views)
    return out


def summarise(frames: list[dict[str, Any]], elapsed: float) -> dict[str, Any]:
    """Medians and min-max over frames of the frame time and of each stage's max."""
    names = sorted({name for f in frames for name in f["stages"]})
    stages = {}
    for name in names:
        vals = [f["stages"][name]["max"] for f in frames if name in f["stages"]]
        means = [f["stages"][name]["mean"] for f in frames if name in f["stages"]]
        stages[name] = {"max": spread(vals), "mean": spread(means)}
    frame = spread([f["frame_s"] for f in frames])
    return {
        "frames": frames,
        "elapsed_s": elapsed,
        "fps": len(frames) / elapsed if elapsed > 0 else 0.0,
        "fps_median": 1.0 / frame["median"] if frame["median"] > 0 else 0.0,
        "frame_s": frame,
        "stages": stages,
    }
