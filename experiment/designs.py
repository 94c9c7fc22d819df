"""The angular-state designs over n landmarks, side by side on the same seeded runs.

* ``triplet``: AngularStateEKF, the state is the bearings of a basis of three landmarks,
  switched by geometry (the default);
* ``all``: AllBearingsEKF, the state is every landmark's bearing (n × n);
* ``pose``: PoseEKF, the reference.

Per design: position and heading RMSE over the scored ticks, the mean NEES, the fraction
of ticks whose NEES averaged over the runs is inside its 95 % band, the process time per
odometry tick, basis switches and runs lost. docs/angular-state-n.md records the table.

    python -m anglestate.experiment.designs [SCENARIO ...] [--runs N]
"""

import argparse
import time

import numpy as np

from ..runtime.all_bearings import AllBearingsEKF
from ..runtime.consistency import nees_bounds
from ..runtime.filters import AngularStateEKF, PoseEKF
from ..runtime.triangulation import wrap_angle
from .comparison import _filter_track, _nees
from .scenario import embedded_scenario
from .simulator import simulate_run

DESIGNS = {"triplet": AngularStateEKF, "all": AllBearingsEKF, "pose": PoseEKF}


class _Counting:
    """Wraps a filter class to keep the last instance (for its basis switches)."""

    def __init__(self, cls):
        self.cls, self.last = cls, None

    def __call__(self, *args, **kwargs):
        self.last = self.cls(*args, **kwargs)
        return self.last


def compare(scenario, runs):
    """{design: figures} over ``runs`` seeded runs of the scenario."""
    errors = {d: [] for d in DESIGNS}
    nees = {d: [] for d in DESIGNS}
    seconds = dict.fromkeys(DESIGNS, 0.0)
    switches = dict.fromkeys(DESIGNS, 0)
    ticks = 0
    for index in range(runs):
        run = simulate_run(scenario, index)
        ticks += len(run.deltas)
        for design, cls in DESIGNS.items():
            counting = _Counting(cls)
            start = time.process_time()
            track = _filter_track(counting, scenario, run)
            seconds[design] += time.process_time() - start
            switches[design] += getattr(counting.last, "switches", 0)
            error = track.poses - run.true_poses
            error[:, 2] = wrap_angle(error[:, 2])
            errors[design].append(error)
            nees[design].append(_nees(error, track.covariances))
    warmup = int(np.ceil(scenario.odometry_rate / scenario.sensor_rate)) + 1
    low, high = nees_bounds(runs, 3)
    table = {}
    for design in DESIGNS:
        error = np.array(errors[design])[:, warmup:]
        lost = int(np.isnan(error[..., 0]).any(axis=1).sum())
        position = np.hypot(error[..., 0], error[..., 1])
        mean_nees = np.nanmean(np.array(nees[design])[:, warmup:], axis=0)
        table[design] = {
            "position_rmse_m": float(np.sqrt(np.nanmean(position**2))),
            "heading_rmse_rad": float(np.sqrt(np.nanmean(error[..., 2] ** 2))),
            "nees_mean": float(np.nanmean(mean_nees)),
            "nees_inside_band": float(np.mean((mean_nees >= low) & (mean_nees <= high))),
            "us_per_tick": 1e6 * seconds[design] / ticks,
            "switches": switches[design],
            "lost": lost,
        }
    return table


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m anglestate.experiment.designs", description=__doc__.split("\n")[0])
    parser.add_argument("scenarios", nargs="*", default=["warehouse", "camera", "default"])
    parser.add_argument("--runs", type=int, default=20)
    args = parser.parse_args(argv)
    print("| scenario | design | pos RMSE (mm) | head RMSE (mrad) | NEES mean | in band | µs/tick | switches | lost |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.scenarios:
        for design, row in compare(embedded_scenario(name), args.runs).items():
            print(
                f"| {name} | {design} | {1e3 * row['position_rmse_m']:.3f} | {1e3 * row['heading_rmse_rad']:.3f} | "
                f"{row['nees_mean']:.2f} | {row['nees_inside_band']:.3f} | {row['us_per_tick']:.0f} | "
                f"{row['switches']} | {row['lost']} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
