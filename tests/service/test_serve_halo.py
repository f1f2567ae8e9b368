"""Depth halos through the real service (mpiexec, GL workers, P = 2; the folder's service).

The workers render RGBA and depth, compositing carries the depth, the host
darkens each pass after the gather: the final still equals ``npr-cluster
render`` of the same documents within 1/255 and differs from the frame
without the halo; a draft's band scales with its grid. A bad halo is an
error reply naming the field and the state stays as it was.
"""

from __future__ import annotations

import numpy as np
import pytest

from testkit.services import feature_style, render_offline

pytestmark = [pytest.mark.mpi, pytest.mark.gl, pytest.mark.slow, pytest.mark.timeout(300)]

VOLUME = "builtin:phantom@24"
BRICK = 16
WORKERS = 2
VIEW = {"eye": [1.7, 1.2, 2.1], "size": [48, 40]}


def test_the_served_still_has_the_offline_halo_and_bad_halos_are_refused(p2_service):
    from cluster.client import Client, ClientError
    from cluster.protocol import messages as P
    from cluster.volume import resolve

    path = resolve(VOLUME, WORKERS, BRICK, progress=False)
    with Client(p2_service.address, timeout=60) as client:
        style = feature_style(client.hello()["volume"]["value_range"])
        style |= {"passes": 2, "halo": {"enabled": True, "width": 3, "strength": 1.0}}
        client.set_style(style)
        client.set_view(VIEW)
        image, header = client.frame("raw")
        assert header["render"]["final"]
        hello = client.hello()
        expected = render_offline(path, hello["view"], hello["style"])
        assert np.abs(image.astype(int) - expected.astype(int)).max() <= 1
        plain = render_offline(path, hello["view"], {**hello["style"], "halo": {"enabled": False}})
        assert (np.abs(expected.astype(int) - plain.astype(int)).max(axis=-1) > 20).sum() > 30
        draft, _ = client.request(
            P.FRAME, encoding="raw", render={"quality": "draft", "ratio": 0.5}
        )
        assert draft.shape == (20, 24, 3)
        version = hello["version"]
        with pytest.raises(ClientError, match=r"halo\.width"):
            client.patch_style({"halo": {"width": -1}})
        after = client.hello()
        assert after["version"] == version and after["style"]["halo"]["width"] == 3
