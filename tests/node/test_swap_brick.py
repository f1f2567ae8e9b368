"""A renderer swapped to another step of a series renders as one made for that step."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cluster import node
from cluster.protocol.quality import Quality
from cluster.style import Style, View
from cluster.style.sampling import frame_inputs
from cluster.volume import open_prepared_series
from cluster.volume.series_prep import prepare_series
from cluster.volume.seriesreaders import builtin_series
from testkit.services import feature_style


@pytest.fixture(scope="module")
def series(tmp_path_factory):
    path = tmp_path_factory.mktemp("swap") / "s.h5"
    prepare_series(builtin_series("builtin:series@20:4"), path, 2, 16, progress=False)
    with open_prepared_series(path) as ps:
        yield ps


def _frame(renderer, meta):
    style = Style.from_dict(feature_style(list(meta.value_range)))
    pal, cam = frame_inputs(style, View(eye=(1.4, 0.8, 2.1), size=(48, 40)), meta, Quality())
    return renderer.render(pal, cam).to_full()


@pytest.mark.parametrize("backend", ["cpu", "gl"])
def test_a_swapped_step_renders_as_a_fresh_renderer_of_it(series, ctx, backend):
    meta = series.meta
    for k in range(meta.workers):
        fresh = node.create_renderer(series.brick(k, 2), meta, backend, ctx)
        swapped = node.create_renderer(series.brick(k, 0), meta, backend, ctx)
        try:
            before = _frame(swapped, meta)
            want = _frame(fresh, meta)
            assert np.abs(before - want).max() > 0.05  # the steps differ
            swapped.swap_brick(series.brick(k, 2))
            assert np.array_equal(_frame(swapped, meta), want)
            swapped.swap_brick(swapped.prepare_step(series.brick(k, 0)))
            assert np.array_equal(_frame(swapped, meta), before)
        finally:
            fresh.release()
            swapped.release()


def test_the_cpu_prepared_step_keeps_only_the_packed_texels(series):
    renderer = node.create_renderer(series.brick(0, 0), series.meta, "cpu")
    try:
        step = renderer.prepare_step(series.brick(0, 1))
        assert step.packed.dtype == np.uint32 and step.packed.shape == step.brick.scalar.shape
        assert step.brick.scalar.strides == (0, 0, 0)  # a shape, no memory
    finally:
        renderer.release()


def test_a_brick_of_another_geometry_is_refused(series):
    renderer = node.create_renderer(series.brick(0, 0), series.meta, "cpu")
    try:
        other = series.brick(1, 0)
        packed = []
        renderer._pack = lambda brick: packed.append(brick)  # the check comes first
        with pytest.raises(ValueError, match="differs in geometry"):
            renderer.swap_brick(other)
        moved = dataclasses.replace(
            series.brick(0, 1), origin_xyz=series.brick(0, 1).origin_xyz + 1
        )
        with pytest.raises(ValueError, match="differs in geometry"):
            renderer.swap_brick(moved)
        assert packed == []
        renderer.release()
        with pytest.raises(RuntimeError, match="after release"):
            renderer.swap_brick(series.brick(0, 1))
    finally:
        renderer.release()
