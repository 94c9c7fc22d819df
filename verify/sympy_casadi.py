"""The printing check: the sympy models of derive/, converted to casadi, against the generated code.

These rows check the code printer (CSE, the in-place lowering, the templates), not the
mathematics: both sides start from the same sympy expression. The independent references
are in derive/references/. Their inputs come from the domains of the specs they print
(derive/domains.py). Two rows here do compare different routes, and say so: the
generated J = H⁻¹ at the triangulated pose (inverse function theorem) and its Hessian
∂J/∂p = −J (∂H/∂p) J against casadi AD of the converted homogeneous position, and the
generated F (through ∂d/∂p·H⁻¹) against AD of the converted θ' = atan2(d·sinθ − Δy,
d·cosθ − Δx) − Δψ through the triangulated d. The wrap of ψ is never differentiated.
The omniwheel Δ goes through Sinc (casadi_sinc).
"""

import functools

import casadi as ca
import numpy as np
import sympy as sp

from ..derive import angular_state, domains, omniwheel
from ..derive import triangulation as tri
from ..derive.functions import Sinc
from ..generated.py import angular_state as generated_angular_state
from ..generated.py import omniwheel as generated_omniwheel
from ..generated.py import triangulation as generated
from ..runtime.triangulation import wrap_angle
from .rows import CheckRow

JACOBIAN_TOLERANCE = 1e-11
"""Relative tolerance on J. Both sides are a few hundred double-precision flops of the same
model; 15 % of the radius away from the circle through the landmarks |J| stays ≲ 1e2, so
rounding gives ~1e-13 (measured: < 1e-12 over 40 000 configurations). The error grows
like the conditioning towards the circle (≈1e-9 at 0.2 % of the radius, not sampled)."""

HESSIAN_TOLERANCE = 1e-9
"""Relative tolerance on ∂²pose/∂θk²: one more derivative, one more factor of the
conditioning (|H| ≲ 5e3 here; measured: < 3e-11 over 40 000 configurations)."""

POSE_TOLERANCE = 1e-12
"""Relative tolerance on the pose itself (same formula on both sides, different evaluation
order; measured ≤ 1e-14)."""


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
    value = base**magnitude if magnitude != 1 else base
    return 1 / value if twice_exponent < 0 else value


SINC_SERIES_BELOW = 0.1
"""casadi_sinc switches to its Taylor series below this |x|."""


def casadi_sinc(x):
    """sinc(x) = sin(x)/x as casadi SX that AD differentiates accurately everywhere.

    AD of sin(x)/x gives cos(x)/x − sin(x)/x², which cancels catastrophically as x → 0
    (relative error ≈ 3ε/x², and 0/0 at x = 0). Below |x| < 0.1 the Taylor series
    1 − x²/3! + x⁴/5! − x⁶/7! + x⁸/9! − x¹⁰/11! is used instead: its truncation error is
    x¹²/13! < 2e-22 there, and AD of it gives sinc' to x¹¹·12/13! < 2e-20 (relative
    < 1e-18). Above it AD's quotient derivative keeps ≈ 3ε/x² ≲ 4e-14 relative error.
    if_else evaluates both branches but discards the unselected one, so the
    quotient's 0/0 at x = 0 does not leak into the value or its derivatives. The
    derivative series is left to AD, so it shares nothing with the generated
    _sinc_derivative's hand-written coefficients.
    """
    x2 = x * x
    series = 1 - x2 / 6 * (1 - x2 / 20 * (1 - x2 / 42 * (1 - x2 / 72 * (1 - x2 / 110))))
    return ca.if_else(ca.fabs(x) < SINC_SERIES_BELOW, series, ca.sin(x) / x)


def sympy_to_casadi(expression, symbols):
    """The casadi SX of a sympy expression, by walking its tree.

    ``symbols`` maps every sympy Symbol in the expression to a casadi SX. Supported nodes:
    Symbol, Integer, Rational, Float, Add, Mul, Pow with a constant integer or half-integer
    exponent, sin, cos, atan2, and Sinc (see ``casadi_sinc``). Anything else (π included:
    substitute a Float first) raises UnsupportedExpression naming the node.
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
                    f"exponents are converted): {node}"
                )
            result = _power(walk(node.base), twice)
        elif isinstance(node, sp.sin):
            result = ca.sin(walk(node.args[0]))
        elif isinstance(node, sp.cos):
            result = ca.cos(walk(node.args[0]))
        elif isinstance(node, sp.atan2):
            result = ca.atan2(walk(node.args[0]), walk(node.args[1]))
        elif isinstance(node, Sinc):
            result = casadi_sinc(walk(node.args[0]))
        else:
            raise UnsupportedExpression(f"cannot convert sympy node {type(node).__name__} to casadi: {node}")
        cache[node] = result
        return result

    return walk(sp.sympify(expression))


def sympy_pose_model():
    """(bearing symbols, landmark symbols, [x, y, ψ unwrapped]) of the homogeneous sympy model."""
    bearings = sp.symbols("theta_1:4", real=True)
    landmarks = sp.symbols("landmark_0:6", real=True)
    position, _ = tri.homogeneous_position_and_reliability(bearings, landmarks)
    heading = tri.unwrapped_heading(tri.rotated_landmark_vectors(position, bearings, landmarks), bearings)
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


@functools.cache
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
        "hessian_diagonal": ca.Function(
            "hessian_diagonal", inputs, [_row_major(hessian_diagonal)], names, ["hessian_diagonal"]
        ),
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
    AD of the sympy model on ``samples`` inputs of the triangulation's domain drawn with ``seed``."""
    inputs = domains.triangulation(np.random.default_rng(seed), samples)
    bearings, flat = inputs["bearings"], inputs["landmarks"]
    with np.errstate(all="ignore"):
        pose, jacobian, _ = generated.triangulate_with_jacobian(bearings, flat)
        hessian, _ = generated.pose_hessian_diagonal(bearings, flat)
    ad_pose, ad_jacobian, ad_hessian = evaluate_casadi(bearings, flat)
    # The generated heading is wrapped, casadi's is not: compare through the wrapped difference.
    difference, reference = pose - ad_pose, ad_pose.copy()
    difference[:, 2], reference[:, 2] = wrap_angle(difference[:, 2]), wrap_angle(reference[:, 2])
    pose_worst = _worst_relative(difference, reference)
    return [
        CheckRow("printing: triangulate pose vs the converted sympy model", samples, pose_worst, POSE_TOLERANCE),
        CheckRow(
            "J = H⁻¹ vs AD of the converted sympy position",
            samples,
            worst_relative_error(jacobian, ad_jacobian),
            JACOBIAN_TOLERANCE,
        ),
        CheckRow(
            "Hessian from −J(∂H/∂p)J vs AD² of the converted sympy position",
            samples,
            worst_relative_error(hessian, ad_hessian),
            HESSIAN_TOLERANCE,
        ),
    ]


# --------------------------------------------------------------------------------------
# Process models: angular-state prediction, pose-EKF motion and bearing, omniwheel odometry
# --------------------------------------------------------------------------------------

STATE_JACOBIAN_TOLERANCE = 1e-11
"""Relative tolerance (absolute below 1) on the angular-state F = ∂θ'/∂θ. F goes through
the triangulation (∂d/∂θ = ∂d/∂p·J), so it inherits J's conditioning: the same bound as
JACOBIAN_TOLERANCE on the same configurations (|F| ≲ 10 there; measured ≤ 6e-14 over
20 000 configurations, three seeds)."""

NOISE_JACOBIAN_TOLERANCE = 1e-11
"""Relative tolerance (absolute below 1) on G = ∂θ'/∂Δ: no triangulation derivative, only
the triangulated distance (error ≲ 1e-13 m) divided by d'² ≳ 0.2 m², so ≲ 5e-13
(measured ≤ 1e-14)."""

PROCESS_VALUE_TOLERANCE = 1e-12
"""Absolute tolerance (rad) on the predicted bearings: the triangulated position (error
≲ 1e-13 m at this conditioning) moves θ' by ≲ |Δ|/(d·d') ≲ 1 times that, plus atan2
rounding (measured 9e-16)."""

SIMPLE_MODEL_TOLERANCE = 1e-12
"""Relative tolerance (absolute below 1) for pose ⊕ Δ, the bearing Jacobian row and the
omniwheel ∂Δ/∂Δφ: a few dozen flops on both sides with no ill-conditioned step
(landmarks ≥ 0.5 m away; M⁻¹ of three wheels 120° apart has condition number √2 in
scaled units), so both sides agree to a few ε (measured ≤ 2e-15). The generated sinc'
quotient just above |x| = 0.1 is only good to ~5e-14 relative (x·cos x − sin x cancels),
(bound 15ε/x² ≈ 1.7e-13), but it enters ∂Δ/∂Δφ as κ·a·sinc'(c) with
κ·|a|·|sinc'| ≲ 0.33·0.3·0.033 ≈ 3e-3 against |J| ≳ 0.013: ≲ 4e-14 of |J| at worst."""


def _symbols(name, count):
    return sp.symbols(f"{name}_0:{count}", real=True)


def _casadi_function(name, inputs, outputs):
    """({input name: SX vector}, {output name: SX vector}) converted from {input name:
    sympy symbols} and {output name: flat sympy expressions}; the caller takes Jacobians."""
    sx_inputs, mapping = {}, {}
    for input_name, symbols in inputs.items():
        sx = ca.SX.sym(input_name, len(symbols))
        sx_inputs[input_name] = sx
        mapping.update({s: sx[i] for i, s in enumerate(symbols)})
    converted = {key: ca.vertcat(*[sympy_to_casadi(e, mapping) for e in exprs]) for key, exprs in outputs.items()}
    return sx_inputs, converted


def _jacobian_row_major(value, argument):
    """ca.jacobian(value, argument) flattened row-major."""
    jacobian = ca.jacobian(value, argument)
    return ca.reshape(jacobian.T, jacobian.numel(), 1)


def sympy_angular_state_model():
    """(bearings, landmarks, delta symbols, [θ1', θ2', θ3'] unwrapped) with
    θi' = atan2(di·sinθi − Δy, di·cosθi − Δx) − Δψ, di = |Li − p(θ)| and p(θ) the
    homogeneous triangulation of the same bearings: the full expression, no intermediate
    symbols, so AD differentiates through the triangulation."""
    bearings, landmarks, delta = _symbols("theta", 3), _symbols("landmark", 6), _symbols("delta", 3)
    position, _ = tri.homogeneous_position_and_reliability(bearings, landmarks)
    distances = angular_state.landmark_distances(position, landmarks)
    predicted = [angular_state.predicted_bearing(t, d, delta) for t, d in zip(bearings, distances)]
    return bearings, landmarks, delta, predicted


def sympy_omniwheel_model():
    """(increments, geometry symbols, Δ) with Δ the SE(2) exponential of the twist
    r·M⁻¹·Δφ, π replaced by a 30-digit Float (the converter does not take NumberSymbols)."""
    increments, geometry = _symbols("dphi", 3), _symbols("geometry", 3)
    r, big_r, gamma = geometry
    twist = omniwheel.body_increment(increments, r, gamma, big_r)
    delta = omniwheel.displacement_from_twist(list(twist))
    pi = sp.Float(sp.pi.evalf(30), 30)
    return increments, geometry, [e.xreplace({sp.pi: pi}) for e in delta]


@functools.cache
def process_model_functions():
    """casadi Functions, built once:

    * ``angular_state``(bearings, landmarks, delta) -> (θ' unwrapped, F row-major 9,
      G row-major 9), F = ∂θ'/∂θ and G = ∂θ'/∂Δ by AD;
    * ``omniwheel_displacement``(wheel_increments, geometry) -> (Δ, ∂Δ/∂Δφ).
    """
    functions = {}

    bearings, landmarks, delta, predicted = sympy_angular_state_model()
    sx, out = _casadi_function(
        "angular_state", {"bearings": bearings, "landmarks": landmarks, "delta": delta}, {"predicted": predicted}
    )
    functions["angular_state"] = ca.Function(
        "angular_state",
        [sx["bearings"], sx["landmarks"], sx["delta"]],
        [
            out["predicted"],
            _jacobian_row_major(out["predicted"], sx["bearings"]),
            _jacobian_row_major(out["predicted"], sx["delta"]),
        ],
        ["bearings", "landmarks", "delta"],
        ["predicted", "state_jacobian", "noise_jacobian"],
    )

    increments, geometry, displacement = sympy_omniwheel_model()
    sx, out = _casadi_function(
        "omniwheel", {"wheel_increments": increments, "geometry": geometry}, {"delta": displacement}
    )
    functions["omniwheel_displacement"] = ca.Function(
        "omniwheel_displacement",
        [sx["wheel_increments"], sx["geometry"]],
        [out["delta"], _jacobian_row_major(out["delta"], sx["wheel_increments"])],
        ["wheel_increments", "geometry"],
        ["delta", "jacobian"],
    )
    return functions


def evaluate_mapped(name, *arrays):
    """Outputs of process_model_functions()[name] on row arrays (n, k), one mapped call;
    each output as (n, size)."""
    arrays = [np.atleast_2d(np.asarray(a, dtype=float)) for a in arrays]
    n = arrays[0].shape[0]
    mapped = process_model_functions()[name].map(n)
    results = mapped(*[ca.DM(a.T) for a in arrays])
    results = results if isinstance(results, (tuple, list)) else (results,)
    return [np.asarray(r).T for r in results]


def _per_sample_relative(difference, reference):
    """max over entries of |difference| / max|reference| of the same sample (row):
    relative to the sample's own scale (inf if anything is non-finite)."""
    difference = np.asarray(difference, dtype=float).reshape(len(difference), -1)
    scale = np.abs(np.asarray(reference, dtype=float).reshape(len(difference), -1)).max(axis=-1)
    error = np.abs(difference) / scale[:, None]
    if not np.isfinite(error).all():
        return float("inf")
    return float(error.max()) if error.size else 0.0


def process_model_autodiff_checks(samples, seed):
    """CheckRows comparing the generated process-model Jacobians (and values) with casadi
    AD of the same sympy models on ``samples`` inputs of the specs' domains drawn with ``seed``."""
    rng = np.random.default_rng(seed)
    inputs = domains.angular_state(rng, samples)
    bearings, flat, delta = inputs["bearings"], inputs["landmarks"], inputs["delta"]
    predicted, state_jac, noise_jac, _ = generated_angular_state.angular_state_predict(bearings, flat, delta)
    ad_predicted, ad_state, ad_noise = evaluate_mapped("angular_state", bearings, flat, delta)
    predicted_error = wrap_angle(predicted - ad_predicted)
    rows = [
        CheckRow(
            "printing: angular-state θ' vs the converted sympy model",
            samples,
            float(np.abs(predicted_error).max()),
            PROCESS_VALUE_TOLERANCE,
        ),
        CheckRow(
            "F (∂d/∂p·H⁻¹) vs AD of the converted sympy θ'",
            samples,
            worst_relative_error(state_jac.reshape(samples, 9), ad_state),
            STATE_JACOBIAN_TOLERANCE,
        ),
        CheckRow(
            "printing: angular-state G vs AD of the converted sympy θ'",
            samples,
            worst_relative_error(noise_jac.reshape(samples, 9), ad_noise),
            NOISE_JACOBIAN_TOLERANCE,
        ),
    ]

    inputs = domains.omniwheel_displacement(rng, samples)
    increments, geometry = inputs["wheel_increments"], inputs["geometry"]
    displacement, wheel_jac, _ = generated_omniwheel.omniwheel_displacement(
        increments, geometry, inputs["encoder_noise"]
    )
    ad_displacement, ad_wheel_jac = evaluate_mapped("omniwheel_displacement", increments, geometry)
    rows.append(
        CheckRow(
            "printing: omniwheel Δ vs the converted sympy model",
            samples,
            _per_sample_relative(displacement - ad_displacement, ad_displacement),
            SIMPLE_MODEL_TOLERANCE,
        )
    )
    rows.append(
        CheckRow(
            "printing: omniwheel ∂Δ/∂Δφ vs AD of the converted sympy Δ",
            samples,
            _per_sample_relative(wheel_jac.reshape(samples, 9) - ad_wheel_jac, ad_wheel_jac),
            SIMPLE_MODEL_TOLERANCE,
        )
    )
    return rows
