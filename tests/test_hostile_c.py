"""Hostile input to the generated C and the C filter (issue 6), under AddressSanitizer,
UndefinedBehaviorSanitizer and float-cast-overflow, with gcc and (when installed) clang,
double and float builds; plus a bounded libFuzzer run (clang) or, without clang, the same
harnesses under a gcc-built random/mutational driver; plus the float build against the
double build and the float filter's consistency over a 10-minute simulated run.

The sanitizer driver (tests/fuzz/hostile_driver.c) reads the same hostile cases as the
Python property tests (tests/fuzz/hostile_cases.py), checks the documented contract in C
(tests/fuzz/harness.h) and writes its outputs, which are judged here like the NumPy ones
and compared with them. Any sanitizer report, contract violation or wrong result fails.
"""

import ctypes
import dataclasses
import os

import numpy as np
import pytest
from cbuild import build_shared
from fuzz import build as fb
from fuzz import hostile_cases as hc
from fuzz.cwrap import MAX_LANDMARKS, CFilter

from anglestate.experiment import simulator
from anglestate.experiment.scenario import default_scenario
from anglestate.generated.py import angular_ekf as program
from anglestate.generated.py import status as codes
from anglestate.runtime import se2
from anglestate.runtime.consistency import chi2_quantile
from anglestate.runtime.filters import AngularStateEKF
from anglestate.runtime.triangulation import (
    DEFAULT_EPSILON,
    bearings_from_pose,
    layout_scale,
    pose_bias,
    pose_covariance,
    reliability,
    triangulate_with_jacobian,
    wrap_angle,
)

OK, ERR_NONFINITE, ERR_SINGULAR, ERR_ARGUMENT = codes.OK, codes.ERR_NONFINITE, codes.ERR_SINGULAR, codes.ERR_ARGUMENT
CASES = int(os.environ.get("ANGLESTATE_C_HOSTILE_CASES", "20000"))
FUZZ_SECONDS = float(os.environ.get("ANGLESTATE_FUZZ_SECONDS", "4"))
FUZZ_RUNS = int(os.environ.get("ANGLESTATE_FUZZ_RUNS", "0"))  # 0: bounded by time only
GATE = float(chi2_quantile(0.999, 1))
LANDMARKS = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0]])
P0 = np.diag([0.02**2, 0.02**2, 0.01**2])
Q = np.diag([2e-4**2, 2e-4**2, 2e-4**2])


@pytest.fixture(scope="module")
def drivers(tmp_path_factory):
    """{(compiler, precision): path} of the sanitizer builds of hostile_driver.c."""
    directory = tmp_path_factory.mktemp("hostile_c")
    built = {}
    for name, path in fb.c_compilers():
        for precision, defines in (("double", ()), ("float", ("ANGLESTATE_USE_FLOAT",))):
            built[name, precision] = fb.build(
                path, [fb.FUZZ / "hostile_driver.c"], directory / f"driver_{name}_{precision}", defines
            )
    return built


def run_driver(path, mode, records, n_out, tmp_path):
    records = np.ascontiguousarray(records, dtype=np.float64)
    source, target = tmp_path / f"{mode}.in", tmp_path / f"{mode}.out"
    records.tofile(source)
    result = fb.run([path, mode, source, target], timeout=300)
    fb.require_clean(result, f"{path.name} {mode}")
    assert f"records {len(records)}" in result.stdout
    return np.fromfile(target, dtype=np.float64).reshape(len(records), n_out)


# ---- hostile triangulation cases ---------------------------------------------------------

SPECIAL = np.array(
    [
        0.0,
        -0.0,
        np.pi,
        -np.pi,
        1e-300,
        5e-324,
        1e6,
        -1e6,
        1e17,
        1e300,
        -1e300,
        1.7976931348623157e308,
        np.nan,
        np.inf,
        -np.inf,
        3.4e38,
        1e39,
        1e-45,
    ]
)


def hostile_records(n, seed=20260601):
    """(records (n, 16), truths (n, 3) NaN where none, perturbations (n,)): the structured
    cases of hostile_cases.batch, with hostile sigma, epsilon and delta mixed in, then raw
    random bit patterns and special values."""
    rng = np.random.default_rng(seed)
    structured = int(0.8 * n)
    with np.errstate(all="ignore"):
        landmarks, values, truths, perturbations, _ = hc.batch(rng, structured)
    records = np.empty((n, 16))
    records[:structured, 0:3] = values
    records[:structured, 3:9] = landmarks.reshape(-1, 6)
    records[:, 9:12] = 1e-3
    records[:, 12] = DEFAULT_EPSILON
    records[:, 13:16] = rng.uniform(-0.05, 0.05, (n, 3))
    hostile = rng.random(n) < 0.15
    records[hostile, 9 + rng.integers(0, 3, hostile.sum())] = rng.choice(
        [-1e-3, 0.0, np.nan, np.inf, 1e200], hostile.sum()
    )
    hostile = rng.random(n) < 0.1
    records[hostile, 12] = rng.choice([0.0, -1e-9, np.nan, np.inf, 1e300, 5e-324, 1e-4], hostile.sum())
    hostile = rng.random(n) < 0.1
    records[hostile, 13 + rng.integers(0, 3, hostile.sum())] = rng.choice(SPECIAL, hostile.sum())
    raw = n - structured
    bits = rng.integers(0, 2**63, (raw, 9), dtype=np.int64).view(np.float64)
    specials = rng.choice(SPECIAL, (raw, 9))
    moderate = rng.uniform(-10, 10, (raw, 9))
    pick = rng.integers(0, 3, (raw, 9))
    records[structured:, 0:9] = np.where(pick == 0, bits, np.where(pick == 1, specials, moderate))
    truths = np.vstack([truths, np.full((raw, 3), np.nan)])
    perturbations = np.concatenate([perturbations, np.zeros(raw)])
    return records, truths, perturbations


@pytest.fixture(scope="module")
def hostile_cases():
    return hostile_records(CASES)


def numpy_reference(records):
    """NumPy's pose, Jacobian, covariance and bias per record (rows with arguments NumPy
    refuses, which C reports as NONFINITE or ARGUMENT, are NaN), row by row where the
    arguments differ."""
    n = len(records)
    out = {
        "pose": np.full((n, 3), np.nan),
        "jacobian": np.full((n, 3, 3), np.nan),
        "covariance": np.full((n, 3, 3), np.nan),
        "bias": np.full((n, 3), np.nan),
        "valid": np.zeros(n, bool),
    }
    bearings, landmarks = records[:, 0:3], records[:, 3:9].reshape(n, 3, 2)
    sigma, epsilon = records[:, 9:12], records[:, 12]
    valid = np.isfinite(landmarks).all(axis=(1, 2)) & np.isfinite(epsilon) & (epsilon > 0)
    valid_sigma = valid & np.isfinite(sigma).all(1) & (sigma >= 0).all(1)
    out["valid"], out["valid_sigma"] = valid, valid_sigma
    with np.errstate(all="ignore"):
        for eps in np.unique(epsilon[valid]):
            rows = valid & (epsilon == eps)
            pose, jacobian = triangulate_with_jacobian(bearings[rows], landmarks[rows], epsilon=eps)
            out["pose"][rows], out["jacobian"][rows] = pose, jacobian
            rows = valid_sigma & (epsilon == eps)
            out["covariance"][rows] = pose_covariance(bearings[rows], landmarks[rows], sigma[rows], epsilon=eps)
            out["bias"][rows] = pose_bias(bearings[rows], landmarks[rows], sigma[rows], epsilon=eps)
    return out


def _borderline(record):
    """Rows where two correct implementations may round to different sides of a
    documented threshold: |D| within 1e-6 of epsilon·ℓ², two landmarks within 1e-6 of the
    coincidence threshold, bearings beyond 1e15 rad, or values near overflow."""
    bearings, landmarks, epsilon = record[0:3], record[3:9].reshape(3, 2), record[12]
    with np.errstate(all="ignore"):
        r = float(reliability(bearings, landmarks)) if np.isfinite(bearings).all() else np.nan
        scale = max(1.0, float(np.abs(landmarks).max()))
        gap = hc._min_gap(landmarks) / (1e-9 * scale)
    threshold = float(layout_scale(landmarks)) * epsilon
    return (
        abs(r * threshold - 1.0) < 1e-6
        or abs(gap - 1.0) < 1e-6
        or np.abs(bearings).max() >= 1e15
        or np.abs(landmarks).max() > 1e100
        or not np.isfinite(r)
    )


@pytest.mark.parametrize("compiler", ["gcc", "clang"])
def test_sanitized_double_build_on_hostile_cases(drivers, hostile_cases, compiler, tmp_path):
    if (compiler, "double") not in drivers:
        fb.require(compiler)
    records, truths, perturbations = hostile_cases
    out = run_driver(drivers[compiler, "double"], "cases", records, 43, tmp_path)
    status_j = out[:, 2].astype(int)
    pose_j, jacobian = out[:, 11:14], out[:, 14:23].reshape(-1, 3, 3)
    reference = numpy_reference(records)
    verdicts, mismatches, compared, row_verdict, explained = {}, [], 0, {}, set()
    for k in range(len(records)):
        truth = truths[k] if np.isfinite(truths[k]).all() else None
        landmarks, values = records[k, 3:9].reshape(3, 2), records[k, 0:3]
        if not np.isfinite(landmarks).all():
            continue
        with np.errstate(all="ignore"):
            verdict = hc.judge(landmarks, values, truth, pose_j[k], jacobian[k], perturbations[k])
        key = "WRONG" if verdict.startswith("WRONG") else verdict
        verdicts[key] = verdicts.get(key, 0) + 1
        row_verdict[k] = key
        assert not verdict.startswith("WRONG"), f"record {k}: {records[k].tolist()}: {verdict}"
        if not reference["valid"][k]:
            assert status_j[k] in (ERR_NONFINITE, ERR_ARGUMENT) or not np.isfinite(values).all(), k
            continue
        numpy_ok = np.isfinite(reference["pose"][k]).all()
        if numpy_ok != (status_j[k] == OK):
            # Allowed on a threshold (rounding picks the side), or where the finite side is
            # a known issue (e.g. the result is a landmark, where J is 1/0 for one of them).
            finite = pose_j[k] if status_j[k] == OK else reference["pose"][k]
            finite_j = jacobian[k] if status_j[k] == OK else reference["jacobian"][k]
            with np.errstate(all="ignore"):
                finite_verdict = hc.judge(landmarks, values, truth, finite, finite_j, perturbations[k])
            mismatches.append(finite_verdict if finite_verdict in hc.KNOWN else "borderline")
            assert finite_verdict in hc.KNOWN or _borderline(records[k]), (
                f"record {k}: C status {status_j[k]}, NumPy {reference['pose'][k]}, {finite_verdict}"
            )
            explained.add(k)
        elif numpy_ok and hc.well_conditioned(landmarks, truth, values):
            # (elsewhere both are judged on their own: rounding differences of libm's sin
            # and cos pass through the conditioning, which J at the result underestimates)
            assert hc.same_result(landmarks, values, pose_j[k], reference["pose"][k], jacobian[k]), (
                k,
                records[k].tolist(),
                pose_j[k],
                reference["pose"][k],
            )
            compared += 1
    assert verdicts.get("inconsistent_not_flagged", 0) == 0  # fixed: the consistency flag
    print(
        f"\n{compiler} double, {len(records)} hostile cases: {verdicts}; status differences from "
        f"NumPy: { {m: mismatches.count(m) for m in set(mismatches)} }; {compared} well-conditioned rows agree"
    )
    assert compared > 0.05 * len(records)
    assert mismatches.count("borderline") <= 0.001 * len(records)
    # NaN rows and statuses of the other entry points agree with NumPy's too, but where the
    # poses' statuses differ (explained above: the finite side is a KNOWN issue, or the row
    # is borderline).
    for column, name, _size in ((3, "covariance", 9), (4, "bias", 3)):
        c_ok = out[:, column] == OK
        numpy_ok = np.isfinite(reference[name].reshape(len(records), -1)).all(1)
        differ = np.flatnonzero(reference["valid_sigma"] & (c_ok != numpy_ok))
        unexplained = [
            k for k in differ if not (k in explained or _borderline(records[k]) or row_verdict.get(k) in hc.KNOWN)
        ]
        assert not unexplained, (
            name,
            [(k, out[k, :5].tolist(), numpy_ok[k], records[k].tolist()) for k in unexplained[:3]],
        )


@pytest.mark.parametrize("compiler", ["gcc", "clang"])
def test_sanitized_float_build_on_hostile_cases(drivers, hostile_cases, compiler, tmp_path):
    """Float: the same cases (converted, so 1e300 becomes inf) under the sanitizers; the
    harness checks statuses and NaN outputs; every OK pose is finite."""
    if (compiler, "float") not in drivers:
        fb.require(compiler)
    records, _, _ = hostile_cases
    out = run_driver(drivers[compiler, "float"], "cases", records, 43, tmp_path)
    assert np.isfinite(out[out[:, 0] == OK, 5:8]).all()
    assert (out[:, 0] == OK).sum() > 0.1 * len(records)


# ---- hostile filter scripts -----------------------------------------------------------------


def _op(code, *arguments):
    row = np.zeros(24)
    row[0] = code
    row[1 : 1 + len(arguments)] = arguments
    return row


@dataclasses.dataclass
class Script:
    records: np.ndarray  # (n, 24)
    episode: np.ndarray  # (n,) episode index


def filter_script(seed, episodes):
    """Episodes of a good init then 10-60 operations: realistic predicts and updates (with
    outliers) mixed with hostile ones; some episodes start with a hostile init."""
    rng = np.random.default_rng(seed)
    rows, owner = [], []
    for e in range(episodes):
        truth = np.array([rng.uniform(-1.5, 1.5), rng.uniform(-1, 1), rng.uniform(-np.pi, np.pi)])
        if rng.random() < 0.3:  # a hostile init first (its status is compared)
            bad = _op(0, *LANDMARKS.ravel(), *truth, *P0.ravel(), 1e-3, GATE, DEFAULT_EPSILON, 3)
            which = rng.integers(0, 9)
            if which == 0:
                bad[1 + rng.integers(0, 6)] = rng.choice([np.nan, np.inf])
            elif which == 1:
                bad[10 + rng.integers(0, 9)] = rng.choice([np.nan, -1.0, 1e300])
            elif which == 2:
                bad[19] = rng.choice([0.0, -1e-3, np.nan, 1e-300, 1e200])
            elif which == 3:
                bad[21] = rng.choice([0.0, -1e-9, np.nan, np.inf])
            elif which == 4:
                bad[22] = rng.choice([2, 4, 0, -1, 1e12, np.nan])
            elif which == 5:
                bad[3:5] = bad[1:3]  # coincident landmarks
            elif which == 6:
                bad[7:9] = LANDMARKS[1]  # the pose on landmark 2
            elif which == 7:
                bad[10:19] = np.array([[1, 2, 0], [0, 1, 0], [0, 0, 1]], float).ravel() * 1e-4
            else:
                bad[9] = 1e17  # a heading beyond MAX_ANGLE (Python refuses, C takes it)
            rows.append(bad)
            owner.append(e)
        rows.append(_op(0, *LANDMARKS.ravel(), *truth, *P0.ravel(), 1e-3, GATE, DEFAULT_EPSILON, 3))
        owner.append(e)
        for _ in range(rng.integers(10, 60)):
            u = rng.random()
            if u < 0.35:
                delta = rng.uniform([-0.02, -0.02, -0.05], [0.02, 0.02, 0.05])
                truth = hc.compose(truth, delta)
                rows.append(_op(1, *(delta + rng.normal(0, 2e-4, 3)), *Q.ravel()))
            elif u < 0.65:
                i = int(rng.integers(0, 3))
                z = float(bearings_from_pose(truth, LANDMARKS)[i]) + rng.normal(0, 1e-3)
                if rng.random() < 0.15:
                    z += rng.choice([-1, 1]) * rng.uniform(0.1, 3.0)  # outlier
                elif rng.random() < 0.1:
                    z += 2 * np.pi * rng.integers(-1000, 1000)  # unwrapped
                rows.append(_op(2, i, z))
            elif u < 0.72:
                rows.append(_op(2, rng.choice([-1, 3, 1000, -(2**31), 2**31 - 1]), 0.1))
            elif u < 0.79:
                rows.append(_op(2, int(rng.integers(0, 3)), rng.choice([np.nan, np.inf, -np.inf, 1e17, 1e300])))
            elif u < 0.86:
                delta = np.array([0.01, 0.0, 0.0])
                delta[rng.integers(0, 3)] = rng.choice([np.nan, np.inf, 1e20])
                rows.append(_op(1, *delta, *Q.ravel()))
            elif u < 0.93:
                covariance = rng.choice(["asymmetric", "indefinite", "nan", "negative", "zero", "huge"])
                matrix = {
                    "asymmetric": Q + np.diag([0, 0, 0]) + np.triu(np.ones((3, 3)), 1) * 1e-9,
                    "indefinite": np.array([[1e-8, 2e-8, 0], [2e-8, 1e-8, 0], [0, 0, 1e-8]]),
                    "nan": np.full((3, 3), np.nan),
                    "negative": -Q,
                    "zero": np.zeros((3, 3)),
                    "huge": np.eye(3) * 1e300,
                }[covariance]
                rows.append(_op(1, 0.01, 0.0, 0.0, *matrix.ravel()))
            elif u < 0.97:
                rows.append(_op(3))
            else:
                rows.append(_op(4))
            owner.append(e)
    return Script(np.array(rows), np.array(owner))


def _landmarks(first_three, count):
    """The landmarks of an init record, as tests/fuzz/harness.h's harness_landmarks: its
    three, then landmark k >= 3 at (100 + 10 k, 100 + 7 k) m."""
    extra = [[100.0 + 10 * k, 100.0 + 7 * k] for k in range(3, count)]
    return np.vstack([np.reshape(first_three, (3, 2)), np.reshape(extra, (-1, 2))])


def _integer(x):
    """harness_int: a double to int without the undefined conversion (NaN -> INT_MIN)."""
    if not x >= -(2.0**31):
        return -(2**31)
    return min(int(x), 2**31 - 1)


def _program_step(ekf, row):
    """Apply one script row to the Python printing of the filter's program (the C's twin),
    with the C's raw arguments: (status, accepted)."""
    code = _integer(row[0])
    if code == 0:
        count = _integer(row[22])
        landmarks = _landmarks(row[1:7], MAX_LANDMARKS).reshape(-1).tolist()
        mount = None if row[23] == 0.0 else [0.2, 0.05, float(row[23])]
        status = program.init(
            ekf, count, landmarks, *(row[7:10].tolist(), row[10:19].tolist()), *row[19:22].tolist(), mount
        )
        return status, 0
    if code == 1:
        return program.predict(ekf, row[1:4].tolist(), row[4:13].tolist()), 0
    if code == 2:
        return program.update(ekf, _integer(row[1]), float(row[2]))
    return OK, 0


def compare_script(out, script):
    """The C filter's status, accepted flag, state and pose at every record against the
    Python printing of the same program given the same raw arguments: equal to the bit
    (the sanitizer build has -ffp-contract=off like every build of runtime/cbuild.py)."""
    ekf = program.AngularEkf()
    counts = {"compared": 0, "errors": 0}
    for k, row in enumerate(script.records):
        if _integer(row[0]) == 4:  # the NULL probes: C only
            continue
        status, accepted = _program_step(ekf, row)
        assert (int(out[k, 0]), int(out[k, 1])) == (status, accepted), (k, row[:4].tolist())
        _, _, _, bearings, covariance, _, _ = program.state(ekf)
        assert out[k, 3:6].tobytes() == np.array(bearings).tobytes(), k
        assert out[k, 6:15].tobytes() == np.array(covariance).tobytes(), k
        pose_status, pose, pose_covariance = program.pose(ekf)
        assert int(out[k, 15]) == pose_status, k
        if pose_status == OK:
            assert out[k, 16:19].tobytes() == np.array(pose).tobytes(), k
            assert out[k, 19:28].tobytes() == np.array(pose_covariance).tobytes(), k
        counts["errors"] += status != OK
        counts["compared"] += 1
    return counts


@pytest.mark.parametrize("compiler", ["gcc", "clang"])
def test_sanitized_filter_on_hostile_scripts(drivers, compiler, tmp_path):
    if (compiler, "double") not in drivers:
        fb.require(compiler)
    script = filter_script(7, episodes=400)
    out = run_driver(drivers[compiler, "double"], "filter", script.records, 28, tmp_path)
    counts = compare_script(out, script)
    statuses = np.bincount(out[:, 0].astype(int), minlength=len(codes.NAMES))
    print(f"\n{compiler} C filter, {len(script.records)} operations: statuses {statuses.tolist()}, {counts}")
    # every code a hostile script reaches (a start on the circle, ERR_SINGULAR, is test_c_filter's)
    exercised = {codes.OK, codes.ERR_NONFINITE, codes.ERR_ARGUMENT, codes.ERR_INDEX, codes.ERR_COVARIANCE}
    exercised |= {codes.ERR_INDEFINITE, codes.ERR_ON_LANDMARK, codes.ERR_COINCIDENT}
    assert all(statuses[s] > 0 for s in exercised), statuses
    float_out = run_driver(drivers[compiler, "float"], "filter", script.records, 28, tmp_path)
    assert np.bincount(float_out[:, 0].astype(int), minlength=6)[OK] > 0.5 * len(script.records)


def test_c_filter_refuses_huge_angles(drivers, tmp_path):
    start = np.array([0.3, 0.2, 0.1])
    init = _op(0, *LANDMARKS.ravel(), *start, *P0.ravel(), 1e-3, 0.0, DEFAULT_EPSILON, 3)
    huge_heading = init.copy()
    huge_heading[9] = 1e17
    script = np.array([init, _op(2, 0, 1e300), _op(2, 1, 1e17), _op(1, 0.01, 0.0, 1e20, *Q.ravel()), huge_heading])
    out = run_driver(drivers["gcc", "double"], "filter", script, 28, tmp_path)
    assert (out[1:, 0] != OK).all(), out[:, :3]


# ---- fuzzing ---------------------------------------------------------------------------------


def seed_corpus(directory, kind, n=64):
    """Seed inputs for the harnesses, from the hostile cases (same byte layouts as
    fuzz_triangulate.c / fuzz_filter.c)."""
    directory.mkdir(parents=True, exist_ok=True)
    if kind == "triangulate":
        records, _, _ = hostile_records(n, seed=99)
        for k, record in enumerate(records):  # mask 0xffff: every field given
            (directory / f"seed{k:03d}").write_bytes(b"\xff\xff" + record.astype(np.float64).tobytes())
    else:
        script = filter_script(11, episodes=n)
        for e in range(n):
            ops = script.records[script.episode == e][1:40]  # after the harness's own init
            data = b"".join(
                bytes([int(op[0]) % 5, 23 if op[0] == 0 else 13])
                + op[1 : (24 if op[0] == 0 else 14)].astype(np.float64).tobytes()
                for op in ops
            )
            (directory / f"seed{e:03d}").write_bytes(data)
    return directory


def _executed(result):
    """Inputs run, from libFuzzer's final stats or the standalone driver's last line."""
    for line in reversed((result.stdout + result.stderr).splitlines()):
        if "stat::number_of_executed_units" in line:
            return int(line.split()[-1])
        if line.startswith("executed "):
            return int(line.split()[1])
    return 0


@pytest.mark.parametrize("harness", ["triangulate", "filter"])
@pytest.mark.parametrize("engine", ["libFuzzer", "standalone"])
def test_fuzz_harness_bounded_run(engine, harness, tmp_path):
    """libFuzzer (clang -fsanitize=fuzzer,address,undefined,float-cast-overflow), and the
    standalone random/mutational driver (fuzz_main.c) built with gcc and the same
    sanitizers, which is what runs where clang is missing. Seeded (-seed=1), from a seed
    corpus of the hostile cases, bounded by ANGLESTATE_FUZZ_SECONDS (default 4 s for
    libFuzzer, 60 % of it standalone) or ANGLESTATE_FUZZ_RUNS. Zero reports."""
    corpus = seed_corpus(tmp_path / "corpus", harness)
    source = fb.FUZZ / f"fuzz_{harness}.c"
    seconds = FUZZ_SECONDS if engine == "libFuzzer" else max(1.0, FUZZ_SECONDS * 0.6)
    limit = ([f"-runs={FUZZ_RUNS}"] if FUZZ_RUNS else []) + [f"-max_total_time={max(1, int(seconds))}"]
    if engine == "libFuzzer":
        binary = fb.require_libfuzzer(source, tmp_path / f"fuzz_{harness}")
        command = [binary, "-seed=1", "-max_len=1024", "-print_final_stats=1", *limit, corpus]
    else:
        from cbuild import compiler

        binary = fb.build(compiler(), [source, fb.FUZZ / "fuzz_main.c"], tmp_path / f"fuzz_{harness}")
        command = [binary, "-seed=1", *limit, corpus]
    result = fb.run(command, timeout=seconds + 120, cwd=tmp_path)  # crash files land in tmp_path
    fb.require_clean(result, f"{engine} {harness}")
    executed = _executed(result)
    print(f"\n{engine} fuzz_{harness}: {executed} inputs in ~{seconds:g} s, no report")
    assert executed >= 1000


# ---- float against double, and the float filter over 10 simulated minutes ------------------------


@pytest.fixture(scope="module")
def plain_builds(tmp_path_factory):
    """Optimized (no sanitizer) shared libraries of the generated C and the C filter."""
    directory = tmp_path_factory.mktemp("float_double")
    srcs = fb.sources()
    libs = {
        "double": build_shared(srcs, directory, name="hostile_double"),
        "float": build_shared(srcs, directory, defines=["ANGLESTATE_USE_FLOAT"], name="hostile_float"),
    }
    return {
        precision: (lib, CFilter(lib, ctypes.c_double if precision == "double" else ctypes.c_float))
        for precision, lib in libs.items()
    }


def _call(lib, real, name, inputs, outputs):
    arrays = [(real * len(v))(*v) for v in inputs]
    outs = [(real * n)() for n in outputs]
    function = getattr(lib, name)
    function.restype = None
    function(*arrays, *outs)
    return [np.array(o[:], dtype=float) for o in outs]


def test_float_covariance_bias_and_prediction_agree_with_double(plain_builds):
    """Extends tests/test_c_backend.py (pose and Jacobian there): the covariance and bias
    kernels and the angular-state prediction, float against double on the same
    float-representable, well-conditioned inputs, to 1e-4 relative (covariances relative to
    their largest entry). Conditioning as there: |J| <= 10 m/rad, robot 15 % of the radius
    off the circle."""
    from anglestate.verify.checks import random_configurations

    landmarks, poses = random_configurations(np.random.default_rng(5), 600, min_bearing_sine=0.05)
    bearings = bearings_from_pose(poses, landmarks)
    rng = np.random.default_rng(6)
    worst = {"covariance": 0.0, "bias": 0.0, "predicted bearings": 0.0, "F": 0.0, "G": 0.0}
    used = 0
    for lm, b in zip(landmarks, bearings):
        b32, lm32 = b.astype(np.float32).astype(float), lm.ravel().astype(np.float32).astype(float)
        _, j = triangulate_with_jacobian(b32, lm32.reshape(3, 2))
        if not np.abs(j).max() <= 10.0:
            continue
        used += 1
        sigma = np.float32(rng.uniform(1e-4, 1e-2, 3)).astype(float)
        delta = np.float32(rng.uniform([-0.02, -0.02, -0.05], [0.02, 0.02, 0.05])).astype(float)
        results = {}
        for precision in ("double", "float"):
            lib, wrapper = plain_builds[precision]
            real = wrapper.real
            cov, _ = _call(lib, real, "anglestate_pose_covariance_kernel", [b32, lm32, sigma], [9, 1])
            bias, _ = _call(lib, real, "anglestate_pose_bias_kernel", [b32, lm32, sigma], [3, 1])
            nxt, f, g, _ = _call(lib, real, "anglestate_angular_state_predict_kernel", [b32, lm32, delta], [3, 9, 9, 1])
            results[precision] = dict(covariance=cov, bias=bias, nxt=nxt, f=f, g=g)
        d, s = results["double"], results["float"]
        worst["covariance"] = max(
            worst["covariance"], np.abs(s["covariance"] - d["covariance"]).max() / np.abs(d["covariance"]).max()
        )
        worst["bias"] = max(worst["bias"], np.abs(s["bias"] - d["bias"]).max() / np.abs(d["bias"]).max())
        worst["predicted bearings"] = max(worst["predicted bearings"], np.abs(wrap_angle(s["nxt"] - d["nxt"])).max())
        worst["F"] = max(worst["F"], np.abs(s["f"] - d["f"]).max() / max(1.0, np.abs(d["f"]).max()))
        worst["G"] = max(worst["G"], np.abs(s["g"] - d["g"]).max() / max(1.0, np.abs(d["g"]).max()))
    print(f"\nfloat vs double over {used} well-conditioned inputs: {worst}")
    assert used >= 300
    assert all(value <= 1e-4 for value in worst.values()), worst


def _split_ticks(run):
    """(operations, scored) for a simulated run, as experiment/comparison.py feeds the filters:
    a detection at t* inside tick k splits its displacement at s = (t* - t_k)/dt into
    exp(s log Delta) with covariance s Sigma, the update, and the rest. ``scored`` lists the
    operation index after which each tick ends."""
    by_tick = np.searchsorted(run.detection_ticks, np.arange(len(run.deltas) + 1))
    dt = run.times[1] - run.times[0]
    twists = se2.log(run.deltas)
    operations, scored = [], []
    for k in range(len(run.deltas)):
        done = 0.0
        for m in range(by_tick[k], by_tick[k + 1]):
            s = (run.detection_times[m] - run.times[k]) / dt
            operations.append(("predict", se2.exp((s - done) * twists[k]), (s - done) * run.delta_covariances[k]))
            operations.append(("update", int(run.detection_landmarks[m]), float(run.detection_bearings[m])))
            done = s
        delta = se2.exp((1.0 - done) * twists[k]) if done else run.deltas[k]
        operations.append(("predict", delta, (1.0 - done) * run.delta_covariances[k]))
        scored.append(len(operations) - 1)
    return operations, scored


def test_float_filter_stays_stable_and_follows_double_over_ten_simulated_minutes(plain_builds):
    """A 600 s run of the paper's room with the robot on a circle (r = 1.5 m, 0.5 m/s:
    60000 odometry ticks, ~14400 detections split between ticks as in experiment/comparison.py),
    fed to the float and the double C filter and to the Python filter. A stability and
    float-vs-double test, not a consistency test (that is tests/test_filters.py): the
    scenario's filter inflates the encoder noise 10x to cover the wheel-radius error, so
    its NEES is about 1 by design, not 3. The float filter keeps a finite, symmetric
    positive definite covariance, its average pose NEES is within 10 % of the double
    filter's (the float-specific check) and below 6 (a divergence guard only), and its
    estimate stays within 1 mm of the double one. The double C filter follows Python to
    1e-7 m."""
    circle = {"type": "circle", "speed": 0.5, "heading": "tangent", "center": (0.0, 0.0), "size": 1.5}
    scenario = dataclasses.replace(default_scenario(), trajectory=circle, duration=600.0)
    run = simulator.simulate_run(scenario, 0)
    operations, scored = _split_ticks(run)
    p0 = np.diag(np.square(scenario.initial_sigma))
    gate = float(chi2_quantile(scenario.gate_probability, 1))
    results = {}
    for precision in ("double", "float"):
        _, c_filter = plain_builds[precision]
        epsilon = DEFAULT_EPSILON if precision == "double" else 1e-4
        assert c_filter.init(LANDMARKS, run.initial_pose, p0, scenario.sensor_sigma, gate, epsilon) == OK
        poses = np.empty((len(scored), 3))
        covariances = np.empty((len(scored), 3, 3))
        next_score, rejected = 0, 0
        for index, operation in enumerate(operations):
            if operation[0] == "predict":
                assert c_filter.predict(operation[1], operation[2]) == OK, (precision, index)
            else:
                status, accepted = c_filter.update(operation[1], operation[2])
                assert status == OK
                rejected += 1 - accepted
            if next_score < len(scored) and scored[next_score] == index:
                status, pose, covariance = c_filter.pose()
                assert status == OK
                poses[next_score], covariances[next_score] = pose, covariance
                next_score += 1
        error = hc.pose_error_wrapped(poses, run.true_poses[1:])
        eigenvalues = np.linalg.eigvalsh(covariances)
        assert np.isfinite(covariances).all() and (eigenvalues > 0).all(), precision
        assert np.array_equal(covariances, np.swapaxes(covariances, 1, 2)), precision
        nees = np.einsum("ni,ni->n", error, np.linalg.solve(covariances, error[..., None])[..., 0])
        results[precision] = dict(
            poses=poses, nees=nees, rejected=rejected, rmse=float(np.sqrt(np.mean(np.sum(error[:, :2] ** 2, 1))))
        )
    warmup = int(np.ceil(scenario.odometry_rate / scenario.sensor_rate)) + 1
    mean = {p: float(results[p]["nees"][warmup:].mean()) for p in results}
    gap = np.abs(hc.pose_error_wrapped(results["float"]["poses"], results["double"]["poses"]))
    print(
        f"\n600 s run, {len(run.deltas)} ticks, {len(run.detection_times)} detections: mean NEES "
        f"{mean}, position RMSE (m) { {p: results[p]['rmse'] for p in results} }, rejected "
        f"{ {p: results[p]['rejected'] for p in results} }, float - double: position "
        f"{gap[:, :2].max():.3g} m, heading {gap[:, 2].max():.3g} rad"
    )
    assert 0.5 <= mean["float"] <= 6.0, mean  # divergence guard (docstring)
    assert abs(mean["float"] / mean["double"] - 1) < 0.1, mean
    assert gap[:, :2].max() < 1e-3 and gap[:, 2].max() < 1e-3
    # The Python filter on the same operations (double): the C double build follows it.
    python = AngularStateEKF(
        LANDMARKS, run.initial_pose, p0, scenario.sensor_sigma, gate_probability=scenario.gate_probability
    )
    worst, next_score = 0.0, 0
    for index, operation in enumerate(operations[: scored[5999] + 1]):  # the first minute
        if operation[0] == "predict":
            python.predict(operation[1], operation[2])
        else:
            python.update(operation[1], operation[2])
        if scored[next_score] == index:
            pose = python.pose
            worst = max(worst, np.abs(hc.pose_error_wrapped(pose, results["double"]["poses"][next_score])).max())
            next_score += 1
    assert worst < 1e-7, worst


def test_a_missing_clang_or_libfuzzer_fails_under_require_cc(monkeypatch, tmp_path):
    """CI (ANGLESTATE_REQUIRE_CC=1) cannot pass with the clang builds or libFuzzer silently
    gone: a missing clang fails the test that needs it; locally it is a visible skip."""
    only_gcc = [("gcc", "/usr/bin/gcc")]
    monkeypatch.setenv("ANGLESTATE_REQUIRE_CC", "1")
    with pytest.raises(pytest.fail.Exception, match="clang is not installed"):
        fb.require("clang", only_gcc)
    monkeypatch.setattr(fb, "clang", lambda: None)
    with pytest.raises(pytest.fail.Exception, match="clang is not installed"):
        fb.require_libfuzzer(fb.FUZZ / "fuzz_triangulate.c", tmp_path / "fuzz")
    monkeypatch.setenv("ANGLESTATE_REQUIRE_CC", "0")
    with pytest.raises(pytest.skip.Exception):
        fb.require("clang", only_gcc)
    with pytest.raises(pytest.skip.Exception):
        fb.require_libfuzzer(fb.FUZZ / "fuzz_triangulate.c", tmp_path / "fuzz")
