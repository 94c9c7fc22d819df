"""Independent automatic-differentiation check of the generated triangulation with casadi.

The generated Jacobian is not a derivative of the position formula: it is J = H⁻¹ at the
triangulated pose (inverse function theorem), and the Hessian diagonal comes from
∂J/∂p = −J (∂H/∂p) J. Here the same sympy model (the homogeneous ToTal position and the
*unwrapped* heading ψ = atan2(y1 − y, x1 − x) − θ1) is converted to casadi SX and
differentiated by casadi's algorithmic differentiation, which shares no code with the
sympy side beyond the model itself. The wrap of ψ is never differentiated.
"""

import functools

import casadi as ca
import numpy as np
import sympy as sp

from . import triangulation as tri
from ..generated.py import triangulation as generated
from ..runtime.checks import CheckRow, random_configurations, pose_error
from ..runtime.triangulation import bearings_from_pose

JACOBIAN_TOLERANCE = 1e-9
"""Relative tolerance on J. Both sides are a few hundred double-precision flops of the same
model; 15 % of the radius away from the circle through the landmarks |J| stays ≲ 1e2, so
rounding gives ~1e-12 (measured: < 1e-12 over 40 000 configurations). The error grows
like the conditioning towards the circle (≈1e-9 at 0.2 % of the radius)."""

HESSIAN_TOLERANCE = 1e-7
"""Relative tolerance on ∂²pose/∂θk²: one more derivative, one more factor of the
conditioning (|H| ≲ 5e3 here; measured: < 3e-11 over 40 000 configurations)."""

POSE_TOLERANCE = 1e-9
"""Relative tolerance on the pose itself (same formula on both sides, different evaluation order)."""


class UnsupportedExpression(TypeError):
    """A sympy node the converter does not translate (it refuses rather than guesses)."""


def _half_integer_exponent(exponent):
    """2·e as an int when the sympy exponent e is an integer or a half-integer, else None."""
    if isinstance(exponent, (sp.Integer, sp.Rational)):
        twice = 2 * exponent
        return int(twice) if twice.is_Integer else None
    if isinstance(exponent, sp.Float):
        twice = 2 * float(exponent)
        return int(twice) if twice.is_integer() else None
    return None


def _power(base, twice_exponent):
    """base ** (twice_exponent / 2) in casadi, via sqrt for half-integers and 1/· for negatives."""
    if twice_exponent % 2:
        base, magnitude = ca.sqrt(base), abs(twice_exponent)
    else:
        magnitude = abs(twice_exponent) // 2
    value = base ** magnitude if magnitude != 1 else base
    return 1 / value if twice_exponent < 0 else value


def sympy_to_casadi(expression, symbols):
    """The casadi SX of a sympy expression, by walking its tree.

    ``symbols`` maps every sympy Symbol in the expression to a casadi SX. Supported nodes:
    Symbol, Integer, Rational, Float, Add, Mul, Pow with a constant integer or half-integer
    exponent, sin, cos, atan2. Anything else raises UnsupportedExpression naming the node.
    Shared subtrees are converted once (memoized), so the SX graph keeps sympy's sharing.
    """
    cache = {}

    def walk(node):
        if node in cache:
            return cache[node]
        if isinstance(node, sp.Symbol):
            if node not in symbols:
                raise UnsupportedExpression(f"no casadi symbol given for sympy symbol {node}")
            result = symbols[node]
        elif isinstance(node, (sp.Integer, sp.Rational, sp.Float)):
            result = ca.SX(float(node))
        elif isinstance(node, sp.Add):
            terms = [walk(a) for a in node.args]
            result = terms[0]
            for term in terms[1:]:
                result = result + term
        elif isinstance(node, sp.Mul):
            factors = [walk(a) for a in node.args]
            result = factors[0]
            for factor in factors[1:]:
                result = result * factor
        elif isinstance(node, sp.Pow):
            twice = _half_integer_exponent(node.exp)
            if twice is None:
                raise UnsupportedExpression(
                    f"Pow with exponent {node.exp} (only constant integer or half-integer "
                    f"exponents are converted): {node}")
            result = _power(walk(node.base), twice)
        elif isinstance(node, sp.sin):
            result = ca.sin(walk(node.args[0]))
        elif isinstance(node, sp.cos):
            result = ca.cos(walk(node.args[0]))
        elif isinstance(node, sp.atan2):
            result = ca.atan2(walk(node.args[0]), walk(node.args[1]))
        else:
            raise UnsupportedExpression(
                f"cannot convert sympy node {type(node).__name__} to casadi: {node}")
        cache[node] = result
        return result

    return walk(sp.sympify(expression))


def sympy_pose_model():
    """(bearing symbols, landmark symbols, [x, y, ψ unwrapped]) of the homogeneous sympy model."""
    bearings = sp.symbols("theta_1:4", real=True)
    landmarks = sp.symbols("landmark_0:6", real=True)
    position, _, _ = tri.homogeneous_position_and_determinant(bearings, landmarks)
    heading = tri.unwrapped_heading(position, bearings, landmarks)
    return bearings, landmarks, [position[0], position[1], heading]


def casadi_pose_model():
    """(θ SX 3×1, landmarks SX 6×1, pose SX 3×1 = (x, y, ψ unwrapped)) converted from sympy."""
    sym_bearings, sym_landmarks, pose = sympy_pose_model()
    bearings, landmarks = ca.SX.sym("bearings", 3), ca.SX.sym("landmarks", 6)
    mapping = {s: bearings[i] for i, s in enumerate(sym_bearings)}
    mapping.update({s: landmarks[i] for i, s in enumerate(sym_landmarks)})
    return bearings, landmarks, ca.vertcat(*[sympy_to_casadi(e, mapping) for e in pose])


def _row_major(matrix):
    """A 3×3 SX flattened row-major into 9×1 (casadi reshapes column-major)."""
    return ca.reshape(matrix.T, 9, 1)


@functools.lru_cache(maxsize=None)
def casadi_functions():
    """casadi Functions of (bearings[3], landmarks[6]):

    * ``pose``: (x, y, ψ unwrapped), 3×1;
    * ``jacobian``: ∂pose/∂θ by ca.jacobian, row-major 9×1;
    * ``hessian_diagonal``: [a, k] = ∂²pose_a/∂θk² by ca.hessian of each component,
      row-major 9×1.
    Built once and cached.
    """
    bearings, landmarks, pose = casadi_pose_model()
    jacobian = ca.jacobian(pose, bearings)
    hessian_rows = [ca.diag(ca.hessian(pose[a], bearings)[0]).T for a in range(3)]
    hessian_diagonal = ca.vertcat(*hessian_rows)
    inputs, names = [bearings, landmarks], ["bearings", "landmarks"]
    return {
        "pose": ca.Function("pose", inputs, [pose], names, ["pose"]),
        "jacobian": ca.Function("jacobian", inputs, [_row_major(jacobian)], names, ["jacobian"]),
        "hessian_diagonal": ca.Function("hessian_diagonal", inputs, [_row_major(hessian_diagonal)],
                                        names, ["hessian_diagonal"]),
    }


def evaluate_casadi(bearings, landmarks):
    """casadi pose (n, 3), AD Jacobian (n, 3, 3) and AD Hessian diagonal (n, 3, 3) for
    bearings (n, 3) and flat landmarks (n, 6), evaluated in one mapped call per function."""
    bearings = np.atleast_2d(np.asarray(bearings, dtype=float))
    landmarks = np.atleast_2d(np.asarray(landmarks, dtype=float))
    n = bearings.shape[0]
    functions = casadi_functions()
    results = []
    for name, shape in (("pose", (3,)), ("jacobian", (3, 3)), ("hessian_diagonal", (3, 3))):
        mapped = functions[name].map(n)
        value = np.asarray(mapped(ca.DM(bearings.T), ca.DM(landmarks.T)))
        results.append(value.T.reshape((n,) + shape))
    return tuple(results)


def _worst_relative(difference, reference):
    """max |difference| / max(1, |reference|) over entries; inf if any entry is non-finite."""
    error = np.abs(difference) / np.maximum(1.0, np.abs(reference))
    if not np.isfinite(error).all():
        return float("inf")
    return float(error.max()) if error.size else 0.0


def worst_relative_error(value, reference):
    """max over entries of |value − reference| / max(1, |reference|) (inf if any is non-finite)."""
    value, reference = np.asarray(value, dtype=float), np.asarray(reference, dtype=float)
    return _worst_relative(value - reference, reference)


def autodiff_checks(samples, seed):
    """CheckRows comparing the generated NumPy pose, J = H⁻¹ and Hessian diagonal with casadi
    AD of the sympy model on ``samples`` random configurations drawn with ``seed``."""
    landmarks, poses = random_configurations(np.random.default_rng(seed), samples)
    bearings = bearings_from_pose(poses, landmarks)
    flat = landmarks.reshape(samples, 6)
    with np.errstate(all="ignore"):
        pose, jacobian, _ = generated.triangulate_with_jacobian(bearings, flat)
        hessian, _ = generated.pose_hessian_diagonal(bearings, flat)
    ad_pose, ad_jacobian, ad_hessian = evaluate_casadi(bearings, flat)
    # The generated heading is wrapped, casadi's is not: compare through the wrapped difference.
    pose_worst = _worst_relative(pose_error(pose, ad_pose), pose_error(ad_pose, 0.0))
    return [
        CheckRow("pose vs casadi", samples, pose_worst, POSE_TOLERANCE),
        CheckRow("jacobian vs casadi AD", samples,
                 worst_relative_error(jacobian, ad_jacobian), JACOBIAN_TOLERANCE),
        CheckRow("hessian diagonal vs casadi AD", samples,
                 worst_relative_error(hessian, ad_hessian), HESSIAN_TOLERANCE),
    ]
