"""The derivation checks of `anglestate verify`, seeded, and proof that they can fail."""

import numpy as np
import pytest

from anglestate.generated.py import triangulation as generated
from anglestate.verify import checks

SEED = 20261212


@pytest.mark.parametrize(
    "check",
    [
        checks.check_jacobian_fd,  # ≥ 1000 random layouts, FD of the generated pose
        checks.check_hessian_fd,  # FD of the generated J
        checks.check_moments_algebra,
        checks.check_round_trip,
        checks.check_forms_agree,  # ToTal vs Eq. A.7 vs homogeneous default
        checks.check_collinear,  # in line with two landmarks, and 1e-6 m from it
    ],
)
def test_check_passes(check):
    rows = check(np.random.default_rng(SEED), 1500)
    for row in rows if isinstance(rows, list) else [rows]:
        assert row.samples >= 1000, row
        assert row.passed, row


def test_monte_carlo_covariance_and_bias():
    rows = checks.check_monte_carlo(np.random.default_rng(SEED), configurations=6, draws=300_000)
    for row in rows:
        assert row.passed, row


def test_random_configurations_are_well_conditioned():
    rng = np.random.default_rng(SEED)
    landmarks, poses = checks.random_configurations(rng, 500, margin=0.2)
    assert landmarks.shape == (500, 3, 2) and poses.shape == (500, 3)
    assert checks.distance_to_singular_circle(poses[:, :2], landmarks).min() >= 0.2
    # not all the same layout
    assert np.ptp(landmarks[:, 0, 0]) > 5


def test_fd_check_detects_a_wrong_jacobian(monkeypatch):
    real = generated.triangulate_with_jacobian

    def transposed(*args):
        pose, jacobian, reliability = real(*args)
        return pose, np.swapaxes(jacobian, -1, -2), reliability

    monkeypatch.setattr(generated, "triangulate_with_jacobian", transposed)
    assert not checks.check_jacobian_fd(np.random.default_rng(SEED), 200).passed


def test_monte_carlo_detects_a_missing_bias(monkeypatch):
    real, real_into = generated.pose_bias, generated.pose_bias_into

    def zero_bias(*args, out):  # the expression kernel the runtime evaluates single rows with
        real(*args, out=out)
        out[0][...] = 0.0
        return out

    def zero_bias_into(*args, out, work):  # the in-place kernel the runtime evaluates batches with
        real_into(*args, out=out, work=work)
        out[0][...] = 0.0
        return out

    monkeypatch.setattr(generated, "pose_bias", zero_bias)
    monkeypatch.setattr(generated, "pose_bias_into", zero_bias_into)
    rows = checks.check_monte_carlo(np.random.default_rng(SEED), configurations=6, draws=300_000)
    assert not rows[1].passed


def test_verify_table_lists_every_check():
    rows = checks.run_all(samples=300, seed=SEED, monte_carlo=50_000, configurations=3)
    table = checks.format_table(rows)
    assert table.splitlines()[0].split()[:2] == ["check", "samples"]
    assert len(table.splitlines()) == len(rows) + 2
    assert all(r.passed for r in rows), table
