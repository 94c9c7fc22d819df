"""Process pools for the Monte Carlo commands (`simulate`, `errormap`).

Workers are spawned, not forked: each imports the package afresh, whatever threads the
parent runs, the same way on every platform. The work handed to them is a function of
its arguments alone (a run index, a block of grid points, each with its own seed), so a
pool of any size gives the same numbers, bit for bit, as one process.
"""

import concurrent.futures
import contextlib
import multiprocessing
import numbers
import os
import signal

# No numpy here: a worker runs _start_worker before its first task imports numpy, so the
# thread limits below are in place when numpy's BLAS starts.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def default_jobs():
    """The number of cores this process may run on (its affinity mask where there is one)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):  # no sched_getaffinity (macOS, Windows)
        return os.cpu_count() or 1


def check_jobs(jobs):
    """``jobs`` as a positive int, or ValueError naming the value."""
    if isinstance(jobs, bool) or not isinstance(jobs, numbers.Integral) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    return int(jobs)


def _start_worker():
    """In each worker: one BLAS thread (unless the environment says otherwise), since the
    workers already fill the cores and BLAS threads spinning beside them slow every run
    down; and Ctrl-C left to the parent, which cancels what has not started."""
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def pool(jobs):
    """A ProcessPoolExecutor of ``jobs`` spawned workers, or None for ``jobs`` = 1 (run in
    this process). On an exception (Ctrl-C included) the work not yet started is cancelled
    and only the running tasks are waited for."""
    jobs = check_jobs(jobs)
    if jobs == 1:
        yield None
        return
    context = multiprocessing.get_context("spawn")
    executor = concurrent.futures.ProcessPoolExecutor(jobs, mp_context=context, initializer=_start_worker)
    try:
        yield executor
    except BaseException:
        executor.shutdown(wait=True, cancel_futures=True)
        raise
    executor.shutdown(wait=True)
