"""The layers of granplug (docs/architecture.md), checked on the source: every import points
down, and the modules' import graph has no cycle.

Every ``import`` and ``from ... import`` of every module under ``granplug/`` counts, including
those inside functions and under ``if TYPE_CHECKING:``: a deferred import still ties two
modules together. ``from package import name`` is an import of the submodule ``package.name``
when there is one, else of ``package``.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Bottom to top. A module belongs to the first layer one of whose prefixes it equals or starts
# with (followed by a dot); it may import its own layer and the layers before it.
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    (
        "utilities",
        (
            "granplug.errors",
            "granplug.options",
            "granplug.atomic",
            "granplug.registry",
            "granplug._version",
        ),
    ),
    ("ode", ("granplug.ode",)),
    ("physics", ("granplug.physics",)),
    ("app", ("granplug.app",)),
    # granplug/__init__.py: the public names; granplug/__main__.py: python -m granplug
    ("api", ("granplug", "granplug.__main__")),
]


def module_names(package: Path) -> dict[str, Path]:
    """Dotted name -> file of every module under ``package`` (a folder with __init__.py)."""
    out = {}
    for path in sorted(package.rglob("*.py")):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def imports(name: str, path: Path) -> list[tuple[str, str | None, int, str]]:
    """``(module, imported name or None, line, where)`` for every import in the module
    ``name`` at ``path`` (relative imports made absolute); ``where`` is "top", "function" or
    "TYPE_CHECKING"."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found: list[tuple[str, str | None, int, str]] = []

    def visit(node: ast.AST, where: str) -> None:
        for child in ast.iter_child_nodes(node):
            here = where
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
                here = "function" if where == "top" else where
            elif isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                here = "TYPE_CHECKING"
            if isinstance(child, ast.Import):
                found.extend((a.name, None, child.lineno, here) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = package[: len(package) - child.level + 1] if child.level else []
                module = ".".join(base + ([child.module] if child.module else []))
                found.extend((module, a.name, child.lineno, here) for a in child.names)
            visit(child, here)

    visit(tree, "top")
    return found


def graph(package: Path) -> dict[str, dict[str, tuple[int, str]]]:
    """module -> {module of the same package it imports: (first line, where)}."""
    modules = module_names(package)
    edges: dict[str, dict[str, tuple[int, str]]] = {m: {} for m in modules}
    for name, path in modules.items():
        for module, imported, line, where in imports(name, path):
            if module.split(".")[0] != package.name:
                continue
            to = f"{module}.{imported}" if f"{module}.{imported}" in modules else module
            while to not in modules:  # import a.b.c of a function c: the module a.b
                to = to.rpartition(".")[0]
            if to != name:
                edges[name].setdefault(to, (line, where))
    return edges


def layer_of(module: str) -> int | None:
    for level, (_, prefixes) in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes if p != "granplug"):
            return level
    return len(LAYERS) - 1 if module == "granplug" else None


def upward_imports(edges, path_of=lambda m: m) -> list[str]:
    """Every import of a module from a layer above its own, as readable lines."""
    bad = []
    for src, targets in sorted(edges.items()):
        for dst, (line, where) in sorted(targets.items()):
            a, b = layer_of(src), layer_of(dst)
            if a is not None and b is not None and b > a:
                bad.append(
                    f"{path_of(src)}:{line}: {src} ({LAYERS[a][0]}) imports {dst} "
                    f"({LAYERS[b][0]}) [{where}]"
                )
    return bad


def cycles(edges) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for v in sorted(edges):
        if v not in index:
            connect(v)
    return groups


@functools.cache
def _edges() -> dict[str, dict[str, tuple[int, str]]]:
    """granplug's import graph, read once when a test first needs it (not at collection,
    which every test worker does)."""
    return graph(ROOT / "granplug")


@functools.cache
def _modules() -> dict[str, Path]:
    return module_names(ROOT / "granplug")


def _where(module: str) -> str:
    return str(_modules()[module].relative_to(ROOT))


def test_every_module_has_a_layer():
    loose = [m for m in _modules() if layer_of(m) is None]
    assert not loose, (
        "modules in no layer (put each in granplug/ode, granplug/physics or granplug/app, or "
        "list it among the utilities in tests/test_layers.py and docs/architecture.md): "
        + ", ".join(loose)
    )


def test_every_import_points_down():
    bad = upward_imports(_edges(), _where)
    assert not bad, "imports of a higher layer (docs/architecture.md):\n" + "\n".join(bad)
    counts = {name: 0 for name, _ in LAYERS}
    for m in _modules():
        counts[LAYERS[layer_of(m)][0]] += 1
    print("layers, bottom to top:", ", ".join(f"{k} ({n} modules)" for k, n in counts.items()))
    print(f"{sum(map(len, _edges().values()))} imports between granplug modules, none upwards")


def test_the_import_graph_has_no_cycle():
    found = cycles(_edges())
    lines = []
    for group in found:
        inside = [
            f"  {_where(a)}:{line}: {a} -> {b} [{where}]"
            for a in group
            for b, (line, where) in sorted(_edges()[a].items())
            if b in group
        ]
        lines.append(f"{len(group)} modules: {', '.join(group)}\n" + "\n".join(inside))
    assert not found, "import cycles:\n" + "\n".join(lines)
    print(f"{len(_modules())} modules, no import cycle")


def test_the_ode_layer_imports_only_itself_and_the_utilities():
    # the rule above for the one layer the rest depends on, spelled out: what it may import
    allowed = {m for m in _modules() if layer_of(m) in (0, 1)}
    bad = [
        f"{_where(src)}:{line}: {src} imports {dst}"
        for src, targets in _edges().items()
        if layer_of(src) == 1
        for dst, (line, _) in targets.items()
        if dst not in allowed
    ]
    assert not bad, "granplug.ode reaches above itself:\n" + "\n".join(bad)


def test_granplug_never_imports_its_plugins():
    # the built-in plugins (granplug_plugins) sit above everything: the plugin manager loads
    # them by name (DEFAULT_PLUGINS), never by an import
    bad = [
        f"{_where(m)}:{line}: imports {target}"
        for m, path in _modules().items()
        for target, _, line, _ in imports(m, path)
        if target.split(".")[0] in ("granplug_plugins", "granplug_square")
    ]
    assert not bad, "granplug imports a plugin package:\n" + "\n".join(bad)


def test_plugins_use_only_public_names():
    # a private name (_x) or module (granplug.physics._kernel_source) of the layers below is
    # no plugin's business: it may change under it
    roots = [
        ROOT / "plugins",
        ROOT / "examples" / "plugins" / "granplug-square" / "granplug_square",
    ]
    bad = []
    for root in roots:
        for path in sorted(root.rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and not node.level and node.module:
                    names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
                elif isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                else:
                    continue
                for name in names:
                    parts = name.split(".")
                    if parts[0] == "granplug" and any(p.startswith("_") for p in parts[1:]):
                        bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: {name}")
    assert not bad, "plugins importing private names of granplug:\n" + "\n".join(bad)
