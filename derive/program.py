"""Filter programs: the filters written once, printed as C99 and as Python.

A program (derive/programs/, its vocabulary in derive/programs/language.py) is restricted,
annotated Python: structs of fixed-size fields, functions on scalars and fixed-size
arrays, calls to the generated kernels (the specs of derive/derivation.py), ``if``,
``for i in range(...)``, ``while``, ``return``. ``load`` reads one with ``ast`` and checks
its types; ``c_text`` and ``python_text`` print it. Both printings keep every expression's
tree, so the two backends perform the same operations in the same order; with the C built
at -ffp-contract=off and double, a step gives the same bits in both (tests/test_program.py).

What each construct becomes:

    x = y (arrays)          C: a copy into x's storage     Python: a rebinding (arrays are
                                                            values; see language.py)
    a, b = f(...)           C: a = f(..., b) (the first result returned when it is a
                            scalar, the others written through out-parameters)
    a, b = kernel(...)      C: anglestate_<kernel>_kernel(..., a, b)
                            Python: the scalar backend's kernel
    x / y                   C: x / y                       Python: _div(x, y) (IEEE: inf, NaN)
    s.f, s.f[i]             C: s->f, s->f[i]               Python: s.f, s.f[i]
    a[i : i + n]            C: &a[i] (a view)              Python: a[i:i + n] (a copy)

An exported function is ``<PREFIX>_<name>`` in C; it returns ERR_ARGUMENT for a NULL
pointer argument (its array outputs NaN, scalar outputs 0), and skips NULL
out-parameters. Static functions are prefixed by their module's short name.
"""

import ast
import dataclasses
import io
import tokenize
from pathlib import Path

PROGRAMS_DIR = Path(__file__).resolve().parent / "programs"

PROGRAMS = ("pose_filter", "angular_ekf")
"""The program modules printed as generated/c/anglestate_<name>.{c,h} and generated/py/<name>.py."""

STATUSES = (
    ("OK", 0, "success (an update the gate refuses is a success)"),
    ("ERR_NONFINITE", 1, "an input is NaN or infinite"),
    (
        "ERR_SINGULAR",
        2,
        "the geometry: the bearings cannot be triangulated (|D| <= epsilon l^2: on or near the circle "
        "through the landmarks), or two landmarks coincide",
    ),
    ("ERR_ARGUMENT", 3, "an argument out of its range (a NULL pointer, a count, a sigma, an epsilon, an angle)"),
    ("ERR_INDEX", 4, "a landmark index out of range"),
    ("ERR_COVARIANCE", 5, "an input covariance is not symmetric positive semidefinite"),
    ("ERR_OVERFLOW", 6, "a step's result would not be finite, or would move an angle beyond the largest one kept"),
    ("ERR_INDEFINITE", 7, "a step's covariance came out indefinite beyond rounding"),
    ("ERR_ON_LANDMARK", 8, "the sensor is on a landmark: that bearing is undefined"),
    ("ERR_COINCIDENT", 9, "two landmarks of a filter's map coincide (closer than 1e-9 x max(1 m, |coordinate|))"),
)
"""Every status a filter step returns: (name, code, meaning). The C defines ANGLESTATE_<name>,
generated/py/status.py lists them, and runtime/status.py maps each to one exception."""


@dataclasses.dataclass(frozen=True)
class Constant:
    c: str
    value: object
    doc: str = ""


CONSTANTS = {
    "NAN": Constant("(anglestate_real)NAN", float("nan")),
    "INFINITY": Constant("(anglestate_real)INFINITY", float("inf")),
    "MAX_ANGLE": Constant("ANGLESTATE_MAX_ANGLE", 1e9, "the largest |angle| taken (1e4 in a float build)"),
    "MIN_NORMAL": Constant("ANGLESTATE_REAL_MIN", 2.2250738585072014e-308, "the smallest positive normal real"),
    "REAL_MAX": Constant("ANGLESTATE_REAL_MAX", 1.7976931348623157e308, "the largest finite real"),
    "MAX_LANDMARKS": Constant("ANGLESTATE_MAX_LANDMARKS", 32, "the capacity of a filter struct"),
    "COVARIANCE_TOLERANCE": Constant(
        "ANGLESTATE_COVARIANCE_TOLERANCE", 1e-9, "the relative tolerance of the covariance checks (1e-5 in float)"
    ),
    "CIRCLE_MARGIN_ENTER": Constant("ANGLESTATE_EKF_CIRCLE_MARGIN_ENTER", 4.0, "pose mode below this many sigmas"),
    "CIRCLE_MARGIN_LEAVE": Constant("ANGLESTATE_EKF_CIRCLE_MARGIN_LEAVE", 8.0, "back to the bearings beyond this"),
    "BEARING_MODE": Constant("ANGLESTATE_EKF_BEARING_MODE", 0, "the angular state"),
    "POSE_MODE": Constant("ANGLESTATE_EKF_POSE_MODE", 1, "the sensor pose, near the circle"),
    "COINCIDENT": Constant("ANGLESTATE_COINCIDENT", 1e-9, "landmarks closer than this x max(1 m, |coordinate|)"),
    **{name: Constant(f"ANGLESTATE_{name}", code, doc) for name, code, doc in STATUSES},
}

BUILTINS = {
    # name: (C function, Python function, result type: "real", "int" or "same")
    "fabs": ("anglestate_fabs", "abs", "real"),
    "fmax": ("anglestate_fmax", "_fmax", "real"),
    "fmin": ("anglestate_fmin", "_fmin", "real"),
    "sqrt": ("anglestate_sqrt", "_sqrt", "real"),
    "isfinite": ("isfinite", "_isfinite", "int"),
    "wrap_angle": ("anglestate_wrap_angle", "_wrap_angle_float", "real"),
    "real": ("(anglestate_real)", "float", "real"),
    "all_finite": ("anglestate_all_finite", "_all_finite", "int"),
}


ARRAY_MAKERS = {"zeros": "0.0", "izeros": "0", "nans": "math.nan"}
"""The makers of a local array that may be written element by element, and its Python fill."""


class ProgramError(ValueError):
    """A program outside the language: FILE:LINE: what is wrong."""


# ---- types ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Type:
    """A value's type: base "real", "int" or a struct's Python name; size None (a scalar),
    an int, or "any" (a caller's array of any length); c_size the C text of the size;
    const / nullable for parameters; view for a slice (a pointer into another array)."""

    base: str
    size: object = None
    c_size: str = None
    const: bool = False
    nullable: bool = False
    view: bool = False

    @property
    def is_array(self):
        return self.size is not None

    @property
    def is_struct(self):
        return self.base not in ("real", "int")

    def element(self):
        return Type(self.base)

    def same_shape(self, other):
        return self.base == other.base and self.size == other.size


REAL, INT = Type("real"), Type("int")


@dataclasses.dataclass
class Struct:
    name: str
    c_name: str
    doc: str
    fields: list  # [(name, Type, comment)]

    def field(self, name):
        for field, type_, _ in self.fields:
            if field == name:
                return type_
        return None


@dataclasses.dataclass
class Function:
    name: str
    module: str
    exported: bool
    doc: str
    params: list  # [(name, Type)]
    results: list  # [(name, Type)]
    node: ast.FunctionDef
    locals: dict = dataclasses.field(default_factory=dict)  # name -> Type
    mutable: set = dataclasses.field(default_factory=set)  # locals made by zeros/izeros

    @property
    def returns_value(self):
        """The first result is the C return value (a scalar)."""
        return bool(self.results) and not self.results[0][1].is_array


@dataclasses.dataclass
class Kernel:
    name: str
    module: str
    inputs: list  # [(name, Type)]
    outputs: list  # [(name, Type)]


@dataclasses.dataclass
class Program:
    name: str
    path: Path
    doc: str
    prefix: str
    structs: dict
    functions: dict  # own and used modules' functions, by name
    own: list  # names of this module's functions, in order
    uses: list  # the program modules it calls into
    comments: dict  # {(module, line): comment text}
    kernels: dict

    def c_function_name(self, function):
        if function.exported:
            return f"{self.prefix}_{function.name}"
        return f"{function.module}_{function.name}"

    def kernel_modules(self):
        used = set()
        for function in self.ordered_functions():
            for node in ast.walk(function.node):
                if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in self.kernels:
                    used.add(self.kernels[node.func.id].module)
        return sorted(used)

    def ordered_functions(self):
        """This module's functions and the used modules' functions they call (directly or
        not), the used ones first, each group in source order."""
        reached, pending = set(self.own), list(self.own)
        while pending:
            function = self.functions[pending.pop()]
            for node in ast.walk(function.node):
                if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                    callee = node.func.id
                    if callee in self.functions and callee not in reached:
                        reached.add(callee)
                        pending.append(callee)
        names = [n for n, f in self.functions.items() if f.module != self.name and n in reached] + self.own
        return [self.functions[n] for n in names]


def kernel_catalog(modules):
    """{spec name: Kernel} of the specs printed for both the C and the scalar backends."""
    catalog = {}
    for module in modules:
        for spec in module.specs:
            if "c" not in spec.backends or "scalar" not in spec.backends:
                continue

            def typed(arguments):  # an input of one entry is a scalar, passed as a 1-element array
                return [
                    (a.name, REAL if a.size == 1 else Type("real", a.size, str(a.size), const=True)) for a in arguments
                ]

            outputs = [(o.argument.name, o.argument) for o in spec.outputs]
            catalog[spec.name] = Kernel(
                spec.name,
                module.name,
                typed(spec.inputs),
                [(n, REAL if a.shape == () else Type("real", a.size, str(a.size))) for n, a in outputs],
            )
    return catalog


# ---- reading -------------------------------------------------------------------------


def _error(path, node, message):
    return ProgramError(f"{path}:{getattr(node, 'lineno', 0)}: {message}")


def _comments(text):
    """{line: (comment, alone on its line?)} of every comment in a source (its text after '#')."""
    found = {}
    for token in tokenize.generate_tokens(io.StringIO(text).readline):
        if token.type == tokenize.COMMENT:
            found[token.start[0]] = (token.string[1:].strip(), token.line.strip().startswith("#"))
    return found


def _constant_value(node, path):
    """The Python value and C text of a size expression of ints and named constants."""
    if isinstance(node, ast.Constant) and type(node.value) is int:
        return node.value, str(node.value)
    if isinstance(node, ast.Name) and node.id in CONSTANTS and type(CONSTANTS[node.id].value) is int:
        return CONSTANTS[node.id].value, CONSTANTS[node.id].c
    if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Mult, ast.Add)):
        (a, ac), (b, bc) = _constant_value(node.left, path), _constant_value(node.right, path)
        if isinstance(node.op, ast.Mult):
            return a * b, f"{ac} * {bc}"
        return a + b, f"{ac} + {bc}"
    raise _error(path, node, f"an array size must be an int or a named int constant, got {ast.unparse(node)}")


def _annotation(node, path, structs):
    """The Type of an annotation."""
    if isinstance(node, ast.Name):
        if node.id == "Real":
            return REAL
        if node.id == "Int":
            return INT
        if node.id in structs:
            return Type(node.id)
    if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name):
        outer = node.value.id
        if outer in ("Real", "Int"):
            base = "real" if outer == "Real" else "int"
            if isinstance(node.slice, ast.Constant) and node.slice.value is Ellipsis:
                return Type(base, "any", None, const=True)
            size, c_size = _constant_value(node.slice, path)
            return Type(base, size, c_size)
        if outer == "Ref":
            inner = _annotation(node.slice, path, structs)
            if not inner.is_struct:
                raise _error(path, node, "Ref[...] takes a struct")
            return dataclasses.replace(inner, const=True)
        if outer == "Optional":
            inner = _annotation(node.slice, path, structs)
            return dataclasses.replace(inner, nullable=True, const=True)
    raise _error(path, node, f"not a type of the language: {ast.unparse(node)}")


def _results(node, path, structs):
    if node is None or (isinstance(node, ast.Constant) and node.value is None):
        return []
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "Returns":
        return [(k.arg, _annotation(k.value, path, structs)) for k in node.keywords]
    return [("result", _annotation(node, path, structs))]


def _parse_module(name, structs, functions, comments, directory):
    path = Path(directory) / f"{name}.py"
    text = path.read_text(encoding="utf-8")
    tree = ast.parse(text, str(path))
    comments.update({(name, line): c for line, c in _comments(text).items()})
    doc, prefix, uses = ast.get_docstring(tree) or "", None, []
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module not in ("language", "kernels"):
            uses.append(node.module)
        elif isinstance(node, ast.Assign) and [t.id for t in node.targets if isinstance(t, ast.Name)] == ["PREFIX"]:
            prefix = node.value.value
        elif isinstance(node, ast.ClassDef):
            decorator = node.decorator_list[0] if node.decorator_list else None
            if not (isinstance(decorator, ast.Call) and getattr(decorator.func, "id", None) == "struct"):
                raise _error(path, node, "a class must be a @struct(c_name)")
            fields = []
            structs[node.name] = Struct(node.name, decorator.args[0].value, ast.get_docstring(node) or "", fields)
            for item in node.body:
                if isinstance(item, ast.AnnAssign):
                    comment = comments.get((name, item.lineno), ("", True))[0]
                    fields.append((item.target.id, _annotation(item.annotation, path, structs), comment))
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            exported = any(getattr(d, "id", None) == "export" for d in node.decorator_list)
            params = [(a.arg, _annotation(a.annotation, path, structs)) for a in node.args.args]
            for param, type_ in params:
                if type_.is_array and not type_.const:
                    params[params.index((param, type_))] = (param, dataclasses.replace(type_, const=True))
            functions[node.name] = Function(
                node.name,
                name,
                exported,
                ast.get_docstring(node) or "",
                params,
                _results(node.returns, path, structs),
                node,
            )
    return doc, prefix, uses, path


def load(name, kernels, directory=PROGRAMS_DIR):
    """The Program of <directory>/<name>.py (derive/programs/ by default), type-checked
    (ProgramError otherwise)."""
    structs, functions, comments = {}, {}, {}
    doc, prefix, uses, path = _parse_module(name, structs, functions, comments, directory)
    own = [n for n, f in functions.items() if f.module == name]
    for used in uses:
        _parse_module(used, structs, functions, comments, directory)
    program = Program(name, path, doc, prefix, structs, functions, own, uses, comments, kernels)
    for function in program.ordered_functions():
        _Checker(program, function).check()
    return program


# ---- type checking -------------------------------------------------------------------


class _Checker:
    """Infers the locals' types of one function and refuses what the language lacks."""

    def __init__(self, program, function):
        self.program, self.function = program, function
        self.path = program.path.parent / f"{function.module}.py"
        self.params = dict(function.params)

    def error(self, node, message):
        return _error(self.path, node, f"{self.function.name}: {message}")

    def check(self):
        for statement in self.function.node.body:
            self.statement(statement)

    def variable(self, name, node):
        if name in self.params:
            return self.params[name]
        if name in self.function.locals:
            return self.function.locals[name]
        if name in CONSTANTS:
            value = CONSTANTS[name].value
            return INT if type(value) is int else REAL
        raise self.error(node, f"{name} is not defined")

    def bind(self, name, type_, node):
        if name in self.params:
            raise self.error(node, f"parameters are read-only: {name}")
        if name in CONSTANTS or name in BUILTINS:
            raise self.error(node, f"{name} names a builtin or a constant")
        if (name in self.program.functions or name in self.program.kernels) and any(
            isinstance(n, ast.Call) and getattr(n.func, "id", None) == name for n in ast.walk(self.function.node)
        ):
            raise self.error(node, f"{name} is a local here and a function this one calls")
        if name in ARRAY_MAKERS or name == "clear":
            raise self.error(node, f"{name} names a builtin")
        known = self.function.locals.get(name)
        if known is None:
            self.function.locals[name] = dataclasses.replace(type_, const=False, nullable=False)
        elif not known.same_shape(type_) and not (known.is_array is False and type_.is_array is False):
            raise self.error(node, f"{name} was {known}, now {type_}")
        elif known.view != type_.view:
            raise self.error(node, f"{name}: a view and a copy in one name")

    # statements

    def statement(self, node):
        if isinstance(node, ast.Expr):
            if isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
                return  # a docstring
            if isinstance(node.value, ast.Call) and getattr(node.value.func, "id", None) == "clear":
                target = self.expression(node.value.args[0])
                if not target.is_struct or target.const:
                    raise self.error(node, "clear takes a mutable struct")
                return
            call = node.value
            if (
                isinstance(call, ast.Call)
                and isinstance(call.func, ast.Name)
                and call.func.id in self.program.functions
            ):
                if not self.call_results(call):
                    return
            raise self.error(node, "an expression statement is a call of a function without results")
        if isinstance(node, ast.Assign):
            if len(node.targets) != 1:
                raise self.error(node, "one target per assignment")
            target = node.targets[0]
            if isinstance(target, ast.Tuple):
                return self.tuple_assignment(target, node.value)
            return self.assignment(target, node.value)
        if isinstance(node, ast.AugAssign):
            type_ = self.expression(node.target)
            value = self.expression(node.value)
            if type_.is_array or value.is_array:
                raise self.error(node, "augmented assignment is for scalars")
            self.writable(node.target)
            return
        if isinstance(node, ast.If):
            self.condition(node.test)
            for s in node.body + node.orelse:
                self.statement(s)
            return
        if isinstance(node, ast.While):
            self.condition(node.test)
            for s in node.body:
                self.statement(s)
            return
        if isinstance(node, ast.For):
            if not (
                isinstance(node.target, ast.Name)
                and isinstance(node.iter, ast.Call)
                and getattr(node.iter.func, "id", None) == "range"
                and 1 <= len(node.iter.args) <= 2
                and not node.orelse
            ):
                raise self.error(node, "loops are `for i in range(stop)` or `range(start, stop)`")
            for argument in node.iter.args:
                if self.expression(argument) != INT:
                    raise self.error(node, "range takes ints")
            self.bind(node.target.id, INT, node)
            for s in node.body:
                self.statement(s)
            return
        if isinstance(node, ast.Return):
            return self.return_statement(node)
        if isinstance(node, (ast.Break, ast.Continue, ast.Pass)):
            return
        raise self.error(node, f"{type(node).__name__} is not in the language")

    def writable(self, target):
        """Refuse writes to a parameter's array, a const struct, a non-mutable local array."""
        if isinstance(target, ast.Subscript):
            base = target.value
            if isinstance(base, ast.Name):
                if base.id not in self.function.mutable:
                    raise self.error(target, f"{base.id} may be written element by element only when made by zeros")
                return
            if isinstance(base, ast.Attribute):
                return self.writable(base)
            raise self.error(target, "not a writable element")
        if isinstance(target, ast.Attribute):
            owner = self.expression(target.value)
            if not owner.is_struct or owner.const:
                raise self.error(target, "a field of a const struct is read-only")
            return
        if isinstance(target, ast.Name):
            if target.id in self.function.mutable:
                raise self.error(target, f"{target.id} was made by zeros: write its elements, not all of it")
            return
        raise self.error(target, "not an assignable target")

    def assignment(self, target, value):
        if isinstance(value, ast.Call) and getattr(value.func, "id", None) in ARRAY_MAKERS:
            if not isinstance(target, ast.Name):
                raise self.error(target, "zeros makes a local")
            size, c_size = _constant_value(value.args[0], self.path)
            base = "int" if value.func.id == "izeros" else "real"
            self.bind(target.id, Type(base, size, c_size), target)
            self.function.mutable.add(target.id)
            return
        if isinstance(value, ast.Call) and isinstance(value.func, ast.Name) and value.func.id not in BUILTINS:
            results = self.call_results(value)
            if len(results) != 1:
                raise self.error(value, f"{value.func.id} has {len(results)} results: assign them as a tuple")
            if not isinstance(target, ast.Name):
                raise self.error(target, "a call's result is assigned to a name")
            self.writable(target)
            self.bind(target.id, results[0][1], target)
            return
        type_ = self.expression(value)
        if type_.is_struct:
            raise self.error(target, "structs are passed by pointer, not assigned")
        if isinstance(target, ast.Name):
            self.writable(target)
            self.bind(
                target.id, dataclasses.replace(type_, view=isinstance(value, ast.Subscript) and type_.is_array), target
            )
            return
        self.writable(target)
        expected = self.expression(target)
        if expected.is_array != type_.is_array or (expected.is_array and expected.size != type_.size):
            raise self.error(target, f"assigning {type_} to {expected}")

    def tuple_assignment(self, target, value):
        if not isinstance(value, ast.Call) or not isinstance(value.func, ast.Name):
            raise self.error(target, "a tuple is assigned from a call")
        results = self.call_results(value)
        if len(results) != len(target.elts):
            raise self.error(target, f"{value.func.id} has {len(results)} results, {len(target.elts)} targets")
        for element, (_, type_) in zip(target.elts, results):
            if not isinstance(element, ast.Name):
                raise self.error(element, "tuple targets are names")
            if element.id != "_":
                self.writable(element)
                self.bind(element.id, type_, element)

    def return_statement(self, node):
        values = node.value.elts if isinstance(node.value, ast.Tuple) else [] if node.value is None else [node.value]
        if len(values) == 1 and len(self.function.results) > 1 and isinstance(values[0], ast.Call):
            results = self.call_results(values[0])  # return f(...): f's results are this one's
            if [t for _, t in results] != [t for _, t in self.function.results]:
                raise self.error(node, f"{values[0].func.id}'s results are not this function's")
            return
        if len(values) != len(self.function.results):
            raise self.error(node, f"returns {len(values)} values, declared {len(self.function.results)}")
        for value, (name, type_) in zip(values, self.function.results):
            got = self.expression(value)
            if got.is_array != type_.is_array or (type_.is_array and got.size != type_.size):
                raise self.error(node, f"result {name} is {type_}, got {got}")

    def condition(self, node):
        if self.expression(node).is_array:
            raise self.error(node, "a condition is a scalar")

    # expressions

    def call_results(self, node):
        name = node.func.id
        if name in self.program.kernels:
            kernel = self.program.kernels[name]
            self.arguments(node, kernel.inputs)
            return kernel.outputs
        if name in self.program.functions:
            function = self.program.functions[name]
            self.arguments(node, function.params)
            return function.results
        raise self.error(node, f"{name} is not a kernel or a function of the program")

    def arguments(self, node, params):
        if len(node.args) != len(params) or node.keywords:
            raise self.error(node, f"{node.func.id} takes {len(params)} positional arguments")
        for argument, (pname, ptype) in zip(node.args, params):
            if isinstance(argument, ast.Constant) and argument.value is None:
                if not ptype.nullable:
                    raise self.error(node, f"{pname} may not be None")
                continue
            got = self.expression(argument)
            if ptype.is_struct:
                if got.base != ptype.base or (got.const and not ptype.const):
                    raise self.error(node, f"{pname}: expected {ptype.base}{'' if ptype.const else ' (mutable)'}")
            elif ptype.is_array:
                if not got.is_array or got.base != ptype.base or (ptype.size != "any" and got.size != ptype.size):
                    raise self.error(node, f"{pname}: expected {ptype.base}[{ptype.size}], got {got}")
                if got.nullable and not ptype.nullable:
                    raise self.error(node, f"{pname} may be None here: test it first")
            elif got.is_array:
                raise self.error(node, f"{pname}: expected a scalar")

    def expression(self, node):
        if isinstance(node, ast.Constant):
            if type(node.value) is bool or type(node.value) is int:
                return INT
            if type(node.value) is float:
                return REAL
            raise self.error(node, f"constant {node.value!r}")
        if isinstance(node, ast.Name):
            return self.variable(node.id, node)
        if isinstance(node, ast.Attribute):
            owner = self.expression(node.value)
            struct = self.program.structs.get(owner.base)
            field = struct.field(node.attr) if struct else None
            if field is None:
                raise self.error(node, f"no field {node.attr}")
            return dataclasses.replace(field, const=owner.const)
        if isinstance(node, ast.Subscript):
            base = self.expression(node.value)
            if not base.is_array:
                raise self.error(node, "indexing a scalar")
            if isinstance(node.slice, ast.Slice):
                length = self.slice_length(node.slice)
                return Type(base.base, length, str(length), const=True, view=True)
            if self.expression(node.slice) != INT:
                raise self.error(node, "an index is an int")
            return base.element()
        if isinstance(node, ast.BinOp):
            if not isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div)):
                raise self.error(node, f"operator {type(node.op).__name__}")
            left, right = self.expression(node.left), self.expression(node.right)
            if left.is_array or right.is_array:
                raise self.error(node, "arithmetic is on scalars")
            if isinstance(node.op, ast.Div) and left == INT and right == INT:
                raise self.error(node, "no integer division")
            return REAL if REAL in (left, right) else INT
        if isinstance(node, ast.UnaryOp):
            operand = self.expression(node.operand)
            if operand.is_array:
                raise self.error(node, "arithmetic is on scalars")
            return INT if isinstance(node.op, ast.Not) else operand
        if isinstance(node, ast.BoolOp):
            for value in node.values:
                self.condition(value)
            return INT
        if isinstance(node, ast.Compare):
            for operand in [node.left, *node.comparators]:
                if isinstance(operand, ast.Constant) and operand.value is None:
                    continue
                if self.expression(operand).is_array and not any(isinstance(o, (ast.Is, ast.IsNot)) for o in node.ops):
                    raise self.error(node, "comparisons are of scalars")
            return INT
        if isinstance(node, ast.IfExp):
            self.condition(node.test)
            a, b = self.expression(node.body), self.expression(node.orelse)
            if a.is_array or b.is_array:
                raise self.error(node, "a conditional expression is of scalars")
            return REAL if REAL in (a, b) else INT
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            name = node.func.id
            if name in BUILTINS:
                types = [self.expression(a) for a in node.args]
                if name == "all_finite":
                    if not types or not types[0].is_array or len(types) > 2:
                        raise self.error(node, "all_finite(array) or all_finite(array, count)")
                    if types[0].size == "any" and len(types) != 2:
                        raise self.error(node, "all_finite of an array of any length needs its count")
                    return INT
                if any(t.is_array for t in types):
                    raise self.error(node, f"{name} takes scalars")
                result = BUILTINS[name][2]
                return REAL if result == "real" else INT
            if name in self.program.kernels:
                raise self.error(node, f"the kernel {name} is called in an assignment of its results")
            results = self.call_results(node)
            if len(results) != 1 or results[0][1].is_array:
                raise self.error(node, f"{name} has array or several results: assign them")
            return results[0][1]
        raise self.error(node, f"{type(node).__name__} is not in the language")

    def slice_length(self, node):
        if node.step is not None or node.lower is None or node.upper is None:
            raise self.error(node, "slices are a[i : i + n]")
        upper = node.upper
        if isinstance(node.lower, ast.Constant) and isinstance(upper, ast.Constant):
            return upper.value - node.lower.value
        if not (
            isinstance(upper, ast.BinOp)
            and isinstance(upper.op, ast.Add)
            and ast.dump(upper.left) == ast.dump(node.lower)
            and isinstance(upper.right, ast.Constant)
        ):
            raise self.error(node, "slices are a[i : i + n] with a constant n")
        self.expression(node.lower)
        return upper.right.value


# ---- printing: shared ----------------------------------------------------------------

_PRECEDENCE = {  # higher binds tighter; the same for C and Python on what the language has
    "or": 1,
    "and": 2,
    "not": 3,
    "compare": 4,
    "+": 5,
    "-": 5,
    "*": 6,
    "/": 6,
    "unary": 7,
    "atom": 9,
}
_BINARY = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}
_COMPARE = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}


class _Printer:
    """What the C and Python printers share: the walk, the precedence, the comments."""

    indent_unit = "    "

    def __init__(self, program, function):
        self.program, self.function = program, function
        self.checker = _Checker(program, function)
        self.checker.function = function  # its locals are known
        self.lines = []

    def emit(self, depth, text):
        self.lines.append(self.indent_unit * depth + text if text else "")

    def comment_before(self, node):
        """The full-line comments right above a statement."""
        found, line = [], node.lineno - 1
        while self.program.comments.get((self.function.module, line), ("", False))[1]:
            found.append(self.program.comments[(self.function.module, line)][0])
            line -= 1
        return found[::-1]

    def trailing_comment(self, node):
        """The comment at the end of a statement's (first) line."""
        text, alone = self.program.comments.get((self.function.module, node.lineno), ("", True))
        return None if alone else text

    def attach(self, node, start, comment, marker):
        """A trailing comment on the statement's first line (compound) or its last (simple)."""
        if comment and len(self.lines) > start:
            index = start if isinstance(node, (ast.If, ast.For, ast.While)) else len(self.lines) - 1
            self.lines[index] += marker.format(comment)

    def type_of(self, node):
        return self.checker.expression(node)

    def wrap(self, text, precedence, needed):
        return f"({text})" if precedence < needed else text

    def expr(self, node, needed=0):
        """(text) of an expression at a position needing at least ``needed`` precedence."""
        if isinstance(node, ast.BinOp):
            op = _BINARY[type(node.op)]
            p = _PRECEDENCE[op]
            text = self.binary(node, op, self.expr(node.left, p), self.expr(node.right, p + 1))
            return self.wrap(text, p if op != "/" or not self.ieee_division else _PRECEDENCE["atom"], needed)
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.Not):
                return self.wrap(self.logical_not(self.expr(node.operand, _PRECEDENCE["not"] + 1)), 3, needed)
            sign = "-" if isinstance(node.op, ast.USub) else "+"
            return self.wrap(sign + self.expr(node.operand, _PRECEDENCE["unary"]), _PRECEDENCE["unary"], needed)
        if isinstance(node, ast.BoolOp):
            op = "and" if isinstance(node.op, ast.And) else "or"
            p = _PRECEDENCE[op]
            return self.wrap(self.boolean(op).join(self.expr(v, p + 1) for v in node.values), p, needed)
        if isinstance(node, ast.Compare):
            return self.compare(node, needed)
        if isinstance(node, ast.IfExp):
            return self.wrap(self.conditional(node), 0, needed)
        if isinstance(node, ast.Constant):
            return self.constant(node)
        if isinstance(node, ast.Name):
            return self.name(node.id)
        if isinstance(node, ast.Attribute):
            return self.field(node)
        if isinstance(node, ast.Subscript):
            return self.subscript(node)
        if isinstance(node, ast.Call):
            return self.call(node)
        raise self.checker.error(node, f"cannot print {type(node).__name__}")


# ---- printing: C ---------------------------------------------------------------------


def c_type(type_):
    return "anglestate_real" if type_.base == "real" else "int"


class _CPrinter(_Printer):
    ieee_division = False

    def __init__(self, program, function):
        super().__init__(program, function)
        self.locals = dict(function.locals)
        self.checker.function = dataclasses.replace(function, locals=self.locals)  # scratch locals typed too
        self.renamed = {}
        results = {name for name, _ in function.results[1 if function.returns_value else 0 :]}
        for name in list(self.locals):
            if name in results or name in {p for p, _ in function.params}:
                self.renamed[name] = f"{name}_"
        self.scratch = 0
        params = {p for p, _ in function.params}
        self.outs = {n: f"{n}_out" if n in params else n for n, _ in function.results}

    def name(self, identifier):
        if identifier in CONSTANTS and identifier not in self.locals:
            return CONSTANTS[identifier].c
        return self.renamed.get(identifier, identifier)

    def constant(self, node):
        value = node.value
        if type(value) is bool:
            return "1" if value else "0"
        if type(value) is int:
            return str(value)
        return f"ANGLESTATE_R({value!r})"

    def field(self, node):
        owner = node.value
        if isinstance(owner, ast.Name):
            return f"{self.name(owner.id)}->{node.attr}"
        raise self.checker.error(node, "fields of struct parameters only")

    def subscript(self, node):
        base = self.expr(node.value, _PRECEDENCE["atom"])
        if isinstance(node.slice, ast.Slice):
            return f"&{base}[{self.expr(node.slice.lower)}]"
        return f"{base}[{self.expr(node.slice)}]"

    def binary(self, node, op, left, right):
        lt, rt = self.type_of(node.left), self.type_of(node.right)
        if REAL in (lt, rt):
            if lt == INT:
                left = f"(anglestate_real){self.expr(node.left, _PRECEDENCE['unary'])}"
            if rt == INT:
                right = f"(anglestate_real){self.expr(node.right, _PRECEDENCE['unary'])}"
        return f"{left} {op} {right}"

    def logical_not(self, text):
        return f"!{text}" if text.startswith("(") or text.replace("_", "").replace("->", "").isalnum() else f"!({text})"

    def boolean(self, op):
        return " && " if op == "and" else " || "

    def compare(self, node, needed):
        operands = [node.left, *node.comparators]
        parts = []
        for left, op, right in zip(operands, node.ops, operands[1:]):
            if isinstance(op, (ast.Is, ast.IsNot)):
                parts.append(f"{self.expr(left, 5)} {'==' if isinstance(op, ast.Is) else '!='} 0")
                continue
            lt, rt = self.type_of(left), self.type_of(right)
            a, b = self.expr(left, 5), self.expr(right, 5)
            if lt == INT and rt == REAL:
                a = f"(anglestate_real){self.expr(left, _PRECEDENCE['unary'])}"
            if rt == INT and lt == REAL:
                b = f"(anglestate_real){self.expr(right, _PRECEDENCE['unary'])}"
            parts.append(f"{a} {_COMPARE[type(op)]} {b}")
        if len(parts) == 1:
            return self.wrap(parts[0], 4, needed)
        return self.wrap(" && ".join(f"({p})" for p in parts), 2, needed)

    def conditional(self, node):
        body, orelse = self.expr(node.body, 1), self.expr(node.orelse, 1)
        if self.type_of(node) == REAL:
            if self.type_of(node.body) == INT:
                body = f"(anglestate_real){body}"
            if self.type_of(node.orelse) == INT:
                orelse = f"(anglestate_real){orelse}"
        return f"{self.expr(node.test, 1)} ? {body} : {orelse}"

    def real_argument(self, node):
        text = self.expr(node)
        return f"(anglestate_real){self.expr(node, _PRECEDENCE['unary'])}" if self.type_of(node) == INT else text

    def call(self, node):
        name = node.func.id
        if name in BUILTINS:
            c_name = BUILTINS[name][0]
            if name == "all_finite":
                array = node.args[0]
                count = self.expr(node.args[1]) if len(node.args) == 2 else self.type_of(array).c_size
                return f"{c_name}({self.expr(array)}, {count})"
            if name == "real":
                return f"(anglestate_real){self.expr(node.args[0], _PRECEDENCE['unary'])}"
            return f"{c_name}({', '.join(self.real_argument(a) for a in node.args)})"
        function = self.program.functions[name]
        return f"{self.program.c_function_name(function)}({', '.join(self.arguments(node, function.params))})"

    def arguments(self, node, params):
        texts = []
        for argument, (_, ptype) in zip(node.args, params):
            if isinstance(argument, ast.Constant) and argument.value is None:
                texts.append("0")
            elif ptype == REAL and self.type_of(argument) == INT:
                texts.append(self.real_argument(argument))
            else:
                texts.append(self.expr(argument))
        return texts

    # statements

    def copy(self, depth, target, source, type_):
        helper = "anglestate_program_copy" if type_.base == "real" else "anglestate_program_copy_int"
        self.emit(depth, f"{helper}({target}, {source}, {type_.c_size});")

    def assign(self, depth, target, value):
        if isinstance(value, ast.Call) and isinstance(value.func, ast.Name):
            name = value.func.id
            if name in self.program.kernels or (
                name in self.program.functions and not self.program.functions[name].returns_value
            ):
                return self.tuple_assign(depth, [target], value)
        if isinstance(value, ast.Call) and getattr(value.func, "id", None) in ARRAY_MAKERS:
            type_ = self.locals[target.id]
            fill = "anglestate_program_fill" if type_.base == "real" else "anglestate_program_fill_int"
            zero = {"zeros": "ANGLESTATE_R(0.0)", "izeros": "0", "nans": "(anglestate_real)NAN"}[value.func.id]
            self.emit(depth, f"{fill}({self.name(target.id)}, {type_.c_size}, {zero});")
            return
        type_ = self.type_of(value)
        target_text = self.expr(target)
        if type_.is_array:
            if isinstance(target, ast.Name) and self.locals[target.id].view:
                self.emit(depth, f"{target_text} = {self.expr(value)};")
            else:
                self.copy(depth, target_text, self.expr(value), type_)
            return
        expected = self.type_of(target)
        text = self.real_argument(value) if expected == REAL else self.expr(value)
        if expected == INT and type_ == REAL:
            raise self.checker.error(target, "a real assigned to an int")
        self.emit(depth, f"{target_text} = {text};")

    def scratch_name(self, type_):
        self.scratch += 1
        name = f"unused_{self.scratch}"
        self.locals[name] = type_
        return name

    def tuple_assign(self, depth, targets, value):
        name = value.func.id
        if name in self.program.kernels:
            kernel = self.program.kernels[name]
            outputs = []
            for element, (_, type_) in zip(targets, kernel.outputs):
                target = self.scratch_name(type_) if element.id == "_" else self.name(element.id)
                outputs.append(target if type_.is_array else f"&{target}")
            arguments = [  # a kernel takes a scalar as a 1-element array
                text if ptype.is_array else f"(const anglestate_real[1]){{{text}}}"
                for text, (_, ptype) in zip(self.arguments(value, kernel.inputs), kernel.inputs)
            ]
            self.emit(depth, f"anglestate_{name}_body({', '.join(arguments + outputs)});")  # inline: _inline.h
            return
        function = self.program.functions[name]
        names = [
            self.scratch_name(t) if e.id == "_" else self.name(e.id) for e, (_, t) in zip(targets, function.results)
        ]
        outputs = [n if t.is_array else f"&{n}" for n, (_, t) in zip(names, function.results)]
        call = f"{self.program.c_function_name(function)}"
        arguments = self.arguments(value, function.params)
        if function.returns_value:
            self.emit(depth, f"{names[0]} = {call}({', '.join(arguments + outputs[1:])});")
        else:
            self.emit(depth, f"{call}({', '.join(arguments + outputs)});")

    def return_values(self, depth, node):
        values = node.value.elts if isinstance(node.value, ast.Tuple) else [] if node.value is None else [node.value]
        if len(values) == 1 and len(self.function.results) > 1:  # return f(...): through scratch locals
            names = [self.scratch_name(t) for _, t in self.function.results]
            self.tuple_assign(depth, [ast.Name(id=n) for n in names], values[0])
            values = [ast.Name(id=n) for n in names]
        first = 1 if self.function.returns_value else 0
        for value, (name, type_) in list(zip(values, self.function.results))[first:]:
            name = self.outs[name]
            guard = self.function.exported
            if type_.is_array:
                copy = "anglestate_program_copy" if type_.base == "real" else "anglestate_program_copy_int"
                statement = f"{copy}({name}, {self.expr(value)}, {type_.c_size});"
            else:
                text = self.real_argument(value) if type_ == REAL else self.expr(value)
                statement = f"*{name} = {text};"
            if guard:
                self.emit(depth, f"if ({name} != 0) {{")
                self.emit(depth + 1, statement)
                self.emit(depth, "}")
            else:
                self.emit(depth, statement)
        if self.function.returns_value:
            value, (_, type_) = values[0], self.function.results[0]
            text = self.real_argument(value) if type_ == REAL else self.expr(value)
            self.emit(depth, f"return {text};")
        else:
            self.emit(depth, "return;")

    def block(self, depth, statements):
        for node in statements:
            self.statement(depth, node)

    def statement(self, depth, node):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            return
        for comment in self.comment_before(node):
            self.emit(depth, f"/* {comment} */")
        start = len(self.lines)
        if isinstance(node, ast.Expr) and node.value.func.id == "clear":
            self.emit(depth, f"memset({self.expr(node.value.args[0])}, 0, sizeof *{self.expr(node.value.args[0])});")
        elif isinstance(node, ast.Expr):  # a call of a function without results
            function = self.program.functions[node.value.func.id]
            arguments = ", ".join(self.arguments(node.value, function.params))
            self.emit(depth, f"{self.program.c_function_name(function)}({arguments});")
        elif isinstance(node, ast.Assign):
            target = node.targets[0]
            if isinstance(target, ast.Tuple):
                self.tuple_assign(depth, target.elts, node.value)
            else:
                self.assign(depth, target, node.value)
        elif isinstance(node, ast.AugAssign):
            op = _BINARY[type(node.op)]
            value = self.real_argument(node.value) if self.type_of(node.target) == REAL else self.expr(node.value)
            self.emit(depth, f"{self.expr(node.target)} {op}= {value};")
        elif isinstance(node, ast.If):
            self.if_chain(depth, node, "if")
        elif isinstance(node, ast.While):
            self.emit(depth, f"while ({self.expr(node.test)}) {{")
            self.block(depth + 1, node.body)
            self.emit(depth, "}")
        elif isinstance(node, ast.For):
            args = node.iter.args
            start_text, stop = ("0", self.expr(args[0])) if len(args) == 1 else (self.expr(args[0]), self.expr(args[1]))
            i = self.name(node.target.id)
            self.emit(depth, f"for ({i} = {start_text}; {i} < {stop}; ++{i}) {{")
            self.block(depth + 1, node.body)
            self.emit(depth, "}")
        elif isinstance(node, ast.Return):
            self.return_values(depth, node)
        elif isinstance(node, ast.Break):
            self.emit(depth, "break;")
        elif isinstance(node, ast.Continue):
            self.emit(depth, "continue;")
        self.attach(node, start, self.trailing_comment(node), " /* {} */")

    def if_chain(self, depth, node, keyword):
        self.emit(depth, f"if ({self.expr(node.test)}) {{")
        self.block(depth + 1, node.body)
        orelse = node.orelse
        while len(orelse) == 1 and isinstance(orelse[0], ast.If):
            self.emit(depth, f"}} else if ({self.expr(orelse[0].test)}) {{")
            self.block(depth + 1, orelse[0].body)
            orelse = orelse[0].orelse
        if orelse:
            self.emit(depth, "} else {")
            self.block(depth + 1, orelse)
        self.emit(depth, "}")

    # the whole function

    def signature(self):
        f = self.function
        parameters = []
        for name, type_ in f.params:
            if type_.is_struct:
                struct = self.program.structs[type_.base]
                parameters.append(f"{'const ' if type_.const else ''}{struct.c_name} *{name}")
            elif type_.is_array:
                if type_.size == "any" or type_.nullable:
                    parameters.append(f"const {c_type(type_)} *{name}")
                else:
                    parameters.append(f"const {c_type(type_)} {name}[{type_.c_size}]")
            else:
                parameters.append(f"{c_type(type_)} {name}")
        for name, type_ in f.results[1 if f.returns_value else 0 :]:
            name = self.outs[name]
            parameters.append(
                f"{c_type(type_)} {name}[{type_.c_size}]" if type_.is_array else f"{c_type(type_)} *{name}"
            )
        result = c_type(f.results[0][1]) if f.returns_value else "void"
        head = f"{'' if f.exported else 'static '}{result} {self.program.c_function_name(f)}"
        return head, parameters

    def null_guard(self):
        """An exported function's refusal of NULL pointers: ERR_ARGUMENT, outputs NaN / 0."""
        f = self.function
        pointers = [n for n, t in f.params if (t.is_struct or t.is_array) and not t.nullable]
        if not (f.exported and pointers and f.returns_value):
            return
        self.emit(1, f"if ({' || '.join(f'{p} == 0' for p in pointers)}) {{")
        for name, type_ in f.results[1:]:
            name = self.outs[name]
            self.emit(2, f"if ({name} != 0) {{")
            if type_.is_array:
                fill = "anglestate_program_fill" if type_.base == "real" else "anglestate_program_fill_int"
                value = "(anglestate_real)NAN" if type_.base == "real" else "0"
                self.emit(3, f"{fill}({name}, {type_.c_size}, {value});")
            else:
                self.emit(3, f"*{name} = {'(anglestate_real)NAN' if type_ == REAL else '0'};")
            self.emit(2, "}")
        self.emit(2, "return ANGLESTATE_ERR_ARGUMENT;")
        self.emit(1, "}")

    def declarations(self):
        lines = []
        for name, type_ in self.locals.items():
            c_name = self.name(name)
            if type_.view:
                lines.append(f"const {c_type(type_)} *{c_name} = 0;")
            elif type_.is_array:
                lines.append(f"{c_type(type_)} {c_name}[{type_.c_size}];")
            else:
                lines.append(f"{c_type(type_)} {c_name} = {'ANGLESTATE_R(0.0)' if type_ == REAL else '0'};")
        return lines

    def text(self):
        body_lines = self.lines
        self.lines = []
        self.null_guard()
        guard = self.lines
        self.lines = []
        self.block(1, [s for s in self.function.node.body])
        body = self.lines
        self.lines = body_lines
        declarations = ["    " + d for d in self.declarations()]
        return guard, declarations, body


def c_function(program, function):
    """(doc, head, parameters, declarations, body lines) of one function in C."""
    printer = _CPrinter(program, function)
    guard, declarations, body = printer.text()
    head, parameters = printer.signature()
    return {
        "doc": function.doc,
        "head": head,
        "parameters": parameters,
        "declarations": declarations,
        "body": guard + body,
        "exported": function.exported,
    }


# ---- printing: Python ----------------------------------------------------------------


class _PythonPrinter(_Printer):
    ieee_division = True

    def __init__(self, program, function):
        super().__init__(program, function)
        self.mutable_fields = program.mutable_fields

    def name(self, identifier):
        return identifier

    def constant(self, node):
        value = node.value
        if type(value) is bool:
            return "1" if value else "0"
        return repr(value)

    def field(self, node):
        return f"{self.expr(node.value, _PRECEDENCE['atom'])}.{node.attr}"

    def subscript(self, node):
        base = self.expr(node.value, _PRECEDENCE["atom"])
        if isinstance(node.slice, ast.Slice):
            return f"{base}[{self.expr(node.slice.lower)}:{self.expr(node.slice.upper)}]"
        return f"{base}[{self.expr(node.slice)}]"

    def binary(self, node, op, left, right):
        if op == "/" and not (isinstance(node.right, ast.Constant) and node.right.value not in (0, 0.0)):
            return f"_div({self.expr(node.left)}, {self.expr(node.right)})"
        return f"{left} {op} {right}"

    def logical_not(self, text):
        return f"not {text}"

    def boolean(self, op):
        return f" {op} "

    def compare(self, node, needed):
        parts = [self.expr(node.left, 5)]
        for op, right in zip(node.ops, node.comparators):
            symbol = {ast.Is: "is", ast.IsNot: "is not"}.get(type(op)) or _COMPARE[type(op)]
            parts += [symbol, self.expr(right, 5)]
        return self.wrap(" ".join(parts), 4, needed)

    def conditional(self, node):
        return f"{self.expr(node.body, 1)} if {self.expr(node.test, 1)} else {self.expr(node.orelse, 1)}"

    def call(self, node):
        name = node.func.id
        if name in BUILTINS:
            args = node.args[:1] if name == "all_finite" and len(node.args) == 2 else node.args
            if name == "all_finite" and len(node.args) == 2:
                return f"_all_finite({self.expr(node.args[0], 9)}[:{self.expr(node.args[1])}])"
            return f"{BUILTINS[name][1]}({', '.join(self.expr(a) for a in args)})"
        return f"{name}({', '.join(self.expr(a) for a in node.args)})"

    def is_mutable_value(self, node):
        """A value that may change after it is read: a zeros-made local, a written field."""
        if isinstance(node, ast.Name):
            return node.id in self.function.mutable
        if isinstance(node, ast.Attribute):
            return node.attr in self.mutable_fields
        return False

    def value(self, node):
        text = self.expr(node)
        if self.type_of(node).is_array and self.is_mutable_value(node):
            return f"tuple({text})"
        return text

    def statement(self, depth, node):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            return
        for comment in self.comment_before(node):
            self.emit(depth, f"# {comment}")
        start = len(self.lines)
        if isinstance(node, ast.Expr) and node.value.func.id == "clear":
            self.emit(depth, f"{self.expr(node.value.args[0])}.clear()")
        elif isinstance(node, ast.Expr):  # a call of a function without results
            self.emit(depth, self.expr(node.value))
        elif isinstance(node, ast.Assign):
            target = node.targets[0]
            value = node.value
            if isinstance(value, ast.Call) and getattr(value.func, "id", None) in ARRAY_MAKERS:
                type_ = self.function.locals[target.id]
                self.emit(depth, f"{target.id} = [{ARRAY_MAKERS[value.func.id]}] * {type_.size}")
            elif isinstance(target, ast.Tuple) or (
                isinstance(value, ast.Call) and getattr(value.func, "id", None) in self.program.kernels
            ):
                elements = target.elts if isinstance(target, ast.Tuple) else [target]
                names = ", ".join(e.id for e in elements) + ("," if len(elements) == 1 else "")
                call = value.func.id
                if call in self.program.kernels:  # a kernel takes a scalar as a 1-element sequence
                    inputs = self.program.kernels[call].inputs
                    texts = [
                        self.expr(a) if t.is_array else f"({self.expr(a)},)" for a, (_, t) in zip(value.args, inputs)
                    ]
                    self.emit(depth, f"{names} = _{call}({', '.join(texts)})")
                else:
                    self.emit(depth, f"{names} = {call}({', '.join(self.expr(a) for a in value.args)})")
            elif isinstance(value, ast.Call) and getattr(value.func, "id", None) in self.program.functions:
                self.emit(depth, f"{self.expr(target)} = {self.expr(value)}")
            elif isinstance(target, ast.Attribute) and self.type_of(value).is_array:
                text = self.expr(value)
                if target.attr in self.mutable_fields:
                    self.emit(depth, f"{self.expr(target)} = list({text})")
                else:
                    self.emit(depth, f"{self.expr(target)} = {self.value(value)}")
            else:
                self.emit(depth, f"{self.expr(target)} = {self.value(value)}")
        elif isinstance(node, ast.AugAssign):
            self.emit(depth, f"{self.expr(node.target)} {_BINARY[type(node.op)]}= {self.expr(node.value)}")
        elif isinstance(node, ast.If):
            self.if_chain(depth, node, "if")
        elif isinstance(node, ast.While):
            self.emit(depth, f"while {self.expr(node.test)}:")
            self.block(depth + 1, node.body)
        elif isinstance(node, ast.For):
            args = ", ".join(self.expr(a) for a in node.iter.args)
            self.emit(depth, f"for {node.target.id} in range({args}):")
            self.block(depth + 1, node.body)
        elif isinstance(node, ast.Return):
            values = (
                node.value.elts if isinstance(node.value, ast.Tuple) else [] if node.value is None else [node.value]
            )
            if len(values) == 1 and len(self.function.results) > 1:  # return f(...)
                self.emit(depth, f"return {self.expr(values[0])}")
            else:
                self.emit(depth, f"return {', '.join(self.value(v) for v in values)}".rstrip())
        elif isinstance(node, ast.Break):
            self.emit(depth, "break")
        elif isinstance(node, ast.Continue):
            self.emit(depth, "continue")
        elif isinstance(node, ast.Pass):
            self.emit(depth, "pass")
        self.attach(node, start, self.trailing_comment(node), "  # {}")

    def if_chain(self, depth, node, keyword):
        self.emit(depth, f"{keyword} {self.expr(node.test)}:")
        self.block(depth + 1, node.body)
        if len(node.orelse) == 1 and isinstance(node.orelse[0], ast.If):
            self.if_chain(depth, node.orelse[0], "elif")
        elif node.orelse:
            self.emit(depth, "else:")
            self.block(depth + 1, node.orelse)

    def block(self, depth, statements):
        before = len(self.lines)
        for node in statements:
            self.statement(depth, node)
        if len(self.lines) == before:
            self.emit(depth, "pass")

    def text(self):
        self.block(1, self.function.node.body)
        return self.lines


def python_function(program, function):
    """(name, parameters, doc, body lines) of one function in Python."""
    return {
        "name": function.name,
        "parameters": [n for n, _ in function.params],
        "doc": function.doc,
        "body": _PythonPrinter(program, function).text(),
        "exported": function.exported,
    }


def _kind(type_):
    if type_.is_struct:
        return "state", None
    if type_.nullable:
        return "optional", type_.size
    if type_.is_array:
        return "reals" if type_.base == "real" else "ints", None if type_.size == "any" else type_.size
    return type_.base, None


def export_signature(function):
    """An entry point for the ctypes binding: its parameters and results as (name, kind,
    size), kind "state", "int", "real", "reals", "ints" or "optional" (size None: any length);
    ``outputs`` the results written through out-parameters."""
    results = [(name, *_kind(t)) for name, t in function.results]
    return {
        "name": function.name,
        "parameters": [(name, *_kind(t)) for name, t in function.params],
        "results": results,
        "returns_value": function.returns_value,
        "outputs": results[1:] if function.returns_value else results,
    }


def mutable_fields(program):
    """The struct fields some function writes element by element (lists in Python)."""
    fields = set()
    for function in program.ordered_functions():
        for node in ast.walk(function.node):
            targets = (
                node.targets
                if isinstance(node, ast.Assign)
                else [node.target]
                if isinstance(node, ast.AugAssign)
                else []
            )
            for target in targets:
                if isinstance(target, ast.Subscript) and isinstance(target.value, ast.Attribute):
                    fields.add(target.value.attr)
    return fields


def render_context(program):
    """What the program templates print: the structs, the C and Python functions, the
    constants and kernels each backend needs."""
    program.mutable_fields = mutable_fields(program)
    functions = program.ordered_functions()
    used_constants = sorted(
        {n.id for f in functions for n in ast.walk(f.node) if isinstance(n, ast.Name) and n.id in CONSTANTS}
    )
    kernels = sorted(
        {
            n.func.id
            for f in functions
            for n in ast.walk(f.node)
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id in program.kernels
        }
    )
    structs = []
    for struct in program.structs.values():
        fields = []
        for name, type_, comment in struct.fields:
            declarator = f"{name}[{type_.c_size}]" if type_.is_array else name
            default = (
                f"[{'0.0' if type_.base == 'real' else '0'}] * {type_.size}"
                if type_.is_array
                else ("0.0" if type_.base == "real" else "0")
            )
            fields.append(
                {
                    "name": name,
                    "c_type": c_type(type_),
                    "declarator": declarator,
                    "comment": comment,
                    "default": default,
                }
            )
        structs.append({"name": struct.name, "c_name": struct.c_name, "doc": struct.doc, "fields": fields})
    return {
        "program": program,
        "exports": [export_signature(f) for f in functions if f.exported],
        "structs": structs,
        "c_functions": [c_function(program, f) for f in functions],
        "python_functions": [python_function(program, f) for f in functions],
        "constants": [(n, CONSTANTS[n]) for n in used_constants],
        "kernels": [(k, program.kernels[k].module) for k in kernels],
        "kernel_modules": program.kernel_modules(),
    }


# ---- the templates' filters ------------------------------------------------------------


def _wrap(text, first, rest, width):
    words = text.split(" ")
    lines, line = [], first + words[0]
    for word in words[1:]:
        if len(line) + 1 + len(word) > width and line.strip():
            lines.append(line)
            line = rest + word
        else:
            line += " " + word
    return lines + [line]


def c_comment(doc, width=120):
    """A docstring as a C block comment (its lines kept, long ones wrapped)."""
    if not doc:
        return "/* (no description) */"
    lines = []
    for k, line in enumerate(doc.splitlines()):
        lines += _wrap(line, "/* " if k == 0 else " * ", " * ", width - 3) if line else [" *"]
    return "\n".join(lines) + " */"


def c_comment_body(doc, width=120):
    return "\n".join(
        line for text in doc.splitlines() for line in (_wrap(text, " * ", " * ", width) if text else [" *"])
    )


def c_member(declaration, comment, width=120):
    if not comment:
        return declaration
    one = f"{declaration} /* {comment} */"
    if len(one) + 4 <= width:
        return one
    return f"/* {comment} */\n    {declaration}"


def c_line(line, width=120):
    if len(line) <= width:
        return line
    indent = line[: len(line) - len(line.lstrip())]
    return "\n".join(_wrap(line.lstrip(), indent, indent + " " * 8, width))


def py_constant(value):
    if value != value:
        return "math.nan"
    if value in (float("inf"), -float("inf")):
        return "math.inf" if value > 0 else "-math.inf"
    return repr(value)


def py_docstring(doc):
    return "\n".join(doc.splitlines()[:1] + ["    " + line if line else "" for line in doc.splitlines()[1:]])


_PY_HEADS = ("if ", "elif ", "while ", "return ")


def py_line(line, width=120):
    """A Python line within the width: the expression after its keyword (or its ``=``)
    in parentheses, broken at spaces; a trailing comment goes above."""
    if len(line) <= width:
        return line
    indent = line[: len(line) - len(line.lstrip())]
    code, comment = line.lstrip(), ""
    if "  # " in code:
        code, comment = code.split("  # ", 1)
    if len(indent) + len(code) <= width:
        return f"{indent}# {comment}\n{indent}{code}"
    head = next((h for h in _PY_HEADS if code.startswith(h)), None)
    colon = ""
    if head is not None:
        body = code[len(head) :]
        if head != "return ":
            body, colon = body[:-1], ":"
    elif " = " in code:
        target, body = code.split(" = ", 1)
        head = target + " = "
    else:
        raise ProgramError(f"cannot wrap a Python line of {len(code)} characters: {code[:60]}...")
    inner = indent + "    "
    wrapped = _wrap(body, inner, inner, width)
    text = f"{indent}{head}(\n" + "\n".join(wrapped) + f"\n{indent}){colon}"
    return (f"{indent}# {comment}\n" if comment else "") + text


def py_string(text, indent, width=120):
    """A string literal within the width: one repr, or adjacent reprs in parentheses."""
    one = repr(text)
    if len(indent) + len(one) + 1 <= width:
        return one
    pieces = _wrap(text, "", "", width - len(indent) - 8)
    inner = indent + "    "
    parts = [repr(p + (" " if k < len(pieces) - 1 else "")) for k, p in enumerate(pieces)]
    return "(\n" + "\n".join(inner + p for p in parts) + "\n" + indent + ")"


def py_def(head, parameters, indent="", width=120):
    """``def name(parameters):`` at ``indent``, one parameter a line when too long."""
    one = f"{indent}{head}({', '.join(parameters)}):"
    if len(one) <= width:
        return one
    return f"{indent}{head}(\n" + "".join(f"{indent}    {p},\n" for p in parameters) + f"{indent}):"


FILTERS = {
    "c_comment": c_comment,
    "c_comment_body": c_comment_body,
    "c_member": c_member,
    "c_line": c_line,
    "py_constant": py_constant,
    "py_docstring": py_docstring,
    "py_line": py_line,
    "py_string": py_string,
    "py_def": py_def,
    "py_repr": lambda value: repr(tuple(value) if isinstance(value, list) else value),
}


def render(modules, environment, directory=PROGRAMS_DIR):
    """{path: text} of every program (in ``directory``), from the templates and the kernels
    of ``modules``."""
    kernels = kernel_catalog(modules)
    files = {}
    for name in PROGRAMS:
        context = render_context(load(name, kernels, directory))
        for template, path in (
            ("c/program.h.jinja", f"c/anglestate_{name}.h"),
            ("c/program.c.jinja", f"c/anglestate_{name}.c"),
            ("py/program.py.jinja", f"py/{name}.py"),
            ("py/program_ctypes.py.jinja", f"py/{name}_ctypes.py"),
        ):
            files[path] = environment.get_template(template).render(template=template, **context)
    return files
