"""`anglestate evaluate` (cli/evaluate.py): one configuration over several converted logs
(simulated here: tests/simulated_logs.py), one table; the scores are localize's own, the
pool gives the same table as one process, and a bad folder is one line before any work."""

import json
import re
import shutil
import warnings

import numpy as np
import pytest
import simulated_logs as sl
from scipy import stats

from anglestate.cli.evaluate import case_row, markdown_table
from anglestate.cli.main import main
from anglestate.logs import events as ev
from anglestate.runtime.consistency import chi2_quantile
from anglestate.runtime.localizer import Localizer, errors_against_truth, run
from anglestate.runtime.localizer.scoring import false_states


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """Two converted logs (robots a and b) and the configuration file."""
    root = tmp_path_factory.mktemp("fleet")
    cases = [sl.write_case(root / name, seed, duration=20.0) for name, seed in (("a", 11), ("b", 12))]
    config = root / "CONFIG.toml"
    config.write_text(sl.config_toml())
    return cases, config


def _evaluate(cases, config, output, *options):
    paths = [str(case) for case in cases]
    return main(["evaluate", *paths, "--config", str(config), "--output", str(output), "--no-progress", *options])


def _rows(output):
    return json.loads((output / "evaluate.json").read_text())["cases"]


def test_each_case_is_scored_as_the_localizer_scores_it(fleet, tmp_path, capsys):
    cases, config = fleet
    assert _evaluate(cases, config, tmp_path / "out", "--jobs", "1") == 0
    rows = _rows(tmp_path / "out")
    assert [row["case"] for row in rows] == ["a", "b"]
    for case, row in zip(cases, rows):
        rows_in = ev.read_events(case / "EVENTS.csv")
        ids, xy = ev.read_landmarks(case / "LANDMARKS.csv")
        loc = Localizer(xy, ids, sl.CONFIG)
        run(loc, rows_in)
        metrics, compared = errors_against_truth(loc.trajectory, *ev.read_truth(case / "TRUTH.csv"))
        for key in ("position_rmse_m", "position_max_m", "heading_rmse_rad", "nees_inside_95"):
            assert row[key] == metrics[key], key
        assert row["lost"] == loc.counts["lost"] and row["starts"] == loc.counts["initializations"]
        assert row["odometry_delay"] == sl.DELAY and row["ids"] is True and row["filter"] == "pose"
        assert row["first_pose_error_m"] == pytest.approx(float(np.hypot(*compared[1][0, :2])))
        assert (tmp_path / "out" / row["case"] / "trajectory.csv").is_file()
    table = (tmp_path / "out" / "evaluate.md").read_text()
    lines = table.splitlines()
    assert len(lines) == 4 and lines[0].startswith("| case | filter | ids | delay (s) | position RMSE (m)")
    assert f"| a | pose | yes | 0.20 | {rows[0]['position_rmse_m']:.3f} |" in lines[2]
    assert table.strip() in capsys.readouterr().out


def test_the_pool_gives_the_table_of_one_process(fleet, tmp_path):
    cases, config = fleet
    assert _evaluate(cases, config, tmp_path / "one", "--jobs", "1") == 0
    assert _evaluate(cases, config, tmp_path / "two", "--jobs", "2") == 0
    assert (tmp_path / "one" / "evaluate.md").read_text() == (tmp_path / "two" / "evaluate.md").read_text()
    one, two = _rows(tmp_path / "one"), _rows(tmp_path / "two")
    assert [{k: v for k, v in r.items() if k != "folder"} for r in one] == [
        {k: v for k, v in r.items() if k != "folder"} for r in two
    ]


def test_options_reach_localize_no_ids_filter_and_the_delay_search(fleet, tmp_path):
    cases, config = fleet
    searching = tmp_path / "SEARCH.toml"
    searching.write_text(sl.config_toml(sl.CONFIG.updated({"odometry": {"delay": 0.0, "delay_search": [0.0, 0.2]}})))
    assert _evaluate(cases[:1], searching, tmp_path / "out", "--no-ids", "--filter", "angular", "--jobs", "1") == 0
    (row,) = _rows(tmp_path / "out")
    assert row["ids"] is False and row["filter"] == "angular"
    assert row["odometry_delay"] == 0.2 and [c["delay"] for c in row["delay_search"]] == [0.0, 0.2]
    summary = json.loads((tmp_path / "out" / "a" / "summary.json").read_text())
    assert summary["counts"]["associated"] > 0 and summary["counts"]["with_id"] == 0


def test_a_case_without_truth_is_run_and_not_scored(fleet, tmp_path):
    cases, config = fleet
    case = tmp_path / "c"
    shutil.copytree(cases[0], case)
    (case / "TRUTH.csv").unlink()
    assert _evaluate([case], config, tmp_path / "out", "--jobs", "1") == 0
    (row,) = _rows(tmp_path / "out")
    assert row["position_rmse_m"] is None and "first_pose_error_m" not in row and row["lost"] == 0
    assert "| c | pose | yes | 0.20 | – | – | – | – | 0 | 1 |" in (tmp_path / "out" / "evaluate.md").read_text()


def test_a_case_localize_refuses_is_a_row_and_an_error_and_the_others_are_scored(fleet, tmp_path, capsys):
    cases, config = fleet
    bad = tmp_path / "bad"
    shutil.copytree(cases[0], bad)
    with open(bad / "EVENTS.csv", "a") as events:
        events.write("30.0,odom,0.1\n")
    status = _evaluate([bad, cases[1]], config, tmp_path / "out", "--jobs", "1")
    captured = capsys.readouterr()
    assert status == 2
    bad_row, good = _rows(tmp_path / "out")
    assert "EVENTS.csv" in bad_row["error"] and good["position_rmse_m"] is not None
    assert f"anglestate evaluate: {bad}: anglestate localize: " in captured.err
    assert "| bad | – |" in (tmp_path / "out" / "evaluate.md").read_text()


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda tmp, cases, config: ([tmp / "none"], config), r"none: not a folder$"),
        (lambda tmp, cases, config: ([config], config), r"CONFIG\.toml: a file, not a folder$"),
        (lambda tmp, cases, config: ([tmp], config), r": no EVENTS\.csv or LANDMARKS\.csv \(a folder as `anglestate"),
        (
            lambda tmp, cases, config: ([cases[0], shutil.copytree(cases[0], tmp / "x" / "a")], config),
            r"are both named 'a': their outputs would collide$",
        ),
        (lambda tmp, cases, config: (cases, tmp / "NONE.toml"), r"NONE\.toml: no such file$"),
    ],
)
def test_a_bad_folder_or_configuration_is_one_line_before_any_work(fleet, tmp_path, capsys, make, message):
    cases, config = make(tmp_path, *fleet)
    assert _evaluate(cases, config, tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert err.startswith("anglestate evaluate: ") and err.count("\n") == 1
    assert re.search(message, err.strip()), err
    assert not (tmp_path / "out").exists()


def test_a_smoothed_trajectory_is_scored_beside_the_filters(fleet, tmp_path):
    """With --smooth the row also scores the case's smoothed.csv (localize --smooth writes it,
    the header of trajectory.csv): here the filter's own trajectory, so the scores agree."""
    cases, config = fleet
    assert _evaluate(cases[:1], config, tmp_path / "out", "--jobs", "1") == 0
    output = tmp_path / "out" / "a"
    shutil.copy(output / "trajectory.csv", output / "smoothed.csv")
    row = case_row("a", cases[0], output, smooth=True)
    assert row["smoothed"]["position_rmse_m"] == row["position_rmse_m"]
    assert "smoothed RMSE (m)" in markdown_table([row]).splitlines()[0]
    assert "smoothed" not in case_row("a", cases[0], output)


def test_an_exception_that_escapes_localize_is_that_cases_error(fleet, tmp_path, monkeypatch, capsys):
    """MRCLAM run 6 robot 1 with the angular filter raised ValueError (an indefinite update)
    out of localize: the case is a row with that error and the others are still scored."""
    from anglestate.cli import localize

    cases, config = fleet
    real = localize.cmd_localize

    def failing(args):
        if "/a/" in args.events.replace("\\", "/"):
            raise ValueError("update would leave the covariance indefinite")
        return real(args)

    monkeypatch.setattr(localize, "cmd_localize", failing)
    assert _evaluate(cases, config, tmp_path / "out", "--jobs", "1") == 2
    bad, good = _rows(tmp_path / "out")
    assert bad["error"].endswith("uncaught ValueError: update would leave the covariance indefinite")
    assert good["position_rmse_m"] is not None
    assert "uncaught ValueError" in capsys.readouterr().err


# ---- errors_against_truth (runtime/localizer/scoring.py), by hand ----------------------------

TRUTH_T = np.array([0.0, 10.0])
TRUTH_POSES = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 1.0]])  # (t, 0, 0.1 t) in between


def _row(t, error, covariance):
    """A tracked trajectory row at t whose pose is the truth plus error."""
    return (t, np.array([t, 0.0, 0.1 * t]) + error, np.asarray(covariance, dtype=float), "tracking")


def test_the_scores_against_truth_are_those_computed_by_hand():
    """Four compared rows: position errors 5 (3, 4), 1 (0.6, -0.8), 0 and 0.5 m; heading
    errors 0.1, -0.2, 0, 0 rad; NEES 9 + 16/4 + 1 = 14, 1 + 1 + 1 = 3, NaN (a singular
    covariance), 0.25; rows outside the truth's span or without a pose are not compared."""
    trajectory = [
        (-1.0, np.zeros(3), np.eye(3), "tracking"),  # before the truth
        _row(2.0, [3.0, 4.0, 0.1], np.diag([1.0, 4.0, 0.01])),
        _row(5.0, [0.6, -0.8, -0.2], np.diag([0.36, 0.64, 0.04])),
        (6.0, None, None, "searching"),
        _row(8.0, [0.0, 0.0, 0.0], np.zeros((3, 3))),
        _row(9.0, [0.0, 0.5, 0.0], np.eye(3)),
        (11.0, np.zeros(3), np.eye(3), "tracking"),  # after it
    ]
    metrics, (t, error, covariances, truth) = errors_against_truth(trajectory, TRUTH_T, TRUTH_POSES)
    band = metrics.pop("nees_band_95")
    assert band == pytest.approx([stats.chi2.ppf(0.025, 3), stats.chi2.ppf(0.975, 3)], rel=1e-9)  # 0.216, 9.35
    assert metrics == pytest.approx(
        {
            "compared_rows": 4,
            "position_rmse_m": np.sqrt((25.0 + 1.0 + 0.0 + 0.25) / 4),
            "position_max_m": 5.0,
            "heading_rmse_rad": np.sqrt((0.01 + 0.04) / 4),
            "nees_mean": (14.0 + 3.0 + 0.25) / 3,
            "nees_median": 3.0,
            "nees_inside_95": 2 / 4,  # 3 and 0.25 inside [0.216, 9.35]; 14 and NaN outside
            "nees_singular_rows": 1,
        },
        rel=1e-9,
    )
    assert t.tolist() == [2.0, 5.0, 8.0, 9.0] and covariances.shape == (4, 3, 3)
    np.testing.assert_allclose(truth, [[2.0, 0.0, 0.2], [5.0, 0.0, 0.5], [8.0, 0.0, 0.8], [9.0, 0.0, 0.9]])
    np.testing.assert_allclose(error[:, :2], [[3.0, 4.0], [0.6, -0.8], [0.0, 0.0], [0.0, 0.5]], atol=1e-12)


def test_without_a_compared_row_or_a_regular_covariance_the_scores_say_so():
    """No row inside the truth's span: only compared_rows (and with the summary the false
    losses and suspicions); every covariance singular: NaN NEES figures, without NumPy's
    empty-slice warnings."""
    outside = [(11.0, np.zeros(3), np.eye(3), "tracking")]
    assert errors_against_truth(outside, TRUTH_T, TRUTH_POSES) == ({"compared_rows": 0}, None)
    summary = {"losses": [{"t": 5.0, "pose": [5.1, 0.0, 0.5], "covariance": np.eye(3).tolist()}], "suspicions": []}
    metrics, compared = errors_against_truth(outside, TRUTH_T, TRUTH_POSES, summary)
    assert (metrics, compared) == ({"compared_rows": 0, "false_losses": 1, "false_suspicions": 0}, None)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        metrics, _ = errors_against_truth([_row(5.0, [0.1, 0.0, 0.0], np.zeros((3, 3)))], TRUTH_T, TRUTH_POSES)
    assert metrics["compared_rows"] == 1 and metrics["nees_singular_rows"] == 1 and metrics["nees_inside_95"] == 0.0
    assert np.isnan(metrics["nees_mean"]) and np.isnan(metrics["nees_median"])


def test_a_nees_on_the_band_s_edge_is_inside():
    """The 95 % band is closed, as consistency.fraction_inside's (low <= NEES <= high): an
    error (b, 0, 0) with the covariance diag(b, 1, 1) has a NEES of b·(b/b) = b exactly (at
    t = 0, where the truth is (0, 0, 0) and the error is the pose itself)."""
    low, high = chi2_quantile(0.025, 3), chi2_quantile(0.975, 3)
    edges = [_row(0.0, [b, 0.0, 0.0], np.diag([b, 1.0, 1.0])) for b in (low, high)]
    metrics, _ = errors_against_truth(edges, TRUTH_T, TRUTH_POSES)
    assert metrics["nees_band_95"] == [low, high] and metrics["nees_inside_95"] == 1.0


def test_a_false_loss_is_a_recorded_state_within_three_sigmas_of_the_truth():
    """false_states by hand, the truth at (t, 0) with the heading 0.1 t: a state inside the
    truth's span (its ends included) whose position is within FALSE_SIGMAS = 3 standard
    deviations (Mahalanobis, closed) counts; one outside the span is skipped, not the end."""
    truth_t = np.array([0.0, 5.0, 10.0])
    truth_poses = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.5], [10.0, 0.0, 1.0]])

    def state(t, x, y, variance=1.0):
        return {"t": t, "pose": [x, y, 0.0], "covariance": (variance * np.eye(3)).tolist()}

    states = [
        state(-1.0, -1.0, 0.0),  # before the truth: skipped
        state(0.0, 0.1, 0.0),  # the span's first instant, 0.1 σ off: counts
        state(5.0, 8.0, 0.0),  # exactly 3 σ off (3² = 9): counts
        state(6.0, 10.0, 0.0),  # 4 σ off: a true loss
        state(8.0, 8.0, 0.0, variance=0.01),  # on the truth's position (not its heading): counts
        state(10.0, 10.0, 0.2),  # the span's last instant: counts
        state(11.0, 11.0, 0.0),  # after it: skipped
    ]
    assert false_states(states, truth_t, truth_poses) == 4
    assert false_states(states[3:4], truth_t, truth_poses) == 0 and false_states([], truth_t, truth_poses) == 0
