"""Fixtures of the volume tests: a real full disk."""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest

from testkit import need


@pytest.fixture
def full_disk(tmp_path):
    """A folder on a 512 KiB tmpfs of its own (unmounted afterwards)."""
    if os.geteuid() != 0:
        need("tools", "a small tmpfs for a full disk needs root (mount -t tmpfs)")
    if shutil.which("mount") is None:
        need("tools", "no mount command here")
    folder = tmp_path / "small"
    folder.mkdir()
    cmd = ["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(folder)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    if r.returncode != 0:
        need("tools", f"mount -t tmpfs failed here: {r.stderr.strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], capture_output=True, timeout=30, check=True)
