"""The cache folder (cluster.volume.cachefiles) and ``npr-cluster cache``: what is
listed, what ``clear`` removes, the size cap's least-recently-used eviction, and
locks that leave no file behind. Tiny phantoms (16^3 voxels, 8^3 bricks)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cluster import cli
from cluster.errors import UserError
from cluster.volume import resolve
from cluster.volume.cachefiles import (
    FRESH_S,
    MAX_ENV,
    entries,
    evict,
    held,
    in_use,
    lock,
    lock_path,
    max_bytes,
    parse_duration,
    parse_size,
)
from testkit import ROOT

DAY = 86400.0


@pytest.fixture
def folder(monkeypatch, tmp_path) -> Path:
    path = tmp_path / "cache"
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(path))
    monkeypatch.delenv(MAX_ENV, raising=False)
    return path


def prepared(*sizes: int) -> list[Path]:
    return [resolve(f"builtin:phantom@{n}", 2, brick=8, progress=False) for n in sizes]


def used_ago(path: Path, seconds: float) -> None:
    t = time.time() - seconds
    os.utime(path, (t, t))


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    rc = cli.main(["cache", *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_list_shows_what_was_prepared_and_clear_removes_it(folder, capsys):
    a, b = prepared(16, 20)
    used_ago(a, 3 * DAY)
    rc, out, _ = run_cli(capsys, "list")
    assert rc == 0
    assert f"cache folder {folder}: 2 prepared files" in out
    assert "builtin:phantom@16 (16x16x16), 2 workers, 8^3 bricks" in out
    assert "builtin:phantom@20" in out and a.name in out and b.name in out
    assert "3 d ago" in out and "just now" in out
    assert out.index(b.name) < out.index(a.name)  # most recently used first
    size = f"{a.stat().st_size / 1024:.1f} KiB"
    assert size in out

    rc, out, _ = run_cli(capsys, "clear", "--older-than", "1d")
    assert rc == 0 and "removed 1 files" in out
    assert not a.exists() and b.exists()
    rc, out, _ = run_cli(capsys, "clear")
    assert rc == 0 and not b.exists()
    assert list(folder.iterdir()) == []
    _, out, _ = run_cli(capsys, "list")
    assert "0 prepared files" in out


def test_the_cap_evicts_the_least_recently_used_file(folder, monkeypatch, capsys):
    old, middle = prepared(16, 18)
    used_ago(old, 2 * DAY)
    used_ago(middle, DAY)
    each = old.stat().st_size
    # Room for about two files: preparing a third must evict exactly the oldest.
    monkeypatch.setenv(MAX_ENV, str(int(2.5 * each)))
    (new,) = prepared(20)
    assert not old.exists() and middle.exists() and new.exists()
    assert "cache over its cap" in capsys.readouterr().err
    # Using a file makes it recent: now 'new' is the least recently used one.
    used_ago(new, 3 * DAY)
    assert resolve("builtin:phantom@18", 2, brick=8, progress=False) == middle
    removed = evict(each, quiet=True)
    assert [e.path for e in removed] == [new]


def test_the_cap_never_removes_a_file_in_use_or_just_used(folder):
    a, b, c = prepared(16, 18, 20)
    used_ago(a, DAY)
    used_ago(b, DAY)
    with in_use(a):
        assert held(a) and lock_path(a).exists()
        removed = evict(0, quiet=True)
    assert [e.path for e in removed] == [b]  # a in use, c used just now (< FRESH_S)
    assert a.exists() and c.exists() and FRESH_S >= 10
    assert not lock_path(a).exists()  # the last holder took its lock file along


def test_clear_keeps_a_file_in_use_and_says_so(folder, capsys):
    (a,) = prepared(16)
    with in_use(a):
        rc, out, _ = run_cli(capsys, "clear")
        assert rc == 0 and "kept" in out and "in use" in out and a.exists()
        _, out, _ = run_cli(capsys, "list")
        assert "[in use]" in out
    run_cli(capsys, "clear")
    assert not a.exists()


def test_no_lock_file_is_left_after_a_clean_exit(folder):
    code = (
        "from cluster.volume import resolve; "
        "print(resolve('builtin:phantom@16', 2, brick=8, progress=False))"
    )
    env = {**os.environ, "NPR_CLUSTER_CACHE": str(folder)}
    r = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in folder.iterdir())
    assert names == [Path(r.stdout.strip()).name], names
    # A lock file left by a killed process holds no lock: clear removes it.
    stale = folder / "phantom-16-w9-b8-000000000000000000000000.lock"
    stale.write_text("")
    assert not held(stale.with_suffix(".h5"))
    cli.main(["cache", "clear"])
    assert list(folder.iterdir()) == []


def test_a_waiter_never_trusts_a_lock_file_removed_under_it(folder):
    """Two holders in turn: each leaves nothing, and a second lock works after the first."""
    target = folder / "x-w1-b8-000000000000000000000000.h5"
    with lock(target):
        assert held(target)
    assert not lock_path(target).exists()
    with lock(target), in_use(folder / "other-w1-b8-000000000000000000000000.h5"):
        assert held(target)
    assert list(folder.iterdir()) == []


def test_an_unwritable_cache_folder_is_one_line_and_exit_2(monkeypatch, tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(blocker / "cache"))
    with pytest.raises(UserError, match="cache folder .* is not writable"):
        prepared(16)
    rc = cli.main(["render", "builtin:phantom@16", "-o", str(tmp_path / "x.png"), "--workers", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "is not writable" in err and "Traceback" not in err
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(blocker))
    rc, _, err = run_cli(capsys, "clear")
    assert rc == 2 and err.count("\n") == 1 and "is not a folder" in err
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        monkeypatch.setenv("NPR_CLUSTER_CACHE", str(ro))
        rc, _, err = run_cli(capsys, "clear")
        assert rc == 2 and "is not writable" in err


def test_sizes_durations_and_the_cap_setting(monkeypatch, capsys):
    assert parse_size("10G", "x") == 10 * 1024**3 and parse_size("512", "x") == 512
    assert parse_size("1.5MiB", "x") == int(1.5 * 1024**2)
    assert parse_duration("7d", "x") == 7 * DAY and parse_duration("12h", "x") == 12 * 3600
    for bad in ("ten", "5q", "-1d", ""):
        with pytest.raises(UserError, match="--older-than must be a duration"):
            parse_duration(bad, "--older-than")
    monkeypatch.delenv(MAX_ENV, raising=False)
    assert max_bytes() == 10 * 1024**3
    monkeypatch.setenv(MAX_ENV, "none")
    assert max_bytes() is None
    monkeypatch.setenv(MAX_ENV, "lots")
    with pytest.raises(UserError, match=MAX_ENV):
        max_bytes()
    rc, _, err = run_cli(capsys, "clear", "--max-size", "big")
    assert rc == 2 and "--max-size must be a size" in err
    assert entries(Path("/nonexistent/npr-cache")) == []
