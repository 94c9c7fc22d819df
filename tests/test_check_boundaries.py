"""The argument checks at their boundaries and with their messages (issue 25: the survivors
of the bounded mutation run, .ci/mutation --bounded).

The Python argument checks (runtime/filter_base.py) are tested through the filters, at
the last value each accepts and the first it refuses, with the whole message; the status
table (runtime/status.py) through error_for, with the whole message; the checks of the two
filter programs' Python printing (generated/py/pose_filter.py, angular_ekf.py: variance_of,
valid_variance, gated) directly, at the bounds of their contracts, since the Python API's
checks refuse those inputs before a program sees them. The expected messages are written
here, not read from the code.
"""

import math
import re

import numpy as np
import pytest
from filter_runs import LANDMARKS

from anglestate.generated.py import angular_ekf, pose_filter
from anglestate.generated.py import status as codes
from anglestate.runtime.filters import AngularStateEKF, PoseEKF
from anglestate.runtime.status import SingularGeometryError, error_for

P0 = np.diag([0.02**2, 0.015**2, 0.01**2])
START = np.array([0.4, -0.3, 0.7])
FILTERS = [PoseEKF, AngularStateEKF]
MAX_ANGLE = 1e9  # derive/translate/model.py CONSTANTS
SMALLEST_SIGMA = 2.0**-511  # its square is the smallest normal double, 2^-1022


def _make(cls, **kwargs):
    return cls(LANDMARKS, START, P0, 2e-3, backend="python", **kwargs)


def _exact(message):
    return "^" + re.escape(message) + "$"


GATE_MESSAGE = "gate_probability must be None or a probability in (0, 1), got {}"


@pytest.mark.parametrize("cls", FILTERS)
@pytest.mark.parametrize("probability", [0.0, 1.0, 1.5, -0.5, "0.5", float("nan"), [0.5]])
def test_a_gate_probability_outside_the_open_interval_is_refused_by_name(cls, probability):
    with pytest.raises(ValueError, match=_exact(GATE_MESSAGE.format(repr(probability)))):
        _make(cls, gate_probability=probability)


@pytest.mark.parametrize("cls", FILTERS)
@pytest.mark.parametrize("probability", [1e-300, 0.5, 1 - 2**-53])
def test_a_gate_probability_just_inside_the_interval_is_taken(cls, probability):
    _make(cls, gate_probability=probability)


SIGMA_MESSAGE = "sigma must have a square that is a positive normal float (about 1.5e-154 to 1.3e154 rad), got {}"


@pytest.mark.parametrize("cls", FILTERS)
@pytest.mark.parametrize("sigma", [np.nextafter(SMALLEST_SIGMA, 0.0), 1e-160, 1.5e154, 1e200])
def test_a_sigma_whose_square_is_not_a_positive_normal_float_is_refused(cls, sigma):
    ekf = _make(cls)
    with pytest.raises(ValueError, match=_exact(SIGMA_MESSAGE.format(repr(sigma)))):
        ekf.update(0, 0.3, sigma=sigma)


@pytest.mark.parametrize("cls", FILTERS)
def test_the_smallest_sigma_whose_square_is_normal_is_taken(cls):
    """2^-511: its square is 2^-1022 exactly, the smallest normal double. A detection with
    that noise is compared with the prediction, not refused (it is gated: ν²/S is huge)."""
    ekf = _make(cls)
    assert ekf.update(0, 0.3, sigma=SMALLEST_SIGMA) in (True, False)


ANGLE_MESSAGE = (
    "bearing must be at most 1e+09 rad in magnitude, got {}: an angle that large has lost the precision to be wrapped"
)


@pytest.mark.parametrize("cls", FILTERS)
def test_a_bearing_of_max_angle_is_taken_and_one_beyond_refused(cls):
    ekf = _make(cls)
    ekf.update(0, -MAX_ANGLE)  # taken or gated, not refused: a float's own fast check
    ekf.update(0, -(10**9))  # the same through the full checks (an int)
    ekf.update(0, np.float32(MAX_ANGLE))
    beyond = float(np.nextafter(MAX_ANGLE, np.inf))
    for bearing in (beyond, -beyond):
        with pytest.raises(ValueError, match=_exact(ANGLE_MESSAGE.format(repr(bearing)))):
            ekf.update(0, bearing)


@pytest.mark.parametrize(
    "status, kind, message",
    [
        (codes.ERR_NONFINITE, ValueError, "an input must be finite (predict refused it) (ANGLESTATE_ERR_NONFINITE)"),
        (codes.ERR_ARGUMENT, ValueError, "an input is out of range (predict refused it) (ANGLESTATE_ERR_ARGUMENT)"),
        (codes.ERR_INDEX, ValueError, "predict: the landmark index is out of range (ANGLESTATE_ERR_INDEX)"),
        (
            codes.ERR_ON_LANDMARK,
            SingularGeometryError,
            "predict: the sensor is on a landmark: its bearing is undefined (ANGLESTATE_ERR_ON_LANDMARK)",
        ),
        (99, RuntimeError, "predict: the filter returned an unknown status (99)"),
        (-1, RuntimeError, "predict: the filter returned an unknown status (-1)"),
    ],
)
def test_error_for_names_the_step_the_argument_and_the_status(status, kind, message):
    error = error_for(status, "predict")
    assert type(error) is kind and str(error) == message


def test_error_for_names_the_argument_it_is_given():
    error = error_for(codes.ERR_COVARIANCE, "update", "covariance")
    assert str(error) == (
        "covariance must be symmetric and positive semidefinite (to 1e-09 of its largest entry; update refused it) "
        "(ANGLESTATE_ERR_COVARIANCE)"
    )


PROGRAMS = [pose_filter, angular_ekf]
MIN_NORMAL, REAL_MAX = 2.0**-1022, float(np.finfo(float).max)


@pytest.mark.parametrize("program", PROGRAMS)
def test_the_programs_variance_of_is_sigma_squared_or_zero(program):
    """sigma² of a sigma > 0 whose square is a positive normal real, else 0 (the programs'
    contract; the C printing is the same program)."""
    assert program.variance_of(2.0) == 4.0
    assert program.variance_of(0.5) == 0.25
    assert program.variance_of(SMALLEST_SIGMA) == MIN_NORMAL
    assert program.variance_of(math.sqrt(REAL_MAX)) == math.sqrt(REAL_MAX) ** 2
    for refused in (-1.0, -2.0, 0.0, 1e-160, float(np.nextafter(SMALLEST_SIGMA, 0.0)), 1e200, math.inf, math.nan):
        assert program.variance_of(refused) == 0.0, refused


@pytest.mark.parametrize("program", PROGRAMS)
def test_the_programs_valid_variance_is_a_positive_normal_real(program):
    for taken in (MIN_NORMAL, 1.0, REAL_MAX):
        assert program.valid_variance(taken) is True, taken
    for refused in (0.0, -1.0, float(np.nextafter(MIN_NORMAL, 0.0)), -REAL_MAX, math.inf, math.nan):
        assert program.valid_variance(refused) is False, refused


@pytest.mark.parametrize("program", PROGRAMS)
def test_the_programs_gate_refuses_above_its_threshold_only(program):
    """ν²/S above the threshold is refused, at it taken; a threshold <= 0 is no gate, and a
    threshold below 1 (a gate probability below 0.68) gates like any other."""
    for threshold in (0.455, 2.7, 1e6):
        assert program.gated(threshold, threshold) is False
        assert program.gated(float(np.nextafter(threshold, np.inf)), threshold) is True
        assert program.gated(0.0, threshold) is False
    for threshold in (0.0, -1.0):
        assert program.gated(1e300, threshold) is False
