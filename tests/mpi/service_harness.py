"""Test harness: run ``npr-cluster serve`` under mpiexec without ever hanging.

The service runs in its own process group with a hard deadline; on teardown
(or expiry) the group gets SIGTERM, then SIGKILL. Output is collected by a
reader thread so a full pipe can never block the ranks.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
MPIEXEC = Path(sys.executable).parent / "mpiexec"
LISTEN = re.compile(r"listening on (tcp://\S+)")
CLK_TCK = os.sysconf("SC_CLK_TCK")


class Service:
    """``mpiexec -n P+1 python -m cluster.cli serve VOLUME ...`` as a fixture."""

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
        self.workers = workers
        cmd = [str(MPIEXEC), "-n", str(workers + 1), sys.executable, "-m", "cluster.cli"]
        cmd += ["serve", volume, "--bind", "tcp://127.0.0.1:0", "--brick", str(brick)]
        if log is not None:
            cmd += ["--log", str(log)]
        cmd += extra or []
        full_env = dict(os.environ)
        full_env.setdefault("LP_NUM_THREADS", "1")
        full_env.update(env or {})
        self.lines: list[str] = []
        self.started = time.monotonic()
        self.proc = subprocess.Popen(
            ["timeout", "-s", "KILL", str(int(deadline_s)), *cmd],
            cwd=ROOT,
            env=full_env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.address: str | None = None

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def output(self) -> str:
        return "\n".join(self.lines)

    def wait_ready(self, timeout: float = 120.0) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in list(self.lines):
                m = LISTEN.search(line)
                if m:
                    self.address = m.group(1)
                    return self.address
            if self.proc.poll() is not None:
                raise RuntimeError(f"service exited ({self.proc.returncode}):\n{self.output}")
            time.sleep(0.05)
        self.kill()
        raise RuntimeError(f"service not ready after {timeout} s:\n{self.output}")

    def pids(self) -> list[int]:
        """Every live process below ours (mpiexec, its proxy, the ranks)."""
        children: dict[int, list[int]] = {}
        for entry in os.listdir("/proc"):
            if not entry.isdigit():
                continue
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            children.setdefault(ppid, []).append(int(entry))
        out, todo = [], [self.proc.pid]
        while todo:
            pid = todo.pop()
            out.append(pid)
            todo.extend(children.get(pid, []))
        return out

    def rank_pids(self) -> list[int]:
        """The python rank processes (children that run cluster.cli serve)."""
        found = []
        for pid in self.pids():
            try:
                cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if b"cluster.cli" in cmdline and not any(b"mpiexec" in c for c in cmdline[:3]):
                if not any(c.endswith(b"timeout") for c in cmdline[:1]):
                    found.append(pid)
        return found

    @staticmethod
    def cpu_seconds(pids: list[int]) -> float:
        total = 0
        for pid in pids:
            try:
                fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            total += int(fields[11]) + int(fields[12])  # utime + stime
        return total / CLK_TCK

    def stop(self, timeout: float = 20.0) -> int:
        """SIGTERM to mpiexec (forwarded to the ranks); kill the group on expiry."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)  # `timeout` forwards it to mpiexec
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.kill()
        self._reader.join(timeout=5)
        return self.proc.returncode

    def kill(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait(timeout=10)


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


def render_offline(path: str | Path, view: dict[str, Any], style: dict[str, Any]) -> np.ndarray:
    """The frame rendered in this process: all bricks, serial compositing, RGB8."""
    from cluster.compositing import composite_serial, visibility_order
    from cluster.host.encode import to_rgb8
    from cluster.node import BrickRenderer, create_context
    from cluster.style import Camera, Style, View, build_palettes
    from cluster.volume import open_prepared

    st, vw = Style.from_dict(style), View.from_dict(view)
    camera = Camera.from_view(vw)
    ctx = create_context()
    images = {}
    try:
        with open_prepared(path) as pf:
            meta = pf.meta
            palettes = build_palettes(st, vw, meta, camera)
            for i in range(meta.workers):
                with BrickRenderer(pf.brick(i), meta, ctx) as renderer:
                    images[i] = renderer.render(palettes, camera)
        image = composite_serial(images, visibility_order(meta.tree, camera))
    finally:
        ctx.release()
    return to_rgb8(image.to_full(), st.background)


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
