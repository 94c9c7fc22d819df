"""Reading a program: its module parsed with ``ast``, annotations to Types, comments kept,
every function type-checked (``load``)."""

import ast
import dataclasses
import io
import tokenize
from pathlib import Path

from .checker import Checker
from .model import (
    INT,
    PROGRAMS_DIR,
    REAL,
    Function,
    Program,
    Struct,
    Type,
    constant_value,
    located_error,
)


def _comments(text):
    """{line: (comment, alone on its line?)} of every comment in a source (its text after '#')."""
    found = {}
    for token in tokenize.generate_tokens(io.StringIO(text).readline):
        if token.type == tokenize.COMMENT:
            found[token.start[0]] = (token.string[1:].strip(), token.line.strip().startswith("#"))
    return found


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
            size, c_size = constant_value(node.slice, path)
            return Type(base, size, c_size)
        if outer == "Ref":
            inner = _annotation(node.slice, path, structs)
            if not inner.is_struct:
                raise located_error(path, node, "Ref[...] takes a struct")
            return dataclasses.replace(inner, const=True)
        if outer == "Optional":
            inner = _annotation(node.slice, path, structs)
            return dataclasses.replace(inner, nullable=True, const=True)
    raise located_error(path, node, f"not a type of the language: {ast.unparse(node)}")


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
                raise located_error(path, node, "a class must be a @struct(c_name)")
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


def _program_imports(name, directory):
    """The program modules a module imports (relative imports other than language, kernels)."""
    tree = ast.parse((Path(directory) / f"{name}.py").read_text(encoding="utf-8"))
    return [
        node.module
        for node in tree.body
        if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module not in ("language", "kernels")
    ]


def _dependencies(name, directory):
    """Every program module ``name`` uses, directly or not, each after the ones it uses."""
    order, seen = [], {name}

    def visit(module):
        for used in _program_imports(module, directory):
            if used not in seen:
                seen.add(used)
                visit(used)
                order.append(used)

    visit(name)
    return order


def load(name, kernels, directory=PROGRAMS_DIR):
    """The Program of <directory>/<name>.py (derive/programs/ by default) and of the program
    modules it uses, directly or not, type-checked (ProgramError otherwise)."""
    structs, functions, comments = {}, {}, {}
    doc, prefix, _, path = _parse_module(name, structs, functions, comments, directory)
    own = [n for n, f in functions.items() if f.module == name]
    uses = _dependencies(name, directory)
    for used in uses:
        _parse_module(used, structs, functions, comments, directory)
    program = Program(name, path, doc, prefix, structs, functions, own, uses, comments, kernels)
    for function in program.ordered_functions():
        Checker(program, function).check()
    return program
