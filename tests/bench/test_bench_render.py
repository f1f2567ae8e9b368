"""The render suite: per-frame figures of every configuration, headlines, plot."""

from __future__ import annotations

import copy
import importlib.util
import json
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from cluster.bench import render, render_report, render_styles
from cluster.volume import open_prepared, resolve

pytestmark = pytest.mark.timeout(120)


def synthetic(vtk: bool = True, cpu: bool = False) -> dict:
    results = {
        "volume": "bunny_ct.h5",
        "brick": 256,
        "size": 512,
        "backend": "cpu" if cpu else "gl",
        "npr_1set": render._summary([0.6, 0.5, 0.7, 0.55], [1.2, 1.0, 1.4, 1.1]),
        "npr_2sets": render._summary([0.9, 0.8, 1.0]),
        "palettes_8sets_ms": 0.7,
        "vtk": {"available": False, "reason": "No module named 'vtk'"},
    }
    if cpu:
        results["cpu_1set"] = render._summary([0.3, 0.32, 0.28])
        results["cpu_2sets"] = render._summary([0.42, 0.4, 0.41])  # 1.37x: over the 1.3x bar
        results["cpu_8sets"] = render._summary([0.9, 1.0, 0.95])
        results["cpu_threads"] = 2
    if vtk:
        results["vtk"] = {
            "available": True,
            "version": "9.x",
            "gpu": render._summary([4.0, 5.0, 4.5]),
            "fixed": render._summary([0.65, 0.6, 0.7]),
        }
    return results


def test_summary_keeps_every_frame_beside_median_and_min_max():
    s = render._summary([0.6, 0.5, 0.7, 0.55], [1.2, 1.0, 1.4, 1.1])
    assert s["frame_s"] == [0.6, 0.5, 0.7, 0.55] and s["frames"] == 4
    assert (s["min_s"], s["median_s"], s["max_s"]) == (0.5, pytest.approx(0.575), 0.7)
    assert s["cpu_s"] == [1.2, 1.0, 1.4, 1.1] and s["median_cpu_s"] == pytest.approx(1.15)
    assert "cpu_s" not in render._summary([1.0])


def test_headlines_compare_with_vtk_and_carry_the_spread():
    heads = {h.name: h for h in render_report.headlines(synthetic())}
    one = heads["NPR frame, 1 set, all features (GL)"]
    assert one.value == 0.575 and one.baseline_value == 0.65 and one.passed is True
    assert "ours min-max 0.500-0.700 s over 4 frames" in one.note
    assert "VTK fixed min-max 0.600-0.700 s" in one.note
    two = heads["NPR frame, 2 sets / 1 set (GL)"]
    assert two.value == round(0.9 / 0.575, 2) and two.passed is False  # 1.57x > 1.3x
    gl = heads["GL frame, 1 set, all features"]
    assert gl.baseline_value == 4.5 and gl.passed is True
    assert "VTK GPU min-max 4.000-5.000 s" in gl.note
    fixed = heads["VTK fixed-point ray cast"]
    assert fixed.value == 0.65 and fixed.baseline_value == 0.575
    no_vtk = {h.name: h for h in render_report.headlines(synthetic(vtk=False))}
    assert no_vtk["NPR frame, 1 set, all features (GL)"].passed is None
    assert "VTK fixed-point ray cast" not in no_vtk


def test_the_bars_are_judged_on_the_backend_auto_picks():
    heads = {h.name: h for h in render_report.headlines(synthetic(cpu=True))}
    one = heads["NPR frame, 1 set, all features (CPU backend)"]
    assert one.value == 0.3 and one.baseline_value == 0.65 and one.passed is True
    two = heads["NPR frame, 2 sets / 1 set (CPU backend)"]
    assert two.value == round(0.41 / 0.3, 2) and two.passed is False
    eight = heads["NPR frame, 8 sets / 1 set (CPU backend)"]
    assert eight.value == round(0.95 / 0.3, 2) and eight.passed is True
    assert heads["CPU backend frame, 1 set"].baseline_value == 0.575
    assert heads["GL frame, 1 set, all features"].value == 0.575


def _bars(path) -> int:
    """How many bars (tab:blue for ours, tab:gray for VTK) cross the fullest row."""
    rgb = np.asarray(Image.open(path).convert("RGB")).astype(int)
    blue = np.abs(rgb - [31, 119, 180]).max(axis=2) < 16
    gray = np.abs(rgb - [127, 127, 127]).max(axis=2) < 16
    row = (blue | gray)[int(np.argmax((blue | gray).sum(axis=1)))]
    padded = np.concatenate([[0], row.astype(int), [0]])
    starts, stops = np.flatnonzero(np.diff(padded) == 1), np.flatnonzero(np.diff(padded) == -1)
    return int(np.sum(stops - starts > 10))


def test_the_suite_module_serves_the_report():
    """``npr-cluster bench render`` finds run, headlines and plot on the suite module."""
    assert render.headlines is render_report.headlines and render.plot is render_report.plot


def test_plot_draws_one_bar_per_configuration(tmp_path):
    assert [label for label, _, _ in render_report.configurations(synthetic())] == [
        "ours, 1 set",
        "ours, 2 sets",
        "VTK GPU ray cast",
        "VTK fixed-point",
    ]
    assert [ours for _, _, ours in render_report.configurations(synthetic())] == [
        True,
        True,
        False,
        False,
    ]
    (path,) = render_report.plot(synthetic(), tmp_path)
    assert path.name == "render.png"
    assert _bars(path) == 4
    (path2,) = render_report.plot(synthetic(vtk=False), tmp_path / "novtk")
    assert len(render_report.configurations(synthetic(vtk=False))) == 2
    assert _bars(path2) == 2


def _quick_run(out) -> dict:
    """The quick run in a process of its own: VTK's EGL windows (the ``peer`` extra)
    leave this process's other GL contexts, the tests' shared one among them, broken."""
    code = (
        "import json, sys; from cluster.bench import render; "
        "open(sys.argv[1], 'w').write(json.dumps(render.run(quick=True, frames=3, size=64)))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(out)], capture_output=True, text=True, timeout=110
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out.read_text())


@pytest.mark.gl
@pytest.mark.slow
def test_quick_run_records_frames_of_every_configuration(tmp_path):
    # 64^2 frames, not the quick run's 256^2: what is checked is which
    # configurations are timed and what each records, at any frame size.
    results = _quick_run(tmp_path / "render.json")
    assert results["size"] == 64
    labels = [label for label, _, _ in render_report.configurations(results)]
    # GL and the CPU backend (numba is a dependency) always; VTK's two mappers
    # where the optional ``peer`` extra is installed.
    expected = ["ours, 1 set", "ours, 2 sets", "ours, 8 sets"]
    expected += ["CPU, 1 set", "CPU, 2 sets", "CPU, 8 sets"]
    expected += ["CPU interp., 1 set", "CPU interp., 2 sets", "CPU interp., 8 sets"]
    expected += ["GL interp., 1 set"]
    if importlib.util.find_spec("vtk") is not None:
        expected += ["VTK GPU ray cast", "VTK fixed-point"]
    assert labels == expected
    for _, rec, _ in render_report.configurations(results):
        assert len(rec["frame_s"]) == rec["frames"] == 3
        assert rec["min_s"] == min(rec["frame_s"]) and rec["max_s"] == max(rec["frame_s"])
        assert rec["min_s"] <= rec["median_s"] <= rec["max_s"]
    assert render_report.plot(results, tmp_path)[0].stat().st_size > 1000
    assert results["halo_ms"] > 0  # on one of the CPU renderers already timed
    # Every style feature timed beside the base frame, in the same turns.
    styles = results["styles"]
    assert set(styles) == {"classification", *render_styles.FEATURES}
    for key, rec in styles.items():
        if key != "classification":
            assert rec["ratio"] == rec["median_s"] / rec["base_median_s"] > 0


def test_style_feature_rows_judge_their_own_bars():
    results = synthetic(vtk=True, cpu=True)
    timed = {"base": render._summary([0.1, 0.1, 0.1])}
    timed["toon_bands"] = render._summary([0.104, 0.104, 0.104])  # 1.04x: within 1.05x
    results["styles"] = {"classification": "corners", **render_styles.ratios(timed)}
    heads = {h.name: h for h in render_report.headlines(results)}
    row = heads[f"style feature: {render_styles.FEATURES['toon_bands'].label} / without"]
    assert row.value == 1.04 and row.baseline_value == 0.1 and row.passed is True
    timed["toon_bands"] = render._summary([0.11, 0.11, 0.11])  # 1.1x: over 1.05x
    results["styles"] = {"classification": "corners", **render_styles.ratios(timed)}
    heads = {h.name: h for h in render_report.headlines(results)}
    assert heads[row.name].passed is False


def test_style_features_turn_on_without_changing_the_base():
    with open_prepared(resolve("builtin:phantom@32", 1, 32, progress=False)) as pf:
        meta = pf.meta
    base = render._base_doc(meta)
    kept = copy.deepcopy(base)
    for key, style in render_styles.styles(base, meta, "corners").items():
        assert (style == render_styles.styles(base, meta, "corners")["base"]) == (key == "base")
    assert base == kept


def test_interpolated_rows_judge_their_own_bars():
    results = synthetic(vtk=True, cpu=True)
    results["cpu_interp_1set"] = render._summary([0.12, 0.1, 0.11])  # 0.11 s
    results["cpu_interp_2sets"] = render._summary([0.15, 0.16, 0.14])  # 1.36x: over 1.3x
    results["cpu_interp_8sets"] = render._summary([0.3, 0.32, 0.31])  # 2.82x: within 3x
    heads = {h.name: h for h in render_report.headlines(results)}
    one = heads["NPR frame, 1 set, interpolated classification (CPU backend)"]
    # VTK fixed-point's median is 0.65 s: 0.11 <= 0.6 * 0.65 = 0.39
    assert one.value == 0.11 and one.baseline_value == 0.65 and one.passed is True
    two = heads["NPR frame, 2 sets / 1 set, interpolated (CPU backend)"]
    assert two.value == round(0.15 / 0.11, 2) and two.passed is False
    eight = heads["NPR frame, 8 sets / 1 set, interpolated (CPU backend)"]
    assert eight.value == round(0.31 / 0.11, 2) and eight.passed is True
    ratio = heads["interpolated / corners, 1 set (CPU backend)"]
    assert ratio.value == round(0.11 / 0.3, 2) and ratio.baseline_value == 0.3
    slow = dict(results, cpu_interp_1set=render._summary([0.5, 0.5, 0.5]))
    heads = {h.name: h for h in render_report.headlines(slow)}
    assert heads["NPR frame, 1 set, interpolated classification (CPU backend)"].passed is False


def test_no_interpolated_rows_without_their_figures():
    names = [h.name for h in render_report.headlines(synthetic(cpu=True))]
    assert not [n for n in names if "interpolated" in n]
