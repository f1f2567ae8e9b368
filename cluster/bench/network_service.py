"""The whole service on a namespace cluster: ``launch --hostfile`` + an orbit.

Rank 0 (the host) runs on node 0 and binds its address with CURVE keys;
workers 1..P on nodes 1..P; ``npr-cluster client orbit`` runs in the client
namespace and reports frames per second (render + compose + gather + encode
+ send, everything on this machine's shared cores).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from cluster import security
from cluster.bench import netns
from cluster.service.job import Job

VOLUME = "builtin:phantom@128"
BRICK = 64
STARTUP_S = 300.0


def service_fps(cluster: netns.NetnsCluster, workers: int, size: int, quick: bool) -> dict:
    """Frames per second of one orbit with ``workers`` render nodes (needs P + 1 nodes)."""
    frames = 3 if quick else 8
    size = min(size, 128) if quick else size
    with tempfile.TemporaryDirectory(prefix="nprc-bench-") as tmp:
        keys = Path(tmp) / "keys"
        security.generate(keys)
        view = Path(tmp) / "view.json"
        view.write_text(json.dumps({"size": [size, size]}))
        head = cluster.address(0)
        cmd = [sys.executable, "-m", "cluster.cli", "launch", VOLUME, "-P", str(workers)]
        cmd += ["--brick", str(BRICK), "--hostfile", str(cluster.hostfile(workers + 1))]
        cmd += ["--launcher-exec", str(netns.SSH), "--bind", f"tcp://{head}:0"]
        cmd += ["--keys", str(keys), "--view", str(view)]
        with Job(cluster.on(0, *cmd), STARTUP_S + 600, env=cluster.vars, name="launch") as job:
            address = job.wait_for(r"listening on (tcp://\S+)", STARTUP_S, grace_s=10).group(1)
            orbit = [sys.executable, "-m", "cluster.cli", "client", "orbit", "--connect", address]
            orbit += ["--key", str(keys), "--frames", str(frames), "--json", "--timeout", "300"]
            r = subprocess.run(
                cluster.on("client", *orbit), capture_output=True, text=True, timeout=900,
                env=cluster.env,
            )  # fmt: skip
            if r.returncode != 0:
                raise RuntimeError(f"orbit on the namespace cluster failed:\n{r.stderr[-2000:]}")
            result: dict[str, Any] = json.loads(r.stdout.strip().splitlines()[-1])
    return {
        "workers": workers,
        "size": size,
        "volume": VOLUME,
        "frames": frames,
        "fps": result["fps"],
        "orbit": result,
    }
