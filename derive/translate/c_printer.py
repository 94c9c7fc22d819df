"""A program function printed as C99."""

import ast
import dataclasses

from .model import ARRAY_MAKERS, BUILTINS, CONSTANTS, INT, REAL
from .printer import BINARY, COMPARE, PRECEDENCE, Printer


def c_type(type_):
    return "anglestate_real" if type_.base == "real" else "int"


class CPrinter(Printer):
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
        base = self.expr(node.value, PRECEDENCE["atom"])
        if isinstance(node.slice, ast.Slice):
            return f"&{base}[{self.expr(node.slice.lower)}]"
        return f"{base}[{self.expr(node.slice)}]"

    def binary(self, node, op, left, right):
        lt, rt = self.type_of(node.left), self.type_of(node.right)
        if REAL in (lt, rt):
            if lt == INT:
                left = f"(anglestate_real){self.expr(node.left, PRECEDENCE['unary'])}"
            if rt == INT:
                right = f"(anglestate_real){self.expr(node.right, PRECEDENCE['unary'])}"
        return f"{left} {op} {right}"

    def logical_not(self, text):
        return f"!{text}" if text.startswith("(") or text.replace("_", "").replace("->", "").isalnum() else f"!({text})"

    def boolean(self, op):
        return " && " if op == "and" else " || "

    def boolean_operand(self, op):
        """An ``and`` inside an ``or`` in parentheses (C's -Wparentheses asks for them)."""
        return PRECEDENCE["and"] + 1 if op == "or" else PRECEDENCE[op] + 1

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
                a = f"(anglestate_real){self.expr(left, PRECEDENCE['unary'])}"
            if rt == INT and lt == REAL:
                b = f"(anglestate_real){self.expr(right, PRECEDENCE['unary'])}"
            parts.append(f"{a} {COMPARE[type(op)]} {b}")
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
        return f"(anglestate_real){self.expr(node, PRECEDENCE['unary'])}" if self.type_of(node) == INT else text

    def call(self, node):
        name = node.func.id
        if name in BUILTINS:
            c_name = BUILTINS[name][0]
            if name == "all_finite":
                array = node.args[0]
                count = self.expr(node.args[1]) if len(node.args) == 2 else self.type_of(array).c_size
                return f"{c_name}({self.expr(array)}, {count})"
            if name == "real":
                return f"(anglestate_real){self.expr(node.args[0], PRECEDENCE['unary'])}"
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
            op = BINARY[type(node.op)]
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
    printer = CPrinter(program, function)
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
