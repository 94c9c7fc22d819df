"""A program function printed as Python (floats, lists; IEEE division)."""

import ast

from .model import ARRAY_MAKERS, BUILTINS
from .printer import BINARY, COMPARE, PRECEDENCE, Printer


class PythonPrinter(Printer):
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
        return f"{self.expr(node.value, PRECEDENCE['atom'])}.{node.attr}"

    def subscript(self, node):
        base = self.expr(node.value, PRECEDENCE["atom"])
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
            symbol = {ast.Is: "is", ast.IsNot: "is not"}.get(type(op)) or COMPARE[type(op)]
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
            self.emit(depth, f"{self.expr(node.target)} {BINARY[type(node.op)]}= {self.expr(node.value)}")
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
        "body": PythonPrinter(program, function).text(),
        "exported": function.exported,
    }
