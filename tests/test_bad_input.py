"""Bad input: one clear line naming the parameter and the rule, a non-zero exit, no traceback."""

import subprocess
import sys

import pytest

from fad_msgs_py.params import ParamError, load_file, parse_assignments
from graph_support import ROOT, assert_error, isolated_env, launch


@pytest.mark.parametrize("assignment,words", [
    ("M=-1", ["'M'", ">= 0.01"]), ("M=0", ["'M'", ">= 0.01"]), ("E=nan", ["'E'"]),
    ("d1=-0.1", ["'d1'", ">= 0"]), ("KA=abc", ["'KA'"]), ("rate=5", ["'rate'", ">= 10"]),
    ("bogus=1", ["unknown parameter 'bogus'"]), ("KA", ["KEY=VALUE"]),
])
def test_runner_rejects_bad_set(assignment, words):
    assert_error(launch("--set", assignment, "--no-analysis"), words)


def test_runner_rejects_unknown_scenario():
    assert_error(launch("--scenario", "nope"), ["unknown scenario 'nope'"])


@pytest.mark.parametrize("text,words", [
    ("KA: [1, 2\n", ["malformed YAML", "line"]), ("- 1\n- 2\n", ["mapping"]),
    ("M: -3\n", ["'M'"]), ("travel_min: 1.0\ntravel_max: 0.5\n", ["travel_min"]),
])
def test_runner_rejects_bad_parameter_file(tmp_path, text, words):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    assert_error(launch("--params", str(path)), words)


def test_missing_parameter_file():
    assert_error(launch("--params", "/nonexistent/file.yaml"), ["cannot read"])


@pytest.mark.parametrize("module", ["fad_plant_sim.node", "fad_human_model.node",
                                    "fad_control.node"])
def test_node_refuses_bad_parameter_at_startup(module):
    result = subprocess.run([sys.executable, "-m", module, "--ros-args", "-p", "M:=-2.0"],
                            capture_output=True, text=True, timeout=60, cwd=ROOT,
                            env=isolated_env())
    assert_error(result, ["'M' must be a number >= 0.01"])


def test_ros_params_file_and_set_parser(tmp_path):
    path = tmp_path / "ros.yaml"
    path.write_text("/**:\n  ros__parameters:\n    KA: 150\n    d1: 0.05\n")
    assert load_file(path) == {"KA": 150.0, "d1": 0.05}
    assert parse_assignments(["KA=200", "end_stops=true"]) == {"KA": 200.0, "end_stops": True}
    with pytest.raises(ParamError, match="'Gv' must be a number >= 0"):
        parse_assignments(["Gv=-1"])
