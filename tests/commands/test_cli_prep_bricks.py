"""``prep --brick native|auto|N --memory-per-worker SIZE`` and what ``info`` says of it."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import h5py
import numpy as np
import pytest

from cluster.cli import main
from cluster.volume import open_prepared
from testkit.volumes import ODD_SHAPE, ODD_SPACING, write_odd

SHAPE, SPACING = ODD_SHAPE, ODD_SPACING  # (z, y, x): odd, no power of two


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture
def odd(tmp_path: Path) -> Path:
    return write_odd(tmp_path / "odd.h5")


def _info(capsys, path: Path) -> tuple[dict, str]:
    rc, text, _ = _run(capsys, "info", str(path), "--json")
    assert rc == 0
    rc, plain, _ = _run(capsys, "info", str(path))
    assert rc == 0
    return json.loads(text), plain


@pytest.mark.parametrize("workers", range(1, 9))
def test_native_prep_and_info(capsys, tmp_path, odd, workers):
    out = tmp_path / "out.h5"
    rc, _, err = _run(capsys, "prep", str(odd), "-o", str(out), "--workers", str(workers),
                      "--brick", "native")  # fmt: skip
    assert rc == 0
    assert "resampled" not in err
    rec, plain = _info(capsys, out)
    assert rec["shape_zyx"] == list(SHAPE) and rec["spacing_zyx"] == list(SPACING)
    assert rec["brick_request"] == "native" and rec["workers"] == workers
    assert rec["resampled"] is None and rec["resampled_xyz"] == [1.0, 1.0, 1.0]
    voxels = 0
    with open_prepared(out) as pf:
        for i, b in enumerate(rec["bricks"]):
            ext = [h - lo for lo, h in zip(b["voxel_lo_zyx"], b["voxel_hi_zyx"], strict=True)]
            voxels += int(np.prod(ext))
            assert b["texels_zyx"] == [n + 2 for n in ext]
            assert list(pf.brick(i).scalar.shape) == b["texels_zyx"]
    assert voxels == int(np.prod(SHAPE))
    assert rec["brick"] == max(max(b["texels_zyx"]) for b in rec["bricks"])
    biggest = max(rec["bricks"], key=lambda b: np.prod(b["texels_zyx"]))["texels_zyx"]
    size = " x ".join(str(v) for v in biggest[::-1])
    assert rec["bricks_text"] == f"{workers} native bricks, up to {size} texels (x, y, z)"
    assert f"wrote {out} ({rec['bricks_text']})" in err
    assert f"bricks            {rec['bricks_text']}" in plain and "resampled" not in plain


def test_resampling_is_said_at_prep_and_in_info(capsys, tmp_path, odd):
    out = tmp_path / "out.h5"
    rc, _, err = _run(capsys, "prep", str(odd), "-o", str(out), "--workers", "2",
                      "--brick", "12")  # fmt: skip
    assert rc == 0
    line = (
        "resampled 1.9x, 2.9x, 1.2x along x, y, z to fit 12^3 bricks; "
        "--brick native keeps full resolution"
    )
    assert err.count("resampled") == 1 and line in err.splitlines()
    rec, plain = _info(capsys, out)
    assert rec["resampled"] == line and rec["brick_request"] == "12"
    assert rec["resampled_xyz"] == pytest.approx([1.9, 2.9, 1.2])
    assert f"  {line}" in plain.splitlines() and "2 bricks of 12^3" in plain
    assert all(b["texels_zyx"] == [12, 12, 12] for b in rec["bricks"])


def test_auto_within_a_budget(capsys, tmp_path, odd):
    out = tmp_path / "out.h5"
    rc, _, err = _run(capsys, "prep", str(odd), "-o", str(out), "--workers", "2",
                      "--brick", "auto", "--memory-per-worker", "40K")  # fmt: skip
    assert rc == 0
    rec, _ = _info(capsys, out)
    assert rec["brick_request"] == "auto" and rec["memory_per_worker"] == 40 * 1024
    assert max(np.prod(b["texels_zyx"]) * 7 for b in rec["bricks"]) <= 40 * 1024
    assert rec["resampled"] is not None and rec["resampled"] in err
    assert "to fit 40.0 KiB per worker (--memory-per-worker)" in rec["resampled"]
    rc, _, err = _run(capsys, "prep", str(odd), "-o", str(out), "--workers", "2",
                      "--brick", "auto")  # fmt: skip
    assert rc == 0 and "resampled" not in err
    rec, _ = _info(capsys, out)
    assert rec["resampled"] is None and rec["memory_per_worker"] == 2 << 30


def test_upsampled_bricks_say_nothing(capsys, tmp_path, odd):
    out = tmp_path / "out.h5"
    rc, _, err = _run(capsys, "prep", str(odd), "-o", str(out), "--workers", "2", "--brick", "48")
    assert rc == 0 and "resampled" not in err and "2 bricks of 48^3" in err
    rec, _ = _info(capsys, out)
    assert rec["resampled"] is None and max(rec["resampled_xyz"]) < 1


def test_files_without_the_brick_fields_still_read(capsys, tmp_path, odd):
    out = tmp_path / "out.h5"
    assert _run(capsys, "prep", str(odd), "-o", str(out), "--workers", "2", "--brick", "12",
                "--quiet")[0] == 0  # fmt: skip
    with h5py.File(out, "r+") as fh:
        # --brick N: the budget does not shape the bricks and is not stored
        assert "memory_per_worker" not in fh.attrs
        del fh.attrs["brick_request"]
        bricks = json.loads(fh.attrs["bricks"])
        for b in bricks:
            del b["texels_zyx"]
        fh.attrs["bricks"] = json.dumps(bricks)
    rec, plain = _info(capsys, out)
    assert rec["brick_request"] is None and rec["memory_per_worker"] is None
    assert all(b["texels_zyx"] == [12, 12, 12] for b in rec["bricks"])
    assert rec["resampled"] is not None and "2 bricks of 12^3" in plain


BAD = [
    (["--brick", "2"], "--brick must be native, auto or an integer in [8, 1024]"),
    (["--brick", "7"], "--brick must be native, auto or an integer in [8, 1024]"),
    (["--brick", "2048"], "--brick must be native, auto or an integer in [8, 1024]"),
    (["--brick", "natve"], "--brick must be native, auto or an integer in [8, 1024]"),
    (["--brick", "1000"], "--brick 1000 needs 6.5 GiB per worker, above --memory-per-worker 2G"),
    (["--brick", "64", "--memory-per-worker", "1M"], "--brick 64 needs 1.8 MiB per worker"),
    (["--brick", "native", "--memory-per-worker", "32K"], "--brick native needs "),
    (["--brick", "auto", "--memory-per-worker", "3K"], "--memory-per-worker 3K fits no brick"),
    (["--memory-per-worker", "1K"], "--memory-per-worker 1K fits no brick"),
    (["--memory-per-worker", "lots"], "--memory-per-worker must be a size such as 2G"),
    (["--memory-per-worker", "0"], "--memory-per-worker must be a size such as 2G"),
]


@pytest.mark.parametrize(("extra", "message"), BAD)
def test_bad_brick_and_budget_exit_2_with_one_line(capsys, tmp_path, odd, extra, message):
    out = tmp_path / "out.h5"
    rc, _, err = _run(capsys, "prep", str(odd), "-o", str(out), "--workers", "2", *extra)
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("npr-cluster: ")
    assert message in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["odd.h5"]


def test_a_truncated_auto_file_names_the_command_with_its_budget(capsys, tmp_path, odd):
    out = tmp_path / "out.h5"
    argv = ["prep", str(odd), "-o", str(out), "--workers", "2", "--brick", "auto"]
    assert _run(capsys, *argv, "--memory-per-worker", "40K", "--quiet")[0] == 0
    with open_prepared(out) as pf:
        want = [b["texels_zyx"] for b in pf.meta.bricks]
    data = out.read_bytes()
    out.write_bytes(data[: len(data) * 2 // 3])
    rc, _, err = _run(capsys, "info", str(out))
    assert rc == 2
    command = err.strip().split("prepare it again: ", 1)[1]
    assert command.endswith("--workers 2 --brick auto --memory-per-worker 40960")
    assert _run(capsys, *shlex.split(command)[1:], "--quiet")[0] == 0
    with open_prepared(out) as pf:
        assert [b["texels_zyx"] for b in pf.meta.bricks] == want
