"""The commands behind the `generate` rows: today's generator beside a baseline commit.

The baseline is the generator of ``BASELINE`` (the code before the cache, the parallel
rendering and the speed-ups of issue 17), taken from the repository by ``git archive``
and laid out so that ``anglestate.derive`` and ``anglestate.templates`` import from it: a
temporary ``anglestate/`` with an empty ``__init__.py`` and symlinks ``derive`` and
``templates`` into the archived tree, first on PYTHONPATH. Both generators run as
commands, alternately, in one run (suite.bench_generate).
"""

import compileall
import contextlib
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

BASELINE = "4487cff"
REPOSITORY = Path(__file__).resolve().parent.parent


class Unavailable(Exception):
    """The baseline cannot be laid out (no git, no repository, no symlinks)."""


def _git(*args, **kwargs):
    return subprocess.run(["git", "-C", str(REPOSITORY), *args], capture_output=True, check=False, **kwargs)


@contextlib.contextmanager
def baseline_path(commit=BASELINE):
    """A folder to put first on PYTHONPATH so that ``python -m anglestate.derive.generate``
    runs the generator of ``commit``; raises Unavailable with the reason."""
    if shutil.which("git") is None:
        raise Unavailable("git is not installed")
    if _git("rev-parse", "--verify", "--quiet", f"{commit}^{{commit}}").returncode != 0:
        raise Unavailable(f"commit {commit} not found: {REPOSITORY} is not its git repository (an sdist install?)")
    with tempfile.TemporaryDirectory(prefix="anglestate-baseline-") as folder:
        folder = Path(folder)
        archive = folder / "baseline.tar"
        result = _git("archive", "--format=tar", "-o", str(archive), commit, "derive", "templates", "generated")
        if result.returncode != 0:
            raise Unavailable(f"git archive {commit} failed: {result.stderr.decode(errors='replace').strip()}")
        tree = folder / "tree"
        with tarfile.open(archive) as tar:
            if hasattr(tarfile, "data_filter"):
                tar.extractall(tree, filter="data")
            else:  # Python < 3.10.12: the archive is our own repository's
                tar.extractall(tree)  # noqa: S202
        package = folder / "path" / "anglestate"
        package.mkdir(parents=True)
        (package / "__init__.py").write_text("")
        try:
            for name in ("derive", "templates"):
                os.symlink(tree / name, package / name, target_is_directory=True)
        except OSError as error:
            raise Unavailable(f"cannot create symlinks: {error}") from None
        compileall.compile_dir(tree / "derive", quiet=1)  # its first run compiles nothing, as ours
        yield folder / "path"


def command(arguments, cache=None, python_path=None, cwd=None):
    """A callable that runs ``python arguments...`` with the cache folder ``cache`` and
    ``python_path`` first on PYTHONPATH; it returns (exit status, CPU seconds of the
    command and its children: user + system)."""
    environment = dict(os.environ)
    if cache is not None:
        environment["ANGLESTATE_CACHE_DIR"] = str(cache)
    if python_path is not None:
        environment["PYTHONPATH"] = os.pathsep.join(filter(None, [str(python_path), environment.get("PYTHONPATH")]))

    def run():
        before = _children_cpu()
        status = subprocess.run(
            [sys.executable, *arguments], env=environment, cwd=cwd, capture_output=True, check=False
        ).returncode
        return status, _children_cpu() - before

    return run


def _children_cpu():
    try:
        import resource
    except ImportError:  # not POSIX: no CPU figures
        return float("nan")
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


@contextlib.contextmanager
def empty_cache():
    """A callable giving a fresh, empty cache folder each call (all removed at the end)."""
    with tempfile.TemporaryDirectory(prefix="anglestate-cold-cache-") as folder:
        count = iter(range(10**9))
        yield lambda: Path(folder) / str(next(count))
