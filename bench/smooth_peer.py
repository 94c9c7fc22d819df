"""The smoother's peer: a batch factor graph over the same recorded steps, solved by GTSAM 4.3
(the ``smooth-peer`` extra: ``pip install -e ".[smooth-peer]"``), Levenberg–Marquardt.

The same models, inputs and noise as runtime.smoother (a StepLog of a Localizer made with
smooth=True): one Pose2 per entry; between consecutive entries of a segment a
BetweenFactorPose2 of the recorded Δ_i taken to the smoothed calibration states c^s
(Δ_i + D_i (c^s − c_i), the smoother's own first order; GTSAM has no speed-law factor, so c
is held at the smoother's estimate) with Σ_i carried into the relative pose's tangent
(R(Δψ)ᵀ on x, y) and a floor of FLOOR on its diagonal (a still robot's Σ is singular); a
PriorFactorPose2 of each segment's first state and covariance (in Pose2's body-frame
tangent); a BearingFactor2D per fused detection to its landmark, pinned by a prior of
LANDMARK_SIGMA, with the detection's variance. No robust kernel (the filter's Gaussian
model). LM starts from the RTS-smoothed poses. The sensor must sit at the robot's centre
(BearingFactor2D has no mount).
"""

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

FLOOR = 1e-12
"""m², rad² added to the diagonal of each odometry step's covariance."""
LANDMARK_SIGMA = 1e-6
"""m: the pin of a known landmark."""


def available():
    """None when gtsam imports, else the reason."""
    try:
        import gtsam  # noqa: F401
    except ImportError as error:
        return f"gtsam is not installed (pip install -e '.[smooth-peer]'): {error}"
    return None


def _rotation(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def solve(log, smoothed, max_iterations=100):
    """(poses (n, 3) per entry of the StepLog, seconds, LM iterations, final error) of the
    batch over every segment; smoothed: runtime.smoother.rts(log)'s states (the start and
    the calibration states)."""
    import gtsam

    if any(log.mount):
        raise ValueError(f"the GTSAM peer takes a sensor at the robot's centre, got mount {log.mount}")
    X = gtsam.symbol_shorthand.X
    L = gtsam.symbol_shorthand.L
    started = time.perf_counter()
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    n = len(log)
    state, count, last = log.states(), log.count, log.last
    for i in range(n):
        values.insert(X(i), gtsam.Pose2(*smoothed[i, :3]))
    first = np.ones(n, bool)
    first[1:] = last[:-1]
    for i in np.flatnonzero(first):
        rotation = _rotation(state[i, 2])
        covariance = rotation.T @ log.pose_covariance[i] @ rotation
        graph.add(
            gtsam.PriorFactorPose2(
                X(int(i)), gtsam.Pose2(*state[i, :3]), gtsam.noiseModel.Gaussian.Covariance(covariance)
            )
        )
    floor = np.eye(3) * FLOOR
    for i in np.flatnonzero(~last):
        k = int(count[i])
        delta = log.delta[i] + log.jacobian[i, :, :k] @ (smoothed[i, 3 : 3 + k] - state[i, 3 : 3 + k])
        rotation = _rotation(delta[2])
        covariance = rotation.T @ log.sigma[i] @ rotation + floor
        graph.add(
            gtsam.BetweenFactorPose2(
                X(int(i)), X(int(i) + 1), gtsam.Pose2(*delta), gtsam.noiseModel.Gaussian.Covariance(covariance)
            )
        )
    landmarks = {}
    pin = gtsam.noiseModel.Isotropic.Sigma(2, LANDMARK_SIGMA)
    for entry, xy, bearing, variance in zip(log.entry, log.landmark, log.bearing, log.variance):
        key = (float(xy[0]), float(xy[1]))
        if key not in landmarks:
            landmarks[key] = L(len(landmarks))
            values.insert(landmarks[key], gtsam.Point2(*key))
            graph.add(gtsam.PriorFactorPoint2(landmarks[key], gtsam.Point2(*key), pin))
        noise = gtsam.noiseModel.Isotropic.Sigma(1, math.sqrt(variance))
        graph.add(gtsam.BearingFactor2D(X(int(entry)), landmarks[key], gtsam.Rot2(float(bearing)), noise))
    parameters = gtsam.LevenbergMarquardtParams()
    parameters.setMaxIterations(max_iterations)
    parameters.setRelativeErrorTol(1e-6)
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values, parameters)
    result = optimizer.optimize()
    poses = np.array([[p.x(), p.y(), p.theta()] for p in (result.atPose2(X(i)) for i in range(n))])
    return poses, time.perf_counter() - started, optimizer.iterations(), graph.error(result)


def run_case(folder, config_path=None, max_iterations=100):
    """A converted log (folder with EVENTS.csv, LANDMARKS.csv, TRUTH.csv, as `anglestate
    convert` writes it) through the localizer with smooth=True, then RTS and this batch over
    the same recorded steps: {"filter"|"RTS"|"GTSAM LM": truth metrics (the peer's without
    NEES: it computes no marginals)}, with the entries, the RTS pass's and the peer's seconds
    and the peer's iterations and final error."""
    from ..logs import events as ev
    from ..runtime.localizer import Localizer, LocalizerConfig, errors_against_truth
    from ..runtime.localizer import run as run_log
    from ..runtime.smoother import rts

    folder = Path(folder)
    ids, xy = ev.read_landmarks(folder / "LANDMARKS.csv")
    truth = ev.read_truth(folder / "TRUTH.csv")
    config = LocalizerConfig.from_toml(config_path) if config_path else LocalizerConfig()
    localizer = Localizer(xy, ids, config, smooth=True)
    run_log(localizer, ev.read_events(folder / "EVENTS.csv"))
    smoothing = localizer.smoothing
    smoothing.finish()
    started = time.perf_counter()
    states, covariances = rts(smoothing.log)
    rts_seconds = time.perf_counter() - started
    poses, seconds, iterations, error = solve(smoothing.log, states, max_iterations)
    peer = [
        (t, p, None if p is None else np.eye(3), m)
        for t, p, _, m in smoothing.trajectory(localizer.trajectory, poses, None)
    ]
    result = {
        "filter": errors_against_truth(localizer.trajectory, *truth)[0],
        "RTS": errors_against_truth(smoothing.trajectory(localizer.trajectory, states, covariances), *truth)[0],
        "GTSAM LM": {
            key: value for key, value in errors_against_truth(peer, *truth)[0].items() if not key.startswith("nees")
        },
    }
    result.update(
        entries=len(smoothing.log),
        detections=len(smoothing.log.entry),
        rts_seconds=rts_seconds,
        peer_seconds=seconds,
        peer_iterations=iterations,
        peer_error=error,
    )
    return result


def main(argv=None):
    """python -m anglestate.bench.smooth_peer CASE_DIR [CONFIG.toml]: run_case's JSON on stdout."""
    arguments = sys.argv[1:] if argv is None else argv
    if not 1 <= len(arguments) <= 2:
        print("usage: python -m anglestate.bench.smooth_peer CASE_DIR [CONFIG.toml]", file=sys.stderr)
        return 2
    reason = available()
    if reason is not None:
        print(f"smooth_peer: {reason}", file=sys.stderr)
        return 2
    print(json.dumps(run_case(*arguments), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
