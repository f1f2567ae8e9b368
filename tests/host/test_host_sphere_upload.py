"""The ``upload_sphere`` request (docs/protocol.md#upload_sphere) through the real host loop.

A good PNG gets a name that a style's ``lit_sphere.image`` then takes; bad
uploads (not an image, not a PNG, not square, no bytes) and styles naming a
bad image get an error reply naming the field, and the host's state stays
as it was.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from cluster.client import Client, ClientError
from cluster.host.policy import Policy
from cluster.host.state import State
from cluster.protocol import messages as P
from cluster.service.local import phantom_meta
from cluster.service.synthetic import SyntheticWorkers
from cluster.style import Style, View
from testkit.hosting import running_host

pytestmark = pytest.mark.timeout(60)


def png(w: int, h: int, fmt: str = "PNG") -> bytes:
    out = io.BytesIO()
    Image.fromarray(np.full((h, w, 3), 200, np.uint8)).save(out, format=fmt)
    return out.getvalue()


def plain(view, style, command) -> np.ndarray:
    w, h = view.size
    return np.ones((h, w, 4), np.float32)


def test_uploads_are_named_validated_and_leave_the_state_alone():
    state = State(Style(), View.from_dict({"size": [16, 12]}), phantom_meta())
    with running_host(SyntheticWorkers(2, plain), state, Policy(0)) as host:
        with Client(host.address, timeout=10) as c:
            before = c.hello()["version"]
            name = c.upload_sphere(png(32, 32))
            assert name.startswith("upload:") and c.upload_sphere(png(32, 32)) == name
            assert c.hello()["version"] == before  # an upload is not an update
            for bad, words in ((b"not an image", "not an image"), (png(32, 32, "JPEG"), "PNG"),
                               (png(40, 32), "not square")):  # fmt: skip
                with pytest.raises(ClientError) as info:
                    c.upload_sphere(bad)
                assert (info.value.code, info.value.field) == (P.E_BAD_VALUE, "png")
                assert words in str(info.value)
            with pytest.raises(ClientError) as info:
                c.request(P.UPLOAD_SPHERE)
            assert (info.value.code, info.value.field) == (P.E_BAD_MESSAGE, "png")
            assert c.hello()["version"] == before
            reply = c.patch_style({"sets": [{"lit_sphere": {"enabled": True, "image": name}}]})
            assert reply["style"]["sets"][0]["lit_sphere"]["image"] == name
            version = reply["version"]
            for image in ("upload:ffffffffffffffff", "no/such/file.png"):
                with pytest.raises(ClientError) as info:
                    c.patch_style({"sets": [{"lit_sphere": {"enabled": True, "image": image}}]})
                assert info.value.code == P.E_BAD_STYLE
                assert "sets[0].lit_sphere.image" in str(info.value)
            assert c.hello()["version"] == version
    assert state.style.sets[0].lit_sphere.image == name
