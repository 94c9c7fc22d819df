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


CHUNK = 8192
"""Rows per chunk of total_numpy_chunked: the runtime's chunk (runtime/triangulation.py)."""


def total_numpy_chunked(bearings, landmarks, chunk=CHUNK):
    """Poses (n, 3) by ToTal, the same operations as total_numpy in the same order (so the
    same bits), evaluated as the runtime evaluates its kernels: chunks of ``chunk`` rows,
    each operation one ufunc call into a workspace allocated once and reused by every
    chunk, the layout's constants as 0-d arrays. The like-for-like NumPy baseline: a ratio
    to it compares the models, not the memory traffic of 10^6-row temporaries."""
    (x1, y1), (x2, y2), (x3, y3) = np.asarray(landmarks, dtype=float)
    const = {
        name: np.array(value)
        for name, value in dict(
            x1p=x1 - x2, y1p=y1 - y2, x3p=x3 - x2, y3p=y3 - y2, x1=x1, y1=y1, x2=x2, y2=y2, cot_max=COT_MAX
        ).items()
    }
    x1p, y1p, x3p, y3p = const["x1p"], const["y1p"], const["x3p"], const["y3p"]
    sx13, sy13 = np.array(x3p + x1p), np.array(y3p + y1p)
    dy31, dx31 = np.array(y3p - y1p), np.array(x3p - x1p)
    k_dot, k_cross = np.array(x1p * x3p + y1p * y3p), np.array(x1p * y3p - x3p * y1p)
    top, bottom = const["cot_max"], np.array(-COT_MAX)
    one, pi, two_pi = np.array(1.0), np.array(np.pi), np.array(2.0 * np.pi)
    n = len(bearings)
    poses = np.empty((n, 3))
    m = min(chunk, n)
    t12, t23, t31, x12, y12, x23, y23, x31, y31, k, a, b = np.empty((12, m))
    add, sub, mul, div, clip, tan = np.add, np.subtract, np.multiply, np.divide, np.clip, np.tan
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for start in range(0, n, chunk):
            stop = min(start + chunk, n)
            rows = stop - start
            if rows != m:
                t12, t23, t31, x12, y12, x23, y23, x31, y31, k, a, b = (
                    v[:rows] for v in (t12, t23, t31, x12, y12, x23, y23, x31, y31, k, a, b)
                )
            block = bearings[start:stop]
            th1, th2, th3 = block[:, 0], block[:, 1], block[:, 2]
            sub(th2, th1, t12)
            tan(t12, t12)
            div(one, t12, t12)
            clip(t12, bottom, top, t12)
            sub(th3, th2, t23)
            tan(t23, t23)
            div(one, t23, t23)
            clip(t23, bottom, top, t23)
            mul(t12, t23, a)
            sub(one, a, a)
            add(t12, t23, b)
            div(a, b, t31)
            clip(t31, bottom, top, t31)
            mul(t12, y1p, x12)
            add(x1p, x12, x12)
            mul(t12, x1p, y12)
            sub(y1p, y12, y12)
            mul(t23, y3p, x23)
            sub(x3p, x23, x23)
            mul(t23, x3p, y23)
            add(y3p, y23, y23)
            mul(t31, dy31, x31)
            add(sx13, x31, x31)
            mul(t31, dx31, y31)
            sub(sy13, y31, y31)
            mul(t31, k_cross, k)
            add(k_dot, k, k)  # k31
            sub(x12, x23, a)
            sub(y23, y31, b)
            mul(a, b, a)
            sub(y12, y23, b)
            sub(x23, x31, x31)
            mul(b, x31, x31)
            sub(a, x31, a)  # d
            div(k, a, k)
            out = poses[start:stop]
            sub(y12, y23, a)
            mul(k, a, a)
            add(const["x2"], a, out[:, 0])  # x
            sub(x23, x12, b)
            mul(k, b, b)
            add(const["y2"], b, out[:, 1])  # y
            sub(const["y1"], out[:, 1], a)
            sub(const["x1"], out[:, 0], b)
            np.arctan2(a, b, a)
            sub(a, th1, a)  # heading
            sub(a, pi, b)
            div(b, two_pi, b)
            np.ceil(b, b)
            mul(two_pi, b, b)
            sub(a, b, out[:, 2])
    return poses
