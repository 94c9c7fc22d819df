"""The checks of `anglestate verify` that are not one spec's, and the table of all of them.

``run_all`` draws every row from one seeded generator (DEFAULT_SEED, or ``--seed``):

* every spec's own rows (verify/spec_checks.py): each output against its independent
  reference, each declared derivative against central differences, on its domain;
* what spans specs or the runtime: the covariance and bias against J and the Hessian, the
  runtime's round trip and its exact answer in line with two landmarks, the omniwheel's
  covariance, kinematics, quadrature and half steps, their inputs from the specs' domains
  (derive/domains.py) where they have one;
* Monte Carlo of the covariance and bias;
* the printing checks against the converted sympy models (sympy_casadi.py).

False alarms: the finite-difference, identity and reference rows have tolerances from
error bounds (truncation and rounding at the inputs' conditioning, the robot kept ≥ 15 %
of the radius from the circle through the landmarks), one to two orders of magnitude
above the worst errors measured over many seeds, so a correct model does not fail them
on any seed we have seen; they are not probabilistic. The two Monte Carlo rows are: their
tolerances come from the sampling distribution at a false-alarm probability of
FALSE_ALARM = 1e-6 each (monte_carlo_tolerances).
"""

import math

import numpy as np

from ..derive import domains
from ..derive.domains import distance_to_singular_circle, random_configurations
from ..generated.py import omniwheel as generated_omniwheel
from ..generated.py import triangulation as generated
from ..runtime import se2
from ..runtime.triangulation import bearings_from_pose, pose_bias, pose_covariance, triangulate, wrap_angle
from .rows import CheckRow, skipped

PIERLOT_LANDMARKS = np.array([[0.0, 1.0], [-0.866, -0.5], [0.866, -0.5]])


def pose_error(estimate, truth):
    """estimate − truth with the heading difference wrapped to (−π, π]."""
    error = np.asarray(estimate, dtype=float) - truth
    error[..., 2] = wrap_angle(error[..., 2])
    return error


def check_moments_algebra(rng, samples):
    """pose_covariance = J diag(σ²) Jᵀ and pose_bias = ½ Σk H[:, k] σk² from the other
    kernels, on the domain of pose_covariance and pose_bias (domains.triangulation_with_noise)."""
    inputs = domains.triangulation_with_noise(rng, samples)
    bearings, landmarks, sigma = inputs["bearings"], inputs["landmarks"], inputs["sigma"]
    _, jacobian, _ = generated.triangulate_with_jacobian(bearings, landmarks)
    hessian, _ = generated.pose_hessian_diagonal(bearings, landmarks)
    covariance, _ = generated.pose_covariance(bearings, landmarks, sigma)
    bias, _ = generated.pose_bias(bearings, landmarks, sigma)
    expected_cov = np.einsum("nik,nk,njk->nij", jacobian, sigma**2, jacobian)
    expected_bias = 0.5 * np.einsum("nik,nk->ni", hessian, sigma**2)
    worst = max(
        float(np.max(np.abs(covariance - expected_cov) / np.abs(expected_cov).max(axis=(1, 2))[:, None, None])),
        float(np.max(np.abs(bias - expected_bias) / np.abs(expected_bias).max(axis=1)[:, None])),
    )
    return CheckRow("covariance and bias vs J and Hessian", samples, worst, 1e-10)


def check_round_trip(rng, samples):
    """pose → bearings → triangulate → pose, heading difference wrapped (m, rad)."""
    landmarks, poses = random_configurations(rng, samples)
    # unwrapped bearings too: add random multiples of 2π
    bearings = bearings_from_pose(poses, landmarks) + 2 * np.pi * rng.integers(-3, 4, (samples, 3))
    estimate = triangulate(bearings, landmarks)
    worst = float(np.max(np.abs(pose_error(estimate, poses))))
    return CheckRow("round trip pose -> bearings -> pose", samples, worst, 1e-9)


def collinear_configurations(rng, samples, offset=0.0):
    """Robots on the line through two landmarks (between them or beyond), optionally moved
    ``offset`` metres off it along the normal: bearing differences of exactly 0 or π."""
    landmarks, _ = random_configurations(rng, samples)
    i = rng.integers(0, 3, samples)
    j = (i + rng.integers(1, 3, samples)) % 3
    rows = np.arange(samples)
    a, b = landmarks[rows, i], landmarks[rows, j]
    t = rng.choice([-0.7, -0.3, 0.25, 0.5, 0.8, 1.3, 1.9], samples)
    direction = (b - a) / np.linalg.norm(b - a, axis=-1, keepdims=True)
    normal = np.column_stack([-direction[:, 1], direction[:, 0]])
    position = a + t[:, None] * (b - a) + offset * normal
    poses = np.column_stack([position, rng.uniform(-np.pi, np.pi, samples)])
    ok = distance_to_singular_circle(position, landmarks) >= 0.05
    return landmarks[ok], poses[ok]


COLLINEAR_TOLERANCE = 1e-11
"""m / rad. In line with two landmarks the default form is exact to rounding (measured
≤ 1e-13: the bearings' rounding times |J|, with the robot ≥ 5 % of the radius from the
circle); the published ToTal with its cot clamped to ±1e8 errs by ~1e-7 … 1e-6 there
(8.3e-7 measured), the pseudo-singular regression this row exists to catch."""


def check_collinear(rng, samples, triangulator=None):
    """Robots in line with two landmarks, and 1e-6 m from such a line: exact (m, rad).

    ``triangulator(bearings, landmarks) -> poses`` defaults to the runtime's triangulate;
    tests pass the clamped published ToTal to show the row fails it."""
    triangulator = triangulator or triangulate
    rows = []
    for offset, label in ((0.0, "in line with two landmarks"), (1e-6, "1e-6 m from that line")):
        landmarks, poses = collinear_configurations(rng, samples, offset)
        with np.errstate(all="ignore"):
            estimate = triangulator(bearings_from_pose(poses, landmarks), landmarks)
        error = np.abs(pose_error(estimate, poses))
        worst = float(error.max()) if np.isfinite(error).all() else float("inf")
        rows.append(CheckRow(f"robot {label} vs its true pose", len(poses), worst, COLLINEAR_TOLERANCE))
    return rows


FALSE_ALARM = 1e-6
"""The false-alarm probability of each Monte Carlo row (over random seeds): the chance
that a correct model fails it by sampling error alone."""


def chi2_6_survival(x):
    """P(χ²₆ > x) = e^(−x/2)·(1 + x/2 + x²/8), the closed form for 6 degrees of freedom."""
    return float(np.exp(-x / 2) * (1 + x / 2 + x * x / 8))


def normal_two_sided(z):
    """P(|N(0, 1)| > z)."""
    return math.erfc(z / math.sqrt(2))


def _quantile(survival, probability, high):
    """x with survival(x) = probability, by bisection on [0, high] (survival decreasing)."""
    low = 0.0
    for _ in range(200):
        middle = (low + high) / 2
        low, high = (middle, high) if survival(middle) > probability else (low, middle)
    return (low + high) / 2


def monte_carlo_tolerances(configurations, draws, false_alarm=FALSE_ALARM):
    """(covariance tolerance on max |λ − 1|, bias tolerance on max |z|), each failing a
    correct model over ``configurations`` with probability at most ``false_alarm``.

    Covariance: W = C^(-1/2) Ĉ C^(-1/2) of N Gaussian draws has diagonal entries of
    variance 2/N and off-diagonal ones of 1/N, so (N/2)·‖W − I‖²_F ≈ χ²₆, and every
    eigenvalue obeys |λ − 1| ≤ ‖W − I‖_F: |λ − 1| ≤ √(2q/N) with q the χ²₆ quantile at
    1 − α/configurations holds with probability ≥ 1 − α (Bonferroni; the bound is
    conservative). Bias: three z per configuration, two-sided normal quantile at
    α/(3·configurations)."""
    q = _quantile(chi2_6_survival, false_alarm / configurations, 1e3)
    z = _quantile(normal_two_sided, false_alarm / (3 * configurations), 40.0)
    return float(np.sqrt(2 * q / draws)), float(z)


MONTE_CARLO_SIGMA = 1e-3
"""Bearing noise of the Monte Carlo checks (rad). Small enough that the first-order
covariance and second-order bias are exact to well below the sampling error (their
neglected terms are O(σ²) relative: ≲ 1e-4 here, against a resolution of ~1e-3), so the
tolerances are the sampling error alone. The bias z-test does not lose resolution at a
small σ: with antithetic pairs both the bias and its sampling error scale like σ²."""


def monte_carlo_configurations(rng, configurations):
    """Configurations where the first-order model holds: predicted position standard
    deviation at σ = 10 mrad below 2 % of the smallest landmark spacing (0.2 % at 1 mrad)."""
    chosen_landmarks, chosen_poses = [], []
    while sum(len(p) for p in chosen_poses) < configurations:
        landmarks, poses = random_configurations(rng, 4 * configurations, margin=0.3)
        bearings = bearings_from_pose(poses, landmarks)
        cov = pose_covariance(bearings, landmarks, 0.01)
        spacing = np.min(
            [np.linalg.norm(landmarks[:, i] - landmarks[:, (i + 1) % 3], axis=-1) for i in range(3)], axis=0
        )
        keep = np.sqrt(cov[:, 0, 0] + cov[:, 1, 1]) < 0.02 * spacing
        chosen_landmarks.append(landmarks[keep])
        chosen_poses.append(poses[keep])
    return np.concatenate(chosen_landmarks)[:configurations], np.concatenate(chosen_poses)[:configurations]


def check_monte_carlo(rng, configurations, draws, sigma=MONTE_CARLO_SIGMA, false_alarm=FALSE_ALARM):
    """pose_covariance and pose_bias against Monte Carlo of the triangulation.

    Each configuration draws N noise vectors δ ~ N(0, σ²I) and triangulates θ + δ and
    θ − δ. Covariance: the sample covariance of the θ + δ errors, whitened by the
    predicted one; the row is the worst |λ − 1| of its eigenvalues. Bias: the mean of the
    antithetic averages (e(θ + δ) + e(θ − δ))/2, which cancel the first-order term (the
    one that dominates the variance of a plain mean), minus the predicted bias, in
    standard errors of that mean; the row is the worst |z|. Tolerances from
    monte_carlo_tolerances: each row fails a correct model with probability ≤
    ``false_alarm`` (1e-6) over seeds. Power: a 10 % covariance error moves an
    eigenvalue ratio by 0.09 against a tolerance of ≈ 0.009 at N = 10⁶ (0.017 at
    3·10⁵); a 10 % bias error moves z by 0.1·|b|/SE of its largest component: at N = 10⁶
    that is z ≈ 47 in the median configuration drawn here (it resolves a 1.2 % bias
    error), ≥ 5 in the worst of 200 (11 %); the row takes the worst |z| over its
    configurations, so a 10 % error fails it unless every configuration is a worst one.
    The old plain-mean test resolved about 12 % at best (the first-order noise dominated
    its standard error).
    """
    landmarks, poses = monte_carlo_configurations(rng, configurations)
    bearings = bearings_from_pose(poses, landmarks)
    predicted_cov = pose_covariance(bearings, landmarks, sigma)
    predicted_bias = pose_bias(bearings, landmarks, sigma)
    worst_cov, worst_z = 0.0, 0.0
    for n in range(configurations):
        noise = rng.normal(0.0, sigma, (draws, 3))
        plus = pose_error(triangulate(bearings[n] + noise, landmarks[n]), poses[n])
        minus = pose_error(triangulate(bearings[n] - noise, landmarks[n]), poses[n])
        sample_cov = np.cov(plus, rowvar=False)
        values, vectors = np.linalg.eigh(predicted_cov[n])
        whiten = vectors / np.sqrt(values)
        ratio = np.linalg.eigvalsh(whiten.T @ sample_cov @ whiten)
        worst_cov = max(worst_cov, float(np.max(np.abs(ratio - 1.0))))
        pairs = (plus + minus) / 2
        z = (pairs.mean(axis=0) - predicted_bias[n]) / (pairs.std(axis=0, ddof=1) / np.sqrt(draws))
        worst_z = max(worst_z, float(np.max(np.abs(z))))
    cov_tolerance, z_tolerance = monte_carlo_tolerances(configurations, draws, false_alarm)
    samples = configurations * draws
    return [
        CheckRow(
            f"covariance vs Monte Carlo (max |eigen ratio - 1|, false alarm {false_alarm:.0e})",
            samples,
            worst_cov,
            cov_tolerance,
        ),
        CheckRow(
            f"bias vs antithetic Monte Carlo (max |z|, false alarm {false_alarm:.0e})", samples, worst_z, z_tolerance
        ),
    ]


# ---- the omniwheel: what spans its three specs and pose ⊕ Δ ---------------------------


def _per_sample(error, scale):
    """max |error| / scale, the scale one positive number per sample (row)."""
    error = np.abs(error).reshape(len(scale), -1) / np.asarray(scale)[:, None]
    return float(error.max()) if np.isfinite(error).all() else float("inf")


def check_omniwheel_covariance(rng, samples):
    """Σ_Δ = J diag(k·|Δφj| + floor) Jᵀ, recomputed in numpy from the generated J,
    relative to the sample's max |Σ_Δ| (which bounds every |Σij| ≤ √(Σii Σjj)): three
    products per entry, error ≲ 4ε ≈ 4.4e-16 (measured 4.7e-16: the two sides round
    the products in different orders). Tolerance 1e-14. On the domain of
    omniwheel_displacement."""
    inputs = domains.omniwheel_displacement(rng, samples)
    increments, noise = inputs["wheel_increments"], inputs["encoder_noise"]
    _, jacobian, covariance = generated_omniwheel.omniwheel_displacement(increments, inputs["geometry"], noise)
    variances = noise[:, :1] * np.abs(increments) + noise[:, 1:]
    expected = np.einsum("nik,nk,njk->nij", jacobian, variances, jacobian)
    worst = _per_sample(covariance - expected, np.abs(expected).max(axis=(-1, -2)))
    return CheckRow("omniwheel Σ_Δ vs J diag(k|Δφ| + floor) Jᵀ", samples, worst, 1e-14)


def _twist_scale(twist, geometry):
    """max(|u|, |v|, R·|ω|) per sample: the twist in consistent units (m or m/s)."""
    return np.maximum(np.abs(twist[:, :2]).max(-1), geometry[:, 1] * np.abs(twist[:, 2]))


def check_omniwheel_kinematics_inverse(rng, samples):
    """omniwheel_twist ∘ omniwheel_wheel_rates and omniwheel_wheel_rates ∘ omniwheel_twist
    are the identity. In the units (u, v, R·ω) the matrix has rows [−sin αj, cos αj, 1]
    with singular values √1.5, √1.5, √3 (condition number √2), so a round trip loses a few
    ε (≲ 10ε ≈ 1.1e-15 for two 3×3 products; measured 9e-16): error relative to
    max(|u|, |v|, R|ω|) (rates: to max |φ̇|), tolerance 1e-14. On the domains of
    omniwheel_wheel_rates (twists) and omniwheel_twist (rates)."""
    inputs = domains.omniwheel_twist(rng, samples)
    twist, geometry = inputs["twist"], inputs["geometry"]
    (rates,) = generated_omniwheel.omniwheel_wheel_rates(twist, geometry)
    (back,) = generated_omniwheel.omniwheel_twist(rates, geometry)
    units = np.column_stack([np.ones((samples, 2)), geometry[:, 1]])
    worst = _per_sample((back - twist) * units, _twist_scale(twist, geometry))
    inputs = domains.omniwheel_rates(rng, samples)
    rates, geometry = inputs["wheel_rates"], inputs["geometry"]
    (twist,) = generated_omniwheel.omniwheel_twist(rates, geometry)
    (back,) = generated_omniwheel.omniwheel_wheel_rates(twist, geometry)
    worst = max(worst, _per_sample(back - rates, np.abs(rates).max(-1)))
    return CheckRow("omniwheel twist ∘ wheel rates = identity", samples, worst, 1e-14)


GAUSS_LEGENDRE_NODES = 24


def check_omniwheel_integration(rng, samples):
    """Δ against numerical integration of the constant twist, and Δ(Δφ/2) ⊕ Δ(Δφ/2) = Δ(Δφ).

    Moving with the constant body twist (a, b, c) over t ∈ [0, 1], the heading in the
    start frame is c·t, so the displacement is ∫₀¹ R(c·t)·(a, b) dt: computed by 24-point
    Gauss–Legendre quadrature (no sinc involved), with (a, b, c) = r·M⁻¹·Δφ solved in
    numpy (omniwheel_matrix). For an entire integrand with |c| ≤ 2 the quadrature error is
    below (|c|^48/48!)·|(a, b)| ≈ 0; rounding of the 24-term sum ≲ 24ε ≈ 2.7e-15, the
    numpy solve and the generated Δ a few ε more: bound ≈ 5e-15 (measured 1.3e-15). The
    composition of two half steps (the generated pose_compose, runtime.se2.compose, itself
    held to the SE(2) matrix product by its spec) is exact for the SE(2) exponential;
    rounding a few ε (measured 5.1e-16). Errors in the units (Δx, Δy, R·Δψ) relative to
    max(|a|, |b|, R|c|): tolerance 2e-14 for both. On the domain of omniwheel_displacement.
    """
    inputs = domains.omniwheel_displacement(rng, samples)
    increments, geometry, noise = inputs["wheel_increments"], inputs["geometry"], inputs["encoder_noise"]
    delta, _, _ = generated_omniwheel.omniwheel_displacement(increments, geometry, noise)
    twist = np.linalg.solve(domains.omniwheel_matrix(geometry), (geometry[:, :1] * increments)[..., None])[..., 0]
    nodes, weights = np.polynomial.legendre.leggauss(GAUSS_LEGENDRE_NODES)
    t, w = (nodes + 1) / 2, weights / 2
    heading = twist[:, 2:] * t
    a, b = twist[:, :1], twist[:, 1:2]
    integrated = np.column_stack(
        [
            ((a * np.cos(heading) - b * np.sin(heading)) * w).sum(-1),
            ((a * np.sin(heading) + b * np.cos(heading)) * w).sum(-1),
            twist[:, 2],
        ]
    )
    units = np.column_stack([np.ones((samples, 2)), geometry[:, 1]])
    scale = _twist_scale(twist, geometry)
    worst_quadrature = _per_sample((delta - integrated) * units, scale)

    half, _, _ = generated_omniwheel.omniwheel_displacement(increments / 2, geometry, noise)
    composed = se2.compose(half, half)  # half read as a pose
    worst_composition = _per_sample(pose_error(composed, delta) * units, scale)
    return [
        CheckRow("omniwheel Δ vs Gauss-Legendre integral of the twist", samples, worst_quadrature, 2e-14),
        CheckRow("omniwheel Δ(Δφ/2) ⊕ Δ(Δφ/2) = Δ(Δφ)", samples, worst_composition, 2e-14),
    ]


DEFAULT_SEED = 1
"""`anglestate verify` is seeded by default: the same table on every run (``--seed`` varies it)."""


def run_all(samples=2000, seed=DEFAULT_SEED, monte_carlo=1_000_000, configurations=8):
    """Every check, on random inputs drawn from ``seed`` (module doc), each row naming its
    reference. A group that cannot run (sympy or casadi missing) gives a row with passed
    None, which `anglestate verify` reports in its exit code."""
    rng = np.random.default_rng(seed)
    spec_seed, printing_seed = (int(s) for s in rng.integers(2**31, size=2))
    try:
        from . import spec_checks
    except ImportError as error:
        rows = [skipped("every spec against its reference and its declared derivatives", error)]
    else:
        rows = spec_checks.rows(np.random.default_rng(spec_seed), samples)
    rows += [check_moments_algebra(rng, samples), check_round_trip(rng, samples)]
    rows += check_collinear(rng, samples)
    rows += [check_omniwheel_covariance(rng, samples), check_omniwheel_kinematics_inverse(rng, samples)]
    rows += check_omniwheel_integration(rng, samples)
    rows += check_monte_carlo(rng, configurations, monte_carlo)
    try:
        from . import sympy_casadi
    except ImportError as error:
        rows.append(skipped("printing checks vs the converted sympy models", error))
    else:
        rows += sympy_casadi.autodiff_checks(samples, printing_seed)
        rows += sympy_casadi.process_model_autodiff_checks(samples, printing_seed + 1)
    return rows
