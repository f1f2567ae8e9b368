"""``serve --brick native`` on an unprepared input: the ranks prepare native bricks together."""

from __future__ import annotations

import h5py
import numpy as np

from cluster.volume import open_prepared
from cluster.volume.bricksize import BrickSize, parse_memory
from cluster.volume.cache import cache_path
from cluster.volume.kdtree import kd_split
from testkit.services import running
from testkit.volumes import volume

SHAPE = (26, 22, 30)


def test_serve_prepares_native_bricks_on_the_workers_and_renders(tmp_path, monkeypatch):
    from cluster.client import Client

    cache = tmp_path / "cache"
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(cache))
    src = tmp_path / "vol.h5"
    with h5py.File(src, "w") as fh:
        fh.create_dataset("v", data=volume(SHAPE, np.uint16, seed=4), chunks=(4, 8, 8))
    workers = 2
    extra = ["--memory-per-worker", "64M"]
    with running(workers, str(src), "native", extra=extra,
                 env={"NPR_CLUSTER_CACHE": str(cache)}) as svc:  # fmt: skip
        with Client(svc.address, timeout=60) as client:
            image, _ = client.frame()
            assert image.ndim == 3 and image.any()
    target = cache_path(src, workers, BrickSize("native", parse_memory("64M")))
    assert f"prepared {target} on {workers + 1} ranks" in svc.output
    assert "-bnative-" in target.name
    _, boxes = kd_split(SHAPE, (1.0, 1.0, 1.0), workers)
    want = [tuple(h - lo + 2 for lo, h in zip(a, b, strict=True)) for a, b in boxes]
    with open_prepared(target) as pf:
        assert pf.meta.brick_request == "native"
        assert [tuple(int(v) for v in b["texels_zyx"]) for b in pf.meta.bricks] == want
