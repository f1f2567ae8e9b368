"""Bad time series give one UserError naming the step (index and file) or the
field; ``info`` describes a series; code that takes one 3-D volume (render,
serve, resolve) refuses a series in one line, never taking one of its steps;
``prep`` prepares one (in one process, or with the ranks of mpiexec sharing the steps)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import nibabel as nib
import nrrd
import numpy as np
import pytest
import tifffile
import zarr

from cluster.cli import main
from cluster.errors import UserError
from cluster.volume import load_volume, open_series, resolve
from cluster.volume.series_file import open_prepared_series
from testkit import need
from testkit.volumes import write_series_h5

ROOT = Path(__file__).resolve().parents[2]
MPIEXEC = Path(sys.executable).parent / "mpiexec"


def _folder(tmp_path, arrays, suffix=".h5"):
    folder = tmp_path / "steps"
    folder.mkdir()
    for k, a in enumerate(arrays):
        path = folder / f"s{k}{suffix}"
        if suffix == ".h5":
            with h5py.File(path, "w") as fh:
                fh["v"] = a
        else:
            nrrd.write(str(path), a, index_order="C")
    return folder


# --------------------------------------------------------------------------- steps


@pytest.mark.parametrize("suffix", [".h5", ".nrrd"])
def test_steps_of_different_shapes(tmp_path, suffix):
    arrays = [np.zeros((3, 4, 5), np.uint8)] * 2 + [np.zeros((3, 4, 6), np.uint8)]
    folder = _folder(tmp_path, arrays, suffix)
    with pytest.raises(UserError, match=rf"step 2 \('.*s2{suffix}'\): shape .*\(3, 4, 6\)"):
        open_series(folder)


def test_steps_of_different_dtypes(tmp_path):
    arrays = [np.zeros((3, 4, 5), np.uint8), np.zeros((3, 4, 5), np.float32)]
    folder = _folder(tmp_path, arrays)
    with pytest.raises(UserError, match=r"step 1 \('.*s1\.h5'\): dtype float32 differs .*uint8"):
        open_series(folder)


def test_step_of_different_spacing(tmp_path):
    folder = _folder(tmp_path, [np.zeros((3, 4, 5), np.uint8)] * 3)
    with h5py.File(folder / "s1.h5", "r+") as fh:
        fh["v"].attrs["spacing"] = (2.0, 1.0, 1.0)
    with pytest.raises(UserError, match=r"step 1 \('.*s1\.h5'\): spacing"):
        open_series(folder)


def test_unreadable_step_file(tmp_path):
    folder = _folder(tmp_path, [np.zeros((3, 4, 5), np.uint8)] * 3)
    (folder / "s1.h5").write_bytes(b"\x89HDF\r\n\x1a\n broken")
    with pytest.raises(UserError, match=r"step 1 \('.*s1\.h5'\)"):
        open_series(folder)


def test_missing_step_file(tmp_path):
    folder = _folder(tmp_path, [np.zeros((3, 4, 5), np.uint8)] * 3)
    s = open_series(folder)
    assert s is not None
    (folder / "s2.h5").unlink()
    s.step(0)
    with pytest.raises(UserError, match=r"step 2 \('.*s2\.h5'\): the file is missing"):
        s.step(2)


def test_a_folder_with_other_files(tmp_path):
    folder = _folder(tmp_path, [np.zeros((3, 4, 5), np.uint8)] * 2)
    (folder / "notes.txt").write_text("run 7")
    with pytest.raises(UserError, match="'notes.txt' is not a 3-D volume file"):
        open_series(folder)


def test_a_glob_that_matches_nothing(tmp_path):
    with pytest.raises(UserError, match="no volume files match"):
        open_series(str(tmp_path / "step*.h5"))


def test_time_index_outside_the_series(tmp_path):
    s = open_series(write_series_h5(tmp_path / "s.h5", np.zeros((3, 4, 5, 6), np.uint8)))
    assert s is not None
    for bad in (3, -1):
        with pytest.raises(UserError, match=rf"time index {bad} is outside .*steps 0 \.\. 2"):
            s.step(bad)


def test_nan_in_a_step(tmp_path):
    arr = np.zeros((3, 4, 5, 6), np.float32)
    arr[1, 2, 2, 2] = np.nan
    s = open_series(write_series_h5(tmp_path / "s.h5", arr))
    assert s is not None
    s.step(0)
    with pytest.raises(UserError, match=r"step 1 .*NaN"):
        s.step(1)


# --------------------------------------------------------------------------- times


@pytest.mark.parametrize(
    "times, match",
    [
        ([0.0, 1.0, 1.0, 2.0], r"times\[2\] = 1 follows times\[1\] = 1"),
        ([0.0, 2.0, 1.0, 3.0], r"times\[2\] = 1 follows times\[1\] = 2"),
        ([0.0, 1.0, 2.0], "3 times given for a series of 4 steps"),
        ([0.0, np.nan, 2.0, 3.0], r"times\[1\] is nan"),
    ],
)
def test_bad_times_attribute(tmp_path, times, match):
    path = write_series_h5(tmp_path / "s.h5", np.zeros((4, 3, 4, 5), np.uint8), times)
    with pytest.raises(UserError, match=rf"dataset 'series' times: .*{match}"):
        open_series(path)


@pytest.mark.parametrize(
    "name, text, match",
    [
        ("times.json", json.dumps([0, 2, 1]), r"times\.json': times must increase"),
        ("times.json", json.dumps({"t": [0, 1, 2]}), "JSON list of numbers"),
        ("times.json", "[0, 1,", "not valid JSON"),
        ("times.txt", "0\n1\nlater\n", "time 2 is 'later'"),
        ("times.txt", "0 1", "2 times given for a series of 3 steps"),
    ],
)
def test_bad_times_sidecar(tmp_path, name, text, match):
    folder = _folder(tmp_path, [np.zeros((3, 4, 5), np.uint8)] * 3)
    (folder / name).write_text(text)
    with pytest.raises(UserError, match=match):
        open_series(folder)


def test_both_times_sidecars(tmp_path):
    folder = _folder(tmp_path, [np.zeros((3, 4, 5), np.uint8)] * 2)
    (folder / "times.json").write_text("[0, 1]")
    (folder / "times.txt").write_text("0 1")
    with pytest.raises(UserError, match="both times.json and times.txt"):
        open_series(folder)


# --------------------------------------------------------------------------- 5-D


def test_5d_hdf5_dataset(tmp_path):
    path = tmp_path / "s.h5"
    with h5py.File(path, "w") as fh:
        fh["fields"] = np.zeros((2, 3, 3, 4, 5), np.float32)
    with pytest.raises(UserError, match=r"dataset 'fields' is 5-D, shape \(2, 3, 3, 4, 5\)"):
        open_series(path)
    with pytest.raises(UserError, match="5-D"):
        open_series(path, dataset="fields")


def test_5d_nifti(tmp_path):
    path = tmp_path / "multi.nii"
    nib.save(nib.Nifti1Image(np.zeros((3, 4, 5, 2, 3), np.float32), np.eye(4)), str(path))
    with pytest.raises(UserError, match="is 5-D"):
        open_series(path)


def test_several_channels(tmp_path):
    tif = tmp_path / "lapse.tif"
    tifffile.imwrite(tif, np.zeros((2, 3, 2, 4, 5), np.uint8), imagej=True,
                     metadata={"axes": "TZCYX"})  # fmt: skip
    with pytest.raises(UserError, match="axis 'C' has 2 entries"):
        open_series(tif)
    store = tmp_path / "lapse.zarr"
    root = zarr.open_group(str(store), mode="w")
    root.create_array("0", data=np.zeros((2, 2, 3, 4, 5), np.uint8))
    root.attrs["multiscales"] = [
        {"axes": ["t", "c", "z", "y", "x"], "datasets": [{"path": "0"}], "version": "0.4"}
    ]
    with pytest.raises(UserError, match="axis 'c' has 2 entries"):
        open_series(store)


def test_several_4d_datasets(tmp_path):
    path = tmp_path / "s.h5"
    with h5py.File(path, "w") as fh:
        fh["a"] = np.zeros((2, 3, 4, 5), np.uint8)
        fh["b"] = np.zeros((2, 3, 4, 5), np.uint8)
    with pytest.raises(UserError, match=r"several 4-D datasets \(a, b\); pick one"):
        open_series(path)
    s = open_series(path, dataset="b")
    assert s is not None and s.labels[0].endswith(":b[0]")


def test_bad_builtin_series():
    with pytest.raises(UserError, match="step count T must be an integer, got 'x'"):
        open_series("builtin:series@16:x")
    with pytest.raises(UserError, match=r"size N must be in \[2, 2048\], got 1"):
        open_series("builtin:series@1:4")


# --------------------------------------------------------------------------- info


def test_info_on_a_series(tmp_path, capsys):
    arr = np.zeros((4, 3, 4, 5), np.uint16)
    path = write_series_h5(tmp_path / "s.h5", arr, [0.0, 0.25, 0.5, 0.75])
    assert main(["info", str(path), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["kind"] == "series"
    assert rec["steps"] == 4
    assert rec["times"] == [0.0, 0.25, 0.5, 0.75]
    assert (rec["time_first"], rec["time_last"], rec["time_step"]) == (0.0, 0.75, 0.25)
    assert rec["shape_zyx"] == [3, 4, 5] and rec["dtype"] == "uint16"
    assert main(["info", str(path)]) == 0
    text = capsys.readouterr().out
    assert "time series of 4 steps" in text
    assert "0 .. 0.75 (uniform, step 0.25)" in text
    assert "(3, 4, 5) per step" in text


def test_info_on_uneven_times(tmp_path, capsys):
    folder = _folder(tmp_path, [np.zeros((3, 4, 5), np.uint8)] * 3)
    (folder / "times.txt").write_text("0 1 5")
    assert main(["info", str(folder), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["time_step"] is None and rec["times"] == [0.0, 1.0, 5.0]
    assert main(["info", str(folder)]) == 0
    assert "0 .. 5 (not uniform)" in capsys.readouterr().out


def test_info_on_a_bad_series_exits_2(tmp_path, capsys):
    folder = _folder(tmp_path, [np.zeros((3, 4, 5), np.uint8), np.zeros((3, 4, 6), np.uint8)])
    assert main(["info", str(folder)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "step 1" in err[0] and "s1.h5" in err[0]


def test_info_on_a_3d_volume_is_unchanged(tmp_path, capsys):
    assert main(["info", "builtin:phantom@8", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["kind"] == "input" and rec["shape_zyx"] == [8, 8, 8]


# --------------------------------------------------------------------------- refusal


def _sources(tmp_path):
    return [
        "builtin:series@8:3",
        str(write_series_h5(tmp_path / "s.h5", np.zeros((3, 4, 5, 6), np.uint8))),
        str(_folder(tmp_path, [np.zeros((3, 4, 5), np.uint8)] * 3)),
    ]


def test_render_refuses_a_series_in_one_line(tmp_path, capsys):
    for src in _sources(tmp_path):
        args = ["render", src, "-o", str(tmp_path / "f.png"), "--quiet"]
        assert main(args) == 2, src
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        assert "is a time series of 3 steps" in err[0]
        assert "render reads a prepared series: npr-cluster prep" in err[0], err
        assert not (tmp_path / "f.png").exists()


def test_prep_of_a_series_writes_a_prepared_series(tmp_path, capsys):
    for i, src in enumerate(_sources(tmp_path)):
        out = tmp_path / f"p{i}.h5"
        args = ["prep", src, "-o", str(out), "--workers", "1", "--brick", "8", "--quiet"]
        assert main(args) == 0, (src, capsys.readouterr().err)
        with open_prepared_series(out) as ps:
            assert ps.steps == 3 and ps.brick(0, 2).scalar.shape == (8, 8, 8)


def test_resolve_and_load_volume_refuse_a_series(tmp_path):
    for src in _sources(tmp_path):
        with pytest.raises(UserError, match="time series of 3 steps, and this takes one 3-D"):
            resolve(src, 1, 8, progress=False)
        with pytest.raises(UserError, match="time series of 3 steps"):
            load_volume(src)
    assert load_volume("builtin:phantom@8").shape_zyx == (8, 8, 8)


def _mpi_prep(src, out, ranks, *extra):
    if not MPIEXEC.exists():
        need("mpi", f"no mpiexec beside {sys.executable}")
    cmd = [str(MPIEXEC), "-launcher", "fork", "-n", str(ranks), sys.executable, "-m", "cluster.cli"]
    cmd += ["prep", str(src), "-o", str(out), "--workers", "3", "--brick", "8", "--quiet", *extra]
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("ranks", [2, 3])
def test_prep_under_mpiexec_shares_the_steps_and_writes_the_same_bytes(tmp_path, ranks):
    # float32 (two statistics passes), 12 steps (8 sampled, shared between the ranks)
    rng = np.random.default_rng(5)
    src = write_series_h5(tmp_path / "s.h5", rng.normal(size=(12, 9, 10, 11)).astype(np.float32))
    alone = tmp_path / "alone.h5"
    args = ["prep", str(src), "-o", str(alone), "--workers", "3", "--brick", "8", "--quiet"]
    assert main(args) == 0
    out = tmp_path / "p.h5"
    proc = _mpi_prep(src, out, ranks)
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes() == alone.read_bytes()


def test_prep_under_mpiexec_a_bad_step_is_one_line_and_nothing_left(tmp_path):
    rng = np.random.default_rng(6)
    arrays = [rng.normal(size=(9, 10, 11)).astype(np.float32) for _ in range(12)]
    arrays[1][2, 3, 4] = np.nan  # step 1 is not sampled: rank 1 finds it while writing
    folder = _folder(tmp_path, arrays)
    out = tmp_path / "p.h5"
    proc = _mpi_prep(folder, out, 2)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "rank 1: step 1 (" in lines[0] and "NaN" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.suffix == ".tmp"]
