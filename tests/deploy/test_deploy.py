"""deploy/*.sh pass shellcheck; the hostfile example is well formed."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from testkit import need

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"


def test_scripts_pass_shellcheck():
    shellcheck = shutil.which("shellcheck")
    if shellcheck is None:
        need("tools", "shellcheck is not installed")
    scripts = sorted(DEPLOY.glob("*.sh"))
    assert len(scripts) >= 3
    r = subprocess.run([shellcheck, *map(str, scripts)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr


def test_scripts_refuse_missing_arguments():
    for script in sorted(DEPLOY.glob("*.sh")):
        r = subprocess.run(["bash", str(script)], capture_output=True, text=True, timeout=30)
        assert r.returncode == 2 and "usage" in r.stderr, script.name


def test_hostfile_example_lines_are_host_slots():
    lines = [
        line.strip()
        for line in (DEPLOY / "hostfile.example").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    assert lines
    for line in lines:
        host, slots = line.split(":")
        assert host and int(slots) >= 1
