"""Where each spec is verified: the samplers its ``domain`` names (derive/codegen.py Spec).

A domain is ``domain(rng, n) -> {input name: (n, ...) array}``: n inputs on which the
spec's tolerances hold, drawn from the caller's generator. `anglestate verify` evaluates
the generated kernel, the independent reference and every finite difference of a spec
there, and the C and scalar kernels are compared with NumPy there (tests/test_registry.py).
Valid means away from what the tolerances do not cover: the singular circle of the
triangulation, a form's own pseudo-singularity, a landmark on top of the robot. NumPy only.
"""

import numpy as np


def _wrapped(angle):
    """onto (−π, π]: a − 2π·ceil((a − π)/2π)."""
    return angle - 2 * np.pi * np.ceil((angle - np.pi) / (2 * np.pi))


def bearings_from_pose(poses, landmarks):
    """Bearings (n, k) θi = atan2(yi − y, xi − x) − ψ, wrapped, from poses (n, 3) to
    landmarks (n, k, 2)."""
    dx = landmarks[..., 0] - poses[..., None, 0]
    dy = landmarks[..., 1] - poses[..., None, 1]
    return _wrapped(np.arctan2(dy, dx) - poses[..., None, 2])


def circumcircle(landmarks):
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
    centre, radius = circumcircle(landmarks)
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


def font_llagunes_regular(poses, landmarks, min_offset):
    """Away from Eq. A.7's own singularity: the robot's x' (along L2 -> L3) is not ~0."""
    u = landmarks[:, 2] - landmarks[:, 1]
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    return np.abs(((poses[:, :2] - landmarks[:, 1]) * u).sum(-1)) >= min_offset


# ---- the triangulation and the angular state -------------------------------------------


def _turned(rng, landmarks, poses):
    """The triangulation inputs of configurations: exact bearings plus random multiples of
    2π (unwrapped input, up to two turns either way), flat landmarks."""
    n = len(poses)
    bearings = bearings_from_pose(poses, landmarks) + 2 * np.pi * rng.integers(-2, 3, (n, 3))
    return {"bearings": bearings, "landmarks": landmarks.reshape(n, 6)}


def triangulation(rng, n):
    """random_configurations (random layouts, the robot ≥ 15 % of the radius from the
    circle through the landmarks), exact bearings plus random multiples of 2π."""
    return _turned(rng, *random_configurations(rng, n))


def triangulation_seen(rng, n):
    """random_configurations and the bearings exactly as seen, wrapped onto (−π, π]: for
    finite differences, which the added turns of ``triangulation`` would make noisier
    (a difference of bearings near 5π rounds to ε·5π, and J amplifies it)."""
    landmarks, robots = random_configurations(rng, n)
    return {"bearings": bearings_from_pose(robots, landmarks), "landmarks": landmarks.reshape(n, 6)}


def triangulation_with_noise(rng, n):
    """triangulation, and bearing noise σ ~ U[1e-4, 2e-2] rad."""
    inputs = triangulation(rng, n)
    return {**inputs, "sigma": rng.uniform(1e-4, 2e-2, (n, 3))}


def triangulation_regular_forms(rng, n):
    """triangulation away from the published forms' own pseudo-singularities, where they
    are exact: |sin| of every bearing difference ≥ 0.05 (ToTal's cotangents) and the robot
    ≥ 0.25 m off the normal to L2L3 at L2 (Eq. A.7)."""
    landmarks, poses = random_configurations(rng, 2 * n + 16, min_bearing_sine=0.05)
    keep = font_llagunes_regular(poses, landmarks, 0.25)
    while keep.sum() < n:  # pragma: no cover - about 80 % pass
        more_landmarks, more_poses = random_configurations(rng, 2 * n, min_bearing_sine=0.05)
        landmarks, poses = np.concatenate([landmarks, more_landmarks]), np.concatenate([poses, more_poses])
        keep = font_llagunes_regular(poses, landmarks, 0.25)
    return _turned(rng, landmarks[keep][:n], poses[keep][:n])


def angular_state(rng, n):
    """triangulation, and a displacement Δ ~ N(0, 0.05²) (m, m, rad)."""
    inputs = triangulation(rng, n)
    return {**inputs, "delta": rng.normal(0.0, 0.05, (n, 3))}


# ---- poses, displacements, the mount ----------------------------------------------------


def poses(rng, n, extent=5.0):
    """Poses (n, 3): x, y ~ U[±extent] m, ψ ~ U[±π]."""
    return np.column_stack([rng.uniform(-extent, extent, (n, 2)), rng.uniform(-np.pi, np.pi, n)])


def mounts(rng, n):
    """Sensor mounts (n, 3): mx, my ~ U[±0.5] m, mψ ~ U[±π]."""
    return np.column_stack([rng.uniform(-0.5, 0.5, (n, 2)), rng.uniform(-np.pi, np.pi, n)])


def pose_and_delta(rng, n):
    """A pose (poses) and a displacement Δ ~ N(0, 0.3²) (turns up to ~1 rad)."""
    return {"pose": poses(rng, n), "delta": rng.normal(0.0, 0.3, (n, 3))}


def pose_and_landmark(rng, n):
    """A robot and a landmark of random_configurations: ≥ 0.5 m apart."""
    landmarks, robots = random_configurations(rng, n)
    return {"pose": robots, "landmark": landmarks[:, 0]}


def pose_and_mount(rng, n):
    """A mount (mounts) and a robot pose (poses)."""
    mount = mounts(rng, n)
    return {"pose": poses(rng, n), "mount": mount}


def sensor_pose_and_mount(rng, n):
    """A mount (mounts) and a sensor pose (poses)."""
    mount = mounts(rng, n)
    return {"sensor_pose": poses(rng, n), "mount": mount}


def delta_and_mount(rng, n):
    """A mount (mounts) and a displacement Δ ~ N(0, 0.3²) (turns up to ~1 rad)."""
    mount = mounts(rng, n)
    return {"delta": rng.normal(0.0, 0.3, (n, 3)), "mount": mount}


def mounted_landmark(rng, n):
    """A mount, a robot pose, and a landmark 0.5 to 10 m from the sensor in any direction."""
    mount, pose = mounts(rng, n), poses(rng, n)
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    sensor = pose[:, :2] + np.column_stack([c * mount[:, 0] - s * mount[:, 1], s * mount[:, 0] + c * mount[:, 1]])
    radius, angle = rng.uniform(0.5, 10.0, n), rng.uniform(-np.pi, np.pi, n)
    landmark = sensor + np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
    return {"pose": pose, "landmark": landmark, "mount": mount}


def landmark_bearing_and_delta(rng, n):
    """One landmark's bearing θ ~ U[±π] plus a random multiple of 2π (unwrapped input),
    its distance d ~ U[0.5, 10] m and Δ ~ N(0, 0.05²): the moved landmark stays ≥ 0.3 m
    away."""
    bearing = rng.uniform(-np.pi, np.pi, (n, 1)) + 2 * np.pi * rng.integers(-2, 3, (n, 1))
    return {"bearing": bearing, "distance": rng.uniform(0.5, 10.0, (n, 1)), "delta": rng.normal(0.0, 0.05, (n, 3))}


def pose_pair(rng, n):
    """Two poses (poses): a start and an end up to ~14 m and any turn apart."""
    return {"start": poses(rng, n), "end": poses(rng, n)}


TWIST_TURN_CLASSES = ("exactly 0", "tiny (1e-10..1e-8)", "0.01..0.5", "up to ±3")
"""The turn c of the twist samples, cycling through the rows: sinc(c) and sinc(c/2) at 0,
next to it, small and up to |c| = 3 (log needs |c| < 2π)."""


def _twists(rng, n):
    """Twists (a, b, c): a, b ~ U[±1] m, c from TWIST_TURN_CLASSES with a random sign."""
    kind = np.arange(n) % len(TWIST_TURN_CLASSES)
    turn = np.select(
        [kind == 1, kind == 2, kind == 3],
        [10.0 ** rng.uniform(-10, -8, n), rng.uniform(0.01, 0.5, n), rng.uniform(0.0, 3.0, n)],
        0.0,
    ) * rng.choice([-1.0, 1.0], n)
    return np.column_stack([rng.uniform(-1.0, 1.0, (n, 2)), turn])


def twists(rng, n):
    """A constant twist (a, b, c) over unit time (_twists)."""
    return {"twist": _twists(rng, n)}


def twist_displacements(rng, n):
    """The displacement Δ = exp(ξ) of a twist of _twists, in numpy: (V(c)·(a, b), c)."""
    a, b, c = _twists(rng, n).T
    s, v = np.sinc(c / np.pi), 0.5 * c * np.sinc(0.5 * c / np.pi) ** 2
    return {"delta": np.column_stack([a * s - b * v, a * v + b * s, c])}


def offsets(rng, n):
    """A detection's offset (n, 3): the sensor's pose in the frame of the pose solved for,
    the dead-reckoned motion since and the mount: x, y ~ U[±3] m, ψ ~ U[±π]."""
    return np.column_stack([rng.uniform(-3.0, 3.0, (n, 2)), rng.uniform(-np.pi, np.pi, n)])


def _seen_from(rng, sensor):
    """Landmarks 0.5 to 10 m from sensor positions (n, 2), in any direction."""
    n = len(sensor)
    radius, angle = rng.uniform(0.5, 10.0, n), rng.uniform(-np.pi, np.pi, n)
    return sensor + np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])


def detection(rng, n):
    """A pose, an offset (offsets) and a landmark 0.5 to 10 m from the sensor at pose ⊕ offset."""
    pose, offset = poses(rng, n), offsets(rng, n)
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    sensor = pose[:, :2] + np.column_stack([c * offset[:, 0] - s * offset[:, 1], s * offset[:, 0] + c * offset[:, 1]])
    return {"pose": pose, "offset": offset, "landmark": _seen_from(rng, sensor)}


def _measured(rng, n):
    """A measured bearing ~ U[±π] (any residual, the wrap included) and a weight 10^U[−2, 0]
    (relative: the solver's largest weight is 1)."""
    return {"measured": rng.uniform(-np.pi, np.pi, (n, 1)), "weight": 10.0 ** rng.uniform(-2.0, 0.0, (n, 1))}


def bearing_terms(rng, n):
    """A sensor pose, a landmark 0.5 to 10 m from it, a measured bearing and a weight."""
    pose = poses(rng, n)
    return {"sensor_pose": pose, "landmark": _seen_from(rng, pose[:, :2]), **_measured(rng, n)}


def detection_terms(rng, n):
    """detection, a measured bearing and a weight."""
    return {**detection(rng, n), **_measured(rng, n)}


# ---- the omniwheel ----------------------------------------------------------------------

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


def encoder_noise(rng, n):
    """Encoder variance model k ~ U[1e-5, 1e-3] rad, floor ~ U[1e-8, 1e-6] rad²."""
    return np.column_stack([rng.uniform(1e-5, 1e-3, n), rng.uniform(1e-8, 1e-6, n)])


def omniwheel_displacement(rng, n):
    """omniwheel_inputs (every rotation class, both sides of the sinc series switch) and
    encoder_noise."""
    increments, geometry = omniwheel_inputs(rng, n)
    return {"wheel_increments": increments, "geometry": geometry, "encoder_noise": encoder_noise(rng, n)}


def omniwheel_rates(rng, n):
    """Wheel rates φ̇ ~ U[±20] rad/s and the geometry of omniwheel_inputs."""
    return {"wheel_rates": rng.uniform(-20, 20, (n, 3)), "geometry": omniwheel_inputs(rng, n)[1]}


def omniwheel_twist(rng, n):
    """A twist u, v ~ U[±1] m/s, ω ~ U[±3] rad/s and the geometry of omniwheel_inputs."""
    twist = np.column_stack([rng.uniform(-1, 1, (n, 2)), rng.uniform(-3, 3, n)])
    return {"twist": twist, "geometry": omniwheel_inputs(rng, n)[1]}


# ---- the differential drive -------------------------------------------------------------

STRAIGHT_FRACTION = 0.25
"""The share of differential-drive samples that turn by less than 1e-3 rad per interval:
the series branch of the arc's sin θ/θ and versine."""


def drive_geometry(rng, n):
    """Wheel radius r ~ U[0.03, 0.15] m, track width b ~ U[0.2, 0.6] m."""
    return np.column_stack([rng.uniform(0.03, 0.15, n), rng.uniform(0.2, 0.6, n)])


def drive_wheel_increments(rng, n):
    """Wheel increments ΔφL, ΔφR ~ U[±1] rad, STRAIGHT_FRACTION of them within 1e-3 rad of
    each other; geometry (drive_geometry); encoder model k ~ U[1e-4, 1e-2] rad, floor
    ~ U[0, 1e-6] rad²."""
    geometry = drive_geometry(rng, n)
    increments = rng.uniform(-1.0, 1.0, (n, 2))
    straight = rng.random(n) < STRAIGHT_FRACTION
    increments[straight, 1] = increments[straight, 0] + rng.uniform(-1e-3, 1e-3, straight.sum())
    noise = np.column_stack([rng.uniform(1e-4, 1e-2, n), rng.uniform(0.0, 1e-6, n)])
    return {"drive_wheel_increments": increments, "drive_geometry": geometry, "wheel_noise": noise}


def drive_twist_interval(rng, n):
    """A twist v ~ U[±1.5] m/s, ω ~ U[±3] rad/s (STRAIGHT_FRACTION with |ω| < 1e-2 rad/s)
    over dt ~ U[5, 100] ms; per-axis noise ks, kθ ~ U[1e-4, 1e-2], floors ~ U[0, 1e-8]."""
    twist = np.column_stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-3.0, 3.0, n)])
    straight = rng.random(n) < STRAIGHT_FRACTION
    twist[straight, 1] = rng.uniform(-1e-2, 1e-2, straight.sum())
    gains, floors = rng.uniform(1e-4, 1e-2, (n, 2)), rng.uniform(0.0, 1e-8, (n, 2))
    noise = np.column_stack([gains[:, 0], floors[:, 0], gains[:, 1], floors[:, 1]])
    return {"drive_twist": twist, "interval": rng.uniform(0.005, 0.1, (n, 1)), "axis_noise": noise}


def drive_wheel_rates(rng, n):
    """Wheel rates φ̇L, φ̇R ~ U[±20] rad/s and a geometry (drive_geometry)."""
    return {"drive_wheel_rates": rng.uniform(-20, 20, (n, 2)), "drive_geometry": drive_geometry(rng, n)}


def drive_twist(rng, n):
    """A twist v ~ U[±1.5] m/s, ω ~ U[±3] rad/s and a geometry (drive_geometry)."""
    twist = np.column_stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-3.0, 3.0, n)])
    return {"drive_twist": twist, "drive_geometry": drive_geometry(rng, n)}


# ---- the filters' steps -----------------------------------------------------------------


def covariances(rng, n, low=-8.0, high=0.0):
    """Symmetric positive definite 3×3 (n, 9): A Aᵀ of a normal A, scaled by 10^U[low, high],
    conditioning up to about 1e4."""
    a = rng.normal(size=(n, 3, 3)) * np.exp(rng.uniform(-2.0, 2.0, (n, 1, 3)))
    c = a @ np.swapaxes(a, 1, 2) + 1e-3 * np.eye(3)
    return (c * 10.0 ** rng.uniform(low, high, (n, 1, 1))).reshape(n, 9)


def propagated_covariance(rng, n):
    """F near the identity, G and Σ of an odometry step, P a covariance."""
    return {
        "state_jacobian": (np.eye(3).reshape(9) + rng.normal(0.0, 0.3, (n, 9))),
        "covariance": covariances(rng, n),
        "noise_jacobian": rng.normal(0.0, 1.0, (n, 9)),
        "noise_covariance": covariances(rng, n, -10.0, -4.0),
    }


def transformed_covariance(rng, n):
    return {"jacobian": rng.normal(0.0, 3.0, (n, 9)), "covariance": covariances(rng, n)}


def bearing_update(rng, n):
    """A state, its covariance, a measurement row of up to ~100 (1/m), an innovation and a
    bearing variance."""
    return {
        "state": rng.normal(0.0, 2.0, (n, 3)),
        "covariance": covariances(rng, n, -6.0, -1.0),
        "row": rng.normal(0.0, 1.0, (n, 3)) * 10.0 ** rng.uniform(-1.0, 2.0, (n, 1)),
        "innovation": rng.normal(0.0, 0.01, (n, 1)),
        "noise": 10.0 ** rng.uniform(-8.0, -3.0, (n, 1)),
    }


def basis_bearing_update(rng, n):
    inputs = bearing_update(rng, n)
    del inputs["row"]
    return inputs


def matrices(rng, n):
    return {"matrix": rng.normal(0.0, 1.0, (n, 9)) * 10.0 ** rng.uniform(-6.0, 3.0, (n, 1))}


def covariance_pivots(rng, n):
    covariance = covariances(rng, n)
    scale = np.abs(covariance).max(axis=1, keepdims=True)
    return {"covariance": covariance, "scale": scale, "tolerance": 10.0 ** rng.uniform(-10.0, -5.0, (n, 1))}


def circle_form(rng, n):
    landmarks, _ = random_configurations(rng, n)
    return {"landmarks": landmarks.reshape(n, 6)}


def _circle_forms(landmarks):
    """(x1, y1, α, β, γ) of each triplet (n, 6), by the determinant's expansion (numpy)."""
    x1, y1, x2, y2, x3, y3 = landmarks.T
    bx, by, cx, cy = x2 - x1, y2 - y1, x3 - x1, y3 - y1
    b2, c2 = bx * bx + by * by, cx * cx + cy * cy
    return np.column_stack([x1, y1, by * c2 - cy * b2, cx * b2 - bx * c2, bx * cy - by * cx])


def circle_clearance(rng, n):
    landmarks, robots = random_configurations(rng, n)
    return {
        "circle": _circle_forms(landmarks.reshape(n, 6)),
        "pose": robots,
        "covariance": covariances(rng, n, -6.0, -1.0),
        "jacobian": rng.normal(0.0, 3.0, (n, 9)),
        "variance": 10.0 ** rng.uniform(-8.0, -3.0, (n, 1)),
    }


def triplet_circle_ratio(rng, n):
    landmarks, robots = random_configurations(rng, n)
    return {"landmarks": landmarks.reshape(n, 6), "pose": robots, "covariance": covariances(rng, n, -6.0, -1.0)}


def joint_covariances(rng, n, low=-8.0, high=0.0):
    """(P, C, Pc) blocks (n, 9) each of a symmetric positive definite 6×6 scaled by
    10^U[low, high], conditioning up to about 1e4: a pose-and-calibration covariance."""
    a = rng.normal(size=(n, 6, 6)) * np.exp(rng.uniform(-2.0, 2.0, (n, 1, 6)))
    joint = (a @ np.swapaxes(a, 1, 2) + 1e-3 * np.eye(6)) * 10.0 ** rng.uniform(low, high, (n, 1, 1))
    return joint[:, :3, :3].reshape(n, 9), joint[:, :3, 3:].reshape(n, 9), joint[:, 3:, 3:].reshape(n, 9)


def calibrated_propagated_covariance(rng, n):
    """propagated_covariance's step with a joint covariance and D of a speed law's size."""
    p, cross, pc = joint_covariances(rng, n)
    inputs = propagated_covariance(rng, n)
    inputs.update(
        covariance=p,
        cross=cross,
        calibration_covariance=pc,
        calibration_jacobian=rng.normal(0.0, 0.1, (n, 9)),
    )
    return inputs


def calibration_update(rng, n):
    p, cross, pc = joint_covariances(rng, n, -6.0, -1.0)
    inputs = bearing_update(rng, n)
    del inputs["state"]
    inputs.update(covariance=p, cross=cross, calibration_covariance=pc, calibration=rng.normal(1.0, 0.5, (n, 3)))
    return inputs


def joint_pivots(rng, n):
    p, cross, pc = joint_covariances(rng, n)
    scale = np.abs(np.concatenate([p, cross, pc], axis=1)).max(axis=1, keepdims=True)
    return {
        "covariance": p,
        "cross": cross,
        "calibration_covariance": pc,
        "scale": scale,
        "tolerance": 10.0 ** rng.uniform(-10.0, -5.0, (n, 1)),
    }


def transformed_cross(rng, n):
    p, cross, pc = joint_covariances(rng, n)
    return {"jacobian": rng.normal(0.0, 3.0, (n, 9)), "cross": cross}


def speed_law_displacement(rng, n):
    """A commanded displacement over 0.01–0.5 s at up to 1 m/s and 2 rad/s, its |ω|, and a
    law (a ~ U[0.8, 1.2], T ~ U[0, 0.45] s: g = 1 − T|ω| > 0.1)."""
    dt = rng.uniform(0.01, 0.5, n)
    v, w = rng.uniform(-1.0, 1.0, n), rng.uniform(-2.0, 2.0, n)
    half = w * dt / 2
    arc = np.where(np.abs(half) < 1e-12, 1.0, np.sin(half) / np.where(half == 0, 1.0, half))
    delta = np.column_stack([v * dt * arc * np.cos(half), v * dt * arc * np.sin(half), w * dt])
    return {
        "delta": delta,
        "rate": np.abs(w)[:, None],
        "law": np.column_stack([rng.uniform(0.8, 1.2, n), rng.uniform(0.0, 0.45, n)]),
    }


def omniwheel_radius_displacement(rng, n):
    """omniwheel_displacement's inputs and relative radius errors up to ±5 %."""
    inputs = omniwheel_displacement(rng, n)
    inputs["radius_errors"] = rng.uniform(-0.05, 0.05, (n, 3))
    return inputs


# ---- the planner's score ------------------------------------------------------------------


def position_sigma(rng, n, most=10, conditioning=1e8):
    """The information N = Σ h hᵀ of 3 to ``most`` reflectors 0.5 to 30 m from a mounted
    sensor (mounts), each row h = ∂θ/∂(x, y, ψ) of the robot pose; ``to_robot`` the
    entries (0, 2), (1, 2) of ∂p/∂s for that mount; σb 1e-4 to 1e-2 rad. Draws whose N is
    conditioned beyond ``conditioning`` (three reflectors near their circle through the
    sensor: σ unbounded) are drawn again."""
    out = {"information": np.zeros((0, 6)), "to_robot": np.zeros((0, 2)), "bearing_sigma": np.zeros((0, 1))}
    while len(out["information"]) < n:
        mount, heading = mounts(rng, n), rng.uniform(-np.pi, np.pi, n)
        c, s = np.cos(heading), np.sin(heading)
        radius, angle = rng.uniform(0.5, 30.0, (n, most)), rng.uniform(-np.pi, np.pi, (n, most))
        dx, dy = radius * np.cos(angle), radius * np.sin(angle)  # reflector − sensor
        r2 = radius**2
        ds_dpsi = np.column_stack([-s * mount[:, 0] - c * mount[:, 1], c * mount[:, 0] - s * mount[:, 1]])
        rows = np.stack([dy / r2, -dx / r2, (dy * ds_dpsi[:, :1] - dx * ds_dpsi[:, 1:]) / r2 - 1.0], axis=-1)
        rows *= (np.arange(most) < rng.integers(3, most + 1, (n, 1)))[..., None]  # the reflectors in view
        information = np.einsum("nki,nkj->nij", rows, rows)
        keep = np.linalg.cond(information) < conditioning
        out["information"] = np.vstack(
            [out["information"], information[keep][:, [0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]]]
        )
        out["to_robot"] = np.vstack([out["to_robot"], -ds_dpsi[keep]])
        out["bearing_sigma"] = np.vstack([out["bearing_sigma"], 10.0 ** rng.uniform(-4.0, -2.0, (keep.sum(), 1))])
    return {name: value[:n] for name, value in out.items()}
