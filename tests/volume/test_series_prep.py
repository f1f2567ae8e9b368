"""Preparing a time series into one file: shared tables and geometry, per-step bricks
read alone, the 3-D reader refusing the file, interrupted writes leaving nothing."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import hdf5plugin
import numpy as np
import pytest

from cluster.cli import main
from cluster.errors import UserError, WriteFailed
from cluster.volume import open_prepared, open_series, resolve
from cluster.volume.fileformat import SERIES_KIND, write_bricks
from cluster.volume.prepare import build_meta, iter_bricks
from cluster.volume.series import VolumeSeries, default_times
from cluster.volume.series_file import BLOSC_LZ4, Layout, open_prepared_series
from cluster.volume.series_prep import prepare_series, sample_steps
from cluster.volume.seriesreaders import builtin_series
from cluster.volume.types import FORMAT_VERSION
from testkit import need

ROOT = Path(__file__).resolve().parents[2]
FIELDS = ("scalar", "direction", "magnitude", "block_min", "block_max")
GEOMETRY = ("origin_xyz", "step_xyz", "lo_xyz", "hi_xyz")


def _prep(tmp_path, source="builtin:series@24:5", workers=2, brick=16, name="s.h5"):
    out = tmp_path / name
    args = ["prep", source, "-o", str(out), "--workers", str(workers), "--brick", str(brick)]
    assert main([*args, "--quiet"]) == 0
    return out


def test_sample_steps_are_evenly_spaced_with_first_and_last():
    assert sample_steps(1) == [0]
    assert sample_steps(5) == [0, 1, 2, 3, 4]
    assert sample_steps(8) == list(range(8))
    for steps in (9, 16, 100, 1000):
        s = sample_steps(steps)
        assert len(s) == 8 and s[0] == 0 and s[-1] == steps - 1
        assert s == sorted(set(s))
        gaps = np.diff(s)
        assert gaps.max() - gaps.min() <= 1


def test_prep_writes_one_file_for_the_whole_series(tmp_path):
    out = _prep(tmp_path, "builtin:series@24:12")
    with open_prepared_series(out) as ps:
        assert ps.steps == 12 and len(ps) == 12
        np.testing.assert_array_equal(ps.times, np.arange(12.0))
        assert list(ps.sample_steps) == sample_steps(12)
        assert ps.meta.workers == 2 and ps.meta.brick == 16
        assert ps.meta.shape_zyx == (24, 24, 24) and ps.meta.source == "builtin:series@24:12"
        assert ps.step_value_range.shape == (12, 2)
        first = ps.brick(1, 0)
        assert first.scalar.shape == (16, 16, 16) and first.scalar.dtype == np.uint8
        # the blobs move: steps differ, geometry does not
        last = ps.brick(1, 11)
        assert not np.array_equal(first.scalar, last.scalar)
        for key in GEOMETRY:
            np.testing.assert_array_equal(getattr(first, key), getattr(last, key))
    with h5py.File(out, "r") as fh:
        assert fh.attrs["kind"] == SERIES_KIND
        assert int(fh.attrs["format_version"]) != FORMAT_VERSION  # a 3-D reader refuses it
        scalar = fh["bricks/0/scalar"]
        assert scalar.shape == (12, 16, 16, 16) and scalar.chunks == (1, 16, 16, 16)
        # Blosc's LZ4 (docs/format.md, "Compression, measured")
        assert fh.attrs["compression"] == BLOSC_LZ4
        filters = scalar.id.get_create_plist()
        assert [filters.get_filter(i)[0] for i in range(filters.get_nfilters())] == [
            hdf5plugin.BLOSC_ID
        ]
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_a_series_file_is_never_taken_for_a_3d_file(tmp_path):
    out = _prep(tmp_path)
    with pytest.raises(
        UserError, match="is a prepared time series of 5 steps.*open_prepared_series"
    ):
        open_prepared(out)
    with pytest.raises(UserError, match="is a prepared time series of 5 steps"):
        resolve(str(out), 2, 16, progress=False)
    assert open_series(out) is None  # nor for an input series
    flat = tmp_path / "flat.h5"
    args = ["prep", "builtin:phantom@16", "-o", str(flat), "--workers", "2", "--brick", "16"]
    assert main([*args, "--quiet"]) == 0
    with pytest.raises(UserError, match="is a prepared 3-D volume, not a time series"):
        open_prepared_series(flat)


@pytest.mark.parametrize("t", [0, 2, 4])
def test_step_brick_equals_a_3d_prep_of_that_step_with_the_shared_tables(tmp_path, t):
    source = "builtin:series@24:5"
    out = _prep(tmp_path, source, workers=3, brick=12)
    series = open_series(source)
    assert series is not None
    step = series.step(t)
    with open_prepared_series(out) as ps:
        shared = ps.meta
        own = build_meta(step, 3, 12)
        assert own.bricks == shared.bricks and own.tree == shared.tree  # one geometry
        forced = dataclasses.replace(
            own,
            levels=shared.levels,
            thresholds=shared.thresholds,
            magnitude_scale=shared.magnitude_scale,
        )
        flat = write_bricks(tmp_path / f"step{t}.h5", forced, iter_bricks(step, forced))
        with open_prepared(flat) as pf:
            for k in range(3):
                a, b = ps.brick(k, t), pf.brick(k)
                for key in (*FIELDS, *GEOMETRY):
                    np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


def test_shared_tables_pool_the_sampled_steps(tmp_path):
    """A step's own table differs from the shared one (so the test above is not trivial),
    and the shared range covers every sampled step's values."""
    source = "builtin:series@24:5"
    out = _prep(tmp_path, source)
    series = open_series(source)
    assert series is not None
    with open_prepared_series(out) as ps:
        own = [build_meta(series.step(t), 2, 16) for t in range(5)]
        assert any(not np.array_equal(m.thresholds, ps.meta.thresholds) for m in own)
        lo, hi = ps.meta.value_range
        assert lo == min(m.value_range[0] for m in own)
        assert hi == max(m.value_range[1] for m in own)
        np.testing.assert_array_equal(ps.step_value_range, [m.value_range for m in own])


def test_float_series_from_4d_hdf5_keeps_times(tmp_path):
    rng = np.random.default_rng(3)
    data = rng.normal(size=(3, 10, 11, 12)).astype(np.float32)
    data[2] += 5.0  # the last step reaches beyond the others
    src = tmp_path / "f.h5"
    with h5py.File(src, "w") as fh:
        fh["v"] = data
        fh["v"].attrs["times"] = [0.5, 1.0, 2.5]
    out = _prep(tmp_path, str(src), workers=2, brick=10)
    with open_prepared_series(out) as ps:
        np.testing.assert_array_equal(ps.times, [0.5, 1.0, 2.5])
        assert ps.meta.value_range == (float(data.min()), float(data.max()))
        assert ps.meta.dtype == "float32"
        np.testing.assert_allclose(ps.step_value_range[2], [data[2].min(), data[2].max()])


def test_time_and_brick_indices_outside_the_series(tmp_path):
    out = _prep(tmp_path)
    with open_prepared_series(out) as ps:
        for t in (5, -1, 100):
            with pytest.raises(UserError, match=rf"time index {t} is outside the series"):
                ps.brick(0, t)
        with pytest.raises(UserError, match="time index must be an integer"):
            ps.brick(0, 1.5)  # type: ignore[arg-type]
        with pytest.raises(UserError, match=r"brick index must be in \[0, 1\], got 2"):
            ps.brick(2, 0)


def _failing_series(fail_at: int, exc: BaseException) -> VolumeSeries:
    def read(i: int) -> np.ndarray:
        if i == fail_at:
            raise exc
        return np.full((8, 9, 10), i * 10, np.uint16)

    return VolumeSeries(
        "failing", "failing", (8, 9, 10), np.dtype(np.uint16), (1.0, 1.0, 1.0),
        default_times(4), [f"f{i}" for i in range(4)], read,
    )  # fmt: skip


@pytest.mark.parametrize("exc", [OSError("device gone"), KeyboardInterrupt()])
def test_an_interrupted_series_write_leaves_nothing(tmp_path, exc):
    """A read that fails (or an interrupt) after two steps are written."""
    out = tmp_path / "s.h5"
    calls = {"n": 0}
    series = _failing_series(-1, exc)
    base = series.reader

    def read(i: int) -> np.ndarray:
        calls["n"] += 1
        if calls["n"] > 6:  # 4 statistics reads, then steps 0 and 1 are written
            raise exc
        return base(i)  # type: ignore[return-value]

    series.reader = read
    expected = UserError if isinstance(exc, Exception) else KeyboardInterrupt
    with pytest.raises(expected):
        prepare_series(series, out, 2, 8, progress=False)
    assert calls["n"] == 7
    assert list(tmp_path.iterdir()) == []
    out.write_bytes(b"an older file")
    series.reader, calls["n"] = read, 0
    with pytest.raises(expected):
        prepare_series(series, out, 2, 8, progress=False)
    assert out.read_bytes() == b"an older file"
    assert [p.name for p in tmp_path.iterdir()] == ["s.h5"]


def test_a_full_disk_is_one_line_and_leaves_nothing(full_disk):
    # 8 steps x 2 bricks x 3 fields x 32^3 texels, uncompressed: 1.5 MB > 512 KiB
    series = open_series("builtin:series@32:8")
    assert series is not None
    out = full_disk / "s.h5"
    with pytest.raises(WriteFailed, match="no space left on the device") as caught:
        prepare_series(series, out, 2, 32, progress=False, layout=Layout(None))
    assert "nothing was written" in str(caught.value) and "\n" not in str(caught.value)
    assert list(full_disk.iterdir()) == []


def test_a_bad_step_names_the_step_and_writes_nothing(tmp_path):
    out = tmp_path / "s.h5"
    with pytest.raises(UserError, match=r"step 2 \('f2'\): cannot read it: unreadable"):
        prepare_series(_failing_series(2, ValueError("unreadable")), out, 2, 8, progress=False)
    assert list(tmp_path.iterdir()) == []


def test_a_truncated_series_file_is_refused_with_the_command_again(tmp_path):
    out = _prep(tmp_path, "builtin:series@24:5", workers=2, brick=16)
    size = out.stat().st_size
    with open(out, "r+b") as fh:
        fh.truncate(size // 2)
    with pytest.raises(UserError, match="is truncated") as caught:
        open_prepared_series(out)
    msg = str(caught.value)
    assert "npr-cluster prep builtin:series@24:5 -o" in msg and "--workers 2 --brick 16" in msg


PROBE = (
    "import sys\n"
    "from cluster import cli\n"
    "rc = cli.main(sys.argv[1:])\n"
    "status = open('/proc/self/status').read().split('VmHWM:')[1]\n"
    "print(int(status.split()[0]) / 1024)\n"
    "sys.exit(rc)\n"
)


def _peak_mb(tmp_path: Path, steps: int) -> float:
    # 128^3 uint16 steps: generating one step (float32 temporaries) and its
    # statistics set the peak, well above the interpreter's fixed footprint.
    out = tmp_path / f"t{steps}.h5"
    cmd = [sys.executable, "-c", PROBE, "prep", f"builtin:series@128:{steps}", "-o", str(out)]
    cmd += ["--workers", "2", "--brick", "32", "--quiet"]
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return float(r.stdout.split()[-1])


def test_prep_memory_stays_bounded_as_the_series_grows(tmp_path):
    if not Path("/proc/self/status").is_file():
        need("tools", "no /proc/self/status here (the peak RSS of a process)")
    short, long = _peak_mb(tmp_path, 4), _peak_mb(tmp_path, 16)
    assert abs(long - short) <= 0.1 * short, (short, long)


def test_native_bricks_keep_each_bricks_own_shape(tmp_path):
    out = _prep(tmp_path, "builtin:series@20:3", workers=3, brick="native")  # type: ignore[arg-type]
    flat = tmp_path / "flat.h5"
    args = ["prep", "builtin:phantom@20", "-o", str(flat), "--workers", "3", "--brick", "native"]
    assert main([*args, "--quiet"]) == 0
    with open_prepared_series(out) as ps, open_prepared(flat) as pf:
        assert ps.meta.bricks == pf.meta.bricks
        for k in range(3):
            assert ps.brick(k, 2).scalar.shape == pf.brick(k).scalar.shape


def test_info_describes_a_prepared_series(tmp_path, capsys):
    out = _prep(tmp_path, "builtin:series@24:12")
    assert main(["info", str(out), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["kind"] == "prepared" and rec["format_version"] == 2
    assert rec["steps"] == 12 and rec["times"] == list(range(12))
    assert rec["sample_steps"] == sample_steps(12) and rec["workers"] == 2
    assert main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "prepared time series of 12 steps" in text and "steps             12" in text


@pytest.mark.parametrize(
    "layout",
    [Layout(None, 8), Layout("gzip", 8, 1), Layout("lzf", 8), Layout(BLOSC_LZ4, 8, 5)],
    ids=["none", "gzip", "lzf", "blosc-lz4"],
)
def test_every_layout_reads_back_the_same_bricks(tmp_path, layout):
    series = builtin_series("builtin:series@20:3")
    ref = prepare_series(series, tmp_path / "ref.h5", 2, 16, progress=False)
    out = prepare_series(series, tmp_path / "out.h5", 2, 16, progress=False, layout=layout)
    with open_prepared_series(ref) as a, open_prepared_series(out) as b:
        for t in range(3):
            for k in range(2):
                x, y = a.brick(k, t), b.brick(k, t)
                for key in ("scalar", "direction", "magnitude", "block_min", "block_max"):
                    np.testing.assert_array_equal(getattr(x, key), getattr(y, key))
