"""Building anglestate's C: one compiler, one set of flags, one cache, for everything that
compiles it (the filters' C backend here, the tests, the fuzzers, the bench).

``compiler()`` is ``$CC`` (split like a shell word list) or ``cc``; ``FLAGS`` the flags every
build starts from (C99, -O2, position independent, no floating-point contraction, so that
a double build takes the Python backend's steps to the bit); ``WARNINGS`` the strict set
the tests compile with. ``library()`` builds the generated C (and runtime/c) into one
shared library in the user's cache folder (``$ANGLESTATE_CACHE_DIR``, else
``$XDG_CACHE_HOME/anglestate``, else ``~/.cache/anglestate``, in ``c/``), named by a hash of
the sources, the compiler (path and ``--version``) and the flags; a library is trusted only
when the SHA-256 of its bytes matches the manifest beside it and it reports the key it was
built for (anglestate_build_key); anything else is rebuilt. Both files are written under a
temporary name in the same folder and renamed into place: a concurrent process sees a
whole library or none.
"""

import ctypes
import hashlib
import json
import os
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

FORMAT = 2
ENVIRONMENT_VARIABLE = "ANGLESTATE_CACHE_DIR"

FLAGS = ("-std=c99", "-O2", "-fPIC", "-ffp-contract=off")
"""Every build's flags (a library adds -shared)."""

WARNINGS = ("-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion", "-Werror")
"""The warnings the C must be clean under (the tests build with them)."""

PACKAGE = Path(__file__).resolve().parent.parent  # the anglestate package (the repository in development)
RUNTIME_C = Path(__file__).resolve().parent / "c"
GENERATED_C = PACKAGE / "generated" / "c"


class CBuildError(RuntimeError):
    """No C compiler, or a build that failed or does not load."""


def cache_root():
    """The cache folder, as derive/cache.py's (not created)."""
    explicit = os.environ.get(ENVIRONMENT_VARIABLE)
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "anglestate"


def compiler():
    """The compiler command as a list ($CC, else cc), or None when there is none."""
    explicit = os.environ.get("CC")
    if explicit:
        command = shlex.split(explicit)
        path = shutil.which(command[0]) if command else None
        return [path, *command[1:]] if path else None
    path = shutil.which("cc")
    return [path] if path else None


def sources():
    """The C translation units of the library: the generated C and runtime/c."""
    return sorted(GENERATED_C.glob("*.c")) + sorted(RUNTIME_C.glob("*.c"))


def includes():
    """The include flags every build needs."""
    return [f"-I{GENERATED_C}", f"-I{RUNTIME_C}"]


def _inputs():
    """Every file whose bytes a library depends on."""
    files = [*sources(), *GENERATED_C.glob("*.h"), *RUNTIME_C.glob("*.h")]
    return sorted(files, key=lambda p: (p.parent.name, p.name))


_VERSIONS = {}


def compiler_version(command):
    """What ``command --version`` prints (cached per process)."""
    key = tuple(command)
    if key not in _VERSIONS:
        try:
            result = subprocess.run([*command, "--version"], capture_output=True, text=True, timeout=60)
            _VERSIONS[key] = result.stdout + result.stderr
        except (OSError, subprocess.SubprocessError) as error:
            _VERSIONS[key] = f"unknown: {error}"
    return _VERSIONS[key]


def build_key(command, flags=FLAGS, extra=""):
    """The hex key of a build: the sources' names and bytes, the compiler and its
    --version, the flags (and ``extra``, for tests)."""
    digest = hashlib.sha256()
    digest.update(f"format {FORMAT}\0".encode())
    for path in _inputs():
        digest.update(f"{path.parent.name}/{path.name}\0".encode())
        digest.update(path.read_bytes())
        digest.update(b"\0")
    digest.update("\0".join(command).encode() + b"\0" + compiler_version(command).encode())
    digest.update("\0".join(flags).encode() + b"\0" + extra.encode())
    return digest.hexdigest()


def run_compiler(command, arguments, what):
    """Run the compiler; CBuildError carrying its stderr when it fails."""
    args = [*command, *map(str, arguments)]
    try:
        result = subprocess.run(args, capture_output=True, text=True)
    except OSError as error:
        raise CBuildError(f"the C compiler {command[0]} could not run: {error}") from None
    if result.returncode != 0:
        raise CBuildError(f"building {what} failed ({result.returncode}): {' '.join(args)}\n{result.stderr}")
    return result


def _file_digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _trusted(library, manifest, key):
    """True when the library's bytes match the manifest written for this key."""
    try:
        record = json.loads(manifest.read_text())
        return (
            record.get("format") == FORMAT
            and record.get("key") == key
            and record.get("sha256") == _file_digest(library)
        )
    except (OSError, ValueError, AttributeError):
        return False


def _build(command, flags, key, folder, library, manifest):
    folder.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=folder, prefix=".build-", suffix=".so")
    os.close(handle)
    temporary = Path(temporary)
    try:
        arguments = [*flags, "-shared", f'-DANGLESTATE_BUILD_KEY="{key}"', *includes(), *sources(), "-o", temporary]
        run_compiler(command, [*arguments, "-lm"], "the C library")
        record = {"format": FORMAT, "key": key, "sha256": _file_digest(temporary), "compiler": command}
        handle, temporary_manifest = tempfile.mkstemp(dir=folder, prefix=".build-", suffix=".json")
        with os.fdopen(handle, "w") as stream:
            json.dump(record, stream)
        os.replace(temporary, library)
        os.replace(temporary_manifest, manifest)
    finally:
        temporary.unlink(missing_ok=True)


def library_path(flags=FLAGS, extra="", folder=None):
    """(path, key) of the built library for this compiler and these sources, built
    (atomically) when missing, corrupt or foreign. CBuildError without a compiler or when
    the build fails."""
    command = compiler()
    if command is None:
        raise CBuildError("no C compiler found ($CC is not set and there is no cc on PATH): install gcc or clang")
    key = build_key(command, flags, extra)
    folder = Path(folder) if folder is not None else cache_root() / "c"
    library = folder / f"libanglestate-{key[:32]}.so"
    manifest = folder / f"libanglestate-{key[:32]}.json"
    if not (library.exists() and _trusted(library, manifest, key)):
        _build(command, flags, key, folder, library, manifest)
        if not _trusted(library, manifest, key):
            raise CBuildError(f"the library just built at {library} does not match its manifest")
    return library, key


_LOADED = {}


def library(flags=FLAGS, extra="", folder=None):
    """The loaded library (ctypes.CDLL), built first if need be; looked up once per process
    for the same arguments, $CC and cache folder (a source edited while a process runs
    takes effect in the next)."""
    lookup = (tuple(flags), extra, folder, os.environ.get("CC"), str(cache_root()))
    lib = _LOADED.get(lookup)
    if lib is not None:
        return lib
    path, key = library_path(flags, extra, folder)
    lib = _LOADED.get(path)
    if lib is None:
        try:
            lib = ctypes.CDLL(str(path))
        except OSError as error:
            raise CBuildError(f"the built library {path} does not load: {error}") from None
        lib.anglestate_build_key.restype = ctypes.c_char_p
        lib.anglestate_build_key.argtypes = []
        if lib.anglestate_build_key().decode() != key:
            raise CBuildError(f"the library at {path} was built for another key")
        _LOADED[path] = lib
    _LOADED[lookup] = lib
    return lib


def available():
    """True when the library builds and loads here."""
    try:
        library()
    except CBuildError:
        return False
    return True
