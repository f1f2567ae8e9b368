"""A service ends with its owner (cluster.service.owner): the process that
started it is killed with SIGKILL, and within 10 s nothing it started is left.

The processes are found from the tree below the job (``Job.pids()``, read
before the kill): mpiexec starts hydra's proxy and the ranks in sessions of
their own, so a process-group or session check would miss them.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from cluster.service.job import descendants
from testkit import need, wait_until

pytestmark = pytest.mark.timeout(120)

MPIEXEC = Path(sys.executable).parent / "mpiexec"


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def owner_process(body: str) -> subprocess.Popen[str]:
    """A Python child that runs ``body`` (which prints one JSON line of pids), then sleeps."""
    code = textwrap.dedent(body) + "\nimport time\nwhile True: time.sleep(1)\n"
    return subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, start_new_session=True
    )


def pids_then_kill(owner: subprocess.Popen[str]) -> list[int]:
    """Read the owner's JSON line of pids, SIGKILL the owner; the pids."""
    assert owner.stdout is not None
    line = owner.stdout.readline()
    assert line, f"the owner exited ({owner.wait()}) before printing its service's pids"
    pids = [int(p) for p in json.loads(line)]
    assert pids and all(alive(p) for p in pids)
    os.kill(owner.pid, signal.SIGKILL)
    owner.wait(10)
    return pids


# A stand-in for mpiexec: a child in a session of its own (as hydra starts its
# proxy) that ignores SIGTERM, so only the final SIGKILL of the tree ends it.
FAKE_MPIEXEC = """#!/bin/sh
setsid sh -c "trap '' TERM; sleep 300" &
echo "$$" > "$1"
wait
"""


def test_a_job_ends_within_seconds_of_its_owner_killed(tmp_path):
    script = tmp_path / "fake.sh"
    script.write_text(FAKE_MPIEXEC)
    script.chmod(0o755)
    pidfile = tmp_path / "pid"
    owner = owner_process(
        f"""
        import json, time
        from pathlib import Path
        from cluster.service.job import Job
        job = Job([{str(script)!r}, {str(pidfile)!r}], deadline_s=600)
        while not Path({str(pidfile)!r}).is_file() or len(job.pids()) < 5:
            time.sleep(0.05)
        print(json.dumps(job.pids()), flush=True)
        """
    )
    pids = pids_then_kill(owner)
    t0 = time.monotonic()
    assert wait_until(lambda: not any(alive(p) for p in pids), 10), [p for p in pids if alive(p)]
    print(f"job gone {time.monotonic() - t0:.1f} s after its owner's SIGKILL")


def test_a_detached_job_outlives_its_owner(tmp_path):
    owner = owner_process(
        """
        import json, time
        from cluster.service.job import Job
        job = Job(["sleep", "300"], deadline_s=600, detach=True)
        while len(job.pids()) < 2:
            time.sleep(0.05)
        print(json.dumps(job.pids()), flush=True)
        """
    )
    pids = pids_then_kill(owner)
    try:
        # A watcher would act within its tick (0.2 s) of the owner's end.
        assert not wait_until(lambda: not all(alive(p) for p in pids), 1.0)
    finally:
        os.killpg(pids[0], signal.SIGKILL)
    assert wait_until(lambda: not any(alive(p) for p in pids), 10)


def test_npr_cluster_launch_killed_takes_its_service_along(tmp_path):
    script = tmp_path / "fake.sh"
    script.write_text(FAKE_MPIEXEC.replace('"$1"', str(tmp_path / "pid")))
    script.chmod(0o755)
    cmd = [sys.executable, "-m", "cluster.cli", "launch", "--workers", "1", "--mpiexec"]
    launch = subprocess.Popen([*cmd, str(script)], stdout=subprocess.DEVNULL)
    try:
        assert wait_until(lambda: (tmp_path / "pid").is_file(), 30)
        assert wait_until(lambda: len(descendants(launch.pid)) >= 5, 10)
        pids = [p for p in descendants(launch.pid) if p != launch.pid]
    finally:
        launch.kill()
        launch.wait(10)
    assert wait_until(lambda: not any(alive(p) for p in pids), 10), [p for p in pids if alive(p)]


def test_cluster_launch_service_ends_when_its_python_is_killed():
    """The issue's case: the kernel that called cluster.launch dies with SIGKILL."""
    if not MPIEXEC.is_file():
        need("mpi", "no mpiexec beside this Python")
    owner = owner_process(
        """
        import json
        import cluster
        service = cluster.launch(
            "builtin:phantom@24", workers=2, brick=16, backend="cpu", progress=False
        )
        print(json.dumps(service.job.pids()), flush=True)
        """
    )
    pids = pids_then_kill(owner)
    assert len(pids) >= 6  # timeout, watcher, mpiexec, proxy, 3 ranks
    t0 = time.monotonic()
    assert wait_until(lambda: not any(alive(p) for p in pids), 10), [p for p in pids if alive(p)]
    print(f"service gone {time.monotonic() - t0:.1f} s after its owner's SIGKILL")
