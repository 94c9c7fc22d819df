"""Numerical checks of the generated derivations, shared by `anglestate verify` and the tests.

Each check draws fresh random configurations (random landmark layouts, not only the
benchmark triangle), evaluates the generated code and returns a CheckRow with the worst
error seen and the tolerance it must stay under.
"""

import dataclasses

import numpy as np

from ..generated.py import triangulation as generated
from .triangulation import (
    bearings_from_pose,
    pose_bias,
    pose_covariance,
    triangulate,
    triangulate_with_jacobian,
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
    d = 2 * (a[..., 0] * (b[..., 1] - c[..., 1]) + b[..., 0] * (c[..., 1] - a[..., 1])
             + c[..., 0] * (a[..., 1] - b[..., 1]))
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
    worst = max(float(np.max(np.abs(covariance - expected_cov) / np.abs(expected_cov).max(axis=(1, 2))[:, None, None])),
                float(np.max(np.abs(bias - expected_bias) / np.abs(expected_bias).max(axis=1)[:, None])))
    return CheckRow("covariance and bias vs J and Hessian", samples, worst, 1e-10)


def check_round_trip(rng, samples):
    """pose → bearings → triangulate → pose, heading difference wrapped (m, rad)."""
    landmarks, poses = random_configurations(rng, samples)
    # unwrapped bearings too: add random multiples of 2π
    bearings = bearings_from_pose(poses, landmarks) + 2 * np.pi * rng.integers(-3, 4, (samples, 3))
    estimate = triangulate(bearings, landmarks)
    worst = float(np.max(np.abs(pose_error(estimate, poses))))
    return CheckRow("round trip pose -> bearings -> pose", samples, worst, 1e-9)


def _font_llagunes_regular(poses, landmarks, min_offset):
    """Away from Eq. A.7's own singularity: the robot's x' (along L2 -> L3) is not ~0."""
    u = landmarks[:, 2] - landmarks[:, 1]
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    return np.abs(((poses[:, :2] - landmarks[:, 1]) * u).sum(-1)) >= min_offset


def check_forms_agree(rng, samples):
    """ToTal (clamped cot) and Eq. A.7 against the homogeneous default, away from their
    pseudo-singularities (|sin| of bearing differences ≥ 0.05, |xR'| ≥ 0.25 m)."""
    landmarks, poses = random_configurations(rng, 2 * samples, min_bearing_sine=0.05)
    keep = _font_llagunes_regular(poses, landmarks, 0.25)
    landmarks, poses = landmarks[keep][:samples], poses[keep][:samples]
    bearings = bearings_from_pose(poses, landmarks)
    default, _ = generated.triangulate(bearings, _flat(landmarks))
    total, _ = generated.triangulate_total(bearings, _flat(landmarks))
    (font_llagunes,) = generated.triangulate_font_llagunes(bearings, _flat(landmarks))
    return [CheckRow("ToTal form vs homogeneous", len(poses),
                     float(np.max(np.abs(pose_error(total, default)))), 1e-8),
            CheckRow("Eq. A.7 form vs homogeneous", len(poses),
                     float(np.max(np.abs(pose_error(font_llagunes, default)))), 1e-8)]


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


def check_collinear(rng, samples):
    """Robots in line with two landmarks, and 1e-6 m from such a line: exact (m, rad)."""
    rows = []
    for offset, label in ((0.0, "in line with two landmarks"), (1e-6, "1e-6 m from that line")):
        landmarks, poses = collinear_configurations(rng, samples, offset)
        estimate = triangulate(bearings_from_pose(poses, landmarks), landmarks)
        rows.append(CheckRow(f"robot {label}", len(poses),
                             float(np.max(np.abs(pose_error(estimate, poses)))), 1e-6))
    return rows


def check_monte_carlo(rng, configurations, draws, sigma=0.01):
    """pose_covariance and pose_bias against Monte Carlo of the triangulation, σ = 10 mrad.

    Configurations are drawn where a first-order model can hold: predicted position
    standard deviation below 2 % of the smallest landmark spacing (farther out the error
    distribution is visibly non-Gaussian and no first-order covariance matches it).
    Covariance: eigenvalues of C⁻¹ᐟ² Ĉ C⁻¹ᐟ² within 1 ± (1 % + 5·√(2/N)), the model error
    we accept plus five sampling standard deviations. Bias: sample mean error minus the
    predicted bias, in standard errors, within ±5 (a zero bias is off by up to ~40 there).
    """
    chosen_landmarks, chosen_poses = [], []
    while sum(len(p) for p in chosen_poses) < configurations:
        landmarks, poses = random_configurations(rng, 4 * configurations, margin=0.3)
        bearings = bearings_from_pose(poses, landmarks)
        cov = pose_covariance(bearings, landmarks, sigma)
        spacing = np.min([np.linalg.norm(landmarks[:, i] - landmarks[:, (i + 1) % 3], axis=-1)
                          for i in range(3)], axis=0)
        keep = np.sqrt(cov[:, 0, 0] + cov[:, 1, 1]) < 0.02 * spacing
        chosen_landmarks.append(landmarks[keep])
        chosen_poses.append(poses[keep])
    landmarks = np.concatenate(chosen_landmarks)[:configurations]
    poses = np.concatenate(chosen_poses)[:configurations]
    bearings = bearings_from_pose(poses, landmarks)
    predicted_cov = pose_covariance(bearings, landmarks, sigma)
    predicted_bias = pose_bias(bearings, landmarks, sigma)
    worst_cov, worst_z = 0.0, 0.0
    for n in range(configurations):
        noisy = bearings[n] + rng.normal(0.0, sigma, (draws, 3))
        errors = pose_error(triangulate(noisy, landmarks[n]), poses[n])
        sample_cov = np.cov(errors, rowvar=False)
        values, vectors = np.linalg.eigh(predicted_cov[n])
        whiten = vectors / np.sqrt(values)
        ratio = np.linalg.eigvalsh(whiten.T @ sample_cov @ whiten)
        worst_cov = max(worst_cov, float(np.max(np.abs(ratio - 1.0))))
        standard_error = np.sqrt(np.diag(sample_cov) / draws)
        z = (errors.mean(axis=0) - predicted_bias[n]) / standard_error
        worst_z = max(worst_z, float(np.max(np.abs(z))))
    samples = configurations * draws
    return [CheckRow("covariance vs Monte Carlo (eigen ratio - 1)", samples, worst_cov,
                     float(0.01 + 5 * np.sqrt(2.0 / draws))),
            CheckRow("bias vs Monte Carlo (|z|, standard errors)", samples, worst_z, 5.0)]


def run_all(samples=2000, seed=None, monte_carlo=1_000_000, configurations=8):
    """Every derivation check on fresh random inputs (seeded when seed is given)."""
    rng = np.random.default_rng(seed)
    rows = [check_jacobian_fd(rng, samples), check_hessian_fd(rng, samples),
            check_moments_algebra(rng, samples), check_round_trip(rng, samples)]
    rows += check_forms_agree(rng, samples)
    rows += check_collinear(rng, samples)
    try:
        from ..derive.casadi_models import autodiff_checks
    except ImportError as error:
        rows.append(CheckRow("jacobian and hessian vs casadi AD", 0, float("nan"), 0.0, None,
                             f"skipped: {error.name} not installed (pip install 'anglestate[derive]')"))
    else:
        rows += autodiff_checks(samples, int(rng.integers(2**31)))
    rows += check_monte_carlo(rng, configurations, monte_carlo)
    return rows


def format_table(rows):
    """The verify table: check, samples, worst error, tolerance, pass."""
    header = ("check", "samples", "worst", "tolerance", "pass")
    lines = [(r.name, str(r.samples), f"{r.worst:.3g}", f"{r.tolerance:.3g}",
              r.note if r.passed is None else ("yes" if r.passed else "NO")) for r in rows]
    widths = [max(len(x[i]) for x in [header] + lines) for i in range(5)]
    fmt = "  ".join(f"{{:{'<' if i == 0 else '>'}{w}}}" for i, w in enumerate(widths))
    out = [fmt.format(*header), fmt.format(*("-" * w for w in widths))]
    out += [fmt.format(*line) for line in lines]
    return "\n".join(out)
