"""Test harness: run ``npr-cluster serve`` under mpiexec without ever hanging.

``Service`` is a ``cluster.service.job.ServiceJob``: the service runs in its
own process group with a hard deadline; on teardown (or expiry) the group
gets SIGTERM, then SIGKILL. Output is collected by a reader thread so a full
pipe can never block the ranks.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from cluster.service.job import ROOT, ServiceJob, cpu_seconds

__all__ = ["MPIEXEC", "ROOT", "Service", "feature_style", "orbit_views", "render_offline"]

#: The mpich wheel's mpiexec; the tests skip when it is absent.
MPIEXEC = Path(sys.executable).parent / "mpiexec"


class Service(ServiceJob):
    """``mpiexec -n P+1 python -m cluster.cli serve VOLUME ...`` as a fixture.

    A ``cluster.service.job.ServiceJob`` with the tests' defaults (a small
    phantom, 16^3 bricks, a 240 s deadline), ``--log FILE`` and a way to find
    the rank processes.
    """

    def __init__(
        self,
        workers: int,
        volume: str = "builtin:phantom@24",
        brick: int = 16,
        extra: list[str] | None = None,
        env: dict[str, str] | None = None,
        deadline_s: float = 240.0,
        log: Path | None = None,
    ) -> None:
        options = ["--brick", str(brick)]
        if log is not None:
            options += ["--log", str(log)]
        options += extra or []
        super().__init__(volume, workers, *options, deadline_s=deadline_s, env=env)

    def wait_ready(self, timeout_s: float = 120.0, grace_s: float = 0.0) -> str:
        """The address; a service that is not ready in time is killed at once."""
        return super().wait_ready(timeout_s, grace_s)

    def rank_pids(self) -> list[int]:
        """The python rank processes (children that run cluster.cli serve)."""
        found = []
        for pid in self.pids():
            try:
                cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if b"cluster.service.owner" in cmdline[:3]:
                continue  # the owner watcher (cluster.service.owner) runs mpiexec
            if b"cluster.cli" in cmdline and not any(b"mpiexec" in c for c in cmdline[:3]):
                if not any(c.endswith(b"timeout") for c in cmdline[:1]):
                    found.append(pid)
        return found

    cpu_seconds = staticmethod(cpu_seconds)


@contextlib.contextmanager
def running(workers: int, volume: str = "builtin:phantom@24", brick: int = 16, **kw: Any
            ) -> Iterator[Service]:  # fmt: skip
    """A ready service for a test module's fixture; skips without mpiexec; stopped after."""
    from testkit import need

    if not MPIEXEC.is_file():
        need("mpi", "no mpiexec beside this Python")
    svc = Service(workers, volume, brick, **kw)
    try:
        svc.wait_ready()
        yield svc
    finally:
        if svc.proc.poll() is None:
            svc.stop()


def feature_style(value_range: list[float]) -> dict[str, Any]:
    """A style that exercises every feature on the phantom."""
    lo, hi = value_range
    span = hi - lo
    return {
        "background": [0.9, 0.95, 1.0],
        "depth_cue": {"enabled": True},
        "sets": [
            {
                "transfer": {
                    "space": "value",
                    "points": [
                        [lo, 0, 0, 0, 0],
                        [lo + 0.25 * span, 0.9, 0.6, 0.4, 0.0],
                        [lo + 0.5 * span, 0.9, 0.7, 0.5, 0.5],
                        [hi, 1.0, 1.0, 0.9, 0.9],
                    ],
                },
                "tone": {"enabled": True},
                "silhouette": {"enabled": True, "width": 0.3, "fade": 0.2},
                "specular": {"enabled": True},
            }
        ],
    }


def render_offline(source: Any, view: dict[str, Any], style: dict[str, Any]) -> np.ndarray:
    """The frame as ``npr-cluster render`` makes it (its OfflineRenderer), RGB8.

    ``source`` is a prepared file's path, or an open ``OfflineRenderer`` of one
    (a test that renders many frames of one file opens it once).
    """
    from cluster.offline import OfflineRenderer
    from cluster.protocol.pixels import to_rgb8
    from cluster.style import Style, View

    st, vw = Style.from_dict(style), View.from_dict(view)
    if isinstance(source, OfflineRenderer):
        image, palettes = source.render(st, vw)
    else:
        with OfflineRenderer(source) as offline:
            image, palettes = offline.render(st, vw)
    return to_rgb8(image, palettes.background)


def orbit_views(size: tuple[int, int]) -> list[dict[str, Any]]:
    """Views along +-x, +-y, +-z (every split axis from both sides) and two obliques."""
    views = []
    for axis in range(3):
        for sign in (1, -1):
            eye = [0.0, 0.0, 0.0]
            eye[axis] = 3.0 * sign
            up = [0.0, 0.0, 1.0] if axis == 1 else [0.0, 1.0, 0.0]
            views.append({"eye": eye, "up": up, "size": list(size)})
    views.append({"eye": [1.7, 1.2, 2.1], "size": list(size)})
    views.append(
        {"eye": [-1.5, -2.0, -1.4], "projection": "perspective", "fov_y": 28, "size": list(size)}
    )
    return views
