"""``npr-cluster serve``'s options and the checks that need no volume and no MPI.

Shared by ``serve`` (every rank), ``launch`` and :func:`cluster.launch`, which
reject bad options before anything starts; importing this module starts no MPI
and loads no renderer.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from cluster.compositing import STRATEGIES
from cluster.errors import UserError, check_writable
from cluster.host.policy import DEFAULT_FPS, MAX_FPS
from cluster.style import check_style_arg, load_view
from cluster.style.session import volume_id
from cluster.volume.bricksize import (
    DEFAULT_MEMORY,
    BrickSpec,
    brick_count,
    brick_size,
    requested,
)
from cluster.volume.joint import compact

#: Brick renderers a worker can use (``cluster.node.BACKENDS``; not imported
#: here: rank 0 never loads GL).
BACKENDS = ("auto", "gl", "cpu")
#: Steps of a time series each worker holds ahead of the one shown (--prefetch).
DEFAULT_PREFETCH = 4
MAX_PREFETCH = 64


@dataclass
class ServeOptions:
    volume: str
    bind: str
    strategy: str = "binary-swap"
    log: str | None = None
    brick: int | str = 256
    style: str | None = None
    view: str | None = None
    keys: str | None = None
    insecure: bool = False
    state: str | None = None
    frame_timeout: float | None = None
    interactive_fps: float = DEFAULT_FPS
    backend: str = "auto"
    memory_per_worker: str = DEFAULT_MEMORY
    prefetch: int = DEFAULT_PREFETCH
    bricks: int | None = None
    draft_levels: bool = False

    @classmethod
    def from_namespace(cls, ns: Any) -> ServeOptions:
        return cls(**{f.name: getattr(ns, f.name) for f in fields(cls)})

    def brick_spec(self) -> BrickSpec:
        """``--brick`` with ``--memory-per-worker``, checked (``N`` as a plain int); UserError."""
        return requested(brick_size(self.brick, str(self.memory_per_worker)))

    def brick_count(self, workers: int) -> int | None:
        """``--bricks`` checked against ``workers`` (None: one brick per worker); UserError."""
        if self.bricks is None:
            return None
        if not isinstance(self.bricks, int) or isinstance(self.bricks, bool):
            raise UserError(f"--bricks must be a whole number of bricks, got {self.bricks!r}")
        return brick_count(workers, self.bricks)


def volume_info(meta: Any, name: str, times: Any = None) -> dict[str, Any]:
    """The ``volume`` map of the hello reply (plain lists and numbers).

    ``times``: a time series' physical time per step (``steps`` and ``times``
    in the map; a 3-D volume has one step at time 0).
    """

    def plain(value: Any) -> Any:
        if hasattr(value, "tolist"):
            return value.tolist()
        if isinstance(value, tuple | list):
            return [plain(v) for v in value]
        return value

    info: dict[str, Any] = {"name": str(getattr(meta, "name", "") or name)}
    for key in (
        "shape_zyx",
        "spacing_zyx",
        "value_range",
        "histogram",
        "histogram_edges",
        "index_histogram",
        "levels",
        "world_size_xyz",
        "dref",
        "radius",
        "workers",
        "brick",
    ):
        if hasattr(meta, key):
            info[key] = plain(getattr(meta, key))
    if hasattr(meta, "dtype"):
        info["dtype"] = str(meta.dtype)
    if getattr(meta, "histogram2d", None) is not None:  # docs/protocol.md#hello
        info["histogram2d"] = compact(meta.histogram2d)
    # What a session document records of the volume (cluster/style/session.py):
    # its fingerprint, and where serve found it (absolute, for render --session).
    info["source"] = str(Path(name).resolve()) if Path(name).exists() else name
    if "histogram" in info and "dtype" in info:
        info["id"] = volume_id(info)
    times = [0.0] if times is None else [float(t) for t in times]
    info["steps"], info["times"] = len(times), times
    return info


def check_options(opts: ServeOptions) -> None:
    """Everything that can be rejected without reading the volume (fail fast)."""
    opts.brick_spec()
    if opts.strategy not in STRATEGIES:
        raise UserError(f"--strategy must be one of {', '.join(STRATEGIES)}, got {opts.strategy!r}")
    if opts.backend not in BACKENDS:
        raise UserError(f"--backend must be one of {', '.join(BACKENDS)}, got {opts.backend!r}")
    if not isinstance(opts.prefetch, int) or not 1 <= opts.prefetch <= MAX_PREFETCH:
        raise UserError(
            f"--prefetch must be a whole number of steps in [1, {MAX_PREFETCH}], "
            f"got {opts.prefetch!r}"
        )
    if opts.frame_timeout is not None and not opts.frame_timeout > 0:
        raise UserError(f"--frame-timeout must be a positive number, got {opts.frame_timeout}")
    if not 0 <= opts.interactive_fps <= MAX_FPS:  # also refuses nan
        fps = opts.interactive_fps
        raise UserError(f"--interactive-fps must be in [0, {MAX_FPS:g}], got {fps}")
    check_style_arg(opts.style)
    load_view(opts.view)
    if opts.state:
        check_writable(opts.state, "--state")
