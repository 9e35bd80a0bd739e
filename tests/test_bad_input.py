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


@pytest.mark.parametrize("command", [
    ("launch", "--bag", "/proc/fad"), ("launch", "--series", "/proc/fad.npz"),
    ("launch", "--logs", "/proc/fad"), ("cli", "identify", "BAG", "--plot", "/proc/fad.png"),
    ("cli", "report", "BAG", "--output", "/proc/fad.html"),
    ("cli", "bag", "BAG", "--report", "/proc/fad.md"),
])
def test_an_output_where_nothing_can_be_written_is_refused_before_any_work(command, tmp_path):
    """/proc passes access(W_OK) for root and refuses every new file: the check makes a
    file to know (before, --bag, --series and --plot were refused after the work)."""
    kind, *args = command
    if kind == "launch":
        result = launch(*args, "--no-analysis")
    else:
        bag = tmp_path / "no_bag_needed"  # the outputs are checked before the bag is read
        result = subprocess.run([sys.executable, "-m", "fad_analysis.cli",
                                 *[str(bag) if a == "BAG" else a for a in args]],
                                capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert_error(result, [args[-2], "/proc", "not writable"])


def test_runner_rejects_unknown_scenario():
    assert_error(launch("--scenario", "nope"), ["unknown scenario 'nope'"])


@pytest.mark.parametrize("text,words", [
    ("KA: [1, 2\n", ["malformed YAML", "line"]), ("- 1\n- 2\n", ["mapping"]),
    ("M: -3\n", ["'M'"]), ("travel_min: 1.0\ntravel_max: 0.5\n", ["travel_min"]),
    # PyYAML keeps the last of a key given twice, silently; YAML 1.1 reads 0x10 as 16
    ("KA: 100\nKd: 3.0\nKA: 200\n", ["'KA' is given twice", "line 3"]),
    ("fad_controller:\n  ros__parameters:\n    KA: 1.0\n    KA: 2.0\n",
     ["'fad_controller.ros__parameters.KA' is given twice"]),
    ("KA: 0x10\n", ["'KA'", "'0x10'"]),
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


@pytest.mark.parametrize("module", ["fad_plant_sim.node", "fad_human_model.node",
                                    "fad_control.node", "fad_analysis.ros.node"])
def test_a_node_asked_for_help_prints_it_and_starts_nothing(module):
    """`fad-human-node --help` once started a node that waited for peers for ever."""
    result = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True,
                            text=True, timeout=60, cwd=ROOT, env=isolated_env())
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: ") and "--params-file" in result.stdout
    assert "-node`:" in result.stdout  # what the node is, from its module


def test_ros_params_file_and_set_parser(tmp_path):
    path = tmp_path / "ros.yaml"
    path.write_text("/**:\n  ros__parameters:\n    KA: 150\n    d1: 0.05\n")
    assert load_file(path) == {"KA": 150.0, "d1": 0.05}
    assert parse_assignments(["KA=200", "end_stops=true"]) == {"KA": 200.0, "end_stops": True}
    with pytest.raises(ParamError, match="'Gv' must be a number >= 0"):
        parse_assignments(["Gv=-1"])


# Written by the real `ros2 param dump` (ros2cli 0.32.2 on these wheels) of each loop node of
# `launch_fad.py --mode realtime` on 2026-12-23: the ROS-owned keys and the runner's own.
DUMPS = ROOT / "tests" / "ros2_param_dump"


def resolved(*argv: str) -> dict:
    from fad_runner.command_line import parse_args, resolve_params
    args, _ = parse_args(list(argv))
    return resolve_params(args)


@pytest.mark.parametrize("node", ["fad_controller", "fad_human", "fad_plant"])
def test_a_ros2_param_dump_of_each_node_loads_for_a_run_like_its_own(node):
    import yaml
    dumped = yaml.safe_load((DUMPS / f"{node}.yaml").read_text())[f"/{node}"]["ros__parameters"]
    params = resolved("--params", str(DUMPS / f"{node}.yaml"))
    for name, value in dumped.items():
        if name not in ("use_sim_time", "start_type_description_service"):
            assert params[name] == value, name


def test_a_dump_whose_runner_values_disagree_says_which_to_drop():
    """The dump's run had the runner's observer only; a lockstep --bag run has two readers."""
    with pytest.raises(ParamError, match=r"'observers' is the runner's to set .* 2 for this "
                                         r"run.* says 1; drop it"):
        resolved("--params", str(DUMPS / "fad_controller.yaml"), "--mode", "lockstep",
                 "--bag", "/tmp/never-made")


@pytest.mark.parametrize("text,words", [
    ("/fad_controller:\n  ros__parameters:\n    KA: 150\n/fad_human:\n  ros__parameters:\n"
     "    KA: 160\n", ["'KA' is 150", "160 for /fad_human", "one run has one value"]),
    ("/**:\n  ros__parameters:\n    use_sim_time: 'yes'\n",
     ["'use_sim_time' must be true or false"]),
    ("/fad_human:\n  ros__parameters: 5\n", ["/fad_human", "ros__parameters must hold a mapping"]),
])
def test_ros_params_files_that_cannot_be_one_run_are_refused(tmp_path, text, words):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    assert_error(launch("--params", str(path), "--no-analysis"), words)


def test_a_dump_runs_the_graph():
    result = launch("--params", str(DUMPS / "fad_plant.yaml"), "--mode", "lockstep",
                    "--duration", "0.1", "--no-analysis", env=isolated_env())
    assert result.returncode == 0, result.stderr
    assert "messages:" in result.stdout


@pytest.mark.slow  # the 20 s start-up limit is its time; CI reached 399 s (2026-12-23)
def test_a_node_started_alone_gives_up_at_the_start_up_limit():
    """With no peers a node once waited for ever (its watchdog began when its readers
    matched); docs/running.md promises the 20 s start-up limit. Both modes at once, each
    on a domain of its own (the limit is the test's time)."""
    from fad_ros.lockstep import STARTUP_LIMIT
    alone = {mode: subprocess.Popen([sys.executable, "-m", "fad_control.node", "--ros-args",
                                     "-p", f"mode:={mode}"], stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True, cwd=ROOT,
                                    env=isolated_env())
             for mode in ("lockstep", "realtime")}
    for mode, node in alone.items():
        try:
            _, err = node.communicate(timeout=STARTUP_LIMIT + 40)
        finally:
            if node.poll() is None:
                node.kill()
                node.wait()
        assert node.returncode == 1, (mode, err)
        assert "fad_controller: peers never appeared" in err, (mode, err)
