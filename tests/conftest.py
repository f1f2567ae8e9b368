"""Shared fixtures: the real-data folder, a headless GL context, artifact dir,
and :func:`need`, the one way a test skips for a missing tier."""

from __future__ import annotations

import os
from pathlib import Path
from typing import NoReturn

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = ROOT.parent / "shared" / "data"
ARTIFACTS = ROOT / "test-artifacts"

#: Tiers a test may need from the machine. ``NPR_REQUIRE=gl,mpi,browser,data``
#: (or ``all``; ``.ci/run`` sets it) turns a skip for a missing tier into a
#: failure, so a green CI run means every tier really ran. ``netns``: root and
#: iproute2, for the namespace cluster (deploy/netns-cluster.sh).
TIERS = ("gl", "mpi", "browser", "data", "tools", "netns")


def _required() -> frozenset[str]:
    raw = os.environ.get("NPR_REQUIRE", "").strip()
    names = {n.strip() for n in raw.split(",") if n.strip()}
    if "all" in names:
        return frozenset(TIERS)
    unknown = names - set(TIERS)
    if unknown:
        raise pytest.UsageError(
            f"NPR_REQUIRE names unknown tier(s) {sorted(unknown)}; known: {', '.join(TIERS)}, all"
        )
    return frozenset(names)


REQUIRED = _required()


def need(tier: str, reason: str) -> NoReturn:
    """Skip the calling test because ``tier`` is missing, or fail if NPR_REQUIRE names it."""
    if tier not in TIERS:
        raise ValueError(f"unknown tier {tier!r}")
    if tier in REQUIRED:
        pytest.fail(f"{reason} (NPR_REQUIRE requires the {tier!r} tier)", pytrace=False)
    pytest.skip(reason)


# Each test process gets a modest llvmpipe thread count so parallel GL tests
# and MPI ranks do not oversubscribe the two cores more than needed.
os.environ.setdefault("LP_NUM_THREADS", "2")


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the CPU backend's kernel once, before any test starts a service.

    numba caches the compiled kernel beside its module; on a fresh checkout
    every MPI worker would otherwise compile it at the same time (about 12 s
    of CPU each), all inside their ready timeout.
    """
    from cluster.node.cpu import warm_up

    warm_up()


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
        need("data", f"real data folder {SHARED_DATA} not found beside the checkout")
    return SHARED_DATA


def shared_file(name: str) -> Path:
    """Path of one real volume; skips the calling test when it is absent."""
    path = SHARED_DATA / name
    if not path.is_file():
        need("data", f"real data file {name} not found in ../shared/data")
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
