"""Run under mpiexec: bcast_command delivers small and large commands intact.

Prints one line ``OK <messages>`` on rank 0 when every rank got every command.
"""

from __future__ import annotations

import sys

from mpi4py import MPI

from cluster.service import mpi


def main() -> int:
    comm = MPI.COMM_WORLD
    commands = [
        {"cmd": "frame", "seq": 1, "view": {"eye": [0, 0, 3]}},
        {"cmd": "frame", "seq": 2, "style": {"sets": [{"points": list(range(3000))}]}},
        {"cmd": "frame", "seq": 3, "blob": "x" * (mpi.INLINE_BYTES - 60)},  # at the edge
        {"cmd": "frame", "seq": 4, "blob": "y" * mpi.INLINE_BYTES},
        {"cmd": "shutdown"},
    ]
    ok = True
    for want in commands:
        got = mpi.bcast_command(comm, want if comm.rank == 0 else None, 0)
        ok &= got == want
    ok = comm.allreduce(ok, op=MPI.LAND)
    if comm.rank == 0:
        print("OK" if ok else "MISMATCH", len(commands), flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
