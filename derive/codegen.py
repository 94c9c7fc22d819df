"""Specs, common-subexpression elimination and template rendering.

A ``Spec`` names one generated function: its ordered inputs (with shapes), its named
outputs (sympy matrices), and a docstring. ``generate_files`` runs CSE on each spec, prints
the result for NumPy and C, and renders the jinja2 templates in ``anglestate.templates``
into a {relative path: text} map. Nothing here knows any model.
"""

import dataclasses
import difflib
from importlib import resources
from pathlib import Path

import jinja2
import sympy as sp

from .printers import CExpressionPrinter, NumpyExpressionPrinter

BANNER_SOURCE = "anglestate.derive (derive/derivation.py)"
REGENERATE = "anglestate generate"


@dataclasses.dataclass(frozen=True)
class Argument:
    """An input or output of a generated function: name, shape, meaning."""

    name: str
    shape: tuple
    doc: str

    @property
    def size(self):
        size = 1
        for n in self.shape:
            size *= n
        return size

    def symbols(self):
        """Flat list of sympy symbols ``name_0 ... name_{size-1}`` (row-major)."""
        if self.shape == ():
            return [sp.Symbol(self.name, real=True)]
        return [sp.Symbol(f"{self.name}_{i}", real=True) for i in range(self.size)]

    @property
    def c_declarator(self):
        return f"{self.name}[{self.size}]"


@dataclasses.dataclass(frozen=True)
class Output:
    argument: Argument
    expressions: tuple  # flat, row-major


@dataclasses.dataclass(frozen=True)
class Spec:
    """One generated function: ``name(inputs...) -> outputs...``.

    ``intermediates`` is an ordered tuple of (symbol, expression) pairs, each expression in
    the inputs and earlier intermediates: the stages a person would write (position, then
    J, then what uses J). They keep CSE fast and the generated code readable.
    """

    name: str
    doc: str
    inputs: tuple
    outputs: tuple
    intermediates: tuple = ()

    def __post_init__(self):
        names = [a.name for a in self.inputs] + [o.argument.name for o in self.outputs]
        if len(set(names)) != len(names):
            raise ValueError(f"spec {self.name}: argument names must be unique, got {names}")


def output(name, shape, doc, matrix):
    """An Output from a sympy Matrix (or scalar) of the given shape."""
    flat = tuple(matrix) if isinstance(matrix, sp.MatrixBase) else (matrix,)
    argument = Argument(name, tuple(shape), doc)
    if len(flat) != argument.size:
        raise ValueError(f"output {name}: {len(flat)} entries for shape {shape}")
    return Output(argument, tuple(flat))


def intermediate_symbols(prefix, matrix):
    """Symbols ``prefix_i`` for the entries of a matrix, and the (symbol, expr) pairs."""
    flat = list(matrix)
    symbols = [sp.Symbol(f"{prefix}_{i}", real=True) for i in range(len(flat))]
    shaped = sp.Matrix(matrix.shape[0], matrix.shape[1], symbols)
    return shaped, tuple(zip(symbols, flat))


@dataclasses.dataclass(frozen=True)
class Module:
    """A generated module: a list of specs rendered by a NumPy and a C template pair."""

    name: str
    doc: str
    specs: tuple
    py_template: str = "py/module.py.jinja"
    c_header_template: str = "c/module.h.jinja"
    c_source_template: str = "c/module.c.jinja"


def _own_ops(expr):
    """Arithmetic operations and calls at the root of expr, as the printers emit them
    (a reciprocal counts as one division, x**n as n − 1 products)."""
    if expr.is_Atom:
        return 0
    if expr.is_Add:
        return len(expr.args) - 1
    if expr.is_Mul:  # a coefficient of −1 is a negation instead of a product: same count
        return len(expr.args) - 1
    if expr.is_Pow:
        exp = expr.exp
        if exp.is_Integer:
            return abs(int(exp)) - 1 + (1 if exp < 0 else 0)
        return 1 if exp == sp.Rational(1, 2) else 2
    return 1  # a function call


def op_count(expressions, definitions=None):
    """Operations to evaluate the expressions as trees (no sharing), symbols in
    ``definitions`` ({symbol: expression}) expanded in place. Memoized on the DAG, so
    linear in its size although the tree may have millions of nodes."""
    definitions = definitions or {}
    memo = {}

    def count(expr):
        if expr in memo:
            return memo[expr]
        if expr in definitions:
            total = count(definitions[expr])
        else:
            total = _own_ops(expr) + sum(count(a) for a in expr.args)
        memo[expr] = total
        return total

    return sum(count(e) for e in expressions)


@dataclasses.dataclass
class PrintedFunction:
    """A spec after CSE, printed for one backend."""

    spec: Spec
    statements: list  # [(name, code)] in evaluation order
    outputs: list  # [(Argument, [code, ...])]
    used_inputs: list  # [(Argument, [(index, symbol name), ...])] symbols that appear
    ops_before: int
    ops_after: int


def _topological(statements):
    """Order (symbol, expr) statements so that each follows what it uses; stable."""
    defined = {sym for sym, _ in statements}
    pending = [(sym, expr, expr.free_symbols & defined) for sym, expr in statements]
    done, ordered = set(), []
    while pending:
        for k, (sym, expr, needs) in enumerate(pending):
            if needs <= done:
                ordered.append((sym, expr))
                done.add(sym)
                del pending[k]
                break
        else:
            raise ValueError(f"cyclic intermediates: {[str(s) for s, _, _ in pending]}")
    return ordered


def _live(statements, outputs):
    """The statements that the outputs need, directly or through other statements."""
    needed = set().union(*(e.free_symbols for e in outputs))
    live = []
    for sym, expr in reversed(statements):
        if sym in needed:
            live.append((sym, expr))
            needed |= expr.free_symbols
    return live[::-1]


def eliminate_common_subexpressions(spec):
    """CSE over the intermediates and outputs of a spec.

    Returns (statements, reduced outputs, ops before, ops after): statements are the CSE
    temporaries and the intermediates, in an order that evaluates.
    """
    symbols = [sym for sym, _ in spec.intermediates]
    expressions = [e for _, e in spec.intermediates] + [e for out in spec.outputs for e in out.expressions]
    ops_before = op_count(expressions[len(symbols):], dict(spec.intermediates))
    replacements, reduced = sp.cse(expressions, symbols=sp.numbered_symbols("t"), order="canonical")
    statements = _topological(list(replacements) + list(zip(symbols, reduced[:len(symbols)])))
    reduced_outputs = reduced[len(symbols):]
    statements = _live(statements, reduced_outputs)
    ops_after = op_count([e for _, e in statements] + reduced_outputs)
    return statements, reduced_outputs, ops_before, ops_after


def print_function(spec, cse_result, printer):
    statements, reduced, ops_before, ops_after = cse_result
    printed = [(str(sym), printer.doprint(expr)) for sym, expr in statements]
    outputs, position = [], 0
    for out in spec.outputs:
        n = out.argument.size
        outputs.append((out.argument, [printer.doprint(e) for e in reduced[position:position + n]]))
        position += n
    free = set()
    for expr in [e for _, e in statements] + list(reduced):
        free |= {s.name for s in expr.free_symbols}
    used_inputs = []
    for arg in spec.inputs:
        used = [(i, s.name) for i, s in enumerate(arg.symbols()) if s.name in free]
        used_inputs.append((arg, used))
    return PrintedFunction(spec, printed, outputs, used_inputs, ops_before, ops_after)


def _environment():
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(resources.files("anglestate.templates"))),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )


def render_module(module, environment):
    """{relative path: text} for one module, both backends."""
    cse_results = [eliminate_common_subexpressions(spec) for spec in module.specs]
    files = {}
    for backend, printer, templates in (
        ("py", NumpyExpressionPrinter(), [(module.py_template, f"py/{module.name}.py")]),
        ("c", CExpressionPrinter(), [
            (module.c_header_template, f"c/anglestate_{module.name}.h"),
            (module.c_source_template, f"c/anglestate_{module.name}.c"),
        ]),
    ):
        functions = [print_function(s, r, printer) for s, r in zip(module.specs, cse_results)]
        for template, path in templates:
            files[path] = environment.get_template(template).render(
                module=module, functions=functions, template=template,
                source=BANNER_SOURCE, regenerate=REGENERATE)
    return files


def generate_files(modules, static_templates):
    """Render every module and every static template ({template: path}) into a path map."""
    environment = _environment()
    files = {}
    for module in modules:
        files.update(render_module(module, environment))
    for template, path in static_templates.items():
        files[path] = environment.get_template(template).render(
            modules=modules, template=template, source=BANNER_SOURCE, regenerate=REGENERATE)
    return dict(sorted(files.items()))


def _existing_files(root):
    root = Path(root)
    if not root.is_dir():
        return {}
    return {p.relative_to(root).as_posix(): p.read_text(encoding="utf-8")
            for p in sorted(root.rglob("*"))
            if p.is_file() and "__pycache__" not in p.parts}


def stale_diff(files, root):
    """Unified diff between the generated files and what is in root ('' when identical)."""
    existing = _existing_files(root)
    chunks = []
    for path in sorted(set(files) | set(existing)):
        old, new = existing.get(path), files.get(path)
        if old == new:
            continue
        chunks.extend(difflib.unified_diff(
            [] if old is None else old.splitlines(keepends=True),
            [] if new is None else new.splitlines(keepends=True),
            fromfile=f"{path} (on disk)" if old is not None else "/dev/null",
            tofile=f"{path} (regenerated)" if new is not None else "/dev/null"))
    return "".join(chunks)


def write_files(files, root):
    """Write the files under root and remove files there that are no longer generated."""
    root = Path(root)
    for path in set(_existing_files(root)) - set(files):
        (root / path).unlink()
    for path, text in files.items():
        target = root / path
        target.parent.mkdir(parents=True, exist_ok=True)
        if not target.exists() or target.read_text(encoding="utf-8") != text:
            target.write_text(text, encoding="utf-8")
