"""Building and running the C drivers of tests/fuzz under AddressSanitizer and
UndefinedBehaviorSanitizer (and libFuzzer with clang), for tests/test_hostile_c.py and
tests/test_long_run.py. See tests/fuzz/README.md for the longer campaigns."""

import os
import pathlib
import shutil
import subprocess

import pytest

from anglestate.runtime import cbuild

FUZZ = pathlib.Path(__file__).resolve().parent
REPO = FUZZ.parent.parent
GENERATED_C = REPO / "generated" / "c"

# float-cast-overflow is not part of -fsanitize=undefined (gcc and clang): it catches an
# out-of-range float-to-integer conversion, e.g. in an inline ceil().
SANITIZE = [
    "-fsanitize=address,undefined,float-cast-overflow",
    "-fno-sanitize-recover=all",
    "-fno-omit-frame-pointer",
    "-g",
    "-O1",
]
WARNINGS = ["-std=c99", *(w for w in cbuild.WARNINGS if w != "-Werror"), "-ffp-contract=off"]
"""runtime/cbuild.py's language and warnings (its -O2 replaced by the sanitizers' -O1; no
-Werror: a sanitizer build reports, the strict builds of tests/cbuild.py refuse)."""
SANITIZER_ENV = {
    # The code under test allocates nothing; leak checking needs ptrace, which some
    # sandboxes refuse, so it is off. Everything else halts on the first report.
    "ASAN_OPTIONS": "detect_leaks=0:halt_on_error=1:abort_on_error=1:detect_stack_use_after_return=1",
    "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1",
}
REPORT_MARKERS = (
    "ERROR: AddressSanitizer",
    "runtime error:",
    "ERROR: UndefinedBehaviorSanitizer",
    "SUMMARY: AddressSanitizer",
    "SUMMARY: UndefinedBehaviorSanitizer",
    "ERROR: libFuzzer",
    "VIOLATION",
    "deadly signal",
)


def sources():
    return sorted(GENERATED_C.glob("*.c"))


def c_compilers():
    """[(name, path)]: gcc (or $CC, through tests/cbuild.compiler, which skips or fails per
    ANGLESTATE_REQUIRE_CC) and clang when installed. Callers that build with each compiler
    parametrize over ("gcc", "clang") and call ``require(name, found)``, so a missing
    clang is a visible skip, or a failure under ANGLESTATE_REQUIRE_CC=1, never a silent omission."""
    from cbuild import compiler

    found = [("gcc", compiler())]
    clang = shutil.which("clang")
    if clang and os.path.realpath(clang) != os.path.realpath(found[0][1]):
        found.append(("clang", clang))
    return found


def require(name, found=None):
    """The path of compiler ``name`` ("gcc" or "clang") among ``found`` (c_compilers());
    skip, or fail under ANGLESTATE_REQUIRE_CC=1, when it is not installed."""
    from cbuild import missing

    paths = dict(found if found is not None else c_compilers())
    if name not in paths:
        missing(f"{name} is not installed")
    return paths[name]


def clang():
    return shutil.which("clang")


def require_libfuzzer(source, output, extra=()):
    """Build ``source`` with clang -fsanitize=fuzzer (and the sanitizers); skip, or fail under
    ANGLESTATE_REQUIRE_CC=1, when clang or its libFuzzer runtime (libclang-rt-N-dev) is missing."""
    from cbuild import missing

    if not clang():
        missing("clang is not installed (.ci/run installs it); the standalone driver runs instead")
    try:
        return build(clang(), [source], output, extra=["-fsanitize=fuzzer", *extra])
    except RuntimeError as error:
        missing(f"clang without its libFuzzer runtime (libclang-rt-N-dev): {str(error)[-300:]}")


def build(compiler, main_sources, output, defines=(), extra=(), with_library=True):
    """Compile ``main_sources`` (+ the generated C, the filters included) with the sanitizers."""
    command = [
        compiler,
        *WARNINGS,
        *SANITIZE,
        *extra,
        *(f"-D{d}" for d in defines),
        f"-I{GENERATED_C}",
        f"-I{FUZZ}",
        *map(str, main_sources),
        *(map(str, sources()) if with_library else ()),
        "-o",
        str(output),
        "-lm",
    ]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"compilation failed: {' '.join(command)}\n{result.stderr}")
    return pathlib.Path(output)


def run(command, timeout=300, **kwargs):
    """Run a sanitizer build; return the CompletedProcess. The caller checks the exit code
    and ``reports``."""
    env = dict(os.environ, **SANITIZER_ENV)
    return subprocess.run([str(c) for c in command], capture_output=True, text=True, timeout=timeout, env=env, **kwargs)


def reports(result):
    """Sanitizer, libFuzzer or contract reports in a run's output (empty: clean)."""
    text = result.stdout + result.stderr
    return [line for line in text.splitlines() if any(marker in line for marker in REPORT_MARKERS)]


def require_clean(result, what):
    found = reports(result)
    if result.returncode != 0 or found:
        pytest.fail(
            f"{what}: exit {result.returncode}, {len(found)} report line(s):\n"
            + "\n".join(found[:20])
            + "\n--- stderr tail ---\n"
            + result.stderr[-4000:]
        )
