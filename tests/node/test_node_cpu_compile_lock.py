"""The CPU kernels' compile lock: one process of a machine compiles, the others wait."""

from __future__ import annotations

import subprocess
import sys

from cluster.node.cpu import cache_guard
from cluster.node.cpu.renderer import LOCK_NAME, compile_lock

# A second process's non-blocking try for the lock: prints "held" or "free".
_TRY = """
import fcntl, sys
with open(sys.argv[1], "a") as f:
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        print("held")
    else:
        print("free")
"""


def _other_process_sees(path) -> str:
    out = subprocess.run(
        [sys.executable, "-c", _TRY, str(path)], capture_output=True, text=True, check=True
    )
    return out.stdout.strip()


def test_compile_lock_excludes_other_processes_while_held(monkeypatch, tmp_path):
    # (a folder of its own: the suite's other processes take the real lock as they start)
    monkeypatch.setattr(cache_guard, "cache_folder", lambda: tmp_path)
    path = tmp_path / LOCK_NAME
    with compile_lock():
        assert path.is_file()
        assert _other_process_sees(path) == "held"
    assert _other_process_sees(path) == "free"


def test_compile_lock_holds_nothing_where_the_folder_cannot_be_written(monkeypatch, tmp_path):
    monkeypatch.setattr(cache_guard, "cache_folder", lambda: tmp_path / "missing" / "deeper")
    with compile_lock():  # no lock file can be made: the body still runs
        ran = True
    assert ran
    assert not (tmp_path / "missing").exists()
