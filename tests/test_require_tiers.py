"""NPR_REQUIRE turns a skip for a missing tier into a failure (tests/conftest.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import testkit
from testkit import need

ROOT = Path(__file__).resolve().parent.parent


def test_need_skips_unless_the_tier_is_required(monkeypatch):
    monkeypatch.setattr(testkit, "REQUIRED", frozenset())
    with pytest.raises(pytest.skip.Exception, match="no GL here"):
        need("gl", "no GL here")
    monkeypatch.setattr(testkit, "REQUIRED", frozenset({"gl", "data"}))
    with pytest.raises(pytest.fail.Exception, match="requires the 'gl' tier"):
        need("gl", "no GL here")
    with pytest.raises(pytest.skip.Exception):
        need("mpi", "no mpiexec")  # not required: still a skip
    with pytest.raises(ValueError, match="unknown tier"):
        need("gpu", "typo")


def test_a_required_missing_tier_fails_the_run(tmp_path):
    """End to end: a test that finds no data folder fails under NPR_REQUIRE=data."""
    test = tmp_path / "test_probe.py"
    test.write_text(
        "from testkit import need\n\ndef test_probe():\n    need('data', 'probe: no data here')\n"
    )
    env = dict(os.environ, NPR_REQUIRE="data")
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs"]
    cmd += ["--rootdir", str(ROOT), "--confcutdir", str(ROOT / "tests"), str(test)]
    run = subprocess.run(
        cmd, capture_output=True, text=True, cwd=ROOT / "tests", env=env, timeout=60
    )
    assert run.returncode == 1 and "requires the 'data' tier" in run.stdout, run.stdout
    env["NPR_REQUIRE"] = ""
    run = subprocess.run(
        cmd, capture_output=True, text=True, cwd=ROOT / "tests", env=env, timeout=60
    )
    assert run.returncode == 0 and "1 skipped" in run.stdout, run.stdout


def test_unknown_tier_names_are_refused(monkeypatch):
    monkeypatch.setenv("NPR_REQUIRE", "gl,gpu")
    with pytest.raises(pytest.UsageError, match="gpu"):
        testkit._required()
    monkeypatch.setenv("NPR_REQUIRE", "all")
    assert testkit._required() == frozenset(testkit.TIERS)
