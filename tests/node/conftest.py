"""Fixtures of the renderer tests: the blob and the cube, prepared once per module."""

from __future__ import annotations

import pytest

from testkit.scenes import blob_volume, prepared


@pytest.fixture(scope="module")
def blob():
    """The blob prepared as one 16-texel brick."""
    return prepared(blob_volume(), workers=1, brick=16)


@pytest.fixture(scope="module")
def cube():
    """One 18-texel brick; split renders cut it on its own texel grid."""
    return prepared(blob_volume((14, 14, 14)), workers=1, brick=18)
