"""``npr-cluster bench series --quick``: a tiny series prepared, read and rendered; JSON, rows."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest

from cluster import cli
from cluster.bench import series
from cluster.host.policy import LADDER

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def series_doc(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("bench-series")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        assert cli.main(["bench", "series", "--quick", "--out", str(out)]) == 0
    return out, json.loads((out / "series.json").read_text())


def test_quick_series_prepares_the_tiny_series_and_counts_its_bytes(series_doc):
    _, doc = series_doc
    assert doc["suite"] == "series"
    assert shlex.split(doc["command_line"])[:4] == ["npr-cluster", "bench", "series", "--quick"]
    r = doc["results"]
    assert r["source"] == series.QUICK_SOURCE and r["workers"] == 2 and r["image"] == 64
    prep = r["prep"]
    assert prep["steps"] == 6 and len(prep["brick_texels"]) == 2
    assert "path" not in prep  # no scratch path of this machine in the figures
    # the bricks' datasets are part of the file: fewer bytes than the whole of it
    assert 0 < prep["bytes_per_step"] < prep["file_bytes_per_step"]


def test_quick_series_reads_every_step_of_every_brick(series_doc):
    _, doc = series_doc
    read = doc["results"]["read"]
    assert [b["brick"] for b in read["bricks"]] == [0, 1]
    for b in read["bricks"]:
        assert len(b["step_s"]) == 6 and all(s > 0 for s in b["step_s"])
        assert b["steps_per_s"] == pytest.approx(6 / sum(b["step_s"]))
    assert read["steps_per_s"] == min(b["steps_per_s"] for b in read["bricks"])


def test_quick_series_renders_drafts_at_the_policy_levels(series_doc):
    _, doc = series_doc
    render = doc["results"]["render"]
    assert len(render["frame_s"]) == len(render["levels"]) == series.QUICK_RENDER_FRAMES
    ladder = [level.to_dict() for level in LADDER]
    assert all(level in ladder for level in render["levels"])
    kept = render["frame_s"][series.SETTLE_FRAMES :]
    assert render["frames_per_s"] == pytest.approx(len(kept) / sum(kept))
    assert render["backend"] == "cpu" and render["threads"] >= 1


def test_quick_series_writes_its_plot_and_one_readme_row_per_headline(series_doc):
    out, doc = series_doc
    assert (out / "series.png").stat().st_size > 1000
    rows = [
        line
        for line in (out / "README.md").read_text().splitlines()
        if line.startswith("| series |")
    ]
    assert len(rows) == len(doc["headlines"]) >= 3 and "not measured" not in rows[0]
