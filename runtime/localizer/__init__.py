"""A time-stamped localizer over either filter (issue #13): odometry rows and detections
with their own time stamps, late detections, unidentified reflectors, start-up and recovery
(docs/localize.md). NumPy only. Its parts, each a module:

    rows            OdomRow, BearingRow: what it takes
    config          LocalizerConfig: [filter] [odometry] [sensor] [association] [initial],
                    every default and check (from_toml, from_dict)
    event_queue     EventQueue: rows checked (bad rows), buffered, released in time order
    interval        OdometryNoise, IntervalSplitter: each odom interval cut at its detections
    window          StartWindow: dead reckoning and the latest detections
    associator      Associator: which landmark a detection saw, fused into a filter
    initializer     Initializer: filters built at a start; the start with ids
    search          HypothesisSearch: the start-up without ids (candidates, each its filter)
    monitor         TrackMonitor: when the track is lost
    recorder        Recorder: trajectory, counts, events, decisions, summary
    localizer       Localizer: the parts composed
    replay, scoring run(localizer, rows); errors_against_truth
    verdict         verdict: did the run track its log (tracked and accepted shares)

Who calls whom, per row:

    add_odometry, add_bearing ─▶ EventQueue ─(time order)─▶ Localizer._odometry ─▶ IntervalSplitter
    IntervalSplitter ─▶ Localizer._move: StartWindow.move, the track's filter._predict_floats,
                                         HypothesisSearch.predict (every candidate's filter)
                     ─▶ Localizer._detection: StartWindow.add, then
          tracking:  Associator.associate (fuses) ─▶ TrackMonitor.observe (lost: the track dropped)
          searching: HypothesisSearch.verify (adopt its best) or Initializer.due ─▶
                     Initializer.with_ids (start) | HypothesisSearch.spawn (new candidates)
    after each odom row: Recorder.row; every count, event and decision: Recorder
"""

from .config import (
    AssociationConfig,
    ConfigError,
    FilterConfig,
    InitialConfig,
    LocalizerConfig,
    OdometryConfig,
    SensorConfig,
    VerdictConfig,
)
from .event_queue import LocalizerError
from .interval import OdometryNoise, split_interval
from .localizer import Localizer
from .recorder import SEARCHING, TRACKING
from .replay import run
from .rows import BearingRow, OdomRow
from .scoring import errors_against_truth
from .verdict import verdict

__all__ = [
    "SEARCHING",
    "TRACKING",
    "AssociationConfig",
    "BearingRow",
    "ConfigError",
    "FilterConfig",
    "InitialConfig",
    "Localizer",
    "LocalizerConfig",
    "LocalizerError",
    "OdomRow",
    "OdometryConfig",
    "OdometryNoise",
    "SensorConfig",
    "VerdictConfig",
    "errors_against_truth",
    "run",
    "split_interval",
    "verdict",
]
