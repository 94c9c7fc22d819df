"""The translator's model: the statuses, the constants and builtins of the language, the
types, and a loaded Program (its structs, functions and the kernels it calls)."""

import ast
import dataclasses
from pathlib import Path

PROGRAMS_DIR = Path(__file__).resolve().parent.parent / "programs"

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
    "MAX_CALIBRATION": Constant("ANGLESTATE_MAX_CALIBRATION", 3, "the calibration states a filter can carry"),
    "ODOMETRY_RUN": Constant("ANGLESTATE_ODOMETRY_RUN", 32, "the most odom rows predict_odometry takes in one call"),
    "ODOMETRY_ROW": Constant("ANGLESTATE_ODOMETRY_ROW", 16, "the reals predict_odometry gives per row"),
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


def located_error(path, node, message):
    return ProgramError(f"{path}:{getattr(node, 'lineno', 0)}: {message}")


def constant_value(node, path):
    """The Python value and C text of a size expression of ints and named constants."""
    if isinstance(node, ast.Constant) and type(node.value) is int:
        return node.value, str(node.value)
    if isinstance(node, ast.Name) and node.id in CONSTANTS and type(CONSTANTS[node.id].value) is int:
        return CONSTANTS[node.id].value, CONSTANTS[node.id].c
    if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Mult, ast.Add)):
        (a, ac), (b, bc) = constant_value(node.left, path), constant_value(node.right, path)
        if isinstance(node.op, ast.Mult):
            return a * b, f"{ac} * {bc}"
        return a + b, f"{ac} + {bc}"
    raise located_error(path, node, f"an array size must be an int or a named int constant, got {ast.unparse(node)}")
