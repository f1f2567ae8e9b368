"""Host state (versions, rejected updates), final-image encoding, stage statistics."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cluster.host.state import State, StateError
from cluster.host.stats import FrameLog, FrameWindow, aggregate, mean_breakdown
from cluster.protocol.pixels import decode, encode, over_background, to_rgb8
from cluster.style import Style, View


def test_versions_count_accepted_updates_only():
    s = State(Style(), View())
    assert s.version == 0
    doc = s.set_view({"size": [10, 20]})
    assert doc["size"] == [10, 20] and s.version == 1
    doc = s.set_view({"eye": [0, 3, 0], "up": [0, 0, 1]}, patch=True)
    assert doc["size"] == [10, 20] and doc["eye"] == [0, 3, 0] and s.version == 2
    with pytest.raises(StateError) as info:
        s.set_view({"eye": [0, 0, 0], "center": [0, 0, 0]})
    assert info.value.what == "view" and "eye" in str(info.value)
    assert s.version == 2 and s.view.size == (10, 20)


def test_bad_style_names_field_and_keeps_state():
    s = State(Style(), View())
    s.set_style({"background": [0, 0, 0]})
    v, sv = s.version, s.style_version
    with pytest.raises(StateError) as info:
        s.set_style({"sets": [{"silhouette": {"width": 1.7}}]}, patch=True)
    assert "silhouette.width" in str(info.value) and "1.7" in str(info.value)
    assert (s.version, s.style_version) == (v, sv)
    assert s.snapshot().background == (0.0, 0.0, 0.0)


def test_style_patch_is_merge_patch_and_bumps_style_version():
    s = State(Style(), View())
    s.set_view({"size": [5, 5]})
    doc = s.set_style({"sampling": 2.0}, patch=True)
    assert doc["sampling"] == 2.0 and doc["background"] == [1.0, 1.0, 1.0]
    snap = s.snapshot()
    assert (snap.version, snap.style_version) == (2, 1)
    assert snap.style["sampling"] == 2.0 and snap.view["size"] == [5, 5]


def test_over_background_analytic():
    rgba = np.array([[[0.0, 0.0, 0.0, 0.0], [0.5, 0.25, 0.0, 0.5], [1, 1, 1, 1]]], np.float32)
    rgb = over_background(rgba, (0.2, 0.4, 1.0))
    np.testing.assert_allclose(rgb[0], [[0.2, 0.4, 1.0], [0.6, 0.45, 0.5], [1, 1, 1]], atol=1e-6)
    assert to_rgb8(rgba, (0.2, 0.4, 1.0)).tolist() == [[[51, 102, 255], [153, 115, 128], [255] * 3]]


def test_encodings_round_trip():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (7, 13, 3), dtype=np.uint8)
    for enc in ("raw", "png"):
        assert np.array_equal(decode(encode(rgb, enc), enc, rgb.shape), rgb)
    smooth = np.repeat(np.linspace(0, 255, 64, dtype=np.uint8)[None, :, None], 32, 0).repeat(3, 2)
    back = decode(encode(smooth, "jpeg", 95), "jpeg", smooth.shape)
    assert back.shape == smooth.shape and np.abs(back.astype(int) - smooth).max() <= 8
    with pytest.raises(ValueError, match="encoding"):
        encode(rgb, "gif")
    with pytest.raises(ValueError, match="bytes"):
        decode(b"\0" * 5, "raw", (2, 2, 3))


def test_aggregate_max_and_mean_over_ranks():
    b = aggregate(
        [{"render": 1.0, "swap_0": 0.5}, {"render": 3.0}, {"render": 2.0, "swap_0": 1.5}],
        {"encode": 0.25},
    )
    assert b["render"] == {"max": 3.0, "mean": 2.0}
    assert b["swap_0"] == {"max": 1.5, "mean": 1.0}
    assert b["encode"] == {"max": 0.25, "mean": 0.25}
    m = mean_breakdown([b, aggregate([{"render": 5.0}], {})])
    assert m["render"] == {"max": 4.0, "mean": 3.5} and m["encode"]["max"] == 0.25


def test_fps_over_sliding_window():
    w = FrameWindow(seconds=5.0, frames=30)
    for i in range(11):
        w.add({"render": {"max": 0.1, "mean": 0.1}}, when=100.0 + 0.1 * i)
    assert w.fps(now=101.0) == pytest.approx(10.0)
    assert w.fps(now=200.0) == 0.0  # all frames left the window
    assert w.count == 11 and w.last["render"]["max"] == 0.1


def test_frame_log_writes_json_lines(tmp_path):
    path = tmp_path / "frames.jsonl"
    with FrameLog(path) as log:
        log.write({"seq": 1, "stats": {"render": {"max": 1, "mean": 1}}})
        log.write({"seq": 2})
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    assert [x["seq"] for x in lines] == [1, 2]
    FrameLog(None).write({"ignored": True})
