"""Imports run one way: derive → generated → runtime → logs → verify → experiment → plan → bench → cli.

Read with ``ast`` from the sources (nothing is imported), over every module outside
generated/ and tests/, plus generated/'s own imports. A module may import its own layer and
the layers ``ALLOWED`` lists for it; a third-party package only if ``THIRD_PARTY`` lists it
(the runtime is NumPy alone, with tomllib's backport on Python 3.10). No import cycle
between modules, counting the imports inside functions (a lazy import that closes a cycle
is a cycle).
"""

import ast
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

LAYERS = ("derive", "templates", "generated", "runtime", "logs", "verify", "experiment", "plan", "bench", "cli")

ALLOWED = {
    "derive": {"derive", "templates"},
    "templates": set(),
    "generated": {"generated"},
    "runtime": {"runtime", "generated"},
    "logs": {"logs", "runtime", "generated"},
    "verify": {"verify", "logs", "runtime", "generated", "derive"},
    "experiment": {"experiment", "verify", "logs", "runtime", "generated"},
    "plan": {"plan", "experiment", "logs", "runtime", "generated"},
    "bench": {"bench", "plan", "experiment", "verify", "logs", "runtime", "generated", "derive"},
    "cli": {"cli", "bench", "plan", "experiment", "verify", "logs", "runtime", "generated", "derive"},
}
"""Which layers each layer may import (derive and the layers above it never run backwards)."""

THIRD_PARTY = {
    "derive": {"sympy", "mpmath", "jinja2", "numpy", "casadi"},
    "templates": set(),
    "generated": {"numpy"},
    "runtime": {"numpy", "tomli"},  # tomli: tomllib on Python 3.10 (LocalizerConfig.from_toml)
    "logs": {"numpy", "tomli", "rosbags"},
    "verify": {"numpy", "casadi", "sympy"},
    "experiment": {"numpy", "matplotlib", "tomli"},
    "plan": {"numpy", "matplotlib", "tomli", "distributed", "dask"},
    "bench": {"numpy", "casadi", "symforce", "filterpy", "symengine", "sympy", "gtsam"},
    "cli": set(),
}


def _modules():
    """{dotted name: path} of every module of the layers."""
    found = {}
    for layer in LAYERS:
        for path in sorted((REPO / layer).rglob("*.py")):
            parts = path.relative_to(REPO).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join(("anglestate",) + parts)] = path
    return found


MODULES = _modules()


def _imports(name, path):
    """[(line, absolute target, module-level?)] of a module's imports."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    top_level = {id(node) for node in tree.body}
    targets = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets += [(node.lineno, alias.name, id(node) in top_level) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            if node.level and not node.module:  # from . import a, b: each is a module
                targets += [(node.lineno, f"{module}.{a.name}", id(node) in top_level) for a in node.names]
            else:
                targets.append((node.lineno, module, id(node) in top_level))
    return targets


def _layer(dotted):
    parts = dotted.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "anglestate" else None


def violations(modules=MODULES):
    """Lines 'module:line imports target (layer rule)' for every import against the order."""
    found = []
    stdlib = set(sys.stdlib_module_names)
    for name, path in modules.items():
        source = _layer(name)
        for line, target, _ in _imports(name, path):
            root = target.split(".")[0]
            if root == "anglestate":
                layer = _layer(target)
                if layer is not None and layer not in ALLOWED[source]:
                    found.append(f"{name}:{line} imports {target} ({source} may not import {layer})")
            elif root not in stdlib and root not in THIRD_PARTY[source]:
                found.append(f"{name}:{line} imports {target} (third-party {root!r} is not allowed in {source})")
    return found


def cycles(modules=MODULES, lazy=False):
    """Module-level import cycles (with ``lazy``, counting imports inside functions too),
    each as a list of module names."""
    graph = {}
    for name, path in modules.items():
        edges = set()
        for _, target, top in _imports(name, path):
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if (top or lazy) and target and target != name:
                edges.add(target)
        graph[name] = edges
    found, state = [], {}

    def visit(node, stack):
        state[node] = "open"
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                found.append(stack[stack.index(nxt) :] + [nxt])
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    return found


def test_every_import_follows_the_layer_order():
    assert len(MODULES) > 40
    assert violations() == []


def test_there_is_no_import_cycle():
    assert cycles() == []


def test_there_is_no_cycle_counting_imports_inside_functions():
    assert cycles(lazy=True) == []


def test_a_lazy_cycle_is_found_when_counted(tmp_path):
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("from . import b\n")
    b.write_text("def f():\n    from . import a\n")
    modules = {"anglestate.verify.a": a, "anglestate.verify.b": b}
    assert cycles(modules) == [] and len(cycles(modules, lazy=True)) == 1


@pytest.mark.parametrize(
    "layer, line, expected",
    [
        ("runtime", "from ..verify import checks", "runtime may not import verify"),
        ("runtime", "import sympy", "third-party 'sympy' is not allowed in runtime"),
        ("derive", "from ..generated.py import triangulation", "derive may not import generated"),
        ("generated", "from ..runtime import triangulation", "generated may not import runtime"),
        ("runtime", "import distributed", "third-party 'distributed' is not allowed in runtime"),
        ("experiment", "from ..plan import search", "experiment may not import plan"),
    ],
)
def test_a_backward_import_is_found(tmp_path, layer, line, expected):
    module = tmp_path / "probe.py"
    module.write_text(line + "\n")
    found = violations({f"anglestate.{layer}.probe": module})
    assert len(found) == 1 and expected in found[0], found


def test_a_cycle_is_found(tmp_path):
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("from . import b\n")
    b.write_text("from . import a\n")
    assert cycles({"anglestate.bench.a": a, "anglestate.bench.b": b}) == [
        ["anglestate.bench.a", "anglestate.bench.b", "anglestate.bench.a"]
    ]
