"""The thin client without a service: timeouts, orbit geometry, the table."""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest

from cluster.client import Client, ClientError, ClientTimeout
from cluster.client.orbit import format_table, orbit_eye

pytestmark = pytest.mark.timeout(30)


def test_timeout_instead_of_hang_when_no_host():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # free once closed: nobody listens there
    with Client(f"tcp://127.0.0.1:{port}", timeout=0.3) as c:
        with pytest.raises(ClientTimeout, match="no reply") as info:
            c.hello()
        assert isinstance(info.value, TimeoutError) and isinstance(info.value, ClientError)
        assert "is the service running?" in str(info.value) and "CURVE key" in str(info.value)
        with pytest.raises(ClientTimeout):
            c.frame("raw")
    c.close()  # idempotent


def test_bad_address_is_a_client_error():
    with pytest.raises(ClientError, match="cannot connect"):
        Client("nonsense://here")


def test_next_frame_needs_subscription():
    with Client("tcp://127.0.0.1:9", timeout=0.1) as c, pytest.raises(ClientError):
        c.next_frame()


def test_orbit_eye_rotates_about_up_through_center():
    view = {"eye": [0, 0, 3], "center": [0, 0, 0], "up": [0, 1, 0]}
    np.testing.assert_allclose(orbit_eye(view, math.pi / 2), [3, 0, 0], atol=1e-12)
    np.testing.assert_allclose(orbit_eye(view, math.pi), [0, 0, -3], atol=1e-12)
    off = {"eye": [1, 2, 3], "center": [1, 0, 0], "up": [0, 2, 0]}
    e = np.asarray(orbit_eye(off, 0.7))
    assert e[1] == pytest.approx(2.0)  # height along up is kept
    assert np.linalg.norm(e - [1, 0, 0]) == pytest.approx(math.sqrt(13))


def test_table_lists_stages_in_milliseconds():
    text = format_table(
        {
            "frames": 3,
            "seconds": 1.5,
            "fps": 2.0,
            "encoding": "jpeg",
            "stages": {
                "render": {"max": 0.25, "mean": 0.125},
                "bytes_sent": {"max": 10, "mean": 5},
            },
        }
    )
    assert "2.00 fps" in text and "250.00 ms" in text and "125.00 ms" in text and "10 B" in text
