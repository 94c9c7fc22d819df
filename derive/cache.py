"""Incremental regeneration: a content-addressed cache of generated files.

The cache lives outside the repository, under the user's cache folder
(``$ANGLESTATE_CACHE_DIR``, else ``$XDG_CACHE_HOME/anglestate``, else
``~/.cache/anglestate``), in ``generate/``. It holds two kinds of entries:

* **run**: every generated file, keyed by everything the output can depend on (the bytes
  of every file under derive/ and templates/, the versions and RECORDs of sympy, mpmath,
  jinja2, MarkupSafe and numpy, the Python version, the sympy ground types). When nothing
  changed, ``anglestate generate --check`` reads this one entry and compares it with the
  disk: no sympy, no jinja2, no derivation.
* **module**: the files of one generated module (``codegen.render_module``), keyed by the
  module's content after derivation (a structural digest of its specs' sympy expressions
  and of every other field but those only verify reads, codegen.VERIFICATION), the
  environment's constants and the bytes of the generator (codegen.py and the derive/
  files it imports, the templates). An edit to one model or
  one spec re-derives the specs (cheap) but runs CSE, printing and rendering again only
  for the modules whose content changed.

An entry is a JSON file named by its key that repeats its key and carries the SHA-256 of
its files; it is trusted only when its format, kind and key match and the digest checks
out, and is otherwise ignored (and rewritten by the run that needed it). Entries are
written to a temporary file in the same folder and renamed into place, so a concurrent
reader sees a whole entry or none. The least recently used entries beyond ``KEEP`` are
removed.

Nothing here imports sympy or jinja2 at import time.
"""

import dataclasses
import hashlib
import importlib.util
import json
import os
import sys
import tempfile
from pathlib import Path

FORMAT = 1
ENVIRONMENT_VARIABLE = "ANGLESTATE_CACHE_DIR"
KEEP = {"run": 16, "module": 128}

DERIVE_ROOT = Path(__file__).resolve().parent
PACKAGE = __name__.rpartition(".")[0]  # anglestate.derive
DISTRIBUTIONS = ("sympy", "mpmath", "jinja2", "markupsafe", "numpy", "gmpy2", "flint")
GENERATOR_ROOT = "codegen"  # with what it imports: the derive/ modules that render a module
GENERATOR_FILES = ("cache", "files", "generate")  # and these files themselves (generate imports derivation)


def cache_root():
    """The cache folder (not created)."""
    explicit = os.environ.get(ENVIRONMENT_VARIABLE)
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "anglestate"


def _sha256(data):
    return hashlib.sha256(data).hexdigest()


def _templates_root():
    spec = importlib.util.find_spec("anglestate.templates")
    return Path(next(iter(spec.submodule_search_locations))).resolve()


def _tree(root):
    """[(relative path, sha256)] of every file under root but caches, sorted."""
    entries = []
    for path in sorted(root.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc":
            entries.append((path.relative_to(root).as_posix(), _sha256(path.read_bytes())))
    return entries


def _distribution(name):
    """'<dist-info name> <sha256 of its RECORD>' of the installed package ``name``, or a
    hash of its files when no dist-info sits beside it, or 'absent'."""
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.origin:
        return f"{name} absent"
    origin = Path(spec.origin).resolve()
    package = origin.parent if origin.name == "__init__.py" else origin
    site = package.parent
    wanted = name.lower().replace("-", "_")
    try:
        names = sorted(os.listdir(site))
    except OSError:
        names = []
    for entry in names:
        stem, _, suffix = entry.rpartition(".")
        if suffix in ("dist-info", "egg-info") and stem.split("-")[0].lower().replace("-", "_") == wanted:
            record = site / entry / ("RECORD" if suffix == "dist-info" else "SOURCES.txt")
            try:
                return f"{entry} {_sha256(record.read_bytes())}"
            except OSError:
                return entry
    if package.is_dir():  # a source checkout: hash what is there
        return f"{name} " + _sha256(repr(_tree(package)).encode())
    return f"{name} {_sha256(package.read_bytes())}"


def _environment():
    """What besides derive/ and templates/ can change the output."""
    return {
        "format": FORMAT,
        "python": [sys.implementation.name, list(sys.version_info[:3])],
        "distributions": [_distribution(name) for name in DISTRIBUTIONS],
        "ground_types": os.environ.get("SYMPY_GROUND_TYPES", ""),
    }


def _key(kind, *parts):
    return _sha256(json.dumps([kind, *parts], sort_keys=True, ensure_ascii=False).encode())


def _sources(derive_root=DERIVE_ROOT, templates_root=None):
    return [_tree(Path(derive_root)), _tree(Path(templates_root or _templates_root()))]


def run_key(derive_root=DERIVE_ROOT, templates_root=None):
    """The key of the whole output: derive/, templates/ and the environment."""
    return _key("run", _environment(), *_sources(derive_root, templates_root))


SOURCES_AT_IMPORT = _sources()
"""derive/ and templates/ as they were when the package was imported (derive/__init__.py
imports this module first): a process whose code may be older than the files on disk
(an edit during a long session) must not store entries under the files' key."""


def sources_unchanged():
    """True when derive/ and templates/ are as they were when the package was imported."""
    return _sources() == SOURCES_AT_IMPORT


# ---- the generator's own sources --------------------------------------------------------


def _local_imports(path):
    """Names of the derive/ modules that a derive/ source imports (relative imports)."""
    import ast

    names = set()
    for node in ast.walk(ast.parse(path.read_bytes(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
                names.add(node.module.split(".")[0])
            else:
                names.update(alias.name.split(".")[0] for alias in node.names)
    return {n for n in names if (DERIVE_ROOT / f"{n}.py").is_file()}


def generator_sources():
    """[(file, sha256)] of the derive/ modules that render a module (codegen.py and what it
    imports, the cache and entry point): everything but the models and derivation.py,
    whose effect on a module is its content."""
    pending, seen = [GENERATOR_ROOT], set(GENERATOR_FILES)
    while pending:
        name = pending.pop()
        if name in seen or not (DERIVE_ROOT / f"{name}.py").is_file():
            continue
        seen.add(name)
        pending.extend(_local_imports(DERIVE_ROOT / f"{name}.py"))
    return [(f"{n}.py", _sha256((DERIVE_ROOT / f"{n}.py").read_bytes())) for n in sorted(seen)]


# ---- module content ---------------------------------------------------------------------


class Unhashable(Exception):
    """A value whose content the digest cannot describe: the module is not cached."""


class _Digest:
    """A structural digest of modules: dataclasses field by field (but the fields whose
    metadata says ``generated: False``), sympy expressions as
    the nodes of their DAG (each distinct node once, numbered by content in post-order), classes by
    qualified name plus, for classes defined under derive/, their file's bytes (a printer
    hook in a model changes the output)."""

    def __init__(self):
        import sympy

        self.sympy = sympy
        self.nodes = []  # one line per distinct expression node
        self.numbers = {}  # line -> its number
        self.memo = {}  # id(node) -> (node, number): kept alive so that ids stay unique
        self.names = {}
        self.files = {}

    def _name(self, value):
        """module.qualname of a class or function; the bytes of its file when under derive/."""
        try:
            return self.names[value]
        except (KeyError, TypeError):
            pass
        module_name, qualname = getattr(value, "__module__", None), getattr(value, "__qualname__", None)
        if not (module_name and qualname):
            raise Unhashable(f"no content digest for {value!r}")
        path = getattr(sys.modules.get(module_name), "__file__", None)
        if path and Path(path).resolve().parent == DERIVE_ROOT:
            self.files[module_name] = _sha256(Path(path).read_bytes())
        name = f"{module_name}.{qualname}"
        try:
            self.names[value] = name
        except TypeError:
            pass
        return name

    def expression(self, expr):
        entry = self.memo.get(id(expr))  # by identity: linear in the DAG, and Float(1) == 1 cannot mix
        if entry is None:
            if isinstance(expr, self.sympy.Dummy):
                raise Unhashable("a Dummy symbol (its index changes from run to run)")
            name = self._name(type(expr))
            if expr.args:
                line = f"{name}({', '.join(self.value(a) for a in expr.args)})"
            else:
                line = f"{name} {self.sympy.srepr(expr)}"
            number = self.numbers.get(line)
            if number is None:  # numbered by content: object sharing does not matter
                number = self.numbers[line] = len(self.nodes)
                self.nodes.append(line)
            entry = (expr, number)
            self.memo[id(expr)] = entry
        return f"#{entry[1]}"

    def value(self, value):
        sympy = self.sympy
        if isinstance(value, sympy.Basic):
            return self.expression(value)
        if isinstance(value, sympy.MatrixBase):
            return "M" + repr((value.shape, [self.value(e) for e in value]))
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            fields = [
                (f.name, self.value(getattr(value, f.name)))
                for f in dataclasses.fields(value)
                if f.metadata.get("generated", True)  # not what only verify reads (codegen.VERIFICATION)
            ]
            return "D" + repr((self._name(type(value)), fields))
        if isinstance(value, (tuple, list)):
            return ("T" if isinstance(value, tuple) else "L") + repr([self.value(v) for v in value])
        if isinstance(value, dict):
            items = sorted((self.value(k), self.value(v)) for k, v in value.items())
            return "Y" + repr(items)
        if value is None or isinstance(value, (bool, int, float, str, bytes)):
            return "V" + repr((type(value).__name__, value))
        if isinstance(value, type) or callable(value):
            return "F" + self._name(value)
        raise Unhashable(f"no content digest for {type(value).__name__}")

    def of(self, value):
        """The digest of value, with the expression nodes it refers to."""
        top = self.value(value)
        return _sha256("\n".join(self.nodes + [top]).encode())


def module_keys(modules, constants):
    """[key or None (not cacheable)] of each module, given the environment's constants."""
    generator = [generator_sources(), _tree(_templates_root()), _environment()]
    try:
        digest = _Digest()
        shared = [digest.of(constants), sorted(digest.files.items())]
    except Unhashable:
        return [None for _ in modules]
    keys = []
    for module in modules:
        digest = _Digest()  # per module: the files of the classes it uses are its own
        try:
            content = digest.of(module)
        except Unhashable:
            keys.append(None)
            continue
        keys.append(_key("module", generator, shared, content, sorted(digest.files.items())))
    return keys


# ---- entries ----------------------------------------------------------------------------


def _files_digest(files):
    return _sha256(json.dumps(files, sort_keys=True, ensure_ascii=False).encode())


def _entry_path(root, kind, key):
    return Path(root) / "generate" / f"{kind}-{key}.json"


def read(kind, key, root=None):
    """{path: text} of a verified entry, or None (absent, corrupt, foreign or truncated)."""
    path = _entry_path(root or cache_root(), kind, key)
    try:
        entry = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError):
        return None
    if not (
        isinstance(entry, dict)
        and entry.get("format") == FORMAT
        and entry.get("kind") == kind
        and entry.get("key") == key
        and isinstance(entry.get("files"), dict)
        and all(isinstance(p, str) and isinstance(t, str) for p, t in entry["files"].items())
        and entry.get("sha256") == _files_digest(entry["files"])
    ):
        return None
    try:
        os.utime(path)  # recently used
    except OSError:
        pass
    return entry["files"]


def write(kind, key, files, root=None):
    """Store an entry atomically (temporary file, then rename); False when the cache
    cannot be written (read-only, full), which only costs the next run its speed."""
    path = _entry_path(root or cache_root(), kind, key)
    entry = {"format": FORMAT, "kind": kind, "key": key, "sha256": _files_digest(files), "files": files}
    data = json.dumps(entry, sort_keys=True, ensure_ascii=False).encode("utf-8")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{kind}-", suffix=".tmp")
        try:
            with os.fdopen(handle, "wb") as f:
                f.write(data)
            os.replace(temporary, path)
        except BaseException:
            try:
                os.unlink(temporary)
            except OSError:
                pass
            raise
        _prune(path, kind)
        return True
    except OSError:
        return False


def _prune(written, kind):
    """Remove the least recently used entries of a kind beyond KEEP, never the one just written."""
    entries = []
    for path in written.parent.glob(f"{kind}-*.json"):
        try:
            entries.append((path == written, path.stat().st_mtime_ns, path.name, path))
        except OSError:
            pass
    for *_, path in sorted(entries, reverse=True)[KEEP[kind] :]:
        try:
            path.unlink()
        except OSError:
            pass
