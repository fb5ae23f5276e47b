"""The package's import graph: no cycle, and no module imports from a layer above its own.

Layers, lowest first (docs/architecture.md, "Package layout"): base helpers -> physics
components -> the bubble -> solve / parameters / fields -> scenes / presets / sweep ->
rheometry -> cli / paper. The `imrax` package root (the lazy facade) is above them all and
imported by none of them. Every import counts, at module level or inside a function (a lazy
import is still a dependency). Read from the source with `ast`, so nothing is imported.
"""

from __future__ import annotations

import ast
import pathlib

SRC = pathlib.Path(__file__).resolve().parents[1] / "src" / "imrax"

LAYERS = [
    (
        "base",
        [
            "imrax._checks",
            "imrax._results",
            "imrax._table1",
            "imrax._extras",
            "imrax._cache",
            "imrax._declared",
            "imrax._progress",
        ],
    ),
    (
        "physics components",
        [
            "imrax._medium",
            "imrax._initial",
            "imrax._components",
            "imrax.forcing",
            "imrax.gas",
            "imrax.gel",
            "imrax.wall",
        ],
    ),
    ("bubble", ["imrax._bubble"]),
    (
        "solve / parameters",
        [
            "imrax._solve",
            "imrax._adjoint",
            "imrax._chord",
            "imrax._rosenbrock",
            "imrax._trajectory",
            "imrax._parameters",
            "imrax.fields",
            "imrax.cache",
        ],
    ),
    ("scenes / presets / sweep", ["imrax.scenes", "imrax.presets", "imrax.sweep"]),
    ("rheometry", ["imrax.rheometry"]),
    ("cli / paper", ["imrax.cli", "imrax.paper", "imrax.__main__"]),
]


def _modules() -> dict[str, pathlib.Path]:
    out = {}
    for path in SRC.rglob("*.py"):
        parts = ("imrax",) + path.relative_to(SRC).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(name: str, path: pathlib.Path, modules) -> set[str]:
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    deps = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            deps.update(a.name for a in node.names if a.name.split(".")[0] == "imrax")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            elif node.module and node.module.split(".")[0] == "imrax":
                target = node.module
            else:
                continue
            submodules = {
                f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in modules
            }
            deps.update(submodules)
            if node.module or len(submodules) < len(node.names):
                deps.add(target)  # `from . import sub` needs only the submodule
    return {d for d in deps if d in modules and d != name}


def _graph():
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _layer(name: str) -> int | None:
    """The layer index of a module (by its longest listed prefix); None for the root."""
    best = None
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if name == p or name.startswith(p + "."):
                if best is None or len(p) > best[1]:
                    best = (i, len(p))
    return None if best is None else best[0]


def test_every_module_has_a_layer():
    unplaced = [m for m in _graph() if m != "imrax" and _layer(m) is None]
    assert not unplaced, f"modules in no layer (add them to LAYERS): {unplaced}"


def test_no_module_imports_the_package_root_or_a_higher_layer():
    upward = []
    for name, deps in _graph().items():
        if name == "imrax":
            continue
        for d in deps:
            if d == "imrax" or _layer(d) > _layer(name):
                upward.append(f"{name} ({LAYERS[_layer(name)][0]}) imports {d}")
    assert not upward, "\n".join(sorted(upward))


def test_the_import_graph_has_no_cycle():
    graph = _graph()
    state, stack, cycles = {}, [], []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for d in sorted(graph[node]):
            if state.get(d) == "open":
                cycles.append(stack[stack.index(d) :] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node)
    assert not cycles, "\n".join(" -> ".join(c) for c in cycles)


def test_the_checker_sees_a_cycle_and_an_upward_import(tmp_path):
    """The checks above can fail: a fake package with presets <-> scenes and a gas that
    imports the bubble is caught by both."""
    pkg = tmp_path / "imrax"
    (pkg / "gas").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "_bubble.py").write_text("")
    (pkg / "gas" / "__init__.py").write_text("from .._bubble import Bubble\n")
    (pkg / "presets.py").write_text("from . import scenes\n")
    (pkg / "scenes.py").write_text("def f():\n    from .presets import preset\n")
    globals_ = globals()
    old = globals_["SRC"]
    globals_["SRC"] = pkg
    try:
        graph = _graph()
        assert "imrax.presets" in graph["imrax.scenes"]
        assert "imrax.scenes" in graph["imrax.presets"]
        assert _layer("imrax._bubble") > _layer("imrax.gas")
        assert "imrax._bubble" in graph["imrax.gas"]
        try:
            test_the_import_graph_has_no_cycle()
        except AssertionError as e:
            assert "imrax.presets -> imrax.scenes -> imrax.presets" in str(e)
        else:
            raise AssertionError("the cycle was not found")
    finally:
        globals_["SRC"] = old
