"""Shared fixtures: the real-data folder, a headless GL context, artifact dir."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = ROOT.parent / "shared" / "data"
ARTIFACTS = ROOT / "test-artifacts"

# Each test process gets a modest llvmpipe thread count so parallel GL tests
# and MPI ranks do not oversubscribe the two cores more than needed.
os.environ.setdefault("LP_NUM_THREADS", "2")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The real volumes beside the checkout (../shared/data); skip when absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real data folder {SHARED_DATA.name!r} not found beside the checkout")
    return SHARED_DATA


def shared_file(name: str) -> Path:
    """Path of one real volume; skips the calling test when it is absent."""
    path = SHARED_DATA / name
    if not path.is_file():
        pytest.skip(f"real data file {name} not found in ../shared/data")
    return path


@pytest.fixture(scope="session")
def artifacts() -> Path:
    """Folder for diff images and screenshots written by tests."""
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS
