"""The verdict on a run: did the localizer track the log it was given? (docs/localize.md)

    tracked share  = odom rows with a pose (tracking) / odom rows
    accepted share = detections accepted or associated / detections (bearing rows)

A run passes when both reach [verdict] min_tracked and min_accepted. A failed run names
its likely cause from the log alone (never the truth): no rows, no odom rows, no
detections, bearings beyond 2π (degrees), else a map that does not match the detections
or bearings of the other sign (a mirrored sensor or a wrong [sensor] mount yaw).
"""

import math


def verdict(counts, tracked_rows, largest_bearing, config):
    """{"tracked_share", "accepted_share", "passed", "reason"} of a finished run: counts the
    localizer's counts, tracked_rows the trajectory rows with a pose, largest_bearing the
    largest |bearing| read (rad; 0 without detections), config a VerdictConfig. reason is
    None for a passed run, else one line."""
    odom, detections = counts["odom_rows"], counts["bearing_rows"]
    tracked = tracked_rows / odom if odom else 0.0
    accepted = counts["accepted"] / detections if detections else 0.0
    result = {"tracked_share": tracked, "accepted_share": accepted, "passed": True, "reason": None}
    if tracked >= config.min_tracked and accepted >= config.min_accepted:
        return result
    shares = (
        f"tracked {100 * tracked:.1f} % of {odom} odom rows (min_tracked {100 * config.min_tracked:g} %), "
        f"accepted {100 * accepted:.1f} % of {detections} detections (min_accepted {100 * config.min_accepted:g} %)"
    )
    result["passed"] = False
    result["reason"] = f"{shares}; likely cause: {_cause(odom, detections, largest_bearing)}"
    return result


def _cause(odom, detections, largest_bearing):
    if not odom and not detections:
        return "the log has no rows"
    if not odom:
        return "the log has no odom rows (only bearings)"
    if not detections:
        return "the log has no detections (only odometry)"
    if largest_bearing > 2.0 * math.pi:
        return f"bearings in degrees (the largest |bearing| is {largest_bearing:.6g})"
    return (
        "a map (LANDMARKS.csv) that does not match the detections, or bearings of the other sign "
        "(a mirrored sensor, a wrong [sensor] mount yaw)"
    )
