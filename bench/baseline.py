"""The runtime of a baseline commit, importable beside today's in the same process.

``git archive`` of the commit's ``runtime/`` and ``generated/`` is laid out in a temporary
folder as the package ``anglestate_before_<commit>`` (its imports are relative, so its
``runtime.filters`` uses its own generated code and, for ``backend="c"``, its own C in its
own ``runtime/c``). The filter rows of suite.bench_filters time today's filters beside the
hand-written ones of ``BASELINE_FILTERS`` in the same alternating rounds.
"""

import contextlib
import importlib
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

BASELINE_FILTERS = "6395f2f"
"""The last commit whose filters were written by hand (runtime/filters.py, runtime/c/): the
before of issue 23, which generates every filter step from derive/programs/."""

REPOSITORY = Path(__file__).resolve().parent.parent


class Unavailable(Exception):
    """The baseline cannot be laid out (no git, or not our repository)."""


def _git(*args):
    return subprocess.run(["git", "-C", str(REPOSITORY), *args], capture_output=True, check=False)


@contextlib.contextmanager
def baseline_runtime(commit=BASELINE_FILTERS):
    """Yield the module ``runtime.filters`` of ``commit`` (imported from an archive of its
    runtime/ and generated/); raise Unavailable with the reason. The package is removed from
    sys.modules and disk at the end."""
    if shutil.which("git") is None:
        raise Unavailable("git is not installed")
    if _git("rev-parse", "--verify", "--quiet", f"{commit}^{{commit}}").returncode != 0:
        raise Unavailable(f"commit {commit} not found: {REPOSITORY} is not its git repository (an sdist install?)")
    name = f"anglestate_before_{commit}"
    with tempfile.TemporaryDirectory(prefix="anglestate-baseline-runtime-") as folder:
        archive = Path(folder) / "runtime.tar"
        result = _git("archive", "--format=tar", "-o", str(archive), commit, "runtime", "generated")
        if result.returncode != 0:
            raise Unavailable(f"git archive {commit} failed: {result.stderr.decode(errors='replace').strip()}")
        package = Path(folder) / name
        with tarfile.open(archive) as tar:
            if hasattr(tarfile, "data_filter"):
                tar.extractall(package, filter="data")
            else:  # Python < 3.10.12: the archive is our own repository's
                tar.extractall(package)  # noqa: S202
        (package / "__init__.py").write_text("")
        sys.path.insert(0, folder)
        try:
            yield importlib.import_module(f"{name}.runtime.filters")
        finally:
            sys.path.remove(folder)
            for module in [m for m in sys.modules if m == name or m.startswith(name + ".")]:
                del sys.modules[module]
