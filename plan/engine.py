"""The planner's tasks on dask.distributed: a LocalCluster on this machine by default, or
the scheduler of a cluster (``--scheduler ADDRESS``).

Every task is a function of its arguments alone (plan.search, plan.model, plan.planner):
the sightings of a chunk of candidates, one start's search (its moves scored in the task),
a refinement's descent, the exact evaluation of a layout on a chunk of poses, a range of
the exhaustive search, a validation run. The large inputs (the model, the sightings of
every candidate, the pose chunks) are scattered once to every worker and passed as
futures; a task returns small arrays or a State. The client only builds the sightings'
index and joins the results: on a machine of two cores it must not compete with the
workers.
"""

import contextlib
import importlib.util
import logging

import numpy as np

CHUNKS_PER_WORKER = 2
"""Tasks per worker for the maps that split a fixed amount of work (sightings, evaluation)."""


def available():
    """True when dask.distributed can be imported (the plan extra)."""
    return importlib.util.find_spec("distributed") is not None


@contextlib.contextmanager
def connect(scheduler=None, workers=None):
    """A dask.distributed Client: on the scheduler at ``scheduler`` (host:port, tcp://...),
    else on a LocalCluster of ``workers`` single-threaded worker processes (default: one
    per core this process may use).

    The LocalCluster's workers start without the nanny's MALLOC_TRIM_THRESHOLD_ (in its
    default pre-spawn environment): setting it turns off glibc's dynamic mmap threshold, so
    every NumPy temporary above 128 kB is mapped and faulted in afresh, which made the
    sightings 6-10x slower in a worker than in a process (docs/plan.md). The workers of a
    cluster of one's own want the same (``distributed.nanny.pre-spawn-environ``)."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler, timeout="10s") as client:
            yield client
        return
    if workers is None:
        from ..experiment.parallel import default_jobs

        workers = default_jobs()
    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ"))
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    with (
        dask.config.set({"distributed.nanny.pre-spawn-environ": environ}),
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # any free port: no clash with other clusters on the machine
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


class Engine:
    """The planner's maps and move evaluations on a Client; ``progress(label, done, total)``
    hears of every finished task of the maps."""

    def __init__(self, client, progress=None):
        self.client = client
        self.progress = progress

    @property
    def workers(self):
        return max(1, len(self.client.scheduler_info(n_workers=-1)["workers"]))

    def scatter(self, value):
        """A future of ``value`` held by every worker."""
        return self.client.scatter(value, broadcast=True, hash=False)

    def map(self, function, label, *iterables):
        """[function(*args)] over the zipped iterables, as tasks, in order."""
        from distributed import as_completed

        futures = self.client.map(function, *iterables, pure=False)
        total = len(futures)
        for done, _ in enumerate(as_completed(futures), 1):
            if self.progress:
                self.progress(label, done, total)
        return self.client.gather(futures)

    def chunks(self, count):
        """Ranges splitting range(count) into CHUNKS_PER_WORKER tasks per worker."""
        parts = max(1, min(count, self.workers * CHUNKS_PER_WORKER))
        bounds = np.linspace(0, count, parts + 1).round().astype(int)
        return [range(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
