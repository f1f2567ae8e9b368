"""``npr-cluster bench scale --quick``: every part measured once, JSON, plot, README rows."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest

from cluster import cli
from cluster.bench import scale
from testkit import need
from testkit.services import MPIEXEC

ROOT = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.slow, pytest.mark.mpi, pytest.mark.timeout(300)]


@pytest.fixture(scope="module")
def doc(tmp_path_factory: pytest.TempPathFactory) -> dict:
    if not MPIEXEC.is_file():
        need("mpi", "no mpiexec beside this Python")
    out = tmp_path_factory.mktemp("bench")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        assert cli.main(["bench", "scale", "--quick", "--out", str(out)]) == 0
    document = json.loads((out / "scale.json").read_text())
    document["out"] = out
    return document


def test_quick_measures_both_brick_sizes_the_big_volume_and_the_footprints(doc):
    r = doc["results"]
    assert r["quick"] and r["image"] == 64 and r["volume"] == "builtin:phantom@32"
    assert [(c["brick"], c["P"]) for c in r["configs"]] == [("16", 2), ("native", 2)]
    for c in r["configs"]:
        assert c["frame_s"]["n"] == 2 and c["drag"]["inputs"] > 0
        assert len(c["worker_peak_rss_bytes"]) == 2 and min(c["worker_peak_rss_bytes"]) > 0
    # a 32^3 phantom at native bricks: two 16 x 32 x 32 halves plus ghosts, 7 bytes a texel
    native = r["configs"][1]
    assert native["worker_brick_bytes"] == [18 * 34 * 34 * 7] * 2
    big = r["big"]
    assert big["size"] == 48 and big["bricks"] == 2 and big["frame_s"]["n"] == 1
    assert big["prep"]["rc"] == 0 and big["input_bytes"] == 48**3 * 2
    assert len(r["prep_footprint"]["rank_peak_rss_bytes"]) == 2
    assert min(r["prep_footprint"]["rank_peak_rss_bytes"]) > 10e6
    assert r["loadavg_before"] and r["loadavg_after"]


def test_quick_headlines_carry_the_issue_bars(doc):
    bars = [h["bar"] for h in doc["headlines"]]
    assert bars == ["<= 1.5 x", ">= 12 fps", "<= 150 ms", "serves frames", "<= 1.3 x",
                    "<= 200 MB"]  # fmt: skip
    heads = {h["bar"]: h for h in doc["headlines"]}
    fps = doc["results"]["configs"][1]["drag"]["fps"]
    assert heads[">= 12 fps"]["value"] == fps and heads[">= 12 fps"]["passed"] == (fps >= 12)
    assert heads["serves frames"]["passed"]
    excess = scale.rss_excess(doc["results"]["big"], scale.fixed_bytes(doc["results"]))
    assert heads["<= 1.3 x"]["value"] == pytest.approx(excess)
    assert shlex.split(doc["command_line"]) == [
        "npr-cluster", "bench", "scale", "--quick", "--out", str(doc["out"]),
    ]  # fmt: skip
    assert (doc["out"] / "scale.png").stat().st_size > 1000
    readme = (doc["out"] / "README.md").read_text()
    rows = [line for line in readme.splitlines() if line.startswith("| scale |")]
    assert len(rows) == len(doc["headlines"])
