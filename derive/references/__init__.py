"""The independent references of the specs: one module per model, in casadi.

Nothing here is converted from the sympy models of derive/: each value is written again
in casadi's own symbols from the equations (mathematics.md, the paper), by a route chosen
to share no algebra with derive/, and each derivative output is casadi's algorithmic
differentiation (``ca.jacobian``) of that independent value. So comparing a generated
kernel with its reference checks the model and its derivatives at once: a wrong formula
in derive/ fails the value rows, a wrong derivative the derivative rows. A spec names its
reference function (``Spec.reference``, ``reference(*inputs) -> {output: value}``);
model.py turns it into a casadi Function with the spec's names and evaluates it.

The modules import casadi, numpy and each other, never sympy or another derive/ module
(tests/test_autodiff.py). Wrapped angle outputs are compared modulo 2π (the metrics of
derive/metrics.py): the references never wrap, and nothing is differentiated through a wrap.
"""

from . import (  # noqa: F401
    angular_state,
    bearing_fit,
    calibration,
    differential_drive,
    ekf_steps,
    mount,
    omniwheel,
    pose_ekf,
    position_sigma,
    se2,
    triangulation,
)
