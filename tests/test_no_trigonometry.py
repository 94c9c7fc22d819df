"""No trigonometry in runtime/ outside generated code: every sine, cosine, arctangent and
sinc the runtime evaluates comes from a generated kernel (a spec, derive/), never from a
call of its own (issue 23: composition, between, the bearings and the exact arc were each
written again by hand).

Read with ``ast`` from the sources: a call or reference to a trigonometric function of
numpy or math (``np.sin``, ``numpy.arctan2``, ``math.atan2``, ``np.sinc``, ...), such a
function imported by name (``from math import cos``), or a trigonometric helper of the
generated code (``_sin_cos``, ``_atan2``, ``_sinc``, ... of generated/py/_helpers.py)
imported into runtime/."""

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

TRIGONOMETRIC = {
    "sin", "cos", "tan", "arcsin", "arccos", "arctan", "arctan2", "asin", "acos", "atan", "atan2", "sinc",
    "deg2rad", "rad2deg", "radians", "degrees",
}  # fmt: skip
"""The names of trigonometric functions (numpy's and math's)."""

MODULES = {"numpy", "math", "cmath"}

HELPERS = ("_sin", "_cos", "_atan", "_sinc", "_tan")
"""Prefixes of the generated trigonometric helpers (_sin_cos, _sin_cos_float, _atan2, _sinc, ...)."""


def trigonometry(path):
    """['file:line: what'] of every trigonometric call, reference or import in a source."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    aliases = set()  # the names numpy, math and cmath are bound to
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            aliases |= {alias.asname or alias.name for alias in node.names if alias.name in MODULES}
        elif isinstance(node, ast.ImportFrom):
            for alias in node.names:
                if (node.module in MODULES and alias.name in TRIGONOMETRIC) or alias.name.startswith(HELPERS):
                    found.append(f"{path.name}:{node.lineno}: imports {alias.name} from {node.module}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr in TRIGONOMETRIC:
            base = node.value
            if isinstance(base, ast.Name) and base.id in aliases:
                found.append(f"{path.name}:{node.lineno}: {base.id}.{node.attr}")
    return found


RUNTIME = sorted((REPO / "runtime").rglob("*.py"))


def test_the_runtime_has_sources():
    assert len(RUNTIME) > 20


@pytest.mark.parametrize("path", RUNTIME, ids=lambda p: str(p.relative_to(REPO)))
def test_no_trigonometry_in_the_runtime(path):
    assert trigonometry(path) == []


@pytest.mark.parametrize(
    "line",
    [
        "import numpy as np\nx = np.arctan2(1.0, 2.0)",
        "import numpy\nf = numpy.sin",
        "import math\nx = math.atan2(1.0, 2.0)",
        "import math as m\nx = m.cos(1.0)",
        "from math import sin",
        "from numpy import sinc",
        "from ..generated.py._helpers import _sin_cos_float",
        "from ..generated.py._helpers import _atan2",
    ],
)
def test_a_trigonometric_call_is_found(tmp_path, line):
    probe = tmp_path / "probe.py"
    probe.write_text(line + "\n")
    assert len(trigonometry(probe)) == 1, line


def test_what_is_not_trigonometry_passes(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text(
        "import math\nimport numpy as np\nfrom ..generated.py._helpers import _wrap_angle\n"
        "x = math.hypot(1.0, 2.0) + np.sqrt(2.0) + math.log(2.0)\nsin = 1.0\n"
    )
    assert trigonometry(probe) == []
