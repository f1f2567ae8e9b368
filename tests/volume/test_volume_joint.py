"""The 2-D histogram (scalar index x magnitude byte) stored at prep, and its compact form."""

from __future__ import annotations

import dataclasses
import shutil
import weakref

import h5py
import numpy as np
import pytest

from cluster.cli import main
from cluster.host.startup import StartupStatus
from cluster.service.assemble import prepare_host
from cluster.service.options import ServeOptions, volume_info
from cluster.volume import (
    open_prepared,
    open_prepared_series,
    open_series,
    prepare_file,
    prepare_series,
)
from cluster.volume.bricksize import DEFAULT_MEMORY, brick_size
from cluster.volume.joint import (
    brick_joint,
    compact,
    counted,
    decode,
    joint_histogram,
    of_brick,
    zero_counts,
)
from cluster.volume.readers import load
from testkit.volumes import volume


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """One native-brick volume prepared for 1 and for 3 bricks."""
    tmp = tmp_path_factory.mktemp("joint")
    src = tmp / "in.h5"
    with h5py.File(src, "w") as fh:
        fh.create_dataset("v", data=volume((14, 17, 19), np.uint16, seed=3))
    native = brick_size("native", DEFAULT_MEMORY)
    return {p: prepare_file(load(src), tmp / f"p{p}.h5", p, native, False) for p in (1, 3)}


def test_every_voxel_counts_once_whatever_the_split(files):
    with open_prepared(files[1]) as one, open_prepared(files[3]) as three:
        h1, h3 = one.meta.histogram2d, three.meta.histogram2d
        assert h1 is not None and h1.shape == (256, 256) and h1.dtype == np.int64
        assert h1.sum() == 14 * 17 * 19  # the ghost texels of a brick are not counted
        assert np.array_equal(h1, h3)  # native texels are voxels: a split changes nothing
        # The value axis is the index histogram of the statistics pass (counted on voxels).
        assert np.array_equal(h1.sum(axis=1), one.meta.index_histogram)
        assert np.count_nonzero(h1.sum(axis=0)) > 20  # gradients spread over the bytes
        brick = one.brick(0)
        want = np.zeros((256, 256), np.int64)
        np.add.at(want, (brick.scalar[1:-1, 1:-1, 1:-1], brick.magnitude[1:-1, 1:-1, 1:-1]), 1)
        assert np.array_equal(h1, want)


def test_counted_sums_the_bricks_it_passes_and_holds_none_while_the_next_is_made(files):
    with open_prepared(files[3]) as pf:
        bricks = [pf.brick(i) for i in range(3)]
    want = sum(of_brick(b) for b in bricks)
    freed = []

    def made():  # each brick a fresh copy; the previous one must be gone by the next
        last = None
        for b in bricks:
            freed.append(last is None or last() is None)
            fresh = dataclasses.replace(b, scalar=b.scalar.copy())
            last = weakref.ref(fresh)
            yield fresh
            del fresh

    total = zero_counts()
    passed = []
    for brick in counted(made(), total):
        passed.append(brick.index)
        del brick
    assert passed == [0, 1, 2] and freed == [True, True, True]
    assert np.array_equal(total, want) and total.sum() == 14 * 17 * 19


def test_a_file_without_it_is_counted_from_its_bricks(files, tmp_path, capsys):
    old = tmp_path / "old.h5"
    shutil.copy(files[3], old)
    with h5py.File(old, "r+") as fh:
        del fh["meta/histogram2d"]
    assert main(["info", str(old)]) == 0
    text = capsys.readouterr().out
    assert "2-D histogram     not stored (serve counts it from the bricks" in text
    assert main(["info", str(files[3])]) == 0
    assert "2-D histogram     stored (256 scalar indices" in capsys.readouterr().out
    with open_prepared(old) as pf, open_prepared(files[3]) as new:
        assert pf.meta.histogram2d is None
        assert "histogram2d" not in volume_info(pf.meta, str(old))
        counted = joint_histogram(pf)
        assert pf.meta.histogram2d is counted
        assert np.array_equal(counted, new.meta.histogram2d)
        assert volume_info(pf.meta, str(old))["histogram2d"] == compact(counted)
    # serve counts it on start, says so in one line, and its hello carries it.
    opts = ServeOptions(volume=str(old), bind="tcp://127.0.0.1:0", brick="native")
    setup = prepare_host(opts, 3, StartupStatus(say=lambda line: None))
    printed = capsys.readouterr().out
    assert printed.count("stores no 2-D histogram; counted it from its bricks") == 1
    assert np.array_equal(setup["meta"].histogram2d, counted)


def test_compact_form_is_log_scaled_bytes_by_gradient_rows():
    counts = np.zeros((256, 256), np.int64)
    counts[10, 0] = 1000  # index 10, magnitude byte 0 -> row 0
    counts[10, 3] = 24  # same row (bytes 0..3), so 1024 there
    counts[200, 255] = 1  # the top row
    info = compact(counts)
    assert (info["value_bins"], info["gradient_bins"], info["max"], info["total"]) == (
        256,
        64,
        1024,
        1025,
    )
    rows = decode(info)
    assert rows.shape == (64, 256) and rows.dtype == np.uint8
    assert rows[0, 10] == 255 and rows[63, 200] == round(255 * np.log(2) / np.log(1025))
    assert np.count_nonzero(rows) == 2
    assert (
        compact(np.ones((256, 256), np.int64))["log"]
        == compact(np.full((256, 256), 7, np.int64))["log"]
    )  # all 255
    with pytest.raises(ValueError, match="histogram2d.log holds 3 bytes"):
        decode({**info, "log": "AAAA"})


def test_a_series_counts_every_step_and_its_hello_carries_it(tmp_path, capsys):
    out = prepare_series(open_series("builtin:series@12:3"), tmp_path / "s.h5", 2, 8, False)
    with open_prepared_series(out) as ps:
        want = sum(brick_joint(ps.brick(k, t).scalar, ps.brick(k, t).magnitude)
                   for k in range(2) for t in range(3))  # fmt: skip
        assert np.array_equal(ps.meta.histogram2d, want) and want.sum() == 3 * 2 * 6**3
        assert volume_info(ps.meta, str(out), ps.times)["histogram2d"] == compact(want)
    assert main(["info", str(out)]) == 0
    assert (
        "2-D histogram     stored (256 scalar indices x 256 magnitude bytes over every step)"
        in (capsys.readouterr().out)
    )
