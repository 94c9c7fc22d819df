"""Build and run the C timing harness (bench/c/harness.c).

One executable per flag set links the harness, the plain C ToTal (bench/c/total_reference.c),
every generated C file (the C filters among them: the C printing of derive/programs/),
the hand-written C filter they replaced (BASELINE_FILTER, from git) and casadi's generated
C of the same model: all compiled by the same compiler (runtime/cbuild.py's $CC or cc) with
the same flags.
"""

import os
import pathlib
import subprocess
import tempfile

import numpy as np

from .timing import Row

HERE = pathlib.Path(__file__).resolve().parent
BENCH_C = HERE / "c"
REPO = HERE.parent
GENERATED_C = REPO / "generated" / "c"
RUNTIME_C = REPO / "runtime" / "c"

FLAG_SETS = {
    "O2": ["-O2"],
    "O3-native": ["-O3", "-march=native"],
}
COMMON_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-ffp-contract=off"]
"""runtime/cbuild.py's language and floating-point flags with warnings (each FLAG_SETS entry adds its -O)."""


class Unavailable(Exception):
    """A benchmark group cannot run here (no compiler, casadi missing...)."""


def compiler():
    """runtime/cbuild.py's compiler ($CC or cc) as one command string, or raise Unavailable."""
    from ..runtime import cbuild

    command = cbuild.compiler()
    if command is None:
        raise Unavailable("no C compiler ($CC or cc)")
    return command[0] if len(command) == 1 else " ".join(command)


def compiler_version():
    try:
        result = subprocess.run([compiler(), "--version"], capture_output=True, text=True)
    except Unavailable:
        return None
    return result.stdout.splitlines()[0] if result.stdout else None


def casadi_sources(folder):
    """Write casadi's generated C for the homogeneous pose model and its AD Jacobian into
    folder (anglestate_casadi.c/.h); return the .c path, or None without casadi."""
    try:
        import casadi as ca

        from ..verify import sympy_casadi
    except ImportError:
        return None
    bearings, landmarks, pose = sympy_casadi.casadi_pose_model()
    pose = ca.cse(pose)
    jacobian = ca.cse(ca.densify(ca.jacobian(pose, bearings)))
    functions = [
        ca.Function("casadi_pose", [bearings, landmarks], [pose]),
        ca.Function("casadi_pose_jacobian", [bearings, landmarks], [pose, ca.reshape(jacobian.T, 9, 1)]),
    ]
    for f in functions:
        if f.sz_w() > 256 or f.sz_iw() > 64:
            raise RuntimeError(f"casadi work arrays too large for the harness: {f.sz_w()}, {f.sz_iw()}")
    generator = ca.CodeGenerator("anglestate_casadi.c", {"with_header": True})
    for f in functions:
        generator.add(f)
    generator.generate(str(folder) + os.sep)
    return pathlib.Path(folder) / "anglestate_casadi.c"


BASELINE_FILTER = "6395f2f"
"""The commit whose hand-written C angular-state filter (runtime/c/anglestate_angular_ekf.c,
n landmarks and the mount: the last before issue 23 wrote the filters once) is the anchor
of the C filter rows, each run timed with it beside today's generated filter, built from
``git show`` of its source."""


def baseline_filter_sources(folder, commit=BASELINE_FILTER):
    """Write the C filter of ``commit`` into folder as baseline_angular_ekf.{h,c}, its
    public names renamed (anglestate_angular_ekf -> baseline_angular_ekf, ANGLESTATE_EKF_ ->
    BASELINE_EKF_) so that it links beside today's; return (the .c path, None), or (None,
    the reason) without git or the commit."""
    texts = {}
    for suffix in ("h", "c"):
        try:
            result = subprocess.run(
                ["git", "-C", str(REPO), "show", f"{commit}:runtime/c/anglestate_angular_ekf.{suffix}"],
                capture_output=True,
                text=True,
            )
        except OSError as error:
            return None, f"git is not available ({error})"
        if result.returncode != 0:
            return None, f"git show {commit} failed: {result.stderr.strip()[:200]}"
        text = result.stdout.replace("anglestate_angular_ekf", "baseline_angular_ekf")
        texts[suffix] = text.replace("ANGLESTATE_ANGULAR_EKF_H", "BASELINE_ANGULAR_EKF_H").replace(
            "ANGLESTATE_EKF_", "BASELINE_EKF_"
        )
    folder = pathlib.Path(folder)
    (folder / "baseline_angular_ekf.h").write_text(texts["h"])
    (folder / "baseline_angular_ekf.c").write_text(texts["c"])
    return folder / "baseline_angular_ekf.c", None


def build(
    folder,
    flags,
    with_casadi=True,
    extra_sources=(),
    defines=(),
    generated_c=GENERATED_C,
    name=None,
    with_baseline_filter=True,
):
    """Compile the harness with ``flags`` into folder; return the executable's path.

    ``generated_c`` may point at another generated C folder (to compare two versions of
    the generator side by side). With ``with_baseline_filter`` the C filter of
    BASELINE_FILTER is linked in as the filter rows' anchor when git can show it."""
    folder = pathlib.Path(folder)
    generated_c = pathlib.Path(generated_c)
    sources = [
        BENCH_C / "harness.c",
        BENCH_C / "total_reference.c",
        *sorted(generated_c.glob("*.c")),
        *extra_sources,
    ]
    defines = list(defines)
    if with_baseline_filter:
        baseline_c = folder / "baseline_angular_ekf.c"
        if not baseline_c.exists():
            baseline_c, _ = baseline_filter_sources(folder)
        if baseline_c is not None:
            sources.append(baseline_c)
            defines.append("HARNESS_WITH_BASELINE_EKF")
    if with_casadi:
        casadi_c = folder / "anglestate_casadi.c"
        if not casadi_c.exists():
            casadi_c = casadi_sources(folder)
        if casadi_c is not None:
            sources.append(casadi_c)
            defines.append("HARNESS_WITH_CASADI")
    name = name or "harness_" + "_".join(f.strip("-").replace("=", "_") for f in flags)
    executable = folder / name
    command = [
        compiler(),
        *COMMON_FLAGS,
        *flags,
        *(f"-D{d}" for d in defines),
        f"-I{generated_c}",
        f"-I{BENCH_C}",
        f"-I{RUNTIME_C}",
        f"-I{folder}",
        *map(str, sources),
        "-o",
        str(executable),
        "-lm",
    ]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"compiling the harness failed:\n{' '.join(command)}\n{result.stderr}")
    return executable


def _parse(stdout):
    timings, extra = {}, {}
    for line in stdout.splitlines():
        fields = line.split("\t")
        if len(fields) == 4:
            timings[fields[0]] = tuple(float(x) for x in fields[1:])
        elif len(fields) == 2:
            extra[fields[0]] = float(fields[1])
    return timings, extra


def run_harness(executable, mode, data, passes):
    """Run the harness on ``data`` (a float64 array); ({name: (median, min, max)}, extra)."""
    with tempfile.NamedTemporaryFile(suffix=".bin", delete=False) as f:
        f.write(np.asarray(data, dtype="<f8").tobytes())
        path = f.name
    try:
        result = subprocess.run([str(executable), mode, path, str(passes)], capture_output=True, text=True)
    finally:
        os.unlink(path)
    if result.returncode != 0:
        raise RuntimeError(f"harness {mode} failed ({result.returncode}): {result.stderr}{result.stdout}")
    return _parse(result.stdout)


def triangulation_data(bearings, landmarks):
    n = len(bearings)
    return np.concatenate([[float(n)], np.ravel(landmarks), np.ravel(bearings)])


TRIANGULATION_GOALS = {
    "anglestate_triangulate": "ratio <= 0.9",
    "anglestate_triangulate_with_jacobian": "ratio <= 1.3",
}
TRIANGULATION_NOTES = {
    "total_reference": "plain C ToTal (bench/c/total_reference.c): the baseline",
    "anglestate_triangulate": "checked entry point (input checks, status, NaN on error)",
    "anglestate_triangulate_kernel": "unchecked kernel",
    "anglestate_triangulate_with_jacobian": "checked; pose and J = H^-1",
    "anglestate_triangulate_with_jacobian_kernel": "unchecked kernel",
    "anglestate_triangulate_total_kernel": "generated published ToTal form (clamped cot)",
    "anglestate_triangulate_kernel_batch": "batch entry point",
    "casadi_pose": "casadi 3 codegen of the same homogeneous model (ca.cse), no wrap",
    "casadi_pose_jacobian": "casadi codegen, pose and AD Jacobian of the same model",
}


def triangulation_rows(executable, label, bearings, landmarks, passes):
    timings, _ = run_harness(executable, "triangulation", triangulation_data(bearings, landmarks), passes)
    base = timings["total_reference"][0]
    rows = []
    for name, (median, low, high) in timings.items():
        rows.append(
            Row(
                f"C {label} {name}",
                "ns/call",
                median,
                low,
                high,
                median / base,
                f"C {label} total_reference",
                TRIANGULATION_GOALS.get(name),
                None,
                TRIANGULATION_NOTES.get(name),
            ).check_goal()
        )
    return rows


def filter_runs(steps):
    """The C filter rows' runs: the n = 3 run without a mount (today's filter and the
    baseline's on it), then n = 3, 8 and 32 with the laser at FILTER_MOUNT."""
    from . import inputs

    return [inputs.FilterRun(steps), *(inputs.MountedFilterRun(steps, n) for n in (3, 8, 32))]


def filter_rows(executable, label, runs, passes):
    """Rows of the C filter timings (ns per step), each with its ratio to the baseline
    filter's step (BASELINE_FILTER's source on run 0, timed in the same rounds) when the
    harness has it."""
    from . import inputs

    timings, extra = run_harness(executable, "filter", inputs.filter_input(runs), passes)
    rows = []
    for name, (median, low, high) in timings.items():
        goal = "median <= 300" if name == "angular_ekf_predict_update" else None
        paired = name.endswith("_predict_update") and "baseline" not in name
        baseline = name.replace("_predict_update", "_baseline_predict_update") if paired else None
        anchor = timings.get(baseline) if baseline else None
        if "baseline" in name:
            note = f"anchor: the hand-written C filter of {BASELINE_FILTER} on the same run"
        elif name == "angular_ekf_predict_update":
            note = "one predict + one update per step, n = 3, no mount (generated/c/anglestate_angular_ekf.c)"
        elif name == "angular_ekf_predict":
            note = "predict only, n = 3, no mount"
        else:
            note = "one predict + one update per step, mount (0.2, 0.05, 0.1), landmarks in turn"
        if baseline and anchor is None and name.endswith("_predict_update"):
            note += f"; no anchor: the source of {BASELINE_FILTER} could not be shown (git)"
        ratio = median / anchor[0] if anchor else None
        anchor_name = f"C {label} {baseline}" if anchor else None
        rows.append(
            Row(f"C {label} {name}", "ns/step", median, low, high, ratio, anchor_name, goal, None, note).check_goal()
        )
    return rows
