"""``serve`` on an unprepared input: the ranks prepare the cache file together, then serve it."""

from __future__ import annotations

import h5py
import numpy as np

from cluster.volume.cache import cache_path
from cluster.volume.prepare import prepare
from cluster.volume.readers import load
from testkit.services import running
from testkit.volumes import assert_same, volume


def test_serve_prepares_an_unprepared_input_in_parallel_and_renders(tmp_path, monkeypatch):
    from cluster.client import Client

    cache = tmp_path / "cache"
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(cache))
    src = tmp_path / "vol.h5"
    with h5py.File(src, "w") as fh:
        fh.create_dataset("v", data=volume((26, 22, 30), np.uint16, seed=4), chunks=(4, 8, 8))
    workers = 3
    with running(workers, str(src), 16, env={"NPR_CLUSTER_CACHE": str(cache)}) as svc:
        with Client(svc.address, timeout=60) as client:
            image, header = client.frame()
            assert image.ndim == 3 and image.shape[2] == 3 and image.any()
        assert f"prepared {cache_path(src, workers, 16)} on {workers + 1} ranks" in svc.output
    target = cache_path(src, workers, 16)  # the cache key resolve uses
    assert target.is_file()
    assert_same(target, prepare(load(src), workers, 16, progress=False))
    # No temporary file left, and no lock file after the service's clean exit.
    assert sorted(p.suffix for p in cache.iterdir()) == [".h5"]
