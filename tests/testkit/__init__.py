"""Helpers the tests share: the tiers a test may need, the real-data folder,
and small scenes, services and message generators (one module each).

Fixtures live in the ``conftest.py`` files; this package holds plain functions
and constants, imported by name (``from testkit import need``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import NoReturn

import pytest

ROOT = Path(__file__).resolve().parents[2]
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


def wait_until(
    condition: Callable[[], object], timeout_s: float = 10.0, every_s: float = 0.05
) -> bool:
    """Poll ``condition`` until it is true or ``timeout_s`` passes; its last truth value."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return bool(condition())
        time.sleep(every_s)
    return True


def gone(pids: Iterable[int], timeout_s: float = 10.0) -> bool:
    """True once no process of ``pids`` exists (polled for up to ``timeout_s``)."""
    pids = list(pids)
    return wait_until(lambda: not [p for p in pids if Path(f"/proc/{p}").exists()], timeout_s)
