"""Package boundaries: one package owns each outside system (docs/architecture.md)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "cluster"

# outside system -> the modules (path prefixes under cluster/) allowed to import it
OWNERS = {
    "moderngl": ("node/gl/",),
    "glcontext": ("node/gl/",),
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
    assert "moderngl" in _imports(PKG / "node" / "gl" / "renderer.py")
    assert len(MODULES) > 40


# ------------------------------------------------------------ the CLI is on top


def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


NAMES = {_module_name(p): p for p in MODULES}


def _cluster_imports(path: Path) -> set[str]:
    """Every ``cluster`` module ``path`` imports (function-level imports too),
    with the packages Python imports on the way (``cluster.a`` for ``cluster.a.b``)."""
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        for target in targets:
            parts = target.split(".")
            for i in range(1, len(parts) + 1):
                name = ".".join(parts[:i])
                if name in NAMES:
                    found.add(name)
    return found - {me}


GRAPH = {name: _cluster_imports(path) for name, path in NAMES.items()}


def _reachable(start: str) -> set[str]:
    seen: set[str] = set()
    todo = [start]
    while todo:
        for nxt in GRAPH[todo.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


def _is_cli(name: str) -> bool:
    return (
        name == "cluster.cli" or name == "cluster.commands" or name.startswith("cluster.commands.")
    )


LIBRARY = sorted(n for n in NAMES if not _is_cli(n))


@pytest.mark.parametrize("name", LIBRARY)
def test_library_code_never_reaches_the_command_line(name):
    """Only cluster/commands/ and cluster/cli.py may import cluster.commands, directly
    or through anything they import (docs/architecture.md, "Ownership rules")."""
    bad = sorted(n for n in _reachable(name) if _is_cli(n))
    assert not bad, f"{name} imports (transitively) {bad}"


def test_import_graph_sees_function_level_and_relative_imports():
    assert "cluster.offline" in GRAPH["cluster.commands.render"]
    assert "cluster.node.cpu" in GRAPH["cluster.node.backend"]  # inside create_renderer()
    assert "cluster.volume.cache" in GRAPH["cluster.volume"]  # from .cache import resolve
    assert "cluster.service.launch" in _reachable("cluster.commands.launch")
    assert _is_cli("cluster.commands.serve") and not _is_cli("cluster.client")


def test_the_host_loop_runs_without_mpi():
    """Importing the host loop and its synthetic workers starts no MPI (and no GL)."""
    import subprocess
    import sys

    code = (
        "import sys, cluster.host.service, cluster.service.local; "
        "print(sorted(m for m in ('mpi4py', 'moderngl') if m in sys.modules))"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=PKG.parent, timeout=60
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]"
