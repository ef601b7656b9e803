"""The package's layering, checked on the source (``ast``, nothing is imported).

Every module under ``src/ecaaf`` is parsed and each of its imports of ``ecaaf`` (module level,
inside functions, under ``if TYPE_CHECKING:``) is checked against three rules:

(a) **No private name crosses a module boundary**: ``from ecaaf.x import _y`` where ``ecaaf.x``
    is another module fails (a private name shared by two modules is not an interface: merge
    the modules or give the name a public one). A private *module* (``_kernels.py``) may be
    imported only from inside its own sub-package. Dunder names (``__version__``) are not private.
(b) **Imports run down the stages, never up.** A module may import from its own stage and from
    the stages listed before it in :data:`STAGES`. The order is the import order the code needs,
    close to the data flow of one mission step (``src/ecaaf/__init__.py``); where the two differ
    the import order is the one below (``vision`` reads the ``mapping`` types it fills; ``plots``
    draws ``sim`` traces and ``experiments`` writes figures). Type-only imports count too: a
    type from a later stage is a dependency on it. The root package ``ecaaf`` (the front door)
    sits above every stage; below it only ``__version__`` may be imported from it.
(c) **No import cycle between modules**: imports that run (module level and inside functions;
    not the ``TYPE_CHECKING`` ones, which never execute) form no cycle.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
ROOT = "ecaaf"

#: The stages in import order: a module may import from its own stage and the stages before it.
#: ``errors`` and ``io`` are leaves every stage may use; ``config`` (the Scenario) uses them.
STAGES: tuple[tuple[str, ...], ...] = (
    ("errors", "io", "logs"),
    ("config",),
    ("world",),
    ("comm",),
    ("geometry",),
    ("mapping",),
    ("vision",),
    ("offload",),
    ("planning",),
    ("sim",),
    ("plots",),
    ("experiments",),
    ("env",),
    ("cli",),
)


@dataclass(frozen=True)
class Import:
    importer: str  # the importing module, dotted
    target: str  # the imported module (a submodule when ``from pkg import submodule``)
    name: str | None  # the imported name (``from m import name``), None for ``import m`` / a submodule
    type_only: bool  # under ``if TYPE_CHECKING:``
    line: int

    def where(self) -> str:
        return f"{self.importer}:{self.line}"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES: dict[str, Path] = {_module_name(p): p for p in sorted((SRC / ROOT).rglob("*.py"))}
PACKAGES = {m for m, p in MODULES.items() if p.name == "__init__.py"}


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _absolute(module: str, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".") if module in PACKAGES else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports_of(module: str) -> list[Import]:
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    found: list[Import] = []

    def visit(node: ast.AST, type_only: bool) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.body:
                visit(child, True)
            for child in node.orelse:
                visit(child, type_only)
            return
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == ROOT or alias.name.startswith(ROOT + "."):
                    found.append(Import(module, alias.name, None, type_only, node.lineno))
        elif isinstance(node, ast.ImportFrom):
            source = _absolute(module, node)
            if source == ROOT or source.startswith(ROOT + "."):
                for alias in node.names:
                    sub = f"{source}.{alias.name}"
                    if sub in MODULES:  # ``from ecaaf.sim import flight``: the submodule
                        found.append(Import(module, sub, None, type_only, node.lineno))
                    else:
                        found.append(Import(module, source, alias.name, type_only, node.lineno))
        for child in ast.iter_child_nodes(node):
            visit(child, type_only)

    visit(tree, False)
    return found


IMPORTS: list[Import] = [imp for m in MODULES for imp in _imports_of(m)]


def _stage(module: str) -> int | None:
    """Index in :data:`STAGES`; None for the root package (above every stage)."""
    parts = module.split(".")
    if len(parts) == 1 or parts[1] == "__main__":
        return None
    for i, stage in enumerate(STAGES):
        if parts[1] in stage:
            return i
    raise AssertionError(f"{module}: top-level part {parts[1]!r} has no stage in STAGES; add it")


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_name_imports() -> set[tuple[str, str, str]]:
    return {
        (imp.importer, imp.target, imp.name)
        for imp in IMPORTS
        if imp.name is not None and _private(imp.name) and imp.target != imp.importer
    }


def test_the_source_tree_is_found() -> None:
    assert {"ecaaf", "ecaaf.sim.mission", "ecaaf.experiments.case_study", "ecaaf.cli"} <= set(MODULES)
    assert len(IMPORTS) > 200


def test_every_top_level_part_has_a_stage() -> None:
    for module in MODULES:
        _stage(module)


def test_no_private_name_imported_from_another_module() -> None:
    new = sorted(_private_name_imports())
    assert not new, "private names imported across modules (give them public names):\n" + "\n".join(
        f"  from {src} import {name}   (in {imp})" for imp, src, name in new
    )


def test_private_modules_only_from_their_own_package() -> None:
    bad = []
    for imp in IMPORTS:
        parts = imp.target.split(".")
        for depth, part in enumerate(parts):
            if _private(part):
                package = ".".join(parts[:depth])
                if not (imp.importer == package or imp.importer.startswith(package + ".")):
                    bad.append(f"  {imp.where()} imports the private module {imp.target}")
                break
    assert not bad, "private modules used outside their sub-package:\n" + "\n".join(bad)


def test_imports_run_down_the_stages() -> None:
    bad = []
    for imp in IMPORTS:
        src, dst = _stage(imp.importer), _stage(imp.target)
        if dst is None:  # the root package: the front door above every stage
            if src is not None and imp.name != "__version__":
                bad.append(f"  {imp.where()} imports {imp.name or imp.target} from the root package")
        elif src is not None and dst > src:
            bad.append(
                f"  {imp.where()} ({STAGES[src][0]}) imports {imp.target} ({STAGES[dst][0]}),"
                f" a later stage{' (type only)' if imp.type_only else ''}"
            )
    assert not bad, "imports from a later stage into an earlier one:\n" + "\n".join(bad)


def _strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components (iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    out.append(sorted(component))
    return out


def test_strongly_connected_finds_a_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert sorted(_strongly_connected(graph)) == [["a", "b", "c"], ["d"]]


def test_no_import_cycles() -> None:
    graph: dict[str, set[str]] = defaultdict(set)
    for module in MODULES:
        graph[module]
    for imp in IMPORTS:
        if not imp.type_only and imp.target != imp.importer and imp.target in MODULES:
            graph[imp.importer].add(imp.target)
    cycles = [c for c in _strongly_connected(graph) if len(c) > 1]
    assert not cycles, "import cycles between modules:\n" + "\n".join("  " + " <-> ".join(c) for c in cycles)
