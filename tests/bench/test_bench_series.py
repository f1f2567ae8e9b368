"""The ``series`` suite: its measurements on a tiny series, and ``bench series --quick`` end to end.

The parts without a service (prep, read + decode, the bare renderer) run in
process on ``builtin:series@32:6``; the whole quick suite (two services under
``mpiexec``, one per prefetch depth) writes its JSON, plot and README rows.
"""

from __future__ import annotations

import json
import shlex
from pathlib import Path
from typing import Any

import pytest

from cluster import cli
from cluster.bench import series, series_play
from cluster.host.policy import LADDER
from testkit import need
from testkit.services import MPIEXEC

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def measured(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The quick series prepared into a scratch folder, then read and rendered."""
    prep = series.prepare(series.QUICK_SOURCE, tmp_path_factory.mktemp("series"), quick=True)
    path = prep["path"]
    return {
        "prep": prep,
        "read": series.read_rates(path),
        "render": series.render_rate(path, series.QUICK_IMAGE, series.QUICK_RENDER_FRAMES),
    }


def test_prep_counts_the_bytes_of_each_step(measured):
    prep = measured["prep"]
    assert prep["steps"] == 6 and len(prep["brick_texels"]) == 2
    # the bricks' datasets are part of the file: fewer bytes than the whole of it
    assert 0 < prep["bytes_per_step"] < prep["file_bytes_per_step"]


def test_read_times_every_step_of_every_brick(measured):
    read = measured["read"]
    assert [b["brick"] for b in read["bricks"]] == [0, 1]
    for b in read["bricks"]:
        assert len(b["step_s"]) == 6 and all(s > 0 for s in b["step_s"])
        assert b["steps_per_s"] == pytest.approx(6 / sum(b["step_s"]))
    assert read["steps_per_s"] == min(b["steps_per_s"] for b in read["bricks"])


def test_render_draws_drafts_at_the_policy_levels(measured):
    render = measured["render"]
    assert len(render["frame_s"]) == len(render["levels"]) == series.QUICK_RENDER_FRAMES
    ladder = [level.to_dict() for level in LADDER]
    assert all(level in ladder for level in render["levels"])
    kept = render["frame_s"][series.SETTLE_FRAMES :]
    assert render["frames_per_s"] == pytest.approx(len(kept) / sum(kept))
    assert render["backend"] == "cpu" and render["threads"] >= 1


@pytest.mark.parametrize(
    ("shown", "out_of_order", "missing"),
    [
        ([0, 1, 1, 2, 3], [], []),
        ([0, 2, 1, 3], [1], []),
        ([0, 1, 3], [], [2]),
        ([0, 3, 2, 2], [2, 2], [1]),
    ],
)
def test_order_names_steps_out_of_order_and_missing(shown, out_of_order, missing):
    order = series_play.order_of(shown, 0, 3)
    assert order == {
        "out_of_order": out_of_order,
        "missing": missing,
        "in_order": not (out_of_order or missing),
    }


@pytest.mark.slow
@pytest.mark.mpi
@pytest.mark.timeout(300)
def test_quick_suite_serves_plays_and_writes_json_plot_and_rows(tmp_path):
    if not MPIEXEC.is_file():
        need("mpi", "no mpiexec beside this Python")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        assert cli.main(["bench", "series", "--quick", "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "series.json").read_text())
    assert doc["suite"] == "series"
    assert shlex.split(doc["command_line"]) == [
        "npr-cluster", "bench", "series", "--quick", "--out", str(tmp_path),
    ]  # fmt: skip
    r = doc["results"]
    assert r["source"] == series.QUICK_SOURCE and r["image"] == series.QUICK_IMAGE
    assert "path" not in r["prep"]  # no scratch path of this machine in the figures
    assert [run["prefetch"] for run in r["served"]] == list(series.PREFETCH)
    for run in r["served"]:
        assert run["held"]["frames"] >= 1 and run["held"]["inputs"] >= 1
        play = run["playback"]
        # steps mode: every step of the play shown, in order
        assert play["shown"] == list(range(6)) and play["in_order"]
        assert [f["step"] for f in play["frames"]] == sorted(f["step"] for f in play["frames"])
        assert play["stats_playback"]["steps"] == [0, 5]
        edits = run["edits"]
        assert len(edits["latency_s"]) == series.QUICK_EDITS and all(
            s > 0 for s in edits["latency_s"]
        )
        assert len(run["worker_peak_rss_bytes"]) == 2 and min(run["worker_peak_rss_bytes"]) > 0
    heads = doc["headlines"]
    assert len(heads) == 3 + 5 * len(series.PREFETCH)
    assert sum(h["bar"] != "" for h in heads) == 4 * len(series.PREFETCH)
    assert (tmp_path / "series.png").stat().st_size > 1000
    readme = (tmp_path / "README.md").read_text().splitlines()
    assert len([row for row in readme if row.startswith("| series |")]) == len(heads)
