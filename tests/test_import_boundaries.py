"""The import edges between maps/, export/ and toloc_edge/ (lazy ones inside functions included), stated here:
a new edge fails this test until it is added below with its reason (docs/INTERFACES.md, "Import boundaries")."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("maps", "export", "toloc_edge")
BUILD_ONLY = ("torch", "torchvision", "open_clip", "shapely", "osmium", "onnx", "numba", "PIL")

# maps/ may use the runtime's shared contracts: the local frame and raster grid (geo), one-line errors, the
# paper's metrics, the one hint-sentence parser (hints), the description lists (hint_match), the one observer
# model (observer), its likelihood and the one place search with its tie rule (likelihood, likelihood_search,
# place_search), so the generator, the oracle and the runtime cannot disagree on any of them.
MAPS_USES_RUNTIME = {
    "toloc_edge.errors",
    "toloc_edge.geo",
    "toloc_edge.hint_match",
    "toloc_edge.hints",
    "toloc_edge.likelihood",
    "toloc_edge.likelihood_search",
    "toloc_edge.metrics",
    "toloc_edge.observer",
    "toloc_edge.place_search",
}
# The build side writes and checks what the runtime reads, so it may use any runtime module except the CLI.
EXPORT_MAY_NOT_USE = ("toloc_edge.cli", "toloc_edge.commands")
# Only the CLI's build verbs reach the build side, and only lazily (inside the function that needs it).
LAZY_ONLY_FROM = "toloc_edge.commands"


def _module_of(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _exists(module: str) -> bool:
    base = REPO.joinpath(*module.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


class _Imports(ast.NodeVisitor):
    """Every module a file imports: (module, lazy), lazy when the import runs inside a function."""

    def __init__(self) -> None:
        self.found: list[tuple[str, bool]] = []
        self._depth = 0

    def _function(self, node: ast.AST) -> None:
        self._depth += 1
        self.generic_visit(node)
        self._depth -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _function  # noqa: N815

    def visit_Import(self, node: ast.Import) -> None:
        self.found += [(alias.name, self._depth > 0) for alias in node.names]

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        module = node.module or ""
        for alias in node.names:
            sub = f"{module}.{alias.name}"
            self.found.append((sub if _exists(sub) else module, self._depth > 0))

    def visit_Call(self, node: ast.Call) -> None:
        """import_build_module("x", ...) and importlib.import_module("x") name their module in a literal."""
        name = getattr(node.func, "id", None) or getattr(node.func, "attr", None)
        if name in ("import_build_module", "import_module") and node.args and isinstance(node.args[0], ast.Constant):
            self.found.append((str(node.args[0].value), True))
        self.generic_visit(node)


def _edges() -> list[tuple[str, str, bool]]:
    """(importing module, imported module, lazy) for every import in the three packages."""
    out = []
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            visitor = _Imports()
            visitor.visit(ast.parse(path.read_text(encoding="utf-8")))
            out += [(_module_of(path), target, lazy) for target, lazy in visitor.found]
    return out


def _top(module: str) -> str:
    return module.split(".")[0]


def _under(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def _lazy_in_cli(source: str, lazy: bool) -> bool:
    return lazy and _under(source, LAZY_ONLY_FROM)


def _violations() -> list[str]:
    bad = []
    for source, target, lazy in _edges():
        side, other = _top(source), _top(target)
        if side == "maps" and other == "toloc_edge" and target not in MAPS_USES_RUNTIME:
            bad.append(f"{source} -> {target}: maps/ may use only {sorted(MAPS_USES_RUNTIME)}")
        elif side == "maps" and other == "export":
            bad.append(f"{source} -> {target}: maps/ never uses the build side")
        elif side == "export" and any(_under(target, p) for p in EXPORT_MAY_NOT_USE):
            bad.append(f"{source} -> {target}: export/ may not use the CLI")
        elif side == "toloc_edge" and (other in ("maps", "export", *BUILD_ONLY)) and not _lazy_in_cli(source, lazy):
            bad.append(f"{source} -> {target}: the runtime reaches the build side only lazily in commands/")
    return bad


def test_the_import_scan_sees_lazy_and_helper_imports() -> None:
    edges = {(s, t, lazy) for s, t, lazy in _edges()}
    assert ("toloc_edge.commands.runtime_cmd", "export.evaluate_bundle", True) in edges
    assert any(s.startswith("maps.") and t == "toloc_edge.geo" and not lazy for s, t, lazy in edges)


def test_no_import_crosses_a_boundary_not_stated_here() -> None:
    assert _violations() == []


# `toloc-edge bundle build` and `bundle calibrate` build and fit bundles with the shipped model package, no torch:
# these modules and everything they reach, lazily or not, never import torch (README: the [maps] extra suffices).
TORCH_FREE_BUILD = (
    "toloc_edge.commands.bundle_build_cmd",
    "toloc_edge.commands.calibrate_cmd",
    "export.bundle_build",
    "export.bundle_plan",
    "export.bundle_bands",
    "export.package_reader",
    "export.calibrate",
)
TORCH = ("torch", "torchvision", "open_clip")


def _reached_from(roots: tuple[str, ...]) -> dict[str, str]:
    """Every module the roots reach through the three packages' imports (lazy ones included): module -> importer."""
    graph: dict[str, set[str]] = {}
    for source, target, _ in _edges():
        graph.setdefault(source, set()).add(target)
    reached = dict.fromkeys(roots, "(root)")
    todo = list(roots)
    while todo:
        module = todo.pop()
        parents = [".".join(module.split(".")[:i]) for i in range(1, module.count(".") + 1)]
        for target in [*graph.get(module, ()), *parents]:
            if target not in reached:
                reached[target] = module
                todo.append(target)
    return reached


def test_the_torch_free_build_modules_reach_no_torch_even_lazily() -> None:
    reached = _reached_from(TORCH_FREE_BUILD)
    assert "export.bundle_build" in reached and "maps.osm_reader" in reached  # the walk follows the build's imports
    assert {m: by for m, by in reached.items() if _top(m) in TORCH} == {}


def test_the_reach_walk_sees_torch_where_the_trainer_imports_it() -> None:
    assert any(_top(m) == "torch" for m in _reached_from(("toloc_edge.commands.train_cmd",)))


_BLOCK_TORCH = f"""
import importlib, importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {TORCH!r}:
            raise ModuleNotFoundError(f"blocked for this test: {{name}}")
        return None
sys.meta_path.insert(0, Block())
for module in {TORCH_FREE_BUILD!r}:
    importlib.import_module(module)
print(sorted(m for m in sys.modules if m.split(".")[0] in {TORCH!r}))
"""


def test_the_torch_free_build_modules_import_with_torch_unimportable() -> None:
    done = subprocess.run(
        [sys.executable, "-c", _BLOCK_TORCH], capture_output=True, text=True, cwd=REPO, check=False, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
