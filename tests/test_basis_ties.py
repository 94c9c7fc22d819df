"""The angular-state EKF's basis among concyclic landmarks: every triplet of four landmarks
on one circle has that circle, so their circle ratios are equal but for rounding; the basis
is the first triplet in lexicographic order (derive/programs/angular_ekf.py best_basis),
whatever the rounding. The warehouse scenario's symmetric layout has such sets, and a basis
chosen by rounding there was one whose bearings went near-singular (its covariance ratio
1e-13) on run 1."""

import itertools
import math

import numpy as np
import pytest

from anglestate.generated.py import registry
from anglestate.runtime.filters import AngularStateEKF

ANGLES = np.radians([10.0, 100.0, 190.0, 280.0])
LANDMARKS = np.column_stack([5.0 * np.cos(ANGLES), 5.0 * np.sin(ANGLES)])
_RATIO = registry.scalar_kernel("triplet_circle_ratio")


def _poses(count=200, seed=7):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-1.5, 1.5, (count, 2)), rng.uniform(-math.pi, math.pi, count)])


def test_the_concyclic_ratios_differ_by_rounding_only_and_not_always_by_nothing():
    covariance = np.diag([1e-4, 2e-4, 1e-5])
    differ = 0
    for pose in _poses():
        ratios = [
            _RATIO(LANDMARKS[list(t)].reshape(6).tolist(), pose.tolist(), covariance.reshape(9).tolist())[0]
            for t in itertools.combinations(range(4), 3)
        ]
        assert max(ratios) - min(ratios) <= 1e-12 * max(ratios)
        differ += max(ratios) != min(ratios)
    assert differ > 0  # rounding alone would choose the basis for these poses


@pytest.mark.parametrize("backend", ["python", "c"])
def test_the_basis_among_concyclic_landmarks_is_the_first_triplet(backend):
    for pose in _poses():
        ekf = AngularStateEKF(LANDMARKS, pose, np.diag([1e-4, 2e-4, 1e-5]), 1e-3, backend=backend)
        assert tuple(ekf.basis) == (0, 1, 2), pose
