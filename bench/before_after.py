"""`python -m anglestate.bench.before_after EVENTS.csv LANDMARKS.csv CONFIG.toml`: today's
angular-state filter beside the hand-written one of bench/baseline.BASELINE_FILTERS on the
calls a `localize` run makes on a real log.

The log is localized once (Python backend) with every filter call recorded; the calls are
then replayed on the hand-written filter and on today's, in lockstep, and again on today's
with the start's x moved by one ulp. It prints how far the two filters' covariances part
(relative to their largest entry, with the condition number there) and how far the robot
positions part over the run: old against new, and new against new with the one-ulp start,
the run's own sensitivity to rounding (docs/measurements.md, "Issue 23: before and after").
"""

import argparse

import numpy as np

from . import baseline


def record_calls(events, landmarks, config):
    """[("init", args, kwargs) | ("predict", Δ, Σ) | ("update", args, kwargs)] of the
    angular filter in `anglestate localize` on the log (Python backend)."""
    from ..logs import events as ev
    from ..runtime import filters
    from ..runtime import localizer as lz

    calls = []
    cls = filters.AngularStateEKF
    originals = cls.__init__, cls._predict_floats, cls.update

    def init(self, *args, **kwargs):
        calls.append(("init", args, dict(kwargs)))
        originals[0](self, *args, **kwargs)

    def predict(self, delta, sigma):
        calls.append(("predict", list(delta), list(sigma)))
        return originals[1](self, delta, sigma)

    def update(self, *args, **kwargs):
        calls.append(("update", args, kwargs))
        return originals[2](self, *args, **kwargs)

    ids, xy = ev.read_landmarks(landmarks)
    settings = lz.LocalizerConfig.from_toml(config).updated({"filter": {"type": "angular", "backend": "python"}})
    cls.__init__, cls._predict_floats, cls.update = init, predict, update
    try:
        lz.run(lz.Localizer(xy, ids, settings), ev.read_events(events), None)
    finally:
        cls.__init__, cls._predict_floats, cls.update = originals
    return calls


def replay(module, calls, ulp=False):
    """The positions after every update of the calls on ``module``'s AngularStateEKF (Python
    backend), and the filter itself; ulp: the start's x one ulp larger."""
    kind, args, kwargs = calls[0]
    if kind != "init" or any(call[0] == "init" for call in calls[1:]):
        raise ValueError("the log needs exactly one start for a lockstep replay")
    args = list(args)
    if ulp:
        args[1] = np.array(args[1], dtype=float)
        args[1][0] = np.nextafter(args[1][0], np.inf)
    ekf = module.AngularStateEKF(*args, **{**kwargs, "backend": "python"})
    yield ekf
    for kind, a, b in calls[1:]:
        if kind == "predict":
            ekf.predict(np.array(a), np.array(b).reshape(3, 3))
        else:
            ekf.update(*a, **b)
            yield ekf


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m anglestate.bench.before_after", description=__doc__.split("\n")[0])
    parser.add_argument("events")
    parser.add_argument("landmarks")
    parser.add_argument("config")
    args = parser.parse_args(argv)
    from ..runtime import filters

    calls = record_calls(args.events, args.landmarks, args.config)
    print(f"{len(calls)} filter calls")
    with baseline.baseline_runtime() as old:
        worst, positions = 0.0, {"old": [], "new": [], "new, 1 ulp": []}
        runs = zip(replay(old, calls), replay(filters, calls), replay(filters, calls, ulp=True))
        for step, (a, b, c) in enumerate(runs):
            pa, pb = a.bearing_covariance, b.bearing_covariance
            part = float(np.abs(pa - pb).max() / np.abs(pa).max())
            if part > 10 * worst and part > 1e-14:
                worst = part
                eigenvalues = np.linalg.eigvalsh(pa)
                print(
                    f"update {step}: covariances part by {part:.2e} of their largest entry; "
                    f"condition {eigenvalues[-1] / max(eigenvalues[0], 1e-300):.2e}"
                )
            for name, ekf in zip(positions, (a, b, c)):
                positions[name].append(ekf.pose_and_covariance()[0][:2])
    old_new = np.abs(np.array(positions["old"]) - np.array(positions["new"])).max()
    ulp_new = np.abs(np.array(positions["new, 1 ulp"]) - np.array(positions["new"])).max()
    print(f"largest position difference, hand-written against today's: {old_new:.3g} m")
    print(f"largest position difference, today's against today's from a start one ulp away: {ulp_new:.3g} m")


if __name__ == "__main__":
    main()
