"""MPIWorkers.abort: MPI_Abort only where MPI allows the calling thread to call it."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# Run apart from pytest: importing mpi4py.MPI would initialise MPI in this process.
PROBE = textwrap.dedent(
    """
    import os, sys, threading, types
    import mpi4py
    mpi4py.rc.initialize = False  # no MPI_Init: the MPI calls below are all stand-ins
    from cluster.service import mpi_workers

    calls = []

    class World:
        def Get_size(self):
            return 3

        def Abort(self, status):
            calls.append(("Abort", status))
            raise SystemExit(0)  # the real Abort does not return

    def fake_exit(status):
        calls.append(("_exit", status))
        raise SystemExit(0)

    level = int(sys.argv[1])
    mpi_workers.MPI = types.SimpleNamespace(Query_thread=lambda: level, THREAD_MULTIPLE=3)
    mpi_workers.os._exit = fake_exit
    workers = mpi_workers.MPIWorkers(World())

    def from_thread():
        try:
            workers.abort(1)
        except SystemExit:
            pass

    t = threading.Thread(target=from_thread)
    t.start()
    t.join()
    try:
        workers.abort(4)  # the main thread may always call MPI
    except SystemExit:
        pass
    print(calls)
    """
)


@pytest.mark.parametrize(
    ("level", "thread_call"),
    [(3, ("Abort", 1)), (2, ("_exit", 1)), (0, ("_exit", 1))],
    ids=["multiple", "serialized", "single"],
)
def test_abort_from_a_thread_respects_the_mpi_thread_level(level, thread_call):
    run = subprocess.run(
        [sys.executable, "-c", PROBE, str(level)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == str([thread_call, ("Abort", 4)])
