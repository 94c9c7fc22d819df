"""How `anglestate verify` measures a value against its reference: one ``Metric`` per kind
of output, named by the specs (derive/codegen.py ``Compared`` and ``Derivative``).

A metric turns the difference of two (n, size) arrays (n samples, each output flat,
row-major) into an error per entry; its ``worst`` is the largest, inf when any is not
finite (a NaN never passes). ``reference`` is the side whose scale counts: the
independent model for a ``Compared`` output, the declared derivative for a
``Derivative``. NumPy only.
"""

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Metric:
    """``errors(difference, reference, inputs)`` -> errors (n, size), entry by entry;
    ``inputs`` is {input name: (n, size) array} of the spec being checked."""

    name: str
    doc: str
    errors: object

    def worst(self, value, reference, inputs):
        """The worst error of ``value`` against ``reference`` (any shapes with n leading rows)."""
        reference = np.asarray(reference, dtype=float).reshape(len(reference), -1)
        value = np.asarray(value, dtype=float).reshape(reference.shape)
        with np.errstate(all="ignore"):
            error = self.errors(value - reference, reference, inputs)
        if not np.isfinite(error).all():
            return float("inf")
        return float(error.max()) if error.size else 0.0


def _wrapped(angle):
    """An angle difference onto [−π, π) (its magnitude is what counts)."""
    return np.mod(angle + np.pi, 2 * np.pi) - np.pi


def _pose(difference, reference, inputs):
    difference = difference.copy()
    difference[:, 2] = _wrapped(difference[:, 2])
    return np.abs(difference)


def layout_scale(landmarks):
    """ℓ² (n,): the largest squared distance between two of the three landmarks (n, 6)."""
    points = np.asarray(landmarks, dtype=float).reshape(-1, 3, 2)
    return np.max([((points[:, i] - points[:, (i + 1) % 3]) ** 2).sum(-1) for i in range(3)], axis=0)


def _reliability(difference, reference, inputs):
    floor = 1.0 / layout_scale(inputs["landmarks"])[:, None]
    return np.abs(difference) / np.maximum(reference, floor)


ABSOLUTE = Metric(
    "absolute",
    "|value − reference| in the output's units: for an entry with no scale of its own (one "
    "derivative that passes through 0, as ∂θ'/∂d).",
    lambda difference, reference, inputs: np.abs(difference),
)
ANGLE = Metric(
    "angle",
    "|value − reference| modulo 2π (rad): an angle one side wraps and the other need not.",
    lambda difference, reference, inputs: np.abs(_wrapped(difference)),
)
POSE = Metric(
    "pose",
    "(x, y, ψ): |Δx|, |Δy| (m) and |Δψ| modulo 2π (rad), absolute.",
    _pose,
)
SCALED = Metric(
    "scaled",
    "|value − reference| over the sample's largest |reference| entry: a vector or matrix "
    "error relative to its own size.",
    lambda difference, reference, inputs: np.abs(difference) / np.abs(reference).max(axis=-1, keepdims=True),
)
SCALED_ABOVE_ONE = Metric(
    "scaled above 1",
    "|value − reference| / max(1, the sample's largest |reference| entry): SCALED, absolute "
    "where the whole sample is below 1.",
    lambda difference, reference, inputs: (
        np.abs(difference) / np.maximum(1.0, np.abs(reference).max(axis=-1, keepdims=True))
    ),
)
RELATIVE = Metric(
    "relative",
    "|value − reference| / max(1, |reference|), entry by entry: relative above 1, absolute below.",
    lambda difference, reference, inputs: np.abs(difference) / np.maximum(1.0, np.abs(reference)),
)
RELIABILITY = Metric(
    "reliability",
    "The reliability 1/|D| (1/m²): |value − reference| / max(reference, 1/ℓ²), ℓ² the layout's "
    "largest squared landmark distance (input ``landmarks``): relative, except where 1/|D| "
    "falls below 1/ℓ² (the robot nearly in line with two landmarks, where 1/|D| → 0 and "
    "both sides lose relative accuracy like ε/|sin Δθ|; there absolute in units of 1/ℓ²).",
    _reliability,
)
