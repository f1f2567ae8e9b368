"""The quality suite's classification part: corners and interpolated against the continuous
model (cluster.bench.quality_classification)."""

from __future__ import annotations

import math

import pytest

from cluster.bench import quality_classification as qc

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def quick():
    return qc.run(quick=True)


def test_quick_run_scores_both_classifications_of_every_preset(quick, tmp_path):
    r = quick
    assert r["datasets"] == ["phantom"] and r["size"] == 96 and r["backend"] == "cpu"
    recs = r["records"]
    keys = [(x["preset"], x["mode"], x["reference"]) for x in recs]
    assert sorted(keys) == sorted(
        (p, m, ref) for p in r["presets"] for m in qc.MODES for ref in qc.REFERENCES
    )
    for x in recs:
        assert 0 < x["ssim"] <= 1 and x["mse"] > 0
        assert x["psnr_db"] == pytest.approx(-10 * math.log10(x["mse"]))
    by = {k: x["mse"] for k, x in zip(keys, recs, strict=True)}
    for p in r["presets"]:
        # two different frames were scored, not one twice, and each mode is nearer its own model
        assert by[p, "interpolated", "continuous"] < by[p, "corners", "continuous"]
        assert by[p, "corners", "corners_exact"] < by[p, "interpolated", "corners_exact"]
    paths = qc.plot(r, tmp_path)
    assert [p.name for p in paths] == ["quality_classification_phantom_forehead.png"]
    assert paths[0].stat().st_size > 1000
    table = qc.markdown(r)
    assert table.count("| phantom |") == len(r["presets"]) + 1


def _records(name, corners_mse, interp_mse):
    base = {"dataset": name, "preset": "tone", "reference": "continuous", "ssim": 0.9}
    return [
        {**base, "mode": "corners", "mse": corners_mse},
        {**base, "mode": "interpolated", "mse": interp_mse},
    ]


@pytest.mark.parametrize(("ratio", "passed"), [(10 ** (3.2 / 10), True), (10 ** (2.8 / 10), False)])
def test_the_bar_is_three_db_on_the_vhf_head(ratio, passed):
    res = {
        "datasets": [qc.HEAD, "neghip_sim"],
        "records": _records(qc.HEAD, 1e-3, 1e-3 / ratio) + _records("neghip_sim", 1e-3, 2e-3),
    }
    head, other = qc.headlines(res)
    assert head.value == pytest.approx(30 + 10 * math.log10(ratio))
    assert head.baseline_value == pytest.approx(30.0)
    assert head.passed is passed and head.bar
    assert other.passed is None and not other.bar  # the bar is the VHF head's only
    assert other.value < other.baseline_value
