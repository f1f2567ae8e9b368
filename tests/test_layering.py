"""What import-linter cannot say about the layers (docs/architecture.md, "Layers").

`make lint` runs import-linter on the contracts in pyproject.toml (which
package may import which). This file checks the rest:

- each outside system (moderngl, zmq, mpi4py, ...) is imported by its owners only;
- the pure packages import no outside system at all;
- no import cycle between any two files, counting imports inside functions;
- imports of our own modules sit at module top, but for a few deferred ones,
  each with a comment that says why;
- no file under cluster/ is longer than the house limit;
- the host loop and its synthetic workers run without MPI and without GL.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "cluster"
MODULES = sorted(PKG.rglob("*.py"))

#: outside system -> the modules (path prefixes under cluster/) allowed to import it
OWNERS = {
    "moderngl": ("node/gl/",),
    "glcontext": ("node/gl/",),
    # node/backend.py only probes whether numba imports; the reference's kernels are numba;
    # numba_cache.py finds numba's cache folder of a kernel module
    "numba": (
        "node/cpu/",
        "node/backend.py",
        "numba_cache.py",
        "reference/exact_kernel.py",
        "reference/continuous_kernel.py",
    ),
    "llvmlite": ("node/cpu/",),
    "zmq": ("host/front.py", "client/", "web/", "security.py"),
    "mpi4py": ("service/", "bench/"),
    "aiohttp": ("web/",),
    "imageio": ("movies/",),
    "jupyter_rfb": ("notebook/",),
    "ipywidgets": ("notebook/",),
    "vtk": ("bench/vtk_peer.py",),
}
#: packages that stay numpy (and h5py/scipy for files and filters): no GL, MPI or sockets
PURE = ("volume/", "style/", "compositing/", "protocol/", "summary.py", "errors.py")
#: the most imports of our own modules that may sit inside functions, package-wide
MAX_DEFERRED = 15
#: the longest a file under cluster/ may be (docs/architecture.md, "House rules")
MAX_LINES = 450


def _rel(path: Path) -> str:
    return path.relative_to(PKG).as_posix()


def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


NAMES = {_module_name(p): p for p in MODULES}


def _outside_imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names - {"cluster"}


@pytest.mark.parametrize("path", MODULES, ids=_rel)
def test_outside_systems_are_imported_by_their_owners_only(path):
    rel = _rel(path)
    imported = _outside_imports(path)
    for system, owners in OWNERS.items():
        if system in imported:
            assert rel.startswith(owners), f"{rel} imports {system}; only {owners} may"
    if rel.startswith(PURE):
        assert not imported & set(OWNERS), f"{rel} must import no GL, MPI or sockets"


def _project_imports(path: Path) -> list[tuple[ast.AST, list[str]]]:
    """Every import statement of ``path`` naming our modules, with the modules it names."""
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            targets = [
                f"{base}.{a.name}" if f"{base}.{a.name}" in NAMES else base for a in node.names
            ]
        else:
            continue
        named = sorted({t for t in targets if t in NAMES and t != me})
        if named:
            found.append((node, named))
    return found


GRAPH = {name: {t for _, ts in _project_imports(p) for t in ts} for name, p in NAMES.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_between_files():
    assert _cycles(GRAPH) == []


def test_the_cycle_check_finds_a_cycle():
    """Guard against the check above silently checking nothing."""
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert "cluster.protocol.messages" in GRAPH["cluster.host.service"]
    assert "cluster.node.cpu" in GRAPH["cluster.node.backend"]  # an import inside a function


def _deferred() -> list[tuple[str, int, bool]]:
    """(module, line, has a comment saying why) of each in-function import of our modules."""
    found = []
    for name, path in NAMES.items():
        lines = path.read_text().splitlines()
        tree = ast.parse("\n".join(lines), filename=str(path))
        in_functions = {
            id(n)
            for f in ast.walk(tree)
            if isinstance(f, ast.FunctionDef | ast.AsyncFunctionDef)
            for n in ast.walk(f)
        }
        for node, _ in _project_imports(path):
            if id(node) not in in_functions:
                continue
            k = node.lineno - 2
            comment = []
            while k >= 0 and lines[k].strip().startswith("#"):
                comment.append(lines[k])
                k -= 1
            found.append((name, node.lineno, any("deferred:" in c for c in comment)))
    return found


def test_imports_of_our_modules_are_at_module_top_but_a_few_that_say_why():
    deferred = _deferred()
    assert len(deferred) <= MAX_DEFERRED, deferred
    silent = [f"{m}:{line}" for m, line, why in deferred if not why]
    assert not silent, f"in-function imports without a '# deferred: why' comment: {silent}"


@pytest.mark.parametrize("path", MODULES, ids=_rel)
def test_files_stay_short(path):
    count = len(path.read_text().splitlines())
    assert count <= MAX_LINES, f"{_rel(path)} has {count} lines (at most {MAX_LINES})"


def test_the_host_loop_runs_without_mpi_or_gl():
    """Importing the host loop and its synthetic workers starts no MPI and loads no GL."""
    code = (
        "import sys, cluster.host.service, cluster.service.local; "
        "print(sorted(m for m in ('mpi4py', 'moderngl', 'numba') if m in sys.modules))"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=PKG.parent, timeout=60
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]"


def test_the_command_line_starts_no_mpi():
    """`npr-cluster --help` imports every command module; none of them may start MPI."""
    code = "import sys, cluster.cli; cluster.cli.build_parser(); print('mpi4py.MPI' in sys.modules)"
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=PKG.parent, timeout=60
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "False"
