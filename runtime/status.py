"""The one table from a filter step's status (generated/py/status.py, the C's ANGLESTATE_*)
to the exception the Python API raises: both backends return the same status for the same
step, so they raise the same exception with the same message."""

from ..generated.py import status as codes


class SingularGeometryError(ValueError):
    """The geometry, not the input, is at fault: the bearings cannot be triangulated (the
    sensor on or near the circle through the basis landmarks, |D| <= epsilon·ℓ²), two
    landmarks coincide, or the sensor is on a landmark. The angular-state filter raises it
    only for a start there: its own steps go to pose mode near the circle instead."""


ERRORS = {
    codes.ERR_NONFINITE: (ValueError, "{argument} must be finite ({step} refused it)"),
    codes.ERR_SINGULAR: (
        SingularGeometryError,
        "{step}: the bearings are singular to triangulate: the sensor is on or near the circle through the "
        "landmarks (|D| <= epsilon·ℓ²), or two landmarks coincide",
    ),
    codes.ERR_ARGUMENT: (ValueError, "{argument} is out of range ({step} refused it)"),
    codes.ERR_INDEX: (ValueError, "{step}: the landmark index is out of range"),
    codes.ERR_COVARIANCE: (
        ValueError,
        "{argument} must be symmetric and positive semidefinite (to {tolerance:g} of its largest entry; "
        "{step} refused it)",
    ),
    codes.ERR_OVERFLOW: (
        ValueError,
        "{step} would make the state or its covariance overflow (not finite, or an angle beyond MAX_ANGLE): "
        "the covariance is too large for the step; the filter is unchanged",
    ),
    codes.ERR_INDEFINITE: (
        ValueError,
        "{step} would leave the covariance indefinite beyond rounding: its numbers span more than double "
        "precision; the filter is unchanged",
    ),
    codes.ERR_ON_LANDMARK: (SingularGeometryError, "{step}: the sensor is on a landmark: its bearing is undefined"),
    codes.ERR_COINCIDENT: (ValueError, "{step}: landmarks must be distinct: two of them coincide"),
}
"""{status: (exception class, message)}; the message's fields: step (init, predict,
update), argument (the argument the status names), tolerance. A status that names an
argument leads with it, as the Python argument checks (runtime/filter_base.py) do."""

COVARIANCE_TOLERANCE = 1e-9
"""The relative tolerance of the covariance checks in double (derive/translate/model.py CONSTANTS)."""


def error_for(status, step, argument="an input"):
    """The exception of a status other than OK (a RuntimeError for a code not in the table)."""
    kind, message = ERRORS.get(status, (RuntimeError, "{step}: the filter returned an unknown status"))
    return kind(
        message.format(step=step, argument=argument, tolerance=COVARIANCE_TOLERANCE)
        + f" ({codes.NAMES.get(status, status)})"
    )
