"""What the C and Python printings share: the walk over expressions, the precedence, the comments."""

import ast

from .checker import Checker

PRECEDENCE = {  # higher binds tighter; the same for C and Python on what the language has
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
BINARY = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}
COMPARE = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}


class Printer:
    """What the C and Python printers share: the walk, the precedence, the comments."""

    indent_unit = "    "

    def __init__(self, program, function):
        self.program, self.function = program, function
        self.checker = Checker(program, function)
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

    def boolean_operand(self, op):
        """The precedence an operand of ``and``/``or`` needs (tighter than the operator)."""
        return PRECEDENCE[op] + 1

    def expr(self, node, needed=0):
        """(text) of an expression at a position needing at least ``needed`` precedence."""
        if isinstance(node, ast.BinOp):
            op = BINARY[type(node.op)]
            p = PRECEDENCE[op]
            text = self.binary(node, op, self.expr(node.left, p), self.expr(node.right, p + 1))
            return self.wrap(text, p if op != "/" or not self.ieee_division else PRECEDENCE["atom"], needed)
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.Not):
                return self.wrap(self.logical_not(self.expr(node.operand, PRECEDENCE["not"] + 1)), 3, needed)
            sign = "-" if isinstance(node.op, ast.USub) else "+"
            return self.wrap(sign + self.expr(node.operand, PRECEDENCE["unary"]), PRECEDENCE["unary"], needed)
        if isinstance(node, ast.BoolOp):
            op = "and" if isinstance(node.op, ast.And) else "or"
            p = PRECEDENCE[op]
            operand = self.boolean_operand(op)
            return self.wrap(self.boolean(op).join(self.expr(v, operand) for v in node.values), p, needed)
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
