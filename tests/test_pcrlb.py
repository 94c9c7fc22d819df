"""The posterior Cramér–Rao bound (experiment/pcrlb.py, issue 15).

* On a linear-Gaussian model, where the Kalman filter is optimal, the bound is the Kalman
  filter's covariance (to 1e-9), in both of its forms (Tichavský's information recursion
  and the covariance form), and the filter's Monte Carlo MSE meets it.
* On the default scenario the two forms agree, and no method's Monte Carlo MSE falls below
  the bound by more than sampling error: a one-sided z-test on the per-run mean squared
  errors (20 runs, z = 3.5, p = 2.3e-4 per comparison, below 3e-3 for all 12), which
  rejects a bound computed with the filters' own, 10x larger, assumed encoder noise.
* With ANGLESTATE_SCENARIO_RUNS set (a campaign), the same z-test on every other embedded
  scenario.
* Every embedded scenario (the named ones of issue 15 included) loads, has a finite
  positive bound and runs.
* The bound on the state augmented with the wheel radius errors (issue 27): the bound itself
  without the states, its pose block the bound with them known exactly, above it with them
  unknown, wheel 1's error (a wheel that does not turn) at its prior, and the augmented
  transition the numerical Jacobian of the motion with radius errors.
"""

import dataclasses
import os

import numpy as np
import pytest

from anglestate.experiment import comparison, pcrlb, simulator
from anglestate.experiment.scenario import EMBEDDED, default_scenario, embedded_scenario
from anglestate.runtime import se2

Z = 3.5


def _linear_model(steps=60, seed=0):
    """A 3-state linear-Gaussian model (position, velocity and a constant offset), a scalar
    measurement of position + offset at most steps, and of the offset alone at some: the
    PCRLB events and the model's matrices."""
    rng = np.random.default_rng(seed)
    dt = 0.1
    f = np.array([[1.0, dt, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    a = rng.normal(size=(3, 3))
    q = 1e-3 * (a @ a.T + 0.1 * np.eye(3))
    rows = [np.array([[1.0, 0.0, 1.0]]), np.array([[0.0, 0.0, 1.0]])]
    events, schedule = [(pcrlb.MARK,)], []
    for k in range(steps):
        events.append((pcrlb.PREDICT, f, q))
        measured = [] if k % 7 == 3 else [rows[0]] + ([rows[1]] if k % 5 == 0 else [])
        for h in measured:
            events.append((pcrlb.UPDATE, h, np.array([[0.04]])))
        schedule.append(measured)
        events.append((pcrlb.MARK,))
    return events, f, q, schedule


def _kalman(p0, f, q, schedule, truth=None, rng=None):
    """The textbook Kalman filter (Joseph form) on the schedule: its covariances and, given
    initial truths (runs, 3) and an rng, its errors (runs, steps + 1, 3) on simulated runs
    that start from the estimate 0 (the gains are the same in every run)."""
    p, covariances = p0.copy(), [p0.copy()]
    x = None if truth is None else np.zeros_like(truth)
    t = None if truth is None else truth.copy()
    errors = [] if truth is None else [x - t]
    root = np.linalg.cholesky(q)
    for measured in schedule:
        p = f @ p @ f.T + q
        if x is not None:
            t = t @ f.T + rng.normal(size=t.shape) @ root.T
            x = x @ f.T
        for h in measured:
            s = h @ p @ h.T + 0.04
            k = p @ h.T / s
            a = np.eye(3) - k @ h
            p = a @ p @ a.T + 0.04 * k @ k.T
            if x is not None:
                z = t @ h.T + rng.normal(0.0, 0.2, size=(len(t), 1))
                x = x + (z - x @ h.T) @ k.T
        covariances.append(p)
        if x is not None:
            errors.append(x - t)
    return np.array(covariances), None if x is None else np.stack(errors, axis=1)


def test_the_bound_is_the_kalman_filters_covariance_on_a_linear_gaussian_model():
    events, f, q, schedule = _linear_model()
    p0 = np.diag([0.5, 0.2, 0.1])
    kalman, _ = _kalman(p0, f, q, schedule)
    for form, bound in (
        ("covariance", pcrlb.covariance_bound(p0, events)),
        ("information", pcrlb.information_bound(np.linalg.inv(p0), events)),
    ):
        assert bound.shape == kalman.shape
        relative = np.abs(bound - kalman).max() / np.abs(kalman).max()
        assert relative < 1e-9, (form, relative)
    # the bound is informative: far below the prior, and not the prior propagated alone
    assert np.trace(kalman[-1]) < 0.1 * np.trace(
        pcrlb.covariance_bound(p0, [e for e in events if e[0] != "update"])[-1]
    )


def test_the_kalman_filter_attains_the_bound_in_monte_carlo():
    """Its MSE, averaged over 400 runs and the steps, is the bound's trace within 4 standard
    errors (an optimal estimator attains the bound; a bound too low or too high fails)."""
    events, f, q, schedule = _linear_model()
    p0 = np.diag([0.5, 0.2, 0.1])
    bound = pcrlb.covariance_bound(p0, events)
    rng = np.random.default_rng(5)
    truth = rng.normal(size=(400, 3)) @ np.linalg.cholesky(p0).T
    _, errors = _kalman(p0, f, q, schedule, truth=truth, rng=rng)
    per_run = np.mean(np.sum(errors**2, axis=2), axis=1)
    target = np.mean(np.trace(bound, axis1=1, axis2=2))
    assert abs(per_run.mean() - target) < 4 * per_run.std(ddof=1) / np.sqrt(len(per_run))


def test_the_two_forms_agree_on_the_default_scenario():
    scenario = dataclasses.replace(default_scenario(), duration=3.0)
    events = pcrlb.scenario_events(scenario)
    p0 = np.diag(np.square(scenario.initial_sigma))
    by_covariance = pcrlb.covariance_bound(p0, events)
    by_information = pcrlb.information_bound(np.linalg.inv(p0), events)
    scale = np.sqrt(np.einsum("kii->ki", by_covariance))
    normalized = (by_covariance - by_information) / (scale[:, :, None] * scale[:, None, :])
    assert np.abs(normalized).max() < 1e-6  # correlation units; eig(Q) spans 4e-16 to 1e-8
    assert len(by_covariance) == len(simulator.simulate_run(scenario, 0).times)


@pytest.fixture(scope="module")
def default_result():
    return comparison.run_experiment(default_scenario(), 20, jobs=2)


def _per_run_mse(result, method):
    error = result.errors[method][:, result.warmup :]
    return np.mean(error[..., 0] ** 2 + error[..., 1] ** 2, axis=1), np.mean(error[..., 2] ** 2, axis=1)


def _below_by_more_than_sampling_error(per_run, bound):
    """True when the mean of per_run is below bound by more than Z standard errors."""
    return per_run.mean() < bound - Z * per_run.std(ddof=1) / np.sqrt(len(per_run))


def test_no_method_beats_the_bound_in_the_default_scenario(default_result):
    result = default_result
    bound = pcrlb.bound_metrics(result.bound, result.warmup)
    for method in comparison.METHODS:
        position, heading = _per_run_mse(result, method)
        assert np.isfinite(position).all(), method
        assert not _below_by_more_than_sampling_error(position, bound["position_rmse_m"] ** 2), method
        assert not _below_by_more_than_sampling_error(heading, bound["heading_rmse_rad"] ** 2), method
    # the test can fail: the bound with the filters' assumed (10x) encoder noise is above
    # what the filters achieve, and the same test rejects it
    inflated = dataclasses.replace(
        default_scenario(),
        noise_gain=default_scenario().filter_noise_gain,
        noise_floor=default_scenario().filter_noise_floor,
    )
    wrong = pcrlb.bound_metrics(pcrlb.scenario_bound(inflated), result.warmup)
    position, _ = _per_run_mse(result, "angular_ekf")
    assert _below_by_more_than_sampling_error(position, wrong["position_rmse_m"] ** 2)


def test_the_bound_is_in_the_metrics_and_the_ratios_follow(default_result):
    metrics = default_result.metrics()
    bound = metrics["pcrlb"]
    assert set(bound) == {"position_rmse_m", "heading_rmse_rad"}
    for method in comparison.METHODS:
        row = metrics[method]
        assert row["position_rmse_over_pcrlb"] == row["position_rmse_m"] / bound["position_rmse_m"]
        assert row["heading_rmse_over_pcrlb"] >= 1.0 - 0.05  # sampling error allowed
        assert 0.0 <= row["nees_inside_band"] <= 1.0


@pytest.mark.parametrize("name", EMBEDDED)
def test_every_embedded_scenario_has_a_bound_and_runs(name):
    scenario = embedded_scenario(name)
    short = dataclasses.replace(scenario, duration=min(3.0, simulator.Trajectory(scenario.trajectory).duration))
    result = comparison.run_experiment(short, 2)
    metrics = result.metrics()
    assert np.isfinite(result.bound).all() and result.bound.shape == (len(result.times), 3, 3)
    assert np.linalg.eigvalsh(result.bound).min() > 0
    assert 0 < metrics["pcrlb"]["position_rmse_m"] < 0.1 and 0 < metrics["pcrlb"]["heading_rmse_rad"] < 0.1
    for method in comparison.METHODS:
        if method != "naive":  # it has no pose while fewer than three landmarks are in view
            assert metrics[method]["lost_runs"] == 0, method
        assert np.isfinite(metrics[method]["position_rmse_m"]), method


def test_the_named_scenarios_are_the_brief():
    base = default_scenario()
    bad = embedded_scenario("bad-start")
    assert (
        bad.initial_sigma == (0.3, 0.3, 0.2)
        and dataclasses.replace(
            bad, initial_sigma=base.initial_sigma, name=base.name, description=base.description, source=base.source
        )
        == base
    )
    noisy = embedded_scenario("noisy-bearings")
    assert noisy.sensor_sigma == 5e-3
    for name, rate in (("fast", 8.0), ("fast-4hz", 4.0)):
        fast = embedded_scenario(name)
        assert fast.trajectory["speed"] == 3.0 and fast.sensor_rate == rate


CAMPAIGN_RUNS = int(os.environ.get("ANGLESTATE_SCENARIO_RUNS") or 4)
"""Runs of the campaign below: 4 in CI (a bounded part), ANGLESTATE_SCENARIO_RUNS (e.g. 100,
minutes a scenario) for the full campaign, as in tests/test_scenarios_n.py."""


@pytest.mark.parametrize("name", [n for n in EMBEDDED if n != "default"])
def test_no_method_beats_the_bound_in_any_scenario(name):
    """The default scenario's test on every other embedded scenario, over CAMPAIGN_RUNS runs."""
    result = comparison.run_experiment(embedded_scenario(name), CAMPAIGN_RUNS, jobs=2)
    bound = pcrlb.bound_metrics(result.bound, result.warmup)
    for method in comparison.METHODS:
        if method == "naive":  # NaN where fewer than three landmarks are in view
            continue
        position, heading = _per_run_mse(result, method)
        print(f"\n{name} {method}: position MSE / bound {position.mean() / bound['position_rmse_m'] ** 2:.3f}")
        assert not _below_by_more_than_sampling_error(position, bound["position_rmse_m"] ** 2), method
        assert not _below_by_more_than_sampling_error(heading, bound["heading_rmse_rad"] ** 2), method


# --- the bound on the state augmented with the wheel radius errors (issue 27) ----------------


def _self_calibration(**changes):
    return dataclasses.replace(embedded_scenario("self-calibration"), duration=4.0, **changes)


def test_without_calibration_states_the_augmented_bound_is_the_bound():
    scenario = dataclasses.replace(default_scenario(), duration=3.0)
    augmented = pcrlb.augmented_bound(scenario)
    assert augmented.shape[1:] == (3, 3)
    assert np.array_equal(augmented, pcrlb.scenario_bound(scenario))


def test_with_the_radius_errors_known_exactly_the_pose_block_is_the_bound():
    """radius_error_sigma 0: the states carry no uncertainty, so the pose block is the bound
    without them, to rounding where the wheels are nominal; with the default's 0.5 % on
    wheel 2 the encoder noise goes through the true wheels, (1.005)² on that wheel's share."""
    nominal = _self_calibration(wheel_radius_error=(0.0, 0.0, 0.0))
    plain = dataclasses.replace(nominal, calibration="none", radius_error_sigma=None)
    known = pcrlb.augmented_bound(nominal, radius_error_sigma=0.0)
    assert known.shape[1:] == (6, 6) and np.abs(known[:, 3:, :]).max() == 0.0
    reference = pcrlb.scenario_bound(plain)
    assert np.abs(known[:, :3, :3] - reference).max() < 1e-9 * np.abs(reference).max()
    scenario = _self_calibration()
    default_known = pcrlb.augmented_bound(scenario, radius_error_sigma=0.0)[:, :3, :3]
    default_plain = pcrlb.scenario_bound(dataclasses.replace(scenario, calibration="none", radius_error_sigma=None))
    ratio = (
        pcrlb.bound_metrics(default_known, 14)["position_rmse_m"]
        / pcrlb.bound_metrics(default_plain, 14)["position_rmse_m"]
    )
    assert 1.0 < ratio < 1.01


def test_unknown_radius_errors_raise_the_pose_bound_and_wheel_1_keeps_its_prior():
    scenario = _self_calibration()
    augmented = pcrlb.augmented_bound(scenario)
    known = pcrlb.augmented_bound(scenario, radius_error_sigma=0.0)
    assert np.array_equal(pcrlb.scenario_bound(scenario), augmented[:, :3, :3])
    for unknown, exact in zip(augmented[1:, :3, :3], known[1:, :3, :3]):
        assert np.linalg.eigvalsh(unknown - exact).min() > -1e-12 * np.abs(exact).max()
    assert np.trace(augmented[-1, :2, :2]) > 1.2 * np.trace(known[-1, :2, :2])
    variances = np.einsum("kii->ki", augmented[:, 3:, 3:])
    prior = scenario.radius_error_sigma**2
    assert variances[0].tolist() == [prior] * 3
    # wheel 1 (at γ = 0) does not turn when driving along x: nothing informs its radius
    assert np.abs(variances[:, 0] / prior - 1.0).max() < 1e-12
    # constant states: their variance never grows, and wheels 2 and 3 are learnt
    assert (np.diff(variances[:, 1:], axis=0) <= 1e-18).all()
    assert (variances[-1, 1:] < 0.01 * prior).all()


def test_the_augmented_transition_is_the_jacobian_of_the_motion_with_radius_errors():
    """F_a of a predict event against central differences of (x, e) ↦ (x ⊕ Δ(Δφ, e), e), Δ
    the wheels' displacement (runtime/calibration.py WheelRadii), at a turning move."""
    scenario = _self_calibration()
    model = comparison.wheel_radii_model(scenario)
    increments, errors = np.array([0.3, -0.2, 0.5]), np.array([0.01, -0.02, 0.005])
    start = np.array([0.4, -1.0, 2.5])
    delta, sigma, jacobian = model.step(increments, errors)
    kind, f_a, q_a = pcrlb._predict(start, se2.compose(start, delta), sigma, jacobian)
    assert kind == pcrlb.PREDICT and f_a.shape == q_a.shape == (6, 6)

    def motion(state):
        moved = se2.compose(state[:3], model.step(increments, state[3:])[0])
        return np.concatenate([moved, state[3:]])

    state, step = np.concatenate([start, errors]), 1e-6
    numeric = np.stack([(motion(state + step * e) - motion(state - step * e)) / (2 * step) for e in np.eye(6)], axis=1)
    np.testing.assert_allclose(f_a, numeric, rtol=0, atol=1e-8)
    assert np.abs(q_a[3:]).max() == 0.0 and np.abs(q_a[:, 3:]).max() == 0.0
