"""The render suite's depth halo figure: ``halo_ms`` (the host's pass on a CPU frame
with its depth) and its report row against the 10 ms bar."""

from __future__ import annotations

import pytest
from test_bench_render import synthetic

from cluster.bench import render, render_report
from cluster.node.cpu import CpuBrickRenderer
from cluster.style import Style, View
from cluster.volume import open_prepared, resolve

pytestmark = pytest.mark.timeout(120)
ROW = "depth halo pass after the gather"


def test_the_report_row_judges_the_10_ms_bar():
    assert ROW not in {h.name for h in render_report.headlines(synthetic())}
    for ms, passed in ((4.2, True), (12.5, False)):
        heads = {h.name: h for h in render_report.headlines({**synthetic(), "halo_ms": ms})}
        row = heads[ROW]
        assert (row.value, row.unit, row.passed) == (ms, "ms", passed)


def test_halo_ms_times_the_pass_on_a_frame_with_depth(npr_cache):
    path = resolve("builtin:phantom@24", 1, 16, progress=False)
    with open_prepared(path) as pf, CpuBrickRenderer(pf.brick(0), pf.meta) as cpu:
        views = [View.from_dict({"size": [48, 48]})]
        ms = render.halo_ms(cpu, Style(), views, pf.meta, repeats=3)
    assert 0.0 < ms < 1000.0
