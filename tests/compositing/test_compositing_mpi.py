"""Compositing strategies under real MPI, for odd and even rank counts.

Each test runs ``tests/mpi/compositing_check.py`` under ``mpiexec -n N``
(oversubscribed on purpose) and checks, for every strategy, layout, frame
size and density, that the collected frame equals the serial composite and
that binary swap's traffic meets the ``(1 - 1/P)`` image bound.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from testkit import need

ROOT = Path(__file__).resolve().parents[2]
CHECK = ROOT / "tests" / "mpi" / "compositing_check.py"
NOSPIN = ROOT / "tests" / "mpi" / "compositing_nospin.py"
TIMEOUT_S = 120
TOLERANCE = 1e-6

pytestmark = [pytest.mark.mpi, pytest.mark.timeout(TIMEOUT_S + 30)]


def mpiexec() -> Path:
    path = Path(sys.executable).parent / "mpiexec"
    if not path.exists():
        need("mpi", f"no mpiexec beside {sys.executable}")
    return path


def run_check(ranks: int, *args: str, script: Path = CHECK) -> Any:
    """Run the check program; fail (not hang) when it overruns its time."""
    cmd = [
        str(mpiexec()),
        "-launcher",
        "fork",
        "-n",
        str(ranks),
        sys.executable,
        "-m",
        "mpi4py",  # an exception on any rank aborts the whole job
        str(script),
        *args,
    ]
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        pytest.fail(f"mpiexec -n {ranks} timed out after {TIMEOUT_S} s\n{err[-3000:]}")
    assert proc.returncode == 0, f"mpiexec -n {ranks} failed ({proc.returncode}):\n{err[-3000:]}"
    lines = [line for line in out.splitlines() if line.startswith("RESULT ")]
    assert len(lines) == 1, f"no RESULT line in output:\n{out[-3000:]}\n{err[-3000:]}"
    return json.loads(lines[0][len("RESULT ") :])


@pytest.mark.parametrize("ranks", [1, 2, 3, 4, 5, 6, 7, 8, 9])
def test_strategies_match_serial(ranks: int) -> None:
    results = run_check(ranks, "--sizes", "509x503,1x1,997x1,3x7", "--seed", str(ranks))
    layouts = {r["layout"] for r in results}
    assert layouts == ({"all", "host"} if ranks >= 2 else {"all"})
    strategies = {r["strategy"] for r in results}
    assert strategies == {"binary-swap", "direct-send", "gather"}
    assert len(results) == len(layouts) * 4 * 2 * 3
    for r in results:
        case = f"{r['layout']} {r['shape']} {r['density']} {r['strategy']} P={r['workers']}"
        assert r["max_diff"] <= TOLERANCE, case
        assert len(r["bytes_sent"]) == r["workers"], case

    by_key = {(r["layout"], tuple(r["shape"]), r["density"], r["strategy"]): r for r in results}
    for layout in layouts:
        big = (503, 509)
        dense = by_key[(layout, big, "dense", "binary-swap")]
        sparse = by_key[(layout, big, "sparse", "binary-swap")]
        workers = dense["workers"]
        if workers == 1:
            assert dense["bytes_sent"] == [0]
            continue
        # Every P, not only powers of two: the largest rank stays within 5%
        # of (1 - 1/P) images (headers included), and dense images cannot
        # beat the bound by much either: it is tight.
        bound = (1 - 1 / workers) * dense["image_bytes"]
        assert max(dense["bytes_sent"]) <= 1.05 * bound, (layout, dense["bytes_sent"], bound)
        assert min(dense["bytes_sent"]) >= 0.95 * bound, (layout, dense["bytes_sent"], bound)
        assert sum(sparse["bytes_sent"]) < sum(dense["bytes_sent"]), layout
        gathered = by_key[(layout, big, "dense", "gather")]
        # The baseline: every non-root rank sends its whole image.
        assert sorted(gathered["bytes_sent"])[1:] == [dense["image_bytes"] + 48] * (workers - 1)


def test_waiting_rank_does_not_spin() -> None:
    result = run_check(2, script=NOSPIN)
    # The root waited about half a second; polling would burn all of it.
    assert result["wall_s"] >= 0.3
    assert result["cpu_s"] < 0.25 * result["wall_s"], result


def test_radices_are_the_prime_factors_smallest_first() -> None:
    from cluster.compositing.binary_swap import radices

    assert radices(1) == []
    assert radices(8) == [2, 2, 2]
    assert radices(6) == [2, 3]
    for n in range(1, 200):
        factors = radices(n)
        assert factors == sorted(factors)
        assert math.prod(factors) == n
        assert all(all(f % d for d in range(2, f)) for f in factors), (n, factors)
