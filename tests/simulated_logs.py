"""Simulated logs with what real logs have (MRCLAM run 6): a sensor mounted off the robot's
centre, odometry that leads the motion by a delay, a camera's ±32° field of view and
heavy-tailed bearing noise; for the localizer's tests and `anglestate evaluate`'s.

The truth is in closed form, from outside the localizer: the robot drives a figure eight,
x = 2 sin(w t), y = 1.5 sin(2 w t), heading along its velocity (never zero), so its speed
and turn rate change all the time (on a constant twist a delay would change nothing). An
odom row stamped t holds the true motion over (t − dt + delay, t + delay] (the commands lead
the motion: MRCLAM's 0.2 s) with Gaussian noise of the localizer's own [odometry] model.
Every 0.2 s the camera takes an image of the landmarks within its field of view and range,
each seen with probability 0.8, its bearing from the sensor's true pose (robot ⊕ mount)
plus Student-t noise (3 degrees of freedom; standard deviation √3 × SIGMA), or with
probability GROSS a gross error uniform in ±0.3 rad (a reflection, a misread marker).
"""

import numpy as np

from anglestate.logs import events as ev
from anglestate.runtime import se2
from anglestate.runtime.localizer import LocalizerConfig, OdometryNoise
from anglestate.runtime.triangulation import wrap_angle

LANDMARKS = np.array(
    [
        [4.2, 0.3],
        [3.1, 3.3],
        [0.8, 3.9],
        [-1.6, 3.5],
        [-3.9, 2.2],
        [-4.4, -0.6],
        [-3.0, -3.4],
        [-0.4, -3.8],
        [1.9, -3.6],
        [4.0, -2.5],
        [0.2, 0.9],
        [-0.3, -1.1],
    ]
)
IDS = list(range(6, 6 + len(LANDMARKS)))
MOUNT = (0.25, -0.10, 0.30)
"""x, y (m), yaw (rad) of the camera on the robot."""
FIELD_OF_VIEW = 1.117
"""rad: ±32°."""
SENSOR_RANGE = (0.3, 8.0)
DELAY = 0.2
"""s: the odometry leads the motion by this much."""
SIGMA = 0.004
"""rad: the scale of the Student-t bearing noise."""
GROSS = 0.02
"""The share of detections with a gross bearing error."""
W = 0.2
"""rad/s: the figure eight's angular frequency (one lap in 31.4 s)."""
CONFIG = LocalizerConfig.from_dict(
    {
        "filter": {"type": "pose", "bearing_sigma": 2.0 * SIGMA, "latency": 0.5},
        "odometry": {"along": 2e-4, "cross": 1e-4, "heading": 4e-4, "heading_per_second": 1e-5, "delay": DELAY},
        "sensor": {"mount": list(MOUNT), "range": list(SENSOR_RANGE), "field_of_view": FIELD_OF_VIEW},
    }
)
"""The log's own configuration: its noise, mount, view and delay, no [initial]."""


def truth(t):
    """The true pose (…, 3) at time(s) t on the figure eight."""
    t = np.asarray(t, dtype=float)
    x, y = 2.0 * np.sin(W * t), 1.5 * np.sin(2.0 * W * t)
    vx, vy = 2.0 * W * np.cos(W * t), 3.0 * W * np.cos(2.0 * W * t)
    return np.stack([x, y, np.arctan2(vy, vx)], axis=-1)


def bearings_in_view(pose, mount=MOUNT, landmarks=LANDMARKS):
    """(indices, bearings in the sensor frame) of the landmarks the sensor at robot pose
    ``pose`` with ``mount`` sees (field of view and range)."""
    sensor = se2.compose(np.asarray(pose, dtype=float), np.asarray(mount, dtype=float))
    offset = landmarks - sensor[:2]
    bearings = wrap_angle(np.arctan2(offset[:, 1], offset[:, 0]) - sensor[2])
    distance = np.hypot(offset[:, 0], offset[:, 1])
    seen = (np.abs(bearings) <= FIELD_OF_VIEW / 2) & (distance >= SENSOR_RANGE[0]) & (distance <= SENSOR_RANGE[1])
    return np.flatnonzero(seen), bearings[seen]


def simulate(seed, duration=60.0, delay=DELAY, ids=True, odom_rate=50.0, image_every=0.2, odometry=None):
    """(rows in time order, truth times, truth poses): odom rows at odom_rate leading the
    motion by ``delay``, images every ``image_every`` s; ``ids`` False leaves every
    detection unidentified; ``odometry`` the [odometry] table of the noise (CONFIG's)."""
    rng = np.random.default_rng(seed)
    noise = OdometryNoise(CONFIG.odometry if odometry is None else odometry)
    times = np.arange(0.0, duration + 1e-9, 1.0 / odom_rate)
    rows = [ev.OdomRow(0.0, 0.0, 0.0, 0.0)]
    for a, b in zip(times[:-1], times[1:]):
        true = se2.between(truth(a + delay), truth(b + delay))
        covariance = noise.covariance(se2.log(true), b - a)
        rows.append(ev.OdomRow(float(b), *map(float, true + rng.multivariate_normal(np.zeros(3), covariance))))
    for t in np.arange(0.05, duration, image_every):
        indices, bearings = bearings_in_view(truth(t))
        for k, bearing in zip(indices, bearings):
            if rng.random() < 0.8:
                error = SIGMA * rng.standard_t(3) if rng.random() >= GROSS else rng.uniform(-0.3, 0.3)
                z = wrap_angle(bearing + error)
                rows.append(ev.BearingRow(float(t), IDS[k] if ids else None, float(z)))
    rows.sort(key=lambda r: (r.t, isinstance(r, ev.OdomRow)))
    return rows, times, truth(times)


def write_case(folder, seed, **options):
    """A converted log as `anglestate convert` writes it: EVENTS.csv, LANDMARKS.csv,
    TRUTH.csv in ``folder`` (created); returns the folder."""
    folder.mkdir(parents=True, exist_ok=True)
    rows, times, poses = simulate(seed, **options)
    ev.write_events(folder / "EVENTS.csv", rows)
    ev.write_landmarks(folder / "LANDMARKS.csv", IDS, LANDMARKS)
    ev.write_truth(folder / "TRUTH.csv", times, poses)
    return folder


def config_toml(config=CONFIG):
    """CONFIG.toml text of a configuration (its [initial] left out)."""
    lines = []
    for table, keys in config.to_dict().items():
        if keys is None:
            continue
        lines.append(f"[{table}]")
        for key, value in keys.items():
            lines.append(f"{key} = {_toml(value)}")
    return "\n".join(lines) + "\n"


def _toml(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list):
        return "[" + ", ".join(repr(float(v)) for v in value) + "]"
    return repr(value)
