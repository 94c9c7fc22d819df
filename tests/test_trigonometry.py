"""The generated code's own sin, cos and atan2 (derive/trigonometry.py): accuracy against
mpmath in the C double and float builds, bit-identity between C and the NumPy helpers
(_sin_cos, _atan2, array and scalar paths), and libm's special values."""

import ctypes
import math
import subprocess
from pathlib import Path

import mpmath as mp
import numpy as np
import pytest
from cbuild import STRICT_FLAGS, build_shared

from anglestate.generated.py._helpers import _atan2, _sin_cos, _sin_cos_tangent, _wrap_angle

mp.mp.prec = 120

SHIM = Path(__file__).resolve().parent / "c" / "trigonometry_shim.c"
"""The generated functions over arrays of doubles, called through ctypes."""

BUILDS = {
    "double": (),
    "float": ("ANGLESTATE_USE_FLOAT",),
    "double, conversion rounding": ("ANGLESTATE_ROUND_BY_CONVERSION",),
    "float, conversion rounding": ("ANGLESTATE_USE_FLOAT", "ANGLESTATE_ROUND_BY_CONVERSION"),
}


@pytest.fixture(scope="module")
def shims(tmp_path_factory):
    directory = tmp_path_factory.mktemp("trigonometry")
    libraries = {}
    for name, defines in BUILDS.items():
        lib = build_shared([SHIM], directory, defines=defines, flags=STRICT_FLAGS, name="shim_" + "_".join(defines))
        p = ctypes.POINTER(ctypes.c_double)
        lib.shim_sin_cos.argtypes = lib.shim_atan2.argtypes = lib.shim_wrap.argtypes = [p, p, ctypes.c_int]
        libraries[name] = lib
    return libraries


def c_sin_cos(lib, x):
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty((len(x), 2))
    lib.shim_sin_cos(
        x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), len(x)
    )
    return out[:, 0], out[:, 1]


def c_atan2(lib, y, x):
    yx = np.ascontiguousarray(np.stack([y, x], -1), dtype=np.float64)
    out = np.empty(len(yx))
    lib.shim_atan2(
        yx.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), len(yx)
    )
    return out


def angles(rng, limit):
    """Random and edge arguments below the reduction bound ``limit``."""
    near = np.array([float(mp.mpf(int(k)) * mp.pi / 2) for k in rng.integers(-int(limit / 1.6), int(limit / 1.6), 300)])
    return np.concatenate(
        [
            rng.uniform(-2 * np.pi, 2 * np.pi, 3000),
            rng.uniform(-limit, limit, 1000) * rng.random(1000) ** 4,
            near,
            np.nextafter(near, np.inf),
            np.nextafter(near, -np.inf),
            [0.0, np.pi, -np.pi, np.pi / 2, 2 * np.pi, 1e-300, 5e-324, np.nextafter(limit, 0), -np.nextafter(limit, 0)],
        ]
    )


def exact_sin_cos(x):
    return (
        np.array([float(mp.sin(mp.mpf(float(v)))) for v in x]),
        np.array([float(mp.cos(mp.mpf(float(v)))) for v in x]),
    )


def bits_equal(a, b):
    """Equal to the bit, any NaN equal to any NaN."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    same_nan = np.isnan(a) & np.isnan(b)
    return bool(np.all(same_nan | (a.view(np.int64) == b.view(np.int64))))


@pytest.mark.parametrize("build", BUILDS)
def test_sin_cos_accuracy(shims, build):
    """Within 1.2e-16 absolute in double (libm: 1.1e-16) and 1e-7 in float (libm: 6e-8),
    the reduction bound's edge and the multiples of pi/2 included; beyond the bound and for
    non-finite arguments libm's own values."""
    single = "float" in build
    dtype, bound, tolerance = (np.float32, 1e4, 1e-7) if single else (np.float64, 1e6, 1.2e-16)
    x = angles(np.random.default_rng(1), bound).astype(dtype).astype(np.float64)
    s, c = c_sin_cos(shims[build], x)
    es, ec = exact_sin_cos(x)
    assert np.abs(s - es).max() <= tolerance and np.abs(c - ec).max() <= tolerance
    assert s[np.flatnonzero(x == 0.0)[0]] == 0.0 and c[np.flatnonzero(x == 0.0)[0]] == 1.0
    beyond = np.array([bound, -bound, 3 * bound, 1e9 if not single else 2e4, np.inf, -np.inf, np.nan])
    s, c = c_sin_cos(shims[build], beyond.astype(dtype).astype(np.float64))
    if single:
        libm = ctypes.CDLL("libm.so.6")
        libm.sinf.restype = libm.cosf.restype = ctypes.c_float
        libm.sinf.argtypes = libm.cosf.argtypes = [ctypes.c_float]
        expected = [libm.sinf(v) for v in beyond], [libm.cosf(v) for v in beyond]
    else:
        with np.errstate(invalid="ignore"):
            expected = np.sin(beyond), np.cos(beyond)
    assert bits_equal(s, expected[0]) and bits_equal(c, expected[1])


def test_tangent_sin_cos_accuracy(shims):
    """_sin_cos_tangent (the NumPy triangulation's pair, from np.tan of the half angle):
    within 4.5e-16 absolute of the exact values, two ulps of 1, since cos = q − 1 with
    q = 2/(1 + h²) near 2 carries q's rounding (one ulp of 2) and np.tan's; so within
    5.6e-16 of the C's own sin and cos. No NaN from a finite argument: x = π (h finite,
    ~1.6e16) gives (≈1.2e-16, −1); 0 gives (0, 1); NaN and ±inf give NaN."""
    rng = np.random.default_rng(7)
    x = np.concatenate(
        [
            angles(rng, 1e6),
            rng.uniform(-1e9, 1e9, 200),
            np.pi * np.arange(-40, 41),
            np.nextafter(np.pi, 0) * np.array([1.0, -1.0, 3.0]),
        ]
    )
    s, c = _sin_cos_tangent(x)
    es, ec = exact_sin_cos(x)
    assert np.abs(s - es).max() <= 4.5e-16 and np.abs(c - ec).max() <= 4.5e-16
    cs, cc = c_sin_cos(shims["double"], x[np.abs(x) < 1e6])
    assert np.abs(s[np.abs(x) < 1e6] - cs).max() <= 5.6e-16 and np.abs(c[np.abs(x) < 1e6] - cc).max() <= 5.6e-16
    sine, cosine = _sin_cos_tangent(np.array([0.0, np.pi]))  # at 0 and at π
    assert (sine[0], cosine[0]) == (0.0, 1.0) and cosine[1] == -1.0
    assert abs(sine[1] - 1.2246467991473532e-16) < 1e-31
    with np.errstate(invalid="ignore"):
        assert np.isnan(np.concatenate(_sin_cos_tangent(np.array([np.nan, np.inf, -np.inf])))).all()


def test_sin_cos_is_bit_identical_in_c_and_numpy(shims):
    """The same operations in the same order: C (strict flags, no FMA contraction) and
    NumPy's _sin_cos agree to the bit, on arrays and on 0-d inputs (the scalar path)."""
    rng = np.random.default_rng(2)
    x = np.concatenate([angles(rng, 1e6), rng.uniform(-2e9, 2e9, 100), [np.inf, -np.inf, np.nan, 1e300]])
    s, c = c_sin_cos(shims["double"], x)
    with np.errstate(all="ignore"):  # the replaced fast-path values of 1e300 overflow
        ns, nc = _sin_cos(x)
        scalar = [_sin_cos(v) for v in x[::7]]
    assert bits_equal(ns, s) and bits_equal(nc, c)
    assert bits_equal([v[0] for v in scalar], s[::7]) and bits_equal([v[1] for v in scalar], c[::7])
    assert np.abs(ns[:-4] - np.sin(x[:-4])).max() <= 1.2e-16


def atan2_arguments(rng, n=20000):
    angle = rng.uniform(-np.pi, np.pi, n)
    radius = np.exp(rng.uniform(-40, 40, n))
    y, x = radius * np.sin(angle), radius * np.cos(angle)
    k = rng.uniform(0.5, 2.0, 500)
    edges = [
        (s1 * k * ratio * (1 + rng.uniform(-1e-15, 1e-15, len(k))), s2 * k)
        for ratio in (math.sqrt(2) - 1, math.sqrt(2) + 1, 1.0)
        for s1 in (1, -1)
        for s2 in (1, -1)
    ]
    y = np.concatenate([y, *[e[0] for e in edges]])
    x = np.concatenate([x, *[e[1] for e in edges]])
    return y, x


SPECIAL = [
    (0.0, 1.0),
    (-0.0, 1.0),
    (0.0, -1.0),
    (-0.0, -1.0),
    (0.0, 0.0),
    (-0.0, 0.0),
    (0.0, -0.0),
    (-0.0, -0.0),
    (1.0, 0.0),
    (-1.0, -0.0),
    (np.inf, 1.0),
    (np.inf, np.inf),
    (-np.inf, -np.inf),
    (1.0, -np.inf),
    (np.nan, 1.0),
    (1.0, np.nan),
    (1e308, 1e308),
    (1e-310, -3e-310),
    (1.0, 1.0),
]


@pytest.mark.parametrize("build", ["double", "float"])
def test_atan2_accuracy_and_special_values(shims, build):
    """Within 4.5e-16 absolute in double (an ulp of pi), 1.7e-7 in float; zeros, infinities
    and NaN as libm's atan2 (signs included)."""
    single = build == "float"
    dtype, tolerance = (np.float32, 1.7e-7) if single else (np.float64, 4.5e-16)
    y, x = atan2_arguments(np.random.default_rng(3))
    with np.errstate(over="ignore"):
        y, x = y.astype(dtype).astype(np.float64), x.astype(dtype).astype(np.float64)
    keep = np.isfinite(y) & np.isfinite(x) & (y != 0)
    y, x = y[keep], x[keep]
    exact = np.array([float(mp.atan2(mp.mpf(a), mp.mpf(b))) for a, b in zip(y, x)])
    assert np.abs(c_atan2(shims[build], y, x) - exact).max() <= tolerance
    with np.errstate(over="ignore"):
        sy, sx = np.array(SPECIAL, dtype=dtype).astype(np.float64).T
    got = c_atan2(shims[build], sy, sx)
    if single:
        libm = ctypes.CDLL("libm.so.6")
        libm.atan2f.restype, libm.atan2f.argtypes = ctypes.c_float, [ctypes.c_float] * 2
        expected = [libm.atan2f(a, b) for a, b in zip(sy, sx)]
    else:
        expected = np.arctan2(sy, sx)
    assert bits_equal(got, expected)


def test_atan2_is_bit_identical_in_c_and_numpy(shims):
    y, x = atan2_arguments(np.random.default_rng(4))
    sy, sx = np.array(SPECIAL).T
    y, x = np.concatenate([y, sy]), np.concatenate([x, sx])
    got = c_atan2(shims["double"], y, x)
    with np.errstate(all="ignore"):
        assert bits_equal(_atan2(y, x), got)
        assert bits_equal([_atan2(a, b) for a, b in zip(y[::11], x[::11])], got[::11])


def test_float_shim_calls_only_float_math(shims, tmp_path):
    """The fallbacks of the float build are sinf, cosf and atan2f, never the double ones."""
    source = SHIM
    obj = tmp_path / "shim.o"
    flags = [f for f in STRICT_FLAGS if f != "-shared"]
    from cbuild import GENERATED_C, run_compiler

    run_compiler([*flags, "-DANGLESTATE_USE_FLOAT", f"-I{GENERATED_C}", "-c", source, "-o", obj])
    symbols = subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True).stdout
    names = {line.split()[-1].split("@")[0] for line in symbols.splitlines() if line.strip()}
    assert not names & {"sin", "cos", "sincos", "atan2"}, names
    assert names & {"sinf", "sincosf"} and "atan2f" in names, names


@pytest.mark.parametrize("build", ["double", "double, conversion rounding"])
def test_wrap_is_the_formula_bit_for_bit(shims, build):
    """anglestate_wrap_angle (rounding shift or conversion on its fast path) and NumPy's
    _wrap_angle are a - 2 pi ceil((a - pi) / 2 pi) folded into (-pi, pi], bit for bit,
    also at the edges of the fast path (pi, 3 pi, their neighbours) and for -0."""
    rng = np.random.default_rng(6)
    edges = np.array([k * np.pi + d for k in (-5, -3, -1, 1, 3, 5) for d in (-1e-13, -1e-15, 0.0, 1e-15, 1e-13)])
    x = np.concatenate(
        [
            rng.uniform(-12, 12, 20000),
            edges,
            np.nextafter(edges, np.inf),
            np.nextafter(edges, -np.inf),
            [0.0, -0.0, np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 1e6, -1e9, 1e17, np.inf, np.nan],
        ]
    )
    x = np.ascontiguousarray(x)
    out = np.empty(len(x))
    shims[build].shim_wrap(
        x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), len(x)
    )
    with np.errstate(invalid="ignore"):
        assert bits_equal(out, _wrap_angle(x))
        formula = x - 2.0 * np.pi * np.ceil((x - np.pi) / (2.0 * np.pi))
        formula = np.where(formula > np.pi, formula - 2.0 * np.pi, formula)
        formula = np.where(formula <= -np.pi, formula + 2.0 * np.pi, formula)
    assert bits_equal(out, formula)
