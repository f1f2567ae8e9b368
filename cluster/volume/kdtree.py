"""World transform and the k-d split of a volume into bricks (the tree's leaves).

Split rule (documented in docs/format.md): a node holding ``b > 1`` bricks is
cut across its longest *physical* axis (ties: x before y before z; an axis
needs at least 2 voxels to be cut). The tree is cut for ``P`` workers
(``P <= b`` at the root; ``P = b`` unless ``prep --bricks`` asks for more
leaves): a node of ``p > 1`` workers gives its lower side ``floor(p / 2)`` of
them and ``round(b * floor(p / 2) / p)`` of its bricks (at least one per
worker on each side); a node of one worker halves its bricks, the lower side
getting ``floor(b / 2)``. The cut falls on the voxel boundary nearest to
``lo + n * b_lower / b``. With one brick per worker that is ``floor(P / 2)``
workers below the cut at ``lo + n * floor(P/2) / P``. Bricks are numbered in
depth-first order, lower side first, so with one brick per worker brick i is
worker rank i + 1 (several per worker: cluster.compositing.assign_bricks).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cluster.errors import UserError


@dataclass(frozen=True)
class World:
    """Maps voxel coordinates of one volume to world space (docs/contract.md#conventions)."""

    shape_zyx: tuple[int, int, int]
    spacing_zyx: tuple[float, float, float]

    @property
    def shape_xyz(self) -> np.ndarray:
        return np.array(self.shape_zyx[::-1], dtype=np.int64)

    @property
    def spacing_xyz(self) -> np.ndarray:
        return np.array(self.spacing_zyx[::-1], dtype=np.float64)

    @property
    def physical_xyz(self) -> np.ndarray:
        return np.asarray(self.shape_xyz * self.spacing_xyz)

    @property
    def scale(self) -> float:
        """World units per physical unit (longest side -> 1)."""
        return float(1.0 / self.physical_xyz.max())

    @property
    def world_size_xyz(self) -> np.ndarray:
        return self.physical_xyz * self.scale

    @property
    def dref(self) -> float:
        return float(1.0 / self.shape_xyz[int(np.argmax(self.physical_xyz))])

    @property
    def radius(self) -> float:
        return float(np.linalg.norm(self.world_size_xyz) / 2.0)

    def boundary(self, axis_xyz: int, b: float) -> float:
        """World coordinate of voxel boundary ``b`` (0..n) along an xyz axis."""
        s = self.spacing_xyz[axis_xyz]
        return float((b * s - self.physical_xyz[axis_xyz] / 2.0) * self.scale)

    def to_voxel(self, axis_xyz: int, world: np.ndarray) -> np.ndarray:
        """Continuous voxel index (voxel centres are integers) of world coordinates."""
        s = self.spacing_xyz[axis_xyz]
        return np.asarray(
            (np.asarray(world) / self.scale + self.physical_xyz[axis_xyz] / 2.0) / s - 0.5
        )


def _lower_share(bricks: int, workers: int) -> tuple[int, int]:
    """``(bricks, workers)`` of a node's lower side (module docstring)."""
    if workers == 1:
        return bricks // 2, 1
    left_p = workers // 2
    left_b = int(np.floor(bricks * left_p / workers + 0.5))
    return min(max(left_b, left_p), bricks - (workers - left_p)), left_p


def kd_split(
    shape_zyx: tuple[int, int, int],
    spacing_zyx: tuple[float, float, float],
    workers: int,
    split_for: int | None = None,
) -> tuple[dict[str, Any], list[tuple[tuple[int, int, int], tuple[int, int, int]]]]:
    """Split into ``workers`` bricks; returns the tree and each brick's voxel range (zyx).

    ``split_for``: the worker count the tree is cut for (default: ``workers``,
    one brick each; at most ``workers``), so that each of them holds one
    subtree of about ``workers / split_for`` bricks.
    """
    if workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    plan = workers if split_for is None else split_for
    if not 1 <= plan <= workers:
        raise UserError(f"--bricks {workers} is fewer than --workers {plan}")
    world = World(tuple(shape_zyx), tuple(spacing_zyx))  # type: ignore[arg-type]
    boxes: list[tuple[tuple[int, int, int], tuple[int, int, int]]] = []

    def split(lo: list[int], hi: list[int], b: int, p: int) -> dict[str, Any]:
        if b == 1:
            boxes.append((tuple(lo), tuple(hi)))  # type: ignore[arg-type]
            return {"brick": len(boxes) - 1}
        n_xyz = [hi[2 - a] - lo[2 - a] for a in range(3)]
        ext = [n_xyz[a] * world.spacing_xyz[a] for a in range(3)]
        order = sorted((a for a in range(3) if n_xyz[a] >= 2), key=lambda a: (-ext[a], a))
        if not order:
            raise UserError(
                f"--workers {workers} is too many for a volume of shape (z, y, x) = "
                f"{tuple(shape_zyx)}: a brick would be empty"
            )
        axis = order[0]
        zyx = 2 - axis
        left_b, left_p = _lower_share(b, p)
        n = n_xyz[axis]
        cut = lo[zyx] + int(np.floor(n * left_b / b + 0.5))
        cut = min(max(cut, lo[zyx] + 1), hi[zyx] - 1)
        hi_left = list(hi)
        hi_left[zyx] = cut
        lo_right = list(lo)
        lo_right[zyx] = cut
        left = split(lo, hi_left, left_b, left_p)
        right = split(lo_right, hi, b - left_b, p - left_p if p > 1 else 1)
        return {"axis": axis, "pos": world.boundary(axis, cut), "left": left, "right": right}

    tree = split([0, 0, 0], list(shape_zyx), workers, plan)
    return tree, boxes


def world_box(
    world: World, lo_zyx: Sequence[int], hi_zyx: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """World box (lo_xyz, hi_xyz) of a half-open voxel range."""
    lo = np.array([world.boundary(a, lo_zyx[2 - a]) for a in range(3)])
    hi = np.array([world.boundary(a, hi_zyx[2 - a]) for a in range(3)])
    return lo, hi
