"""Each filter step is written once (issue 23): a change to a rule in its one place in
derive/programs/ reaches both backends. The gate (derive/programs/checks.py ``gated``: a
detection is refused when ν²/S exceeds the χ²₁ threshold) is changed in a copy of the
programs to refuse only beyond four times the threshold; the copy is printed (C and
Python), the C built, and a detection whose ν²/S lies between one and four thresholds is
refused by both backends of today's programs and accepted by both of the changed ones;
one beyond four thresholds is refused by all four. And C source lives only in .c/.h files and
templates, never in a Python string."""

import ast
import importlib
import math
import re
import shutil
import sys

import pytest
from cbuild import REPO, build_shared, missing

from anglestate.derive import derivation, translate
from anglestate.generated.py import angular_ekf, angular_ekf_ctypes, pose_filter, pose_filter_ctypes
from anglestate.runtime import cbuild
from anglestate.runtime.consistency import chi2_quantile

GATE = chi2_quantile(0.99, 1)
LANDMARKS = [0.0, 4.0, -3.5, -2.0, 3.5, -2.0]
POSE = [0.3, 0.1, 0.2]
COVARIANCE = [1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-5]
SIGMA = 1e-3


GATE_RULE = "    return threshold > 0.0 and nis > threshold\n"
"""The gate's one place (derive/programs/checks.py)."""


def _rendered(tmp_path_factory, package_name, replacement):
    """(the generated Python modules, the C library) of the programs with GATE_RULE
    replaced, the C built with the strict warnings as errors."""
    if cbuild.compiler() is None:
        missing("no C compiler ($CC or cc)")
    root = tmp_path_factory.mktemp(package_name)
    programs = root / "programs"
    shutil.copytree(translate.PROGRAMS_DIR, programs)
    checks = programs / "checks.py"
    text = checks.read_text()
    assert text.count(GATE_RULE) == 1
    checks.write_text(text.replace(GATE_RULE, replacement))
    package = root / package_name
    shutil.copytree(REPO / "generated", package)
    for path, content in derivation.render_programs(programs).items():
        (package / path).write_text(content)
    (package / "__init__.py").write_text("")
    sys.path.insert(0, str(root))
    try:
        modules = {
            name: importlib.import_module(f"{package_name}.py.{name}")
            for name in ("angular_ekf", "angular_ekf_ctypes", "pose_filter", "pose_filter_ctypes")
        }
    finally:
        sys.path.remove(str(root))
    library = build_shared(sorted((package / "c").glob("*.c")), root, include_dirs=[package / "c"], name=package_name)
    return modules, library


@pytest.fixture(scope="module")
def changed(tmp_path_factory):
    """The generated Python package and C library of programs whose gate is 4x looser."""
    return _rendered(tmp_path_factory, "changed_generated", "    return threshold > 0.0 and nis > 4.0 * threshold\n")


@pytest.fixture(scope="module")
def regrouped(tmp_path_factory):
    """The same gate written as an ``or`` of ``and``s: the C printing must parenthesize
    the ``and``s (-Wparentheses under -Werror otherwise refuses to build it)."""
    rule = "    return threshold > 0.0 and nis > threshold or threshold > 0.0 and nis > threshold and nis > 0.0\n"
    return _rendered(tmp_path_factory, "regrouped_generated", rule)


def _innovation(factor):
    """A bearing to landmark 0 whose ν²/S at the start is ``factor`` gate thresholds."""
    dx, dy = LANDMARKS[0] - POSE[0], LANDMARKS[1] - POSE[1]
    d2 = dx * dx + dy * dy
    h = [dy / d2, -dx / d2, -1.0]
    p = COVARIANCE
    s = sum(h[i] * p[3 * i + j] * h[j] for i in range(3) for j in range(3)) + SIGMA * SIGMA
    return math.atan2(dy, dx) - POSE[2] + math.sqrt(factor * GATE * s)


def _accepts(module, binding, lib, factor):
    """(Python printing accepts, C printing accepts) a detection of ν²/S = factor x gate."""
    results = []
    for backend in ("python", "c"):
        if backend == "python":
            calls = module
            state = module.AngularEkf() if hasattr(module, "AngularEkf") else module.PoseEkf()
        else:
            calls = binding.bind(lib)
            state = calls.new_state()
        init = calls.init
        if hasattr(module, "AngularEkf"):
            status = init(state, 3, LANDMARKS, POSE, COVARIANCE, SIGMA, GATE, 1e-9, None)
        else:
            status = init(state, 3, LANDMARKS, POSE, COVARIANCE, SIGMA, GATE, None)
        assert status == 0
        status, accepted = calls.update(state, 0, _innovation(factor))
        assert status == 0
        results.append(accepted == 1)
    return results


@pytest.mark.parametrize("name", ["angular_ekf", "pose_filter"])
def test_the_gate_changed_in_its_one_place_changes_both_backends(changed, name):
    modules, library = changed
    today = {"angular_ekf": (angular_ekf, angular_ekf_ctypes), "pose_filter": (pose_filter, pose_filter_ctypes)}
    lib = cbuild.library()
    module, binding = today[name]
    assert _accepts(module, binding, lib, 0.5) == [True, True]
    assert _accepts(module, binding, lib, 2.0) == [False, False]  # today: refused by both
    assert _accepts(module, binding, lib, 6.0) == [False, False]
    changed_module, changed_binding = modules[name], modules[f"{name}_ctypes"]
    assert _accepts(changed_module, changed_binding, library, 0.5) == [True, True]
    assert _accepts(changed_module, changed_binding, library, 2.0) == [True, True]  # changed: accepted by both
    assert _accepts(changed_module, changed_binding, library, 6.0) == [False, False]


@pytest.mark.parametrize("name", ["angular_ekf", "pose_filter"])
def test_an_and_inside_an_or_prints_as_c_that_builds_strictly_and_decides_the_same(regrouped, name):
    modules, library = regrouped
    module, binding = modules[name], modules[f"{name}_ctypes"]
    assert _accepts(module, binding, library, 0.5) == [True, True]
    assert _accepts(module, binding, library, 2.0) == [False, False]


C_SOURCE = re.compile("#" + r"include|\)\s*\{[^{}]*;[^{}]*\}", re.S)
"""What only C source has: an include directive, or a block with statements after a parenthesis."""


def test_no_c_source_in_a_python_string():
    """C lives in .c/.h files and templates: no Python module of the project holds C source
    in a string (the C of a filter, a shim or a harness is a file the C build compiles)."""
    found = []
    for path in sorted(REPO.glob("**/*.py")):
        parts = path.relative_to(REPO).parts
        if parts[0] in (".venv", "build", ".git") or "site-packages" in parts:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and C_SOURCE.search(node.value):
                found.append(f"{path.relative_to(REPO)}:{node.lineno}")
    assert not found, found
