"""``--brick native|auto|N`` and ``--memory-per-worker`` on serve, launch and render.

The same parsing and messages as ``prep``: a bad value is one line naming the
option, exit 2, nothing prepared. ``render --brick native`` renders what
rendering the prepared native file does.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cluster.cli import build_parser, main
from cluster.commands.launch import serve_options
from cluster.errors import UserError
from cluster.host.startup import StartupStatus
from cluster.service.assemble import open_front, prepare_host
from cluster.service.options import ServeOptions
from cluster.volume import open_prepared
from cluster.volume.bricksize import BrickSize, parse_memory
from testkit.volumes import ODD_SHAPE, ODD_SPACING, odd_native_texels, write_odd

SHAPE, SPACING = ODD_SHAPE, ODD_SPACING  # (z, y, x): odd, no power of two
TINY = ["--size", "32x32", "--backend", "cpu", "--quiet"]


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    path = tmp_path / "cache"
    path.mkdir()
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(path))
    return path


@pytest.fixture
def odd(tmp_path: Path) -> Path:
    return write_odd(tmp_path / "odd.h5")


def bricks_of(path: str | Path) -> tuple[str, list[tuple[int, int, int]]]:
    with open_prepared(path) as pf:
        meta = pf.meta
    return meta.brick_request, [tuple(int(v) for v in b["texels_zyx"]) for b in meta.bricks]


def test_render_native_equals_rendering_the_prepared_native_file(capsys, cache, odd, tmp_path):
    own = tmp_path / "native.h5"
    assert main(["prep", str(odd), "-o", str(own), "--workers", "2", "--brick", "native",
                 "--quiet"]) == 0  # fmt: skip
    direct, via = tmp_path / "direct.png", tmp_path / "via.png"
    assert main(["render", str(own), "--workers", "2", *TINY, "-o", str(direct)]) == 0
    assert main(["render", str(odd), "--workers", "2", "--brick", "native", *TINY,
                 "-o", str(via)]) == 0  # fmt: skip
    [made] = cache.glob("*-w2-bnative-*.h5")
    assert bricks_of(made) == ("native", odd_native_texels(2))
    a, b = np.asarray(Image.open(direct)), np.asarray(Image.open(via))
    assert a.shape == (32, 32, 3) and a.std() > 0
    assert np.array_equal(a, b)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--brick", "huge"], "--brick must be native, auto or an integer in [8, 1024]"),
        (["--brick", "4"], "--brick must be native, auto or an integer in [8, 1024]"),
        (["--memory-per-worker", "lots"], "--memory-per-worker must be a size"),
        (["--memory-per-worker", "1K"], "--memory-per-worker 1K fits no brick"),
        (["--brick", "512", "--memory-per-worker", "64M"], "--brick 512 needs"),
    ],
)
def test_bad_brick_values_are_one_line_exit_2(capsys, cache, monkeypatch, extra, needle):
    def no_popen(*args, **kwargs):
        raise AssertionError("launch started a process for a bad brick option")

    monkeypatch.setattr(subprocess, "Popen", no_popen)
    out = str(cache.parent / "x.png")
    for argv in (
        ["render", "builtin:phantom@24", "-o", out, *extra],
        ["launch", "builtin:phantom@24", "--workers", "1", *extra],
    ):
        rc = main(argv)
        err = capsys.readouterr().err.strip()
        assert rc == 2 and len(err.splitlines()) == 1 and needle in err, (argv, err)
    opts = ServeOptions.from_namespace(build_parser().parse_args(["serve", "v", *extra]))
    opts.volume, opts.bind = "builtin:phantom@24", "tcp://127.0.0.1:0"
    with pytest.raises(UserError, match="--brick|--memory-per-worker"):
        open_front(opts, 2)  # serve's rank 0, before its front is bound
    assert list(cache.iterdir()) == []  # nothing prepared


def test_render_native_above_the_budget_is_refused(capsys, cache, odd):
    rc = main(["render", str(odd), "--brick", "native", "--memory-per-worker", "20K",
               "-o", str(cache.parent / "x.png"), *TINY])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert "--brick native needs" in err and "--memory-per-worker" in err
    assert not list(cache.glob("*.h5"))


def test_launch_forwards_the_brick_request_to_serve():
    parser = build_parser()
    args = parser.parse_args(["launch", "--workers", "2", "--brick", "native",
                              "--memory-per-worker", "512M"])  # fmt: skip
    flags = serve_options(args)
    assert flags[flags.index("--brick") + 1] == "native"
    assert flags[flags.index("--memory-per-worker") + 1] == "512M"
    served = ServeOptions.from_namespace(parser.parse_args(["serve", "v", *flags]))
    assert served.brick_spec() == BrickSize("native", 512 << 20)
    plain = serve_options(parser.parse_args(["launch", "--workers", "2"]))
    assert plain[plain.index("--brick") + 1] == "256" and "--memory-per-worker" not in plain
    assert ServeOptions("v", "tcp://127.0.0.1:0", brick=64).brick_spec() == 64


def test_serve_host_resolves_native_bricks(cache, odd):
    status = StartupStatus()
    for workers in (2, 3):
        opts = ServeOptions(str(odd), "tcp://127.0.0.1:0", brick="native")
        setup = prepare_host(opts, workers, status)
        setup["log"].close()
        assert bricks_of(setup["path"]) == ("native", odd_native_texels(workers))
        with open_prepared(setup["path"]) as pf:
            assert pf.meta.memory_per_worker == parse_memory("2G")
