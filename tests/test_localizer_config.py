"""The localizer's configuration tree (runtime/localizer/config.py): every key of
docs/localize.md and its default, CONFIG.toml read into frozen tables, and one-line errors
naming the key and the bad value."""

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from anglestate.runtime.localizer import (
    ConfigError,
    FilterConfig,
    InitialConfig,
    Localizer,
    LocalizerConfig,
    OdometryConfig,
    SensorConfig,
)

REPO = Path(__file__).resolve().parent.parent


def _documented():
    """The TOML block of docs/localize.md's "every key and its default", as a dict."""
    from anglestate.runtime.localizer.config import tomllib

    text = (REPO / "docs" / "localize.md").read_text(encoding="utf-8")
    section = text.split("## CONFIG.toml: every key and its default", 1)[1]
    block = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    return tomllib.loads(block)


def test_the_documented_keys_are_the_tree_and_their_defaults_its_defaults():
    documented = _documented()
    defaults = LocalizerConfig().to_dict()
    assert list(documented) == list(defaults)
    for table, keys in documented.items():
        if table == "initial":
            assert defaults["initial"] is None  # optional: documented with an example pose
            assert list(keys) == [f.name for f in dataclasses.fields(InitialConfig)]
            assert keys["sigma"] == list(InitialConfig(pose=(0, 0, 0)).sigma)
            continue
        assert list(keys) == list(defaults[table]), table
        for key, value in keys.items():
            expected = defaults[table][key]
            if key == "field_of_view":  # written to 10 digits
                assert math.isclose(value, expected, rel_tol=1e-9)
            else:
                assert value == expected and type(value) is type(expected), (table, key)


def test_the_documented_block_reads_as_a_file(tmp_path):
    path = tmp_path / "CONFIG.toml"
    text = (REPO / "docs" / "localize.md").read_text(encoding="utf-8")
    path.write_text(re.search(r"```toml\n(.*?)```", text.split("every key and its default", 1)[1], re.S).group(1))
    config = LocalizerConfig.from_toml(path)
    assert config.initial == InitialConfig(pose=(0.0, 0.0, 0.0), sigma=(0.1, 0.1, 0.05))
    assert dataclasses.replace(config, initial=None).filter == FilterConfig()


def test_mrclam_config_reads():
    config = LocalizerConfig.from_toml(REPO / "docs" / "configs" / "mrclam.toml")
    assert config.initial is None  # the localizer finds the start (issue 27 item 4)
    assert config.odometry.delay == 0.0 and config.odometry.delay_search == (0.0, 0.1, 0.2, 0.3)
    assert config.calibration.model == "speed_law" and config.sensor.range == (0.0, 10.0)


def test_mrclam_config_says_where_every_value_comes_from():
    """Every key of docs/configs/mrclam.toml has a comment on its line (issue 27 item 4)."""
    lines = (REPO / "docs" / "configs" / "mrclam.toml").read_text(encoding="utf-8").splitlines()
    keys = [line for line in lines if "=" in line.split("#")[0] and not line.lstrip().startswith("#")]
    assert len(keys) >= 10
    assert [line for line in keys if "#" not in line or not line.split("#", 1)[1].strip()] == []


def test_config_reads_the_issues_example(tmp_path):
    path = tmp_path / "CONFIG.toml"
    path.write_text(
        '[filter]\ntype = "pose"\nbearing_sigma = 0.0105\ngate_probability = 0.99\nlatency = 0.2\n'
        "[odometry]\nalong = 5e-3\ncross = 1.25e-3\nheading = 1.1e-2\nheading_per_second = 3e-4\n"
        "[sensor]\nmount = [0.0, 0.0, 0.0]\nrange = [0.0, 30.0]\nfield_of_view = 6.283185307\n"
        "[initial]\npose = [0.0, 0.0, 0.0]\nsigma = [0.1, 0.1, 0.05]\n"
    )
    config = LocalizerConfig.from_toml(path)
    assert config.filter.type == "pose" and config.odometry.cross == 1.25e-3
    assert config.initial == InitialConfig(pose=(0.0, 0.0, 0.0), sigma=(0.1, 0.1, 0.05))
    assert LocalizerConfig.from_dict(config.to_dict()) == config


def test_integers_are_read_as_floats_and_lists_as_tuples():
    config = LocalizerConfig.from_dict({"odometry": {"along": 1}, "sensor": {"range": [0, 5]}})
    assert type(config.odometry.along) is float and config.sensor.range == (0.0, 5.0)
    assert all(type(v) is float for v in config.sensor.range)


def test_the_tree_is_frozen_and_updated_makes_a_copy():
    config = LocalizerConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.filter.type = "pose"
    changed = config.updated({"filter": {"type": "pose"}, "initial": {"pose": [1, 2, 0.5]}})
    assert changed.filter.type == "pose" and changed.filter.latency == config.filter.latency
    assert changed.initial.pose == (1.0, 2.0, 0.5) and config.initial is None
    assert changed.updated({"initial": None}).initial is None
    with pytest.raises(ConfigError, match=r"^unknown key filter\.kind"):
        config.updated({"filter": {"kind": "pose"}})


def test_initial_covariance_is_the_diagonal_of_the_squared_sigmas():
    initial = InitialConfig(pose=(0.0, 0.0, 0.0), sigma=(0.1, 0.2, 0.05))
    assert np.array_equal(initial.covariance(), np.diag([0.1 * 0.1, 0.2 * 0.2, 0.05 * 0.05]))


@pytest.mark.parametrize(
    "text, message",
    [
        ('[filter]\ntype = "kalman"\n', r"key filter\.type: expected \"angular\" or \"pose\", got 'kalman'$"),
        ('[filter]\nbackend = "gpu"\n', r"key filter\.backend: expected \"auto\" or \"python\" or \"c\", got 'gpu'$"),
        ('[filter]\nbad_rows = "drop"\n', r"key filter\.bad_rows: expected \"error\" or \"skip\", got 'drop'$"),
        ("[filter]\ntype = 3\n", r"key filter\.type: expected a string, got 3$"),
        (
            "[filter]\nbearing_sigma = -1.0\n",
            r"key filter\.bearing_sigma: expected a positive number \(rad\), got -1\.0$",
        ),
        ("[filter]\ngate_probability = 1.0\n", r"key filter\.gate_probability: expected a probability in \(0, 1\)"),
        ("[filter]\nlatency = -0.1\n", r"key filter\.latency: expected a non-negative number \(s\), got -0\.1$"),
        ("[filter]\nlost_after = 0\n", r"key filter\.lost_after: expected a positive integer, got 0$"),
        ("[filter]\nnis_window = 2.5\n", r"key filter\.nis_window: expected a positive integer, got 2\.5$"),
        ("[filter]\nnis_window = true\n", r"key filter\.nis_window: expected a positive integer, got True$"),
        ("[recovery]\ncandidate_starts = 1\n", r"key recovery\.candidate_starts: expected true or false, got 1$"),
        (
            "[recovery]\ninflate = [0.1, -0.1, 0.0]\n",
            r"key recovery\.inflate: expected three non-negative standard deviations, got \[0\.1, -0\.1, 0\.0\]$",
        ),
        ('[odometry]\nalong = "big"\n', r"key odometry\.along: expected a finite number, got 'big'$"),
        ("[odometry]\ncross = -1e-3\n", r"key odometry\.cross: expected a non-negative number, got -0\.001$"),
        ("[odometry]\ndelay = inf\n", r"key odometry\.delay: expected a finite number, got inf$"),
        (
            "[sensor]\nmount = [0.0, 0.0]\n",
            r"key sensor\.mount: expected a list of 3 finite numbers, got \[0\.0, 0\.0\]$",
        ),
        ("[sensor]\nmount = [0.0, 0.0, 2e9]\n", r"key sensor\.mount: expected a yaw of at most 1e\+09 rad"),
        (
            "[sensor]\nrange = [5.0, 1.0]\n",
            r"key sensor\.range: expected \[min, max\] with 0 <= min < max \(m\), got \[5\.0",
        ),
        ("[sensor]\nrange = 5\n", r"key sensor\.range: expected a list of 2 finite numbers, got 5$"),
        ("[sensor]\nfield_of_view = 7.0\n", r"key sensor\.field_of_view: expected a number in \(0, 2 pi\] \(rad\)"),
        ("[association]\nstartup_window = 0\n", r"key association\.startup_window: expected a positive number \(s\)"),
        ("[association]\nmin_inliers = 0\n", r"key association\.min_inliers: expected a positive integer, got 0$"),
        ("[association]\nlead = -1.0\n", r"key association\.lead: expected a non-negative number \(nats\)"),
        ("[association]\nmargin = 15.0\n", r"unknown key association\.margin \(expected one of startup_window, "),
        (
            "[initial]\nsigma = [0.1, 0.1, 0.1]\n",
            r"key initial\.pose: expected \[x, y, psi\] in an \[initial\] table, missing$",
        ),
        ("[initial]\npose = [0, 0, 0]\nsigma = [0.1, 0.0, 0.1]\n", r"key initial\.sigma: expected three positive"),
        (
            "[initial]\npose = [0, 0, 0]\nheading = 1\n",
            r"unknown key initial\.heading \(expected one of pose, sigma\)$",
        ),
        (
            "[filter2]\n",
            r"unknown table \[filter2\] \(expected filter, odometry, sensor, association, calibration, recovery, "
            r"verdict, initial\)$",
        ),
        ("filter = 3\n", r"key filter: expected a table, got 3$"),
        ("[sensor]\nfov = 1.0\n", r"unknown key sensor\.fov \(expected one of mount, range, field_of_view\)$"),
        ("x = = 1\n", r"not valid TOML: "),
    ],
)
def test_config_errors_are_one_line_naming_the_file_and_the_key(tmp_path, text, message):
    path = tmp_path / "CONFIG.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=f"^{re.escape(str(path))}: {message}") as error:
        LocalizerConfig.from_toml(path)
    assert "\n" not in str(error.value)


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match=r"CONFIG\.toml: no such file$"):
        LocalizerConfig.from_toml(tmp_path / "CONFIG.toml")


def test_tables_built_in_python_are_checked_the_same_way():
    with pytest.raises(ConfigError, match=r"^key filter\.type: expected \"angular\" or \"pose\", got 'kalman'$"):
        FilterConfig(type="kalman")
    with pytest.raises(ConfigError, match=r"^key odometry\.along: expected a non-negative number"):
        OdometryConfig(along=-1.0)
    with pytest.raises(ConfigError, match=r"^key sensor\.range: expected a list of 2 finite numbers"):
        SensorConfig(range=(0.0, math.nan))
    with pytest.raises(ConfigError, match=r"^table \[odometry\]: expected OdometryConfig"):
        LocalizerConfig(odometry={"along": 1.0})
    with pytest.raises(TypeError, match="config must be a LocalizerConfig"):
        Localizer(np.eye(3, 2), None, {"filter": {"type": "pose"}})


def test_a_bad_value_is_shown_whole_up_to_60_characters_and_cut_beyond():
    """The one-line error shows the bad value's repr (a tuple as the TOML list it stands
    for) whole up to 60 characters; a longer one is cut to 60, its last four " ...", so a
    long value keeps the line short."""
    expected = r"^key filter\.type: expected \"angular\" or \"pose\", got "
    with pytest.raises(ConfigError, match=expected + "'" + "a" * 58 + "'$"):
        FilterConfig(type="a" * 58)  # its repr is 60 characters
    with pytest.raises(ConfigError, match=expected + "'" + "a" * 55 + r" \.\.\.$"):
        FilterConfig(type="a" * 59)  # 61: the first 56 and " ..."
    tuple_shown = r"^key sensor\.mount: expected a list of 3 finite numbers, got \[1\.0, 2\.0\]$"
    with pytest.raises(ConfigError, match=tuple_shown):
        SensorConfig(mount=(1.0, 2.0))
