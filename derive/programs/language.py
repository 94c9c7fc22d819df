"""The vocabulary of filter programs: the restricted Python the filters are written in once.

A filter program (this package's other modules) is Python that derive/translate/ reads
with ``ast`` and prints twice: as C99 (generated/c, the embedded filter) and as Python
(generated/py, the filter without a compiler). The programs are never imported to run;
the names below exist so that they are valid, lintable Python and say what they mean.

Types (annotations): ``Real`` (anglestate_real: double, or float in a float build; a
Python float), ``Int`` (int), ``Real[n]`` / ``Int[n]`` (a fixed-size array; ``Real[...]``
a caller's array of any length), a struct class (a pointer to a mutable struct),
``Ref[S]`` (a pointer to a const struct), ``Optional[Real[n]]`` (a pointer that may be
NULL / None). ``Returns(name=type, ...)`` names a function's results: the first, when it
is a scalar, is the C return value, the others are written through out-parameters; in
Python the function returns them as a tuple.

Semantics shared by both printings: arrays are values (assigning one copies it); an
array may be written element by element only when made by ``zeros`` / ``izeros`` in the
function, or when it is a struct field; arithmetic is IEEE (a division by zero gives inf
or NaN in Python as in C); ``fmax``/``fmin`` are C99's (a NaN argument yields the other).
"""


class _Type:
    """A scalar type marker; ``Real[n]`` is an array of n."""

    def __init__(self, name):
        self.name = name

    def __getitem__(self, size):
        return self


Real = _Type("real")
Int = _Type("int")


class _Wrapper:
    def __getitem__(self, inner):
        return inner


Ref = _Wrapper()
Optional = _Wrapper()


def Returns(**results):  # noqa: N802 (an annotation that reads as a type)
    """Names and types of a function's results."""
    return results


def struct(c_name):
    """A state struct: its annotated fields, in order, are the C struct's members."""

    def mark(cls):
        cls.c_name = c_name
        return cls

    return mark


def export(function):
    """A public entry point: ``<PREFIX>_<name>`` in C (NULL pointers refused with
    ERR_ARGUMENT, NULL out-parameters skipped); static otherwise."""
    return function


def _builtin(*_):
    raise RuntimeError("filter programs are translated by derive/translate/, not run")


zeros = izeros = nans = all_finite = wrap_angle = fabs = fmax = fmin = sqrt = isfinite = real = clear = _builtin

# Constants (values in each backend: derive/translate/model.py CONSTANTS)
NAN = INFINITY = MAX_ANGLE = MIN_NORMAL = REAL_MAX = MAX_LANDMARKS = COVARIANCE_TOLERANCE = None
CIRCLE_MARGIN_ENTER = CIRCLE_MARGIN_LEAVE = BEARING_MODE = POSE_MODE = COINCIDENT = MAX_CALIBRATION = None
ODOMETRY_RUN = ODOMETRY_ROW = None
OK = ERR_NONFINITE = ERR_SINGULAR = ERR_ARGUMENT = ERR_INDEX = ERR_COVARIANCE = None
ERR_OVERFLOW = ERR_INDEFINITE = ERR_ON_LANDMARK = ERR_COINCIDENT = None
