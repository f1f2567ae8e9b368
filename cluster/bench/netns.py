"""A namespace cluster for benchmarks: ``deploy/netns-cluster.sh`` from Python.

``NetnsCluster(nodes, rate)`` brings the cluster up on enter and down on exit
(also when the body raises); :meth:`mpiexec` builds an mpiexec command that
runs on node 0 and starts ranks on the first ``ranks`` nodes through Hydra's
ssh launcher with ``deploy/netns-ssh.sh``. Needs root and iproute2.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import NoReturn

from cluster.errors import UserError

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "deploy" / "netns-cluster.sh"
SSH = ROOT / "deploy" / "netns-ssh.sh"
#: The benchmarks' cluster name and subnet (apart from the tests' clusters).
NAME = "nprcb"
SUBNET = "10.213.15"


def _raise_exit(signum: int, frame: object) -> NoReturn:
    raise SystemExit(128 + signum)


def available() -> str | None:
    """None when namespace clusters can be made here, else why not."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    for tool in ("ip", "tc"):
        if shutil.which(tool) is None:
            return f"iproute2's {tool!r} is not installed"
    return None


class NetnsCluster:
    """``nodes`` namespaces at ``rate`` (a tc rate such as ``100mbit``), for a ``with``."""

    def __init__(self, nodes: int, rate: str, name: str = NAME, subnet: str = SUBNET) -> None:
        why = available()
        if why:
            raise UserError(f"cannot make a namespace cluster: {why}")
        self.nodes, self.rate, self.name, self.subnet = nodes, rate, name, subnet
        #: What the cluster's commands need in their environment (``on``, ``mpiexec``).
        self.vars = {"NPRC_NAME": name, "NPRC_SUBNET": subnet}
        self.env = {**os.environ, **self.vars}

    def script(self, *args: str, timeout: float = 120) -> str:
        r = subprocess.run(
            ["bash", str(SCRIPT), *args], capture_output=True, text=True, env=self.env,
            timeout=timeout,
        )  # fmt: skip
        if r.returncode != 0:
            raise RuntimeError(f"netns-cluster.sh {' '.join(args)} failed:\n{r.stderr}")
        return r.stdout

    def __enter__(self) -> NetnsCluster:
        # SIGTERM (a killed benchmark) unwinds through __exit__ like Ctrl-C.
        self._old_term = None
        if threading.current_thread() is threading.main_thread():
            self._old_term = signal.signal(signal.SIGTERM, _raise_exit)
        self.script("up", str(self.nodes), "--rate", self.rate)
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self.script("down")
        finally:
            if self._old_term is not None:
                signal.signal(signal.SIGTERM, self._old_term)

    def address(self, node: int) -> str:
        """Node ``node``'s address (deploy/netns-cluster.sh numbers them from .11)."""
        return f"{self.subnet}.{11 + node}"

    def reshape(self, rate: str) -> None:
        """Every link of the running cluster to ``rate`` (``netns-cluster.sh rate``)."""
        self.script("rate", rate)
        self.rate = rate

    def hostfile(self, ranks: int, slots: int = 1) -> Path:
        """A hostfile of the first ``ranks`` nodes (``/run/NAME/hosts-RANKS``)."""
        if not 1 <= ranks <= self.nodes:
            raise ValueError(f"ranks must be in 1..{self.nodes}, got {ranks}")
        path = Path(f"/run/{self.name}/hosts-{ranks}")
        path.write_text("".join(f"{self.address(i)}:{slots}\n" for i in range(ranks)))
        return path

    def on(self, node: int | str, *cmd: str) -> list[str]:
        """``cmd`` in a node's namespace (``node``: index or "client"), MPI on its link."""
        where = f"{self.name}-client" if node == "client" else self.address(int(node))
        return ["bash", str(SCRIPT), "exec", where, *cmd]

    def mpiexec(self, ranks: int, *program: str) -> list[str]:
        """mpiexec on node 0 with one rank per node on the first ``ranks`` nodes."""
        mpiexec = str(Path(sys.executable).parent / "mpiexec")
        hydra = ["-f", str(self.hostfile(ranks)), "-launcher", "ssh", "-launcher-exec", str(SSH)]
        return self.on(0, mpiexec, *hydra, "-n", str(ranks), *program)
