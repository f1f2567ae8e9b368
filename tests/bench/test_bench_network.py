"""The network suite's model (projection.compose_gather) and its harness on a
real namespace cluster (the ``netns`` tier): bytes per link against the model."""

from __future__ import annotations

import os

import pytest

from cluster.bench import netns, network, projection
from testkit import need

pytestmark = pytest.mark.timeout(240)

S = 512 * 512 * 16


def test_busiest_link_bytes_by_strategy():
    for p in (2, 3, 4, 8):
        share = S * (p - 1) / p
        assert projection.busiest_link_bytes("binary-swap", p, S) == pytest.approx(2 * share)
        assert projection.busiest_link_bytes("direct-send", p, S) == pytest.approx(2 * share)
        assert projection.busiest_link_bytes("gather", p, S) == pytest.approx((p - 1) * S)
    assert projection.busiest_link_bytes("gather", 1, S) == 0
    with pytest.raises(ValueError, match="strategy"):
        projection.busiest_link_bytes("ring", 4, S)


def test_compose_gather_adds_wire_and_local_time():
    out = projection.compose_gather("binary-swap", 8, 100e6, S, local_s=0.05)
    wire = 2 * S * 7 / 8 * projection.FRAMING * 8 / 100e6
    assert out["wire_s"] == pytest.approx(wire) and out["total_s"] == pytest.approx(wire + 0.05)
    counted = projection.compose_gather("gather", 8, 1e9, S, wire_bytes=1e6)
    assert counted["wire_s"] == pytest.approx(8e-3) and counted["wire_bytes"] == 1e6
    with pytest.raises(ValueError, match="bandwidth"):
        projection.compose_gather("gather", 8, 0, S)


def test_a_measured_link_rate_keeps_the_wire_from_being_counted_twice():
    """The unshaped run moved the bytes at ``base_bps``: the shaped frame is that
    run minus the bytes at ``base_bps`` plus the bytes at the slower rate."""
    wire_bytes = 1e6
    out = projection.compose_gather(
        "gather", 2, 10e9, S, local_s=0.004, wire_bytes=wire_bytes, base_bps=4e9
    )
    assert out["wire_s"] == pytest.approx(wire_bytes * 8 / 4e9)  # the links' own rate is slower
    assert out["other_s"] == pytest.approx(0.004 - wire_bytes * 8 / 4e9)
    assert out["total_s"] == pytest.approx(0.004)  # shaping above the links' speed: no change
    slow = projection.compose_gather(
        "gather", 2, 100e6, S, local_s=0.004, wire_bytes=wire_bytes, base_bps=4e9
    )
    assert slow["total_s"] == pytest.approx(0.004 - 2e-3 + 80e-3)
    # an unshaped run faster than its own bytes at base_bps: no negative cost
    odd = projection.compose_gather(
        "gather", 2, 1e9, S, local_s=1e-4, wire_bytes=wire_bytes, base_bps=4e9
    )
    assert odd["other_s"] == 0.0 and odd["total_s"] == pytest.approx(8e-3)
    with pytest.raises(ValueError, match="base_bps"):
        projection.compose_gather("gather", 2, 1e9, S, base_bps=0.0)


def _record(rate, p, strategy, density, frame_s, tx, rx):
    zeros = [0.0] * p
    return {
        "rate": rate, "workers": p, "strategy": strategy, "density": density,
        "frame_s": frame_s, "image_bytes": S,
        "link_bytes": {"compose_tx": tx, "compose_rx": rx, "gather_tx": zeros, "gather_rx": zeros},
    }  # fmt: skip


def test_predictions_use_the_unshaped_run_and_counted_sparse_bytes():
    results = {
        "unshaped": [_record("100 Mb/s", 2, "gather", "sparse", 0.01, [0, 0], [0, 0])],
        "records": [
            _record("100 Mb/s", 2, "gather", "sparse", 0.1, [1e6, 0.0], [0.0, 1.25e6]),
            _record("1 Gb/s", 2, "direct-send", "dense", 0.05, [0.0, 0.0], [0.0, 0.0]),
        ],
    }
    network.add_predictions(results)
    sparse, dense = results["records"]
    assert sparse["busiest_link_bytes"] == 1.25e6
    assert sparse["predicted"]["total_s"] == pytest.approx(1.25e6 * 8 / 100e6 + 0.01)
    assert sparse["predicted_over_measured"] == pytest.approx(1.1)
    # no unshaped run of that configuration: no local cost; dense bytes from the model
    assert dense["predicted"]["local_s"] == 0.0
    assert dense["model_link_bytes"] == pytest.approx(S * network.VETH_FRAMING)
    # with the links' unshaped rate measured before that configuration
    results["unshaped_link"] = [{"rate": "100 Mb/s", "workers": 2, "bps": 2e9}]
    network.add_predictions(results)
    sparse = results["records"][0]
    assert sparse["predicted"]["total_s"] == pytest.approx(
        0.01 - 1.25e6 * 8 / 2e9 + 1.25e6 * 8 / 100e6
    )


def test_harness_bytes_per_link_match_the_model():
    """Two nodes at 1 Gb/s: every strategy composites; dense frames put the
    model's bytes (plus headers and acknowledgements, a few per cent: 64 KiB
    segments on veths) on the links."""
    why = netns.available()
    if why:
        need("netns", f"the namespace cluster needs {why}")
    name = f"nprcn{os.getpid() % 10000}"
    size = 128
    with netns.NetnsCluster(2, "1gbit", name=name, subnet="10.213.16") as cluster:
        records = network._composite(cluster, 2, size, 1, 0)
        bps = network._link_rate(cluster, 2, 512, 2)
    assert not os.path.exists(f"/run/{name}")
    # the swap measures the link: at most the 1 Gb/s shaping (plus its burst), not memory speed
    assert 0.2e9 < bps < 1.6e9, bps
    assert {(r["strategy"], r["density"]) for r in records} == {
        (s, d) for s in ("binary-swap", "direct-send", "gather") for d in ("dense", "sparse")
    }
    for r in records:
        model = projection.busiest_link_bytes(r["strategy"], 2, size * size * 16)
        counted = network.busiest(r)
        if r["density"] == "dense":
            assert model <= counted <= 1.1 * model, r
        else:
            assert 0 < counted < model, r
