"""Input checks shared by the runtime API: clear ValueErrors that name the argument."""

import numpy as np

MAX_ANGLE = 1e9
"""Angles beyond ±MAX_ANGLE rad are refused (NaN rows in a batch): at that size a float64
keeps no useful angle (its spacing at 1e9 is 1.2e-7 rad, at 1e17 it exceeds 2π)."""


def real_array(name, value, trailing):
    """``value`` as a float64 array whose last axes are ``trailing``.

    Integer and float arrays are accepted (float32 is computed in float64); bool,
    complex, object and string arrays are refused, as are wrong trailing shapes.
    """
    try:
        array = np.asarray(value)
    except Exception as error:  # ragged lists and the like
        raise ValueError(f"{name} is not an array of numbers: {error}") from None
    if array.dtype.kind not in "iuf":
        raise ValueError(f"{name} must hold real numbers, got dtype {array.dtype}")
    n = len(trailing)
    if array.ndim < n or array.shape[array.ndim - n :] != tuple(trailing):
        expected = "(..., " + ", ".join(str(t) for t in trailing) + ")"
        raise ValueError(f"{name} must have shape {expected}, got {array.shape}")
    return array.astype(np.float64, copy=False)


def finite_array(name, array):
    """Refuse NaN or infinite entries, naming the first one."""
    bad = ~np.isfinite(array)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} must be finite, got {array[index]} at index {index}")
    return array


def real_scalar(name, value):
    """A real number as a float: int, float, NumPy integer or float scalars and 0-d arrays.

    bool, strings and bytes are refused (float() would take True or "1e-9"), as are
    complex numbers, arrays with more than one element and anything float() refuses."""
    if isinstance(value, (bool, np.bool_, str, bytes)) or (
        isinstance(value, np.ndarray) and value.dtype.kind not in "iuf"
    ):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):  # OverflowError: an int beyond float
        raise ValueError(f"{name} must be a real number, got {value!r}") from None


def positive_scalar(name, value):
    """A positive finite float."""
    try:
        number = real_scalar(name, value)
    except ValueError:
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not (np.isfinite(number) and number > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return number


def nonnegative_array(name, value, size):
    """A scalar (for every entry) or an array (..., size), finite and non-negative, as
    float64 (..., size); a standard deviation, say."""
    if value is None:
        raise ValueError(f"{name} must be a scalar or have shape (..., {size}), got None")
    try:
        array = np.asarray(value)
    except Exception as error:
        raise ValueError(f"{name} is not an array of numbers: {error}") from None
    if array.dtype.kind not in "iuf":
        raise ValueError(f"{name} must hold real numbers, got dtype {array.dtype}")
    array = array.astype(np.float64, copy=False)
    if array.ndim == 0:
        array = np.full(size, float(array))
    elif array.shape[-1] != size:
        raise ValueError(f"{name} must be a scalar or have shape (..., {size}), got {array.shape}")
    finite_array(name, array)
    if (array < 0).any():
        raise ValueError(f"{name} must be non-negative, got {array[array < 0].flat[0]}")
    return array
