"""The import graph of ``src/aegis``: layers point down, no cycle, no hidden imports.

A module may import its own package and the packages of lower layers, never a higher one;
the module graph has no cycle; an ``aegis`` import inside a function is allowed only to defer
an optional extra, with a comment on that line or the one above naming it ("optional extra").
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "aegis"

#: bottom to top; a package may import the packages ranked below it
LAYERS: tuple[tuple[str, ...], ...] = (
    ("aegis", "extras"),  # the package root (version) and the optional-extra helpers
    ("envs",),  # SUMO, scenarios, towns, rendering, frames
    ("attention",),  # human attention, the token grid
    ("models",),
    ("losses",),
    ("config_keys", "replay"),  # what each config key means; the frame-stack replay buffer
    ("config",),  # the config's defaults, loading, validation and reference
    ("build",),  # config → envs, actors, critics, losses, buffers
    ("eval",),
    ("trainers",),
    ("reproduce",),
)
RANK = {pkg: i for i, layer in enumerate(LAYERS) for pkg in layer}


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _unit(module: str) -> str:
    """The layer unit of a module: its top-level package or module under ``aegis``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "aegis"


def _imports(path: Path, root: Path) -> list[tuple[str, int, bool]]:
    """``(imported aegis module, line, inside a function)`` for every import in ``path``."""
    module = _module_name(path, root)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out: list[tuple[str, int, bool]] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            names: list[str] = []
            if isinstance(child, ast.Import):
                names = [a.name for a in child.names]
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - child.level + 1]
                    head = ".".join([*base, *([child.module] if child.module else [])])
                else:
                    head = child.module or ""
                # each name may be a submodule: ``from aegis.envs import camera``
                names = [f"{head}.{a.name}" for a in child.names]
            out.extend((n, child.lineno, in_function) for n in names if n.split(".")[0] == "aegis")
            nested = isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            visit(child, in_function or nested)

    visit(ast.parse(path.read_text()), False)
    return out


def _graph(root: Path) -> dict[str, list[tuple[str, int, bool]]]:
    return {_module_name(f, root): _imports(f, root) for f in sorted(root.rglob("*.py"))}


def _upward(graph) -> list[str]:
    return [
        f"{m}:{line} imports {target}"
        for m, imports in graph.items()
        for target, line, _ in imports
        if _unit(target) != _unit(m) and RANK[_unit(target)] >= RANK[_unit(m)]
    ]


def _cycle(graph) -> list[str] | None:
    """One import cycle of the module graph, or None."""

    def resolve(target: str) -> str | None:  # the longest module the name starts with
        while target and target not in graph:
            target = target.rpartition(".")[0]
        return target or None

    edges = {
        m: sorted({t for t in (resolve(x) for x, _, _ in imports) if t and t != m})
        for m, imports in graph.items()
    }
    done: set[str] = set()

    def walk(stack: list[str]) -> list[str] | None:
        for t in edges[stack[-1]]:
            if t in stack:
                return [*stack[stack.index(t) :], t]
            if t not in done and (cycle := walk([*stack, t])):
                return cycle
        done.add(stack[-1])
        return None

    for m in edges:
        if m not in done and (cycle := walk([m])):
            return cycle
    return None


def _hidden(root: Path) -> list[str]:
    out = []
    for f in sorted(root.rglob("*.py")):
        lines = f.read_text().splitlines()
        for target, line, in_function in _imports(f, root):
            here = " ".join(lines[max(line - 2, 0) : line]).lower()
            if in_function and "optional extra" not in here:
                out.append(f"{f.relative_to(root.parent)}:{line} imports {target}")
    return out


def test_every_package_has_a_layer():
    units = {_unit(m) for m in _graph(SRC)}
    assert units <= set(RANK), f"packages without a layer: {sorted(units - set(RANK))}"


def test_imports_only_point_down_the_layers():
    bad = _upward(_graph(SRC))
    assert not bad, "\n".join(bad)


def test_the_module_graph_has_no_cycle():
    cycle = _cycle(_graph(SRC))
    assert cycle is None, "import cycle: " + " → ".join(cycle or [])


def test_function_local_imports_only_defer_an_optional_extra():
    bad = _hidden(SRC)
    assert not bad, "\n".join(bad)


def test_the_checks_find_what_they_look_for(tmp_path):
    """On a synthetic package: an upward import, a cycle and a hidden import are all found;
    a deferred optional extra with its comment is not."""
    root = tmp_path / "aegis"
    (root / "envs").mkdir(parents=True)
    (root / "__init__.py").write_text("")
    (root / "envs" / "__init__.py").write_text("")
    (root / "envs" / "a.py").write_text("from aegis.envs import b\n")
    (root / "envs" / "b.py").write_text(
        "from aegis.envs import a\n\n\ndef f():\n    from aegis.trainers import td3\n"
    )
    (root / "envs" / "c.py").write_text(
        "def g():\n    # optional extra: repro (matplotlib)\n    from aegis.extras import x\n"
    )
    graph = _graph(root)
    assert _upward(graph) == ["aegis.envs.b:5 imports aegis.trainers.td3"]
    assert _cycle(graph) in (
        ["aegis.envs.a", "aegis.envs.b", "aegis.envs.a"],
        ["aegis.envs.b", "aegis.envs.a", "aegis.envs.b"],
    )
    assert _hidden(root) == ["aegis/envs/b.py:5 imports aegis.trainers.td3"]
