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


@pytest.fixture(scope="session", autouse=True)
def npr_cache(tmp_path_factory) -> Path:
    """One prepared-volume cache for the whole run, apart from the user's own.

    Set in the environment, so services started by tests share it too; tests
    that count preparations point NPR_CLUSTER_CACHE at a folder of their own.
    """
    path = tmp_path_factory.mktemp("npr-cache")
    old = os.environ.get("NPR_CLUSTER_CACHE")
    os.environ["NPR_CLUSTER_CACHE"] = str(path)
    yield path
    if old is None:
        os.environ.pop("NPR_CLUSTER_CACHE", None)
    else:
        os.environ["NPR_CLUSTER_CACHE"] = old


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


def corrupt_brick(path: Path, out: Path, brick: int = 1) -> Path:
    """Copy a prepared file to ``out`` with brick ``brick``'s scalar chunk scrambled
    (the metadata and the other bricks stay readable)."""
    import h5py

    with h5py.File(path, "r") as fh:
        chunk = fh[f"bricks/{brick}/scalar"].id.get_chunk_info(0)
    data = bytearray(Path(path).read_bytes())
    for i in range(chunk.byte_offset, chunk.byte_offset + chunk.size):
        data[i] ^= 0x5A
    out.write_bytes(bytes(data))
    return out


@pytest.fixture(scope="session")
def artifacts() -> Path:
    """Folder for diff images and screenshots written by tests."""
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS
