"""The package's imports run one way (README, "Layers"): a test that fails on an import upward, on a
cycle between modules, on another module's private name, or on a function-level import that does not
say why it is lazy.

    cli -> workflows -> batch | viz -> sim -> control -> model -> config | io -> errors | names | paths

A package may import modules of its own package and of every package below it, never one beside it
(config and io, batch and viz know nothing of each other).
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "fingerexo_cli"
RANK = {"errors": 0, "names": 0, "paths": 0, "config": 1, "io": 1, "model": 2, "control": 3, "sim": 4,
        "batch": 5, "viz": 5, "workflows": 6, "cli": 7, "": 8}
LAZY_OK_FILES = {"cli.py"}      # the CLI imports each command's library on demand, to start fast


def module_name(path: Path) -> str:
    parts = ("fingerexo_cli",) + path.relative_to(PACKAGE).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def imports_of(path: Path):
    """(line, imported module, names, lazy, source line) for every import of a fingerexo_cli module."""
    tree = ast.parse(path.read_text())
    lines = path.read_text().splitlines()
    found = []

    def visit(node, in_function: bool):
        for child in ast.iter_child_nodes(node):
            nested = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.ImportFrom) and child.module:
                found.append((child.lineno, child.module, [a.name for a in child.names], in_function,
                              lines[child.lineno - 1]))
            elif isinstance(child, ast.Import):
                for alias in child.names:
                    found.append((child.lineno, alias.name, [], in_function, lines[child.lineno - 1]))
            visit(child, nested)

    visit(tree, False)
    return found


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def package_edges():
    """module -> set of fingerexo_cli modules it imports (``from pkg import mod`` counts as pkg.mod)."""
    edges = defaultdict(set)
    for module, path in MODULES.items():
        for _, target, names, _, _ in imports_of(path):
            if not target.startswith("fingerexo_cli"):
                continue
            for name in names or [None]:
                full = f"{target}.{name}" if name and f"{target}.{name}" in MODULES else target
                edges[module].add(full)
    return edges


def test_every_module_is_in_a_known_layer():
    unknown = sorted({layer(m) for m in MODULES} - set(RANK))
    assert not unknown, f"packages without a layer in RANK: {unknown}"


def test_imports_run_downward_only():
    wrong = []
    for module, targets in package_edges().items():
        for target in targets:
            a, b = layer(module), layer(target)
            if a != b and not RANK[b] < RANK[a]:
                wrong.append(f"{module} -> {target} ({a} may not import {b})")
    assert not wrong, "\n".join(sorted(wrong))


def test_no_import_cycles_between_modules():
    edges = package_edges()
    state: dict[str, int] = {}
    cycles = []

    def walk(node, stack):
        state[node] = 1
        for nxt in sorted(edges.get(node, ())):
            if nxt == node or nxt not in MODULES:
                continue
            if state.get(nxt) == 1:
                cycles.append(" -> ".join(stack[stack.index(nxt):] + [nxt]))
            elif nxt not in state:
                walk(nxt, stack + [nxt])
        state[node] = 2

    for module in sorted(MODULES):
        if module not in state:
            walk(module, [module])
    assert not cycles, "\n".join(cycles)


def test_no_module_imports_another_modules_private_names():
    wrong = []
    for module, path in MODULES.items():
        for line, target, names, _, _ in imports_of(path):
            if target.startswith("fingerexo_cli") and target != module:
                wrong += [f"{path.name}:{line} imports {target}.{n}" for n in names if n.startswith("_")]
        tree = ast.parse(path.read_text())
        aliases = {a.asname or a.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                   and (node.module or "").startswith("fingerexo_cli") for a in node.names}
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and node.attr.startswith("_") and not node.attr.startswith("__")):
                wrong.append(f"{path.name}:{node.lineno} uses {node.value.id}.{node.attr}")
    assert not wrong, "\n".join(wrong)


def test_function_level_imports_only_where_a_comment_says_why():
    """Outside cli.py an import inside a function must name its reason on the line (``lazy: ...``):
    only heavy optional packages (opensim, distributed) qualify."""
    wrong = []
    for module, path in MODULES.items():
        if path.name in LAZY_OK_FILES and path.parent == PACKAGE:
            continue
        for line, target, _, lazy, text in imports_of(path):
            if lazy and "lazy:" not in text:
                wrong.append(f"{path.relative_to(PACKAGE)}:{line}: {text.strip()}")
    assert not wrong, "\n".join(wrong)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_every_module_has_a_docstring(module):
    tree = ast.parse(MODULES[module].read_text())
    if MODULES[module].name == "__init__.py" and not tree.body:
        pytest.skip("empty package marker")
    assert ast.get_docstring(tree), f"{module} has no module docstring"


def test_what_crosses_from_the_workflows_into_the_model_layer_is_typed_there():
    """The effects read the discrepancy workflow's screening context: every ``ctx`` parameter of the model
    layer is typed with the Protocol the model layer owns (``ScreenInputs``), and the workflow's
    ``ScreenContext`` satisfies it (an untyped upward seam, which the import rules cannot see, is a failure)."""
    untyped = []
    for path in sorted((PACKAGE / "model").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for arg in node.args.args + node.args.kwonlyargs:
                    if arg.arg == "ctx" and not (isinstance(arg.annotation, ast.Name)
                                                 and arg.annotation.id == "ScreenInputs"):
                        untyped.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name}")
    assert not untyped, untyped
    import numpy as np

    from fingerexo_cli.model.effects import ScreenInputs
    from fingerexo_cli.workflows.diagnose.matrix import rig_model
    from fingerexo_cli.workflows.diagnose.screen import ScreenContext

    model = rig_model()
    ctx = ScreenContext(model, [], np.zeros((1, model.nq)), np.zeros((1, model.nv)), np.zeros((1, model.nv)),
                        np.zeros((1, 0)), {})
    assert isinstance(ctx, ScreenInputs)


MAX_MODULE_LINES = 600
LONG_OK = {"fingerexo_cli/cli.py"}      # the thin CLI: one short function per command, each over the library


@pytest.mark.parametrize("module", sorted(MODULES))
def test_every_library_module_stays_small(module):
    """Small modules that each own one thing: none of the library over MAX_MODULE_LINES lines (the
    discrepancy workflow's stages included; the CLI's command table is the one exception)."""
    path = MODULES[module]
    if str(path.relative_to(PACKAGE.parent)) in LONG_OK:
        pytest.skip("the CLI's command table")
    n = len(path.read_text().splitlines())
    assert n <= MAX_MODULE_LINES, f"{path.relative_to(PACKAGE.parent)}: {n} lines"
