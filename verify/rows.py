"""One row of the `anglestate verify` table, and the table.

A row names the check and the reference it compares with, the samples it drew, the worst
error it saw and the tolerance that error must stay under. Every check module returns
rows; nothing here knows a check.
"""

import dataclasses

import numpy as np


@dataclasses.dataclass
class CheckRow:
    name: str
    samples: int
    worst: float
    tolerance: float
    passed: bool | None = None  # None: skipped
    note: str = ""

    def __post_init__(self):
        if self.passed is None and not self.note:
            self.passed = bool(np.isfinite(self.worst) and self.worst <= self.tolerance)


def skipped(name, error):
    """A row that could not run because ``error`` (an ImportError) names a missing package."""
    note = f"could not run: {error.name} not installed (pip install 'anglestate[derive]')"
    return CheckRow(name, 0, float("nan"), 0.0, None, note)


def format_table(rows):
    """The verify table: check, samples, worst error, tolerance, pass."""
    header = ("check", "samples", "worst", "tolerance", "pass")
    lines = [
        (
            r.name,
            str(r.samples),
            f"{r.worst:.3g}",
            f"{r.tolerance:.3g}",
            r.note if r.passed is None else ("yes" if r.passed else "NO"),
        )
        for r in rows
    ]
    widths = [max(len(x[i]) for x in [header] + lines) for i in range(5)]
    fmt = "  ".join(f"{{:{'<' if i == 0 else '>'}{w}}}" for i, w in enumerate(widths))
    out = [fmt.format(*header), fmt.format(*("-" * w for w in widths))]
    out += [fmt.format(*line) for line in lines]
    return "\n".join(out)
