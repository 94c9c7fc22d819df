"""Plain NumPy ToTal: the published formulas (docs/mathematics.md, "ToTal, the published
form") vectorized in the obvious way.

The NumPy baseline of the benchmark. Bearings (n, 3), landmarks (3, 2) shared by every
row; the whole batch at once, no chunking, no input checks. cot is 1/tan clamped to ±1e8
as in the published code; one division by D; the heading wrapped to (−π, π].
"""

import numpy as np

COT_MAX = 1e8


def total_numpy(bearings, landmarks):
    """Poses (n, 3) by ToTal."""
    (x1, y1), (x2, y2), (x3, y3) = np.asarray(landmarks, dtype=float)
    t1, t2, t3 = bearings[:, 0], bearings[:, 1], bearings[:, 2]
    x1p, y1p, x3p, y3p = x1 - x2, y1 - y2, x3 - x2, y3 - y2
    with np.errstate(divide="ignore", invalid="ignore"):
        t12 = np.clip(1.0 / np.tan(t2 - t1), -COT_MAX, COT_MAX)
        t23 = np.clip(1.0 / np.tan(t3 - t2), -COT_MAX, COT_MAX)
        t31 = np.clip((1.0 - t12 * t23) / (t12 + t23), -COT_MAX, COT_MAX)
        x12, y12 = x1p + t12 * y1p, y1p - t12 * x1p
        x23, y23 = x3p - t23 * y3p, y3p + t23 * x3p
        x31 = (x3p + x1p) + t31 * (y3p - y1p)
        y31 = (y3p + y1p) - t31 * (x3p - x1p)
        k31 = (x1p * x3p + y1p * y3p) + t31 * (x1p * y3p - x3p * y1p)
        d = (x12 - x23) * (y23 - y31) - (y12 - y23) * (x23 - x31)
        k = k31 / d
        x = x2 + k * (y12 - y23)
        y = y2 + k * (x23 - x12)
        heading = np.arctan2(y1 - y, x1 - x) - t1
        heading = heading - 2.0 * np.pi * np.ceil((heading - np.pi) / (2.0 * np.pi))
    return np.stack([x, y, heading], axis=-1)
