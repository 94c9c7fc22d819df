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
from anglestate.runtime.localizer.noise import DECADES, MAX_DETECTIONS, MIN_DETECTIONS, BearingNoise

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
    """No bearing noise at all (r = 0): σ at the search's floor (0, no sd), the bound well
    under the configured σ, the scale estimated."""
    draws = _draws(3, 0.0, 0.7)
    e = _estimate(draws)
    assert e["sigma"] == 0.0 and e["sigma_sd"] is None
    assert 0.0 < e["sigma_upper_95"] < 0.1 * math.sqrt(CONFIGURED)
    assert abs(e["prior_scale"] - 0.7) <= 3.0 * e["prior_scale_sd"]
    # k's sd with r held at the floor: its own curvature (another difference step)
    noise, floor = _noise(draws), CONFIGURED * 10.0**-DECADES
    sd = _curvature_sd(lambda k: noise.log_likelihood(floor, k), e["prior_scale"], 1e-2)
    assert e["prior_scale_sd"] == pytest.approx(sd, rel=0.02)


def _noise(draws):
    noise = BearingNoise(GATE, CONFIGURED)
    for nis, s in draws:
        noise.add(nis, s)
    return noise


def _curvature_sd(f, x, step):
    """1/√(−f''(x)) by a central difference of relative step ``step``."""
    h = step * x
    return 1.0 / math.sqrt(-(f(x + h) - 2.0 * f(x) + f(x - h)) / (h * h))


def _gradient(draws, e):
    """∂/∂(log r, log k) of the log-likelihood at the estimate."""
    noise = BearingNoise(GATE, CONFIGURED)
    for nis, s in draws:
        noise.add(nis, s)
    u, w, h = math.log(e["sigma"] ** 2), math.log(e["prior_scale"]), 1e-5

    def f(u, w):
        return noise.log_likelihood(math.exp(u), math.exp(w))

    return (f(u + h, w) - f(u - h, w)) / (2 * h), (f(u, w + h) - f(u, w - h)) / (2 * h)


@pytest.mark.parametrize("seed, r, k", [(0, 4.0 * CONFIGURED, 0.5), (1, CONFIGURED, 1.0), (2, 2.0 * CONFIGURED, 0.8)])
def test_the_estimate_is_the_maximum(seed, r, k):
    """The log-likelihood's gradient at (r̂, k̂) vanishes (its curvature there is ~10³ per
    log unit: a search that stops 10⁻⁵ short leaves a gradient of 10⁻²)."""
    draws = _draws(seed, r, k)
    assert max(map(abs, _gradient(draws, _estimate(draws)))) < 1e-3


def test_the_reported_sd_is_the_spread_over_runs():
    """Over 40 seeds the standard deviation of σ̂ and of k̂ is their mean reported sd within
    25 % (the sampling error of 40 runs' spread is about 11 %)."""
    sigmas, sds, scales, scale_sds = [], [], [], []
    for seed in range(100, 140):
        e = _estimate(_draws(seed, 2.0 * CONFIGURED, 0.6, n=1500))
        sigmas.append(e["sigma"])
        sds.append(e["sigma_sd"])
        scales.append(e["prior_scale"])
        scale_sds.append(e["prior_scale_sd"])
    assert 0.75 < np.std(sigmas, ddof=1) / np.mean(sds) < 1.33
    assert 0.75 < np.std(scales, ddof=1) / np.mean(scale_sds) < 1.33


def test_a_prior_share_of_zero_leaves_the_scale_undetermined():
    """Every fused detection with a = 0 (S = r₀): ν ~ N(0, r) alone and k has no
    information: no sd for k (the search leaves it at a bound), σ̂ with the sd of r alone."""
    rng = np.random.default_rng(6)
    noise = BearingNoise(GATE, CONFIGURED)
    while len(noise) < 1000:
        nu = rng.normal(0.0, math.sqrt(CONFIGURED))
        if nu * nu <= GATE * CONFIGURED:
            noise.add(nu * nu / CONFIGURED, CONFIGURED)
    e = noise.estimate()
    assert e["prior_scale_sd"] is None
    assert abs(e["sigma"] - math.sqrt(CONFIGURED)) <= 3.0 * e["sigma_sd"]
    assert e["sigma_sd"] < 0.05 * math.sqrt(CONFIGURED)


@pytest.mark.parametrize("seed", [7, 8])
def test_innovations_that_do_not_grow_with_the_prior_give_a_scale_at_its_floor(seed):
    """ν ~ N(0, r₀) whatever a (k = 0): k̂ at the search's lower end without an sd, σ̂ within
    3 sd of the truth with the sd of r alone (k held at the bound)."""
    draws = _draws(seed, CONFIGURED, 0.0)
    e = _estimate(draws)
    assert e["prior_scale"] == pytest.approx(10.0**-DECADES, rel=1e-9) and e["prior_scale_sd"] is None
    assert abs(e["sigma"] - math.sqrt(CONFIGURED)) <= 3.0 * e["sigma_sd"]
    noise, r = _noise(draws), e["sigma"] ** 2
    sd_r = _curvature_sd(lambda r: noise.log_likelihood(r, e["prior_scale"]), r, 1e-2)
    assert e["sigma_sd"] == pytest.approx(sd_r / (2.0 * e["sigma"]), rel=0.02)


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


def test_the_log_likelihood_is_the_truncated_normal_sum():
    """Three detections by hand: Σ −½ (log(k a + r) + ν²/(k a + r)) − log erf(√(γ S / 2(k a + r)))."""
    draws = [(0.5, 2e-4), (2.0, 1.5e-4), (0.1, 4e-4)]
    noise = BearingNoise(GATE, CONFIGURED)
    for nis, s in draws:
        noise.add(nis, s)
    r, k = 3e-5, 0.7
    expected = 0.0
    for nis, s in draws:
        total = k * (s - CONFIGURED) + r
        expected += -0.5 * (math.log(total) + nis * s / total) - math.log(math.erf(math.sqrt(0.5 * GATE * s / total)))
    assert noise.log_likelihood(r, k) == pytest.approx(expected, rel=1e-6, abs=1e-6)  # erf to 1.5e-7
    assert noise.log_likelihood(r) == noise.log_likelihood(r, 1.0)  # k = 1 by default
    ungated = BearingNoise(None, CONFIGURED)
    for nis, s in draws:
        ungated.add(nis, s)
    plain = sum(-0.5 * (math.log(k * (s - CONFIGURED) + r) + nis * s / (k * (s - CONFIGURED) + r)) for nis, s in draws)
    assert ungated.log_likelihood(r, k) == pytest.approx(plain, rel=1e-12)


def test_innovations_beyond_the_search_give_its_upper_end_without_an_sd():
    """Bearings 10⁶ times the configured variance: σ̂ at the search's upper end, r₀·10^DECADES,
    and no sd there."""
    e = _estimate(_draws(4, 1e6 * CONFIGURED, 1.0, n=200, gate=math.inf), gate=None)
    end = math.sqrt(CONFIGURED * 10.0**DECADES)
    assert e["sigma"] == pytest.approx(end, rel=1e-9) and e["sigma_upper_95"] == pytest.approx(end, rel=1e-9)
    assert e["sigma_sd"] is None


def test_beyond_max_detections_an_evenly_spaced_subset_decides():
    """MAX_DETECTIONS + 1000 detections give the estimate of the evenly spaced MAX_DETECTIONS
    of them (and count them all)."""
    draws = _draws(5, 2.0 * CONFIGURED, 0.8, n=MAX_DETECTIONS + 1000)
    e = _estimate(draws)
    keep = np.linspace(0, len(draws) - 1, MAX_DETECTIONS).round().astype(int)
    subset = _estimate([draws[i] for i in keep])
    assert e["detections"] == MAX_DETECTIONS + 1000 and subset["detections"] == MAX_DETECTIONS
    assert e["sigma"] == subset["sigma"] and e["prior_scale"] == subset["prior_scale"]
    assert e["sigma"] != _estimate(draws[:MAX_DETECTIONS])["sigma"]


@pytest.mark.parametrize("seed", [1, 4])
def test_innovations_that_cannot_bound_the_noise_give_the_search_end_as_the_bound(seed):
    """Ten detections whose prior share is 10⁶ r₀: r is not determined (σ̂ at or near the
    floor), and no σ within the search is excluded: the bound is its upper end."""
    rng = np.random.default_rng(seed)
    noise, a = BearingNoise(None, CONFIGURED), 1e6 * CONFIGURED
    for _ in range(MIN_DETECTIONS):
        nu = rng.normal(0.0, math.sqrt(a))
        noise.add(nu * nu / (a + CONFIGURED), a + CONFIGURED)
    e = noise.estimate()
    assert e["sigma"] < 1e-3 * e["sigma_upper_95"]
    assert e["sigma_upper_95"] == pytest.approx(math.sqrt(CONFIGURED * 10.0**DECADES), rel=1e-9)


def test_a_bound_just_beyond_the_search_is_its_upper_end():
    """Ten draws of N(0, 1) with no prior share: their 95 % bound B found with r₀ = 1, then
    r₀ set so that the search's upper end is the variance 0.9 B²: the bound is that end."""
    nus = np.random.default_rng(9).normal(0.0, 1.0, MIN_DETECTIONS)

    def estimate(configured):
        noise = BearingNoise(None, configured)
        for nu in nus:
            noise.add(nu * nu / configured, configured)
        return noise.estimate()

    bound = estimate(1.0)["sigma_upper_95"]
    configured = 0.9 * bound**2 / 10.0**DECADES
    assert estimate(configured)["sigma_upper_95"] == pytest.approx(math.sqrt(0.9) * bound, rel=1e-9)
