"""In-place NumPy kernels: printed statements lowered to one ufunc call per operation.

An expression kernel (``triangulate``) allocates a temporary array for every operation and
frees it again; at the runtime's chunk of rows that is a fresh 64-128 KB buffer ~200 times
per chunk, and cache misses on each. Its in-place twin (``triangulate_into``) performs the
same operations as ufunc calls with ``out=``, into the buffers of a workspace that the
caller allocates once and reuses for every chunk (docs/mathematics.md, "The in-place
lowering").

The lowering reads the printed NumPy code with ``ast`` and keeps Python's evaluation
order: the left operand before the right, arguments left to right. A ufunc computes the
same IEEE operation whatever its ``out`` buffer, so both kernels give bit-identical results
(tests/test_in_place.py). Only operations that depend on the row input (the bearings) are
lowered; the rest (landmark-only terms, the same for every row when the landmarks are
shared) stay plain expressions, evaluated once per call at whatever shape they have.
Buffers are assigned by a linear scan over the instructions: a buffer is free again after
the last instruction that reads it, and an operation may write into the buffer of an
operand it reads last (an exact overlap, which ufuncs allow).

The helpers of the expression kernels are expanded here into the same steps:
``_sin_cos_tangent`` (SIN_COS_TANGENT), ``_wrap_angle`` (WRAP_ANGLE, then an in-place
fold) and ``_infinity_unless_positive`` (1/((x > 0) & (y > 0)) − 1: exactly 0 or +inf). Anything else
(``_sin_cos``, ``_atan2``: the modules with those have no in-place kernels) is refused.
"""

import ast
import dataclasses

WRAP_ANGLE = "a - 2.0 * np.pi * np.ceil((a - np.pi) / (2.0 * np.pi))"
"""a − 2π·ceil((a − π)/2π), the unfolded wrap onto (−π, π] of _helpers._wrap_angle."""

SIN_COS_TANGENT = (
    ("h", "np.tan(x * 0.5)"),
    ("q", "2.0 / (1.0 + h * h)"),
    ("sine", "h * q"),
    ("cosine", "q - 1.0"),
)
"""(sin x, cos x) from h = tan(x/2): sin = 2h/(1 + h²), cos = 2/(1 + h²) − 1, the steps of
_helpers._sin_cos_tangent. At x = π, h ≈ 1.6e16 is finite and q ≈ 0, so (≈0, −1), never
NaN (|tan| of a double stays below ~1e19: h² never overflows). Within 4.5e-16 absolute of
the exact values; relative to a cosine near 0 that is coarse (q − 1 cancels), as for any
sin/cos of a rounded bearing difference."""

_BINARY = {ast.Add: "np.add", ast.Sub: "np.subtract", ast.Mult: "np.multiply", ast.Div: "np.divide"}
_UFUNCS = {"np.abs", "np.arctan2", "np.ceil", "np.copysign", "np.maximum", "np.minimum", "np.sqrt", "np.tan"}
_KINDS = {"float": "w", "bool": "m"}


@dataclasses.dataclass
class _Instruction:
    """``function(operands..., out)`` (np.copyto: ``(out, operand)``); operands are
    register numbers or code (str)."""

    function: str  # a NumPy function (np.add, np.copyto, ...) or a helper (_fold_wrapped)
    operands: list
    out: object = None  # a register number, a fixed target (str), or None (in place)


@dataclasses.dataclass
class LoweredFunction:
    """An in-place kernel's body: ``plain`` statements [(name, code)], then ``calls``
    (code lines), with ``buffers`` {kind: count} of the workspace it needs."""

    plain: list
    calls: list
    buffers: dict

    @property
    def names(self):
        """The workspace's unpacked names, in order: w0.., m0.."""
        return [f"{prefix}{k}" for kind, prefix in _KINDS.items() for k in range(self.buffers[kind])]


class _Lowering:
    def __init__(self, row_names):
        self.rows = {name: None for name in row_names}  # name -> register (None: an input)
        self.instructions = []
        self.kinds = []  # per register
        self.plain = []

    # ---- registers and instructions --------------------------------------------------

    def _register(self, kind="float"):
        self.kinds.append(kind)
        return len(self.kinds) - 1

    def _emit(self, function, operands, kind="float"):
        register = self._register(kind)
        self.instructions.append(_Instruction(function, list(operands), register))
        return register

    # ---- expressions -------------------------------------------------------------------

    def _is_row(self, node, scope):
        return any(isinstance(n, ast.Name) and (n.id in scope or n.id in self.rows) for n in ast.walk(node))

    def _operand(self, node, scope):
        """A register for a row expression (an input row's name as code), else its code."""
        if not self._is_row(node, scope):
            return ast.unparse(node)
        if isinstance(node, ast.Name):
            register = scope[node.id] if node.id in scope else self.rows[node.id]
            return node.id if register is None else register
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            left = self._operand(node.left, scope)
            right = self._operand(node.right, scope)
            return self._emit(_BINARY[type(node.op)], [left, right])
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return self._emit("np.negative", [self._operand(node.operand, scope)])
        if isinstance(node, ast.Call) and not node.keywords:
            name = ast.unparse(node.func)
            arguments = [self._operand(a, scope) for a in node.args]
            if name in _UFUNCS:
                return self._emit(name, arguments)
            if name == "_wrap_angle":
                return self._wrap_angle(*arguments)
            if name == "_infinity_unless_positive":
                return self._infinity_unless_positive(*arguments)
            raise NotImplementedError(f"in-place lowering: no rule for {name}()")
        raise NotImplementedError(f"in-place lowering: no rule for {ast.unparse(node)}")

    def _lower(self, code, scope=None):
        return self._operand(ast.parse(code, mode="eval").body, scope or {})

    def _wrap_angle(self, angle):
        wrapped = self._lower(WRAP_ANGLE, {"a": angle})
        self.instructions.append(_Instruction("_fold_wrapped", [wrapped]))
        return wrapped

    def _infinity_unless_positive(self, x, y):
        positive = self._emit(
            "np.logical_and",
            [self._emit("np.greater", [x, "0.0"], kind="bool"), self._emit("np.greater", [y, "0.0"], kind="bool")],
            kind="bool",
        )
        return self._emit("np.subtract", [self._emit("np.divide", ["1.0", positive]), "1.0"])

    def _sin_cos_tangent(self, argument):
        """(sine, cosine) registers: _helpers._sin_cos_tangent step by step."""
        scope = {"x": argument}
        for name, expression in SIN_COS_TANGENT:
            scope[name] = self._lower(expression, scope)
        return scope["sine"], scope["cosine"]

    # ---- statements --------------------------------------------------------------------

    def statement(self, name, code):
        """``name = code`` (or ``s, c = _sin_cos_tangent(a)``), lowered when it depends on a row."""
        tree = ast.parse(code, mode="eval").body
        if not self._is_row(tree, {}):
            self.plain.append((name, code))
            return
        if ", " in name:
            call = tree
            if not (isinstance(call, ast.Call) and ast.unparse(call.func) == "_sin_cos_tangent"):
                raise NotImplementedError(f"in-place lowering: no rule for {code}")
            pair = self._sin_cos_tangent(self._operand(call.args[0], {}))
            for target, register in zip(name.split(", "), pair):
                if target != "_":
                    self.rows[target] = register
            return
        register = self._operand(tree, {})
        if isinstance(register, int):
            self.rows[name] = register
        else:  # another name for a row input
            self.plain.append((name, register))
            self.rows[name] = None

    def output(self, target, code):
        """Copy an output entry into ``target`` (an out array's column, as code); finish()
        has the entry computed there directly when nothing else reads it."""
        tree = ast.parse(code, mode="eval").body
        value = self._operand(tree, {}) if self._is_row(tree, {}) else code
        self.instructions.append(_Instruction("np.copyto", [value], target))

    # ---- buffers -----------------------------------------------------------------------

    def _constant(self, code, constants):
        """The name of a 0-d (or per-row) float array of a row-independent operand: NumPy
        takes those faster than Python floats or NumPy scalars."""
        if code in self.rows:
            return code
        if code not in constants:
            constants[code] = f"k{len(constants)}"
            self.plain.append((constants[code], f"np.asarray({code}, dtype=np.float64)"))
        return constants[code]

    def _write_outputs_directly(self):
        """A copy into an output of a value nothing else reads (no later statement, no
        in-place fix-up): its producer writes into the output instead."""
        readers, producer = {}, {}
        for instruction in self.instructions:
            for operand in instruction.operands:
                if isinstance(operand, int):
                    readers[operand] = readers.get(operand, 0) + 1
            if isinstance(instruction.out, int):
                producer[instruction.out] = instruction
        kept = []
        for instruction in self.instructions:
            (value, *_) = instruction.operands
            if (
                instruction.function == "np.copyto"
                and isinstance(value, int)
                and readers[value] == 1
                and value in producer
            ):
                producer[value].out = instruction.out
                continue
            kept.append(instruction)
        self.instructions = kept

    def finish(self):
        """Hoist the constants, assign buffers by a linear scan, alias the NumPy functions
        as locals and pass out positionally; the LoweredFunction."""
        self._write_outputs_directly()
        last_use = {}
        for k, instruction in enumerate(self.instructions):
            for operand in instruction.operands:
                if isinstance(operand, int):
                    last_use[operand] = k
        free = {kind: [] for kind in _KINDS}
        count = {kind: 0 for kind in _KINDS}
        buffer, constants, functions, calls = {}, {}, {}, []
        for k, instruction in enumerate(self.instructions):
            texts = [buffer[o] if isinstance(o, int) else self._constant(o, constants) for o in instruction.operands]
            for operand in dict.fromkeys(o for o in instruction.operands if isinstance(o, int)):
                if last_use[operand] == k:
                    free[self.kinds[operand]].append(buffer[operand])
            out = instruction.out
            if isinstance(out, int):
                kind = self.kinds[out]
                if free[kind]:
                    buffer[out] = free[kind].pop()
                else:
                    buffer[out] = f"{_KINDS[kind]}{count[kind]}"
                    count[kind] += 1
                if out not in last_use:  # never read (an unused half of a pair): free again
                    free[kind].append(buffer[out])
                out = buffer[out]
            function = instruction.function
            if function.startswith("np."):
                function = functions.setdefault(function, function.replace(".", "_"))
            if instruction.function == "np.copyto":  # the destination first
                texts.insert(0, out)
            elif out is not None:
                texts.append(out)
            calls.append(f"{function}({', '.join(texts)})")
        if functions:
            self.plain.insert(0, (", ".join(functions.values()), ", ".join(functions)))
        return LoweredFunction(self.plain, calls, count)


def lower(printed, row_input):
    """The LoweredFunction of a PrintedFunction (NumPy) whose rows come from the input
    named ``row_input``."""
    row_names = [symbol for argument, used in printed.used_inputs if argument.name == row_input for _, symbol in used]
    lowering = _Lowering(row_names)
    for argument, used in printed.used_inputs:
        for index, symbol in used:
            lowering.plain.append((symbol, f"{argument.name}[..., {index}]"))
    for name, code in printed.statements:
        lowering.statement(name, code)
    for argument, codes in printed.outputs:
        for j, code in enumerate(codes):
            target = f"out_{argument.name}" if argument.shape == () else f"out_{argument.name}[:, {j}]"
            lowering.output(target, code)
    return lowering.finish()
