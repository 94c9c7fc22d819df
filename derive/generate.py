"""Write or check generated/: the entry point behind `anglestate generate`.

A run whose inputs did not change reads every file from the cache (derive/cache.py)
without importing sympy or jinja2. Otherwise the specs are derived, and each module whose
content did not change comes from the cache; the others are rendered (CSE, printing,
templates), in parallel processes when more than one is left and ``jobs`` allows.
"""

import importlib.util
import os
import time
from pathlib import Path

from . import cache
from .files import stale_diff, write_files

GENERATED_ROOT = Path(__file__).resolve().parent.parent / "generated"

for _name in ("sympy", "jinja2", "mpmath", "casadi"):  # the derive extra, checked without importing it
    if importlib.util.find_spec(_name) is None:
        raise ModuleNotFoundError(f"No module named {_name!r}", name=_name)


def available_jobs():
    """The processors this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def default_jobs():
    """Processes for rendering when --jobs is not given: the processors that the load
    (the 1-minute average) leaves idle, at least one. On a busy machine a second process
    only shares a core, and costs the sympy work the processes no longer share."""
    processors = available_jobs()
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return processors
    return max(1, min(processors, processors - int(load)))


def _can_fork():
    import multiprocessing

    return "fork" in multiprocessing.get_all_start_methods()


_WORK = None  # (modules, environment) of the running render, inherited by forked workers


def _render_one(index):
    from .codegen import render_module

    modules, environment = _WORK
    return index, render_module(modules[index], environment)


def _render_parallel(modules, environment, indices, jobs):
    """{index: files} of render_module for the given modules: the largest in this
    process, the others in ``jobs - 1`` forked workers, which inherit the derived modules
    (nothing is pickled but the resulting text)."""
    import multiprocessing

    global _WORK
    indices = sorted(indices, key=lambda i: -len(modules[i].specs))
    _WORK = (modules, environment)
    try:
        with multiprocessing.get_context("fork").Pool(min(jobs - 1, len(indices) - 1)) as pool:
            pending = pool.map_async(_render_one, indices[1:], chunksize=1)
            results = dict([_render_one(indices[0])])
            results.update(pending.get())
    finally:
        _WORK = None
    return results


def _cached_render(modules, environment, jobs, use_cache, details, pending):
    """codegen.generate_files's ``render``: each module's files from a verified cache
    entry when its content key matches, else rendered (and their entries appended to
    ``pending``, for generate() to store)."""
    from jinja2.defaults import DEFAULT_NAMESPACE

    constants = {k: v for k, v in environment.globals.items() if DEFAULT_NAMESPACE.get(k) is not v}
    keys = cache.module_keys(modules, constants) if use_cache else [None] * len(modules)
    results = {i: cache.read("module", key) for i, key in enumerate(keys) if key}
    missing = [i for i in range(len(modules)) if results.get(i) is None]
    jobs = default_jobs() if jobs is None else jobs
    if jobs > 1 and len(missing) > 1 and _can_fork():
        rendered = _render_parallel(modules, environment, missing, jobs)
    else:
        from .codegen import render_module

        rendered = {i: render_module(modules[i], environment) for i in missing}
    pending.extend((keys[i], rendered[i]) for i in missing if keys[i])
    results.update(rendered)
    details["modules"] = len(modules)
    details["modules rendered"] = len(missing)
    return [results[i] for i in range(len(modules))]


def generate(jobs=None, use_cache=True, details=None):
    """{path relative to generated/: text}, as derivation.generate() gives it."""
    details = {} if details is None else details
    key = cache.run_key() if use_cache else None
    if key:
        files = cache.read("run", key)
        if files is not None:
            details["cache"] = "hit"
            return files
    from . import derivation

    pending = []
    files = derivation.generate(
        render=lambda modules, environment: _cached_render(modules, environment, jobs, use_cache, details, pending)
    )
    details["cache"] = "miss" if use_cache else "off"
    if key and cache.run_key() == key and cache.sources_unchanged():  # the code that ran is the code on disk
        for module_key, module_files in pending:
            cache.write("module", module_key, module_files)
        cache.write("run", key, files)
    return files


def run(root=GENERATED_ROOT, check=False, jobs=None, use_cache=True, details=None):
    """Regenerate into root, or with check=True compare only. ``jobs``: processes for
    rendering (None: default_jobs()), ``use_cache``: read and write the cache.

    Returns (stale diff or '', number of files, seconds taken).
    """
    start = time.perf_counter()
    files = generate(jobs, use_cache, details)
    diff = stale_diff(files, root)
    if not check and diff:
        write_files(files, root)
    return diff, len(files), time.perf_counter() - start


def describe(details):
    """'cached', or how many modules were rendered."""
    if details.get("cache") == "hit":
        return "from the cache"
    rendered = f"{details.get('modules rendered')} of {details.get('modules')} modules rendered"
    return rendered + (", cache off" if details.get("cache") == "off" else "")


def positive_int(text):
    value = int(text)
    if value < 1:
        raise ValueError(text)
    return value


def add_arguments(parser):
    """--jobs and --no-cache, for this module's main and `anglestate generate`."""
    parser.add_argument(
        "--jobs",
        type=positive_int,
        metavar="N",
        help="processes that render modules in parallel (default: the processors the load leaves idle; 1: none)",
    )
    parser.add_argument(
        "--no-cache",
        action="store_true",
        help=f"neither read nor write the cache (${cache.ENVIRONMENT_VARIABLE}, default {cache.cache_root()})",
    )
    return parser


def main(argv=None):
    """`python -m anglestate.derive.generate [--check] [--jobs N] [--no-cache]`: works even
    when generated/ is missing or broken, where the `anglestate` command (which imports
    it) cannot start."""
    import argparse
    import sys

    parser = add_arguments(argparse.ArgumentParser(prog="python -m anglestate.derive.generate"))
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args(argv)
    details = {}
    diff, count, seconds = run(check=args.check, jobs=args.jobs, use_cache=not args.no_cache, details=details)
    if args.check and diff:
        sys.stdout.write(diff)
        print("generated/ is stale; regenerate with: anglestate generate", file=sys.stderr)
        return 1
    print(f"{GENERATED_ROOT}: {count} files ({seconds:.2f} s; {describe(details)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
