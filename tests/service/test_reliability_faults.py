"""Faults: killed ranks, damaged prepared files, and --state across restarts.

- SIGKILL of a worker: the job exits non-zero within 10 s, no process of the
  job remains; under ``launch`` the launcher reports it and exits non-zero.
- Damaged inputs through ``serve`` under mpiexec (truncated, bytes flipped in
  the bricks, not HDF5, another format version, another worker count with
  its input gone): exit status 2, one line, no traceback, every rank gone.
- ``serve --state FILE`` resumes the view and style after a restart; a
  damaged state file gives a warning and the defaults.
- The watchdog notices a vanished local worker and an overlong frame.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cluster.service.job import LISTEN, Job
from testkit import need
from testkit.services import MPIEXEC, ROOT, Service

pytestmark = [pytest.mark.mpi, pytest.mark.slow, pytest.mark.timeout(240)]

VOLUME = "builtin:phantom@24"
EXIT_WITHIN_S = 10.0


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    if not MPIEXEC.is_file():
        need("mpi", "no mpiexec beside this Python")
    return tmp_path_factory.mktemp("npr-cache")


def alive(pids):
    from cluster.host.liveness import process_alive

    return [p for p in pids if process_alive(p)]


def wait_gone(pids, timeout=10.0):
    deadline = time.monotonic() + timeout
    while alive(pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    return alive(pids)


@pytest.mark.gl
def test_sigkill_of_a_worker_ends_the_job(cache):
    from cluster.bench.soak import ranks_of
    from cluster.client import Client

    svc = Service(2, VOLUME, 16, env={"NPR_CLUSTER_CACHE": str(cache)})
    try:
        svc.wait_ready()
        with Client(svc.address, timeout=30) as c:
            c.set_view({"size": [16, 16]})
            c.frame("raw")
        everything = svc.pids()
        ranks = ranks_of(svc.proc.pid)
        assert sorted(ranks) == [0, 1, 2]
        t0 = time.monotonic()
        os.kill(ranks[2], signal.SIGKILL)
        rc = svc.proc.wait(timeout=30)
        waited = time.monotonic() - t0
        svc.wait(5)  # and its output is all read
        print(f"SIGKILL worker: job exited {rc} after {waited:.2f} s\n{svc.output[-600:]}")
        assert rc != 0 and waited < EXIT_WITHIN_S
        # hydra's "BAD TERMINATION ... signal 9" banner, or the watchdog's line.
        assert "signal 9" in svc.output or "worker rank 2" in svc.output
        assert not wait_gone(everything)
    finally:
        if svc.proc.poll() is None:
            svc.kill()


@pytest.mark.gl
def test_launch_reports_a_killed_worker(cache):
    from cluster.bench.soak import ranks_of

    env = {"NPR_CLUSTER_CACHE": str(cache), "LP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "cluster.cli", "launch", VOLUME, "--workers", "2"]
    job = Job([*cmd, "--brick", "16", "--bind", "tcp://127.0.0.1:0"], deadline_s=120, env=env)
    try:
        job.wait_for(LISTEN, 90)  # the host listens once every rank has loaded its brick
        ranks = ranks_of(job.pid)
        assert len(ranks) == 3
        everything = job.pids()
        t0 = time.monotonic()
        os.kill(ranks[1], signal.SIGKILL)
        rc = job.wait(30)
        waited = time.monotonic() - t0
        out = job.output
        print(f"launch after SIGKILL of rank 1: exit {rc} in {waited:.2f} s\n" + out[-800:])
        assert rc not in (0, None) and waited < EXIT_WITHIN_S + 2
        assert "npr-cluster launch: service" in out
        assert not wait_gone(everything)
    finally:
        if job.proc.poll() is None:
            job.kill()


@pytest.fixture(scope="module")
def damaged(cache, tmp_path_factory):
    """Prepared files broken in several ways (from one good 2-brick file)."""
    import h5py

    from cluster.volume import resolve

    folder = tmp_path_factory.mktemp("damaged")
    good = folder / "good.h5"
    old = os.environ.get("NPR_CLUSTER_CACHE")
    os.environ["NPR_CLUSTER_CACHE"] = str(cache)
    try:
        shutil.copy(resolve(VOLUME, 2, 16, progress=False), good)
    finally:
        if old is None:
            os.environ.pop("NPR_CLUSTER_CACHE", None)
        else:
            os.environ["NPR_CLUSTER_CACHE"] = old
    data = good.read_bytes()
    (folder / "truncated.h5").write_bytes(data[: len(data) // 2])
    flipped = bytearray(data)
    for i in range(len(data) * 5 // 8, len(data) - 100, 7):
        flipped[i] ^= 0xFF
    (folder / "flipped.h5").write_bytes(bytes(flipped))
    (folder / "garbage.h5").write_bytes(b"this is not HDF5\n" * 200)
    shutil.copy(good, folder / "version9.h5")
    with h5py.File(folder / "version9.h5", "r+") as f:
        f.attrs["format_version"] = 9
    shutil.copy(good, folder / "orphan.h5")
    with h5py.File(folder / "orphan.h5", "r+") as f:
        f.attrs["source"] = str(folder / "deleted-input.nrrd")
    return folder


@pytest.mark.parametrize(
    ("name", "workers", "message"),
    [
        ("truncated.h5", 2, "truncated"),
        ("flipped.h5", 2, "damaged"),
        ("garbage.h5", 2, "garbage.h5"),
        ("version9.h5", 2, "format_version 9"),
        ("orphan.h5", 3, "not available to prepare it again"),
    ],
)
def test_damaged_prepared_file_exits_2_on_every_rank(damaged, cache, name, workers, message):
    cmd = [str(MPIEXEC), "-n", str(workers + 1), sys.executable, "-m", "cluster.cli", "serve"]
    cmd += [str(damaged / name), "--brick", "16", "--bind", "tcp://127.0.0.1:0"]
    env = dict(os.environ, NPR_CLUSTER_CACHE=str(cache), LP_NUM_THREADS="1")
    r = subprocess.run(
        cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=90, start_new_session=True
    )
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert lines[0].startswith("npr-cluster:") and "Traceback" not in r.stderr + r.stdout
    assert "listening" not in r.stdout


def test_info_on_damaged_files_exits_2(damaged):
    for name, message in (("truncated.h5", "truncated"), ("version9.h5", "format_version 9")):
        r = subprocess.run(
            [sys.executable, "-m", "cluster.cli", "info", str(damaged / name)],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr


@pytest.mark.gl
def test_state_file_resumes_after_restart_and_damage_gives_defaults(cache, tmp_path):
    from cluster.client import Client

    state = tmp_path / "state.json"
    state.write_text("{ this is not json")
    env = {"NPR_CLUSTER_CACHE": str(cache)}
    svc = Service(2, VOLUME, 16, extra=["--state", str(state)], env=env)
    try:
        svc.wait_ready()
        assert "state file" in svc.output and "damaged" in svc.output
        assert (tmp_path / "state.json.bad").read_text() == "{ this is not json"
        with Client(svc.address, timeout=30) as c:
            defaults = c.hello()
            view = c.set_view({"eye": [1.0, 2.0, 2.5], "size": [20, 18]})["view"]
            style = c.patch_style({"sampling": 1.5, "background": [0.2, 0.3, 0.4]})["style"]
            before, _ = c.frame("raw")
        saved = json.loads(state.read_text())
        assert saved["view"] == view and saved["style"] == style
        assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    finally:
        assert svc.stop() == 0
    assert defaults["view"]["size"] == [512, 512]
    svc = Service(2, VOLUME, 16, extra=["--state", str(state)], env=env)
    try:
        svc.wait_ready()
        assert "resumed view and style" in svc.output
        with Client(svc.address, timeout=30) as c:
            hello = c.hello()
            after, _ = c.frame("raw")
        assert hello["view"] == view and hello["style"] == style
        assert (after == before).all()
    finally:
        svc.stop()


def test_state_file_unit(tmp_path):
    from cluster.errors import UserError, check_writable
    from cluster.host import persist
    from cluster.style import Style, View

    path = tmp_path / "s.json"
    assert persist.load(path) is None
    persist.save(path, View().to_dict(), Style().to_dict())
    session = persist.load(path)
    assert session.view == View() and session.style == Style()
    for bad in (
        b"\xff\xfe",
        b"[]",
        b'{"format": "npr-cluster-state", "version": 7}',
        json.dumps(
            {"format": "npr-cluster-state", "version": 1, "view": {"size": [0, 1]}}
        ).encode(),
    ):
        path.write_bytes(bad)
        warnings = []
        assert persist.restore(path, warnings.append) is None
        assert len(warnings) == 1 and "damaged" in warnings[0]
        assert not path.exists() and Path(f"{path}.bad").read_bytes() == bad
    with pytest.raises(UserError, match="does not exist"):
        check_writable(tmp_path / "no" / "s.json", "--state")
    with pytest.raises(UserError, match="folder"):
        check_writable(tmp_path, "--state")


def test_watchdog_sees_a_vanished_worker_and_a_stuck_frame():
    from cluster.host.liveness import Watchdog, hostname, process_alive

    child = subprocess.Popen(["sleep", "60"])
    calls = []
    dog = Watchdog({1: (hostname(), child.pid), 2: ("elsewhere", 1)}, calls.append, 60, 0.05)
    try:
        time.sleep(0.3)
        assert calls == [] and dog.check() is None
        child.kill()
        child.wait()
        assert not process_alive(child.pid)
        deadline = time.monotonic() + 5
        while not calls and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(calls) == 1 and "worker rank 1" in calls[0]
    finally:
        dog.stop()
        if child.poll() is None:
            child.kill()
    calls = []
    with Watchdog({}, calls.append, frame_timeout=0.2, interval=0.05) as dog:
        dog.frame_started()
        deadline = time.monotonic() + 5
        while not calls and time.monotonic() < deadline:
            time.sleep(0.05)
    assert len(calls) == 1 and "0.2 s" in calls[0]


@pytest.mark.gl
def test_stuck_worker_is_caught_by_the_frame_timeout(cache):
    """SIGSTOP a worker: hydra sees nothing, the host's watchdog aborts the job."""
    from cluster.bench.soak import ranks_of
    from cluster.client import Client, ClientError

    svc = Service(
        2, VOLUME, 16, extra=["--frame-timeout", "2"], env={"NPR_CLUSTER_CACHE": str(cache)}
    )
    try:
        svc.wait_ready()
        everything = svc.pids()
        ranks = ranks_of(svc.proc.pid)
        with Client(svc.address, timeout=5) as c:
            c.set_view({"size": [16, 16]})
            c.frame("raw")
            os.kill(ranks[1], signal.SIGSTOP)
            c.patch_view({"eye": [0.0, 1.0, 3.0]})
            t0 = time.monotonic()
            with pytest.raises(ClientError):
                c.frame("raw")
        rc = svc.proc.wait(timeout=30)
        waited = time.monotonic() - t0
        svc.wait(5)  # and its output is all read
        print(f"stuck worker: job exited {rc} {waited:.2f} s after the frame request")
        assert rc != 0
        assert "frame has been in progress for more than 2 s" in svc.output
        assert not wait_gone(everything)
    finally:
        if svc.proc.poll() is None:
            svc.kill()
