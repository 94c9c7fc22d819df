"""Wheel radius errors as calibration states in the simulator (issue 27 item 2).

The embedded ``self-calibration`` scenario is the default one with ``[filter] calibration =
"wheel_radii"`` and the true encoder noise. Checked here:

* the scenario keys and their errors (a differential drive is refused);
* the share of a tick the EKFs predict with, Δ(s·Δφ), composes back to the tick (the
  constant twist), so the split at a detection loses nothing;
* on the scenario both EKFs come within 1.2× of the augmented bound (and at the documented
  0.973× within the run-to-run spread) with the run-averaged NEES in band at least 90 % of
  the scored ticks, estimate wheel 2's 0.5 % to within the sampling error of their own σ,
  which is the bound's in every run, agree with each other, and leave wheel 1 (which does
  not turn on the line) at its prior; told the true noise without the states they fail both
  criteria (the test can fail);
* `anglestate simulate` prints and writes the estimates (summary.json "calibration",
  calibration.png) and leaves the default summary without them.
"""

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from test_scenarios_n import _write

from anglestate.experiment import comparison, pcrlb
from anglestate.experiment.scenario import ScenarioError, embedded_scenario, load_scenario
from anglestate.runtime import se2

RUNS = 12
DOCUMENTED_RATIO = 0.973  # both EKFs' position RMSE over the augmented bound, 100 runs (docs/measurements.md)


def test_the_scenario_is_the_default_with_the_states_and_the_true_noise():
    scenario = embedded_scenario("self-calibration")
    default = embedded_scenario("default")
    assert scenario.calibration == "wheel_radii" and scenario.radius_error_sigma == 0.01
    assert (scenario.filter_noise_gain, scenario.filter_noise_floor) == (scenario.noise_gain, scenario.noise_floor)
    assert default.calibration == "none" and default.radius_error_sigma is None
    same = dataclasses.replace(
        scenario,
        name=default.name,
        description=default.description,
        source=default.source,
        calibration="none",
        radius_error_sigma=None,
        filter_noise_gain=default.filter_noise_gain,
    )
    assert same == default


@pytest.mark.parametrize(
    "name, replace, message",
    [
        (
            "self-calibration",
            {'calibration = "wheel_radii"': 'calibration = "radii"'},
            r"\[filter\] calibration: expected one of none, wheel_radii, got 'radii'",
        ),
        (
            "self-calibration",
            {'calibration = "wheel_radii"': 'calibration = "none"'},
            r"\[filter\] radius_error_sigma: expected no radius_error_sigma without calibration",
        ),
        (
            "self-calibration",
            {"radius_error_sigma = 0.01": "radius_error_sigma = 0.0"},
            r"\[filter\] radius_error_sigma: expected a positive number, got 0.0",
        ),
        (
            "self-calibration",
            {"radius_error_sigma = 0.01": "radius_error_sigma = 1.5"},
            r"\[filter\] radius_error_sigma: expected a relative sigma below 1, got 1.5",
        ),
        (
            "self-calibration",
            {"radius_error_sigma = 0.01": 'radius_error_sigma = "1 %"'},
            r"\[filter\] radius_error_sigma: expected a number, got '1 %'",
        ),
        (
            "differential",
            {"[filter]\n": '[filter]\ncalibration = "wheel_radii"\n'},
            r'\[filter\] calibration: "wheel_radii" needs \[robot\] drive = "omniwheel" .* got drive \'differential\'',
        ),
    ],
)
def test_bad_calibration_keys_are_refused_naming_them(tmp_path, name, replace, message):
    with pytest.raises(ScenarioError, match=message) as error:
        load_scenario(_write(tmp_path, name, replace))
    assert "\n" not in str(error.value)


def test_a_share_of_a_tick_composes_back_to_the_tick():
    """Δ(s·Δφ, e) ⊕ Δ((1 − s)·Δφ, e) = Δ(Δφ, e): the wheels turn at constant rates within a
    tick, so the twist is linear in the increments and its shares compose exactly."""
    model = comparison.wheel_radii_model(embedded_scenario("self-calibration"))
    rng = np.random.default_rng(3)
    for _ in range(20):
        increments, errors, s = rng.normal(0.0, 0.3, 3), rng.normal(0.0, 0.01, 3), rng.uniform()
        whole = model.step(increments, errors)[0]
        first, rest = model.step(np.stack([s * increments, (1 - s) * increments]), errors)[0]
        np.testing.assert_allclose(se2.compose(first, rest), whole, rtol=0, atol=1e-15)


@pytest.fixture(scope="module")
def calibrated():
    return comparison.run_experiment(embedded_scenario("self-calibration"), RUNS, jobs=2, peers=False)


def test_both_ekfs_are_at_the_augmented_bound_and_consistent(calibrated):
    metrics = calibrated.metrics()
    for method in ("pose_ekf", "angular_ekf"):
        row = metrics[method]
        ratio = row["position_rmse_over_pcrlb"]
        print(f"\n{method}: {ratio:.3f} x bound, NEES in band {row['nees_inside_band']:.2f}")
        # the criteria
        assert ratio <= 1.2, method
        assert row["nees_inside_band"] >= 0.9, method
        assert row["lost_runs"] == 0
        # the documented 100-run ratio (docs/measurements.md), within 3 standard errors of a
        # RUNS-run ratio by the spread of its per-run mean squared errors (0.043 by that of 96 runs)
        error = calibrated.errors[method][:, calibrated.warmup :]
        mse = np.mean(error[..., 0] ** 2 + error[..., 1] ** 2, axis=1)
        standard_error = 0.5 * ratio * np.std(mse, ddof=1) / np.sqrt(RUNS) / np.mean(mse)
        assert abs(ratio - DOCUMENTED_RATIO) < 3 * standard_error, (method, ratio, standard_error)
    # the bound is the augmented one: 0.393 mm, 1.165x the bound with the radius errors known
    # exactly (0.337 mm); both are deterministic (the truth does not depend on the seed)
    known = pcrlb.bound_metrics(
        pcrlb.augmented_bound(calibrated.scenario, radius_error_sigma=0.0)[:, :3, :3], calibrated.warmup
    )
    assert metrics["pcrlb"]["position_rmse_m"] == pytest.approx(0.393e-3, abs=0.5e-6)
    assert known["position_rmse_m"] == pytest.approx(0.337e-3, abs=0.5e-6)
    assert metrics["pcrlb"]["position_rmse_m"] / known["position_rmse_m"] == pytest.approx(1.165, abs=5e-4)


def test_the_radius_errors_are_estimated_within_their_sigma(calibrated):
    table = calibrated.calibration_metrics()
    bound = table["pcrlb"]
    assert bound["radius_error_1"]["sigma"] == pytest.approx(0.01, rel=1e-9)  # wheel 1 does not turn
    for method in ("pose_ekf", "angular_ekf"):
        states = table[method]
        assert states["radius_error_2"]["truth"] == 0.005
        for j, name in ((1, "radius_error_2"), (2, "radius_error_3")):
            row = states[name]
            # the filter's own σ is the bound's in every run (within 0.21 % over 96 runs), far below the prior
            sigmas = np.sqrt(calibrated.calibration_covariances[method][:, -1, j, j])
            np.testing.assert_allclose(sigmas, bound[name]["sigma"], rtol=3e-3, err_msg=f"{method} {name}")
            assert row["sigma"] < 0.05 * 0.01
            # the mean over the runs is the truth within 4 standard errors of the spread the σ claims
            assert abs(row["estimate_mean"] - row["truth"]) < 4 * row["sigma"] / np.sqrt(RUNS), (method, name)
            # and the spread is the σ within the sampling error of a 12-run RMS
            assert 0.5 < row["error_rmse"] / row["sigma"] < 1.6, (method, name)
        # wheel 1 barely moves from its prior: only the encoder noise turns it
        assert states["radius_error_1"]["sigma"] == pytest.approx(0.01, rel=1e-4)
        assert abs(states["radius_error_1"]["estimate_mean"]) < 1e-4
    # the two EKFs agree: in each run within 0.1 σ (within 3.5 % of σ over 96 runs)
    difference = calibrated.calibration_errors["pose_ekf"][:, -1] - calibrated.calibration_errors["angular_ekf"][:, -1]
    assert np.all(np.abs(difference) < 0.1 * bound["radius_error_2"]["sigma"])


def test_without_the_states_the_true_noise_fails_both_criteria():
    scenario = dataclasses.replace(embedded_scenario("self-calibration"), calibration="none", radius_error_sigma=None)
    result = comparison.run_experiment(scenario, RUNS, jobs=2, peers=False)
    assert result.calibration_metrics() == {} and result.calibration_bound is None
    for method in ("pose_ekf", "angular_ekf"):
        row = result.metrics()[method]
        assert row["position_rmse_over_pcrlb"] > 1.5 and row["nees_inside_band"] < 0.5, method


def _simulate(*argv):
    return subprocess.run(
        [sys.executable, "-m", "anglestate.cli", "simulate", *argv, "--no-progress", "--no-peers"],
        capture_output=True,
        text=True,
        timeout=600,
        env=dict(os.environ, COLUMNS="80"),
    )


def test_simulate_prints_and_writes_the_estimates(tmp_path):
    short = _write(tmp_path, "self-calibration", {"seed = 1\n": "seed = 1\nduration = 2.0\n"})
    out = tmp_path / "out"
    result = _simulate(str(short), "--runs", "2", "--jobs", "1", "--output", str(out))
    assert result.returncode == 0, result.stderr
    assert "for the pose and the wheel radius errors" in result.stdout
    lines = [line.split() for line in result.stdout.splitlines() if line.startswith("angular_ekf     radius_error")]
    assert [line[1] for line in lines] == ["radius_error_1", "radius_error_2", "radius_error_3"]
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["calibration"]) == {"pose_ekf", "angular_ekf", "pcrlb"}
    printed = summary["calibration"]["angular_ekf"]["radius_error_2"]["estimate_mean"]
    assert float(lines[1][2]) == pytest.approx(printed, abs=5e-6)  # printed to 5 decimals
    assert (out / "calibration.png").stat().st_size > 0
    plain = _write(tmp_path, "default", {"seed = 1\n": "seed = 1\nduration = 2.0\n"})
    result = _simulate(str(plain), "--runs", "1", "--jobs", "1", "--output", str(tmp_path / "plain"))
    assert result.returncode == 0, result.stderr
    assert "calibration" not in json.loads((tmp_path / "plain" / "summary.json").read_text())
    assert not (tmp_path / "plain" / "calibration.png").exists()
    assert "which no bound covers" in result.stdout
