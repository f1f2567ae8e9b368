"""The 2-D histogram of a prepared volume: texels per (scalar index, magnitude byte).

::

    each brick, as the writer writes it --interior texels--> (256, 256) counts
    summed over the bricks --> meta/histogram2d of the prepared file
    counts --gradient rows binned, log scaled, one byte each--> the hello's histogram2d

Only a brick's interior texels count (its one ghost texel beyond each face
belongs to the neighbour), so each texel of the volume counts once; with
``--brick native`` the interior texels are the input's voxels. The 2-D
transfer functions of cluster.style classify the same two bytes, so the
histogram shows what they select. A file prepared without it is read brick
by brick on open (:func:`joint_histogram`).
"""

from __future__ import annotations

import base64
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Protocol

import numpy as np

from .types import Brick, VolumeMeta

#: Bins per axis of the stored histogram: every scalar index and magnitude byte.
JOINT_BINS = 256
#: Gradient rows of the compact form a client gets (four magnitude bytes each).
COMPACT_GRADIENT_BINS = 64
#: Texels per counting slab of :func:`brick_joint`.
CHUNK_TEXELS = 1 << 20
#: The stored dataset (docs/format.md).
DATASET = "histogram2d"


class _Bricks(Protocol):
    meta: VolumeMeta

    def brick(self, i: int) -> Brick: ...


def brick_joint(scalar: np.ndarray, magnitude: np.ndarray) -> np.ndarray:
    """(256, 256) int64 counts of (scalar index, magnitude byte) over a brick's interior.

    Counted a slab of about :data:`CHUNK_TEXELS` at a time (np.bincount widens its
    input to int64: small slabs stay in cache, 1.8x faster on a 256^3 brick).
    """
    core = (slice(1, -1),) * 3
    s, m = scalar[core], magnitude[core]
    plane = max(1, s.shape[1] * s.shape[2])
    rows = max(1, CHUNK_TEXELS // plane)
    counts = np.zeros(JOINT_BINS * JOINT_BINS, dtype=np.int64)
    for z in range(0, s.shape[0], rows):
        key = (np.asarray(s[z : z + rows], dtype=np.uint16) << 8) | m[z : z + rows]
        counts += np.bincount(key.ravel(), minlength=JOINT_BINS * JOINT_BINS)
    return counts.reshape(JOINT_BINS, JOINT_BINS)


def of_brick(brick: Brick) -> np.ndarray:
    """:func:`brick_joint` of a brick's texels."""
    return brick_joint(brick.scalar, brick.magnitude)


def zero_counts() -> np.ndarray:
    """(256, 256) int64 zeros, to sum bricks' counts into (:func:`counted`)."""
    return np.zeros((JOINT_BINS, JOINT_BINS), dtype=np.int64)


def counted(bricks: Iterable[Brick], total: np.ndarray) -> Iterator[Brick]:
    """``bricks`` passed through, each one's :func:`of_brick` added to ``total`` as it passes.

    The sum a writer stores as ``meta/histogram2d``. No brick is held here while
    the next one is computed, so a writer's ``del brick`` frees it.
    """
    for brick in bricks:
        total += of_brick(brick)
        yield brick
        del brick


def joint_histogram(source: _Bricks, tick: Callable[[int, int], None] | None = None) -> np.ndarray:
    """The volume's (256, 256) counts: the file's, else summed over its bricks (read in turn).

    Stores the result in ``source.meta.histogram2d`` so it is computed once.
    """
    meta = source.meta
    if meta.histogram2d is not None:
        return meta.histogram2d
    total = zero_counts()
    for i in range(meta.workers):
        total += of_brick(source.brick(i))
        if tick is not None:
            tick(i + 1, meta.workers)
    meta.histogram2d = total
    return total


def compact(counts: np.ndarray, gradient_bins: int = COMPACT_GRADIENT_BINS) -> dict[str, Any]:
    """The hello's ``histogram2d`` map (docs/protocol.md): log-scaled bytes, base64.

    ``log`` holds ``gradient_bins`` rows of 256 bytes, row 0 the lowest
    gradient; byte = ``round(255 * log1p(c) / log1p(max))``, at least 1
    where ``c > 0``.
    """
    counts = np.asarray(counts, dtype=np.int64)
    if counts.shape != (JOINT_BINS, JOINT_BINS) or JOINT_BINS % gradient_bins:
        raise ValueError(f"need (256, 256) counts and a divisor of 256, got {counts.shape}")
    grouped = counts.reshape(JOINT_BINS, gradient_bins, JOINT_BINS // gradient_bins).sum(axis=2)
    rows = grouped.T  # (gradient bin, scalar index)
    top = int(rows.max())
    scaled = np.zeros(rows.shape, dtype=np.uint8)
    if top > 0:
        level = np.rint(255.0 * np.log1p(rows) / np.log1p(top))
        scaled = np.where(rows > 0, np.maximum(level, 1), 0).astype(np.uint8)
    return {
        "value_bins": JOINT_BINS,
        "gradient_bins": int(gradient_bins),
        "space": "index",
        "gradient_range": [0.0, 1.0],
        "max": top,
        "total": int(counts.sum()),
        "log": base64.b64encode(scaled.tobytes()).decode("ascii"),
    }


def decode(info: dict[str, Any]) -> np.ndarray:
    """A ``histogram2d`` map -> (gradient_bins, value_bins) uint8 log levels (row 0 lowest)."""
    shape = (int(info["gradient_bins"]), int(info["value_bins"]))
    data = np.frombuffer(base64.b64decode(info["log"]), dtype=np.uint8)
    if data.size != shape[0] * shape[1]:
        raise ValueError(f"histogram2d.log holds {data.size} bytes, expected {shape[0] * shape[1]}")
    return data.reshape(shape)
