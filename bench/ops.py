"""Operation counts: every generated function before and after CSE (the OPS dicts of
generated/py), and the same triangulation model through casadi and SymForce.

The three tools count differently, so each row says how:
* anglestate: ``derive.codegen.op_count`` (each +, −, ×, ÷, negation and call is one; x**n
  is n − 1 products), on the generated statements: the pose row includes the heading wrap
  and the reliability 1/|D|, the Jacobian row J = H⁻¹ (not an AD derivative).
* casadi: the arithmetic instructions of the SX function (inputs, outputs and constants
  not counted) after ``ca.cse``; the model's unwrapped pose, and its AD Jacobian.
* SymForce: the "total ops" its C++ code generator reports (symengine CSE) for the same
  unwrapped pose and its symbolic Jacobian.
"""

import importlib
import pkgutil

from .timing import constant_row

NON_ARITHMETIC = ("OP_INPUT", "OP_OUTPUT", "OP_CONST", "OP_PARAMETER")


def generated_ops():
    """{(module, function): (before CSE, after CSE)} from generated/py/*.py."""
    from ..generated import py as generated_py

    counts = {}
    for info in sorted(pkgutil.iter_modules(generated_py.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{generated_py.__name__}.{info.name}")
        for function, (before, after) in getattr(module, "OPS", {}).items():
            counts[(info.name, function)] = (before, after)
    return counts


def generated_rows():
    rows = []
    for (module, function), (before, after) in generated_ops().items():
        rows.append(
            constant_row(
                f"ops {module}.{function} after CSE",
                "ops",
                after,
                ratio=after / before,
                baseline=f"ops {module}.{function} before CSE ({before})",
                note=f"{before} before CSE",
            )
        )
    return rows


def casadi_counts():
    """(pose ops, pose + AD Jacobian ops) of casadi's SX functions, or None."""
    try:
        import casadi as ca

        from ..verify import sympy_casadi
    except ImportError:
        return None
    skip = {getattr(ca, name) for name in NON_ARITHMETIC if hasattr(ca, name)}
    bearings, landmarks, pose = sympy_casadi.casadi_pose_model()
    pose = ca.cse(pose)
    jacobian = ca.cse(ca.densify(ca.jacobian(pose, bearings)))

    def count(outputs):
        f = ca.Function("f", [bearings, landmarks], outputs)
        return sum(1 for k in range(f.n_instructions()) if f.instruction_id(k) not in skip)

    return count([pose]), count([pose, ca.vec(jacobian)])


def symforce_counts():
    """(pose ops, pose + Jacobian ops) from SymForce's code generator, or (None, reason)."""
    try:
        import symforce

        if symforce.__version__ != "0.12.0":
            return None, f"symforce {symforce.__version__} installed, 0.12.0 expected"
        try:
            symforce.set_epsilon_to_symbol()
        except Exception:  # already configured in this process
            pass
        import symengine
        import symforce.symbolic as sf
        from symforce.codegen import CppConfig, codegen_util
        from symforce.values import Values

        from ..verify import sympy_casadi
    except ImportError as error:
        return None, f"symforce not installed ({error.name}); pip install 'anglestate[bench]'"
    bearings, landmarks, pose = sympy_casadi.sympy_pose_model()
    inputs = Values(
        bearings=sf.V3(*[sf.Symbol(s.name) for s in bearings]),
        landmarks=sf.Matrix(6, 1, [sf.Symbol(s.name) for s in landmarks]),
    )
    pose = sf.V3(*[symengine.sympify(e) for e in pose])
    jacobian = pose.jacobian(inputs["bearings"])
    counts = []
    for outputs in (Values(pose=pose), Values(pose=pose, jacobian=jacobian)):
        counts.append(codegen_util.print_code(inputs, outputs, {}, CppConfig()).total_ops)
    return tuple(counts), None


def model_rows():
    """anglestate vs casadi vs SymForce on the triangulation model."""
    ops = generated_ops()
    ours = (ops[("triangulation", "triangulate")][1], ops[("triangulation", "triangulate_with_jacobian")][1])
    rows = []
    labels = ("pose", "pose+jacobian")
    for i, label in enumerate(labels):
        rows.append(
            constant_row(
                f"ops model {label}: anglestate",
                "ops",
                ours[i],
                note="derive.codegen.op_count; pose with wrap and 1/|D|; J = H^-1",
            )
        )
    cas = casadi_counts()
    for i, label in enumerate(labels):
        if cas is None:
            rows.append(constant_row(f"ops model {label}: casadi", "ops", float("nan"), note="casadi not installed"))
        else:
            rows.append(
                constant_row(
                    f"ops model {label}: casadi",
                    "ops",
                    cas[i],
                    ratio=cas[i] / ours[i],
                    baseline=f"ops model {label}: anglestate",
                    note="SX arithmetic instructions after ca.cse; AD Jacobian",
                )
            )
    counts, reason = symforce_counts()
    for i, label in enumerate(labels):
        if counts is None:
            rows.append(constant_row(f"ops model {label}: symforce", "ops", float("nan"), note=reason))
        else:
            rows.append(
                constant_row(
                    f"ops model {label}: symforce",
                    "ops",
                    counts[i],
                    ratio=counts[i] / ours[i],
                    baseline=f"ops model {label}: anglestate",
                    note="SymForce 0.12.0 codegen total_ops; symbolic Jacobian",
                )
            )
    return rows
