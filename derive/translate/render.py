"""The programs rendered: the templates' context of a Program, the text filters the
templates use, and ``render`` ({path: text} of every program)."""

import ast

from .c_printer import c_function, c_type
from .model import CONSTANTS, PROGRAMS, PROGRAMS_DIR, ProgramError, kernel_catalog
from .python_printer import python_function
from .reader import load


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
