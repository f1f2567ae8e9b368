"""Texels per brick: a fixed ``N^3``, the input's own resolution, or the most a budget holds.

A brick owning ``n`` voxels along an axis gets ``t`` texels there: ``t - 2``
interior texels spread over its world box and one ghost texel on each side
(``cluster.volume.resample``). Three requests (``prep --brick``):

- ``N`` (an integer in ``[MIN_BRICK, MAX_BRICK]``): ``N`` texels along every
  axis of every brick, the input resampled to fit (the paper's 256^3);
- ``native``: ``t = n + 2`` along each axis, one texel per voxel (texel centres
  on voxel centres): bricks at the input's own resolution, non-cubic and
  non-power-of-two in general;
- ``auto``: native when the largest brick fits ``--memory-per-worker``, else
  every axis of every brick resampled by one common factor, the smallest that
  fits.

A worker holds :data:`BYTES_PER_TEXEL` bytes per texel (the brick's scalar,
direction and magnitude bytes as read, and the renderer's 4-byte packed
texel); a request whose largest brick needs more than the budget is refused.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from cluster.errors import UserError

from .cachefiles import human
from .fileformat import open_prepared
from .kdtree import kd_split

MIN_BRICK, MAX_BRICK = 8, 1024
GHOST = 1
"""Ghost texels on each side of a brick along every axis."""
BYTES_PER_TEXEL = 7
"""A worker's bytes per texel: three uint8 fields as read, plus a 4-byte packed texel."""
DEFAULT_MEMORY = "2G"
"""Default ``--memory-per-worker``: holds a 512^3 volume at full resolution on one
worker and a 1024^3 one on 8, and is the memory of one core of a common cluster node."""
MIN_INTERIOR = MIN_BRICK - 2 * GHOST
"""Interior texels per axis below which ``auto`` does not resample (nor fewer than the voxels)."""

_UNITS = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
_SIZE = re.compile(r"^\s*(\d+(?:\.\d*)?|\.\d+)\s*([KMGT]?)(?:i?B)?\s*$", re.IGNORECASE)
_AXES = "xyz"

Texels = tuple[int, int, int]


@dataclass(frozen=True)
class BrickSize:
    """A ``--brick`` request (``"native"``, ``"auto"`` or ``"N"``) and the worker budget (bytes)."""

    request: str
    memory: int

    @property
    def fixed(self) -> int | None:
        return int(self.request) if self.request.isdigit() else None

    def __str__(self) -> str:
        return self.request


BrickSpec = int | BrickSize
"""What the preparation takes: a plain ``N`` (no budget) or a :class:`BrickSize`."""


def parse_memory(text: str, option: str = "--memory-per-worker") -> int:
    """``2G``, ``512M``, ``1.5GiB``, ``4000000000`` (bytes; K, M, G, T are powers of 1024)."""
    m = _SIZE.match(str(text))
    if m is None or float(m.group(1)) <= 0:
        raise UserError(
            f"{option} must be a size such as 2G, 512M or 1500000000 (bytes), got {text!r}"
        )
    return int(float(m.group(1)) * _UNITS[m.group(2).upper()])


def parse_brick(text: str | int) -> str:
    """The ``--brick`` request as ``"native"``, ``"auto"`` or the digits of ``N``."""
    word = str(text).strip().lower()
    if word in ("native", "auto"):
        return word
    if not word.isdigit() or not MIN_BRICK <= int(word) <= MAX_BRICK:
        raise UserError(
            f"--brick must be native, auto or an integer in [{MIN_BRICK}, {MAX_BRICK}] "
            f"(2 texels per axis are ghosts), got {str(text)!r}"
        )
    return str(int(word))


def brick_size(brick: str | int, memory: str) -> BrickSize:
    """Checked ``--brick`` and ``--memory-per-worker``: what no split can change is refused here."""
    size = BrickSize(parse_brick(brick), parse_memory(memory))
    smallest = MIN_BRICK**3 * BYTES_PER_TEXEL
    if size.memory < smallest:
        raise UserError(
            f"--memory-per-worker {memory} fits no brick (the smallest, "
            f"{MIN_BRICK}^3 texels, needs {human(smallest)})"
        )
    n = size.fixed
    if n is not None and n**3 * BYTES_PER_TEXEL > size.memory:
        raise UserError(
            f"--brick {n} needs {human(n**3 * BYTES_PER_TEXEL)} per worker, "
            f"above --memory-per-worker {memory}"
        )
    return size


def requested(spec: BrickSpec) -> BrickSpec:
    """What the bricks depend on: ``N`` as a plain int (no budget), native and auto with theirs."""
    if isinstance(spec, BrickSize) and spec.fixed is not None:
        return spec.fixed
    return spec


def _request_of(meta: Any) -> str:
    """The ``--brick`` request a prepared file's meta records ("" when none)."""
    return str(getattr(meta, "brick_request", "") or "")


def spec_of(meta: Any) -> BrickSpec:
    """The request a prepared file's bricks were made for (``brick`` when it records none)."""
    request = _request_of(meta)
    if request in ("native", "auto"):
        memory = int(getattr(meta, "memory_per_worker", 0) or 0)
        return BrickSize(request, memory or parse_memory(DEFAULT_MEMORY))
    return int(meta.brick)


def _bytes(t: Texels) -> int:
    return math.prod(t) * BYTES_PER_TEXEL


def brick_texels(spec: BrickSpec, extents_zyx: Sequence[Sequence[int]]) -> list[Texels]:
    """Texels ``(z, y, x)`` of each brick from each brick's voxel extent ``(z, y, x)``."""
    spec = requested(spec)
    if not isinstance(spec, BrickSize):
        n = int(spec)
        return [(n, n, n) for _ in extents_zyx]
    native = [_scaled(e, 1.0) for e in extents_zyx]
    need = max(_bytes(t) for t in native)
    if need <= spec.memory:
        return native
    if spec.request == "native":
        raise UserError(
            f"--brick native needs {human(need)} ({need} bytes) per worker, above "
            f"--memory-per-worker ({spec.memory} bytes): give more workers, a larger budget "
            "or --brick auto"
        )
    return [_scaled(e, auto_factor(extents_zyx, spec.memory)) for e in extents_zyx]


def auto_factor(extents_zyx: Sequence[Sequence[int]], memory: int) -> float:
    """The smallest common factor (>= 1) whose resampled bricks all fit ``memory`` bytes.

    A brick's texel counts change only where ``n / factor`` crosses an integer,
    so the search runs over the factors ``n / k`` (``fits`` grows with the factor).
    """

    def fits(factor: float) -> bool:
        return max(_bytes(_scaled(e, factor)) for e in extents_zyx) <= memory

    if not fits(math.inf):
        raise UserError(f"--memory-per-worker ({human(memory)}) fits no brick of this split")
    steps = sorted({n / k for e in extents_zyx for n in e for k in range(1, n + 1)} | {1.0})
    cands = [f for f in steps if f >= 1.0] + [math.inf]
    lo, hi = 0, len(cands) - 1  # cands[hi] fits
    while lo < hi:
        mid = (lo + hi) // 2
        if fits(cands[mid]):
            hi = mid
        else:
            lo = mid + 1
    return cands[hi]


def _scaled(extent_zyx: Sequence[int], factor: float) -> Texels:
    """Texels for a voxel extent resampled ``factor``x (ghosts included)."""
    out = []
    for n in extent_zyx:
        floor = min(int(n), MIN_INTERIOR)
        out.append(max(floor, int(n / factor + 1e-9)) + 2 * GHOST)
    return (out[0], out[1], out[2])


def texels_zyx(meta: Any, info: dict[str, Any]) -> Texels:
    """One brick's texels ``(z, y, x)`` from the meta's brick record (``brick``^3 when absent)."""
    t = info.get("texels_zyx")
    if t is None:
        n = int(meta.brick)
        return (n, n, n)
    return (int(t[0]), int(t[1]), int(t[2]))


def resample_factors(meta: Any) -> tuple[float, float, float]:
    """Voxels per interior texel along x, y, z, the largest over the bricks (> 1: downsampled)."""
    worst = [0.0, 0.0, 0.0]
    for info in meta.bricks:
        t = texels_zyx(meta, info)
        for a in range(3):
            zyx = 2 - a
            n = int(info["voxel_hi_zyx"][zyx]) - int(info["voxel_lo_zyx"][zyx])
            worst[a] = max(worst[a], n / max(1, t[zyx] - 2 * GHOST))
    return (worst[0], worst[1], worst[2])


def _factor(f: float) -> str:
    return f"{f:.1f}" if f >= 1.05 else f"{f:.3f}"


def fit_label(meta: Any) -> str:
    """What the bricks were sized to: ``256^3 bricks``, ``2.0 GiB per worker (...)``."""
    request = _request_of(meta)
    if request == "auto":
        return f"{human(int(meta.memory_per_worker))} per worker (--memory-per-worker)"
    if request == "native":
        return "native bricks"
    return f"{int(meta.brick)}^3 bricks"


def resample_line(meta: Any) -> str | None:
    """One line naming each downsampled axis and its factor, or None at full resolution."""
    down = [(_AXES[a], _factor(f)) for a, f in enumerate(resample_factors(meta)) if f > 1 + 1e-9]
    if not down:
        return None
    axes = ", ".join(a for a, _ in down)
    factors = {f for _, f in down}
    by = f"{factors.pop()}x" if len(factors) == 1 else ", ".join(f"{f}x" for _, f in down)
    return (
        f"resampled {by} along {axes} to fit {fit_label(meta)}; "
        "--brick native keeps full resolution"
    )


def describe_bricks(meta: Any) -> str:
    """``3 bricks of 256^3`` or ``3 native bricks, up to 93 x 110 x 93 texels (x, y, z)``."""
    request = _request_of(meta)
    n = len(meta.bricks)
    if request in ("native", "auto"):
        ts = [texels_zyx(meta, b) for b in meta.bricks]
        big = max(ts, key=math.prod)
        shape = " x ".join(str(v) for v in big[::-1])
        return f"{n} {request} bricks, up to {shape} texels (x, y, z)"
    return f"{n} bricks of {int(meta.brick)}^3"


def brick_count(workers: int, bricks: int | None) -> int:
    """The k-d leaves ``--bricks`` asks for (default ``--workers``); UserError below it."""
    if bricks is None:
        return workers
    if bricks < workers:
        raise UserError(
            f"--bricks {bricks} is fewer than --workers {workers}: every worker needs a brick"
        )
    return bricks


def split_texels(
    spec: BrickSpec,
    shape_zyx: Sequence[int],
    spacing_zyx: Sequence[float],
    workers: int,
    split_for: int | None = None,
) -> list[Texels]:
    """Each brick's texels for the k-d split of a grid (refuses what the budget cannot hold).

    ``workers`` bricks, the tree cut for ``split_for`` workers (kd_split)."""
    _, boxes = kd_split(
        (int(shape_zyx[0]), int(shape_zyx[1]), int(shape_zyx[2])),
        (float(spacing_zyx[0]), float(spacing_zyx[1]), float(spacing_zyx[2])),
        workers,
        split_for,
    )
    return brick_texels(spec, [[h - lo for lo, h in zip(a, b, strict=True)] for a, b in boxes])


def report_prepared(path: str, note: str = "") -> None:
    """Prep's last lines (stderr): the resampling when there is any, then what was written."""
    with open_prepared(path) as pf:
        meta = pf.meta
    report_written(path, meta, f"{describe_bricks(meta)}{note}")


def report_written(path: str, meta: Any, what: str) -> None:
    """The resampling of the bricks when there is any, then ``wrote PATH (WHAT)`` (stderr)."""
    line = resample_line(meta)
    if line is not None:
        print(line, file=sys.stderr)
    print(f"wrote {path} ({what})", file=sys.stderr)
