"""Hostile triangulation cases, shared by the Python property tests (Hypothesis draws the
kinds and a seed), the C sanitizer driver (the same builders fill a case file) and the
fuzz seed corpus.

A case is (landmarks (3, 2), bearings (3,), truth): ``truth`` is the pose the bearings were
computed from, or None when the bearings are not those of any known pose (random angles,
NaN, ...). ``judge`` decides whether a triangulation result is acceptable:

* NaN (every entry) is always acceptable for a singular or hostile row;
* a finite result must reproduce the input: with a known truth, the pose within a bound
  set by the conditioning (|J|, the coordinates' and bearings' magnitudes); without one,
  the bearings seen from the result must equal the input modulo pi (ToTal intersects
  full circles, so modulo pi is all that the closed form guarantees; see KNOWN);
* a finite result that fails this is WRONG, unless it is of a kind no check can verify
  (KNOWN: near a landmark, no digit left, bearings beyond 1e15 rad, ...), in which case it
  is counted under that name.
"""

import math

import numpy as np

from anglestate.derive.domains import circumcircle
from anglestate.runtime.triangulation import DEFAULT_EPSILON, bearings_from_pose, layout_scale, reliability, wrap_angle

EPS = np.finfo(float).eps
# Headroom of the conditioning bound eps * |J| * scale below: the worst ratios seen are
# ~5e2 for random layouts and ~6e4 for robots 1e-6 (relative) from the circle through the
# landmarks; a real bug misses the bound by many orders.
HEADROOM = 1e5

LAYOUTS = (
    "random",
    "equilateral",
    "collinear",
    "coincident",
    "gap_half_threshold",
    "gap_twice_threshold",
    "far_1e6",
    "huge_1e6",
    "tiny_1e-6",
    "integer_grid",
)
ROBOTS = (
    "inside",
    "outside",
    "on_circle",
    "circle_1e-12",
    "circle_1e-6",
    "far_1e6",
    "in_line_beyond",
    "in_line_between",
    "near_landmark",
    "at_landmark",
)
BEARINGS = (
    "consistent",
    "unwrapped",
    "unwrapped_1e6",
    "random",
    "nan",
    "inf",
    "neg_inf",
    "huge_1e6",
    "huge_1e17",
    "huge_1e300",
    "exact_zero_diffs",
    "exact_pi_diff",
    "all_equal",
    "float32_rounded",
    "noisy_1e-4",
)

KNOWN = {
    "inconsistent_not_flagged": "bearings that no pose produces (a bearing difference off by pi from every pose's) "
    "give a finite pose that reproduces them only modulo pi, with no NaN (fixed by the "
    "consistency flag of the generated triangulation; the property tests now require 0)",
    "snaps_to_landmark": "a result within 1e-6 x size of a landmark that no check can verify (the bearing to "
    "a landmark is undefined at it): bearings without a truth (one replaced by 1e6 rad, "
    "two set equal) whose circle intersection lands 1e-7..1e-6 x size from a landmark. "
    "Fixed: the relative epsilon (a robot 1e-12 off the circle through a 1e6 m layout "
    "got landmark 2's position) and the landmark clearance of the consistency terms "
    "(tangent circles gave a landmark's position to rounding)",
    "heading_near_landmark_1": "robot within ~1e-5 x scale of landmark 1 (index 0): the heading is computed from "
    "the direction to landmark 1 only and loses eps * scale / distance",
    "ill_conditioned_not_flagged": "the true problem has no significant digit left (|J| * eps * scale above a tenth "
    "of the robot's distance: a robot ~1e6 m from a 10 m layout, or on the line "
    "through collinear landmarks) but |D| > epsilon: a finite pose up to 1e16 m off "
    "instead of NaN (only the returned J / covariance shows it)",
    "near_coincident_layout": "two landmarks between 1e-9 and 1e-6 x the layout's size apart (legal by "
    "COINCIDENT) with bearings that no pose produces, or rounded/noisy ones: a "
    "finite pose that reproduces nothing (or is far outside J's linear regime), not NaN",
    "wrap_rounding": "the floor-mod wrap a - 2 pi ceil((a - pi) / 2 pi) lands in (-pi, pi] only up to its "
    "rounding: wrap_angle(13 pi) = pi + 3.6e-15, and a heading from a bearing of 2e9 rad "
    "can be pi + 9e-8 (accepted here within 8 eps (|bearing| + 4))",
    "huge_bearing_garbage": "bearings beyond ~1e15 rad (spacing of doubles >= 0.1 rad) carry no angle, yet give "
    "a finite pose instead of NaN, with a heading that may not even be wrapped "
    "(wrap_angle(1e16) = 2.0; a heading of 16.0 or 1.5e284 comes out)",
}
HUGE_BEARING = 1e15


def _unit_triangle(rng):
    angle = rng.uniform(0, 2 * np.pi)
    corners = angle + np.array([0.0, 2 * np.pi / 3, 4 * np.pi / 3])
    return np.stack([np.cos(corners), np.sin(corners)], axis=-1)


def layout(kind, rng):
    """Three landmarks (3, 2) of the given kind."""
    if kind == "random":
        return rng.uniform(-10, 10, (3, 2))
    if kind == "equilateral":
        return rng.uniform(0.1, 100) * _unit_triangle(rng) + rng.uniform(-20, 20, 2)
    if kind == "collinear":
        direction = _unit_triangle(rng)[0]
        t = rng.choice([-1.0, 1.0]) * np.sort(rng.uniform(-10, 10, 3))
        return rng.uniform(-5, 5, 2) + t[:, None] * direction
    base = rng.uniform(-10, 10, (3, 2))
    scale = max(1.0, float(np.abs(base).max()))
    i, j = rng.choice(3, 2, replace=False)
    direction = _unit_triangle(rng)[0]
    if kind == "coincident":
        base[j] = base[i]
        return base
    if kind in ("gap_half_threshold", "gap_twice_threshold"):
        factor = 0.5 if kind == "gap_half_threshold" else 2.0
        base[j] = base[i] + factor * 1e-9 * scale * direction
        return base
    if kind == "far_1e6":
        return rng.uniform(-5, 5, (3, 2)) + rng.choice([-1.0, 1.0], 2) * 1e6
    if kind == "huge_1e6":
        return 1e6 * rng.uniform(-1, 1, (3, 2))
    if kind == "tiny_1e-6":
        return 1e-6 * rng.uniform(-1, 1, (3, 2))
    if kind == "integer_grid":
        return rng.integers(-3, 4, (3, 2)).astype(float)
    raise ValueError(kind)


def _extent(landmarks):
    centre = landmarks.mean(axis=0)
    return centre, max(float(np.abs(landmarks - centre).max()), 1e-300)


def robot(kind, landmarks, rng):
    """A robot pose (3,) of the given kind relative to the landmarks."""
    centre, size = _extent(landmarks)
    heading = rng.uniform(-np.pi, np.pi)
    if kind == "inside":
        position = centre + size * rng.uniform(-1, 1, 2)
    elif kind == "outside":
        radius = size * rng.uniform(2, 20)
        angle = rng.uniform(0, 2 * np.pi)
        position = centre + radius * np.array([np.cos(angle), np.sin(angle)])
    elif kind in ("on_circle", "circle_1e-12", "circle_1e-6"):
        with np.errstate(all="ignore"):
            circle_centre, radius = circumcircle(landmarks)
        if not (np.isfinite(circle_centre).all() and radius < 1e3 * size):
            position = centre  # (nearly) collinear or coincident: no usable circle
        else:
            offset = {"on_circle": 0.0, "circle_1e-12": 1e-12, "circle_1e-6": 1e-6}[kind]
            offset *= rng.choice([-1.0, 1.0])
            angle = rng.uniform(0, 2 * np.pi)
            position = circle_centre + radius * (1 + offset) * np.array([np.cos(angle), np.sin(angle)])
    elif kind == "far_1e6":
        angle = rng.uniform(0, 2 * np.pi)
        position = centre + 1e6 * np.array([np.cos(angle), np.sin(angle)])
    elif kind in ("in_line_beyond", "in_line_between"):
        i, j = rng.choice(3, 2, replace=False)
        t = rng.uniform(0.2, 0.8) if kind == "in_line_between" else rng.choice([-1.0, 1.0]) * rng.uniform(1.2, 3)
        position = landmarks[i] + t * (landmarks[j] - landmarks[i])
    elif kind == "near_landmark":
        angle = rng.uniform(0, 2 * np.pi)
        gap = size * 10.0 ** rng.uniform(-9, -3)
        position = landmarks[rng.integers(3)] + gap * np.array([np.cos(angle), np.sin(angle)])
    elif kind == "at_landmark":
        position = landmarks[rng.integers(3)].copy()
    else:
        raise ValueError(kind)
    return np.array([position[0], position[1], heading])


def _at_landmark(pose, landmarks):
    """A robot on a landmark has no bearing to it (atan2(0, 0)): no truth to check."""
    return bool((np.hypot(*(landmarks - pose[:2]).T) == 0).any())


def bearings(mode, landmarks, pose, rng):
    """Bearings (3,), whether ``pose`` is their truth, and how far (rad) they are from
    that pose's exact bearings (0, or the rounding / noise added)."""
    true = bearings_from_pose(pose, landmarks)
    # A robot exactly on a landmark has no bearing to it (atan2(0, 0)), but its position is
    # still the truth: judge accepts the landmark's position there (and J is infinite).
    known = True
    if mode == "consistent":
        return true, known, 0.0
    if mode == "unwrapped":
        return true + 2 * np.pi * rng.integers(-3, 4, 3), known, 0.0
    if mode == "unwrapped_1e6":
        return true + 2 * np.pi * rng.integers(-160_000, 160_001, 3), known, 0.0
    if mode in ("float32_rounded", "noisy_1e-4"):  # a float sensor driver; sensor noise
        if mode == "float32_rounded":
            values = true.astype(np.float32).astype(float)
        else:
            values = true + rng.normal(0.0, 1e-4, 3)
        return values, known, float(np.abs(wrap_angle(values - true)).max())
    if mode == "random":
        return rng.uniform(-np.pi, np.pi, 3), False, 0.0
    if mode in ("nan", "inf", "neg_inf"):
        value = {"nan": np.nan, "inf": np.inf, "neg_inf": -np.inf}[mode]
        out = true.copy()
        out[rng.integers(3)] = value
        return out, False, 0.0
    if mode.startswith("huge_"):
        size = float(mode.split("_")[1])
        out = true.copy()
        out[rng.integers(3)] = rng.choice([-1.0, 1.0]) * size * rng.uniform(1, 1.7)
        return out, False, 0.0
    if mode == "exact_zero_diffs":  # two bearings exactly equal
        out = true.copy()
        i, j = rng.choice(3, 2, replace=False)
        out[j] = out[i]
        return out, False, 0.0
    if mode == "exact_pi_diff":
        out = true.copy()
        i, j = rng.choice(3, 2, replace=False)
        out[j] = wrap_angle(out[i] + np.pi)
        return out, False, 0.0
    if mode == "all_equal":
        return np.full(3, true[0]), False, 0.0
    raise ValueError(mode)


def make_case(layout_kind, robot_kind, bearing_mode, seed):
    """(landmarks (3, 2), bearings (3,), truth pose or None, perturbation (rad))."""
    rng = np.random.default_rng(seed)
    landmarks = layout(layout_kind, rng)
    pose = robot(robot_kind, landmarks, rng)
    values, is_truth, perturbation = bearings(bearing_mode, landmarks, pose, rng)
    return landmarks, values, (pose if is_truth else None), perturbation


TYPICAL = (
    ("random", "equilateral", "integer_grid", "huge_1e6", "far_1e6"),
    ("inside", "outside", "in_line_beyond", "in_line_between"),
    ("consistent", "unwrapped", "unwrapped_1e6", "noisy_1e-4", "float32_rounded"),
)
"""Ordinary kinds, mixed in so that the strict checks of well-conditioned cases run often."""


def batch(rng, n, typical=0.25):
    """n cases over every (layout, robot, bearing mode), a fraction ``typical`` of them
    from TYPICAL, as arrays (for the C driver)."""
    landmarks = np.empty((n, 3, 2))
    values = np.empty((n, 3))
    truths = np.full((n, 3), np.nan)
    perturbations = np.zeros(n)
    kinds = []
    for k in range(n):
        choices = TYPICAL if rng.random() < typical else (LAYOUTS, ROBOTS, BEARINGS)
        kind = tuple(c[rng.integers(len(c))] for c in choices)
        with np.errstate(all="ignore"):
            lm, b, truth, perturbations[k] = make_case(*kind, int(rng.integers(2**62)))
        landmarks[k], values[k] = lm, b
        if truth is not None:
            truths[k] = truth
        kinds.append(kind)
    return landmarks, values, truths, perturbations, kinds


# ---- judging a result ----------------------------------------------------------------


def scale_of(landmarks, values):
    """max(1, largest |coordinate|, largest |bearing|): what rounding is relative to."""
    finite = values[np.isfinite(values)]
    return max(1.0, float(np.abs(landmarks).max()), float(np.abs(finite).max(initial=0.0)))


def _min_distance(position, landmarks):
    return float(np.min(np.hypot(*(landmarks - position).T)))


def _min_gap(landmarks):
    return min(float(np.hypot(*(landmarks[i] - landmarks[(i + 1) % 3]))) for i in range(3))


def jacobian_at(pose, landmarks):
    """J = H^-1 at a true pose (H = d bearings / d pose); inf where H is singular."""
    d = landmarks - pose[:2]
    squared = (d * d).sum(axis=-1)
    with np.errstate(all="ignore"):  # a robot on a landmark: 0/0
        h = np.column_stack([d[:, 1] / squared, -d[:, 0] / squared, -np.ones(3)])
        if not np.isfinite(h).all():
            return np.full((3, 3), np.inf)
        try:
            j = np.linalg.inv(h)
        except np.linalg.LinAlgError:
            return np.full((3, 3), np.inf)
    return j if np.isfinite(j).all() else np.full((3, 3), np.inf)


def judge(landmarks, values, truth, pose, jacobian=None, perturbation=0.0):
    """'nan', 'ok', a KNOWN issue name, or 'WRONG: <why>' for one result row.

    ``truth``: the pose the bearings were computed from (up to ``perturbation`` rad of
    rounding or noise), or None. ``jacobian``: the one returned with the pose, if any (it
    must then be finite too)."""
    landmarks = np.asarray(landmarks, dtype=float)
    values = np.asarray(values, dtype=float)
    pose = np.asarray(pose, dtype=float)
    if np.isnan(pose).all() and (jacobian is None or np.isnan(jacobian).all()):
        return "nan"
    if not np.isfinite(pose).all() or (jacobian is not None and not np.isfinite(jacobian).all()):
        return f"WRONG: partly NaN or infinite result {pose.tolist()}"
    if not np.isfinite(values).all():
        return f"WRONG: finite result {pose.tolist()} from non-finite bearings {values.tolist()}"
    huge = float(np.abs(values).max()) >= HUGE_BEARING
    # (-pi, pi] up to the wrap's own rounding: wrap_angle(13 pi) = pi + 3.6e-15 (see KNOWN)
    if not abs(pose[2]) <= np.pi + 8 * EPS * (float(np.abs(values).max()) + 4):
        return "huge_bearing_garbage" if huge else f"WRONG: heading {pose[2]!r} not wrapped to (-pi, pi]"
    size = scale_of(landmarks, values)
    _, extent = _extent(landmarks)
    at = np.hypot(*(landmarks - pose[:2]).T) <= 1e-6 * extent
    if at.any():
        if truth is not None and np.hypot(*(truth[:2] - pose[:2])) <= 1e-6 * extent:
            return "ok"
        return "snaps_to_landmark"
    if huge:
        return "huge_bearing_garbage"  # whatever came out: no check can hold at that spacing
    if truth is not None:
        j_size = max(1.0, float(np.abs(jacobian_at(truth, landmarks)).max()))
        if not np.isfinite(j_size):
            return "ill_conditioned_not_flagged"  # the truth is exactly singular
        # Rounding through the conditioning, and a perturbation through J (first order,
        # with room for the second-order terms of noisy bearings near the circle).
        tolerance = HEADROOM * EPS * j_size * size + 100.0 * j_size * perturbation
        error = np.abs(pose - truth)
        error[2] = abs(float(wrap_angle(pose[2] - truth[2])))
        if error.max() <= tolerance:
            return "ok"
        centre, _ = _extent(landmarks)
        if tolerance >= 0.1 * max(extent, float(np.hypot(*(truth[:2] - centre)))):
            return "ill_conditioned_not_flagged"
        if perturbation > 0 and _min_gap(landmarks) < 1e-6 * extent:
            return "near_coincident_layout"  # far outside the linear regime of J
        gap = float(np.hypot(*(truth[:2] - landmarks[0])))
        if (
            error[:2].max() <= tolerance
            and error[2] <= HEADROOM * (error[:2].max() + EPS * size) / gap + 100.0 * j_size * perturbation
        ):
            return "heading_near_landmark_1"
        return (
            f"WRONG: pose {pose.tolist()} but the bearings are those of {truth.tolist()} "
            f"(error {error.tolist()}, tolerance {tolerance:.3g})"
        )
    # No truth: the result must reproduce the bearings (modulo pi, see KNOWN).
    j_size = 1.0 if jacobian is None else max(1.0, float(np.abs(jacobian).max()))
    centre, _ = _extent(landmarks)
    if HEADROOM * EPS * j_size * size >= 0.1 * max(extent, float(np.hypot(*(pose[:2] - centre)))):
        return "ill_conditioned_not_flagged"  # no digit left: any far point "reproduces" them
    distance = _min_distance(pose[:2], landmarks)
    seen = bearings_from_pose(pose, landmarks)
    residual = np.abs(wrap_angle(seen - values))
    residual_pi = np.abs(wrap_angle(2.0 * (seen - values)) / 2.0)
    # Bearing rounding (eps * |value|) and the pose's own rounding seen through H ~ 1/d.
    tolerance = HEADROOM * EPS * size * (1.0 + j_size / distance)
    if residual.max() <= tolerance:
        return "ok"
    if residual_pi.max() <= tolerance:
        return "inconsistent_not_flagged"
    if _min_gap(landmarks) < 1e-6 * extent:
        return "near_coincident_layout"
    return (
        f"WRONG: result {pose.tolist()} sees bearings {seen.tolist()}, not {values.tolist()} "
        f"(residual {residual.tolist()}, tolerance {tolerance:.3g})"
    )


def nan_required(landmarks, values):
    """True where the documented rules make the row NaN whatever the geometry: a
    non-finite bearing or two landmarks closer than 1e-9 x max(1 m, largest |coordinate|)."""
    landmarks = np.asarray(landmarks, dtype=float)
    if not np.isfinite(values).all():
        return True
    scale = max(1.0, float(np.abs(landmarks).max()))
    with np.errstate(over="ignore"):
        gaps = [math.hypot(*(landmarks[i] - landmarks[(i + 1) % 3])) for i in range(3)]
    return min(gaps) <= 1e-9 * scale


def pose_error_wrapped(estimate, truth):
    """estimate - truth with the heading difference wrapped to (-pi, pi]."""
    error = np.asarray(estimate, dtype=float) - np.asarray(truth, dtype=float)
    error[..., 2] = wrap_angle(error[..., 2])
    return error


def compose(pose, delta):
    """pose (+) delta: the body-frame displacement delta applied to pose (heading wrapped)."""
    x, y, psi = pose
    dx, dy, dpsi = delta
    return np.array(
        [
            x + math.cos(psi) * dx - math.sin(psi) * dy,
            y + math.sin(psi) * dx + math.cos(psi) * dy,
            float(wrap_angle(psi + dpsi)),
        ]
    )


def same_result(landmarks, values, a, b, jacobian):
    """Two implementations' finite poses for the same row agree to the rounding bound:
    position within HEADROOM eps |J| scale, heading also allowing for its conditioning
    near landmark 1 (eps scale / distance)."""
    size = scale_of(landmarks, values)
    tolerance = HEADROOM * EPS * max(1.0, float(np.abs(jacobian).max())) * size
    error = np.abs(pose_error_wrapped(a, b))
    gap = max(float(np.hypot(*(np.asarray(a)[:2] - landmarks[0]))), 1e-300)
    return error[:2].max() <= tolerance and error[2] <= tolerance + HEADROOM * EPS * size * max(1.0, size) / gap


def well_conditioned(landmarks, truth, values):
    """Cases that must come out 'ok' (no NaN, no known issue): a known truth, a layout
    with no two landmarks closer than 5 % of its size and not flat, the robot 5 % of the
    radius off the circle, 5 % of the size from every landmark, within 10 sizes, |D| above
    1000 epsilon·ℓ², |J| <= 1e4 and bearings below 1e7 rad."""
    if truth is None or not np.isfinite(values).all() or np.abs(values).max() > 1e7:
        return False
    centre, size = _extent(landmarks)
    if _min_gap(landmarks) < 0.05 * size:
        return False
    with np.errstate(all="ignore"):
        circle_centre, radius = circumcircle(landmarks)
    if not (np.isfinite(radius) and radius < 20 * size):
        return False  # flat layouts
    position = truth[:2]
    if abs(np.hypot(*(position - circle_centre)) - radius) < 0.05 * radius:
        return False
    if np.hypot(*(landmarks - position).T).min() < 0.05 * size or np.hypot(*(position - centre)) > 10 * size:
        return False
    if not reliability(values, landmarks) * layout_scale(landmarks) * DEFAULT_EPSILON < 1e-3:  # |D| >> ε·ℓ²
        return False
    return float(np.abs(jacobian_at(truth, landmarks)).max()) <= 1e4
