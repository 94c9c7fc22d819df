"""Process pools for the Monte Carlo commands (`simulate`, `errormap`).

Workers are spawned, not forked: each imports the package afresh, whatever threads the
parent runs, the same way on every platform. The work handed to them is a function of
its arguments alone (a run index, a block of grid points, each with its own seed), so a
pool of any size gives the same numbers, bit for bit, as one process.
"""

import concurrent.futures
import contextlib
import multiprocessing
import os
import signal

import numpy as np


def default_jobs():
    """The number of cores this process may run on (its affinity mask where there is one)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):  # no sched_getaffinity (macOS, Windows)
        return os.cpu_count() or 1


def check_jobs(jobs):
    """``jobs`` as a positive int, or ValueError naming the value."""
    if isinstance(jobs, (bool, np.bool_)) or not isinstance(jobs, (int, np.integer)) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    return int(jobs)


def _ignore_interrupts():
    """Workers leave Ctrl-C to the parent, which cancels what has not started."""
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
    executor = concurrent.futures.ProcessPoolExecutor(jobs, mp_context=context, initializer=_ignore_interrupts)
    try:
        yield executor
    except BaseException:
        executor.shutdown(wait=True, cancel_futures=True)
        raise
    executor.shutdown(wait=True)
