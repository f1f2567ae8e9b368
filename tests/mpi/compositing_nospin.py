"""A rank waiting inside compose() must sleep, not poll (run with 2 ranks).

Rank 1 starts compositing half a second late; rank 0, the gather root,
waits for it inside compose(). Rank 0 prints ``RESULT {json}`` with the CPU
and wall seconds it spent there.
"""

from __future__ import annotations

import json
import time

import numpy as np
from mpi4py import MPI

from cluster.compositing import SparseImage, compose

DELAY_S = 0.5


def main() -> None:
    comm = MPI.COMM_WORLD
    image = SparseImage.from_full(np.full((8, 8, 4), 0.25, np.float32))
    comm.Barrier()
    if comm.Get_rank() == 1:
        time.sleep(DELAY_S)
    cpu0, wall0 = time.process_time(), time.perf_counter()
    compose(comm, image, list(range(comm.Get_size())), "gather")
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    if comm.Get_rank() == 0:
        print("RESULT " + json.dumps({"cpu_s": cpu, "wall_s": wall}), flush=True)


if __name__ == "__main__":
    main()
