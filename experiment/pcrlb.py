"""The posterior Cramér–Rao lower bound (PCRLB) of a simulated scenario, along its truth.

Tichavský, Muravchik & Nehorai (IEEE TSP 46(5), 1998) give the Bayesian information
matrix J_k of the state x_k (any estimator's error covariance E[(x̂_k − x_k)(…)ᵀ] is at
least J_k⁻¹) by the recursion

    J_{k+1} = D22 − D21 (J_k + D11)⁻¹ D12,
    D11 = Fᵀ Q⁻¹ F,  D12 = D21ᵀ = −Fᵀ Q⁻¹,  D22 = Q⁻¹ + Hᵀ R⁻¹ H,

for x_{k+1} = f(x_k) + w (w ~ N(0, Q)), z = h(x) + v (v ~ N(0, R)), with F = ∂f/∂x and
H = ∂h/∂x evaluated at the *true* states (the expectations of the paper, taken at the one
truth of a scenario, the usual approximation). By the matrix-inversion lemma the same
recursion is P_{k+1} = ((F P_k Fᵀ + Q)⁻¹ + Hᵀ R⁻¹ H)⁻¹ with P = J⁻¹: the covariance of an
EKF linearized at the truth. ``covariance_bound`` evaluates that form (``information_bound``
the D-form, for the tests): it needs no Q⁻¹, and the differential drive's Q is singular (its
odometry has no sideways noise). A measurement is an update event of its own (F = I, no
noise between), which is the D-form with its Hᵀ R⁻¹ H term split off.

For the simulator (``scenario_bound``): the state is the robot pose; the motion is
x ⊕ Δ with the measured odometry Δ = Δ_true + noise, so Q = G Σ_Δ Gᵀ, F and G the
generated pose_compose Jacobians at the true pose and displacement, and Σ_Δ the
simulator's own encoder noise (``[odometry]`` noise_gain, noise_floor on the true wheel
increments, through the nominal kinematics), not the filters' assumed one. A detection at
t* inside a tick splits it as the filters do: the true pose at t*, Σ_Δ scaled by the
fraction. The bearing's H is the generated bearing_to_landmark Jacobian (mounted_bearing
with the scenario's mount), R = sensor_sigma². The prior is J_0 = diag(initial_sigma)⁻²,
the distribution of the filters' initial estimate around the truth.

The wheel-radius error (``[robot] wheel_radius_error``) is a systematic error: without
calibration states (``[filter] calibration = "none"``) no bound accounts for it, so a filter
can only be further from the bound where it is set. With ``"wheel_radii"`` the state is
augmented with the three relative radius errors e (``augmented_bound``): x_a = (pose, e),

    F_a = [[F, G D], [0, I]],  Q_a = [[G Σ_Δ Gᵀ, 0], [0, 0]],  H_a = [h, 0],

D = ∂Δ/∂e of the generated omniwheel_radius_displacement at the true increments and the
true e (a share s of a tick: D of s·Δφ, as the filters split it), Σ_Δ its covariance
output there (the true encoder noise on the true wheels: within (1 + e_j)² of the
nominal one per wheel), e constant (Q = 0 on it, as in the filters), and the prior
blockdiag(diag(initial_sigma)², radius_error_sigma² I). The robot pose's bound is the
pose block; a radius error that no motion turns (D's column zero: wheel 1 on the default
line) keeps its prior variance. Also left out: the information term ½ tr((Q⁻¹ ∂Q/∂ψ)²) of the
heading-dependent process covariance (Q rotates with ψ). For a noise ellipse of variances
a ≥ b across the plane it is a/b + b/a − 2 per step, against the mean's term (in D11) of
about |Δ|²/b, so its share is about a/|Δ|², the odometry's relative variance per step
(1e-4 in the paper's room at 0.5 m/s); it is undefined for a singular Q (the differential
drive), where the mean's term is unbounded too. Dropping it can only raise the bound, by
about that share.
"""

import numpy as np

from ..generated.py import registry
from ..runtime import se2
from ..runtime.calibration import WheelRadii
from ..runtime.odometry import DifferentialDriveOdometry, OmniwheelOdometry
from .simulator import Trajectory, simulate_run, true_wheel_increments

_pose_compose = registry.scalar_kernel("pose_compose")
_bearing_to_landmark = registry.kernel("bearing_to_landmark")
_mounted_bearing = registry.kernel("mounted_bearing")

PREDICT, UPDATE, MARK = "predict", "update", "mark"
"""Event kinds: (PREDICT, F, Q), (UPDATE, H (m, n), R (m, m)), (MARK,): record the bound."""


def covariance_bound(p0, events):
    """The bound's covariance J⁻¹ at each MARK of ``events``, (marks, n, n): P ← F P Fᵀ + Q
    at a PREDICT, P ← P − P Hᵀ (H P Hᵀ + R)⁻¹ H P (that is (P⁻¹ + Hᵀ R⁻¹ H)⁻¹) at an UPDATE."""
    p = np.array(p0, dtype=float)
    marks = []
    for event in events:
        kind = event[0]
        if kind == PREDICT:
            f, q = event[1], event[2]
            p = f @ p @ f.T + q
        elif kind == UPDATE:
            h, r = np.atleast_2d(event[1]), np.atleast_2d(event[2])
            ph = p @ h.T
            p = p - ph @ np.linalg.solve(h @ ph + r, ph.T)
        elif kind == MARK:
            marks.append(p.copy())
            continue
        else:
            raise ValueError(f"unknown event {kind!r}")
        p = 0.5 * (p + p.T)
    return np.array(marks)


def information_bound(j0, events):
    """Tichavský's recursion of J itself (Q must be invertible): J ← D22 − D21 (J + D11)⁻¹ D12
    with D11 = Fᵀ Q⁻¹ F, D12 = −Fᵀ Q⁻¹, D22 = Q⁻¹ at a PREDICT, J ← J + Hᵀ R⁻¹ H at an UPDATE;
    J⁻¹ at each MARK, (marks, n, n)."""
    j = np.array(j0, dtype=float)
    marks = []
    for event in events:
        kind = event[0]
        if kind == PREDICT:
            f, q = event[1], event[2]
            q_inv = np.linalg.inv(q)
            d11, d12, d22 = f.T @ q_inv @ f, -f.T @ q_inv, q_inv
            j = d22 - d12.T @ np.linalg.solve(j + d11, d12)
        elif kind == UPDATE:
            h, r = np.atleast_2d(event[1]), np.atleast_2d(event[2])
            j = j + h.T @ np.linalg.solve(r, h)
        elif kind == MARK:
            marks.append(np.linalg.inv(j))
            continue
        else:
            raise ValueError(f"unknown event {kind!r}")
        j = 0.5 * (j + j.T)
    return np.array(marks)


def true_odometry_covariances(scenario, true_poses):
    """(K, 3, 3) Σ_Δ of the simulator's encoder noise on the true wheel increments (the
    scenario's noise_gain and noise_floor), through the nominal kinematics."""
    increments = true_wheel_increments(se2.between(true_poses[:-1], true_poses[1:]), scenario)
    if scenario.drive == "differential":
        model = DifferentialDriveOdometry(
            scenario.wheel_radius,
            scenario.track_width,
            noise_gain=scenario.noise_gain,
            noise_floor=scenario.noise_floor,
        )
    else:
        model = OmniwheelOdometry(
            scenario.wheel_radius,
            scenario.base_radius,
            scenario.gamma,
            noise_gain=scenario.noise_gain,
            noise_floor=scenario.noise_floor,
        )
    return model.increment(increments)[1]


def true_radius_odometry(scenario, true_poses):
    """(Σ_Δ (K, 3, 3), share(k, s) -> D (3, 3)) of the wheels with their true radius errors:
    the generated omniwheel_radius_displacement at the true increments, the true e and the
    simulator's encoder noise; D of the share s of tick k's increments."""
    increments = true_wheel_increments(se2.between(true_poses[:-1], true_poses[1:]), scenario)
    model = WheelRadii(
        (scenario.wheel_radius, scenario.base_radius, scenario.gamma), (scenario.noise_gain, scenario.noise_floor)
    )
    errors = np.asarray(scenario.wheel_radius_error, dtype=float)
    _, sigma, jacobian = model.step(increments, errors)

    def share(k, s):
        return jacobian[k] if s == 1.0 else model.step(s * increments[k], errors)[2]

    return sigma, share


def scenario_events(scenario, run=None, radius_errors=False):
    """The events of a scenario's truth: per tick, the predicts split at its detections
    (true poses at t*), each detection's bearing update, and a MARK at every tick time
    (tick 0 included). ``run`` (a SimulatedRun) gives the tick and detection times; the
    truth and the detection instants do not depend on the seed, so run 0 is as good as any.
    ``radius_errors``: on the state augmented with the three wheel radius errors (6 × 6 F,
    Q; 1 × 6 H; true_radius_odometry), omniwheel drives only."""
    if run is None:
        run = simulate_run(scenario, 0)
    trajectory = Trajectory(scenario.trajectory)
    landmarks = np.array(scenario.landmarks)
    mount = np.asarray(scenario.mount, dtype=float)
    mounted = not np.array_equal(mount, np.zeros(3))
    if radius_errors:
        sigma, share_jacobian = true_radius_odometry(scenario, run.true_poses)
    else:
        sigma, share_jacobian = true_odometry_covariances(scenario, run.true_poses), None
    r = np.array([[scenario.sensor_sigma**2]])
    steps = len(run.times) - 1
    by_tick = np.searchsorted(run.detection_ticks, np.arange(steps + 1))
    detection_poses = trajectory.pose(run.detection_times).reshape(-1, 3)
    if mounted:
        _, h_rows = _mounted_bearing(
            detection_poses, landmarks[run.detection_landmarks], np.broadcast_to(mount, detection_poses.shape)
        )
    else:
        _, h_rows = _bearing_to_landmark(detection_poses, landmarks[run.detection_landmarks])
    if share_jacobian is not None:
        h_rows = np.concatenate([h_rows, np.zeros(np.shape(h_rows)[:-1] + (3,))], axis=-1)
    dt = run.times[1] - run.times[0]
    events = [(MARK,)]

    def predict(start, end, k, s):
        jacobian = None if share_jacobian is None else share_jacobian(k, s)
        return _predict(start, end, s * sigma[k], jacobian)

    for k in range(steps):
        start, done = run.true_poses[k], 0.0
        for m in range(by_tick[k], by_tick[k + 1]):
            s = min(max((run.detection_times[m] - run.times[k]) / dt, done), 1.0)
            if s > done:
                events.append(predict(start, detection_poses[m], k, s - done))
                start = detection_poses[m]
            events.append((UPDATE, h_rows[m], r))
            done = s
        if done < 1.0:
            events.append(predict(start, run.true_poses[k + 1], k, 1.0 - done))
        events.append((MARK,))
    return events


def _predict(start, end, sigma, radius_jacobian=None):
    """(PREDICT, F, G Σ Gᵀ) of the true move start → end (generated pose_compose Jacobians);
    with ``radius_jacobian`` D, on the augmented state: F_a = [[F, G D], [0, I]], Q_a = [[G Σ Gᵀ, 0], [0, 0]]."""
    delta = se2.between(start, end)
    _, f, g = _pose_compose(start.tolist(), delta.tolist())
    f, g = np.array(f).reshape(3, 3), np.array(g).reshape(3, 3)
    q = g @ sigma @ g.T
    if radius_jacobian is None:
        return (PREDICT, f, q)
    f_a, q_a = np.eye(6), np.zeros((6, 6))
    f_a[:3, :3], f_a[:3, 3:], q_a[:3, :3] = f, g @ radius_jacobian, q
    return (PREDICT, f_a, q_a)


def scenario_bound(scenario, run=None):
    """(K + 1, 3, 3): the PCRLB covariance of the robot pose at every tick time of the
    scenario (covariance_bound of scenario_events from J_0 = diag(initial_sigma)⁻²; with
    [filter] calibration "wheel_radii", the pose block of augmented_bound)."""
    return augmented_bound(scenario, run)[:, :3, :3]


def augmented_bound(scenario, run=None, radius_error_sigma=None):
    """(K + 1, 3 + k, 3 + k): the PCRLB covariance of the pose and the scenario's k
    calibration states (k = 0 with [filter] calibration "none"; 3 radius errors with
    "wheel_radii", from the prior σ ``radius_error_sigma``, the scenario's when None; 0: e
    known exactly)."""
    p0 = np.diag(np.square(np.asarray(scenario.initial_sigma, dtype=float)))
    if scenario.calibration == "none":
        return covariance_bound(p0, scenario_events(scenario, run))
    sigma = scenario.radius_error_sigma if radius_error_sigma is None else radius_error_sigma
    p0 = np.diag(np.concatenate([np.diag(p0), np.full(3, float(sigma) ** 2)]))
    return covariance_bound(p0, scenario_events(scenario, run, radius_errors=True))


def bound_metrics(bound, warmup):
    """The bound on the RMSEs as the comparison scores them (mean over the scored ticks of the
    squared error, then the square root): position_rmse_m = sqrt(mean trace of the position
    block), heading_rmse_rad = sqrt(mean of the heading variance); the same for every run, so
    also the bound on the RMSE over runs and ticks."""
    scored = bound[warmup:]
    return {
        "position_rmse_m": float(np.sqrt(np.mean(scored[:, 0, 0] + scored[:, 1, 1]))),
        "heading_rmse_rad": float(np.sqrt(np.mean(scored[:, 2, 2]))),
    }
