"""The sine, cosine and atan2 of the generated code, without libm on the usual path.

Why: the C kernels are bound by the latency of their dependency chains and by their
instruction count, which libm's sincos and atan2 dominate, and NumPy's float64 np.sin and
np.cos are scalar loops. One algorithm, evaluated with the same IEEE operations in the
same order, serves C and the NumPy helper _sin_cos, so that they compute bit-identical
sines and cosines (without FMA contraction, as under -std=c99). The NumPy triangulation
module uses np.tan of the half angle instead (printers.py). The algorithm and its error
bounds: docs/mathematics.md, "sin, cos and atan2 without libm".

* sin/cos: x = n·π/2 + r with n = round(2x/π) (add and subtract 1.5·2^52), π/2 split in
  parts for Cody–Waite (the first 33 bits long in double, so that n times it is exact for
  |n| < 2^20; three parts of 11, 11 and 24 bits in float), |r| ≤ π/4;
  sin r = r + r·z·S(z), cos r = (1 − z/2) + z²·C(z) (the rounding of 1 − z/2 added back),
  z = r², S and C near-minimax
  (Chebyshev fits computed here with mpmath) evaluated by Estrin's scheme; then
  sin x = sin r·cos(nπ/2) + cos r·sin(nπ/2), cos x = cos r·cos(nπ/2) − sin r·sin(nπ/2)
  with those factors 0 or ±1 (exact). Beyond the reduction's range (|x| ≥ 1e6 in double,
  1e4 in float) and for NaN and infinities, libm's sin and cos instead.
* atan2: |t| ≤ tan(π/8) in one of three sectors of [0, π/2] (one division), an odd
  near-minimax polynomial, the sector's multiple of π/2 added in two parts, the quadrant
  from the signs (anglestate_common.h). NumPy prints it (as _atan2) only in modules that
  ask (Module.exact_atan2: the angular-state prediction, whose atan2 values become the
  filter's state); elsewhere np.arctan2, vectorized, for the heading, which no
  singularity test reads.

Everything is computed here at 200 bits and printed as exactly representable literals,
so that `anglestate generate` reproduces the files byte for byte.
"""

import functools
import struct

import mpmath as mp


def _float32(value):
    """value (a double) rounded to the nearest float32, as a double: the C cast (round to
    nearest even), as numpy's float32 rounds; numpy itself is not needed here."""
    return struct.unpack("f", struct.pack("f", value))[0]


def _float64(value):
    return float(value)


_PRECISION = 200

# Per type: bits of the parts of π/2 (n times each is exact for |n| below the reduction
# bound's 2n/π), polynomial degrees in z, the reduction bound.
_FORMATS = {
    "double": dict(
        dtype=_float64,
        part_bits=(33, 53),
        sin_degree=5,
        cos_degree=5,
        atan_degree=10,
        reduce_below="1e6",
        shift="6755399441055744.0",
    ),  # 1.5·2^52
    "float": dict(
        dtype=_float32,
        part_bits=(11, 11, 24),
        sin_degree=3,
        cos_degree=3,
        atan_degree=4,
        reduce_below="1e4",
        shift="12582912.0",
    ),  # 1.5·2^23
}


def _split(value, bits):
    """value ≈ p1 + p2 + ...: each part but the last truncated to its number of significant
    bits, the last rounded."""
    parts, rest = [], value
    for i, width in enumerate(bits):
        scale = mp.mpf(2) ** (width - 1 - mp.floor(mp.log(abs(rest), 2)))
        last = i == len(bits) - 1
        part = (mp.nint(rest * scale) if last else mp.floor(rest * scale)) / scale
        parts.append(part)
        rest -= part
    return parts


def _sin_tail(z):
    """(sin r − r)/(r·z) at z = r², −1/6 at 0: sin r = r + r·z·S(z)."""
    if z == 0:
        return mp.mpf(-1) / 6
    r = mp.sqrt(z)
    return (mp.sin(r) - r) / (r * z)


def _cos_tail(z):
    """(cos r − 1 + z/2)/z² at z = r², 1/24 at 0: cos r = 1 − z/2 + z²·C(z)."""
    if z == 0:
        return mp.mpf(1) / 24
    return (mp.cos(mp.sqrt(z)) - 1 + z / 2) / (z * z)


def _atan_tail(z):
    """(atan t − t)/(t·z) at z = t², −1/3 at 0: atan t = t + t·z·A(z)."""
    if z == 0:
        return mp.mpf(-1) / 3
    t = mp.sqrt(z)
    return (mp.atan(t) - t) / (t * z)


def _literal(value, dtype):
    """A decimal literal of value rounded to dtype (repr of that as a double: exact, so
    the compiler reads back the same dtype value)."""
    text = repr(float(dtype(float(value))))
    if "." not in text and "e" not in text:
        text += ".0"
    return text


def estrin(coefficients, literal, z="z", z2="z2", z4="z4", z8="z8"):
    """c0 + c1·z + c2·z² + ... (up to 16 coefficients) as an expression in Estrin's scheme,
    with z², z⁴ and z⁸ named: pairs first, so that the dependency chain is about half
    Horner's. Valid C and Python, evaluated in the same order by both."""
    if not 1 <= len(coefficients) <= 16:
        raise ValueError("estrin: 1 to 16 coefficients")
    terms = [literal(c) for c in coefficients]
    pairs = [f"({a} + {z} * {b})" for a, b in zip(terms[0::2], terms[1::2])]
    if len(terms) % 2:
        pairs.append(terms[-1])
    for power in (z2, z4, z8):
        if len(pairs) == 1:
            break
        combined = [f"({a} + {power} * {b})" for a, b in zip(pairs[0::2], pairs[1::2])]
        if len(pairs) % 2:
            combined.append(pairs[-1])
        pairs = combined
    return pairs[0]


def _steps(literal, parts, sin_coefficients, cos_coefficients):
    """(reduction, polynomials): [(name, expression)] of the float arithmetic both backends
    evaluate; y is the argument (0 beyond the range), n = round(2y/π) in between."""
    remainder = f"y - n * {literal(parts[0])}"
    for part in parts[1:]:
        remainder = f"({remainder}) - n * {literal(part)}"
    reduction = [("r", remainder), ("z", "r * r"), ("z2", "z * z")]
    if max(len(sin_coefficients), len(cos_coefficients)) > 4:
        reduction.append(("z4", "z2 * z2"))
    polynomials = [
        ("sin_r", f"r + (r * z) * {estrin(sin_coefficients, literal)}"),
        ("half_z", f"{literal('0.5')} * z"),
        ("w", f"{literal('1.0')} - half_z"),
        # w plus the rounding error of 1 − z/2 (exact: Fast2Sum), then the tail
        ("cos_r", f"w + ((({literal('1.0')} - w) - half_z) + z2 * {estrin(cos_coefficients, literal)})"),
    ]
    return reduction + polynomials


def _atan2_steps(literal, fabs, copysign, tangents, half_pi, coefficients):
    """(before the division, after it): [(name, expression)] of atan2(y, x) as both
    backends evaluate it (the sectors and weights are described in anglestate_common.h)."""
    one, half = literal("1.0"), literal("0.5")
    before = [
        ("ax", f"{fabs}(x)"),
        ("ay", f"{fabs}(y)"),
        ("low", f"{copysign}({half}, ax * {tangents[0]} - ay)"),  # +1/2 in the low sector, else -1/2
        ("high", f"{copysign}({half}, ay - ax * {tangents[1]})"),  # +1/2 in the high sector
        ("p", f"{half} - high"),
        ("q", f"{half} - low"),
        ("denominator", "ax * p + ay * q"),
    ]
    after = [("t", "(ay * p - ax * q) / denominator"), ("z", "t * t"), ("z2", "z * z")]
    if len(coefficients) > 2:
        after.append(("z4", "z2 * z2"))
    if len(coefficients) > 8:
        after.append(("z8", "z4 * z4"))
    after += [
        ("atan_t", f"t + (t * z) * {estrin(coefficients, literal)}"),
        ("sx", f"{copysign}({one}, x)"),
        ("k", f"{half} * (high - low) + {half}"),
        ("offset", f"k * sx + ({one} - sx)"),
        ("magnitude", f"offset * {half_pi[0]} + (offset * {half_pi[1]} + sx * atan_t)"),
    ]
    return before, after


@functools.cache
def constants():
    """{"double": {...}, "float": {...}}: literals and evaluation steps of the sin/cos and
    atan2 in anglestate_common.h, and (double) of the NumPy helper in _helpers.py."""
    with mp.workprec(_PRECISION):
        bound = (mp.pi / 4) * (1 + mp.mpf("1e-6"))  # |r| a little above π/4 as n is rounded
        atan_bound = (mp.sqrt(2) - 1) * (1 + mp.mpf("1e-6"))  # tan(π/8), with room for rounding
        result = {}
        for name, f in _FORMATS.items():
            dtype = f["dtype"]

            def literal(value, dtype=dtype):
                return _literal(value, dtype)

            parts = [literal(p) for p in _split(mp.pi / 2, f["part_bits"])]
            sin_poly = [literal(c) for c in mp.chebyfit(_sin_tail, [0, bound**2], f["sin_degree"] + 1)[::-1]]
            cos_poly = [literal(c) for c in mp.chebyfit(_cos_tail, [0, bound**2], f["cos_degree"] + 1)[::-1]]
            atan_poly = [literal(c) for c in mp.chebyfit(_atan_tail, [0, atan_bound**2], f["atan_degree"] + 1)[::-1]]
            # π/2 = high + low with high two bits short, so that K·high is exact for the
            # offsets K ∈ {0, 1/2, 1, 3/2, 2} of atan2
            mantissa = 53 if dtype is _float64 else 24
            half_pi_high = _split(mp.pi / 2, (mantissa - 2, mantissa))[0]
            result[name] = {
                "reduce_below": f["reduce_below"],
                "shift": f["shift"],
                "two_over_pi": literal(2 / mp.pi),
                "c_steps": _steps(lambda v: f"ANGLESTATE_R({v})", parts, sin_poly, cos_poly),
                "py_steps": _steps(str, parts, sin_poly, cos_poly),
            }
            tangents = (literal(mp.sqrt(2) - 1), literal(mp.sqrt(2) + 1))  # tan(π/8), tan(3π/8)
            atan_half_pi = (literal(half_pi_high), literal(mp.pi / 2 - half_pi_high))  # high, low
            c_literal = lambda v: f"ANGLESTATE_R({v})"  # noqa: E731
            result[name]["c_atan2_steps"] = sum(
                _atan2_steps(
                    c_literal,
                    "anglestate_fabs",
                    "anglestate_copysign",
                    [c_literal(t) for t in tangents],
                    [c_literal(h) for h in atan_half_pi],
                    atan_poly,
                ),
                [],
            )
            result[name]["py_atan2_steps"] = _atan2_steps(
                str, "np.abs", "np.copysign", tangents, atan_half_pi, atan_poly
            )
            result[name]["scalar_atan2_steps"] = _atan2_steps(
                str, "abs", "math.copysign", tangents, atan_half_pi, atan_poly
            )
    return result
