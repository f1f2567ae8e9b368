"""``serve`` / ``launch --bricks L``: the checks and the preparation, without MPI."""

from __future__ import annotations

import pytest

import cluster
from cluster.cli import build_parser, main
from cluster.commands.launch import serve_options
from cluster.compositing import assign_bricks
from cluster.errors import UserError
from cluster.volume import open_prepared, resolve
from cluster.volume.cache import resolve_series


def test_launch_with_more_workers_than_bricks_is_one_line_and_starts_nothing(capsys, tmp_path):
    state = tmp_path / "state.json"
    rc = main(["launch", "builtin:phantom@16", "--workers", "4", "--bricks", "2",
               "--state", str(state)])  # fmt: skip
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert rc == 2 and out.out == "", out
    assert len(lines) == 1 and "--bricks 2" in lines[0] and "--workers 4" in lines[0], out.err
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(UserError, match="--bricks 1 is fewer than --workers 2"):
        cluster.launch("builtin:phantom@16", 2, bricks=1)


def test_launch_passes_bricks_to_serve():
    args = build_parser().parse_args(["launch", "v", "--workers", "2", "--bricks", "6"])
    flags = serve_options(args)
    assert flags[flags.index("--bricks") + 1] == "6"
    assert "--bricks" not in serve_options(build_parser().parse_args(["launch", "-P", "2"]))
    served = build_parser().parse_args(["serve", "v", "--bricks", "6"])
    assert served.bricks == 6


def test_resolve_prepares_l_bricks_cut_for_the_workers(npr_cache):
    path = resolve("builtin:phantom@16", 2, 10, progress=False, bricks=6)
    with open_prepared(path) as pf:
        meta = pf.meta
    assert meta.workers == 6 and [len(b) for b in assign_bricks(meta.tree, 2).bricks] == [3, 3]
    assert resolve("builtin:phantom@16", 2, 10, progress=False, bricks=6) == path  # cached
    assert resolve(path, 2, progress=False, bricks=6) == path  # the file as is
    assert resolve(path, 3, progress=False) == path  # no --bricks: >= P bricks as is
    again = resolve(path, 2, progress=False, bricks=4)  # another count: from its input
    with open_prepared(again) as pf:
        assert pf.meta.workers == 4 and pf.meta.source == "builtin:phantom@16"
    with pytest.raises(UserError, match="--bricks 1 is fewer than --workers 2"):
        resolve("builtin:phantom@16", 2, 10, progress=False, bricks=1)


def test_a_series_with_more_bricks_than_workers_is_refused(npr_cache):
    with pytest.raises(UserError, match="--bricks 4 with 2 workers: a time series is served"):
        resolve_series("builtin:series@16:3", 2, 10, progress=False, bricks=4)
    assert resolve_series("builtin:series@16:3", 2, 10, progress=False, bricks=2) is not None
