"""cluster.service.job: the process-group child used by the launcher, benchmarks and tests.

Small shell children stand in for the service: they print, ignore SIGTERM,
start grandchildren or exit early, so each path of ``wait_for`` / ``stop``
is taken without MPI.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from cluster.service.job import Job, cpu_seconds, descendants, serve_command

pytestmark = pytest.mark.timeout(60)


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # A zombie still answers kill(0); it has exited all the same.
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()[0] == "Z"


def test_wait_for_gives_the_first_match_and_stop_is_idempotent():
    with Job(["sh", "-c", "echo one; echo 'port 41'; echo 'port 42'; sleep 30"]) as job:
        m = job.wait_for(r"port (\d+)", 10)
        assert m.group(1) == "41"
        assert job.lines[:2] == ["one", "port 41"]
        assert job.output.startswith("one\nport 41")
        rc = job.stop(5)
        assert rc != 0  # ended by SIGTERM, not finished
        assert job.stop() == rc and job.proc.returncode == rc
    assert job.proc.returncode == rc


def test_exit_without_match_names_status_and_output():
    job = Job(["sh", "-c", "echo first; echo last words; exit 3"], name="child")
    with pytest.raises(RuntimeError) as info:
        job.wait_for("never printed", 10)
    text = str(info.value)
    assert "child exited (3)" in text and "last words" in text and "never printed" in text
    assert job.proc.returncode == 3


def test_line_printed_just_before_exit_is_still_found():
    job = Job(["sh", "-c", "echo ready at 7; exit 0"])
    time.sleep(0.5)  # the child has exited before anyone looks
    assert job.wait_for(r"ready at (\d)", 5).group(1) == "7"
    assert job.stop() == 0


def test_wait_gives_the_status_once_all_output_is_read():
    job = Job(["sh", "-c", "sleep 0.3; for i in 1 2 3; do echo line $i; done; exit 5"])
    with pytest.raises(subprocess.TimeoutExpired):
        job.wait(0.05)
    assert job.wait(10) == 5
    assert job.lines == ["line 1", "line 2", "line 3"]


def test_timeout_kills_a_child_that_ignores_sigterm_and_its_children():
    # The shell ignores TERM and starts a grandchild that ignores it too.
    script = "trap '' TERM; sh -c \"trap '' TERM; sleep 30\" & echo started; wait"
    job = Job(["sh", "-c", script])
    job.wait_for("started", 10)
    pids = job.pids()
    assert job.pid in pids and len(pids) >= 3  # timeout, sh, sh, sleep
    with pytest.raises(RuntimeError, match=r"no line matching 'nothing' within 0.3 s"):
        job.wait_for("nothing", 0.3, grace_s=0.5)
    assert job.proc.returncode is not None
    deadline = time.monotonic() + 5
    while not all(gone(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert all(gone(p) for p in pids), [p for p in pids if not gone(p)]


def test_deadline_kills_the_job():
    job = Job(["sleep", "30"], deadline_s=1)
    assert job.proc.wait(timeout=10) != 0
    assert job.stop() == job.proc.returncode


def test_env_and_cwd_reach_the_child(tmp_path):
    cmd = ["sh", "-c", "echo $JOB_TEST_VALUE; pwd -P"]
    job = Job(cmd, env={"JOB_TEST_VALUE": "x42"}, cwd=tmp_path)
    assert job.wait_for("x42", 10)
    assert job.wait(10) == 0  # it ends by itself (a stop could land before its last line)
    assert job.lines[1] == str(tmp_path.resolve())


def test_bad_arguments():
    with pytest.raises(ValueError, match="deadline_s"):
        Job(["true"], deadline_s=0)
    with pytest.raises(ValueError, match="empty"):
        Job([])
    with pytest.raises(ValueError, match="workers"):
        serve_command("builtin:phantom", 0)


def test_serve_command_line():
    cmd = serve_command("vol.h5", 3, "--brick", "16", bind="tcp://127.0.0.1:5555", mpiexec="sh")
    assert cmd[1:] == [
        *("-n", "4", sys.executable, "-m", "cluster.cli", "serve", "vol.h5"),
        *("--bind", "tcp://127.0.0.1:5555", "--brick", "16"),
    ]
    assert os.path.basename(cmd[0]) == "sh"


def test_descendants_and_cpu_seconds_of_this_process():
    with Job(["sh", "-c", "sleep 30 & echo up; wait"]) as job:
        job.wait_for("up", 10)
        below = descendants(os.getpid())
        assert set(job.pids()) <= set(below) and job.pid in below
        busy = time.process_time()
        while time.process_time() - busy < 0.2:
            pass
        assert cpu_seconds([os.getpid()]) >= 0.2
