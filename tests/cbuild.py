"""Compile C sources into a shared library or object and load it with ctypes (for tests),
with runtime/cbuild.py's compiler ($CC or cc) and flags; without a compiler the calling
test is skipped, unless the environment variable ANGLESTATE_REQUIRE_CC=1 is set (CI), in
which case it fails.
"""

import ctypes
import hashlib
import os
import pathlib

import pytest

from anglestate.runtime import cbuild

REPO = pathlib.Path(__file__).resolve().parent.parent
GENERATED_C = REPO / "generated" / "c"
BENCH_C = REPO / "bench" / "c"  # the plain C ToTal (benchmark baseline and test reference)

STRICT_FLAGS = [*cbuild.FLAGS, *cbuild.WARNINGS, "-shared"]
"""runtime/cbuild.py's flags and warnings, as a shared library."""
LIBS = ["-lm"]
NAME_LIMIT = 120
"""The longest library name build_shared joins from its sources and defines."""


def required():
    """True under ANGLESTATE_REQUIRE_CC=1 (CI): every C tool the tests use must be there."""
    return os.environ.get("ANGLESTATE_REQUIRE_CC") == "1"


def missing(what):
    """A C tool the test needs is missing: fail under ANGLESTATE_REQUIRE_CC=1, else skip."""
    if required():
        pytest.fail(f"{what}, and ANGLESTATE_REQUIRE_CC=1 (CI must run this test; .ci/run installs it)")
    pytest.skip(what)


def compiler():
    """The C compiler command (runtime/cbuild.py's: $CC or cc) as one path-like string; skip
    the test (or fail under ANGLESTATE_REQUIRE_CC=1) when there is none."""
    command = cbuild.compiler()
    if command is None:
        missing("no C compiler ($CC or cc)")
    return command[0] if len(command) == 1 else command


def run_compiler(args):
    """Run the compiler with ``args``; raise RuntimeError carrying its stderr on failure."""
    command = cbuild.compiler()
    if command is None:
        missing("no C compiler ($CC or cc)")
    try:
        return cbuild.run_compiler(command, args, "a test build")
    except cbuild.CBuildError as error:
        raise RuntimeError(str(error)) from None


def _include_flags(sources, include_dirs):
    dirs = [GENERATED_C, *include_dirs, *(pathlib.Path(s).resolve().parent for s in sources)]
    return [f"-I{d}" for d in dict.fromkeys(dirs)]


def _define_flags(defines):
    return [f"-D{d}" for d in defines]


def build_shared(sources, tmp_dir, defines=(), flags=STRICT_FLAGS, include_dirs=(), name=None):
    """Compile ``sources`` into a shared library in ``tmp_dir`` and load it (ctypes.CDLL).

    Each distinct set of sources and defines gets its own file name unless ``name`` is
    given, so a double and a float build can be loaded side by side (a digest of it when
    the names joined would pass NAME_LIMIT: file names have at most 255 bytes).
    """
    sources = [pathlib.Path(s) for s in sources]
    if name is None:
        name = "_".join([s.stem for s in sources] + [d.replace("=", "_") for d in defines])
        if len(name) > NAME_LIMIT:
            name = f"{sources[0].stem}_{hashlib.sha256(name.encode()).hexdigest()[:16]}"
    output = pathlib.Path(tmp_dir) / f"lib{name}.so"
    run_compiler(
        [*flags, *_define_flags(defines), *_include_flags(sources, include_dirs), *sources, "-o", output, *LIBS]
    )
    return ctypes.CDLL(str(output))


def build_object(source, output, defines=(), flags=STRICT_FLAGS, include_dirs=()):
    """Compile one source into an object file (``-c``; ``-shared`` dropped); return its path."""
    flags = [f for f in flags if f != "-shared"]
    run_compiler([*flags, *_define_flags(defines), *_include_flags([source], include_dirs), "-c", source, "-o", output])
    return pathlib.Path(output)


def generated_sources():
    """The generated C translation units."""
    return sorted(GENERATED_C.glob("*.c"))
