"""The package's import graph (issue 15): subpackages are layers, a module imports only from
its own layer or lower ones, and no modules import each other in a circle. Every import
counts, also those inside functions (a lazy import is still a dependency)."""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "mjxgait"
LAYERS = ["core", "body", "spinal", "analysis", "search", "scenario", "output", "benchmarks", "cli"]
TOP = len(LAYERS)            # the package's own top-level modules (__init__ and the CLI shims)


def module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """Absolute names of the mjxgait modules ``path`` imports (``from a.b import c`` counts
    ``a.b.c`` when that is a module, else ``a.b``)."""
    return imports_in(path.read_text(), module_name(path), path.name == "__init__.py", str(path))


def imports_in(source: str, module: str, is_pkg: bool = False, filename: str = "<src>") -> set[str]:
    """:func:`imports_of` on the text ``source`` of module ``module``."""
    tree = ast.parse(source, filename=filename)
    here = module.split(".")
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] == "mjxgait")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here if is_pkg else here[:-1]
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "mjxgait":
                continue
            for a in node.names:
                sub = f"{mod}.{a.name}"
                out.add(sub if sub in MODULES else mod)
    return out


FILES = sorted(PKG.rglob("*.py"))
MODULES = {module_name(f): f for f in FILES}
GRAPH = {m: imports_of(f) - {m} for m, f in MODULES.items()}


def layer(mod: str) -> int:
    parts = mod.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS else TOP


def test_every_module_is_in_a_layer():
    loose = [m for m, f in MODULES.items() if layer(m) == TOP and f.parent != PKG]
    assert not loose, f"modules outside the layers: {loose}"
    top = sorted(m for m in MODULES if layer(m) == TOP)
    assert top == ["mjxgait", "mjxgait.bench", "mjxgait.export", "mjxgait.portfolio", "mjxgait.sensitivity",
                   "mjxgait.simulate", "mjxgait.sweep", "mjxgait.thesis"], top     # the entry points


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_no_upward_imports(mod):
    up = sorted(i for i in GRAPH[mod] if i in MODULES and layer(i) > layer(mod) and layer(mod) < TOP)
    assert not up, f"{mod} (layer {LAYERS[layer(mod)]}) imports higher layers: {up}"


def test_no_relative_imports():
    rel = [module_name(f) for f in FILES
           if any(isinstance(n, ast.ImportFrom) and n.level for n in ast.walk(ast.parse(f.read_text())))]
    assert not rel, f"relative imports (use absolute mjxgait.<layer>.<module>): {rel}"


def test_no_import_circles():
    graph = {m: {i for i in deps if i in MODULES} for m, deps in GRAPH.items()}
    # a package imports its submodules only through importlib (mjxgait/__init__.py), so the
    # edges between a package and its own modules are not circles
    state, stack, circles = {}, [], []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                circles.append(stack[stack.index(n):] + [n])
            elif n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not circles, f"import circles: {circles}"


def test_the_graph_is_read():
    """The reader itself: known edges are found (a reader that finds nothing passes nothing)."""
    src = ("import numpy\nimport mjxgait.core.types\nfrom mjxgait.core import params\n"
           "from mjxgait.core.errors import ConfigError\nfrom . import batching\n"
           "from ..body import model as mdl\ndef f():\n    from mjxgait.spinal import registry\n")
    assert imports_in(src, "mjxgait.core.x") == {
        "mjxgait.core.types", "mjxgait.core.params", "mjxgait.core.errors", "mjxgait.core.batching",
        "mjxgait.body.model", "mjxgait.spinal.registry"}
    assert imports_in("from . import types\n", "mjxgait.core", is_pkg=True) == {"mjxgait.core.types"}
    assert "mjxgait.core.params" in GRAPH["mjxgait.spinal.cpg"]
    assert layer("mjxgait.core.params") < layer("mjxgait.spinal.cpg") < layer("mjxgait.cli.sweep")
