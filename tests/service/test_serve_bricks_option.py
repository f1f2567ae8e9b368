"""``serve --bricks L``: the ranks prepare an input into L bricks (the tree cut for P
workers) and serve it, each worker holding one subtree's bricks."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from cluster.client import Client
from cluster.compositing import assign_bricks
from cluster.volume import open_prepared
from cluster.volume.cache import cache_path
from cluster.volume.readers import load
from cluster.volume.stream import prepare_file
from cluster.volume.types import Prepared
from testkit.services import feature_style, orbit_views, render_offline, running
from testkit.volumes import assert_same, volume

pytestmark = [pytest.mark.mpi, pytest.mark.timeout(300)]

WORKERS, BRICKS, BRICK = 2, 4, 12


def test_serve_bricks_prepares_l_leaves_on_the_ranks_and_serves_them(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(cache))
    src = tmp_path / "vol.h5"
    with h5py.File(src, "w") as fh:
        fh.create_dataset("v", data=volume((26, 22, 30), np.uint16, seed=4), chunks=(4, 8, 8))
    target = cache_path(src, WORKERS, BRICK, bricks=BRICKS)
    assert target != cache_path(src, WORKERS, BRICK)  # its own cache entry
    extra = ["--bricks", str(BRICKS)]
    env = {"NPR_CLUSTER_CACHE": str(cache)}
    with (
        running(WORKERS, str(src), BRICK, extra=extra, env=env) as svc,
        Client(svc.address, timeout=60) as client,
    ):
        hello = client.hello()
        assert hello["volume"]["workers"] == BRICKS
        client.set_style(feature_style(hello["volume"]["value_range"]))
        style = client.hello()["style"]
        view = orbit_views((40, 32))[-1]  # the oblique perspective
        reply = client.set_view(view)
        image, _ = client.frame("raw")
        assert svc.stop() == 0, svc.output
    assert f"prepared {target} on {WORKERS + 1} ranks" in svc.output
    with open_prepared(target) as pf:
        meta = pf.meta
    assert meta.workers == BRICKS
    assert [len(b) for b in assign_bricks(meta.tree, WORKERS).bricks] == [2, 2]
    serial = tmp_path / "serial.h5"
    prepare_file(load(src, lazy=True), serial, BRICKS, BRICK, False, split_for=WORKERS)
    with open_prepared(serial) as pf:
        assert_same(target, Prepared(pf.meta, [pf.brick(k) for k in range(BRICKS)]))
    expected = render_offline(str(target), reply["view"], style)
    assert expected.std() > 5, "the test view shows nothing"
    assert np.abs(image.astype(int) - expected.astype(int)).max() <= 1
