"""Odometry with its covariance: a robot on three omnidirectional wheels (SPHERIK-3×3),
and a differential drive (DifferentialDriveOdometry, at the end of this module).

Wheel j (j = 1..3) sits at αj = γ + 2π(j−1)/3 around the centre, listed counter-clockwise,
at distance R from it; r is the wheel radius and the drive direction is tangent to the
circle. Two sign conventions for the wheel rates φ̇j:

* ``"anglestate"`` (default, derive/omniwheel.py): r·φ̇j = −sin αj·u + cos αj·v + R·ω,
  so a positive rate on every wheel turns the robot counter-clockwise.
* ``"ros2"``: ros2_controllers' omni_wheel_drive_controller, whose rows are
  (sin θj, −cos θj, −R) with θj = 2π(j−1)/3 + wheel_offset: the opposite sign (a positive
  rate on every wheel turns the robot clockwise). γ plays the role of wheel_offset.
  Implemented by negating wheel rates and increments on the way in and out.

The displacement over an interval assumes a constant twist over it (the SE(2)
exponential, exact for arcs), expressed in the robot frame at the start of the interval.
"""

import math

import numpy as np

from ..generated.py import registry
from .validation import finite_array, positive_scalar, real_array

_displacement = registry.kernel("omniwheel_displacement")
_twist = registry.kernel("omniwheel_twist")
_wheel_rates = registry.kernel("omniwheel_wheel_rates")

CONVENTIONS = ("anglestate", "ros2")

DEFAULT_NOISE_GAIN = 1e-5
"""k (rad): encoder variance grows by k·|Δφ| rad² per wheel. A placeholder to calibrate."""

DEFAULT_NOISE_FLOOR = 1e-10
"""Variance floor (rad²) per wheel and increment (quantization, timing). A placeholder."""


def _finite_scalar(name, value):
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return number


def _non_negative_scalar(name, value):
    number = _finite_scalar(name, value)
    if number < 0:
        raise ValueError(f"{name} must be non-negative, got {value!r}")
    return number


class OmniwheelOdometry:
    """Three-omniwheel kinematics and dead-reckoning increments with covariance.

    wheel_radius r (m) and base_radius R (m, centre to wheel contact): positive, finite.
    gamma γ (rad): angle of wheel 1 from the robot's x axis; the others follow at +120°,
    +240° (counter-clockwise).
    noise_gain k (rad) and noise_floor (rad²): encoder variance per wheel and increment
    σφj² = k·|Δφj| + floor, the wheels independent. The defaults (k = 1e-5 rad,
    floor = 1e-10 rad²) are placeholders: calibrate them for the actual encoders and wheels
    (slip usually dominates the encoder resolution).
    convention: "anglestate" or "ros2" (see the module docstring).
    """

    __slots__ = (
        "_wheel_radius",
        "_base_radius",
        "_gamma",
        "_noise_gain",
        "_noise_floor",
        "_convention",
        "_sign",
        "_geometry",
        "_noise",
    )

    def __init__(
        self,
        wheel_radius,
        base_radius,
        gamma=0.0,
        *,
        noise_gain=DEFAULT_NOISE_GAIN,
        noise_floor=DEFAULT_NOISE_FLOOR,
        convention="anglestate",
    ):
        self._wheel_radius = positive_scalar("wheel_radius", wheel_radius)
        self._base_radius = positive_scalar("base_radius", base_radius)
        self._gamma = _finite_scalar("gamma", gamma)
        self._noise_gain = _non_negative_scalar("noise_gain", noise_gain)
        self._noise_floor = _non_negative_scalar("noise_floor", noise_floor)
        if not isinstance(convention, str) or convention not in CONVENTIONS:
            raise ValueError(f"convention must be one of {', '.join(map(repr, CONVENTIONS))}, got {convention!r}")
        self._convention = convention
        self._sign = 1.0 if convention == "anglestate" else -1.0
        self._geometry = np.array([self._wheel_radius, self._base_radius, self._gamma])
        self._noise = np.array([self._noise_gain, self._noise_floor])

    wheel_radius = property(lambda self: self._wheel_radius, doc="r (m)")
    base_radius = property(lambda self: self._base_radius, doc="R (m)")
    gamma = property(lambda self: self._gamma, doc="γ (rad), angle of wheel 1")
    noise_gain = property(lambda self: self._noise_gain, doc="k (rad)")
    noise_floor = property(lambda self: self._noise_floor, doc="variance floor (rad²)")
    convention = property(lambda self: self._convention, doc='"anglestate" or "ros2"')

    def __repr__(self):
        return (
            f"OmniwheelOdometry(wheel_radius={self._wheel_radius!r}, "
            f"base_radius={self._base_radius!r}, gamma={self._gamma!r}, "
            f"noise_gain={self._noise_gain!r}, noise_floor={self._noise_floor!r}, "
            f"convention={self._convention!r})"
        )

    def increment(self, wheel_angle_increments):
        """Displacement over one interval from the three wheel-angle increments Δφ (rad).

        Returns delta (3,) = (Δx, Δy (m), Δψ (rad)) in the robot frame at the start of the
        interval, and its covariance Σ_Δ = G·diag(k·|Δφj| + floor)·Gᵀ (3, 3) with
        G = ∂Δ/∂Δφ, symmetric (symmetrized explicitly) and positive semi-definite.
        A batch (..., 3) of intervals gives (..., 3) and (..., 3, 3)."""
        increments = finite_array(
            "wheel_angle_increments", real_array("wheel_angle_increments", wheel_angle_increments, (3,))
        )
        delta, _, covariance = _displacement(self._sign * increments, self._geometry, self._noise)
        covariance = 0.5 * (covariance + np.swapaxes(covariance, -1, -2))
        return delta, covariance

    def twist(self, wheel_rates):
        """Body twist (..., 3) = (u, v (m/s), ω (rad/s)) from wheel rates (..., 3) (rad/s)."""
        rates = finite_array("wheel_rates", real_array("wheel_rates", wheel_rates, (3,)))
        (twist,) = _twist(self._sign * rates, self._geometry)
        return twist

    def wheel_rates(self, twist):
        """Wheel rates (..., 3) (rad/s) that produce the body twist (..., 3) = (u, v, ω)."""
        twist = finite_array("twist", real_array("twist", twist, (3,)))
        (rates,) = _wheel_rates(twist, self._geometry)
        return self._sign * rates


_drive_displacement = registry.kernel("differential_drive_displacement")
_drive_twist_displacement = registry.kernel("differential_drive_twist_displacement")
_drive_twist = registry.kernel("differential_drive_twist")
_drive_wheel_rates = registry.kernel("differential_drive_wheel_rates")

DEFAULT_AXIS_NOISE = (1e-4, 1e-10, 1e-4, 1e-10)
"""(ks (m), floor_s (m²), kθ (rad), floor_θ (rad²)) of the twist form's per-axis model
σs² = ks·|s| + floor_s, σθ² = kθ·|θ| + floor_θ. Placeholders to calibrate."""


class DifferentialDriveOdometry:
    """Differential-drive kinematics (two wheels on one axle) and dead-reckoning increments
    with covariance (derive/differential_drive.py).

    wheel_radius r (m) and track_width b (m, between the wheels' contact points): positive,
    finite. v = r·(φ̇R + φ̇L)/2, ω = r·(φ̇R − φ̇L)/b: positive rates on both wheels drive
    forward, the right wheel faster turns counter-clockwise. The displacement over an
    interval is the exact arc of a constant twist, in the robot frame at its start:
    Δx = s·sinc θ, Δy = s·(1 − cos θ)/θ, Δψ = θ (s the arc length, θ the turn).

    Two noise models:
    * per wheel (``increment``): noise_gain k (rad) and noise_floor (rad²), encoder
      variance σφ² = k·|Δφ| + floor for each wheel, independent;
    * per axis (``twist_increment``, a log of (v, ω)): axis_noise (ks, floor_s, kθ,
      floor_θ), σs² = ks·|v dt| + floor_s (m²), σθ² = kθ·|ω dt| + floor_θ (rad²).
    The defaults are placeholders: calibrate them for the actual robot.
    """

    __slots__ = ("_wheel_radius", "_track_width", "_noise_gain", "_noise_floor", "_axis_noise", "_geometry", "_noise")

    def __init__(
        self,
        wheel_radius,
        track_width,
        *,
        noise_gain=DEFAULT_NOISE_GAIN,
        noise_floor=DEFAULT_NOISE_FLOOR,
        axis_noise=DEFAULT_AXIS_NOISE,
    ):
        self._wheel_radius = positive_scalar("wheel_radius", wheel_radius)
        self._track_width = positive_scalar("track_width", track_width)
        self._noise_gain = _non_negative_scalar("noise_gain", noise_gain)
        self._noise_floor = _non_negative_scalar("noise_floor", noise_floor)
        self._axis_noise = _axis_noise(axis_noise)
        self._geometry = np.array([self._wheel_radius, self._track_width])
        self._noise = np.array([self._noise_gain, self._noise_floor])

    wheel_radius = property(lambda self: self._wheel_radius, doc="r (m)")
    track_width = property(lambda self: self._track_width, doc="b (m)")
    noise_gain = property(lambda self: self._noise_gain, doc="k (rad)")
    noise_floor = property(lambda self: self._noise_floor, doc="variance floor (rad²)")
    axis_noise = property(lambda self: tuple(self._axis_noise), doc="(ks, floor_s, kθ, floor_θ)")

    def __repr__(self):
        return (
            f"DifferentialDriveOdometry(wheel_radius={self._wheel_radius!r}, track_width={self._track_width!r}, "
            f"noise_gain={self._noise_gain!r}, noise_floor={self._noise_floor!r}, axis_noise={self.axis_noise!r})"
        )

    def increment(self, wheel_angle_increments):
        """Displacement over one interval from the left and right wheel-angle increments
        (ΔφL, ΔφR) (rad): delta (3,) = (Δx, Δy (m), Δψ (rad)) in the robot frame at the
        start, and Σ_Δ = G·diag(k·|Δφ| + floor)·Gᵀ (3, 3), G = ∂Δ/∂Δφ, symmetric positive
        semidefinite. A batch (..., 2) gives (..., 3) and (..., 3, 3)."""
        increments = finite_array(
            "wheel_angle_increments", real_array("wheel_angle_increments", wheel_angle_increments, (2,))
        )
        delta, _, covariance = _drive_displacement(increments, self._geometry, self._noise)
        return delta, 0.5 * (covariance + np.swapaxes(covariance, -1, -2))

    def twist_increment(self, twist, dt):
        """Displacement of a constant twist (v (m/s), ω (rad/s)) over dt (s, >= 0), the
        exact arc, and its covariance from the per-axis model (axis_noise). A batch of
        twists (..., 2) with dt a scalar or (...,) gives (..., 3) and (..., 3, 3)."""
        twist = finite_array("twist", real_array("twist", twist, (2,)))
        interval = finite_array("dt", np.asarray(real_array("dt", np.asarray(dt)[..., None], (1,))))
        if (interval < 0).any():
            raise ValueError(f"dt must be non-negative, got {float(interval[interval < 0].flat[0])!r}")
        delta, _, covariance = _drive_twist_displacement(twist, interval, self._axis_noise)
        return delta, 0.5 * (covariance + np.swapaxes(covariance, -1, -2))

    def twist(self, wheel_rates):
        """(v, ω) (..., 2) from the wheel rates (φ̇L, φ̇R) (..., 2) (rad/s)."""
        rates = finite_array("wheel_rates", real_array("wheel_rates", wheel_rates, (2,)))
        (twist,) = _drive_twist(rates, self._geometry)
        return twist

    def wheel_rates(self, twist):
        """(φ̇L, φ̇R) (..., 2) (rad/s) that produce the twist (v, ω) (..., 2)."""
        twist = finite_array("twist", real_array("twist", twist, (2,)))
        (rates,) = _drive_wheel_rates(twist, self._geometry)
        return rates


def _axis_noise(value):
    try:
        noise = [_non_negative_scalar(f"axis_noise[{k}]", v) for k, v in enumerate(value)]
    except TypeError:
        raise ValueError(f"axis_noise must be four non-negative numbers, got {value!r}") from None
    if len(noise) != 4:
        raise ValueError(f"axis_noise must be four non-negative numbers (ks, floor_s, kθ, floor_θ), got {value!r}")
    return np.array(noise)
