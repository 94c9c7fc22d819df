"""Generic tests from the specs alone: every declared derivative against finite
differences, every C and scalar kernel against its NumPy kernel on its spec's domain, the
registry against the modules, and a new spec (the README's worked example) generated and
verified without any code of its own."""

import importlib
import re
import subprocess
import sys

import numpy as np
import pytest
from cbuild import REPO, STRICT_FLAGS, compiler

from anglestate.derive import codegen, derivation
from anglestate.generated.py import registry
from anglestate.verify import registry_checks as rc
from anglestate.verify import spec_checks

KERNELS = {name: registry.kernel(name) for name in registry.FUNCTIONS}
SPECS = spec_checks.specs()
DERIVATIVES = [(name, d) for name, spec in SPECS.items() for d in spec.derivatives]
SAMPLES = 200
README = REPO / "README.md"


def _id(item):
    name, derivative = item
    return f"{name}.{derivative.output}.{derivative.source or name}.{derivative.of}"


def _derivative_row(name, derivative, kernels=KERNELS, samples=SAMPLES):
    spec = SPECS[name]
    inputs = spec_checks.sample(spec, np.random.default_rng(7), samples)
    return spec_checks.derivative_row(spec, derivative, inputs, SPECS, kernels)


def test_the_registry_lists_every_spec_with_its_declarations():
    specs = {spec.name: (module.name, spec) for module in derivation.modules() for spec in module.specs}
    assert set(registry.FUNCTIONS) == set(specs)
    for name, function in registry.FUNCTIONS.items():
        module, spec = specs[name]
        assert function.module == module
        assert [(a.name, a.shape) for a in function.inputs] == [(a.name, a.shape) for a in spec.inputs]
        outputs = [(o.argument.name, o.argument.shape) for o in spec.outputs]
        assert [(a.name, a.shape) for a in function.outputs] == outputs
        assert (function.in_place, function.backends) == (spec.in_place, spec.backends)
        assert [a.angles for a in function.outputs] == [o.angles for o in spec.outputs]


@pytest.mark.parametrize("item", DERIVATIVES, ids=_id)
def test_declared_derivative_matches_finite_differences(item):
    row = _derivative_row(*item)
    assert row.passed, (row.name, row.worst, row.tolerance)


def test_a_wrong_derivative_fails_its_check():
    name = "triangulate_with_jacobian"
    (derivative,) = SPECS[name].derivatives

    def wrong(*inputs):
        pose, jacobian, reliability = KERNELS[name](*inputs)
        jacobian = jacobian.copy()
        jacobian[..., 1, 2] *= 1 + 1e-5  # one entry off by 1e-5 of itself
        return pose, jacobian, reliability

    row = _derivative_row(name, derivative, {**KERNELS, name: wrong}, 50)
    assert not row.passed and row.worst > 10 * row.tolerance


@pytest.mark.parametrize("derivative", SPECS["pose_hessian_diagonal"].derivatives, ids=["of J", "second order"])
def test_a_wrong_second_derivative_fails_its_check(derivative):
    name = "pose_hessian_diagonal"

    def wrong(*inputs):
        hessian, reliability = KERNELS[name](*inputs)
        return hessian * (1 + 1e-3), reliability

    assert not _derivative_row(name, derivative, {**KERNELS, name: wrong}, 50).passed


@pytest.fixture(scope="module")
def c_library(tmp_path_factory):
    path = compiler()  # skip, or fail under ANGLESTATE_REQUIRE_CC=1, without one
    return rc.build_c_library(REPO / "generated" / "c", tmp_path_factory.mktemp("registry") / "libgenerated.so", path)


C_FUNCTIONS = [name for name, f in registry.FUNCTIONS.items() if {"c", "py"} <= set(f.backends)]


@pytest.mark.parametrize("name", C_FUNCTIONS)
def test_c_kernel_matches_numpy_kernel(c_library, name):
    function = registry.FUNCTIONS[name]
    inputs = spec_checks.sample(SPECS[name], np.random.default_rng(11), SAMPLES)
    worst, same_nan = rc.c_error(c_library, function, KERNELS[name], inputs)
    assert same_nan and worst <= rc.C_TOLERANCE, (name, worst)


def test_a_numpy_kernel_off_by_an_ulp_scale_error_fails_the_c_check(c_library):
    name = "pose_compose"
    function = registry.FUNCTIONS[name]

    def off(*inputs):
        pose, state_jacobian, noise_jacobian = KERNELS[name](*inputs)
        return pose * (1 + 1e-10), state_jacobian, noise_jacobian

    worst, _ = rc.c_error(c_library, function, off, spec_checks.sample(SPECS[name], np.random.default_rng(3), 20))
    assert worst > rc.C_TOLERANCE


# ---- a new spec, from the README's worked example, with no test code of its own ------


def readme_example():
    """The README's worked example of adding a function: the python block of the
    "Regenerating" section that defines compute_bearing_to_fourth_landmark."""
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)
    (block,) = [b for b in blocks if "def compute_bearing_to_fourth_landmark" in b]
    return block


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    """The README's spec generated alone into a temporary package: (its registry module,
    its C folder, the files, the spec)."""
    namespace = {}
    exec(compile(readme_example(), "README.md", "exec"), namespace)
    spec = namespace["compute_bearing_to_fourth_landmark"]()
    modules = (codegen.Module("toy", "The README's example.", (spec,)),)
    files = codegen.generate_files(modules, derivation.STATIC_TEMPLATES, derivation.constants())
    root = tmp_path_factory.mktemp("toy")
    codegen.write_files(files, root / "toygen")
    sys.path.insert(0, str(root))
    try:
        toy_registry = importlib.import_module("toygen.py.registry")
    finally:
        sys.path.remove(str(root))
    return toy_registry, root / "toygen" / "c", files, spec


def _toy_kernels(toy_registry):
    return {name: toy_registry.kernel(name) for name in toy_registry.FUNCTIONS}


def test_the_new_spec_is_generated_for_both_backends(toy):
    toy_registry, c_folder, files, _ = toy
    assert set(toy_registry.FUNCTIONS) == {"bearing_to_fourth_landmark"}
    assert "py/toy.py" in files and "c/anglestate_toy.c" in files and "c/anglestate_toy.h" in files
    assert all(len(line) <= codegen.LINE_WIDTH for text in files.values() for line in text.splitlines())


def test_the_new_spec_is_verified_from_its_declarations(toy):
    """Its reference rows (bearing, Jacobian) and its FD row, as `anglestate verify` runs them."""
    toy_registry, _, _, spec = toy
    rows = spec_checks.spec_rows(spec, np.random.default_rng(1), SAMPLES, {spec.name: spec}, _toy_kernels(toy_registry))
    assert [row.name.split(" vs ")[0] for row in rows] == [
        f"{spec.name}.{o}" for o in ("bearing", "jacobian", "jacobian")
    ]
    assert all(row.passed and row.samples == SAMPLES for row in rows), rows


def test_the_new_spec_c_matches_numpy(toy, tmp_path):
    path = compiler()
    toy_registry, c_folder, _, spec = toy
    library = rc.build_c_library(c_folder, tmp_path / "libtoy.so", path)
    kernels = _toy_kernels(toy_registry)
    rows = rc.c_rows(toy_registry.FUNCTIONS, {spec.name: spec}, kernels, library, np.random.default_rng(2), SAMPLES)
    assert len(rows) == 1 and rows[0].passed, rows


@pytest.mark.parametrize("name", ["gcc", "clang"])
@pytest.mark.parametrize("real", ["double", "float"])
def test_all_c_is_clean_under_the_strict_warnings_of_both_compilers(name, real, tmp_path):
    """The generated C and the C filter compile with -Wall -Wextra -Wpedantic -Wconversion
    -Wdouble-promotion -Werror under gcc and clang (their warning sets differ), in both
    real types."""
    from fuzz.build import require

    path = require(name)
    defines = ["-DANGLESTATE_USE_FLOAT"] if real == "float" else []
    flags = [f for f in STRICT_FLAGS if f not in ("-shared", "-fPIC")]
    for source in [*(REPO / "generated" / "c").glob("*.c"), *(REPO / "runtime" / "c").glob("*.c")]:
        result = subprocess.run(
            [path, *flags, *defines, f"-I{REPO / 'generated' / 'c'}", "-c", str(source), "-o", str(tmp_path / "x.o")],
            capture_output=True,
            text=True,
        )
        assert result.returncode == 0, f"{name} ({real}) on {source.name}:\n{result.stderr}"


# ---- the scalar backend ----------------------------------------------------------------

SCALAR_FUNCTIONS = [name for name, f in registry.FUNCTIONS.items() if {"scalar", "py"} <= set(f.backends)]


def test_every_function_has_a_scalar_kernel():
    assert set(SCALAR_FUNCTIONS) == set(registry.FUNCTIONS)
    with pytest.raises(KeyError, match="not a function"):
        registry.scalar_kernel("not a function")


@pytest.mark.parametrize("name", SCALAR_FUNCTIONS)
def test_scalar_kernel_matches_numpy_kernel(name):
    (row,) = rc.scalar_rows(
        {name: registry.FUNCTIONS[name]},
        SPECS,
        KERNELS,
        {name: registry.scalar_kernel(name)},
        np.random.default_rng(12),
        SAMPLES,
    )
    assert row.passed, row


def test_scalar_kernel_falls_back_to_numpy_where_floats_raise():
    """A division by zero (a pose on its landmark) and NaN input: NumPy's inf and NaN."""
    bearing, jacobian = registry.scalar_kernel("bearing_to_landmark")((1.0, 2.0, 0.0), (1.0, 2.0))
    with np.errstate(all="ignore"):
        want_bearing, want_jacobian = KERNELS["bearing_to_landmark"](np.array([1.0, 2.0, 0.0]), np.array([1.0, 2.0]))
    np.testing.assert_array_equal(bearing, want_bearing)
    np.testing.assert_array_equal(jacobian, want_jacobian.reshape(-1))
    pose, f, g = registry.scalar_kernel("pose_compose")((0.0, 0.0, float("nan")), (0.1, 0.0, 0.0))
    assert isinstance(pose, tuple) and len(f) == 9 and np.isnan(pose[2])


def test_a_scalar_kernel_off_by_an_ulp_fails_its_check():
    name = "pose_compose"
    scalar = registry.scalar_kernel(name)

    def off(*inputs):
        pose, f, g = scalar(*inputs)
        return (pose[0] * (1 + 2**-52), pose[1], pose[2]), f, g

    (row,) = rc.scalar_rows({name: registry.FUNCTIONS[name]}, SPECS, KERNELS, {name: off}, np.random.default_rng(3), 20)
    assert not row.passed


def test_the_new_spec_scalar_matches_numpy(toy):
    toy_registry, _, _, spec = toy
    scalars = {name: toy_registry.scalar_kernel(name) for name in toy_registry.FUNCTIONS}
    rows = rc.scalar_rows(
        toy_registry.FUNCTIONS,
        {spec.name: spec},
        _toy_kernels(toy_registry),
        scalars,
        np.random.default_rng(4),
        SAMPLES,
    )
    assert len(rows) == 1 and rows[0].passed, rows
