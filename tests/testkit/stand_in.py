"""Run a GL test module's cases again with the CPU backend standing in for BrickRenderer.

``adopt(namespace, module)`` copies the module's tests and fixtures into the
calling test module and adds a module-scoped autouse fixture that replaces
``cluster.node.BrickRenderer`` by a factory of
:class:`cluster.node.cpu.CpuBrickRenderer` (the GL context argument is
ignored), so every ``BrickRenderer(...)`` in those tests builds the CPU
renderer. Tests that never build a renderer (reference-only checks) are left
out: their module already runs them. The patch reaches only a lookup made while
the test runs: the GL tests (and ``testkit.scenes.gl_frame``) therefore import
``BrickRenderer`` from ``cluster.node`` inside the test, not at module top.
"""

from __future__ import annotations

import inspect
from typing import Any

import pytest

import cluster.node
from cluster.node.cpu import CpuBrickRenderer


def _uses_renderer(obj: Any) -> bool:
    try:
        return "BrickRenderer" in inspect.getsource(obj) or "gl_frame" in inspect.getsource(obj)
    except (OSError, TypeError):
        return False


def adopt(namespace: dict[str, Any], module: Any) -> None:
    for name, obj in vars(module).items():
        if name.startswith("test_") and not _uses_renderer(obj):
            continue
        if name.startswith("__") or name == "pytestmark":
            continue
        namespace.setdefault(name, obj)

    @pytest.fixture(scope="module", autouse=True)
    def cpu_stands_in_for_gl():
        def make(brick: Any, meta: Any, ctx: Any = None, **kw: Any) -> CpuBrickRenderer:
            return CpuBrickRenderer(brick, meta)

        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(cluster.node, "BrickRenderer", make)
            yield

    namespace["cpu_stands_in_for_gl"] = cpu_stands_in_for_gl
