"""A real multi-host cluster on one machine: network namespaces, shaped links.

``deploy/netns-cluster.sh up 3 --rate 1gbit`` makes three nodes and a client
namespace; ``npr-cluster launch --hostfile`` runs rank 0 (the host) on node 0
and the P = 2 workers on nodes 1 and 2 through Hydra's ssh launcher with
``deploy/netns-ssh.sh`` in place of ssh. The host binds node 0's address, so
CURVE keys are required; a client in the client namespace gets frames equal
to the offline render within 1/255, and the workers' MPI bytes show up on
their own links' counters. A client without keys gets nothing. ``down``
leaves no namespace, link, qdisc or process behind, also after a "crash".
Needs root and iproute2 (the ``netns`` tier).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cluster.errors import UserError
from cluster.service.job import Job
from cluster.service.launch import hostfile_options
from testkit import need
from testkit.services import MPIEXEC, ROOT, render_offline

pytestmark = [pytest.mark.mpi, pytest.mark.gl, pytest.mark.slow, pytest.mark.timeout(300)]

SCRIPT = ROOT / "deploy" / "netns-cluster.sh"
SSH = ROOT / "deploy" / "netns-ssh.sh"
CLIENT = ROOT / "tests" / "mpi" / "netns_client.py"
NAME = f"nprct{os.getpid() % 10000}"
#: Another cluster, for the crash test (the module's one is up meanwhile).
CRASH = f"nprcc{os.getpid() % 10000}"
SUBNET = "10.213.14"
HEAD = f"{SUBNET}.11"
VOLUME = "builtin:phantom@24"
SIZE = [48, 40]
VIEWS = [
    {"eye": [1.7, 1.2, 2.1], "size": SIZE},
    {"eye": [0.0, 3.0, 0.0], "up": [0, 0, 1], "size": SIZE},
]


def cluster(
    *args: str, check: bool = True, timeout: float = 60, name: str = NAME
) -> subprocess.CompletedProcess:
    env = dict(os.environ, NPRC_NAME=name, NPRC_SUBNET=SUBNET)
    r = subprocess.run(
        ["bash", str(SCRIPT), *args], capture_output=True, text=True, env=env, timeout=timeout
    )
    if check:
        assert r.returncode == 0, f"netns-cluster.sh {' '.join(args)}:\n{r.stdout}{r.stderr}"
    return r


def need_netns() -> None:
    if os.geteuid() != 0:
        need("netns", "network namespaces need root (deploy/netns-cluster.sh)")
    for tool in ("ip", "tc"):
        if shutil.which(tool) is None:
            need("netns", f"iproute2's {tool!r} is not installed")


def root_namespace() -> dict[str, str]:
    """What the root namespace has: links, qdiscs, named namespaces."""
    out = {}
    for key, cmd in (
        ("links", ["ip", "-o", "link", "show"]),
        ("qdiscs", ["tc", "qdisc", "show"]),
        ("netns", ["ip", "netns", "list"]),
    ):
        text = subprocess.run(cmd, capture_output=True, text=True, timeout=30).stdout
        # Link lines carry counters and states that change; keep the names.
        if key == "links":
            text = "\n".join(line.split(":")[1].strip() for line in text.splitlines())
        out[key] = text
    return out


def tx_bytes(node: int) -> int:
    cmd = [
        "ip",
        "netns",
        "exec",
        f"{NAME}-n{node}",
        "cat",
        "/sys/class/net/nprc0/statistics/tx_bytes",
    ]
    return int(subprocess.run(cmd, capture_output=True, text=True, timeout=30, check=True).stdout)


def test_script_refuses_bad_arguments():
    for args, message in (
        (["up", "0"], "node count"),
        (["up", "3", "--rate", "fast"], "--rate"),
        (["up", "3", "--delay", "soon"], "--delay"),
        (["up", "3", "--slots", "0"], "--slots"),
        (["sideways"], "usage"),
    ):
        r = cluster(*args, check=False)
        assert r.returncode == 2 and message in r.stderr, (args, r.stderr)
    env = dict(os.environ, NPRC_NAME="eth")  # could name someone else's namespaces
    r = subprocess.run(["bash", str(SCRIPT), "down"], capture_output=True, text=True, env=env)
    assert r.returncode == 2 and "NPRC_NAME" in r.stderr


def test_hostfile_options(tmp_path):
    assert hostfile_options(None, None) == []
    with pytest.raises(UserError, match="needs --hostfile"):
        hostfile_options(None, "ssh")
    with pytest.raises(UserError, match="cannot read"):
        hostfile_options(str(tmp_path / "missing"), None)
    bad = tmp_path / "bad"
    bad.write_text("# nothing\n\n")
    with pytest.raises(UserError, match="no hosts"):
        hostfile_options(str(bad), None)
    bad.write_text("node1:0\n")
    with pytest.raises(UserError, match="'node1:0' is not host"):
        hostfile_options(str(bad), None)
    good = tmp_path / "hosts"
    good.write_text("# head\n10.0.0.1:1  # host\nnode2:4\nnode3\n")
    assert hostfile_options(str(good), None) == ["-f", str(good)]
    with pytest.raises(UserError, match="--launcher-exec"):
        hostfile_options(str(good), str(tmp_path / "nope"))
    opts = hostfile_options(str(good), str(SSH))
    assert opts == ["-f", str(good), "-launcher", "ssh", "-launcher-exec", str(SSH.resolve())]


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    need_netns()
    if not MPIEXEC.is_file():
        need("mpi", "no mpiexec beside this Python")
    from cluster import security

    tmp = tmp_path_factory.mktemp("netns")
    before = root_namespace()
    cluster("down")  # what a crashed earlier run may have left
    job = None
    try:
        r = cluster("up", "3", "--rate", "1gbit", "--hostfile", str(tmp / "hosts"))
        assert (tmp / "hosts").read_text().split() == [f"{SUBNET}.{11 + i}:1" for i in range(3)]
        security.generate(tmp / "keys")
        log = tmp / "frames.jsonl"
        cmd = [str(SCRIPT), "exec", HEAD, sys.executable, "-m", "cluster.cli", "launch", VOLUME]
        cmd += ["-P", "2", "--brick", "16", "--hostfile", str(tmp / "hosts")]
        cmd += ["--launcher-exec", str(SSH), "--bind", f"tcp://{HEAD}:0"]
        cmd += ["--keys", str(tmp / "keys"), "--log", str(log)]
        job = Job(
            cmd, deadline_s=240, env={"NPRC_NAME": NAME, "NPRC_SUBNET": SUBNET}, name="launch"
        )
        address = job.wait_for(r"listening on (tcp://\S+)", 120, grace_s=5).group(1)
        yield {"address": address, "tmp": tmp, "log": log, "job": job, "up": r.stdout}
    finally:
        if job is not None:
            job.stop(grace_s=15)
        cluster("down")
        assert root_namespace() == before, "the cluster left something in the root namespace"


def run_client(served, *args: str) -> dict:
    cmd = ["ip", "netns", "exec", f"{NAME}-client", sys.executable, str(CLIENT)]
    cmd += [served["address"], *args]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    lines = [line for line in r.stdout.splitlines() if line.startswith("RESULT ")]
    assert r.returncode == 0 and lines, r.stdout + r.stderr + served["job"].tail()
    return json.loads(lines[-1][len("RESULT ") :])


def test_frames_from_another_namespace_equal_offline_render(served):
    from cluster.volume import resolve

    tmp = served["tmp"]
    assert served["address"].startswith(f"tcp://{HEAD}:")  # node 0's own address, not loopback
    views = []
    for i, view in enumerate(VIEWS):
        (tmp / f"view{i}.json").write_text(json.dumps(view))
        views += ["--view", str(tmp / f"view{i}.json")]
    sent_before = [tx_bytes(n) for n in (1, 2)]
    log_lines = len(served["log"].read_text().splitlines()) if served["log"].exists() else 0
    result = run_client(
        served, "--keys", str(tmp / "keys"), "--out", str(tmp / "frames.npz"), *views,
    )  # fmt: skip
    sent = [tx_bytes(n) - b for n, b in zip((1, 2), sent_before, strict=True)]
    frames = np.load(tmp / "frames.npz")
    path = resolve(VOLUME, 2, 16, progress=False)
    for i, view in enumerate(result["views"]):
        expected = render_offline(path, view, result["style"])
        image = frames[f"frame{i}"]
        assert image.shape == (SIZE[1], SIZE[0], 3)
        assert expected.std() > 5, "the test view shows nothing"
        diff = np.abs(image.astype(int) - expected.astype(int)).max()
        assert diff <= 1, f"view {i}: max diff {diff}"
    # The workers' compositing and gather went over their own links: each
    # worker node's link carried at least what the workers said they sent.
    records = [json.loads(line) for line in served["log"].read_text().splitlines()[log_lines:]]
    records = [r for r in records if "stats" in r]
    assert records
    reported = sum(r["stats"]["bytes_sent"]["mean"] * r["workers"] for r in records)
    assert reported > SIZE[0] * SIZE[1] * 4, "the workers sent (almost) nothing"
    assert sum(sent) >= reported, (sent, reported)


def test_client_without_keys_is_refused(served):
    result = run_client(served)
    assert result["refused"] and "CURVE" in result["refused"]


def test_down_removes_everything_after_a_crash():
    """A cluster with a process still running in a node (a crashed job): down
    kills it and removes every namespace, link and qdisc; down twice is fine."""
    need_netns()
    before = root_namespace()
    try:
        cluster("up", "2", "--rate", "100mbit", name=CRASH)
        hostfile = Path(f"/run/{CRASH}/hostfile")
        assert hostfile.read_text().split() == [f"{SUBNET}.11:1", f"{SUBNET}.12:1"]
        listed = cluster("status", name=CRASH).stdout
        assert "rate 100Mbit" in listed and f"{SUBNET}.250/24" in listed
        assert "nprc" not in root_namespace()["links"]  # nothing in the root namespace
        orphan = subprocess.Popen(
            ["ip", "netns", "exec", f"{CRASH}-n1", "sleep", "300"], start_new_session=True
        )
    finally:
        cluster("down", name=CRASH)
    assert orphan.wait(timeout=10) != 0  # killed by down
    cluster("down", name=CRASH)  # idempotent
    after = root_namespace()
    assert after == before
    assert CRASH not in after["netns"] and not Path(f"/run/{CRASH}").exists()
