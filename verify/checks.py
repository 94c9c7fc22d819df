"""Numerical checks of the generated derivations, shared by `anglestate verify` and the tests.

Each check draws random configurations (random landmark layouts, not only the benchmark
triangle) from the caller's generator, evaluates the generated code and returns a
CheckRow with the worst error seen, the tolerance it must stay under, and in its name the
reference it is compared with. `anglestate verify` seeds the generator (DEFAULT_SEED, or
``--seed``) and prints the seed.

False alarms: the finite-difference, identity and casadi-model rows have tolerances from
error bounds (truncation and rounding at the inputs' conditioning, the robot kept ≥ 15 %
of the radius from the circle through the landmarks), one to two orders of magnitude
above the worst errors measured over many seeds, so a correct model does not fail them
on any seed we have seen; they are not probabilistic. The two Monte Carlo rows are: their
tolerances come from the sampling distribution at a false-alarm probability of
FALSE_ALARM = 1e-6 each (monte_carlo_tolerances).
"""

import dataclasses
import math

import numpy as np

from ..generated.py import angular_state as generated_angular_state
from ..generated.py import omniwheel as generated_omniwheel
from ..generated.py import pose_ekf as generated_pose_ekf
from ..generated.py import triangulation as generated
from ..runtime.triangulation import (
    bearings_from_pose,
    pose_bias,
    pose_covariance,
    triangulate,
    wrap_angle,
)

PIERLOT_LANDMARKS = np.array([[0.0, 1.0], [-0.866, -0.5], [0.866, -0.5]])


@dataclasses.dataclass
class CheckRow:
    name: str
    samples: int
    worst: float
    tolerance: float
    passed: bool | None = None  # None: skipped
    note: str = ""

    def __post_init__(self):
        if self.passed is None and not self.note:
            self.passed = bool(np.isfinite(self.worst) and self.worst <= self.tolerance)


def _circumcircle(landmarks):
    """Centre (..., 2) and radius (...) of the circle through three landmarks (..., 3, 2)."""
    a, b, c = landmarks[..., 0, :], landmarks[..., 1, :], landmarks[..., 2, :]
    d = 2 * (
        a[..., 0] * (b[..., 1] - c[..., 1]) + b[..., 0] * (c[..., 1] - a[..., 1]) + c[..., 0] * (a[..., 1] - b[..., 1])
    )
    sa, sb, sc = (a * a).sum(-1), (b * b).sum(-1), (c * c).sum(-1)
    ux = (sa * (b[..., 1] - c[..., 1]) + sb * (c[..., 1] - a[..., 1]) + sc * (a[..., 1] - b[..., 1])) / d
    uy = (sa * (c[..., 0] - b[..., 0]) + sb * (a[..., 0] - c[..., 0]) + sc * (b[..., 0] - a[..., 0])) / d
    centre = np.stack([ux, uy], axis=-1)
    return centre, np.linalg.norm(a - centre, axis=-1)


def distance_to_singular_circle(position, landmarks):
    """|distance to the landmarks' circumcircle| / its radius (0 on the true singularity)."""
    centre, radius = _circumcircle(landmarks)
    return np.abs(np.linalg.norm(position - centre, axis=-1) - radius) / radius


def random_configurations(rng, n, *, margin=0.15, min_bearing_sine=0.0, scale=5.0):
    """n well-conditioned (landmarks (n, 3, 2), poses (n, 3)) drawn by rejection.

    Landmarks uniform in [−scale, scale]², triangle angles ≥ 20°, sides ≥ scale/5; the
    robot within 1.5 × the landmarks' extent, ≥ scale/10 from every landmark, and at least
    ``margin`` × radius away from their circumcircle. ``min_bearing_sine`` > 0 also keeps
    |sin| of every bearing difference above it (away from ToTal's pseudo-singularities).
    """
    landmarks_out, poses_out = [], []
    count = 0
    while count < n:
        m = 4 * (n - count) + 16
        lm = rng.uniform(-scale, scale, (m, 3, 2))
        sides = np.stack([np.linalg.norm(lm[:, i] - lm[:, (i + 1) % 3], axis=-1) for i in range(3)], -1)
        ok = sides.min(-1) >= scale / 5
        for i in range(3):
            u = lm[:, (i + 1) % 3] - lm[:, i]
            v = lm[:, (i + 2) % 3] - lm[:, i]
            cos_angle = (u * v).sum(-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
            ok &= cos_angle <= np.cos(np.radians(20))
        low, high = lm.min(axis=1), lm.max(axis=1)
        mid, half = (low + high) / 2, (high - low) / 2
        position = mid + 1.5 * half * rng.uniform(-1, 1, (m, 2))
        heading = rng.uniform(-np.pi, np.pi, m)
        ok &= (np.linalg.norm(lm - position[:, None, :], axis=-1) >= scale / 10).all(-1)
        ok &= distance_to_singular_circle(position, lm) >= margin
        pose = np.column_stack([position, heading])
        if min_bearing_sine > 0:
            b = bearings_from_pose(pose, lm)
            diffs = b[:, [1, 2, 0]] - b
            ok &= (np.abs(np.sin(diffs)) >= min_bearing_sine).all(-1)
        landmarks_out.append(lm[ok])
        poses_out.append(pose[ok])
        count += int(ok.sum())
    return np.concatenate(landmarks_out)[:n], np.concatenate(poses_out)[:n]


def pose_error(estimate, truth):
    """estimate − truth with the heading difference wrapped to (−π, π]."""
    error = np.asarray(estimate, dtype=float) - truth
    error[..., 2] = wrap_angle(error[..., 2])
    return error


def _flat(landmarks):
    return landmarks.reshape(landmarks.shape[:-2] + (6,))


def _relative(error, reference):
    """max |error| / max(1, |reference|), entry by entry (absolute below 1)."""
    return float(np.max(np.abs(error) / np.maximum(1.0, np.abs(reference)), initial=0.0))


def _unit(k):
    e = np.zeros(3)
    e[k] = 1.0
    return e


def _central_difference(function, bearings, k, step):
    """Fourth-order central difference of function(bearings) along bearing k:
    (8(f(h) − f(−h)) − (f(2h) − f(−2h)))/12h, error O(h⁴·f⁽⁵⁾ + ε·|f|/h).
    ``function`` must be smooth in the bearings (no wrap inside the stencil)."""
    f = {m: function(bearings + m * step * _unit(k)) for m in (-2, -1, 1, 2)}
    return (8 * (f[1] - f[-1]) - (f[2] - f[-2])) / (12 * step)


def check_jacobian_fd(rng, samples, step=1e-4):
    """J against fourth-order central differences of the generated pose."""
    landmarks, poses = random_configurations(rng, samples)
    bearings = bearings_from_pose(poses, landmarks)
    _, jacobian, _ = generated.triangulate_with_jacobian(bearings, _flat(landmarks))

    def pose_near_truth(b):  # heading unwrapped around the true one, so differences are smooth
        return poses + pose_error(generated.triangulate(b, _flat(landmarks))[0], poses)

    worst = 0.0
    for k in range(3):
        fd = _central_difference(pose_near_truth, bearings, k, step)
        worst = max(worst, _relative(fd - jacobian[..., k], jacobian[..., k]))
    return CheckRow("jacobian vs central FD of the pose", samples, worst, 1e-8)


def check_hessian_fd(rng, samples, step=1e-4):
    """∂²pose/∂θk² against fourth-order central differences of the generated J's column k."""
    landmarks, poses = random_configurations(rng, samples)
    bearings = bearings_from_pose(poses, landmarks)
    hessian, _ = generated.pose_hessian_diagonal(bearings, _flat(landmarks))
    worst = 0.0
    for k in range(3):

        def column(b, k=k):
            return generated.triangulate_with_jacobian(b, _flat(landmarks))[1][..., k]

        fd = _central_difference(column, bearings, k, step)
        worst = max(worst, _relative(fd - hessian[..., k], hessian[..., k]))
    return CheckRow("hessian diagonal vs central FD of J", samples, worst, 1e-7)


def check_moments_algebra(rng, samples):
    """pose_covariance = J diag(σ²) Jᵀ and pose_bias = ½ Σk H[:, k] σk² from the other kernels."""
    landmarks, poses = random_configurations(rng, samples)
    bearings = bearings_from_pose(poses, landmarks)
    sigma = rng.uniform(1e-4, 2e-2, (samples, 3))
    _, jacobian, _ = generated.triangulate_with_jacobian(bearings, _flat(landmarks))
    hessian, _ = generated.pose_hessian_diagonal(bearings, _flat(landmarks))
    covariance, _ = generated.pose_covariance(bearings, _flat(landmarks), sigma)
    bias, _ = generated.pose_bias(bearings, _flat(landmarks), sigma)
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


def font_llagunes_regular(poses, landmarks, min_offset):
    """Away from Eq. A.7's own singularity: the robot's x' (along L2 -> L3) is not ~0."""
    u = landmarks[:, 2] - landmarks[:, 1]
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    return np.abs(((poses[:, :2] - landmarks[:, 1]) * u).sum(-1)) >= min_offset


def check_forms_agree(rng, samples):
    """ToTal (clamped cot) and Eq. A.7 against the homogeneous default, away from their
    pseudo-singularities (|sin| of bearing differences ≥ 0.05, |xR'| ≥ 0.25 m)."""
    landmarks, poses = random_configurations(rng, 2 * samples, min_bearing_sine=0.05)
    keep = font_llagunes_regular(poses, landmarks, 0.25)
    landmarks, poses = landmarks[keep][:samples], poses[keep][:samples]
    bearings = bearings_from_pose(poses, landmarks)
    default, _ = generated.triangulate(bearings, _flat(landmarks))
    total, _ = generated.triangulate_total(bearings, _flat(landmarks))
    (font_llagunes,) = generated.triangulate_font_llagunes(bearings, _flat(landmarks))
    return [
        CheckRow("ToTal form vs homogeneous", len(poses), float(np.max(np.abs(pose_error(total, default)))), 1e-8),
        CheckRow(
            "Eq. A.7 form vs homogeneous", len(poses), float(np.max(np.abs(pose_error(font_llagunes, default)))), 1e-8
        ),
    ]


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


# --------------------------------------------------------------------------------------
# Process models: angular-state prediction, pose-EKF motion and bearing, omniwheel odometry
# --------------------------------------------------------------------------------------

ODOMETRY_SIGMA = 0.05
"""Standard deviation of the random displacements Δx, Δy (m) and Δψ (rad)."""


def _random_displacements(rng, samples):
    return rng.normal(0.0, ODOMETRY_SIGMA, (samples, 3))


def compose(pose, delta):
    """pose ⊕ Δ in numpy, written here (not the generated pose_compose): the position moves
    by R(ψ)·(Δx, Δy), the heading by Δψ (unwrapped)."""
    pose, delta = np.asarray(pose, dtype=float), np.asarray(delta, dtype=float)
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    return np.stack(
        [
            pose[..., 0] + c * delta[..., 0] - s * delta[..., 1],
            pose[..., 1] + s * delta[..., 0] + c * delta[..., 1],
            pose[..., 2] + delta[..., 2],
        ],
        axis=-1,
    )


def _unwrapped_near(nominal, angles):
    """angles shifted by multiples of 2π to lie within π of nominal: a smooth function of
    the input wherever the wrapped one is continuous (never differentiate the wrap)."""
    return nominal + wrap_angle(angles - nominal)


def check_angular_state_predict(rng, samples, bearing_step=5e-5, delta_step=3e-4):
    """Angular-state prediction: geometry, and F, G against fourth-order central differences.

    Geometry: θ' must equal the bearings seen from pose ⊕ Δ (``compose``, numpy written
    here, and bearings_from_pose), compared through the wrapped difference (rad). Both sides are
    ≲ 30 flops of well-conditioned atan2 plus the triangulated distance; the position
    error of the triangulation (≲ 1e-13 m at a 15 % margin from the circle) enters
    multiplied by ∂θ'/∂d = O(|Δ|/d²) ≲ 1: tolerance 1e-12 (measured ~3e-15).

    FD error model, ∂θ'/∂θk and ∂θ'/∂Δk by (8(f(h) − f(−h)) − (f(2h) − f(−2h)))/12h of
    the generated θ' unwrapped around its nominal value: truncation h⁴·|f⁽⁵⁾|/30 plus
    rounding ≈ 1.5·δf/h with δf ≈ 1e-15 rad the evaluation noise of θ' (measured from the
    h → 0 growth of the error).
    * F: f⁽⁵⁾ comes from the triangulation's fifth derivatives (large near the singular
      circle: the worst measured truncation ≈ 7e-10 at h = 1e-4, from configurations at
      15–18 % of the radius, i.e. |f⁽⁵⁾| up to ~2e8). At h = 5e-5 truncation ≲ 5e-11,
      rounding ≈ 3e-11; measured worst ≈ 6e-11 over 20 000 configurations. Tolerance 1e-9.
    * G: θ' depends on Δ only through atan2 of the landmark at d' ≥ 0.5 m − |Δ| from the
      new position (≥ 0.2 m unless |Δ| > 0.3 m, probability e⁻¹⁸ per sample), and the
      n-th derivative of atan2 along x or y is at most (n − 1)!/d'ⁿ, so |f⁽⁵⁾| ≤ 24/0.2⁵
      ≈ 7.5e4 and at h = 3e-4 truncation ≤ 2e-11 in that worst case (≈ 2e-13 at a
      typical d' ≈ 0.5 m); rounding ≈ 1.8e-12 (|f| ≈ π before unwrapping). Measured
      ≈ 2e-12. Tolerance 1e-10.
    Errors are relative per entry, absolute below 1 (|F| ≲ 10, |G| ≲ 2 here).
    """
    landmarks, poses = random_configurations(rng, samples)
    bearings = bearings_from_pose(poses, landmarks)
    flat, delta = _flat(landmarks), _random_displacements(rng, samples)
    predicted, state_jacobian, noise_jacobian, _ = generated_angular_state.angular_state_predict(bearings, flat, delta)

    moved = compose(poses, delta)
    geometric = bearings_from_pose(moved, landmarks)
    geometry_worst = float(np.abs(wrap_angle(predicted - geometric)).max())

    def predict_near(b, d):
        return _unwrapped_near(predicted, generated_angular_state.angular_state_predict(b, flat, d)[0])

    worst_f = worst_g = 0.0
    for k in range(3):
        fd = _central_difference(lambda b: predict_near(b, delta), bearings, k, bearing_step)
        worst_f = max(worst_f, _relative(fd - state_jacobian[..., k], state_jacobian[..., k]))
        fd = _central_difference(lambda d: predict_near(bearings, d), delta, k, delta_step)
        worst_g = max(worst_g, _relative(fd - noise_jacobian[..., k], noise_jacobian[..., k]))
    return [
        CheckRow("angular-state θ' vs bearings from pose ⊕ Δ", samples, geometry_worst, 1e-12),
        CheckRow("angular-state F vs central FD of θ'", samples, worst_f, 1e-9),
        CheckRow("angular-state G vs central FD of θ'", samples, worst_g, 1e-10),
    ]


def check_pose_ekf_fd(rng, samples, step=1e-3, bearing_step=5e-4):
    """pose ⊕ Δ state and noise Jacobians and the bearing Jacobian row vs central FD.

    FD error model as in check_angular_state_predict (ε = 1.1e-16 the unit roundoff):
    * pose ⊕ Δ is linear in (x, y, Δx, Δy) and trigonometric in ψ with |Δ| ≲ 0.2 m, so
      |f⁽⁵⁾| ≲ |Δ| and at h = 1e-3 truncation ≲ 1e-14; rounding ≈ 1.5·ε·|pose|/h with
      |pose| ≲ 8 m (positions within 1.5 × the landmark extent) gives ≈ 1.3e-12
      (measured 7.4e-13).
    * The bearing atan2(yl − y, xl − x) − ψ of a landmark d ≥ 0.5 m away: the n-th
      derivative of atan2 along x or y is at most (n − 1)!/dⁿ, so |f⁽⁵⁾| ≤ 4!/d⁵ ≤ 768 and
      at h = 5e-4 truncation ≤ 1.6e-12; rounding ≈ 1.5·ε·π/h ≈ 1e-12 (measured ≈ 2e-12).
    Tolerance 1e-10 (relative, absolute below 1) for all three.
    """
    landmarks, poses = random_configurations(rng, samples)
    delta = _random_displacements(rng, samples)
    composed, state_jacobian, noise_jacobian = generated_pose_ekf.pose_compose(poses, delta)

    def compose_near(p, d):
        value = generated_pose_ekf.pose_compose(p, d)[0].copy()
        value[..., 2] = _unwrapped_near(composed[..., 2], value[..., 2])
        return value

    landmark = landmarks[:, 0]
    bearing, bearing_jacobian = generated_pose_ekf.bearing_to_landmark(poses, landmark)

    def bearing_near(p):
        return _unwrapped_near(bearing, generated_pose_ekf.bearing_to_landmark(p, landmark)[0])

    worst_state = worst_noise = worst_bearing = 0.0
    for k in range(3):
        fd = _central_difference(lambda p: compose_near(p, delta), poses, k, step)
        worst_state = max(worst_state, _relative(fd - state_jacobian[..., k], state_jacobian[..., k]))
        fd = _central_difference(lambda d: compose_near(poses, d), delta, k, step)
        worst_noise = max(worst_noise, _relative(fd - noise_jacobian[..., k], noise_jacobian[..., k]))
        fd = _central_difference(bearing_near, poses, k, bearing_step)
        worst_bearing = max(worst_bearing, _relative(fd - bearing_jacobian[..., 0, k], bearing_jacobian[..., 0, k]))
    return [
        CheckRow("pose ⊕ Δ state Jacobian vs central FD", samples, worst_state, 1e-10),
        CheckRow("pose ⊕ Δ noise Jacobian vs central FD", samples, worst_noise, 1e-10),
        CheckRow("bearing Jacobian row vs central FD", samples, worst_bearing, 1e-10),
    ]


OMNIWHEEL_ROTATION_CLASSES = (
    "exactly 0",
    "tiny (1e-10..1e-8)",
    "0.02..0.5 (both sides of 0.1)",
    "at ±0.1 and ±0.2 (±1e-6 relative)",
    "up to ±2",
)
"""The rotation Δψ = c of the omniwheel inputs, cycling through the rows. The sinc helpers
switch to a series below |x| < 0.1 and Δ uses sinc(c) and sinc(c/2): these classes put c
and c/2 on both sides of the switch, at it, at 0 and next to 0."""


def omniwheel_matrix(geometry):
    """M (..., 3, 3) with r·φ̇ = M·(u, v, ω): rows [−sin αj, cos αj, R], αj = γ + 2π(j−1)/3
    (mathematics.md, the counter-clockwise convention), built in numpy from the geometry."""
    alpha = geometry[..., 2, None] + 2 * np.pi * np.arange(3) / 3
    return np.stack([-np.sin(alpha), np.cos(alpha), np.broadcast_to(geometry[..., 1, None], alpha.shape)], -1)


def omniwheel_inputs(rng, samples, max_translation=0.2):
    """Wheel increments (n, 3) rad and geometry (n, 3) = (r, R, γ) for the omniwheel checks.

    r ~ U[0.02, 0.1] m, R ~ U[0.1, 0.4] m, γ ~ U[−π, π]; the body increment (a, b, c) has
    a, b ~ U[±max_translation] m and c from OMNIWHEEL_ROTATION_CLASSES (row i in class
    i mod 5, random sign); increments = M·(a, b, c)/r (numpy, see omniwheel_matrix). The
    exact-zero rows are (w, 0, −w) and its cyclic shifts, w ~ U[−5, 5] rad: every product
    r/(3R)·Δφj is then exactly the negative of another, so the generated Δψ is exactly 0.
    """
    geometry = np.column_stack(
        [rng.uniform(0.02, 0.1, samples), rng.uniform(0.1, 0.4, samples), rng.uniform(-np.pi, np.pi, samples)]
    )
    kind = np.arange(samples) % len(OMNIWHEEL_ROTATION_CLASSES)
    sign = rng.choice([-1.0, 1.0], samples)
    rotation = (
        np.select(
            [kind == 1, kind == 2, kind == 3, kind == 4],
            [
                10.0 ** rng.uniform(-10, -8, samples),
                rng.uniform(0.02, 0.5, samples),
                rng.choice([0.1, 0.2], samples) * (1 + rng.uniform(-1e-6, 1e-6, samples)),
                rng.uniform(0.0, 2.0, samples),
            ],
            0.0,
        )
        * sign
    )
    translation = rng.uniform(-max_translation, max_translation, (samples, 2))
    twist = np.column_stack([translation, rotation])
    increments = np.einsum("nij,nj->ni", omniwheel_matrix(geometry), twist) / geometry[:, :1]
    zero = kind == 0
    w = rng.uniform(-5.0, 5.0, samples)
    patterns = np.array([[1.0, 0.0, -1.0], [-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]])
    increments[zero] = w[zero, None] * patterns[rng.integers(0, 3, samples)][zero]
    return increments, geometry


def _omniwheel_noise(rng, samples):
    """Encoder model k ~ U[1e-5, 1e-3] rad, floor ~ U[1e-8, 1e-6] rad²."""
    return np.column_stack([rng.uniform(1e-5, 1e-3, samples), rng.uniform(1e-8, 1e-6, samples)])


def _per_sample(error, scale):
    """max |error| / scale, the scale one positive number per sample (row)."""
    error = np.abs(error).reshape(len(scale), -1) / np.asarray(scale)[:, None]
    return float(error.max()) if np.isfinite(error).all() else float("inf")


def check_omniwheel_jacobian_fd(rng, samples, step=3e-3):
    """∂Δ/∂Δφ against fourth-order central differences of the generated Δ, on every rotation
    class (OMNIWHEEL_ROTATION_CLASSES), errors relative to the sample's max |J|.

    FD error model: Δ = (a·sinc c − b·(c/2)·sinc²(c/2), a·(c/2)·sinc²(c/2) + b·sinc c, c)
    with (a, b, c) = r·M⁻¹·Δφ, |∂(a, b)/∂Δφ| ≤ 2r/3 and ∂c/∂Δφ = κ = r/(3R) ≤ 1/3. As
    |sinc⁽ⁿ⁾| ≤ 1/(n+1), |Δ⁽⁵⁾| ≲ 2r·κ⁴ + |(a, b)|·κ⁵ ≲ 5e-3 (r ≤ 0.1 m, |(a, b)| ≲ 0.6 m):
    truncation h⁴·|Δ⁽⁵⁾|/30 ≲ 1.3e-14 m at h = 3e-3 rad. Rounding ≈ 1.5·δΔ/h with
    δΔ ≈ 3ε|Δ| ≲ 2e-16 m: ≲ 1e-13 m. The scale max |J| is ≥ 0.013 (2r/3 with r ≥ 0.02 m, or
    κ ≥ 1/60), so the relative error is ≲ 8e-12 in the worst case (measured ≈ 4e-12, in
    the |c| ≤ 2 class; ≈ 1e-12 in the others). Tolerance 1e-10. The series branch of
    sinc' (|x| < 0.1) and the quotient are both exercised; the FD of Δ itself uses only
    sinc, which has no branch.
    """
    increments, geometry = omniwheel_inputs(rng, samples)
    noise = _omniwheel_noise(rng, samples)
    _, jacobian, _ = generated_omniwheel.omniwheel_displacement(increments, geometry, noise)

    def displacement(d):
        return generated_omniwheel.omniwheel_displacement(d, geometry, noise)[0]

    scale = np.abs(jacobian).max(axis=(-1, -2))
    worst = 0.0
    for k in range(3):
        fd = _central_difference(displacement, increments, k, step)
        worst = max(worst, _per_sample(fd - jacobian[..., k], scale))
    return CheckRow("omniwheel ∂Δ/∂Δφ vs central FD of Δ", samples, worst, 1e-10)


def check_omniwheel_covariance(rng, samples):
    """Σ_Δ = J diag(k·|Δφj| + floor) Jᵀ, recomputed in numpy from the generated J,
    relative to the sample's max |Σ_Δ| (which bounds every |Σij| ≤ √(Σii Σjj)): three
    products per entry, error ≲ 4ε ≈ 4.4e-16 (measured 4.7e-16: the two sides round
    the products in different orders). Tolerance 1e-14."""
    increments, geometry = omniwheel_inputs(rng, samples)
    noise = _omniwheel_noise(rng, samples)
    _, jacobian, covariance = generated_omniwheel.omniwheel_displacement(increments, geometry, noise)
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
    max(|u|, |v|, R|ω|) (rates: to max |φ̇|), tolerance 1e-14."""
    geometry = omniwheel_inputs(rng, samples)[1]
    twist = np.column_stack([rng.uniform(-1, 1, (samples, 2)), rng.uniform(-3, 3, samples)])
    (rates,) = generated_omniwheel.omniwheel_wheel_rates(twist, geometry)
    (back,) = generated_omniwheel.omniwheel_twist(rates, geometry)
    units = np.column_stack([np.ones((samples, 2)), geometry[:, 1]])
    worst = _per_sample((back - twist) * units, _twist_scale(twist, geometry))
    rates = rng.uniform(-20, 20, (samples, 3))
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
    composition of two half steps (generated pose_compose) is exact for the SE(2)
    exponential (``compose``, numpy); rounding a few ε (measured 6.4e-16). Errors in the units (Δx, Δy, R·Δψ)
    relative to max(|a|, |b|, R|c|): tolerance 2e-14 for both.
    """
    increments, geometry = omniwheel_inputs(rng, samples)
    noise = _omniwheel_noise(rng, samples)
    delta, _, _ = generated_omniwheel.omniwheel_displacement(increments, geometry, noise)
    twist = np.linalg.solve(omniwheel_matrix(geometry), (geometry[:, :1] * increments)[..., None])[..., 0]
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
    composed = compose(half, half)  # half read as a pose
    worst_composition = _per_sample(pose_error(composed, delta) * units, scale)
    return [
        CheckRow("omniwheel Δ vs Gauss-Legendre integral of the twist", samples, worst_quadrature, 2e-14),
        CheckRow("omniwheel Δ(Δφ/2) ⊕ Δ(Δφ/2) = Δ(Δφ)", samples, worst_composition, 2e-14),
    ]


DEFAULT_SEED = 1
"""`anglestate verify` is seeded by default: the same table on every run (``--seed`` varies it)."""


def _skipped(name, error):
    note = f"could not run: {error.name} not installed (pip install 'anglestate[derive]')"
    return CheckRow(name, 0, float("nan"), 0.0, None, note)


def run_all(samples=2000, seed=DEFAULT_SEED, monte_carlo=1_000_000, configurations=8):
    """Every derivation check, on random inputs drawn from ``seed``.

    Rows come in four groups, each naming its reference: finite differences of the
    generated code, geometric identities and Monte Carlo (numpy only); the independent
    casadi models of every generated function (casadi_models.py); and the printing checks
    against the converted sympy models (sympy_casadi.py). A group that cannot run
    (casadi missing) gives a row with passed None, which `anglestate verify` reports
    in its exit code."""
    rng = np.random.default_rng(seed)
    rows = [
        check_jacobian_fd(rng, samples),
        check_hessian_fd(rng, samples),
        check_moments_algebra(rng, samples),
        check_round_trip(rng, samples),
    ]
    rows += check_forms_agree(rng, samples)
    rows += check_collinear(rng, samples)
    rows += check_monte_carlo(rng, configurations, monte_carlo)
    rows += check_angular_state_predict(rng, samples)
    rows += check_pose_ekf_fd(rng, samples)
    rows += [
        check_omniwheel_jacobian_fd(rng, samples),
        check_omniwheel_covariance(rng, samples),
        check_omniwheel_kinematics_inverse(rng, samples),
    ]
    rows += check_omniwheel_integration(rng, samples)
    model_seed, printing_seed = (int(s) for s in rng.integers(2**31, size=2))
    try:
        from . import casadi_models
    except ImportError as error:
        rows.append(_skipped("generated functions vs independent casadi models", error))
    else:
        rows += casadi_models.check_rows(np.random.default_rng(model_seed), samples)
    try:
        from . import sympy_casadi
    except ImportError as error:
        rows.append(_skipped("printing checks vs the converted sympy models", error))
    else:
        rows += sympy_casadi.autodiff_checks(samples, printing_seed)
        rows += sympy_casadi.process_model_autodiff_checks(samples, printing_seed + 1)
    # Every derivative a spec declares in the registry, against central differences.
    from ..generated.py import registry
    from . import registry_checks

    kernels = {name: registry.kernel(name) for name in registry.FUNCTIONS}
    registry_rng = np.random.default_rng(int(rng.integers(2**31)))
    rows += registry_checks.derivative_rows(registry.FUNCTIONS, kernels, registry_rng, samples)
    return rows


def format_table(rows):
    """The verify table: check, samples, worst error, tolerance, pass."""
    header = ("check", "samples", "worst", "tolerance", "pass")
    lines = [
        (
            r.name,
            str(r.samples),
            f"{r.worst:.3g}",
            f"{r.tolerance:.3g}",
            r.note if r.passed is None else ("yes" if r.passed else "NO"),
        )
        for r in rows
    ]
    widths = [max(len(x[i]) for x in [header] + lines) for i in range(5)]
    fmt = "  ".join(f"{{:{'<' if i == 0 else '>'}{w}}}" for i, w in enumerate(widths))
    out = [fmt.format(*header), fmt.format(*("-" * w for w in widths))]
    out += [fmt.format(*line) for line in lines]
    return "\n".join(out)
