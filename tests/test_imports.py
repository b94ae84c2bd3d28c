"""The package reads from the bottom up: no import cycle among its modules (every import, the
function-local ones too, as ``tests/module_graph.rs`` keeps the crates acyclic), the environment
front never imports the evaluation toolkit, and the toolkit's modules import only the layers
below them. The imports are parsed from the source (``UNIRIDER_PACKAGE`` names another copy of
the package folder to check), so nothing is imported to test them."""

from __future__ import annotations

import ast
import os
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = Path(os.environ.get("UNIRIDER_PACKAGE", ROOT / "envs" / "unirider"))

#: The environment front: what ``gym.make`` needs, and nothing of the toolkit.
FRONT = ("unirider", "unirider._core", "unirider.env", "unirider.vector", "unirider.sb3", "unirider.rllib",
         "unirider.render", "unirider.control")  # fmt: skip
#: The toolkit's layers, bottom first: each module imports only the front and the layers before it.
TOOLKIT = (
    "unirider.evaluation",
    "unirider.evaluation.outputs",
    "unirider.evaluation.streams",
    "unirider.evaluation.stats",
    "unirider.evaluation.aggregate",
    "unirider.evaluation.pedalling",
    "unirider.evaluation.policies",
    "unirider.evaluation.rollouts",
    "unirider.evaluation.metrics",
    "unirider.evaluation.tables",
    "unirider.evaluation.compare",
    "unirider.evaluation.agents",
    "unirider.agents",
    "unirider.evaluation.cluster",
    "unirider.evaluation.train_rllib",
    "unirider.evaluation.bodies",
    "unirider.evaluation.figures",
    "unirider.evaluation.datasets",
    "unirider.evaluation.recording",
    "unirider.evaluation.push_curve",
    "unirider.evaluation.ceiling",
    "unirider.evaluation.suite",
    "unirider.evaluation.cli",
    "unirider.evaluation.__main__",
    "unirider.viewer",
    "unirider.viewer.view",
    "unirider.viewer.session",
    "unirider.viewer.live",
)


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """The package's modules that ``name`` imports anywhere in its file (top-level, in a
    function, under ``TYPE_CHECKING``): ``from a import b`` names ``a.b`` if that is a module."""
    is_package = path.name == "__init__.py"
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = name.split(".") if is_package else name.split(".")[:-1]
                parts = parts[: len(parts) - (node.level - 1)]
                base = ".".join(parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            targets = [base, *(f"{base}.{a.name}" for a in node.names)]
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def graph() -> dict[str, set[str]]:
    files = modules()
    known = set(files)
    return {m: imports_of(m, p, known) for m, p in files.items()}


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), and self-loops."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges[v]):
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

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def package_edges(edges: dict[str, set[str]]) -> dict[str, set[str]]:
    """The graph without edges into a package's own ``__init__`` from below it (importing
    ``unirider.evaluation.x`` runs ``unirider/__init__``, which is no dependency of the module)."""
    return {m: {t for t in ts if not m.startswith(t + ".")} for m, ts in edges.items()}


def test_the_parser_sees_local_and_relative_imports(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from pkg.sub import b\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .. import a\n")
    known = {"pkg", "pkg.a", "pkg.sub", "pkg.sub.b"}
    global PACKAGE
    saved, PACKAGE = PACKAGE, pkg
    try:
        assert imports_of("pkg.a", pkg / "a.py", known) == {"pkg.sub", "pkg.sub.b"}
        assert imports_of("pkg.sub.b", pkg / "sub" / "b.py", known) == {"pkg", "pkg.a"}
        assert cycles(package_edges(graph())) == [["pkg.a", "pkg.sub.b"]]
    finally:
        PACKAGE = saved


def test_no_import_cycle():
    found = cycles(package_edges(graph()))
    assert not found, "import cycles (local imports included): " + "; ".join(" <-> ".join(c) for c in found)


def test_every_module_has_a_layer():
    unplaced = sorted(set(modules()) - set(FRONT) - set(TOOLKIT))
    assert not unplaced, (
        f"modules in neither the front nor the toolkit's layers (add them to tests/test_imports.py): {unplaced}"
    )


def test_the_front_imports_nothing_of_the_toolkit():
    bad = [f"{m} -> {t}" for m, ts in graph().items() if m in FRONT for t in sorted(ts) if t not in FRONT]
    assert not bad, "the environment front imports the toolkit: " + ", ".join(bad)


def test_the_toolkit_imports_only_the_layers_below():
    edges = package_edges(graph())
    rank = {m: k for k, m in enumerate(TOOLKIT)}
    bad = [
        f"{m} -> {t}"
        for m, ts in edges.items()
        if m in rank
        for t in sorted(ts)
        if t not in FRONT and not (t in rank and rank[t] < rank[m])
    ]
    assert not bad, "toolkit modules importing their own layer or one above it: " + ", ".join(bad)


def test_the_package_never_names_training():
    """The wheel ships no ``training/`` nor ``tools/``: no module, path or command of them is
    named in the package (messages and docstrings included)."""
    pattern = re.compile(r"\b(training|tools)[./][A-Za-z_]")
    hits = [
        f"{p.relative_to(PACKAGE.parent)}:{k}: {line.strip()}"
        for p in sorted([*PACKAGE.rglob("*.py"), *PACKAGE.rglob("*.pyi")])
        for k, line in enumerate(p.read_text().splitlines(), 1)
        if pattern.search(line)
    ]
    assert not hits, "the package names training/ or tools/:\n" + "\n".join(hits)
