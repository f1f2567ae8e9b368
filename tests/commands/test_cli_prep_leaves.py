"""``prep --bricks B``: more k-d leaves than workers; what serving such a file accepts."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cluster.cli import main
from cluster.compositing import assign_bricks
from cluster.errors import UserError
from cluster.service.worker_bricks import load_bricks
from cluster.volume import open_prepared, resolve
from cluster.volume.cache import resolve_series
from cluster.volume.types import Prepared
from testkit import need
from testkit.volumes import assert_same

ROOT = Path(__file__).resolve().parents[2]
MPIEXEC = Path(sys.executable).parent / "mpiexec"


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_bricks_below_workers_is_one_line_and_writes_nothing(capsys, tmp_path):
    out = tmp_path / "out.h5"
    rc, text, err = _run(capsys, "prep", "builtin:phantom@16", "-o", str(out), "--workers", "4",
                         "--bricks", "2", "--quiet")  # fmt: skip
    assert rc == 2 and text == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "--bricks 2" in lines[0] and "--workers 4" in lines[0], err
    assert list(tmp_path.iterdir()) == []


def test_more_bricks_than_workers_is_served_as_is(capsys, tmp_path, npr_cache):
    out = tmp_path / "eight.h5"
    rc, _, err = _run(capsys, "prep", "builtin:phantom@16", "-o", str(out), "--workers", "2",
                      "--bricks", "8", "--brick", "10", "--quiet")  # fmt: skip
    assert rc == 0 and err == ""
    rc, text, _ = _run(capsys, "info", str(out), "--json")
    assert rc == 0 and json.loads(text)["workers"] == 8 and len(json.loads(text)["bricks"]) == 8
    for workers in (2, 3, 8):
        assert resolve(out, workers, progress=False) == out  # no preparation: the file as is
    meta, bricks, subtree, order_tree, window = load_bricks(str(out), 2, 3, prefetch=1)
    assert sorted(bricks) == [4, 5, 6, 7] and window is None  # 8 on 3 workers: 2, 2, 4
    assert sorted(b.index for b in bricks.values()) == [4, 5, 6, 7]
    assert order_tree["left"]["left"] == {"brick": 0} and order_tree["right"] == {"brick": 2}
    with open_prepared(out) as pf:
        assert subtree == pf.meta.tree["right"]


def test_a_file_of_fewer_bricks_than_workers_names_both(tmp_path):
    out = tmp_path / "two.h5"
    assert main(["prep", "builtin:phantom@16", "-o", str(out), "--workers", "2", "--quiet",
                 "--brick", "10"]) == 0  # fmt: skip
    with pytest.raises(UserError, match=rf"{out} has 2 bricks, fewer than the 3 workers"):
        load_bricks(str(out), 0, 3, prefetch=1)


def test_a_series_of_more_bricks_than_workers_is_refused(capsys, tmp_path):
    out = tmp_path / "series.h5"
    rc, _, err = _run(capsys, "prep", "builtin:series@16:3", "-o", str(out), "--workers", "2",
                      "--bricks", "4", "--brick", "10", "--quiet")  # fmt: skip
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "--bricks 4" in lines[0], err
    assert "one brick per worker" in lines[0] and not out.exists()
    rc, _, err = _run(capsys, "prep", "builtin:series@16:3", "-o", str(out), "--workers", "4",
                      "--brick", "10", "--quiet")  # fmt: skip
    assert rc == 0, err
    with pytest.raises(UserError, match="has 4 bricks but 2 workers.*a series is served with one"):
        resolve_series(out, 2, progress=False)
    with pytest.raises(UserError, match="has 4 bricks but 2 workers are running"):
        load_bricks(str(out), 0, 2, prefetch=1)


@pytest.mark.mpi
def test_the_tree_is_cut_for_the_workers_and_mpiexec_prep_writes_the_same(capsys, tmp_path):
    """``--bricks 6 --workers 3``: 2 bricks a worker; under mpiexec the same file."""
    serial = tmp_path / "serial.h5"
    argv = ["prep", "builtin:phantom@24", "--workers", "3", "--bricks", "6", "--brick", "12"]
    rc, _, err = _run(capsys, *argv, "-o", str(serial), "--quiet")
    assert rc == 0, err
    with open_prepared(serial) as pf:
        meta = pf.meta
        reference = Prepared(meta, [pf.brick(k) for k in range(meta.workers)])
    assert meta.workers == 6 and [len(b) for b in assign_bricks(meta.tree, 3).bricks] == [2] * 3
    volumes = [int(np.prod(np.subtract(b["voxel_hi_zyx"], b["voxel_lo_zyx"]))) for b in meta.bricks]
    assert len(set(volumes)) == 1  # 24^3 in six equal boxes
    if not MPIEXEC.exists():
        need("mpi", f"no mpiexec beside {sys.executable}")
    out = tmp_path / "mpi.h5"
    cmd = [str(MPIEXEC), "-launcher", "fork", "-n", "2", sys.executable, "-m", "cluster.cli"]
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd + argv + ["-o", str(out), "--quiet"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert_same(out, reference)
