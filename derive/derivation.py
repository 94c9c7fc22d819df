"""What anglestate generates: one small function per spec, and the list of modules.

Read top to bottom like PX4's EKF2 derivation.py: each ``compute_*`` builds the sympy
expressions of one generated function from the models in this package; ``MODULES`` lists
what ``anglestate generate`` writes under generated/.
"""

import sympy as sp

from . import triangulation as tri
from .codegen import Argument, Module, Spec, generate_files, intermediate_symbols, output
from .functions import Fabs

BEARINGS = Argument("bearings", (3,), "bearings θ1, θ2, θ3 to landmarks 1..3 in the robot frame (rad)")
LANDMARKS = Argument("landmarks", (6,), "landmark positions x1, y1, x2, y2, x3, y3 (m)")
SIGMA = Argument("sigma", (3,), "standard deviations σ1, σ2, σ3 of the bearing noise (rad)")

POSE_DOC = "pose x, y (m) and heading ψ (rad) wrapped to (−π, π]"
RELIABILITY_DOC = ("1/|D|, Pierlot's reliability (1/m²); infinite or NaN on the circle through "
                   "the landmarks, the true singularity")


POSITION = sp.Matrix(sp.symbols("position_x position_y", real=True))


def _position_stage(bearings, landmarks):
    """Intermediates (position_x, position_y) of the homogeneous form, the wrapped pose
    and the reliability 1/|D|."""
    (x, y), det_h, sine_product = tri.homogeneous_position_and_determinant(bearings, landmarks)
    pose = tri.wrapped_pose(POSITION, bearings, landmarks)
    reliability = tri.reliability_from_homogeneous(det_h, sine_product)
    return ((POSITION[0], x), (POSITION[1], y)), pose, reliability


def _jacobian_stage(landmarks):
    """Intermediates jacobian_0..8 = H⁻¹ at the position, and J as a matrix of them."""
    jacobian, definitions = intermediate_symbols("jacobian", tri.pose_jacobian(POSITION, landmarks))
    return definitions, jacobian


def compute_triangulate():
    b, lm = BEARINGS.symbols(), LANDMARKS.symbols()
    position, pose, reliability = _position_stage(b, lm)
    return Spec("triangulate", "Pose from three bearings, homogeneous ToTal form (no pseudo-singularity).",
                (BEARINGS, LANDMARKS),
                (output("pose", (3,), POSE_DOC, pose),
                 output("reliability", (), RELIABILITY_DOC, reliability)),
                position)


def compute_triangulate_with_jacobian():
    b, lm = BEARINGS.symbols(), LANDMARKS.symbols()
    position, pose, reliability = _position_stage(b, lm)
    jacobian_definitions, jacobian = _jacobian_stage(lm)
    return Spec("triangulate_with_jacobian", "Pose and J = ∂(x, y, ψ)/∂θ = H⁻¹ at the triangulated pose.",
                (BEARINGS, LANDMARKS),
                (output("pose", (3,), POSE_DOC, pose),
                 output("jacobian", (3, 3), "row-major ∂pose/∂bearings", jacobian),
                 output("reliability", (), RELIABILITY_DOC, reliability)),
                position + jacobian_definitions)


def compute_pose_hessian_diagonal():
    b, lm = BEARINGS.symbols(), LANDMARKS.symbols()
    position, _, reliability = _position_stage(b, lm)
    jacobian_definitions, jacobian = _jacobian_stage(lm)
    hessian = tri.pose_hessian_diagonal(POSITION, lm, jacobian)
    return Spec("pose_hessian_diagonal", "Second derivatives ∂²pose/∂θk² (row: pose component, column: k).",
                (BEARINGS, LANDMARKS),
                (output("hessian_diagonal", (3, 3), "row-major [a, k] = ∂²pose_a/∂θk²", hessian),
                 output("reliability", (), RELIABILITY_DOC, reliability)),
                position + jacobian_definitions)


def compute_pose_covariance():
    b, lm, sigma = BEARINGS.symbols(), LANDMARKS.symbols(), SIGMA.symbols()
    position, _, reliability = _position_stage(b, lm)
    jacobian_definitions, jacobian = _jacobian_stage(lm)
    covariance = tri.first_order_covariance(jacobian, sigma)
    return Spec("pose_covariance", "First-order pose covariance J diag(σ²) Jᵀ (paper, Section 3).",
                (BEARINGS, LANDMARKS, SIGMA),
                (output("covariance", (3, 3), "row-major pose covariance (m², m·rad, rad²)", covariance),
                 output("reliability", (), RELIABILITY_DOC, reliability)),
                position + jacobian_definitions)


def compute_pose_bias():
    b, lm, sigma = BEARINGS.symbols(), LANDMARKS.symbols(), SIGMA.symbols()
    position, _, reliability = _position_stage(b, lm)
    jacobian_definitions, jacobian = _jacobian_stage(lm)
    bias = tri.second_order_bias(tri.pose_hessian_diagonal(POSITION, lm, jacobian), sigma)
    return Spec("pose_bias", "Second-order pose bias ½ Σk ∂²pose/∂θk² σk² (paper, Section 3).",
                (BEARINGS, LANDMARKS, SIGMA),
                (output("bias", (3,), "expected pose error E[pose_est − pose] (m, m, rad)", bias),
                 output("reliability", (), RELIABILITY_DOC, reliability)),
                position + jacobian_definitions)


def compute_triangulate_total():
    b, lm = BEARINGS.symbols(), LANDMARKS.symbols()
    position, det = tri.total_position_and_determinant(b, lm)
    return Spec("triangulate_total", "Published ToTal (cot clamped to ±1e8), kept as a reference form.",
                (BEARINGS, LANDMARKS),
                (output("pose", (3,), POSE_DOC, tri.wrapped_pose(position, b, lm)),
                 output("reliability", (), RELIABILITY_DOC, Fabs(1 / det))))


def compute_triangulate_font_llagunes():
    b, lm = BEARINGS.symbols(), LANDMARKS.symbols()
    position = tri.font_llagunes_position(b, lm)
    return Spec("triangulate_font_llagunes",
                "The paper's Eq. A.7 (singular where the robot is on the normal to L2L3 at L2).",
                (BEARINGS, LANDMARKS),
                (output("pose", (3,), POSE_DOC, tri.wrapped_pose(position, b, lm)),))


def modules():
    """Every generated module, in the order they are written."""
    return (
        Module("triangulation",
               "Three-landmark triangulation, its Jacobian, covariance and bias.",
               (compute_triangulate(), compute_triangulate_with_jacobian(),
                compute_pose_hessian_diagonal(), compute_pose_covariance(), compute_pose_bias(),
                compute_triangulate_total(), compute_triangulate_font_llagunes()),
               c_source_template="c/triangulation.c.jinja",
               c_header_template="c/triangulation.h.jinja"),
    )


STATIC_TEMPLATES = {
    "py/package_init.py.jinja": "__init__.py",
    "py/subpackage_init.py.jinja": "py/__init__.py",
    "c/anglestate_common.h.jinja": "c/anglestate_common.h",
    "c/anglestate.h.jinja": "c/anglestate.h",
}


def generate():
    """{path relative to generated/: text} for everything anglestate generates."""
    return generate_files(modules(), STATIC_TEMPLATES)
