"""serve and launch reject bad options before any expensive work (no MPI needed)."""

from __future__ import annotations

import pytest

from cluster.errors import UserError
from cluster.service.assemble import open_front
from cluster.service.options import ServeOptions, check_options


@pytest.fixture
def cache(tmp_path, monkeypatch):
    path = tmp_path / "cache"
    path.mkdir()
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(path))
    return path


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"style": "preset:nope"}, "unknown preset 'nope'"),
        ({"view": "no-such-view.json"}, "no-such-view.json"),
        ({"brick": 4}, r"--brick must be native, auto or an integer in \[8, 1024\]"),
        ({"brick": "native", "memory_per_worker": "0"}, "--memory-per-worker must be a size"),
        ({"strategy": "telepathy"}, "--strategy must be one of"),
        ({"frame_timeout": 0.0}, "--frame-timeout"),
        ({"interactive_fps": -1.0}, r"--interactive-fps must be in \[0, 240\], got -1"),
        ({"interactive_fps": float("nan")}, "--interactive-fps must be in"),
        ({"interactive_fps": 1000.0}, "--interactive-fps must be in"),
        ({"state": "/no/such/folder/state.json"}, "--state folder"),
        ({"backend": "vulkan"}, "--backend must be one of auto, gl, cpu"),
        ({"prefetch": 0}, r"--prefetch must be a whole number of steps in \[1, 64\], got 0"),
        ({"prefetch": 65}, "--prefetch must be"),
    ],
)
def test_serve_validates_before_preparing(cache, change, message):
    opts = ServeOptions(volume="builtin:phantom@24", bind="tcp://127.0.0.1:0", brick=16)
    for key, value in change.items():
        setattr(opts, key, value)
    with pytest.raises(UserError, match=message):
        open_front(opts, 2)  # rank 0's first step: before the front is bound
    assert list(cache.iterdir()) == []  # the volume was not prepared


def test_good_options_pass(cache):
    check_options(ServeOptions(volume="builtin:phantom@24", bind="tcp://127.0.0.1:0"))
    for fps in (0.0, 15.0, 240.0):  # 0 = fixed-quality mode
        check_options(ServeOptions("builtin:phantom@24", "tcp://127.0.0.1:0", interactive_fps=fps))


def test_launch_passes_the_interactive_fps_on():
    from cluster import cli
    from cluster.commands.launch import serve_options

    parser = cli.build_parser()
    for argv, want in (
        (["--workers", "1"], "15"),
        (["--workers", "1", "--interactive-fps", "0"], "0"),
    ):
        args = parser.parse_args(["launch", *argv])
        opts = serve_options(args)
        assert opts[opts.index("--interactive-fps") + 1] == want


def test_launch_passes_the_backend_on():
    from cluster import cli
    from cluster.commands.launch import serve_options

    parser = cli.build_parser()
    for argv, want in ((["--workers", "1"], "auto"), (["--workers", "1", "--backend", "gl"], "gl")):
        opts = serve_options(parser.parse_args(["launch", *argv]))
        assert opts[opts.index("--backend") + 1] == want
        assert parser.parse_args(["serve", "v", "--backend", want]).backend == want


def test_launch_passes_the_prefetch_on():
    from cluster import cli
    from cluster.commands.launch import serve_options

    parser = cli.build_parser()
    assert "--prefetch" not in serve_options(parser.parse_args(["launch", "--workers", "1"]))
    opts = serve_options(parser.parse_args(["launch", "--workers", "1", "--prefetch", "1"]))
    assert opts[opts.index("--prefetch") + 1] == "1"
    assert parser.parse_args(["serve", "v", "--prefetch", "8"]).prefetch == 8


def test_launch_rejects_a_bad_style_before_starting_mpiexec(capsys, cache, monkeypatch):
    import subprocess

    from cluster import cli

    def no_popen(*args, **kwargs):
        raise AssertionError("launch started a process for a bad --style")

    monkeypatch.setattr(subprocess, "Popen", no_popen)
    rc = cli.main(["launch", "--workers", "1", "--style", "preset:nope"])
    assert rc == 2 and "unknown preset 'nope'" in capsys.readouterr().err
