"""Writing a prepared file that the machine refuses: a full disk, a folder that
vanishes, a file truncated afterwards. One line, exit 1 (2 for a truncated
input), nothing partial left and an existing output as it was.

The full disk is real: a 512 KiB tmpfs that the test mounts and unmounts
(root; elsewhere the ``tools`` tier). A prep of ``builtin:phantom@64`` into
4 bricks of 64^3 writes about 850 KB, one into 2 bricks of 8^3 about 50 KB.
"""

from __future__ import annotations

import errno
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from cluster import cli
from cluster.errors import UserError, WriteFailed
from cluster.volume.fileformat import is_prepared, open_prepared, write_bricks
from cluster.volume.h5files import HeldWrites
from cluster.volume.prepare import prepare
from cluster.volume.readers import load
from cluster.volume.stream import prepare_stream
from testkit import need

ROOT = Path(__file__).resolve().parents[2]
MPIEXEC = Path(sys.executable).parent / "mpiexec"
BIG = ["builtin:phantom@64", "--workers", "4", "--brick", "64", "--quiet"]
SMALL = ["builtin:phantom@16", "--workers", "2", "--brick", "8", "--quiet"]


def run_prep(out: Path, args: list[str], ranks: int = 0) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "cluster.cli", "prep", args[0], "-o", str(out), *args[1:]]
    if ranks:
        if not MPIEXEC.exists():
            need("mpi", f"no mpiexec beside {sys.executable}")
        cmd = [str(MPIEXEC), "-launcher", "fork", "-n", str(ranks), *cmd]
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)


def assert_one_line(r: subprocess.CompletedProcess, *needles: str) -> str:
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("npr-cluster: ") and "Traceback" not in r.stderr + r.stdout
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("ranks", [0, 2])
def test_a_full_disk_is_one_line_exit_1_and_nothing_left(full_disk, ranks):
    out = full_disk / "out.h5"
    r = run_prep(out, BIG, ranks)
    assert r.returncode == 1, (r.returncode, r.stderr)  # not 139 (h5py crashing on exit)
    assert_one_line(r, f"'{out}'", "no space left", "nothing was written")
    assert list(full_disk.iterdir()) == []  # no output, no temporary


def test_a_full_disk_leaves_an_existing_output_as_it_was(full_disk):
    out = full_disk / "out.h5"
    assert run_prep(out, SMALL).returncode == 0
    before = out.read_bytes()
    r = run_prep(out, BIG)
    assert r.returncode == 1, r.stderr
    assert_one_line(r, "no space left", f"'{out}' is left as it was")
    assert out.read_bytes() == before and [p.name for p in full_disk.iterdir()] == ["out.h5"]
    with open_prepared(out) as pf:
        assert pf.meta.brick == 8 and pf.brick(1).scalar.shape == (8, 8, 8)


@pytest.fixture(scope="module")
def small():
    return prepare(load("builtin:phantom@16"), 2, 8, progress=False)


def test_a_folder_removed_while_bricks_are_written(tmp_path, small):
    folder = tmp_path / "out"
    folder.mkdir()

    def bricks():
        yield small.bricks[0]
        shutil.rmtree(folder)
        yield small.bricks[1]

    with pytest.raises(WriteFailed, match="no longer exists; nothing was written") as err:
        write_bricks(folder / "p.h5", small.meta, bricks())
    assert err.value.exit_code == 1 and str(folder / "p.h5") in str(err.value)
    assert list(tmp_path.iterdir()) == []  # the folder is not made again


def test_a_folder_removed_during_the_statistics(tmp_path):
    folder = tmp_path / "out"
    folder.mkdir()

    def report(fraction, message):
        if folder.exists():
            shutil.rmtree(folder)

    volume = load("builtin:phantom@16")
    with pytest.raises(WriteFailed, match="no longer exists"):
        prepare_stream(volume, folder / "p.h5", 2, 8, progress=False, report=report)
    assert list(tmp_path.iterdir()) == []


def test_a_temporary_file_removed_while_written(tmp_path, small):
    existing = tmp_path / "p.h5"
    existing.write_bytes(b"an older output")

    def bricks():
        yield small.bricks[0]
        for tmp in tmp_path.glob(".p.h5.*.tmp"):
            tmp.unlink()
        yield small.bricks[1]

    with pytest.raises(WriteFailed, match="temporary file .* was removed .* left as it was"):
        write_bricks(existing, small.meta, bricks())
    assert [p.name for p in tmp_path.iterdir()] == ["p.h5"]
    assert existing.read_bytes() == b"an older output"


def test_a_failed_write_without_root(tmp_path):
    """The same path without a tmpfs: every write past 64 KiB fails with ENOSPC."""
    code = (
        "import errno, os, sys\n"
        "from cluster import cli\n"
        "real = os.pwrite\n"
        "def pwrite(fd, data, offset):\n"
        "    if offset + len(data) > 65536:\n"
        "        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))\n"
        "    return real(fd, data, offset)\n"
        "os.pwrite = pwrite\n"
        "sys.exit(cli.main(sys.argv[1:]))\n"
    )
    out = tmp_path / "out.h5"
    cmd = [sys.executable, "-c", code, "prep", BIG[0], "-o", str(out), *BIG[1:]]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert_one_line(r, "no space left", "nothing was written")
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def truncated(tmp_path, small):
    path = tmp_path / "cut here.h5"  # a space: the command in the message is quoted
    r = cli.main(["prep", "builtin:phantom@16", "-o", str(path), "--workers", "2", "--brick", "8",
                  "--quiet"])  # fmt: skip
    assert r == 0
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 2 // 3])
    return path, len(data)


def test_a_truncated_prepared_file_is_refused_naming_the_command(truncated, capsys):
    path, size = truncated
    assert is_prepared(path)  # so info, render and serve open it as a prepared file
    with pytest.raises(UserError) as err:
        open_prepared(path)
    message = str(err.value)
    assert f"prepared file '{path}' is truncated" in message and f"of {size} bytes" in message
    command = message.split("prepare it again: ", 1)[1]
    argv = shlex.split(command)
    assert argv[:2] == ["npr-cluster", "prep"] and argv[2:4] == ["builtin:phantom@16", "-o"]
    assert argv[4] == str(path) and argv[5:] == ["--workers", "2", "--brick", "8"]
    assert cli.main(["info", str(path)]) == 2
    assert capsys.readouterr().err.strip().count("\n") == 0
    assert cli.main([*argv[1:], "--quiet"]) == 0  # the command in the message mends it
    with open_prepared(path) as pf:
        assert pf.brick(1).scalar.shape == (8, 8, 8)


def test_a_truncated_file_that_lost_its_attributes(tmp_path):
    path = tmp_path / "x.h5"
    with h5py.File(path, "w") as fh:
        fh.create_dataset("v", data=np.arange(100_000, dtype=np.float64))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    assert not is_prepared(path)  # not known to be a prepared file: read as an input
    with pytest.raises(UserError, match=r"is truncated .* npr-cluster prep INPUT -o .* -"):
        open_prepared(path)


def test_held_writes_read_back_what_the_disk_refused(tmp_path, monkeypatch):
    f = HeldWrites(tmp_path / "t")
    try:
        f.write(b"abcd")
        real = os.pwrite

        def refuse(fd, data, offset):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        monkeypatch.setattr(os, "pwrite", refuse)
        f.seek(2)
        assert f.write(b"XYZ") == 3  # acknowledged: HDF5 never sees the failure
        f.seek(8)
        f.write(b"!")
        monkeypatch.setattr(os, "pwrite", real)
        f.seek(0)
        assert f.read() == b"abXYZ\0\0\0!" and (tmp_path / "t").read_bytes() == b"abcd"
        with pytest.raises(OSError, match="No space left"):
            f.check()
    finally:
        f.close()
