"""The `plan` group's inputs: the site planned and the clusters it runs on."""

import contextlib

from ..plan import engine, planner
from ..plan.site import embedded_site, site_from_text

ROOM = """
[site]
outline = [[0, 0], [12, 0], [12, 8], [0, 8]]
obstacles = [[[5, 3.5], [7, 3.5], [7, 4.5], [5, 4.5]]]
grid = 0.5
headings = 4
[sensor]
mount = [0.2, 0.0, 0.0]
bearing_sigma = 1e-3
[candidates]
spacing = 2.5
[goal]
reflectors = 6
"""
"""--quick's site: a 12 x 8 m room with a pillar, 18 mounts, 6 reflectors (seconds)."""


def site(name):
    """The embedded site ``name``, or "room" (ROOM)."""
    return site_from_text(ROOM, "room.toml", "room") if name == "room" else embedded_site(name)


@contextlib.contextmanager
def engines(counts):
    """{workers: plan.engine.Engine} on LocalClusters of those sizes, all started before any
    timing (the clusters' start-up is not in the rows)."""
    with contextlib.ExitStack() as stack:
        yield {n: engine.Engine(stack.enter_context(engine.connect(workers=n))) for n in counts}


def planning(target, work):
    """A callable planning ``target`` on the Engine ``work`` (restarts as the command's)."""
    return lambda: planner.plan(target, work)
