"""The bearing noise estimated from the fused detections' innovations
(runtime/localizer/noise.py): the truncated-likelihood estimate on draws of its own model,
its standard deviation and bound, and the localizer's summary on a simulated log."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from anglestate.cli.evaluate import _bearing_noise_cell
from anglestate.cli.localize import bearing_noise_text
from anglestate.runtime.consistency import chi2_quantile
from anglestate.runtime.localizer.noise import MIN_DETECTIONS, BearingNoise

sys.path.insert(0, str(Path(__file__).parent))
from test_localizer import SIGMA, _feed, _localizer, simulate  # noqa: E402

GATE = chi2_quantile(0.99, 1)
CONFIGURED = 1e-4  # r₀, rad²


def _draws(seed, r, k, n=2000, configured=CONFIGURED, gate=GATE):
    """(ν²/S, S) of n fused detections: prior shares a ~ U(0, 5 r₀), ν ~ N(0, k a + r),
    kept while ν² <= γ (a + r₀), as the filter's gate keeps them."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        a = rng.uniform(0.0, 5.0 * configured)
        s = a + configured
        nu = rng.normal(0.0, math.sqrt(k * a + r))
        if nu * nu <= gate * s:
            out.append((nu * nu / s, s))
    return out


def _estimate(draws, gate=GATE, configured=CONFIGURED):
    noise = BearingNoise(gate, configured)
    for nis, s in draws:
        noise.add(nis, s)
    return noise.estimate()


def test_the_estimate_and_its_sd_hold_over_unchosen_seeds():
    """Twenty seeds, bearings twice as noisy as configured (a third of them cut by the
    gate) and a filter covariance twice too wide: σ within 3 sd of the truth in at least
    19, the 95 % bound above it in at least 17 (19 expected)."""
    true_r, k = 4.0 * CONFIGURED, 0.5
    within = covered = 0
    for seed in range(20):
        e = _estimate(_draws(seed, true_r, k))
        within += abs(e["sigma"] - math.sqrt(true_r)) <= 3.0 * e["sigma_sd"]
        covered += e["sigma_upper_95"] >= math.sqrt(true_r)
        assert abs(e["prior_scale"] - k) <= 4.0 * e["prior_scale_sd"]
    assert within >= 19
    assert covered >= 17


def test_the_gate_is_in_the_likelihood():
    """The same draws without the truncation term read far low: the gate's term matters."""
    draws = _draws(1, 4.0 * CONFIGURED, 1.0, n=8000)
    truncated, ignored = _estimate(draws), _estimate(draws, gate=None)
    truth = 2.0 * math.sqrt(CONFIGURED)
    assert abs(truncated["sigma"] - truth) <= 3.0 * truncated["sigma_sd"]
    assert ignored["sigma"] < truth - 5.0 * truncated["sigma_sd"]


def test_a_consistent_filter_reads_its_own_noise_and_scale_one():
    e = _estimate(_draws(2, CONFIGURED, 1.0))
    assert abs(e["sigma"] - math.sqrt(CONFIGURED)) <= 3.0 * e["sigma_sd"]
    assert abs(e["prior_scale"] - 1.0) <= 3.0 * e["prior_scale_sd"]
    assert e["configured_sigma"] == math.sqrt(CONFIGURED) and e["detections"] == 2000


def test_innovations_the_prior_explains_alone_give_the_floor_and_a_bound():
    """No bearing noise at all (r = 0): σ at the floor (0, sd None) or tiny, and the bound
    well under the configured σ."""
    e = _estimate(_draws(3, 0.0, 0.7))
    assert e["sigma_upper_95"] < 0.5 * math.sqrt(CONFIGURED)
    assert e["sigma"] <= e["sigma_upper_95"]
    if e["sigma"] == 0.0:
        assert e["sigma_sd"] is None


def test_too_few_or_unusable_detections():
    noise = BearingNoise(GATE, CONFIGURED)
    for _ in range(MIN_DETECTIONS - 1):
        noise.add(0.5, 2e-4)
    for nis, s in ((math.nan, 2e-4), (0.5, 0.0), (0.5, math.inf), (None, 1e-4)):
        noise.add(nis, s)
    assert len(noise) == MIN_DETECTIONS - 1 and noise.estimate() is None
    noise.add(0.5, 2e-4)
    assert noise.estimate() is not None


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_localizer_reports_the_simulated_noise(seed):
    """The simulated log's bearings have σ = SIGMA: configured so, the estimate is within
    3 sd of it; configured twice as wide, the estimate is below the configured value by
    more than 3 sd (it moves towards the truth; see docs/localize.md for its bias then)."""
    rows, _, _, _ = simulate(seed)
    right = _localizer()
    _feed(right, rows)
    e = right.summary()["bearing_noise"]
    assert abs(e["sigma"] - SIGMA) <= 3.0 * e["sigma_sd"]
    assert e["detections"] == right.counts["accepted"]
    wide = _localizer(filter={"bearing_sigma": 2.0 * SIGMA})
    _feed(wide, rows)
    e = wide.summary()["bearing_noise"]
    assert e["sigma"] + 3.0 * e["sigma_sd"] < 2.0 * SIGMA


def test_the_words_and_the_cell():
    inside = {
        "sigma": 0.0021,
        "sigma_sd": 0.0002,
        "sigma_upper_95": 0.0024,
        "prior_scale": 0.8,
        "prior_scale_sd": 0.1,
        "detections": 1200,
        "configured_sigma": 0.002,
    }
    floor = dict(inside, sigma=0.0, sigma_sd=None, sigma_upper_95=0.0012, prior_scale_sd=None)
    assert bearing_noise_text(inside).startswith("σ 0.0021 ± 0.0002 rad (below 0.0024 at 95 %; configured 0.002)")
    assert "scaled by 0.80 ± 0.10, over 1200 fused detections" in bearing_noise_text(inside)
    assert bearing_noise_text(floor).startswith("σ at the search's floor rad (below 0.0012")
    assert _bearing_noise_cell(inside) == "0.0021 ± 0.0002"
    assert _bearing_noise_cell(floor) == "< 0.0012"
    assert _bearing_noise_cell(dict(inside, sigma=0.0004, sigma_sd=0.0024, sigma_upper_95=0.0016)) == "< 0.0016"
    assert _bearing_noise_cell(None) == "–"
