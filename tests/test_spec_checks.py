"""A spec's verification declarations (reference, compared outputs, domain, derivative
tolerances) are required when it is built, and what verify runs from them has power: a
wrong reference or a wrong declared derivative fails `anglestate verify`."""

import dataclasses

import casadi as ca
import numpy as np
import pytest

from anglestate.cli.main import main
from anglestate.derive import derivation, metrics
from anglestate.derive.codegen import Compared, Derivative
from anglestate.derive.references import pose_ekf, se2
from anglestate.verify import spec_checks

SEED = 20250301
COMPOSE = derivation.compute_pose_compose()


def test_the_declarations_are_those_of_the_spec():
    assert COMPOSE.reference is pose_ekf.pose_compose
    assert [c.output for c in COMPOSE.compared] == ["pose_next", "state_jacobian", "noise_jacobian"]
    assert all(d.tolerance > 0 for spec in spec_checks.specs().values() for d in spec.derivatives)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"reference": None}, "spec pose_compose: no reference"),
        ({"domain": None}, "spec pose_compose: no domain"),
        ({"compared": COMPOSE.compared[:2]}, r"spec pose_compose: compared= .* missing \['noise_jacobian'\]"),
        ({"compared": ()}, "spec pose_compose: compared= must hold one Compared per output"),
        (
            {"compared": COMPOSE.compared + (Compared("pose", "x", metrics.POSE, 1e-14),)},
            r"spec pose_compose: compared= .* unknown \['pose'\]",
        ),
        (
            {"compared": (dataclasses.replace(COMPOSE.compared[0], tolerance=None),) + COMPOSE.compared[1:]},
            "spec pose_compose: .* a positive tolerance",
        ),
        (
            {"compared": (dataclasses.replace(COMPOSE.compared[0], metric="pose"),) + COMPOSE.compared[1:]},
            "spec pose_compose: .* needs a Metric",
        ),
        (
            {"derivatives": (Derivative("state_jacobian", "pose_next", "pose"),)},
            "spec pose_compose: .* needs a positive tolerance",
        ),
        (
            {"derivatives": (Derivative("state_jacobian", "pose_next", "pose", tolerance=1e-10, step=0.0),)},
            "spec pose_compose: .* needs a positive tolerance and step",
        ),
        (
            {"derivatives": (Derivative("state_jacobian", "pose_next", "pose", tolerance=1e-10, order=2),)},
            "spec pose_compose: .* order 2 with diagonal",
        ),
    ],
)
def test_a_spec_missing_a_declaration_is_refused_when_built(changes, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(COMPOSE, **changes)


def _rows(spec, samples=300):
    return {row.name: row for row in spec_checks.spec_rows(spec, np.random.default_rng(SEED), samples, *_context(spec))}


def _context(spec):
    specs = {**spec_checks.specs(), spec.name: spec}
    return specs, spec_checks.Kernels()


def _composed_the_other_way(pose, delta):
    """Δ ⊕ pose instead of pose ⊕ Δ: a plausible slip, right at ψ = 0 only."""
    product = se2.matrix(delta) @ se2.matrix(pose)
    composed = ca.vertcat(product[0, 2], product[1, 2], pose[2] + delta[2])
    return {
        "pose_next": composed,
        "state_jacobian": ca.jacobian(composed, pose),
        "noise_jacobian": ca.jacobian(composed, delta),
    }


def test_a_wrong_reference_fails_its_rows():
    rows = _rows(dataclasses.replace(COMPOSE, reference=_composed_the_other_way))
    for output in ("pose_next", "state_jacobian", "noise_jacobian"):
        (row,) = [r for name, r in rows.items() if name.startswith(f"pose_compose.{output} vs ") and "FD" not in name]
        assert not row.passed and row.worst > 1e6 * row.tolerance, row
    assert all(r.passed for name, r in rows.items() if "FD" in name)  # the derivatives are still right


def test_a_wrong_declared_derivative_fails_its_row():
    # G = ∂(pose ⊕ Δ)/∂Δ declared as the derivative by the pose
    wrong = Derivative("noise_jacobian", "pose_next", "pose", step=1e-3, tolerance=1e-10)
    rows = _rows(dataclasses.replace(COMPOSE, derivatives=(COMPOSE.derivatives[0], wrong)))
    (row,) = [r for name, r in rows.items() if name.startswith("pose_compose.noise_jacobian vs central FD")]
    assert not row.passed and row.worst > 1e6 * row.tolerance, row
    assert sum(not r.passed for r in rows.values()) == 1


def test_verify_fails_on_a_wrong_reference(monkeypatch, capsys):
    specs = {**spec_checks.specs(), "pose_compose": dataclasses.replace(COMPOSE, reference=_composed_the_other_way)}
    monkeypatch.setattr(spec_checks, "specs", lambda: specs)
    status = main(["verify", "--samples", "200", "--monte-carlo", "20000"])
    out, err = capsys.readouterr()
    assert status == 1
    assert "pose_compose.pose_next vs SE(2) matrix product" in err


def test_a_domain_that_does_not_draw_the_inputs_is_refused():
    def no_delta(rng, n):
        return {"pose": np.zeros((n, 3))}

    spec = dataclasses.replace(COMPOSE, domain=no_delta)
    with pytest.raises(ValueError, match=r"spec pose_compose: its domain draws \['pose'\]"):
        spec_checks.sample(spec, np.random.default_rng(SEED), 5)

    def short(rng, n):
        return {"pose": np.zeros((n, 3)), "delta": np.zeros((n - 1, 3))}

    with pytest.raises(ValueError, match="spec pose_compose: domain input delta has shape"):
        spec_checks.sample(dataclasses.replace(COMPOSE, domain=short), np.random.default_rng(SEED), 5)


def test_a_reference_that_does_not_compute_the_outputs_is_refused():
    def two_outputs(pose, delta):
        return {"pose_next": pose + delta, "state_jacobian": ca.SX.eye(3)}

    spec = dataclasses.replace(COMPOSE, reference=two_outputs)
    with pytest.raises(ValueError, match="spec pose_compose: its reference returns"):
        _rows(spec, 5)

    def wrong_size(pose, delta):
        return {"pose_next": pose[:2], "state_jacobian": ca.SX.eye(3), "noise_jacobian": ca.SX.eye(3)}

    with pytest.raises(ValueError, match="spec pose_compose: its reference's output sizes"):
        _rows(dataclasses.replace(COMPOSE, reference=wrong_size), 5)
