"""The package's shape: no import circle anywhere in ``bdi_ppl`` (module-level and deferred imports alike), no class
assembled from the package's own classes by multiple inheritance (no mixins), and no file of the MHGP subpackage
over 400 lines."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import bdi_ppl

ROOT = Path(bdi_ppl.__file__).resolve().parent


def _modules() -> dict[str, tuple[Path, bool]]:
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    return out


def import_graph() -> dict[str, set[str]]:
    """``module -> modules it imports`` (every ``import`` statement, also inside functions). Importing ``a.b.c`` runs
    ``a/__init__`` and ``a/b/__init__`` first, so those packages count too, except the importer's own packages
    (they are being imported already when it runs)."""
    mods = _modules()

    def deepest(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for mod, (path, is_pkg) in mods.items():
        own = {mod.rsplit(".", k)[0] for k in range(mod.count(".") + 1)}  # the module and its packages
        package = mod if is_pkg else mod.rpartition(".")[0]
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                    base = f"{up}.{base}" if base else up
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            for name in names:
                target = deepest(name) if name.split(".")[0] == "bdi_ppl" else None
                if target is None:
                    continue
                parts = target.split(".")
                targets |= {".".join(parts[:k]) for k in range(1, len(parts) + 1)} - own
        graph[mod] = targets
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle_in_the_package():
    assert cycles(import_graph()) == []


def test_the_circle_finder_finds_a_circle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_graph_sees_deferred_imports_and_packages():
    graph = import_graph()
    # a function-level import counts (the ArviZ export is imported lazily by the model)
    assert "bdi_ppl.mhgp.diagnostics.arviz" in graph["bdi_ppl.mhgp.model"]
    # importing a submodule of another package runs that package's __init__
    assert "bdi_ppl.inference" in graph["bdi_ppl.mhgp.diagnostics.arviz"]


def test_no_class_is_assembled_from_the_package_s_own_classes():
    from bdi_ppl.mhgp import MHGP

    own = [c for c in MHGP.__mro__[1:] if c.__module__.startswith("bdi_ppl")]
    assert own == []
    for path in ROOT.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and len(node.bases) > 1:
                names = [ast.unparse(b) for b in node.bases]
                assert not any("Mixin" in n or n.startswith("MHGP") for n in names), (path, node.name, names)


def test_mhgp_files_are_small():
    for path in (ROOT / "mhgp").rglob("*.py"):
        assert len(path.read_text().splitlines()) <= 400, path
    assert not list((ROOT / "models").glob("mixture_gp*.py")) and not list((ROOT / "inference").glob("mhgp_*.py"))
    assert inspect.getsourcefile(bdi_ppl.mhgp.MHGP).endswith("mhgp/model.py")
