"""Alternating timing, result rows, the table and the JSON file.

The machine is shared and noisy, so a benchmark never times a candidate alone: every
candidate of a group runs once per round, the order rotating from round to round, and
the row reports the median over rounds (with min and max), and its ratio to the
baseline's median measured in the same rounds.
"""

import dataclasses
import json
import math
import statistics
import time


@dataclasses.dataclass
class Row:
    """One benchmark result. ``ratio`` is median / baseline median (None: no baseline)."""

    name: str
    unit: str
    median: float
    min: float
    max: float
    ratio: float = None
    baseline: str = None
    goal: str = None  # e.g. "ratio <= 0.9" or "median <= 300"
    goal_met: bool = None
    note: str = None

    def check_goal(self):
        """Set goal_met from a goal of the form 'ratio <= x' or 'median <= x' (or '<')."""
        if not self.goal:
            return self
        field, op, limit = self.goal.split()
        value = self.ratio if field == "ratio" else getattr(self, field)
        if value is None or not math.isfinite(value):
            self.goal_met = None
        else:
            self.goal_met = value <= float(limit) if op == "<=" else value < float(limit)
        return self

    def as_dict(self):
        return {k: v for k, v in dataclasses.asdict(self).items()}


REQUIRED_KEYS = ("name", "unit", "median", "min", "max", "ratio")


def constant_row(name, unit, value, **fields):
    """A row for a number measured once (an op count, a peak of memory)."""
    return Row(name, unit, float(value), float(value), float(value), **fields).check_goal()


def alternate(candidates, rounds, scale=1.0):
    """Time callables alternately: {name: [seconds × scale per round]}.

    ``candidates`` is a list of (name, callable); round r runs them starting at r mod k.
    """
    samples = {name: [] for name, _ in candidates}
    k = len(candidates)
    for r in range(rounds):
        for i in range(k):
            name, function = candidates[(i + r) % k]
            start = time.perf_counter()
            function()
            samples[name].append((time.perf_counter() - start) * scale)
    return samples


def rows_from_samples(samples, unit, baseline=None, goals=None, notes=None, prefix=""):
    """Rows (median, min, max) for {name: [values]}, ratios to the baseline's median."""
    goals, notes = goals or {}, notes or {}
    base = statistics.median(samples[baseline]) if baseline in samples else None
    rows = []
    for name, values in samples.items():
        median = statistics.median(values)
        ratio = median / base if base else None
        rows.append(
            Row(
                prefix + name,
                unit,
                median,
                min(values),
                max(values),
                ratio,
                prefix + baseline if base else None,
                goals.get(name),
                None,
                notes.get(name),
            ).check_goal()
        )
    return rows


def _number(value, unit=""):
    if value is None:
        return "-"
    if unit == "ops" or (abs(value) >= 1000 and float(value).is_integer()):
        return f"{value:.0f}"
    return f"{value:.4g}"


def format_table(rows):
    """The rows as a fixed-width text table. Rows without a number (NaN: a tool or extra
    missing) show their note, which says what they need, in a last column."""
    header = ("benchmark", "unit", "median", "min", "max", "ratio", "goal")
    missing = [row.median is not None and not math.isfinite(row.median) for row in rows]
    if any(missing):
        header += ("note",)
    lines = []
    for row, unmeasured in zip(rows, missing):
        goal = (
            "" if not row.goal else f"{row.goal} {'ok' if row.goal_met else 'MISSED' if row.goal_met is False else '?'}"
        )
        line = (
            row.name,
            row.unit,
            _number(row.median, row.unit),
            _number(row.min, row.unit),
            _number(row.max, row.unit),
            "-" if row.ratio is None else f"{row.ratio:.3f}",
            goal,
        )
        if any(missing):
            line += ((row.note or "not measured") if unmeasured else "",)
        lines.append(line)
    left = (0, 1, 6, 7)
    widths = [max(len(str(x)) for x in column) for column in zip(header, *lines)]
    widths[-1] = 0 if any(missing) else widths[-1]  # the note column is last: no padding

    def format_line(cells):
        padded = (str(x).ljust(w) if i in left else str(x).rjust(w) for i, (x, w) in enumerate(zip(cells, widths)))
        return "  ".join(padded).rstrip()

    out = [format_line(header), "  ".join("-" * max(w, len(h)) for w, h in zip(widths, header))]
    out.extend(format_line(line) for line in lines)
    return "\n".join(out)


def write_json(path, rows, meta):
    """{"meta": {...}, "rows": [{name, unit, median, min, max, ratio, ...}, ...]}."""
    document = {"meta": meta, "rows": [row.as_dict() for row in rows]}
    with open(path, "w", encoding="utf-8") as f:
        json.dump(document, f, indent=2, allow_nan=True)
        f.write("\n")
    return document
