"""`anglestate errormap`: predicted error maps against Monte Carlo, the files, the CLI errors.

Tolerances. A sample standard deviation from N draws has a relative standard error
√((κ − 1)/(4N)), κ the kurtosis of the variable: 1/√(2N) for a Gaussian (the heading
error, and an upper bound for √(var x + var y)); for the norm of a 2-D Gaussian error κ
lies between 3.25 (isotropic, Rayleigh) and 3.87 (degenerate, half-normal), so at most
0.85/√N ≈ 1.2/√(2N). Per grid point we allow 5 of those (with a few hundred points a
5-sigma excursion has probability ~1e-4) plus 1 % of first-order model error (at
σ = 0.1° and ≥ 0.1 R from the singular circle the second-order terms are ~1e-4 relative;
the measured median deviation on the full grid is 0.1 %). The median ratio over the n
points has a standard error ≈ 1.25·SE/√n (~0.15 % here): we allow 0.5 % + 4 of those,
so a prediction 3 % off fails. The bias is compared only where the predicted |bias| is
≥ 5 sampling errors √((var x + var y)/N) of the mean error; the sampling noise of |mean|
along the bias is at most that error, so we allow 4 of them plus 5 % second-order model
error (the next term is O(σ⁴)).
"""

import argparse
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from anglestate.experiment import errormap
from anglestate.runtime.triangulation import bearings_from_pose, reliability, triangulate
from anglestate.verify.checks import PIERLOT_LANDMARKS

SIGMA = math.radians(0.1)
TRIALS = 2000
STEP = 0.25
MARGIN = 0.1
MODEL_ERROR = 0.01
SE_GAUSSIAN = 1.0 / math.sqrt(2 * TRIALS)
SE_NORM = 0.85 / math.sqrt(TRIALS)
STD_QUANTITIES = {"position_norm_std": SE_NORM, "position_rms": SE_GAUSSIAN, "heading_std": SE_GAUSSIAN}


@pytest.fixture(scope="module")
def coarse():
    return errormap.compute_error_map(PIERLOT_LANDMARKS, SIGMA, step=STEP, trials=TRIALS, seed=1)


def _cli(argv):
    parser = argparse.ArgumentParser(prog="anglestate errormap")
    errormap.add_arguments(parser)
    return errormap.run(parser.parse_args(argv))


# --------------------------------------------------------------------------------------
# Predicted against Monte Carlo
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(STD_QUANTITIES))
def test_predicted_std_agrees_with_monte_carlo_away_from_the_circle(coarse, name):
    se = STD_QUANTITIES[name]
    away = coarse["distance_to_circle"] >= MARGIN
    ratio = coarse[f"ratio_{name}"][away]
    assert ratio.size > 200 and np.isfinite(ratio).all()
    per_point = MODEL_ERROR + 5 * se
    median_tolerance = 0.005 + 4 * 1.25 * se / math.sqrt(ratio.size)
    assert median_tolerance < 0.03 and per_point < 0.15  # tight enough to catch a 3 % / √2 error
    assert np.max(np.abs(ratio - 1)) <= per_point, (ratio.min(), ratio.max())
    assert abs(np.median(ratio) - 1) <= median_tolerance
    # the scatter is sampling noise of about the expected size: the MC is really random
    # with N trials (not, say, the prediction fed back, nor fewer trials than claimed)
    scatter = np.std(np.log(ratio))
    assert 0.5 * se <= scatter <= 1.3 * se, (scatter, se)


def test_summary_reports_the_ratios_away_from_the_circle(coarse):
    summary = errormap.summarize(coarse, margin=MARGIN)
    away = coarse["distance_to_circle"] >= MARGIN
    assert summary["points_away_from_circle"] == int(away.sum())
    stats = summary["ratio_predicted_over_mc"]["position_norm_std"]
    ratio = coarse["ratio_position_norm_std"][away]
    assert stats["points"] == ratio.size
    assert stats["median"] == pytest.approx(np.median(ratio))
    assert stats["p95"] == pytest.approx(np.percentile(ratio, 95))
    assert summary["parameters"]["sigma_deg"] == pytest.approx(0.1)
    assert summary["parameters"]["grid"] == [17, 17] and summary["parameters"]["trials"] == TRIALS
    # at σ = 0.1° the bias (O(σ²)) is far below the MC noise floor (O(σ/√N)): nothing compared
    assert summary["ratio_predicted_over_mc"]["bias_position"]["points"] == 0


def test_bias_agrees_with_monte_carlo_where_it_is_resolvable():
    result = errormap.compute_error_map(PIERLOT_LANDMARKS, math.radians(1.0), step=0.5, trials=20000, seed=2)
    compared = errormap.comparable(result, "bias_position", margin=MARGIN)
    assert compared.sum() >= 20  # the check is not vacuous
    predicted = result["pred_bias_position"][compared]
    measured = result["mc_bias_position"][compared]
    se = result["mc_bias_sampling_error"][compared]
    assert (predicted >= errormap.BIAS_SIGNIFICANCE * se).all()
    assert np.all(np.abs(measured - predicted) <= 4 * se + 0.05 * predicted)
    assert abs(np.median(predicted / measured) - 1) <= 0.05
    # the same test rejects a bias off by a factor 2 (e.g. a lost ½) at most points
    assert np.mean(np.abs(measured - 2 * predicted) > 4 * se + 0.1 * predicted) > 0.8


def test_first_order_breaks_down_on_the_singular_circle():
    """Near the circle the MC error is far from the first-order value at σ = 1° (a sanity
    check that the MC is independent of the prediction, and the reason for the margin)."""
    result = errormap.compute_error_map(PIERLOT_LANDMARKS, math.radians(1.0), step=0.1, trials=400, seed=3)
    near = result["distance_to_circle"] < 0.03
    ratio = result["ratio_position_rms"][near]
    assert np.nanmax(np.abs(np.log(ratio))) > np.log(1.5)


# --------------------------------------------------------------------------------------
# Building blocks
# --------------------------------------------------------------------------------------


def test_norm_std_of_a_gaussian_error():
    a = 0.3
    # isotropic: Rayleigh, std = a √(2 − π/2); degenerate: half-normal, std = a √(1 − 2/π)
    assert errormap.norm_std_from_covariance(a * a, 0.0, a * a) == pytest.approx(
        a * math.sqrt(2 - math.pi / 2), rel=1e-12
    )
    assert errormap.norm_std_from_covariance(a * a, 0.0, 0.0) == pytest.approx(
        a * math.sqrt(1 - 2 / math.pi), rel=1e-12
    )
    # general: E|e| by quadrature over the direction, E|e| = √(π/2)·mean_t √(eᵀ_t C e_t)
    rng = np.random.default_rng(4)
    t = np.linspace(0, 2 * np.pi, 20001)[:-1]
    for _ in range(20):
        root = rng.normal(size=(2, 2)) * rng.uniform(0.01, 3)
        c = root @ root.T
        quad = np.sqrt(c[0, 0] * np.cos(t) ** 2 + 2 * c[0, 1] * np.cos(t) * np.sin(t) + c[1, 1] * np.sin(t) ** 2)
        mean = math.sqrt(math.pi / 2) * quad.mean()
        expected = math.sqrt(np.trace(c) - mean * mean)
        assert errormap.norm_std_from_covariance(c[0, 0], c[0, 1], c[1, 1]) == pytest.approx(expected, rel=1e-9)


def test_elliptic_e():
    m = np.array([0.0, 0.2, 0.7, 0.99, 1 - 1e-12, 1.0])
    t = np.linspace(0, np.pi / 2, 400001)
    f = np.sqrt(1 - m[:, None] * np.sin(t) ** 2)
    quad = (f[:, 1:] + f[:, :-1]).sum(axis=1) / 2 * (t[1] - t[0])
    np.testing.assert_allclose(errormap.elliptic_e(m), quad, rtol=0, atol=1e-10)
    assert errormap.elliptic_e(0.0) == pytest.approx(math.pi / 2, rel=1e-15)
    assert errormap.elliptic_e(1.0) == 1.0


def test_one_pass_triangulation_flags_rows_like_the_runtime():
    rng = np.random.default_rng(5)
    centre, radius = errormap.circumcircle(PIERLOT_LANDMARKS)
    angles = rng.uniform(0, 2 * np.pi, 50)
    on_circle = np.column_stack([centre + radius * np.column_stack([np.cos(angles), np.sin(angles)]), np.zeros(50)])
    elsewhere = np.column_stack([rng.uniform(-2, 2, (200, 2)), rng.uniform(-3, 3, 200)])
    poses = np.concatenate([on_circle, elsewhere])
    bearings = bearings_from_pose(poses, PIERLOT_LANDMARKS) + rng.normal(0, 0.01, (250, 3))
    bearings[:50] = bearings_from_pose(on_circle, PIERLOT_LANDMARKS)
    got, rel = errormap._triangulate_rows(bearings, PIERLOT_LANDMARKS.reshape(6), 1e-9)
    expected = triangulate(bearings, PIERLOT_LANDMARKS)
    assert np.isnan(expected[:, 0]).sum() >= 25  # singular rows are in the sample
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(rel, reliability(bearings, PIERLOT_LANDMARKS))


def test_maps_do_not_depend_on_the_chunk_and_are_seeded():
    args = dict(step=0.5, trials=50, seed=7)
    whole = errormap.compute_error_map(PIERLOT_LANDMARKS, SIGMA, chunk=10**6, **args)
    pieces = errormap.compute_error_map(PIERLOT_LANDMARKS, SIGMA, chunk=3, **args)
    other = errormap.compute_error_map(PIERLOT_LANDMARKS, SIGMA, step=0.5, trials=50, seed=8)
    for key, value in whole.items():
        if key != "seconds":
            np.testing.assert_array_equal(pieces[key], value, err_msg=key)
    assert not np.array_equal(other["mc_position_rms"], whole["mc_position_rms"])


def test_grid_and_shapes():
    result = errormap.compute_error_map(PIERLOT_LANDMARKS, SIGMA, extent=1.0, step=0.5, trials=4)
    np.testing.assert_allclose(result["x"], [-1, -0.5, 0, 0.5, 1])
    assert result["y"].shape == (5,)
    for key in errormap.QUANTITIES:
        for prefix in ("pred", "mc", "ratio"):
            assert result[f"{prefix}_{key}"].shape == (5, 5)
    # row i is y[i], column j is x[j]: [0, 4] is the point (x, y) = (1, −1)
    expected = errormap.distance_to_singular_circle(np.array([1.0, -1.0]), PIERLOT_LANDMARKS)
    assert result["distance_to_circle"][0, 4] == pytest.approx(expected)
    assert len(errormap.grid_axis(2.0, 0.02)) == 201


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(step=0.0), "step"),
        (dict(step=-0.1), "step"),
        (dict(step=5.0), "step"),
        (dict(extent=0.0), "extent"),
        (dict(trials=1), "trials"),
        (dict(trials=2.5), "trials"),
        (dict(sigma=0.0), "sigma"),
        (dict(sigma=float("nan")), "sigma"),
        (dict(seed=-1), "seed"),
        (dict(chunk=0), "chunk"),
        (dict(landmarks=[[0, 0], [1, 1], [2, 2]]), "collinear"),
        (dict(landmarks=[[0, 0], [0, 0], [2, 1]]), "distinct"),
        (dict(landmarks=[[0, 0], [1, 1]]), "landmarks"),
    ],
)
def test_compute_refuses_bad_arguments(kwargs, message):
    call = dict(landmarks=PIERLOT_LANDMARKS, sigma=SIGMA, step=0.5, trials=4)
    call.update(kwargs)
    with pytest.raises(ValueError, match=message):
        errormap.compute_error_map(**call)


# --------------------------------------------------------------------------------------
# Files and command line
# --------------------------------------------------------------------------------------


def test_cli_writes_figures_arrays_and_summary(tmp_path, capsys):
    out = tmp_path / "maps"
    assert _cli(["--step", "0.5", "--trials", "20", "--output", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "sigma = 0.1 deg" in printed and "median" in printed and str(out / "errormap.npz") in printed
    for name in errormap.QUANTITIES:
        png = (out / f"{name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    arrays = np.load(out / "errormap.npz")
    assert arrays["x"].shape == (9,) and arrays["y"].shape == (9,)
    for name in errormap.QUANTITIES:
        for prefix in ("pred", "mc", "ratio"):
            assert arrays[f"{prefix}_{name}"].shape == (9, 9)
    assert arrays["sigma"] == pytest.approx(SIGMA) and arrays["trials"] == 20
    summary = json.loads((out / "errormap.json").read_text())
    assert summary["parameters"]["sigma_deg"] == pytest.approx(0.1)
    assert summary["parameters"]["margin"] == errormap.DEFAULT_MARGIN
    assert summary["parameters"]["landmarks"] == PIERLOT_LANDMARKS.tolist()
    assert 0.5 < summary["ratio_predicted_over_mc"]["position_norm_std"]["median"] < 2


def test_write_error_map_returns_the_files(tmp_path):
    result = errormap.compute_error_map(PIERLOT_LANDMARKS, SIGMA, step=1.0, trials=4)
    files = errormap.write_error_map(result, tmp_path / "a" / "b")
    assert sorted(p.name for p in files) == sorted(
        [f"{n}.png" for n in errormap.QUANTITIES] + ["errormap.npz", "errormap.json"]
    )
    assert all(p.is_file() for p in files)


def test_cli_several_sigmas_one_folder_each(tmp_path, capsys):
    out = tmp_path / "maps"
    argv = [
        "--step",
        "1",
        "--trials",
        "4",
        "--sigma-deg",
        "0.01,1",
        "--output",
        str(out),
        "--landmarks",
        "0,1,-0.866,-0.5,0.866,-0.5",
    ]
    assert _cli(argv) == 0
    for tag in ("0.01", "1"):
        summary = json.loads((out / f"sigma-{tag}deg" / "errormap.json").read_text())
        assert summary["parameters"]["sigma_deg"] == pytest.approx(float(tag))
    assert len(json.loads((out / "errormap.json").read_text())["runs"]) == 2


@pytest.mark.parametrize("make", ["under_a_file", "is_a_file"])
def test_unwritable_output_fails_before_any_work(tmp_path, capsys, monkeypatch, make):
    blocker = tmp_path / "blocker"
    blocker.write_text("a regular file")
    out = blocker / "maps" if make == "under_a_file" else blocker

    def no_work(*args, **kwargs):
        raise AssertionError("the computation started before the output folder was checked")

    monkeypatch.setattr(errormap, "compute_error_map", no_work)
    assert _cli(["--step", "1", "--trials", "4", "--output", str(out)]) == 2
    error = capsys.readouterr().err
    assert f"output folder '{out}'" in error
    assert blocker.read_text() == "a regular file"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--step", "0"], "--step must be positive"),
        (["--step", "-0.5"], "--step must be positive"),
        (["--step", "10"], "--step"),
        (["--extent", "-1"], "--extent must be positive"),
        (["--trials", "1"], "--trials must be at least 2"),
        (["--sigma-deg", "0"], "--sigma-deg must be positive"),
        (["--sigma-deg", "0.1,x"], "'x' is not a number"),
        (["--seed", "-3"], "--seed"),
        (["--margin", "-0.1"], "--margin"),
        (["--landmarks", "1,2,3"], "six numbers"),
        (["--landmarks", "0,0,1,1,2,2"], "collinear"),
    ],
)
def test_cli_refuses_bad_options_clearly(tmp_path, capsys, argv, message):
    out = tmp_path / "never"
    assert _cli(argv + ["--output", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_runtime_module_imports_no_plotting_or_symbolic_stack():
    code = (
        "import sys, anglestate.experiment.errormap; "
        "bad = [m for m in ('matplotlib', 'sympy', 'casadi', 'jinja2', 'scipy') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
