"""``npr-cluster prep`` and ``info`` through the CLI: outputs, JSON record, every bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

from cluster.cli import main
from cluster.volume import open_prepared
from testkit import need

ROOT = Path(__file__).resolve().parents[2]


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def _h5(path: Path, data: np.ndarray, name: str = "volume") -> Path:
    with h5py.File(path, "w") as fh:
        fh[name] = data
    return path


def _small(tmp_path: Path) -> Path:
    data = np.random.default_rng(0).integers(0, 4000, (12, 10, 14)).astype(np.uint16)
    return _h5(tmp_path / "small.h5", data)


def test_prep_then_info_json(capsys, tmp_path):
    out = tmp_path / "out.h5"
    rc, _, err = _run(capsys, "prep", "builtin:phantom@20", "-o", str(out), "--workers", "3",
                      "--brick", "12", "--quiet")  # fmt: skip
    assert rc == 0 and err == ""
    assert out.is_file() and [p.name for p in tmp_path.iterdir()] == ["out.h5"]
    rc, text, _ = _run(capsys, "info", str(out), "--json")
    assert rc == 0
    rec = json.loads(text)
    assert rec["kind"] == "prepared" and rec["format_version"] == 1
    assert rec["shape_zyx"] == [20, 20, 20] and rec["dtype"] == "uint16"
    assert rec["spacing_zyx"] == [1.0, 1.0, 1.0] and rec["value_range"][0] == 0
    assert rec["workers"] == 3 and rec["brick"] == 12 and len(rec["bricks"]) == 3
    assert rec["mse_lloyd_max"] <= rec["mse_uniform"]
    assert rec["codebook_mean_error_deg"] <= 5.5 and rec["codebook_max_error_deg"] <= 10.5
    with open_prepared(out) as pf:
        for b, want in zip(rec["bricks"], pf.meta.bricks, strict=True):
            assert b["voxel_lo_zyx"] == want["voxel_lo_zyx"]
            assert b["ghost_hi_zyx"] == want["ghost_hi_zyx"]
    rc, text, _ = _run(capsys, "info", str(out))
    assert rc == 0 and "workers           3" in text and "MSE Lloyd-Max" in text


def test_info_input_json(capsys, tmp_path):
    path = _small(tmp_path)
    rc, text, _ = _run(capsys, "info", str(path), "--json")
    rec = json.loads(text)
    assert rc == 0 and rec["kind"] == "input" and rec["shape_zyx"] == [12, 10, 14]
    with h5py.File(path) as fh:
        d = fh["volume"][()]
    assert rec["value_range"] == [float(d.min()), float(d.max())]


def test_prep_real_ct(capsys, tmp_path, shared_data):
    src = shared_data / "headsq_quarter_ct.h5"
    if not src.is_file():
        need("data", "headsq_quarter_ct.h5 not in ../shared/data")
    out = tmp_path / "h.h5"
    rc, _, _ = _run(capsys, "prep", str(src), "-o", str(out), "--workers", "5", "--brick", "32",
                    "--quiet")  # fmt: skip
    assert rc == 0
    with open_prepared(out) as pf:
        m = pf.meta
        assert m.spacing_zyx == (1.5, 3.2, 3.2) and m.mse_lloyd_max < m.mse_uniform
        b = pf.brick(4)
        assert b.scalar.shape == (32, 32, 32) and (b.direction < 240).any()


def _bad_cases(tmp_path: Path) -> list[tuple[list[str], str]]:
    good = _small(tmp_path)
    out = str(tmp_path / "o.h5")
    no3d = tmp_path / "flat.h5"
    with h5py.File(no3d, "w") as fh:
        fh["x"] = np.zeros((4, 4))
    raw = tmp_path / "r.raw"
    np.zeros(100, np.uint16).tofile(raw)
    (tmp_path / "r.json").write_text(json.dumps({"shape": [4, 5, 6], "dtype": "uint16"}))
    tiny = _h5(tmp_path / "tiny.h5", np.zeros((5, 1, 5), np.uint16))
    empty = _h5(tmp_path / "empty.h5", np.zeros((0, 5, 5), np.uint16))
    nan = np.ones((4, 4, 4), np.float32)
    nan[1, 1, 1] = np.nan
    nanf = _h5(tmp_path / "nan.h5", nan)
    garbage = tmp_path / "junk.h5"
    garbage.write_bytes(b"not an hdf5 file at all")
    prep = ["prep", "--quiet"]
    return [
        ([*prep, str(tmp_path / "missing.h5"), "-o", out, "--workers", "2"], "not found"),
        ([*prep, str(garbage), "-o", out, "--workers", "2"], "cannot read"),
        ([*prep, str(no3d), "-o", out, "--workers", "2"], "no 3-D dataset"),
        ([*prep, str(good), "-o", out, "--workers", "2", "--dataset", "nope"], "'nope'"),
        ([*prep, str(raw), "-o", out, "--workers", "2"], "bytes"),
        ([*prep, str(tiny), "-o", out, "--workers", "2"], "at least 2 voxels"),
        ([*prep, str(empty), "-o", out, "--workers", "2"], "at least 2 voxels"),
        ([*prep, str(nanf), "-o", out, "--workers", "2"], "NaN"),
        ([*prep, str(good), "-o", out, "--workers", "0"], "--workers"),
        ([*prep, str(good), "-o", out, "--workers", "2", "--brick", "7"], "--brick"),
        ([*prep, str(good), "-o", out, "--workers", "2", "--brick", "1025"], "--brick"),
        (
            [*prep, str(good), "-o", str(tmp_path / "no" / "o.h5"), "--workers", "2"],
            "does not exist",
        ),
        ([*prep, str(good), "-o", str(tmp_path), "--workers", "2"], "folder"),
        ([*prep, "builtin:nothing", "-o", out, "--workers", "2"], "unknown built-in"),
        (["info", str(tmp_path / "missing.h5")], "not found"),
    ]


def test_bad_inputs_exit_2_with_one_line(capsys, tmp_path):
    for argv, needle in _bad_cases(tmp_path):
        rc, out, err = _run(capsys, *argv)
        assert rc == 2, (argv, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], (argv, err)
        assert "Traceback" not in err
        assert not (tmp_path / "o.h5").exists()
        leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".o.h5")]
        assert leftovers == []


def test_unwritable_output_folder(capsys, tmp_path):
    if os.geteuid() == 0:
        # Root may write any ordinary folder; /proc/sys refuses new files even to root.
        ro = Path("/proc/sys")
        if not ro.is_dir() or os.access(ro, os.W_OK):
            need("tools", "no folder here that root cannot write (/proc/sys is missing)")
        rc, _, err = _run(capsys, "prep", str(_small(tmp_path)), "-o", str(ro / "o.h5"),
                          "--workers", "2", "--quiet")  # fmt: skip
        assert rc == 2 and "not writable" in err
        return
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        rc, _, err = _run(capsys, "prep", str(_small(tmp_path)), "-o", str(ro / "o.h5"),
                          "--workers", "2", "--quiet")  # fmt: skip
        assert rc == 2 and "not writable" in err
    finally:
        ro.chmod(0o700)


def test_subprocess_exit_status(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "cluster.cli",
            "prep",
            "builtin:phantom",
            "-o",
            str(tmp_path / "o.h5"),
            "--workers",
            "-3",
        ],  # fmt: skip
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "--workers" in proc.stderr
