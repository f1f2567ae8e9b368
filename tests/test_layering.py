"""Package boundaries: one package owns each outside system (docs/architecture.md)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "cluster"

# outside system -> the modules (path prefixes under cluster/) allowed to import it
OWNERS = {
    "moderngl": ("node/",),
    "glcontext": ("node/",),
    "zmq": ("host/front.py", "client/", "web/", "security.py"),
    "mpi4py": ("host/", "service/", "commands/serve.py", "bench/"),
    "imageio": ("movies/",),
    "jupyter_rfb": ("notebook/",),
    "ipywidgets": ("notebook/",),
}
# packages that must stay pure numpy: no GL, no MPI, no sockets
PURE = ("volume/", "style/", "compositing/", "reference/")


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


MODULES = sorted(PKG.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PKG)))
def test_outside_systems_are_imported_by_their_owners_only(path):
    rel = path.relative_to(PKG).as_posix()
    imported = _imports(path)
    for system, owners in OWNERS.items():
        if system in imported:
            assert rel.startswith(owners), f"{rel} imports {system}; only {owners} may"
    if rel.startswith(PURE):
        assert not imported & set(OWNERS), f"{rel} must stay pure numpy"
        assert "cluster" not in imported or not any(
            isinstance(n, ast.ImportFrom) and n.module and n.module.startswith(bad)
            for n in ast.walk(ast.parse(path.read_text()))
            for bad in ("cluster.node", "cluster.host", "cluster.web", "cluster.client")
        ), f"{rel} (pure) imports a GL/socket package"


def test_layering_check_sees_the_renderer():
    """Guard against the test silently checking nothing."""
    assert "moderngl" in _imports(PKG / "node" / "renderer.py")
    assert len(MODULES) > 40
