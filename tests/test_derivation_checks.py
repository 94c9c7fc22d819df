"""The derivation checks of `anglestate verify`, seeded, and proof that they can fail."""

import numpy as np
import pytest

from anglestate.generated.py import triangulation as generated
from anglestate.verify import checks, rows, spec_checks

SEED = 20261212
TRIANGULATION = ["triangulate", "triangulate_with_jacobian", "pose_hessian_diagonal", "triangulate_total"]
TRIANGULATION += ["triangulate_font_llagunes", "pose_covariance", "pose_bias"]


def _spec_rows(names, samples=300):
    """{row name: row} of the specs' own rows (reference and finite differences)."""
    return {row.name: row for row in spec_checks.rows(np.random.default_rng(SEED), samples, names)}


@pytest.mark.parametrize("name", TRIANGULATION)
def test_spec_rows_pass(name):  # the pose, J (also by FD of the pose), the Hessian (FD of J and of the pose), ...
    for row in _spec_rows([name], 1500).values():
        assert row.samples >= 1000, row
        assert row.passed, row


@pytest.mark.parametrize(
    "check",
    [
        checks.check_moments_algebra,
        checks.check_round_trip,
        checks.check_collinear,  # in line with two landmarks, and 1e-6 m from it
    ],
)
def test_check_passes(check):
    rows = check(np.random.default_rng(SEED), 1500)
    for row in rows if isinstance(rows, list) else [rows]:
        assert row.samples >= 1000, row
        assert row.passed, row


MC_CONFIGURATIONS, MC_DRAWS = 6, 300_000


def test_monte_carlo_covariance_and_bias():
    rows = checks.check_monte_carlo(np.random.default_rng(SEED), MC_CONFIGURATIONS, MC_DRAWS)
    for row in rows:
        assert row.passed, row
        assert row.worst > 0.05 * row.tolerance, row  # the statistic is sampling noise, not zero


def test_collinear_row_fails_the_clamped_published_total():
    """The pseudo-singular regression the collinear row exists for: ToTal with cot clamped
    to ±1e8 errs by ~1e-7..1e-6 m there, the default form by ~1e-13."""

    def clamped_total(bearings, landmarks):
        return generated.triangulate_total(bearings, landmarks.reshape(landmarks.shape[:-2] + (6,)))[0]

    for row in checks.check_collinear(np.random.default_rng(SEED), 1500, clamped_total):
        assert not row.passed, row
        assert row.worst > 100 * row.tolerance, row


def test_monte_carlo_tolerances_are_the_stated_quantiles():
    from scipy import stats

    cov_tolerance, z_tolerance = checks.monte_carlo_tolerances(8, 10**6, 1e-6)
    assert cov_tolerance == pytest.approx(np.sqrt(2 * stats.chi2.isf(1e-6 / 8, 6) / 10**6), rel=1e-9)
    assert z_tolerance == pytest.approx(stats.norm.isf(1e-6 / 48), rel=1e-9)


def test_covariance_statistic_has_the_stated_distribution():
    """(N/2)·‖W − I‖²_F of whitened Gaussian sample covariances is χ²₆ (so the bound on
    |λ − 1| has the stated false-alarm rate): its mean 6 and variance 12 over 4000
    simulated N = 2000 covariances, and |λ − 1| ≤ ‖W − I‖_F."""
    rng = np.random.default_rng(SEED)
    n = 2000
    samples = rng.normal(size=(4000, n, 3))
    w = np.einsum("kni,knj->kij", samples - samples.mean(1, keepdims=True), samples - samples.mean(1, keepdims=True))
    w /= n - 1
    frobenius = np.linalg.norm(w - np.eye(3), axis=(1, 2))
    statistic = n / 2 * frobenius**2
    assert abs(statistic.mean() - 6) < 4 * np.sqrt(12 / 4000)
    assert abs(statistic.var() / 12 - 1) < 0.15
    assert (np.abs(np.linalg.eigvalsh(w) - 1).max(-1) <= frobenius + 1e-15).all()


def _scaled_kernels(monkeypatch, name, factor):
    """Scale the runtime's pose_bias or pose_covariance results by ``factor`` (both the
    expression kernel and the in-place kernel the runtime evaluates batches with)."""
    real, real_into = getattr(generated, name), getattr(generated, f"{name}_into")

    def scaled(*args, out):
        real(*args, out=out)
        out[0][...] *= factor
        return out

    def scaled_into(*args, out, work):
        real_into(*args, out=out, work=work)
        out[0][...] *= factor
        return out

    monkeypatch.setattr(generated, name, scaled)
    monkeypatch.setattr(generated, f"{name}_into", scaled_into)


@pytest.mark.parametrize("factor", [0.0, 0.9, 1.1])
def test_monte_carlo_detects_a_bias_error(monkeypatch, factor):
    """A missing bias and a bias 10 % too small or too large each fail the bias row."""
    _scaled_kernels(monkeypatch, "pose_bias", factor)
    cov_row, bias_row = checks.check_monte_carlo(np.random.default_rng(SEED), MC_CONFIGURATIONS, MC_DRAWS)
    assert cov_row.passed
    assert not bias_row.passed, bias_row


@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_monte_carlo_detects_a_covariance_error(monkeypatch, factor):
    """A covariance 10 % too small or too large fails the covariance row."""
    _scaled_kernels(monkeypatch, "pose_covariance", factor)
    cov_row, _ = checks.check_monte_carlo(np.random.default_rng(SEED), MC_CONFIGURATIONS, MC_DRAWS)
    assert not cov_row.passed, cov_row
    assert cov_row.worst > 3 * cov_row.tolerance, cov_row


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
    (row,) = [r for name, r in _spec_rows(["triangulate_with_jacobian"], 200).items() if "central FD" in name]
    assert not row.passed and row.name.startswith("triangulate_with_jacobian.jacobian vs central FD of ∂pose/∂bearings")


def test_verify_table_lists_every_check():
    table_rows = checks.run_all(samples=300, seed=SEED, monte_carlo=50_000, configurations=3)
    table = rows.format_table(table_rows)
    assert table.splitlines()[0].split()[:2] == ["check", "samples"]
    assert len(table.splitlines()) == len(table_rows) + 2
    assert all(r.passed for r in table_rows), table
    names = [r.name for r in table_rows]
    assert len(set(names)) == len(names)
    specs = spec_checks.specs().values()
    assert sum(1 for n in names if " vs central FD of " in n) == sum(len(s.derivatives) for s in specs)


def test_verify_is_seeded_by_default():
    import inspect

    assert inspect.signature(checks.run_all).parameters["seed"].default == checks.DEFAULT_SEED
    first = checks.run_all(samples=200, monte_carlo=20_000, configurations=2)
    second = checks.run_all(samples=200, monte_carlo=20_000, configurations=2)
    assert [(r.name, r.worst) for r in first] == [(r.name, r.worst) for r in second]


def _hide_casadi(monkeypatch):
    """casadi uninstalled, as far as a fresh import can tell: the modules that import it
    (the references, the specs that name them, the checks that read the specs) unloaded."""
    import importlib
    import sys

    monkeypatch.setitem(sys.modules, "casadi", None)
    for name in ("anglestate.verify.spec_checks", "anglestate.verify.sympy_casadi", "anglestate.derive.derivation"):
        package, _, attribute = name.rpartition(".")
        monkeypatch.delattr(importlib.import_module(package), attribute, raising=False)
    for name in [m for m in sys.modules if m.startswith("anglestate.derive.references")] + [
        "anglestate.verify.spec_checks",
        "anglestate.verify.sympy_casadi",
        "anglestate.derive.derivation",
    ]:
        monkeypatch.delitem(sys.modules, name, raising=False)
    monkeypatch.delattr(importlib.import_module("anglestate.derive"), "references", raising=False)


def test_verify_without_casadi_says_so_in_its_exit_code(monkeypatch, capsys):
    from anglestate.cli.main import main

    _hide_casadi(monkeypatch)
    status = main(["verify", "--samples", "200", "--monte-carlo", "20000"])
    out, err = capsys.readouterr()
    assert status == 2
    assert "seed 1" in out
    assert "could not run: casadi not installed" in out and "could not run" in err
    assert "round trip" in out  # the checks that need no casadi still ran


def test_verify_exit_code_on_a_failed_row(monkeypatch, capsys):
    from anglestate.cli.main import main

    monkeypatch.setattr(checks, "COLLINEAR_TOLERANCE", 0.0)
    status = main(["verify", "--samples", "200", "--monte-carlo", "20000", "--seed", "7"])
    out, err = capsys.readouterr()
    assert status == 1
    assert "seed 7" in out and "failed" in err


# ---- every row fails a realistic defect (the collinear, Monte Carlo and FD-Jacobian ones above) ----


def test_hessian_fd_detects_mislabelled_columns(monkeypatch):
    real = generated.pose_hessian_diagonal

    def rotated(*args):  # ∂²/∂θk² filed under the wrong k
        hessian, reliability = real(*args)
        return hessian[..., [1, 2, 0]], reliability

    monkeypatch.setattr(generated, "pose_hessian_diagonal", rotated)
    found = [r for name, r in _spec_rows(["pose_hessian_diagonal"]).items() if "hessian_diagonal vs" in name]
    assert len(found) == 3 and not any(row.passed for row in found)  # the reference, FD of J, FD² of the pose


@pytest.mark.parametrize("defect", ["sigma not squared", "bias without the half"])
def test_moments_algebra_detects_a_wrong_moment(monkeypatch, defect):
    if defect == "sigma not squared":
        real = generated.pose_covariance

        def wrong(bearings, landmarks, sigma):
            _, jacobian, reliability = generated.triangulate_with_jacobian(bearings, landmarks)
            return np.einsum("nik,nk,njk->nij", jacobian, sigma, jacobian), reliability

        monkeypatch.setattr(generated, "pose_covariance", wrong)
    else:
        real = generated.pose_bias

        def wrong(*args):
            bias, reliability = real(*args)
            return 2 * bias, reliability

        monkeypatch.setattr(generated, "pose_bias", wrong)
    assert not checks.check_moments_algebra(np.random.default_rng(SEED), 300).passed


def test_round_trip_detects_swapped_landmarks(monkeypatch):
    real = checks.triangulate

    def swapped(bearings, landmarks):  # bearings 1 and 2 read for the other landmark
        return real(bearings[..., [1, 0, 2]], landmarks)

    monkeypatch.setattr(checks, "triangulate", swapped)
    assert not checks.check_round_trip(np.random.default_rng(SEED), 300).passed


@pytest.mark.parametrize("form", ["triangulate_total", "triangulate_font_llagunes"])
def test_a_form_with_its_landmarks_reversed_fails_its_reference_row(monkeypatch, form):
    real = getattr(generated, form)

    def reversed_landmarks(bearings, landmarks):  # L1 and L3 exchanged, bearings not
        return real(bearings, landmarks[..., [4, 5, 2, 3, 0, 1]])

    monkeypatch.setattr(generated, form, reversed_landmarks)
    found = _spec_rows(["triangulate", "triangulate_total", "triangulate_font_llagunes"])
    assert not found[f"{form}.pose vs line-intersection pose"].passed
    assert all(row.passed for name, row in found.items() if not name.startswith(form))


def _documented_verify_table():
    """[(check, tolerance)] of the verify table in docs/measurements.md."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "measurements.md").read_text(encoding="utf-8")
    block = text.split("<!-- verify table -->\n", 1)[1].split("<!-- end of verify table -->", 1)[0]
    cells = [[c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line)[1:-1]] for line in block.splitlines()]
    return [(name, tolerance) for name, _, tolerance in cells[2:]]


def test_the_documented_tolerances_are_the_asserted_ones():
    """Every row of `anglestate verify` is in docs/measurements.md, in order, with the
    tolerance it asserts (the Monte Carlo ones at the command's default draws)."""
    import inspect

    defaults = inspect.signature(checks.run_all).parameters
    cov, z = checks.monte_carlo_tolerances(defaults["configurations"].default, defaults["monte_carlo"].default)
    found = checks.run_all(samples=100, seed=SEED, monte_carlo=2000, configurations=2)
    asserted = [(row.name, f"{row.tolerance:.3g}") for row in found]
    asserted = [
        (
            name,
            f"{cov:.3g}" if "covariance vs Monte Carlo" in name else f"{z:.3g}" if "bias vs antithetic" in name else t,
        )
        for name, t in asserted
    ]
    assert _documented_verify_table() == asserted
