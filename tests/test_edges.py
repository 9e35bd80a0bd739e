"""At the edges every answer is true or one clear line: YAML bounds, parameter types, the
analysis knowing its accuracy, bounded work, outputs checked before work, signals, pipes."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fad_analysis import cli
from fad_analysis.theory import sampled
from fad_analysis.theory.argument import unstable_count_argument
from fad_analysis.theory.independent import unstable_at
from fad_analysis.theory.simulate import rk4_step_limit, simulate
from fad_msgs_py import safe_yaml
from fad_msgs_py.params import SCHEMA, ParamError, defaults, load_file, parse_assignments
from fad_msgs_py.scenarios import load_scenario
from graph_support import ROOT, assert_error, isolated_env, launch, one_clean_line, stop

#: 427 bytes that expand to 9^7 values the moment anything walks them
ALIAS_BOMB = "[" + ", ".join(
    f"&{name} [" + ", ".join([f"*{prev}" if prev else "1"] * 9) + "]"
    for prev, name in zip(["", "a", "b", "c", "d", "e", "f"], "abcdefg")) + "]"


def run_cli(capsys, *args) -> tuple[int, str, str]:
    code = cli.main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line(code: int, err: str, expected_code: int, *words: str) -> None:
    assert code == expected_code, err
    line = one_clean_line(err)
    for word in words:
        assert word in line, (word, line)
    assert len(line) < 300, line  # names the problem, never echoes a huge value


# --- YAML: size, depth and aliases bounded ----------------------------------------------------

@pytest.mark.parametrize("value,words", [
    ("[" * 500 + "]" * 500, ["'KA'", "nests deeper than"]),
    (ALIAS_BOMB, ["'KA'", "expands to more than"]),
    ("1" * 5000, ["'KA'", "5000 characters", "limit"]),
])
def test_hostile_set_values_are_one_line(capsys, value, words):
    assert_one_line(*run_cli(capsys, "routh", "--set", f"KA={value}")[::2], 2, *words)


@pytest.mark.parametrize("text,words", [
    ("KA: " + "[" * 5000 + "]" * 5000 + "\n", ["'KA'", "nests deeper"]),
    ("Kd: " + ALIAS_BOMB + "\n", ["'Kd'", "expands"]),
    ("/**:\n  ros__parameters:\n    M: " + "[" * 20 + "]" * 20 + "\n",
     ["'/**.ros__parameters.M'", "nests deeper"]),
    ("".join(f"k{i}: {i}\n" for i in range(safe_yaml.MAX_FILE_BYTES // 8)), ["over 1 MiB"]),
])
def test_hostile_parameter_files_are_one_line(tmp_path, text, words):
    path = tmp_path / "params.yaml"
    path.write_text(text)
    with pytest.raises(ParamError) as caught:
        load_file(path)
    message = str(caught.value)
    assert "\n" not in message and len(message) < 300
    for word in words:
        assert word in message, (word, message)


def test_the_bounds_leave_every_shipped_file_and_ros_style_numbers_alone():
    assert load_scenario("paper")["KA"] == 125.0
    assert parse_assignments(["KA=1e3", "d1=4E-2"]) == {"KA": 1000.0, "d1": 0.04}


# --- types and rules ---------------------------------------------------------------------------

@pytest.mark.parametrize("value", ["130", 1e308, 2**62, float("inf"), True, b"1"])
def test_a_number_parameter_refuses_text_and_values_no_model_takes(value):
    with pytest.raises(ParamError, match="'KA' must be a number > 0 and <= 1e\\+06"):
        SCHEMA["KA"].check(value)


def test_every_numeric_parameter_has_an_upper_bound():
    for param in SCHEMA.values():
        if param.kind in (int, float):
            assert param.le is not None, param.name


# --- analysis that knows its accuracy --------------------------------------------------------

def test_roots_at_long_delays_count_every_unstable_root(capsys):
    code, out, _ = run_cli(capsys, "roots", "--d1", "5", "--d2", "5", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["resolved"] is True
    # three methods: the collocation (doc), the argument principle, the chart's crossings
    assert doc["unstable_roots"] == 18
    assert unstable_count_argument(defaults(), 5.0, 5.0).count == 18
    assert unstable_at(defaults(), 5.0, 5.0) == 18


def test_the_argument_principle_agrees_with_the_direct_method_across_the_plane():
    p = defaults()
    for d1 in np.linspace(0.0, 0.8, 7):
        for d2 in np.linspace(0.0, 0.45, 7):
            counted = unstable_count_argument(p, d1, d2)
            assert counted.certain, (d1, d2)
            assert counted.count == unstable_at(p, d1, d2), (d1, d2)


def test_a_chart_too_coarse_to_show_the_curves_is_refused(capsys):
    """One rule, one wording: the range says 20 (before: 'between 1 and 2000' for 0 and
    'at least 20' for 1)."""
    for n in ("0", "1"):
        assert_one_line(*run_cli(capsys, "chart", "--n1", n, "--n2", "40")[::2], 2, "--n1",
                        "between 20 and 2000", "cannot show the crossing curves")


@pytest.mark.parametrize("args,words", [
    (["sampled", "--max-rate", "0"], ["--max-rate", ">= 10 and <= 2e+06"]),
    (["sampled", "--max-rate", "5", "--min-rate"], ["--max-rate", ">= 10 and <= 2e+06"]),
    (["sweep", "--param", "mode"], ["--param mode is not a number", "lockstep, realtime"]),
    (["simulate", "--method", "rk4-1ms", "--step", "0.0001"], ["--step", "rk4-1ms"]),
    (["sampled", "--set", "KA=0x10"], ["'KA'", "'0x10'"]),
    (["sampled", "--set", "KA=010"], ["'KA'", "'010'"]),
])
def test_what_would_be_ignored_or_misread_is_refused_in_one_line(capsys, args, words):
    assert_one_line(*run_cli(capsys, *args)[::2], 2, *words)


def test_a_sweep_shows_its_last_value_and_says_what_it_left_out(capsys):
    code, out, _ = run_cli(capsys, "sweep", "--num", "200", "--to", "100")
    lines = out.strip().splitlines()
    assert code == 0 and lines[-2].split()[0] == "100"
    assert lines[-1].startswith("(17 of the 200 values shown")


def test_chart_points_are_counted_at_the_point_not_the_nearest_cell(capsys):
    code, out, _ = run_cli(capsys, "chart", "--n1", "20", "--n2", "20", "--json")
    points = json.loads(out)["points"]
    assert code == 0 and len(points) == 9
    for name, point in points.items():
        assert point["unstable_roots"] == unstable_count_argument(
            defaults(), point["d1"], point["d2"]).count, name
    assert [points[k]["unstable_roots"] for k in ("p2", "p4", "p5", "p6", "p8")] == [2] * 5


SAME_TICK_AS_WRITTEN = {"pipeline": 0, "zoh_lead": 0.0}


@pytest.fixture(scope="module")
def lowest_rate_same_tick():
    """(parameters, their lowest stable rate) of the same-tick loop with eq. 8 as written."""
    p = {**defaults(), **SAME_TICK_AS_WRITTEN}
    return p, sampled.min_stable_rate(p, 0.04, 0.04)


def test_the_lowest_stable_rate_is_the_boundary_to_its_resolution(lowest_rate_same_tick):
    p, rate = lowest_rate_same_tick
    below = rate * (1 - 2 * sampled.MIN_RATE_RESOLUTION)
    assert sampled.growth_rate(p, rate, 0.04, 0.04) < 0 < sampled.growth_rate(p, below, 0.04,
                                                                              0.04)
    # an independent scan: every rate on a 0.5 Hz grid over the next 20 Hz is stable
    assert all(sampled.sampled_stability(p, r, 0.04, 0.04).stable
               for r in np.arange(rate, rate + 20.0, 0.5))


def test_every_place_that_quotes_the_lowest_rate_prints_the_same_number(
        capsys, lowest_rate_same_tick):
    readme = (ROOT / "README.md").read_text()
    row = next(line for line in readme.splitlines() if line.startswith("| lowest stable rate"))
    paper = sampled.min_stable_rate(defaults(), 0.04, 0.04)
    for column, rate in ((3, lowest_rate_same_tick[1]), (6, paper)):
        assert row.split("|")[column].strip().strip("*") == f"{rate:.1f} Hz", row
    code, out, _ = run_cli(capsys, "sampled", "--min-rate", "--json")
    doc = json.loads(out)
    assert doc["min_stable_rate_note"] == sampled.describe_min_rate(
        doc["min_stable_rate_hz"], 20000.0)


def test_simulate_refuses_a_step_beyond_rk4s_stability(capsys):
    limit = rk4_step_limit(defaults())
    assert_one_line(*run_cli(capsys, "simulate", "--step", "10")[::2], 2, "stability limit")
    kept = simulate(defaults(), 10.0, 0.95 * limit)  # inside the bound: the true answer
    assert abs(np.mean(kept.force_sensor[kept.t >= 9.0]) - 1.908432) < 1e-4
    beyond = simulate(defaults(), 10.0, 3.0 * limit)  # well beyond it: noise, as refused
    assert not np.all(np.abs(beyond.y_e) < 1.0)


# --- bounded work ---------------------------------------------------------------------------

@pytest.mark.parametrize("args,words", [
    (["sampled", "--rate", "1e9"], ["--rate", "<= 20000"]),
    (["simulate", "--duration", "86400"], ["8.64e+08 steps", "limit"]),
    (["simulate", "--step", "1e-9"], ["steps", "limit"]),
    (["chart", "--d1-max", "1e6"], ["--d1-max", "<= 5"]),
    (["critical-delay", "--set", "KA=1e300"], ["'KA'", "<= 1e+06"]),
    (["critical-delay", "--set", "K=1e5", "--set", "Gp=1e3", "--set", "Gv=100"],
     ["crossings", "K=100000.0"]),
])
def test_work_beyond_the_budget_is_refused_up_front(capsys, args, words):
    assert_one_line(*run_cli(capsys, *args)[::2], 2, *words)


def test_a_numerical_failure_is_one_line_naming_the_inputs(capsys, monkeypatch):
    def failing(p, args):
        raise np.linalg.LinAlgError("Array must not contain infs or NaNs")
    monkeypatch.setattr(cli, "cmd_routh", failing)
    assert_one_line(*run_cli(capsys, "routh", "--set", "KA=150")[::2], 1,
                    "numerical failure", "LinAlgError", "KA=150.0")


# --- outputs checked before any work ----------------------------------------------------------

@pytest.mark.parametrize("command,args,words", [
    ("simulate", ["--csv", "/nonexistent/x.csv"], ["--csv", "does not exist"]),
    ("simulate", ["--plot", "x.notanimage"], [".notanimage is not a plot format"]),
    ("chart", ["--plot", "x.bad"], ["--plot"]),
    ("figures", ["--out", "{file}"], ["exists and is not a folder"]),
    ("figures", ["--out", "{file}/sub"], ["does not exist"]),
    ("bag", ["B", "--report", "/nonexistent/r.md"], ["--report"]),
    ("sweep", ["--plot", "/nonexistent/x.png"], ["--plot"]),
])
def test_an_output_that_cannot_be_written_is_refused_before_any_work(
        capsys, monkeypatch, tmp_path, command, args, words):
    def no_work(p, a):
        raise AssertionError("the work ran before the output was checked")
    monkeypatch.setattr(cli, f"cmd_{command}", no_work)
    (tmp_path / "file").write_text("x")
    args = [a.replace("{file}", str(tmp_path / "file")) for a in args]
    assert_one_line(*run_cli(capsys, command, *args)[::2], 2, *words)
    assert not Path("/nonexistent").exists()  # never a folder nobody asked for


# --- signals and pipes ------------------------------------------------------------------------

def test_a_closed_stdout_pipe_ends_quietly():
    result = subprocess.run(["bash", "-c", f"{sys.executable} -m fad_analysis.cli routh "
                             "--json | true; echo ${PIPESTATUS[0]}"],
                            capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.stderr == ""
    assert result.stdout.strip() in ("0", "141")  # 0 only if it wrote before `true` left


@pytest.mark.parametrize("command", [
    [sys.executable, "-m", "fad_analysis.cli", "routh", "--params"],
    [sys.executable, str(ROOT / "launch_fad.py"), "--params"]])
def test_ctrl_c_at_any_moment_is_exit_130_and_one_line(tmp_path, command):
    fifo = tmp_path / "params.fifo"
    os.mkfifo(fifo)  # reading it blocks: the signal lands while starting or while reading
    # Ctrl-C as a terminal delivers it: a test run started in the background by a shell
    # without job control ignores SIGINT, and its children inherit that (2 CI runs here
    # on 2026-12-21 hung on the FIFO for the whole timeout)
    child = subprocess.Popen([*command, str(fifo)], stderr=subprocess.PIPE, text=True,
                             cwd=ROOT, env=isolated_env(),
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(1.0)
    child.send_signal(signal.SIGINT)
    try:
        _, stderr = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 130, stderr
    assert "interrupted" in one_clean_line(stderr)


def test_ctrl_c_again_while_the_nodes_stop_is_still_one_line():
    """Asked again and again to stop while it stops its nodes and drains its observer,
    the runner finishes its stop and its summary: before, a second signal raised inside
    rclpy's deserialisation and ended in a TypeError traceback."""
    child = subprocess.Popen([sys.executable, str(ROOT / "launch_fad.py"), "--duration", "600",
                              "--no-analysis"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, cwd=ROOT, env=isolated_env())
    try:
        time.sleep(4.0)
        for _ in range(8):
            child.send_signal(signal.SIGINT)
            time.sleep(0.25)
        out, err = child.communicate(timeout=120)
    finally:
        stop(child)
    assert child.returncode == 130, err
    assert "interrupted" in one_clean_line(err)
    assert "messages:" in out  # the summary


# --- the runner -------------------------------------------------------------------------------

@pytest.mark.parametrize("args,words", [
    (["--bag", ""], ["--bag needs a folder name"]),
    (["--set", "observers=3"], ["'observers' is the runner's to set"]),
    (["--set", "recorders=1"], ["'recorders' is the runner's to set"]),
    (["--set", "track_every=5"], ["'track_every' needs --bag"]),
    (["--series", "/nonexistent/x.npz"], ["--series", "does not exist"]),
    (["--logs", "/nonexistent/a/b"], ["--logs", "does not exist"]),
])
def test_the_runner_refuses_what_it_would_ignore_or_fail_to_save(args, words):
    assert_error(launch(*args, "--no-analysis"), words)
    assert not Path("/nonexistent").exists()


def test_a_failed_save_keeps_the_summary():
    result = launch("--duration", "0.5", "--no-analysis", "--series", "/dev/full",
                    env=isolated_env())
    assert result.returncode == 1, result.stderr
    assert "--series /dev/full not saved" in one_clean_line(result.stderr)
    assert "human force" in result.stdout  # the run's summary is printed all the same


def test_a_sampled_loop_beyond_the_history_budget_is_refused_at_once():
    from fad_analysis.theory.budget import BeyondBudget
    with pytest.raises(BeyondBudget, match="limit is 2,000,000"):
        sampled.unstable_count_winding(defaults(), 2e6, 5.0, 5.0)


def test_a_runner_whose_reader_closes_the_pipe_ends_without_a_traceback():
    result = subprocess.run(["bash", "-c", f"{sys.executable} {ROOT / 'launch_fad.py'} "
                             "--duration 0.3 --no-analysis | true; echo ${PIPESTATUS[0]}"],
                            capture_output=True, text=True, cwd=ROOT, timeout=120,
                            env=isolated_env())
    assert "Traceback" not in result.stderr and "BrokenPipe" not in result.stderr, result.stderr
    assert result.stdout.strip() == "0"  # the run's own exit code


def test_a_save_the_disk_refuses_is_one_line(capsys):
    assert_one_line(*run_cli(capsys, "simulate", "--duration", "0.1", "--csv",
                             "/dev/full")[::2], 1, "could not write", "/dev/full")
