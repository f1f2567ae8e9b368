"""``mpiexec -n R npr-cluster prep``: one file for any R; a failing rank ends the job cleanly."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from cluster.volume.prepare import prepare
from cluster.volume.readers import load
from testkit import need
from testkit.volumes import assert_same, corrupt_chunk, volume

ROOT = Path(__file__).resolve().parents[2]
MPIEXEC = Path(sys.executable).parent / "mpiexec"
WORKERS, BRICK = 5, 16


def prep(ranks: int, src: Path, out: Path, *extra: str) -> subprocess.CompletedProcess:
    if not MPIEXEC.exists():
        need("mpi", f"no mpiexec beside {sys.executable}")
    cmd = [str(MPIEXEC), "-launcher", "fork", "-n", str(ranks), sys.executable, "-m"]
    cmd += ["cluster.cli", "prep", str(src), "-o", str(out), "--workers", str(WORKERS)]
    cmd += ["--brick", str(BRICK), *extra]
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("mpi-prep") / "in.h5"
    with h5py.File(path, "w") as fh:
        fh.create_dataset("v", data=volume((33, 21, 27), np.uint16, seed=9), chunks=(4, 8, 8))
    return path


def test_any_rank_count_writes_the_same_file(source, tmp_path):
    reference = prepare(load(source), WORKERS, BRICK, progress=False)
    files = []
    for ranks in (1, 2, 3):
        out = tmp_path / f"r{ranks}.h5"
        proc = prep(ranks, source, out, "--quiet")
        assert proc.returncode == 0, proc.stderr
        assert_same(out, reference)
        files.append(out.read_bytes())
    assert files[0] == files[1] == files[2]  # byte for byte, whoever computed the bricks


def test_progress_bar_counts_every_ranks_bricks(source, tmp_path):
    proc = prep(2, source, tmp_path / "o.h5")
    assert proc.returncode == 0, proc.stderr
    final = [line for line in proc.stderr.replace("\r", "\n").splitlines() if "bricks (2" in line]
    assert final and f"{WORKERS}/{WORKERS}" in final[-1], proc.stderr


def only_error_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.strip()]


def test_a_rank_that_cannot_read_its_region_ends_the_job(tmp_path):
    src = tmp_path / "in.h5"
    with h5py.File(src, "w") as fh:
        data = volume((32, 16, 16), np.uint16)
        fh.create_dataset("v", data=data, chunks=(4, 8, 8), compression="gzip")
    corrupt_chunk(src)  # the last z slab: the last rank's share of the statistics
    out = tmp_path / "out.h5"
    proc = prep(3, src, out, "--quiet")
    assert proc.returncode != 0
    lines = only_error_lines(proc.stderr)
    assert len(lines) == 1, proc.stderr
    assert "rank 2" in lines[0] and "cannot read region" in lines[0] and str(src) in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.h5"]  # no output, no temporary


def test_an_unwritable_output_ends_the_job_before_any_work(source, tmp_path):
    out = tmp_path / "missing" / "out.h5"
    proc = prep(2, source, out, "--quiet")
    assert proc.returncode == 2
    lines = only_error_lines(proc.stderr)
    assert len(lines) == 1 and "does not exist" in lines[0] and "missing" in lines[0], proc.stderr
    assert not out.parent.exists()


@pytest.mark.parametrize("fail", [0, 2])
def test_a_rank_that_fails_inside_a_brick_ends_the_job(tmp_path, fail):
    if not MPIEXEC.exists():
        need("mpi", f"no mpiexec beside {sys.executable}")
    script = ROOT / "tests" / "mpi" / "prep_bad_brick.py"
    out = tmp_path / "out.h5"
    cmd = [str(MPIEXEC), "-launcher", "fork", "-n", "3", sys.executable, str(script), str(out)]
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    proc = subprocess.run(
        [*cmd, str(fail)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode != 0
    lines = only_error_lines(proc.stderr)
    assert len(lines) == 1, proc.stderr
    assert "simulated bad sector" in lines[0] and "cannot read region" in lines[0]
    if fail:  # a worker's failure names the rank and brick (rank 0's own names no rank)
        assert f"rank {fail}: brick" in lines[0]
    assert list(tmp_path.iterdir()) == []  # no output, no temporary
