"""deploy/slurm.sh on a real Slurm: a controller and one node that the test starts.

munged, slurmctld and slurmd run in the foreground from a temporary folder
(their own key, socket, state, spool and logs; ports free on loopback), with
``MpiDefault=none`` as on Debian's one-node install, under which srun without
``--mpi`` starts every task as an MPI world of its own. ``sbatch --ntasks=3
--overcommit deploy/slurm.sh`` must still serve one world (host + 2 workers),
a client gets a frame, and ``scancel`` leaves no process of the job behind.
Needs root and Debian's ``slurm-wlm`` and ``munge`` (the ``tools`` tier;
``make test`` installs them).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from cluster.client import Client
from testkit import gone, need, wait_until
from testkit.services import ROOT

pytestmark = [pytest.mark.mpi, pytest.mark.slow, pytest.mark.timeout(180)]

SCRIPT = ROOT / "deploy" / "slurm.sh"
TOOLS = ("munged", "slurmctld", "slurmd", "sbatch", "squeue", "scancel", "sinfo", "srun")
#: squeue states of a job that still holds (or will hold) its processes.
LIVE = {"PENDING", "CONFIGURING", "RUNNING", "COMPLETING", "SUSPENDED"}


def need_slurm() -> None:
    if os.geteuid() != 0:
        need("tools", "a local Slurm controller and node need root")
    for tool in TOOLS:
        if shutil.which(tool) is None:
            need("tools", f"{tool} is not installed (apt-get install slurm-wlm munge)")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def node_line(name: str) -> str:
    """This machine's CPUs as slurmd sees them (boards, sockets, cores, threads),
    named ``name``; the memory left at Slurm's default, which any machine has."""
    out = subprocess.run(["slurmd", "-C"], capture_output=True, text=True, timeout=30).stdout
    line = next((ln for ln in out.splitlines() if ln.startswith("NodeName=")), "")
    fields = [f for f in line.split()[1:] if f.split("=")[0] not in ("UpTime", "RealMemory")]
    if not any(f.startswith("CPUs=") for f in fields):
        fields = [f"CPUs={os.cpu_count() or 1}"]
    return " ".join([f"NodeName={name}", "NodeAddr=127.0.0.1", *fields, "State=UNKNOWN"])


def slurm_conf(tmp: Path, node: str) -> str:
    return "\n".join(
        [
            "ClusterName=nprtest",
            f"SlurmctldHost={node}(127.0.0.1)",
            f"SlurmctldPort={free_port()}",
            f"SlurmdPort={free_port()}",
            "SlurmUser=root",
            "SlurmdUser=root",
            "AuthType=auth/munge",
            f"AuthInfo=socket={tmp / 'munge.socket'}",
            "CredType=cred/munge",
            f"StateSaveLocation={tmp / 'state'}",
            f"SlurmdSpoolDir={tmp / 'spool'}",
            f"SlurmctldPidFile={tmp / 'slurmctld.pid'}",
            f"SlurmdPidFile={tmp / 'slurmd.pid'}",
            f"SlurmctldLogFile={tmp / 'slurmctld.log'}",
            f"SlurmdLogFile={tmp / 'slurmd.log'}",
            "ProctrackType=proctrack/linuxproc",
            "TaskPlugin=task/none",
            "JobAcctGatherType=jobacct_gather/none",
            "AccountingStorageType=accounting_storage/none",
            "SchedulerType=sched/builtin",
            "SelectType=select/cons_tres",
            "SelectTypeParameters=CR_CPU",
            # The site default the script must not depend on.
            "MpiDefault=none",
            "ReturnToService=2",
            "KillWait=5",
            node_line(node),
            f"PartitionName=test Nodes={node} Default=YES MaxTime=INFINITE State=UP",
            "",
        ]
    )


def stop(procs: list[subprocess.Popen]) -> None:
    """SIGTERM each daemon, then SIGKILL what is left after 10 s."""
    for proc in reversed(procs):
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    for proc in reversed(procs):
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


def cmdline(pid: int) -> str:
    """A live process's command line ('' for a zombie or a process gone)."""
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return ""
    return raw.replace(b"\0", b" ").decode(errors="replace").strip()


def processes_of(job: str, conf: Path) -> dict[int, str]:
    """Every live process of the job on this Slurm (the one at ``conf``): its batch
    shell, srun, mpiexec and proxies, the serve ranks, and the step daemons."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        line = cmdline(int(entry.name))
        if not line or f"SLURM_CONF={conf}".encode() not in environ:
            continue
        if f"SLURM_JOB_ID={job}".encode() in environ or line.startswith(f"slurmstepd: [{job}."):
            found[int(entry.name)] = line
    return found


class Slurm:
    def __init__(self, tmp: Path, env: dict[str, str]) -> None:
        self.tmp, self.env = tmp, env

    def run(self, *cmd: str, check: bool = True) -> subprocess.CompletedProcess:
        r = subprocess.run(cmd, capture_output=True, text=True, env=self.env, timeout=30)
        if check:
            assert r.returncode == 0, f"{' '.join(cmd)}: {r.stdout}{r.stderr}\n{self.logs()}"
        return r

    def sbatch(self, log: Path, env: dict[str, str], *args: str) -> str:
        """Submit deploy/slurm.sh ARGS as 3 tasks on the one node; the job id."""
        cmd = ["sbatch", "--parsable", "--nodes=1", "--ntasks=3", "--overcommit"]
        cmd += [f"--output={log}", f"--chdir={ROOT}", str(SCRIPT), *args]
        env = {**self.env, "PYTHON": sys.executable, **env}
        r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=30)
        assert r.returncode == 0, f"sbatch: {r.stdout}{r.stderr}\n{self.logs()}"
        return r.stdout.strip().split(";")[0]

    def processes(self, job: str) -> dict[int, str]:
        return processes_of(job, Path(self.env["SLURM_CONF"]))

    def state(self, job: str) -> str:
        squeue = ["squeue", "-h", "-t", "all", "-j", job, "-o", "%T"]
        return self.run(*squeue, check=False).stdout.strip()

    def cancel(self, job: str) -> None:
        """scancel the job; SIGKILL whatever of it is still there 20 s later."""
        self.run("scancel", job, check=False)
        if not gone(self.processes(job), 20):
            for pid in self.processes(job):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)

    def logs(self) -> str:
        parts = []
        for log in sorted(self.tmp.glob("*.log")):
            tail = log.read_text(errors="replace").splitlines()[-15:]
            parts.append(f"--- {log.name}\n" + "\n".join(tail))
        return "\n".join(parts)


@pytest.fixture(scope="module")
def slurm() -> Iterator[Slurm]:
    need_slurm()
    tmp = Path(tempfile.mkdtemp(prefix="npr-slurm-"))
    procs: list[subprocess.Popen] = []
    try:
        for sub in ("state", "spool"):
            (tmp / sub).mkdir()
        key = tmp / "munge.key"
        key.write_bytes(os.urandom(128))
        key.chmod(0o600)
        node = socket.gethostname().split(".")[0]
        conf = tmp / "slurm.conf"
        conf.write_text(slurm_conf(tmp, node))
        env = {k: v for k, v in os.environ.items() if not k.startswith("SLURM_")}
        env["SLURM_CONF"] = str(conf)
        cluster = Slurm(tmp, env)

        def daemon(name: str, *cmd: str) -> None:
            with open(tmp / f"{name}.out.log", "w") as out:
                procs.append(subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env))

        # --force: the socket's folder is this test's own (mode 0700), which
        # munged otherwise refuses as inaccessible to other users.
        munged = ["munged", "--foreground", "--force", f"--socket={tmp / 'munge.socket'}"]
        munged += [f"--key-file={key}", f"--log-file={tmp / 'munged.log'}"]
        munged += [f"--pid-file={tmp / 'munged.pid'}", f"--seed-file={tmp / 'munged.seed'}"]
        daemon("munged", *munged)
        assert wait_until((tmp / "munge.socket").exists, 10), cluster.logs()
        daemon("slurmctld", "slurmctld", "-D", "-f", str(conf))
        daemon("slurmd", "slurmd", "-D", "-f", str(conf), "-N", node)

        def idle() -> bool:
            r = cluster.run("sinfo", "-h", "-n", node, "-o", "%T", check=False)
            return r.stdout.strip() == "idle"

        assert wait_until(idle, 30, 0.2), f"the node never became idle\n{cluster.logs()}"
        yield cluster
    finally:
        stop(procs)
        shutil.rmtree(tmp, ignore_errors=True)


@pytest.mark.parametrize("launcher", ["srun", "mpiexec"])
def test_sbatch_serves_frames_and_scancel_leaves_nothing(slurm, launcher):
    """The site's MpiDefault is none: the script still starts one MPI world,
    through srun or (LAUNCHER=mpiexec) MPICH's mpiexec inside the allocation."""
    bind = f"tcp://127.0.0.1:{free_port()}"
    log = slurm.tmp / f"job-{launcher}.log"
    env = {"BIND": bind, "LAUNCHER": launcher}
    job = slurm.sbatch(log, env, "builtin:phantom@24", "--brick", "16")
    try:

        def job_log() -> str:
            return log.read_text(errors="replace") if log.exists() else ""

        def settled() -> bool:
            return "listening on" in job_log() or slurm.state(job) not in LIVE

        assert wait_until(settled, 120, 0.2), f"job {job} never started\n{slurm.logs()}"
        assert "listening on" in job_log(), f"job {job} ended:\n{job_log()}\n{slurm.logs()}"
        if launcher == "srun":
            assert "srun --kill-on-bad-exit=1 --mpi=pmi2" in job_log(), job_log()

        serve = f"{sys.executable} -m cluster.cli serve"
        ranks = [pid for pid, line in slurm.processes(job).items() if line.startswith(serve)]
        assert len(ranks) == 3, slurm.processes(job)
        client = Client(bind, timeout=30)
        try:
            hello = client.wait_ready(60)
            assert hello["workers"] == 2, hello
            image, _ = client.frame("raw", view={"size": [64, 48]})
        finally:
            client.close()
        assert image.shape == (48, 64, 3) and image.dtype == np.uint8
        assert image.std() > 0, "the frame is blank"

        pids = list(slurm.processes(job))
        slurm.run("scancel", job)
        assert wait_until(lambda: slurm.state(job) not in LIVE, 30, 0.2), slurm.logs()
        assert slurm.state(job) == "CANCELLED"
        assert gone(pids, 30), slurm.processes(job)
        assert slurm.processes(job) == {}
        assert "stopped (SIGTERM)" in job_log(), job_log()
    finally:
        slurm.cancel(job)


def test_a_rank_alone_under_srun_names_the_missing_setting(slurm):
    """SLURM_MPI_TYPE, when the user sets it, wins; with none, every task is an MPI
    world of one, and a rank says which srun setting is missing (exit 2)."""
    bind = f"tcp://127.0.0.1:{free_port()}"
    log = slurm.tmp / "alone.log"
    job = slurm.sbatch(log, {"BIND": bind, "SLURM_MPI_TYPE": "none"}, "builtin:phantom@24")
    try:
        assert wait_until(lambda: slurm.state(job) not in LIVE, 60, 0.2), slurm.logs()
        text = log.read_text(errors="replace")
        assert "srun --kill-on-bad-exit=1 --mpi=none" in text, text
        message = "srun started 3 tasks but MPI sees 1: srun needs --mpi=pmi2"
        assert message in text and "exit code 2" in text, text
        assert "listening on" not in text, text
        assert slurm.state(job) == "FAILED"
        assert gone(slurm.processes(job), 30), slurm.processes(job)
    finally:
        slurm.cancel(job)
