"""``npr-cluster bench SUITE --quick --out TMP`` end to end: JSON, plots, README.

Runs three cheap suites in process through :func:`cluster.cli.main` (prep
in a child process, composite under ``mpiexec``, projection from the saved
scaling results of the checkout) into one temporary folder, then reads back
what each wrote.
"""

from __future__ import annotations

import json
import math
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from cluster import cli
from cluster.bench import composite, quality

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.timeout(120)

SUITES = ("prep", "composite", "projection", "quality")


@pytest.fixture(scope="module")
def bench_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Run each quick suite once, from the repository root (git revision, saved results)."""
    out = tmp_path_factory.mktemp("bench")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        for suite in SUITES:
            rc = cli.main(["bench", suite, "--quick", "--out", str(out)])
            assert rc == 0, f"bench {suite} exited {rc}"
    return out


def _document(out: Path, suite: str) -> dict:
    doc = json.loads((out / f"{suite}.json").read_text())
    assert doc["suite"] == suite
    assert {"headlines", "machine", "git_revision", "command_line", "results"} <= set(doc)
    assert doc["headlines"], f"{suite} has no headline figures"
    assert doc["machine"]["cpus"] >= 1 and "loadavg" in doc["machine"]
    assert doc["git_revision"] != "unknown"
    # the command that reproduces the run, not the test runner's own arguments
    assert shlex.split(doc["command_line"]) == [
        "npr-cluster", "bench", suite, "--quick", "--out", str(out),
    ]  # fmt: skip
    return doc


def _readme_rows(out: Path, suite: str) -> list[str]:
    readme = (out / "README.md").read_text()
    return [line for line in readme.splitlines() if line.startswith(f"| {suite} |")]


@pytest.mark.slow
def test_prep_quick_writes_json_with_bars_plot_and_readme_row(bench_out):
    doc = _document(bench_out, "prep")
    r = doc["results"]
    assert r["size"] == 128 and r["brick"] == 64  # quick really is small
    assert r["seconds"]["total"] > 0 and r["peak_rss_bytes"] > r["input_bytes"] > 0
    bars = {h["bar"]: h for h in doc["headlines"]}
    # in-memory prep's two bars, then the out-of-core and MPI bars
    assert set(bars) == {"<= 60 s", "<= 4 x", "<= 0.5 x", "<= 0.35 x", "== 1", "<= 0.65 x"}
    mid = r["out_of_core"]["mid"]
    # bit-identical output is a correctness bar: it holds at any size and load
    assert bars["== 1"]["passed"] and mid["streaming_identical"] and mid["two_ranks_identical"]
    assert bars["<= 60 s"]["passed"] == (r["seconds"]["total"] <= 60)
    assert bars["<= 4 x"]["passed"] == (r["rss_ratio"] <= 4)
    assert (bench_out / "prep_stages.png").stat().st_size > 1000
    rows = _readme_rows(bench_out, "prep")
    assert len(rows) == len(doc["headlines"]) and "not measured" not in rows[0]


@pytest.mark.slow
@pytest.mark.mpi
def test_composite_quick_keeps_every_repeat(bench_out):
    doc = _document(bench_out, "composite")
    r = doc["results"]
    assert r["sizes"] == [128] and r["workers"] == [2, 3, 4] and r["repeats"] == 3
    per_p = len(composite.STRATEGY_NAMES) * len(composite.DENSITIES)
    assert len(r["records"]) == per_p * len(r["workers"])
    for rec in r["records"]:
        for key in ("compose_s", "frame_s"):
            raw = rec[f"{key}_raw"]
            assert len(raw) == r["repeats"]
            assert rec[f"{key}_min"] == min(raw) and rec[f"{key}_max"] == max(raw)
            assert sorted(raw)[1] == pytest.approx(rec[key])  # median of three
        # compose is part of compose + collect, frame by frame (max over ranks each)
        assert all(c <= f for c, f in zip(rec["compose_s_raw"], rec["frame_s_raw"], strict=True))
    for name in ("composite_time.png", "composite_bytes.png"):
        assert (bench_out / name).stat().st_size > 1000
    assert len(_readme_rows(bench_out, "composite")) == len(doc["headlines"])


@pytest.mark.slow
def test_projection_quick_writes_json_plot_and_readme_row(bench_out):
    doc = _document(bench_out, "projection")
    # projection reads the scaling results committed with the checkout
    assert (ROOT / "bench" / "results" / "scaling.json").is_file()
    assert doc["results"]["measured_costs"]["source"] == "scaling"
    assert (bench_out / "projection_two_passes.png").stat().st_size > 1000
    assert len(_readme_rows(bench_out, "projection")) == len(doc["headlines"])


@pytest.mark.slow
def test_quality_quick_scores_every_variant_against_the_exact_frame(bench_out):
    doc = _document(bench_out, "quality")
    r = doc["results"]
    assert r["datasets"] == ["phantom"] and r["bricks"] == [32] and r["size"] == 64
    recs = r["records"]
    variants = {x["variant"] for x in recs}
    alone = {f"alone:{s}" for s in r["sources"] if s != "resampling"}
    without = {f"without:{s}@32" for s in r["sources"]}
    assert {"product@32", "alone:resampling@32"} | alone | without <= variants
    assert len(recs) == len(r["presets"]) * len(variants)
    for x in recs:
        assert 0 < x["ssim"] <= 1 and x["mse"] >= 0
        assert x["psnr_db"] is None or x["psnr_db"] == pytest.approx(-10 * math.log10(x["mse"]))
    # 48^3 into a 32^3 brick loses detail: resampling must be the largest source
    assert quality.dominant(recs, "phantom", 32)[0] == "resampling"
    by = {(x["preset"], x["variant"]): x for x in recs}
    for preset in r["presets"]:
        if (preset, "gl@32") in by:  # the GL frame is the numpy product frame within 2/255
            assert by[preset, "gl@32"]["mse"] == pytest.approx(
                by[preset, "product@32"]["mse"], rel=0.1
            )
    assert (bench_out / "quality_psnr_b32.png").stat().st_size > 1000
    assert (bench_out / "quality_phantom_tone.png").stat().st_size > 1000
    assert len(_readme_rows(bench_out, "quality")) == len(doc["headlines"])


@pytest.mark.slow
def test_readme_names_the_suites_that_were_not_run(bench_out):
    readme = (bench_out / "README.md").read_text()
    for suite in ("render", "scaling", "latency", "soak", "gpu"):
        assert _readme_rows(bench_out, suite) == [
            f"| {suite} | **not measured** | - | | | | see _Not measured_ below |"
        ]
    notes = readme.split("## Not measured", 1)[1]
    assert "- **gpu**: the GPU run (`bench/gpu.sh` -> `bench/results/gpu.json`)" in notes
    assert "- **prep**" not in notes


@pytest.mark.slow
@pytest.mark.mpi
@pytest.mark.gl
@pytest.mark.timeout(240)
def test_latency_quick_runs_both_modes_side_by_side(tmp_path):
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        assert cli.main(["bench", "latency", "--quick", "--out", str(tmp_path)]) == 0
    doc = _document(tmp_path, "latency")
    r = doc["results"]
    assert r["sizes"] == [64] and r["workers"] == 2 and r["volume"] == "builtin:phantom@32"
    modes = r["runs"]["64"]
    assert {m: modes[m]["interactive_fps"] for m in modes} == {"interactive": 15, "fixed": 0}
    for run in modes.values():
        drag = run["drag"]
        assert drag["inputs"] >= 30 and len(drag["latency_s"]) == drag["inputs"]
        assert drag["frames_received"] >= 1 and drag["fps"] > 0
        # After the last input: the first full-quality still, then the last pass.
        assert 0 < drag["first_still_s"] <= drag["refined_s"] and drag["passes"] >= 1
        assert run["still_frame_s"]["median"] > 0
    assert modes["fixed"]["drag"]["drafts"] == 0  # fixed quality: no drafts at all
    heads = doc["headlines"]
    assert len(heads) == 6 and all(h["baseline"].startswith("fixed quality") for h in heads[:5])
    assert [h["bar"] != "" for h in heads[:5]] == [True, True, True, True, False]
    assert (tmp_path / "latency_orbit.png").stat().st_size > 1000
    assert len(_readme_rows(tmp_path, "latency")) == len(heads)


def test_unknown_suite_exits_2_with_one_line(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "cluster.cli", "bench", "nosuch", "--out", str(tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "invalid choice: 'nosuch'" in proc.stderr and "Traceback" not in proc.stderr
    assert not any(tmp_path.iterdir())  # nothing written
