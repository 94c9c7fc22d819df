"""Type checking of a program function: the locals' types inferred, what the language lacks refused."""

import ast
import dataclasses

from .model import ARRAY_MAKERS, BUILTINS, CONSTANTS, INT, REAL, Type, constant_value, located_error


class Checker:
    """Infers the locals' types of one function and refuses what the language lacks."""

    def __init__(self, program, function):
        self.program, self.function = program, function
        self.path = program.path.parent / f"{function.module}.py"
        self.params = dict(function.params)

    def error(self, node, message):
        return located_error(self.path, node, f"{self.function.name}: {message}")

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
            size, c_size = constant_value(value.args[0], self.path)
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
