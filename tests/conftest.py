"""Shared fixtures: the real-data folder, a headless GL context, artifact dir,
and :func:`need`, the one way a test skips for a missing tier."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from testkit import ARTIFACTS, SHARED_DATA, need

# Each test process gets a modest llvmpipe thread count so parallel GL tests
# and MPI ranks do not oversubscribe the two cores more than needed.
os.environ.setdefault("LP_NUM_THREADS", "2")


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the CPU backend's kernel once, before any test starts a service.

    numba caches the compiled kernel beside its module; on a fresh checkout
    the first MPI worker of a test would otherwise compile it (about a minute
    of one core) while the others wait on its lock, all inside their ready
    timeout.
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


@pytest.fixture(scope="session")
def artifacts() -> Path:
    """Folder for diff images and screenshots written by tests."""
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS


@pytest.fixture(scope="session")
def ctx():
    """One headless context for the session; each test must leave no GL error."""
    from cluster.node import RendererError, create_context

    try:
        context = create_context()
    except RendererError as exc:
        need("gl", f"no headless GL here: {exc}")
    yield context
    context.release()


@pytest.fixture
def gl(ctx):
    """The session context, checked for GL errors after the test."""
    assert ctx.error == "GL_NO_ERROR"
    yield ctx
    err = ctx.error
    assert err == "GL_NO_ERROR", f"the test left a GL error: {err}"
