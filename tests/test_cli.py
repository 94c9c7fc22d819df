"""The `anglestate` command line: --version, the help, one-line errors for bad options and
paths (before any work), --jobs giving the same numbers as one process, and bench rows
that say what they need when a tool is missing."""

import dataclasses
import json
import math
import os
import subprocess
import sys
from importlib import metadata

import numpy as np
import pytest

from anglestate.bench import options as bench_options
from anglestate.bench import suite
from anglestate.bench.timing import format_table
from anglestate.cli.main import build_parser, main
from anglestate.experiment import comparison, errormap, parallel
from anglestate.experiment.scenario import default_scenario
from anglestate.verify.checks import PIERLOT_LANDMARKS


def _command(*argv, timeout=300):
    env = dict(os.environ, COLUMNS="80")
    return subprocess.run(
        [sys.executable, "-m", "anglestate.cli", *argv], capture_output=True, text=True, timeout=timeout, env=env
    )


def _error_line(capsys, argv):
    """Run main(argv), which must exit with an error; return its one line of stderr."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    code = info.value.code
    stderr = capsys.readouterr().err
    if isinstance(code, str):  # sys.exit("message")
        stderr += code
    else:
        assert code == 2
    line = stderr.strip()
    assert line and "\n" not in line, stderr
    assert "Traceback" not in line
    return line


# ---- --version and the help ---------------------------------------------------------------


def test_version_prints_the_installed_package_version():
    result = _command("--version", timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f"anglestate {metadata.version('anglestate')}"


def test_top_level_help_gives_every_command_one_line():
    result = _command("--help", timeout=60)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    section = lines[lines.index("commands:") + 1 :]
    commands = list(build_parser()._subparsers._group_actions[0].choices)
    assert {"simulate", "generate", "errormap", "bench", "verify"} <= set(commands)
    listed = [line.split()[0] for line in section if line.strip()]
    assert listed == commands  # one line each: no wrapped continuation lines, none missing
    for line in section:
        assert len(line) <= 80 and len(line.split()) > 2, line  # a name and its summary


def test_no_command_is_a_one_line_error(capsys):
    line = _error_line(capsys, [])
    assert line.startswith("anglestate: error:") and "COMMAND" in line


# ---- one-line errors for bad options --------------------------------------------------------


@pytest.mark.parametrize(
    "speeds, message",
    [
        ("0.5,,1", "item 2 of '0.5,,1' is empty"),
        ("0.5,1,", "item 3 of '0.5,1,' is empty"),
        ("0.5,fast", "'fast' (item 2) is not a number"),
        ("0,1", "'0' (item 1): a speed must be positive and finite"),
        ("-1", "'-1' (item 1): a speed must be positive and finite"),
        ("1,nan", "'nan' (item 2): a speed must be positive and finite"),
        ("inf", "'inf' (item 1): a speed must be positive and finite"),
        ("1e3", "'1e3' (item 1): a speed must be below 100 m/s"),
    ],
)
def test_bad_speeds_name_the_item(capsys, speeds, message):
    line = _error_line(capsys, ["simulate", f"--speeds={speeds}"])
    assert line.startswith("anglestate simulate: error: argument --speeds:")
    assert message in line


def test_good_speeds_parse():
    args = build_parser().parse_args(["simulate", "--speeds", " 0.25, 0.5,1.5"])
    assert args.speeds == [0.25, 0.5, 1.5]


@pytest.mark.parametrize("jobs", ["0", "-1", "two"])
def test_bad_jobs_are_a_one_line_error(capsys, jobs):
    line = _error_line(capsys, ["simulate", f"--jobs={jobs}"])
    assert line.startswith("anglestate simulate: error: argument --jobs:") and repr(jobs) in line


@pytest.mark.parametrize("seed", ["-1", "one"])
def test_bad_seed_is_a_one_line_error(capsys, seed):
    line = _error_line(capsys, ["simulate", f"--seed={seed}"])
    assert line.startswith("anglestate simulate: error: argument --seed: expected a non-negative integer")
    assert repr(seed) in line


@pytest.mark.parametrize("jobs", [0, -3])
def test_errormap_refuses_non_positive_jobs(tmp_path, capsys, jobs):
    assert main(["errormap", f"--jobs={jobs}", "--output", str(tmp_path / "out")]) == 2
    line = capsys.readouterr().err.strip()
    assert line == f"anglestate errormap: error: --jobs must be a positive number of processes, got {jobs}"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("jobs", [0, -1, 1.5, True, "2"])
def test_the_library_refuses_bad_jobs(jobs):
    with pytest.raises(ValueError, match=r"jobs must be a positive integer, got"):
        parallel.check_jobs(jobs)
    with pytest.raises(ValueError, match=r"jobs must be a positive integer, got"):
        errormap.compute_error_map(PIERLOT_LANDMARKS, 1e-3, step=1.0, trials=2, jobs=jobs)


def test_default_jobs_is_the_usable_cores():
    expected = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert parallel.default_jobs() == expected >= 1


# ---- bad paths, refused up front ----------------------------------------------------------


def test_generate_refuses_a_file_as_output(tmp_path, capsys):
    target = tmp_path / "generated.txt"
    target.write_text("keep me\n")
    for argv in (["generate", "--output", str(target)], ["generate", "--check", "--output", str(target)]):
        line = _error_line(capsys, argv)
        assert line == f"anglestate generate: error: --output {target} is a file; it must be a folder (of c/ and py/)"
    assert target.read_text() == "keep me\n"


def test_generate_refuses_a_folder_under_a_file(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    line = _error_line(capsys, ["generate", "--output", str(blocker / "out")])
    assert f"cannot write to the output folder {blocker / 'out'}" in line


def test_simulate_refuses_a_file_as_output_folder(tmp_path, capsys):
    target = tmp_path / "summary"
    target.write_text("")
    line = _error_line(capsys, ["simulate", "--runs", "1", "--no-progress", "--output", str(target)])
    assert line == f"anglestate: cannot write to the output folder {target}: it is a file, not a folder"


def _bench_error(tmp_path, output):
    result = _command("bench", "--quick", "--only", "ops", "--output", str(output), timeout=120)
    assert result.returncode == 2
    line = result.stderr.strip()
    assert "\n" not in line and "Traceback" not in line, result.stderr
    assert "bench: ops" not in result.stderr  # refused before the first group ran
    return line


def test_bench_refuses_a_folder_as_output_before_any_timing(tmp_path):
    line = _bench_error(tmp_path, tmp_path)
    assert line == f"anglestate bench: error: --output {tmp_path} is a folder; give a file path such as " + str(
        tmp_path / "bench.json"
    )


def test_bench_refuses_an_output_under_a_file(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    line = _bench_error(tmp_path, blocker / "bench.json")
    assert line == f"anglestate bench: error: --output {blocker / 'bench.json'}: {blocker} is a file, not a folder"


def test_bench_output_check_creates_the_folder_and_leaves_no_file(tmp_path):
    target = tmp_path / "new" / "deeper" / "bench.json"
    assert bench_options.check_output_file(str(target)) == str(target)
    assert target.parent.is_dir() and not target.exists()
    existing = tmp_path / "old.json"
    existing.write_text("{}\n")
    bench_options.check_output_file(existing)
    assert existing.read_text() == "{}\n"
    with pytest.raises(bench_options.OutputError, match=r"is a folder"):
        bench_options.check_output_file(f"{tmp_path}/sub/")


# ---- --jobs: the same numbers as one process -----------------------------------------------


def _short_scenario():
    return dataclasses.replace(default_scenario(), duration=1.5)


def test_run_experiment_gives_the_same_bits_with_two_jobs():
    scenario = _short_scenario()
    one = comparison.run_experiment(scenario, 3, jobs=1)
    calls = []
    two = comparison.run_experiment(scenario, 3, lambda done, total: calls.append((done, total)), jobs=2)
    assert calls == [(1, 3), (2, 3), (3, 3)]  # the progress bar still advances once per run
    assert one.metrics() == two.metrics()
    for method in comparison.METHODS:
        assert np.array_equal(one.errors[method], two.errors[method], equal_nan=True), method
        assert np.array_equal(one.nees[method], two.nees[method], equal_nan=True), method
        assert np.array_equal(one.tracks[method].poses, two.tracks[method].poses, equal_nan=True), method
    assert all(np.array_equal(a, b) for a, b in zip(one.true_poses, two.true_poses))
    assert np.isfinite(one.errors["angular_ekf"][:, one.warmup :]).all()  # real numbers were compared


def test_simulate_summary_is_the_same_with_one_and_two_jobs(tmp_path):
    scenario = tmp_path / "short.toml"
    text = default_scenario_text()
    scenario.write_text(text.replace("seed = 1\n", "seed = 1\nduration = 1.5\n", 1))
    summaries = []
    for jobs in ("1", "2"):
        out = tmp_path / f"jobs{jobs}"
        result = _command("simulate", str(scenario), "--runs", "3", "--jobs", jobs, "--output", str(out))
        assert result.returncode == 0, result.stderr
        assert "3/3" in result.stderr  # the progress bar
        summaries.append(json.loads((out / "summary.json").read_text()))
    assert summaries[0]["methods"] == summaries[1]["methods"]
    assert summaries[0]["runs"] == 3 and math.isfinite(summaries[0]["methods"]["angular_ekf"]["position_rmse_m"])


def default_scenario_text():
    from importlib import resources

    text = resources.files("anglestate.experiment").joinpath("scenarios/default.toml").read_text(encoding="utf-8")
    assert "seed = 1\n" in text
    return text


def test_error_map_gives_the_same_bits_with_two_jobs():
    arguments = dict(step=0.25, trials=50, seed=3, chunk=40)  # 289 points in 8 passes
    one = errormap.compute_error_map(PIERLOT_LANDMARKS, math.radians(0.5), jobs=1, **arguments)
    two = errormap.compute_error_map(PIERLOT_LANDMARKS, math.radians(0.5), jobs=2, **arguments)
    assert set(one) == set(two)
    for name in one:
        if name != "seconds":
            assert np.array_equal(one[name], two[name], equal_nan=True), name
    assert np.isfinite(one["mc_position_rms"]).sum() > 200


# ---- bench rows that need a missing tool ----------------------------------------------------


def test_bench_rows_without_a_compiler_say_they_need_one(monkeypatch):
    def no_compiler():
        raise suite.c_bench.Unavailable("no C compiler ($CC, gcc or cc)")

    monkeypatch.setattr(suite.c_bench, "compiler", no_compiler)
    rows = suite.bench_c(suite.SIZES["quick"])
    assert rows and all(math.isnan(row.median) for row in rows)
    table = format_table(rows)
    for row in rows:
        assert "needs a C compiler" in row.note
        assert next(line for line in table.splitlines() if line.startswith(row.name)).endswith(row.note)


def test_bench_rows_without_casadi_or_symforce_name_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "casadi", None)  # import casadi raises ImportError
    monkeypatch.setitem(sys.modules, "symforce", None)
    rows = {row.name: row for row in suite.bench_ops(suite.SIZES["quick"])}
    table = format_table(list(rows.values()))
    for label in ("pose", "pose+jacobian"):
        casadi, symforce = rows[f"ops model {label}: casadi"], rows[f"ops model {label}: symforce"]
        assert math.isnan(casadi.median) and "pip install 'anglestate[derive]'" in casadi.note
        assert math.isnan(symforce.median) and "pip install 'anglestate[bench]'" in symforce.note
        assert casadi.note in table and symforce.note in table
    measured = rows["ops model pose: anglestate"]
    assert math.isfinite(measured.median) and measured.note not in table  # notes only where NaN


def test_the_parser_needs_neither_numpy_nor_the_generated_code():
    """Building the command line imports no numpy and nothing of generated/ or the runtime,
    so `anglestate generate` starts even when generated/ is broken."""
    code = (
        "import sys, importlib; importlib.import_module('anglestate.cli.main').build_parser(); "
        "bad = [m for m in sys.modules if m == 'numpy' "
        "or m.startswith(('anglestate.generated', 'anglestate.runtime'))]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.parametrize("option", [["--samples", "-1"], ["--monte-carlo", "0"], ["--seed", "-2"]])
def test_verify_refuses_bad_counts_in_one_line(option):
    result = subprocess.run([sys.executable, "-m", "anglestate.cli", "verify", *option], capture_output=True, text=True)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert option[1] in result.stderr


def test_errormap_refuses_a_grid_beyond_its_bound_in_one_line(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "anglestate.cli", "errormap", "--step", "1e-7", "--output", str(tmp_path / "out")],
        capture_output=True,
        text=True,
    )
    assert result.returncode != 0 and "Traceback" not in result.stderr, result.stderr
    assert "--step 1e-07" in result.stderr and "triangulations" in result.stderr


def test_localize_words_the_bearing_span():
    """localize's line on summary.json's bearing_span (cli/localize.py): the unseen side and
    the bearings beyond the view named with their figures, neither when there is none, and a
    full circle said so."""
    from anglestate.cli.localize import bearing_span_text
    from anglestate.runtime.localizer.view import BearingSpan

    def text(bearings, field_of_view=1.117):
        span = BearingSpan(field_of_view)
        for bearing in bearings:
            span.add(bearing)
        return bearing_span_text(span.summary()), span.summary()

    masked, s = text(np.linspace(-0.2, 0.6, 400))  # 0.6: past the ±0.5585 edge
    assert f"none in its right {s['unseen'][0]:.3f} rad" in masked and "left" not in masked
    assert f"{s['outside']} beyond it (up to {0.6 - 0.5585:.3f} rad past its edge)" in masked
    clean, _ = text(np.linspace(-0.55, 0.55, 400))
    assert "none in" not in clean and "beyond" not in clean and "against the configured view ±0.558" in clean
    assert text(np.linspace(-3.0, 3.0, 400), 2.0 * math.pi)[0].endswith("(a full circle configured)")
