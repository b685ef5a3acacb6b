"""The dependency direction of docs/architecture.md, checked on the source: no import circles, and each
package imports only from the layers before it (lazy imports inside functions included)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import artimo

PACKAGE_DIR = Path(artimo.__file__).resolve().parent

#: Layers in dependency order; a module may import from its own layer and the layers before it.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("artimo", "artimo._lazy", "artimo.errors", "artimo.atomic", "artimo.config", "artimo.signals"),
    ("artimo.motion",),
    ("artimo.control",),
    ("artimo.robots",),
    ("artimo.policy.data",),
    ("artimo.policy.models",),
    ("artimo.policy.training",),
    ("artimo.policy.runtime",),
    ("artimo.policy.evaluation",),
    ("artimo.policy",),
    ("artimo.retarget",),
    ("artimo.sim.constants",),
    ("artimo.sim.humanoid",),
    ("artimo.sim.tracking",),
    ("artimo.sim.recording",),
    ("artimo.sim.op3",),
    ("artimo.sim.live",),
    ("artimo.sim",),
    ("artimo.hw_bridge",),
    ("artimo.cli",),
)


def module_names() -> dict[str, Path]:
    """Every module of the package: dotted name -> file."""
    out = {}
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        parts = path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The artimo modules that ``name`` imports, anywhere in its file (``from a import b``: ``a.b`` if a module)."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else [])
                )
            for a in node.names:
                found.add(f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base)
    return {m for m in found if m in modules and m != name}


def layer_of(name: str) -> int:
    """Index of the most specific layer that holds ``name``."""
    best, best_len = -1, -1
    for i, layer in enumerate(LAYERS):
        for prefix in layer:
            if (name == prefix or name.startswith(prefix + ".")) and len(prefix) > best_len:
                best, best_len = i, len(prefix)
    return best


def test_every_module_has_a_layer() -> None:
    missing = [m for m in module_names() if m != "artimo" and layer_of(m) <= 0 and m not in LAYERS[0]]
    assert not missing, f"modules outside every layer of LAYERS: {missing}"


def test_imports_follow_the_layers() -> None:
    modules = module_names()
    wrong = []
    for name, path in modules.items():
        if name.endswith("__main__"):
            continue
        for dep in imports_of(name, path, modules):
            if layer_of(dep) > layer_of(name):
                wrong.append(f"{name} imports {dep}")
    assert not wrong, "imports against the layers of docs/architecture.md:\n" + "\n".join(sorted(wrong))


def test_no_import_circles() -> None:
    modules = module_names()
    graph = {name: imports_of(name, path, modules) for name, path in modules.items()}
    # Package __init__ files that re-export lazily import nothing; a package is not a dependency of
    # its own submodules merely by being their parent.
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(graph[node]):
            if state.get(dep) == 1:
                cycles.append(stack[stack.index(dep):] + [dep])
            elif dep not in state:
                visit(dep)
        stack.pop()
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name)
    assert not cycles, "import circles:\n" + "\n".join(" -> ".join(c) for c in cycles)


@pytest.mark.parametrize("module", ["artimo.control", "artimo.control.command", "artimo.control.script"])
def test_controls_import_without_torch(module: str) -> None:
    import subprocess
    import sys

    code = f"import sys, {module}; print(sorted(m for m in ('torch', 'mujoco', 'casadi') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", f"import {module} loaded {out.strip()}"
