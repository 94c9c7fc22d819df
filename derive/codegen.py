"""Specs, common-subexpression elimination and template rendering.

A ``Spec`` names one generated function: its ordered inputs (with shapes), its named
outputs (sympy matrices), a docstring, and what it declares beyond its code: the backends
it is printed for, an in-place NumPy kernel, a checked C entry point, which outputs are
derivatives of which, and how `anglestate verify` checks it (its independent reference,
the metric and tolerance of each output, its sampling domain). ``generate_files``
runs CSE on each spec, prints it for each backend in ``BACKENDS`` and renders the jinja2
templates in ``anglestate.templates`` into a {relative path: text} map, the registry of
every function (generated/py/registry.py) included. Nothing here knows any model.
"""

import dataclasses
import math
from importlib import resources

import jinja2
import sympy as sp

from . import in_place, translate  # translate: the templates' filters of the filter programs
from .files import stale_diff, write_files  # noqa: F401  (they moved to files.py, which needs no sympy)
from .functions import SinCos, WrapAngle
from .metrics import RELATIVE, Metric
from .printers import CExpressionPrinter, NumpyExpressionPrinter, ScalarExpressionPrinter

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

    @property
    def c_input(self):
        return f"const anglestate_real {self.c_declarator}"

    @property
    def c_output(self):
        return f"anglestate_real {self.c_declarator}"


@dataclasses.dataclass(frozen=True)
class Output:
    argument: Argument
    expressions: tuple  # flat, row-major

    @property
    def angles(self):
        """Flat indices of the entries wrapped onto (−π, π] (compared modulo 2π)."""
        return tuple(i for i, e in enumerate(self.expressions) if isinstance(e, WrapAngle))


@dataclasses.dataclass(frozen=True)
class Derivative:
    """Output ``output`` holds derivatives of output ``of`` (of function ``source``, this
    one when None) with respect to input ``wrt``, k running over the entries of ``wrt``:

    * ``output[a, k] = ∂of_a/∂wrt_k`` (order 1);
    * with ``diagonal``, ``output[a, k] = ∂of[a, k]/∂wrt_k``, ``of`` an (m, size of wrt)
      output (the diagonal of the derivative of a Jacobian: the Hessian diagonal from J);
    * with ``order=2`` (and ``diagonal``), ``output[a, k] = ∂²of_a/∂wrt_k²``.

    The verifier differences ``of`` by fourth-order central differences of ``step`` (in
    the units of ``wrt``) on the spec's domain (or on ``domain``, a sampler of the same
    form, where the differences need other inputs than the reference: bearings without
    added turns, whose rounding a difference would divide by h) and holds the declared
    output to it: the worst error under ``metric`` (derive/metrics.py, the declared
    output's scale) must be at most ``tolerance``, which every Derivative states (from the
    truncation and rounding bound of its step at the inputs' conditioning)."""

    output: str
    of: str
    wrt: str
    _: dataclasses.KW_ONLY
    tolerance: float = None
    step: float = 1e-4
    metric: Metric = RELATIVE
    source: str = None
    order: int = 1
    diagonal: bool = False
    domain: object = None


@dataclasses.dataclass(frozen=True)
class Compared:
    """Output ``output`` against the spec's independent reference: the worst error under
    ``metric`` (derive/metrics.py) over the spec's domain must be at most ``tolerance``;
    ``versus`` says what the reference computes (the verify row is
    ``<spec>.<output> vs <versus>``)."""

    output: str
    versus: str
    metric: Metric
    tolerance: float


@dataclasses.dataclass(frozen=True)
class Checked:
    """A checked C entry point ``int anglestate_<name>_eps(inputs..., epsilon, outputs...)``
    (every output but ``reliability``), with the status contract of anglestate_common.h:

    * ANGLESTATE_ERR_NONFINITE when an input is NaN or infinite;
    * ANGLESTATE_ERR_ARGUMENT when epsilon is not positive and finite, an entry of an
      ``angles`` input lies beyond ±ANGLESTATE_MAX_ANGLE, or one of a ``nonnegative``
      input is negative;
    * ANGLESTATE_ERR_SINGULAR when two of the ``points`` (an (n, 2) input) coincide, when
      ``reliability``·epsilon·ℓ² >= 1 (ℓ² the largest squared distance between two
      points; NaN included), or when an output is not finite.

    On any error every output is NaN. ``default_epsilon`` adds ``anglestate_<name>(...)``
    with ANGLESTATE_SINGULAR_EPSILON. The runtime applies the same contract to NumPy rows.
    ``origin``: the point the kernel measures the others from; the coincidence test takes
    its differences from it too, and the compiler shares them with the kernel.
    """

    points: str
    reliability: str
    angles: tuple = ()
    nonnegative: tuple = ()
    default_epsilon: bool = False
    origin: int = 0


BACKEND_NAMES = ("py", "c", "scalar")

VERIFICATION = {"generated": False}
"""Field metadata of what only verify reads: the content digest of a module
(derive/cache.py) leaves it out, so a tolerance changed renders nothing again."""


@dataclasses.dataclass(frozen=True)
class Spec:
    """One generated function: ``name(inputs...) -> outputs...``.

    ``intermediates`` is an ordered tuple of (symbol, expression) pairs, each expression in
    the inputs and earlier intermediates: the stages a person would write (position, then
    J, then what uses J). They keep CSE fast and the generated code readable.

    Declared beside the code, for the generator, the runtime and the verifier alike:
    ``backends`` it is printed for; ``in_place``, the input whose rows an in-place NumPy
    kernel ``<name>_into`` evaluates (None: none); ``checked``, its C checked entry point
    (a ``Checked``); ``derivatives``, ``Derivative`` relations between its outputs and
    inputs, each with its finite-difference step and tolerance.

    `anglestate verify` checks it from its declarations alone (verify/spec_checks.py):
    each declared derivative, and these three, which every spec must give (a spec without
    them is refused here, naming it). A new spec is verified by declaring them: no table
    keyed by its name, no sampler, no check of its own.

    * ``reference``: the independent model, ``reference(*inputs) -> {output: value}`` in
      casadi symbols (column vectors of the inputs' flat sizes; a value of any shape,
      read row-major), written from the equations without the sympy expressions, one
      module per model under derive/references/. Every output must be computed.
    * ``compared``: one ``Compared`` per output (metric, tolerance and what the reference
      computes), the generated NumPy kernel held to the reference.
    * ``domain``: ``domain(rng, n) -> {input name: (n, ...) array}``, n valid inputs
      (derive/domains.py): ranges, layouts away from singularities, mounts. The
      reference and every finite difference (but those of a Derivative with a domain of
      its own) are evaluated there.
    """

    name: str
    doc: str
    inputs: tuple
    outputs: tuple
    intermediates: tuple = ()
    backends: tuple = BACKEND_NAMES
    in_place: str = None
    checked: Checked = None
    derivatives: tuple = dataclasses.field(default=(), metadata=VERIFICATION)
    reference: object = dataclasses.field(default=None, metadata=VERIFICATION)
    compared: tuple = dataclasses.field(default=(), metadata=VERIFICATION)
    domain: object = dataclasses.field(default=None, metadata=VERIFICATION)

    def __post_init__(self):
        names = [a.name for a in self.inputs] + [o.argument.name for o in self.outputs]
        if len(set(names)) != len(names):
            raise ValueError(f"spec {self.name}: argument names must be unique, got {names}")
        reserved = {"out", "batch", "np", "epsilon", "work", "status"} & set(names)
        if reserved:
            raise ValueError(f"spec {self.name}: {sorted(reserved)} are names the templates use")
        unknown = sorted(set(self.backends) - set(BACKEND_NAMES))
        if unknown or not self.backends:
            raise ValueError(f"spec {self.name}: backends {unknown or '()'} are not among {BACKEND_NAMES}")
        inputs = {a.name: a for a in self.inputs}
        outputs = {o.argument.name for o in self.outputs}
        if self.in_place is not None and self.in_place not in inputs:
            raise ValueError(f"spec {self.name}: in_place names {self.in_place!r}, which is not an input")
        for d in self.derivatives:
            if d.output not in outputs or d.wrt not in inputs or (d.source is None and d.of not in outputs):
                raise ValueError(f"spec {self.name}: {d} names an argument the spec does not have")
            if not _positive(d.tolerance) or not _positive(d.step) or not isinstance(d.metric, Metric):
                raise ValueError(f"spec {self.name}: {d} needs a positive tolerance and step and a Metric")
            if d.order not in (1, 2) or (d.order == 2 and not d.diagonal):
                raise ValueError(f"spec {self.name}: {d}: order 1, or order 2 with diagonal")
            if d.domain is not None and not callable(d.domain):
                raise ValueError(f"spec {self.name}: {d}: its domain is not a sampler")
        self._check_verification()
        if self.checked is not None:
            c = self.checked
            if c.reliability not in outputs or c.points not in inputs or inputs[c.points].shape[-1:] != (2,):
                raise ValueError(f"spec {self.name}: {c} needs an output reliability and an (n, 2) points input")
            if not set(c.angles) | set(c.nonnegative) <= set(inputs):
                raise ValueError(f"spec {self.name}: {c} names an input the spec does not have")

    def _check_verification(self):
        """A reference, a domain and one Compared per output, or a ValueError naming the spec."""
        if not callable(self.reference):
            raise ValueError(
                f"spec {self.name}: no reference (reference=, the independent casadi model of derive/references/)"
            )
        if not callable(self.domain):
            raise ValueError(f"spec {self.name}: no domain (domain=, the sampler of valid inputs of derive/domains.py)")
        compared = [c.output for c in self.compared]
        names = [o.argument.name for o in self.outputs]
        if sorted(compared) != sorted(names):
            missing, extra = sorted(set(names) - set(compared)), sorted(set(compared) - set(names))
            raise ValueError(
                f"spec {self.name}: compared= must hold one Compared per output {names}: "
                f"missing {missing}, unknown {extra}, given {compared}"
            )
        for c in self.compared:
            if not _positive(c.tolerance) or not isinstance(c.metric, Metric) or not c.versus:
                raise ValueError(f"spec {self.name}: {c} needs a Metric, a positive tolerance and a reference named")


def _positive(value):
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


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
    """A generated module: specs rendered together, one file set per backend."""

    name: str
    doc: str
    specs: tuple
    exact_atan2: bool = False  # NumPy prints atan2 as _atan2, C's algorithm bit for bit (else np.arctan2)
    tangent_sin_cos: bool = False  # NumPy's sin and cos pairs from np.tan of the half angle (in_place.py)


@dataclasses.dataclass(frozen=True)
class Backend:
    """A target: its printer for a module, and the templates it renders per module
    ((template, path pattern) with ``{module}`` for the module's name). A new target is one
    more Backend: a printer and a template folder."""

    name: str
    printer: object  # module -> printer
    templates: tuple
    lower_in_place: bool = False  # specs with in_place get an in-place kernel (NumPy)


BACKENDS = (
    Backend(
        "py",
        lambda module: NumpyExpressionPrinter(module.exact_atan2, module.tangent_sin_cos),
        (("py/module.py.jinja", "py/{module}.py"),),
        lower_in_place=True,
    ),
    Backend(
        "c",
        lambda module: CExpressionPrinter(),
        (
            ("c/module.h.jinja", "c/anglestate_{module}.h"),
            ("c/module_inline.h.jinja", "c/anglestate_{module}_inline.h"),
            ("c/module.c.jinja", "c/anglestate_{module}.c"),
        ),
    ),
    Backend(
        "scalar",
        lambda module: ScalarExpressionPrinter(exact_atan2=True),
        (("py/scalar_module.py.jinja", "py/{module}_scalar.py"),),
    ),
)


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
    lowered: object = None  # in_place.LoweredFunction of the NumPy in-place kernel, if any

    @property
    def c_parameters(self):
        """The C kernel's parameter declarations: the inputs (const), then the outputs."""
        return [a.c_input for a in self.spec.inputs] + [a.c_output for a, _ in self.outputs]

    @property
    def points_argument(self):
        """(name, number of points, origin) of the points input of a checked entry point."""
        argument = next(a for a in self.spec.inputs if a.name == self.spec.checked.points)
        return argument.name, argument.size // 2, self.spec.checked.origin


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


_MINUS_SIGN = {}  # could_extract_minus_sign of terms: an Add's sorts its terms, and terms recur


def _extracts_minus_sign(term):
    try:
        return _MINUS_SIGN[term]
    except KeyError:
        value = _MINUS_SIGN[term] = term.could_extract_minus_sign()
        return value


def _negative_terms(expr):
    """(negative, positive) term counts of an Add, or of a one-term expression."""
    terms = expr.args if expr.is_Add else (expr,)
    negative = sum(1 for t in terms if _extracts_minus_sign(t))
    return negative, len(terms) - negative


def _mostly_negative(expr):
    if not expr.is_Add:
        return False
    negative, positive = _negative_terms(expr)
    return negative > positive


def normalize_signs(expr, memo=None):
    """Pull the sign out of mostly negative sums inside products and integer powers:
    a*(-b - c) -> -a*(b + c), 1/(-b - c) -> -1/(b + c). Exact (negation is exact).

    ``memo`` ({expr: result}) shares the work between the statements of a function; an
    expression none of whose arguments changes is returned as it is, not rebuilt (sympy
    guarantees expr.func(*expr.args) == expr)."""
    if expr.is_Atom:
        return expr
    memo = {} if memo is None else memo
    try:
        return memo[expr]
    except KeyError:
        pass
    args = [normalize_signs(a, memo) for a in expr.args]
    unchanged = all(a is b for a, b in zip(args, expr.args))
    if expr.is_Mul:
        sign, factors = 1, []
        for a in args:
            if _mostly_negative(a):
                a, sign = -a, -sign
            elif a.is_Pow and a.exp.is_Integer and _mostly_negative(a.base):
                a = sp.Pow(-a.base, a.exp)
                sign = -sign if int(a.exp) % 2 else sign
            factors.append(a)
        unchanged = unchanged and sign == 1 and all(a is b for a, b in zip(factors, expr.args))
        result = expr if unchanged else sign * sp.Mul(*factors)
    elif expr.is_Pow and expr.exp.is_Integer and _mostly_negative(args[0]):
        result = (-1) ** (int(expr.exp) % 2) * sp.Pow(-args[0], expr.exp)
    else:
        result = expr if unchanged else expr.func(*args)
    memo[expr] = result
    return result


def fold_signs(statements, outputs, renamable):
    """Fold negations and copies into the statements that use them.

    sympy's CSE leaves pure negations (t8 = -landmarks_4), copies and sums whose terms
    are mostly negative (t7 = -a*b - c*d). A temporary whose expression is a copy or a
    negated copy of a symbol is substituted into its users; a temporary whose expression
    is mostly negated is replaced by its negation (sympy then cancels the signs in the
    users: x - (-y) -> x + y). Negation is exact in IEEE arithmetic and a − b = a + (−b),
    so only the order of the terms of a sum may change. Only symbols in ``renamable``
    (the CSE temporaries) change meaning; named intermediates keep theirs.

    Returns (statements, outputs).
    """
    substitutions, folded, memo = {}, [], {}
    for sym, expr in statements:
        expr = normalize_signs(expr.xreplace(substitutions), memo)
        if sym in renamable:
            negated = -expr
            if expr.is_Symbol or negated.is_Symbol or expr.is_Number:
                substitutions[sym] = expr  # a copy, a negated copy or a constant
                continue
            negative, positive = _negative_terms(expr)
            if negative > positive:
                expr = negated
                substitutions[sym] = -sym
        folded.append((sym, expr))
    return folded, [normalize_signs(e.xreplace(substitutions), memo) for e in outputs]


def _trig_calls(expressions):
    """{argument: {"sin": node, "cos": node}} for the sin and cos calls in expressions."""
    calls = {}
    for expr in expressions:
        for node in sp.preorder_traversal(expr):
            if isinstance(node, (sp.sin, sp.cos)):
                calls.setdefault(node.args[0], {})[type(node).__name__] = node
    return calls


def sin_cos_of_differences(statements, outputs):
    """sin and cos of a difference u − v from those of u and v, when all four are
    statements already: sin(u − v) = su·cv − cu·sv, cos(u − v) = cu·cv + su·sv.

    Two calls become six flops (the angular-state prediction has sin and cos of every
    bearing, and of two bearing differences for the triangulation). Exact at u = v
    (su·cu − cu·su = 0); otherwise within a few ulp of 1 absolute, as the rounding of
    u − v itself is. Returns (statements, outputs) in evaluation order.
    """
    roots = {expr: sym for sym, expr in statements if isinstance(expr, (sp.sin, sp.cos))}
    definitions = dict(statements)
    replacements = {}
    for argument, calls in _trig_calls([e for _, e in statements] + list(outputs)).items():
        if len(calls) != 2:
            continue
        difference = definitions.get(argument, argument)
        if not (difference.is_Add and len(difference.args) == 2):
            continue
        positive = [t for t in difference.args if not t.could_extract_minus_sign()]
        negative = [-t for t in difference.args if t.could_extract_minus_sign()]
        if len(positive) != 1 or len(negative) != 1:
            continue
        (u,), (v,) = positive, negative
        parts = [roots.get(f(x)) for x in (u, v) for f in (sp.sin, sp.cos)]
        if None in parts:
            continue
        su, cu, sv, cv = parts
        replacements[calls["sin"]] = su * cv - cu * sv
        replacements[calls["cos"]] = cu * cv + su * sv
    if not replacements:
        return statements, outputs
    rewritten = []
    for sym, expr in statements:
        rewritten.append((sym, replacements.get(expr, expr.xreplace(replacements))))
    outputs = [e.xreplace(replacements) for e in outputs]
    return _live(_topological(rewritten), outputs), outputs


def sin_cos_pairs(statements, outputs):
    """Evaluate each sin(a) and cos(a) by one call of the pair helper: ``s, c = SinCos(a)``.

    For a backend without common-subexpression elimination of its own (NumPy), where sin
    and cos of one argument share their reduction and polynomials (derive/trigonometry.py).
    A statement that is such a call keeps its name; nested calls get new temporaries, and
    the unused half of a pair is ``_``. The returned statements are (symbol or (sin
    symbol, cos symbol), expression) pairs, in an order that evaluates.

    Returns (statements, outputs).
    """
    expressions = [e for _, e in statements] + list(outputs)
    calls = _trig_calls(expressions)
    if not calls:
        return statements, outputs
    roots = {expr: sym for sym, expr in statements if isinstance(expr, (sp.sin, sp.cos))}
    taken = {str(sym) for sym, _ in statements} | {str(f) for e in expressions for f in e.free_symbols}
    replacements, helpers = {}, {}
    for k, (argument, nodes) in enumerate(calls.items()):
        names = {kind: roots.get(node) for kind, node in nodes.items()}
        stem = None if (names.get("sin") or names.get("cos")) else _unique(f"sincos{k}", taken)
        pair = []
        for kind in ("sin", "cos"):
            if kind not in nodes:
                pair.append(sp.Symbol("_"))
                continue
            symbol = names[kind] or sp.Symbol(
                _unique(f"{stem or names['sin'] or names['cos']}_{kind}", taken), real=True
            )
            replacements[nodes[kind]] = symbol
            pair.append(symbol)
        helpers[argument] = (tuple(pair), SinCos(argument))
    rewritten, placed = [], set()

    def place(expressions_here):
        for argument, nodes in calls.items():
            if argument not in placed and any(e.has(*nodes.values()) for e in expressions_here):
                rewritten.append(helpers[argument])
                placed.add(argument)

    for sym, expr in statements:
        place([expr])
        if replacements.get(expr) == sym:
            continue  # a root call: the pair statement defines it
        rewritten.append((sym, expr.xreplace(replacements)))
    place(outputs)
    outputs = [e.xreplace(replacements) for e in outputs]
    return rewritten, outputs


def _unique(name, taken):
    candidate, k = name, 1
    while candidate in taken:
        candidate, k = f"{name}{k}", k + 1
    taken.add(candidate)
    return candidate


def eliminate_common_subexpressions(spec):
    """CSE over the intermediates and outputs of a spec, then ``fold_signs``.

    Returns (statements, reduced outputs, ops before, ops after): statements are the CSE
    temporaries and the intermediates, in an order that evaluates.
    """
    symbols = [sym for sym, _ in spec.intermediates]
    expressions = [e for _, e in spec.intermediates] + [e for out in spec.outputs for e in out.expressions]
    ops_before = op_count(expressions[len(symbols) :], dict(spec.intermediates))
    replacements, reduced = sp.cse(expressions, symbols=sp.numbered_symbols("t"), order="canonical")
    statements = _topological(list(replacements) + list(zip(symbols, reduced[: len(symbols)])))
    reduced_outputs = reduced[len(symbols) :]
    statements = _live(statements, reduced_outputs)
    statements, reduced_outputs = fold_signs(statements, reduced_outputs, {sym for sym, _ in replacements})
    statements = _live(statements, reduced_outputs)
    statements, reduced_outputs = sin_cos_of_differences(statements, reduced_outputs)
    ops_after = op_count([e for _, e in statements] + reduced_outputs)
    return statements, reduced_outputs, ops_before, ops_after


def print_function(spec, cse_result, printer):
    statements, reduced, ops_before, ops_after = cse_result
    if getattr(printer, "sin_cos_pairs", False):
        statements, reduced = sin_cos_pairs(statements, reduced)
    printed = [
        (", ".join(map(str, sym)) if isinstance(sym, tuple) else str(sym), printer.doprint(expr))
        for sym, expr in statements
    ]
    outputs, position = [], 0
    for out in spec.outputs:
        n = out.argument.size
        outputs.append((out.argument, [printer.doprint(e) for e in reduced[position : position + n]]))
        position += n
    free = set()
    for expr in [e for _, e in statements] + list(reduced):
        free |= {s.name for s in expr.free_symbols}
    used_inputs = []
    for arg in spec.inputs:
        used = [(i, s.name) for i, s in enumerate(arg.symbols()) if s.name in free]
        used_inputs.append((arg, used))
    return PrintedFunction(spec, printed, outputs, used_inputs, ops_before, ops_after)


LINE_WIDTH = 120
"""No generated line is longer (the templates wrap code with the filters below)."""


def wrap_words(text, first, rest, width=LINE_WIDTH):
    """text broken at its spaces into lines of at most ``width`` characters where the words
    allow, the first line prefixed by ``first``, the others by ``rest``. Code may break at
    any space: C between any two tokens, Python inside brackets."""
    words = text.split(" ")
    lines, line = [], first + words[0]
    for word in words[1:]:
        if len(line) + 1 + len(word) > width and line.strip():
            lines.append(line)
            line = rest + word
        else:
            line += " " + word
    return "\n".join(lines + [line])


def c_statement(code, indent=4):
    """A C statement at ``indent``, its continuation lines indented 8 more."""
    return wrap_words(code, " " * indent, " " * (indent + 8))


def py_statement(code, indent=4):
    """A Python statement at ``indent``. When too long: an assignment's value (and a long
    tuple target) in parentheses, broken over lines indented 4 more; a call broken inside
    its parentheses. Parentheses change nothing of the evaluation."""
    pad, inner = " " * indent, " " * (indent + 4)
    if len(pad) + len(code) <= LINE_WIDTH:
        return pad + code
    if " = " not in code:
        return wrap_words(code, pad, inner)
    target, value = code.split(" = ", 1)
    if len(pad) + len(target) + 4 > LINE_WIDTH:
        target = f"(\n{wrap_words(target.rstrip(','), inner, inner)},\n{pad})"
    return f"{pad}{target} = (\n{wrap_words(value, inner, inner)}\n{pad})"


def c_signature(head, parameters):
    """``head(parameters...)`` on one line (with room for the ``;`` or `` {`` after it), or
    one parameter a line aligned after the parenthesis when that is too long, or indented by
    4 when the head is too long for that."""
    one_line = f"{head}({', '.join(parameters)})"
    if len(one_line) + 2 <= LINE_WIDTH:
        return one_line
    if len(head) + 2 + max(len(p) for p in parameters) <= LINE_WIDTH:
        return f"{head}(" + (",\n" + " " * (len(head) + 1)).join(parameters) + ")"
    return f"{head}(\n    " + ",\n    ".join(parameters) + ")"


def _environment():
    environment = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(resources.files("anglestate.templates"))),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
        extensions=["jinja2.ext.do"],
    )
    environment.filters.update(
        wrap_words=wrap_words, c_statement=c_statement, py_statement=py_statement, c_signature=c_signature
    )
    environment.filters.update(translate.FILTERS)
    environment.globals["LINE_WIDTH"] = LINE_WIDTH
    return environment


def template_environment(constants=None):
    """The templates' environment with ``constants`` ({name: value}) and the banner's names."""
    environment = _environment()
    environment.globals.update(constants or {})
    environment.globals.update(source=BANNER_SOURCE, regenerate=REGENERATE)
    return environment


def render_module(module, environment):
    """{relative path: text} for one module, every backend its specs are printed for."""
    cse_results = {spec.name: eliminate_common_subexpressions(spec) for spec in module.specs}
    files = {}
    for backend in BACKENDS:
        specs = [s for s in module.specs if backend.name in s.backends]
        if not specs:
            continue
        printer = backend.printer(module)
        printer.helpers = set()  # the generated helpers its code calls, recorded as it prints
        functions = [print_function(s, cse_results[s.name], printer) for s in specs]
        if backend.lower_in_place:
            for function in functions:
                if function.spec.in_place is not None:
                    function.lowered = in_place.lower(function, function.spec.in_place)
        for template, pattern in backend.templates:
            files[pattern.format(module=module.name)] = environment.get_template(template).render(
                module=module,
                functions=functions,
                template=template,
                source=BANNER_SOURCE,
                regenerate=REGENERATE,
                helpers=sorted(printer.helpers),
            )
    return files


def render_modules(modules, environment):
    """[render_module(module, environment) for each module]: the default of generate_files."""
    return [render_module(module, environment) for module in modules]


def generate_files(modules, static_templates, constants=None, render=render_modules):
    """Render every module and every static template ({template: path}) into a path map.

    ``constants`` ({name: value}) are visible to every template (the numbers of the
    hand-written helpers in a static template, say). ``render(modules, environment)``
    returns the {path: text} of each module: render_modules, or derive/generate.py's
    cached and parallel equivalent."""
    environment = template_environment(constants)
    files = {}
    for rendered in render(modules, environment):
        files.update(rendered)
    for template, path in static_templates.items():
        files[path] = environment.get_template(template).render(
            modules=modules, template=template, source=BANNER_SOURCE, regenerate=REGENERATE
        )
    return dict(sorted(files.items()))
