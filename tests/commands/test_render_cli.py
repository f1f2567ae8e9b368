"""``npr-cluster render`` end to end on a small built-in volume (GL, llvmpipe)."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from cluster.cli import main

pytestmark = [pytest.mark.gl, pytest.mark.timeout(240)]

SMALL = ["builtin:phantom@24", "--brick", "26", "--size", "48x48", "--quiet"]
MIN_PSNR_DB = 26.0
"""Workers 3 vs 1. Each brick is resampled on its own (1 worker: 24 texels for
24 voxels; 3 workers: 24 texels for 8-12 voxels, cubic upsampling), so the
texels and hence the pixels differ somewhat; measured 29.5 dB."""


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(255.0**2 / mse)


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    out = tmp_path_factory.mktemp("render")
    images = {}
    for workers in (1, 3):
        path = out / f"w{workers}.png"
        assert main(["render", *SMALL, "--workers", str(workers), "-o", str(path)]) == 0
        images[workers] = np.asarray(Image.open(path))
    return images


def test_render_writes_a_png_with_something_on_it(frames):
    img = frames[1]
    assert img.shape == (48, 48, 3) and img.dtype == np.uint8
    # The default preset's background is not the whole image.
    assert (np.abs(img.astype(int) - img[0, 0].astype(int)).sum(axis=2) > 30).mean() > 0.1


def test_three_workers_match_one(frames, artifacts):
    value = psnr(frames[1], frames[3])
    if value < MIN_PSNR_DB:
        Image.fromarray(np.concatenate([frames[1], frames[3]], axis=1)).save(
            artifacts / "render_cli_w1_w3.png"
        )
    assert value >= MIN_PSNR_DB, f"PSNR {value:.1f} dB"


def test_orbit_writes_frames_and_gif(tmp_path):
    out = tmp_path / "spin.png"
    args = ["render", *SMALL, "--size", "32x32", "--orbit", "4", "--gif", "-o", str(out)]
    assert main(args) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["spin.gif", "spin_000.png", "spin_001.png", "spin_002.png", "spin_003.png"]
    gif = Image.open(tmp_path / "spin.gif")
    assert gif.n_frames == 4
    a = np.asarray(Image.open(tmp_path / "spin_000.png"), np.float64)
    b = np.asarray(Image.open(tmp_path / "spin_001.png"), np.float64)
    assert np.abs(a - b).mean() > 1.0, "the eye must move between frames"


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--style", "preset:nope"], "preset"),
        (["--size", "48by48"], "--size"),
        (["--workers", "0"], "workers"),
        (["--gif"], "--orbit"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys, extra, needle):
    code = main(["render", *SMALL, *extra, "-o", str(tmp_path / "x.png")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and needle in err, err


def test_bad_documents_name_the_field(tmp_path, capsys):
    style = tmp_path / "s.json"
    style.write_text('{"sets": [{"silhouette": {"width": 7}}]}')
    view = tmp_path / "v.json"
    view.write_text('{"projection": "fisheye"}')
    missing = tmp_path / "nope.h5"
    cases = [
        (["builtin:phantom@32", "--style", str(style)], "width"),
        (["builtin:phantom@32", "--view", str(view)], "projection"),
        ([str(missing)], "nope.h5"),
    ]
    for argv, needle in cases:
        code = main(["render", *argv, "--brick", "16", "--quiet", "-o", str(tmp_path / "x.png")])
        err = capsys.readouterr().err.strip()
        assert code == 2, argv
        assert len(err.splitlines()) == 1 and needle in err, err


def test_damaged_prepared_file_exits_2(tmp_path, capsys):
    from testkit import corrupt_brick

    good = tmp_path / "p.h5"
    prep = ["prep", "builtin:phantom@24", "-o", str(good), "--workers", "2", "--brick", "16"]
    assert main([*prep, "--quiet"]) == 0
    bad = corrupt_brick(good, tmp_path / "bad.h5", brick=1)
    capsys.readouterr()
    out = tmp_path / "x.png"
    code = main(
        ["render", str(bad), "--workers", "2", "--size", "16x16", "--quiet", "-o", str(out)]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and "cannot read brick 1" in err and "\n" not in err
    assert not out.exists()


def test_a_renderer_failure_is_internal_exit_1_not_bad_input(capsys, monkeypatch, tmp_path):
    """No GL here (or a shader that does not build) is not the user's fault: exit 1."""
    from cluster import cli
    from cluster.errors import InternalError, UserError
    from cluster.node import RendererError
    from cluster.node.gl import context

    assert issubclass(RendererError, InternalError) and not issubclass(RendererError, UserError)

    def no_gl(*args, **kwargs):
        raise RendererError("no EGL display (test)")

    monkeypatch.setattr(context, "create_context", no_gl)
    monkeypatch.setattr("cluster.node.create_context", no_gl)
    out = tmp_path / "x.png"
    args = ["render", "builtin:phantom@16", "--brick", "16", "-o", str(out), "--quiet"]
    rc = cli.main([*args, "--backend", "gl"])
    err = capsys.readouterr().err
    assert rc == 1 and "internal failure: no EGL display (test)" in err
    assert not out.exists()
    # The default backend renders without GL where the CPU one can run.
    from cluster.node.backend import numba_available

    if numba_available():
        assert cli.main(args) == 0 and out.is_file()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--style", "preset:nope"], "unknown preset 'nope'"),
        (["--style", "missing-style.json"], "missing-style.json"),
        (["--view", "missing-view.json"], "missing-view.json"),
        (["--workers", "0"], "--workers"),
    ],
)
def test_bad_options_fail_before_the_volume_is_prepared(
    capsys, monkeypatch, tmp_path, extra, message
):
    from cluster import cli

    cache = tmp_path / "cache"
    cache.mkdir()
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(cache))
    out = tmp_path / "x.png"
    rc = cli.main(["render", "builtin:phantom@24", "--brick", "16", "-o", str(out), *extra])
    err = capsys.readouterr().err
    assert rc == 2 and message in err, err
    assert list(cache.iterdir()) == []  # nothing was prepared
    assert "bricks" not in err  # and no progress bar started


def test_an_unwritable_output_fails_before_any_work(capsys, monkeypatch, tmp_path):
    from cluster import cli

    cache = tmp_path / "cache"
    cache.mkdir()
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(cache))
    rc = cli.main(["render", "builtin:phantom@24", "-o", str(tmp_path / "no" / "x.png")])
    assert rc == 2 and "does not exist" in capsys.readouterr().err
    assert list(cache.iterdir()) == []
