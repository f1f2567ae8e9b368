"""One rank of a parallel prep whose input fails to read inside bricks on rank FAIL.

Usage: prep_bad_brick.py OUT FAIL. The statistics (whole-plane reads) work; any
3-D region read on rank FAIL raises OSError, as a bad sector under that rank's
brick would. Prints what ``npr-cluster prep`` prints; exits as it does.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from mpi4py import MPI

from cluster.errors import UserError
from cluster.service.mpi_prep import RankFailed, prepare_parallel
from cluster.volume.types import Volume


class BadRegions:
    """Array-like storage: slices of whole planes read; 3-D regions fail on one rank."""

    def __init__(self, data: np.ndarray, fail: bool) -> None:
        self.data, self.fail = data, fail
        self.shape, self.dtype, self.ndim = data.shape, data.dtype, data.ndim

    def __getitem__(self, key: Any) -> np.ndarray:
        if self.fail and isinstance(key, tuple) and len(key) == 3:
            raise OSError("simulated bad sector")
        return self.data[key]


def main() -> int:
    out, fail = sys.argv[1], int(sys.argv[2])
    rng = np.random.default_rng(2)
    data = (rng.normal(size=(20, 17, 23)) * 200 + 900).astype(np.uint16)
    storage: Any = BadRegions(data, MPI.COMM_WORLD.Get_rank() == fail)
    volume = Volume(storage, (1.0, 1.0, 1.0), "bad", "bad-storage")
    try:
        prepare_parallel("bad-storage", out, 5, 16, progress=False, opener=lambda: volume)
    except RankFailed:
        return 2
    except UserError as exc:
        print(f"npr-cluster: {exc}", file=sys.stderr, flush=True)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
