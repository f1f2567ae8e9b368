"""The projection model against hand-computed cases, and against saved results."""

from __future__ import annotations

import json
import math

import pytest

from cluster.bench import projection

pytestmark = pytest.mark.timeout(60)


def test_one_node_has_no_compositing_and_renders_everything():
    out = projection.predict(2.0, 1, 1e9, 100, blend_px=0.0, encode_s=0.0)
    assert out["composite_s"] == 0
    assert out["render_s"] == 2.0
    # gather: 100 px * 4 B over 1 Gb/s, plus one message latency
    assert out["gather_s"] == pytest.approx(400 / 125e6 + projection.ALPHA_S)


def test_binary_swap_traffic_sums_to_one_minus_one_over_p_images():
    pixels, bw = 512 * 512, 100e6
    for p in (2, 4, 8, 256):
        out = projection.predict(0.0, p, bw, pixels, blend_px=0.0, encode_s=0.0)
        rounds = int(math.log2(p))
        expected = (1 - 1 / p) * pixels * 4 / (bw / 8) + rounds * projection.ALPHA_S
        assert out["composite_s"] == pytest.approx(expected)


def test_stage_sum_and_imbalance_and_wire_format():
    args = (8.0, 8, 1e9, 512 * 512, 1e-9, 0.01)
    a = projection.predict(*args)
    total = sum(a[k] for k in ("render_s", "composite_s", "gather_s", "encode_s", "broadcast_s"))
    assert a["frame_s"] == pytest.approx(total) and a["fps"] == pytest.approx(1 / total)
    b = projection.predict(*args, imbalance=1.5, palette_s=0.2)
    assert b["render_s"] == pytest.approx(1.5 * 8.0 / 8 + 0.2)
    c = projection.predict(*args, bytes_per_pixel=16)
    assert c["gather_s"] - projection.ALPHA_S * 8 == pytest.approx(
        4 * (a["gather_s"] - projection.ALPHA_S * 8)
    )
    with pytest.raises(ValueError, match="nodes"):
        projection.predict(1.0, 0, 1e9, 10, 0.0, 0.0)


def test_paper_network_alone_allows_the_papers_frame_rates():
    """At 8 nodes on 100 Mb/s with 8-bit pixels the network alone costs ~0.16 s;
    the paper's 2.0 fps (0.5 s) must fit above it."""
    net = projection.predict(0.0, 8, 100e6, 512 * 512, 0.0, 0.0)["frame_s"]
    assert 0.1 < net < 0.5


def test_measured_costs_read_scaling_results(tmp_path):
    frame = {"stages": {"render": {"max": 3.0, "mean": 2.0}}, "frame_s": 4.0}
    stats = {
        "render": {"max": {"median": 8.0}},
        "palette": {"max": {"median": 0.05}},
        "host_convert": {"max": {"median": 0.003}},
        "encode": {"max": {"median": 0.004}},
    }
    style = {"stages": stats, "frames": [frame], "frame_s": {"median": 9.0}}
    scaling = {
        "cores": 2,
        "configs": [
            {"workers": 1, "one_set": style, "two_sets": style},
            {"workers": 8, "one_set": style, "two_sets": style},
        ],
        "single_node_render_s": {"one_set": 8.0, "two_sets": 12.0},
    }
    (tmp_path / "scaling.json").write_text(json.dumps({"suite": "scaling", "results": scaling}))
    costs = projection.measured_costs(tmp_path)
    assert costs["source"] == "scaling"
    assert costs["render_s"] == {"two passes": 8.0, "four passes": 12.0}
    assert costs["imbalance"]["two passes"] == pytest.approx(1.5)
    assert costs["host_s"]["two passes"] == pytest.approx(0.007)
    table = projection.project(costs, blend=0.0, jpeg=0.01)
    p8 = table["two passes"]["by_wire"]["rgba8"]["100 Mb/s"]["8"]
    assert p8["render_s"] == pytest.approx(1.5 * 8.0 / 8 + 0.05)
    check = projection.check_here(scaling)
    # P = 8 on 2 cores: predicted 1.5 * 8 s / 2
    row = [r for r in check if r["workers"] == 8 and r["style"] == "one_set"][0]
    assert row["predicted_render_s"] == pytest.approx(6.0)
    heads = projection.headlines(
        {
            "predictions": table,
            "network_and_host_only_s_8_nodes": {"rgba8": {"100 Mb/s": 0.2}},
        }
    )
    assert heads[0].baseline_value == projection.PAPER["two passes"]
    assert heads[-1].value == pytest.approx(5.0)
