"""The per-frame command broadcast: one fixed-size message, larger ones intact."""

from __future__ import annotations

import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from cluster.service import mpi
from testkit import need

ROOT = Path(__file__).resolve().parents[2]
MPIEXEC = Path(sys.executable).parent / "mpiexec"

pytestmark = [pytest.mark.mpi, pytest.mark.timeout(120)]


def test_typical_frame_command_fits_one_message():
    """A frame command without a changed style (the common case) is inline."""
    cmd = {
        "cmd": "frame",
        "seq": 123456,
        "version": 99,
        "style_version": 12,
        "view": {
            "eye": [1.234567, -2.345678, 3.456789],
            "center": [0.0, 0.0, 0.0],
            "up": [0.0, 1.0, 0.0],
            "projection": "perspective",
            "fov_y": 30.0,
            "ortho_height": 1.2,
            "size": [1024, 1024],
        },
    }
    assert len(pickle.dumps(cmd, protocol=pickle.HIGHEST_PROTOCOL)) <= mpi.INLINE_BYTES - 8


@pytest.mark.parametrize("ranks", [1, 3])
def test_commands_arrive_intact(ranks):
    if not MPIEXEC.exists():
        need("mpi", "no mpiexec beside this Python")
    proc = subprocess.run(
        [str(MPIEXEC), "-n", str(ranks), sys.executable, "tests/mpi/service_bcast.py"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=90,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "OK 5" in proc.stdout
