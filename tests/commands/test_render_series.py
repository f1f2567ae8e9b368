"""``npr-cluster render SERIES.h5 --time T|A:B``: a step of a prepared series renders as a
3-D prepared file of that step with the series' shared tables; a range writes every
step; an animation's view ``time`` keys show the keyed step per frame; bad ``--time``
values and time keys are one line and exit 2."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from PIL import Image

from cluster.cli import main
from cluster.movies.writer import read_movie
from cluster.offline import OfflineRenderer
from cluster.volume import open_series
from cluster.volume.fileformat import write_bricks
from cluster.volume.prepare import build_meta, iter_bricks
from cluster.volume.series_file import open_prepared_series

SOURCE = "builtin:series@24:4"
WORKERS, BRICK = 2, 16
ARGS = ["--size", "64x64", "--backend", "cpu", "--quiet"]
SHARED = (
    "levels",
    "thresholds",
    "magnitude_scale",
    "value_range",
    "histogram",
    "histogram_edges",
    "index_histogram",
)


@pytest.fixture(scope="module")
def series_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("series") / "s.h5"
    argv = ["prep", SOURCE, "-o", str(out), "--workers", str(WORKERS), "--brick", str(BRICK)]
    assert main([*argv, "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def singles(series_file, tmp_path_factory):
    """``render --time t`` of every step."""
    where = tmp_path_factory.mktemp("singles")
    return [_render(series_file, where, f"one{t}.png", "--time", str(t)) for t in range(4)]


def _render(volume, tmp_path, name, *extra):
    out = tmp_path / name
    assert main(["render", str(volume), *extra, "-o", str(out), *ARGS]) == 0
    return np.asarray(Image.open(out)).astype(np.int16)


def _step_as_3d(series_file, t, path):
    """Step ``t`` prepared as one 3-D volume from the input, under the series' tables."""
    series = open_series(SOURCE)
    assert series is not None
    step = series.step(t)
    with open_prepared_series(series_file) as ps:
        own = build_meta(step, WORKERS, BRICK)
        assert own.bricks == ps.meta.bricks and own.tree == ps.meta.tree
        forced = dataclasses.replace(own, **{k: getattr(ps.meta, k) for k in SHARED})
    return write_bricks(path, forced, iter_bricks(step, forced))


@pytest.mark.parametrize("t", [0, 3])
def test_step_renders_as_a_3d_file_of_that_step(series_file, tmp_path, t):
    flat = _step_as_3d(series_file, t, tmp_path / f"step{t}.h5")
    mine = _render(series_file, tmp_path, "series.png", "--time", str(t))
    theirs = _render(flat, tmp_path, "flat.png", "--workers", str(WORKERS))
    assert mine.shape == (64, 64, 3)
    assert np.abs(mine - theirs).max() <= 1


def test_steps_differ_and_a_range_writes_each_step(series_file, singles, tmp_path):
    assert np.abs(singles[0] - singles[3]).mean() > 1.0, "the blobs move between steps"
    assert np.abs(singles[1] - singles[2]).mean() > 1.0
    out = tmp_path / "run.png"
    argv = ["render", str(series_file), "--time", "1:3", "-o", str(out), *ARGS]
    assert main(argv) == 0
    names = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("run"))
    assert names == ["run_001.png", "run_002.png", "run_003.png"]
    for t in (1, 2, 3):
        again = np.asarray(Image.open(tmp_path / f"run_{t:03d}.png")).astype(np.int16)
        np.testing.assert_array_equal(again, singles[t])
    movie = tmp_path / "evolution.mp4"
    argv = ["render", str(series_file), "--time", "0:3", "-o", str(movie), *ARGS]
    assert main(argv) == 0
    frames = read_movie(movie).astype(np.int16)
    assert frames.shape == (4, 64, 64, 3)
    for i, frame in enumerate(frames):
        # H.264 at CRF 10 is near-lossless: each frame is closest to its own step
        errors = [np.abs(frame - s).mean() for s in singles]
        assert int(np.argmin(errors)) == i and errors[i] < 3.0, errors


@pytest.mark.parametrize(
    ("time", "needle"),
    [
        ("4", "time index 4 is outside the series"),
        ("-1", "time index -1 is outside the series"),
        ("2:9", "time index 9 is outside the series"),
        ("x", "--time must be a step index"),
        ("1.5", "--time must be a step index"),
        ("3:1", "first step 3 is after its last 1"),
    ],
)
def test_bad_time_exits_2_with_one_line(series_file, tmp_path, capsys, time, needle):
    code = main(["render", str(series_file), "--time", time, "-o", str(tmp_path / "x.png"), *ARGS])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and needle in err, err
    if "outside" in needle:
        assert "steps 0 .. 3" in err, err
    assert not list(tmp_path.glob("x*"))


@pytest.mark.parametrize(
    ("volume", "extra", "needle"),
    [
        ("builtin:phantom@16", ["--time", "1"], "--time 1: 'builtin:phantom@16' is one 3-D"),
        (SOURCE, ["--time", "1"], "npr-cluster prep builtin:series@24:4 -o SERIES.h5"),
        (None, [], "give --time T or --time A:B"),
        (None, ["--time", "1", "--workers", "3"], "has 2 bricks"),
        (None, ["--time", "0:2", "--orbit", "3"], "cannot be combined with --orbit"),
    ],
)
def test_time_on_the_wrong_input_exits_2_with_one_line(
    series_file, tmp_path, capsys, volume, extra, needle
):
    volume = str(series_file) if volume is None else volume
    code = main(["render", volume, *extra, "-o", str(tmp_path / "x.png"), *ARGS])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and needle in err, err


def _animation(tmp_path, keys):
    path = tmp_path / "a.json"
    path.write_text(json.dumps(keys))
    return str(path)


def test_animation_time_keys_show_the_keyed_step_per_frame(
    series_file, singles, tmp_path, monkeypatch
):
    loads = []
    set_time = OfflineRenderer.set_time

    def counted(self, t):
        loads.append(t)
        set_time(self, t)

    monkeypatch.setattr(OfflineRenderer, "set_time", counted)
    # Key 0 shows --time 1; key 1 keys step 3 one second later. At 4 fps the
    # steps are 1, 1.5, 2, 2.5, 3, rounded to the nearest, halves up.
    keys = [{"t": 0}, {"t": 1, "view": {"time": 3}}]
    out = tmp_path / "anim.png"
    argv = ["render", str(series_file), "--animation", _animation(tmp_path, keys), "--fps", "4"]
    assert main([*argv, "--time", "1", "-o", str(out), *ARGS]) == 0
    for i, t in enumerate([1, 2, 2, 3, 3]):
        frame = np.asarray(Image.open(tmp_path / f"anim_{i:03d}.png")).astype(np.int16)
        np.testing.assert_array_equal(frame, singles[t], err_msg=f"frame {i} shows step {t}")
    assert not (tmp_path / "anim_005.png").exists()
    assert loads == [1, 2, 3], "the bricks load only when the step changes"


@pytest.mark.parametrize(("extra", "step"), [([], 0), (["--time", "2"], 2)])
def test_animation_without_time_keys_shows_the_base_step(
    series_file, singles, tmp_path, extra, step
):
    movie = tmp_path / "still.mp4"
    keys = [{"t": 0}, {"t": 0.5}]
    argv = ["render", str(series_file), "--animation", _animation(tmp_path, keys), "--fps", "4"]
    assert main([*argv, *extra, "-o", str(movie), *ARGS]) == 0
    frames = read_movie(movie).astype(np.int16)
    assert frames.shape == (3, 64, 64, 3)
    for frame in frames:
        errors = [np.abs(frame - s).mean() for s in singles]
        assert int(np.argmin(errors)) == step and errors[step] < 3.0, errors


@pytest.mark.parametrize(
    ("volume", "keys", "needle"),
    [
        (None, [{"t": 0}, {"t": 1, "view": {"time": 4}}], "key 1: view 'time' 4 is outside"),
        (None, [{"t": 0, "view": {"time": 1.5}}], "key 0: view 'time' must be a step index"),
        (None, [{"t": 0, "view": {"time": -1}}], "key 0: view 'time' must be a step index"),
        (None, [{"t": 0, "time": 2}], "key 0: unknown field 'time' (a key's step goes in"),
        ("builtin:phantom@16", [{"t": 0, "view": {"time": 0}}], "key 0: view 'time' 0 keys"),
    ],
)
def test_bad_time_keys_exit_2_with_one_line(series_file, tmp_path, capsys, volume, keys, needle):
    volume = str(series_file) if volume is None else volume
    anim = _animation(tmp_path, keys)
    argv = ["render", volume, "--animation", anim, "-o", str(tmp_path / "x.png"), *ARGS]
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and needle in err and "a.json" in err, err
    if "outside" in needle:
        assert "steps 0 .. 3" in err, err
    if "phantom" in volume:
        assert "one 3-D volume, not a prepared time series" in err, err
    assert not list(tmp_path.glob("x*"))
