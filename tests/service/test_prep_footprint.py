"""What a prep process holds: no renderer imports, and a peak RSS per rank under the bar.

Each process of ``npr-cluster prep`` (alone, and every rank of ``mpiexec -n 2``)
writes the modules it imported and its peak RSS (``VmHWM`` of
/proc/self/status: the most resident memory the process had, imports, MPI,
the input and the bricks included) to a file of its own after the command
returns. Not ``ru_maxrss``: it survives exec and would count the forking
test process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from testkit import need

ROOT = Path(__file__).resolve().parents[2]
MPIEXEC = Path(sys.executable).parent / "mpiexec"

#: Renderer-only, client-only and web/notebook imports: none belongs in prep.
FORBIDDEN = (
    "numba",
    "llvmlite",
    "moderngl",
    "glcontext",
    "zmq",
    "scipy",
    "cluster.node",
    "cluster.reference",
    "cluster.client",
    "cluster.web",
    "cluster.notebook",
    "cluster.gallery",
    "cluster.movies",
)
#: Peak RSS per rank of a 64^3 input (the bar of docs/reliability.md, "Prep footprint").
#: Measured about 105 MB at --brick 64 and 140-171 MB at the default 256^3
#: bricks (one brick is 48 MiB of texels, plus one slab's float32 temporaries).
PEAK_MB = 200

PROBE = (
    "import json, os, sys\n"
    "from cluster import cli\n"
    "rc = cli.main(sys.argv[2:])\n"
    "rank = os.environ.get('PMI_RANK', 'alone')\n"
    "status = open('/proc/self/status').read().split('VmHWM:')[1]\n"
    "peak = int(status.split()[0]) / 1024\n"
    "record = {'rc': rc, 'modules': sorted(sys.modules), 'peak_mb': peak}\n"
    "with open(os.path.join(sys.argv[1], rank + '.json'), 'w') as fh:\n"
    "    json.dump(record, fh)\n"
    "sys.exit(rc)\n"
)


def probe(tmp_path: Path, ranks: int, *args: str) -> list[dict]:
    out = tmp_path / "records"
    out.mkdir()
    cmd = [sys.executable, "-c", PROBE, str(out), "prep", "builtin:phantom@64"]
    cmd += ["-o", str(tmp_path / "out.h5"), "--quiet", *args]
    if not Path("/proc/self/status").is_file():
        need("tools", "no /proc/self/status here (the peak RSS of a process)")
    if ranks:
        if not MPIEXEC.exists():
            need("mpi", f"no mpiexec beside {sys.executable}")
        cmd = [str(MPIEXEC), "-launcher", "fork", "-n", str(ranks), *cmd]
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    records = [json.loads(p.read_text()) for p in sorted(out.iterdir())]
    assert len(records) == max(1, ranks) and all(rec["rc"] == 0 for rec in records)
    return records


def renderer_modules(modules: list[str]) -> list[str]:
    return [m for m in modules if any(m == f or m.startswith(f + ".") for f in FORBIDDEN)]


@pytest.fixture(scope="module")
def prep_records(tmp_path_factory):
    """``records(ranks)``: the records of one ``prep --workers 2`` (the default 256^3
    bricks) alone or under ``mpiexec -n ranks``, run once for both checks below."""
    done: dict[int, list[dict]] = {}

    def records(ranks: int) -> list[dict]:
        if ranks not in done:
            done[ranks] = probe(tmp_path_factory.mktemp(f"prep-{ranks}"), ranks, "--workers", "2")
        return done[ranks]

    return records


@pytest.mark.parametrize("ranks", [0, 2])
def test_prep_imports_no_renderer(prep_records, ranks):
    for record in prep_records(ranks):
        assert "cluster.volume.fileformat" in record["modules"]  # the probe saw the prep
        assert renderer_modules(record["modules"]) == []


@pytest.mark.parametrize("ranks", [0, 2])
def test_prep_peak_memory_per_rank(prep_records, ranks):
    # The default brick (256^3); rank 0 of two writes its brick and then the other's.
    for record in prep_records(ranks):
        assert record["peak_mb"] <= PEAK_MB, record["peak_mb"]
