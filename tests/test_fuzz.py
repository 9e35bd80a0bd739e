"""Fuzzing what users hand fad: `--set` values, parameter files (any shape, depth and
aliasing), runtime parameter changes, analysis inputs at the edges of the table, output
paths and bag files. Whatever comes in, the answer is a result or one clear error
(ParamError, BagError, OutputError, a refused SetParametersResult, one line and exit 2),
never another exception, never a hang."""

import json
import math
import os
import signal
import subprocess
import sys
from contextlib import contextmanager

import numpy as np
import pytest
import rclpy
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

from fad_analysis.bag.report import BagError, analyse
from fad_analysis.bag.recorder import BagRecorder, qos_profile
from fad_msgs_py.conversions import force_msg, human_state_msg, plant_state_msg, stamp_of_tick
from fad_msgs_py.params import SCHEMA, ParamError, defaults, load_file, parse_assignments
from fad_ros.ros_params import declare_all, watch
from fad_msgs_py.topics import FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, PLANT_STATE, TOPICS
from fad_msgs_py.topics import ros_type_name
from graph_support import ROOT

NAMES = sorted(SCHEMA)
# values of every shape a YAML scalar, a typo or a hostile file can produce
SCALARS = st.one_of(st.none(), st.booleans(), st.integers(), st.integers(-10**30, 10**30),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
                    st.sampled_from(["nan", ".inf", "-.inf", "1e999", "0x10", "~", "[1, 2]",
                                     "{a: 1}", "'", "!!python/object:os.system", "  ", "="]))
VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=3)
                      | st.dictionaries(st.text(max_size=5), inner, max_size=3), max_leaves=6)


@contextmanager
def time_limit(seconds: int):
    """Fail instead of hanging: SIGALRM in the main thread."""
    def expired(signum, frame):
        raise TimeoutError(f"no answer within {seconds} s")
    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def values_or_one_line_error(read) -> None:
    """`read()` returns parameters the schema accepts, or raises a one-line ParamError."""
    try:
        values = read()
    except ParamError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert_accepted_values_are_valid(values)


def assert_accepted_values_are_valid(values: dict) -> None:
    for name, value in values.items():
        assert SCHEMA[name].check(value) == value  # idempotent: what passed is in the schema
        if isinstance(value, float):
            assert math.isfinite(value), (name, value)


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.sampled_from(NAMES), st.text(max_size=12)), st.text(max_size=24))
def test_set_values_give_a_result_or_a_param_error(name, text):
    values_or_one_line_error(lambda: parse_assignments([f"{name}={text}"]))


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.one_of(
    st.dictionaries(st.sampled_from(NAMES), VALUES, max_size=6),
    st.dictionaries(st.text(max_size=8), VALUES, max_size=3),
    st.builds(lambda d: {"/**": {"ros__parameters": d}},
              st.dictionaries(st.sampled_from(NAMES), VALUES, max_size=4)),
    VALUES))
def test_parameter_files_give_a_result_or_a_param_error(tmp_path, document):
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(document))
    values_or_one_line_error(lambda: load_file(path))


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=300))
def test_raw_bytes_as_a_parameter_file_give_a_result_or_a_param_error(tmp_path, blob):
    path = tmp_path / "params.yaml"
    path.write_bytes(blob)
    values_or_one_line_error(lambda: load_file(path))


@pytest.mark.parametrize("text", ["KA=nan", "KA=-1", "rate=abc", "nonsense=1", "KA",
                                  "d1=[0.1]", "end_stops=maybe"])
def test_bad_set_on_the_command_line_is_one_line_and_exit_2(text):
    result = subprocess.run([sys.executable, "-m", "fad_analysis.cli", "routh", "--set", text],
                            capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert result.returncode == 2, result
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr


# --- runtime `ros2 param set` --------------------------------------------------------------

@pytest.fixture(scope="module")
def tuned_node():
    """A node with fad's parameter table and runtime check, as every graph node has."""
    rclpy.init(args=[])
    node = rclpy.create_node("fad_fuzz_params")
    state = {"params": declare_all(node), "applied": 0}

    def apply(params):
        state["params"] = params
        state["applied"] += 1
    watch(node, lambda: state["params"], apply)
    yield node, state
    node.destroy_node()
    rclpy.try_shutdown()


PARAMETER_VALUES = st.one_of(st.booleans(), st.integers(-2**63, 2**63 - 1),
                             st.floats(allow_nan=True, allow_infinity=True),
                             st.text(max_size=10), st.lists(st.floats(), max_size=3),
                             st.lists(st.integers(-5, 5), max_size=3),
                             # numbers as text, and numbers no model can take
                             st.builds(str, st.floats(0.1, 1e3)), st.sampled_from(
                                 ["130", "1e3", " 150 ", "0x10", 1e308, 2**62, 1e-300]))


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.sampled_from(NAMES), st.text(max_size=8)), PARAMETER_VALUES)
def test_runtime_parameter_set_is_refused_or_applied(tuned_node, name, value):
    node, state = tuned_node
    before = dict(state["params"])
    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    # what `ros2 param set` reaches: the node's set_parameters service handler
    response = node._parameter_service._set_parameters_callback(request,
                                                                SetParameters.Response())
    (result,) = response.results
    if result.successful:
        # the model gets the schema's coercion of what the node holds (an int K_A as float)
        assert state["params"][name] == SCHEMA[name].check(node.get_parameter(name).value)
        assert_accepted_values_are_valid({name: state["params"][name]})
        assert type(node.get_parameter(name).value) is not str or SCHEMA[name].kind is str
    else:
        assert result.reason and "\n" not in result.reason
        assert state["params"] == before  # refused: the node runs on as it was


# --- bags ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def small_bag(tmp_path_factory):
    """A 2 s bag of the four 1 kHz topics, written by fad's own recorder."""
    path = tmp_path_factory.mktemp("fuzz") / "small"
    topics = {t: (ros_type_name(TOPICS[t]), qos_profile(5000)) for t in
              (PLANT_STATE, FORCE_SENSOR, MOTOR_FORCE, HUMAN_STATE)}
    params = {**defaults(), "duration": 2.0}
    recorder = BagRecorder(path, topics, {"fad_params": json.dumps(params)})
    for k in range(2000):
        stamp, y = stamp_of_tick(k, 1000.0), 0.2 * (1 - np.exp(-k / 300))
        at = k * 1_000_000
        recorder.put(PLANT_STATE, at, serialize_message(plant_state_msg(stamp, y, 0.0, 0.0)))
        recorder.put(FORCE_SENSOR, at, serialize_message(force_msg(stamp, 1.9, "s")))
        recorder.put(MOTOR_FORCE, at, serialize_message(force_msg(stamp, 229.6, "c")))
        recorder.put(HUMAN_STATE, at, serialize_message(
            human_state_msg(stamp, 0.0, 0.0, 0.0, y, 0.0, 1.9)))
    recorder.close()
    return path


def damaged_copy(small_bag, folder, mutate) -> None:
    folder.mkdir()
    mcap = small_bag / "small.mcap"
    (folder / "small.mcap").write_bytes(mutate(mcap.read_bytes()))
    (folder / "metadata.yaml").write_bytes((small_bag / "metadata.yaml").read_bytes())


def report_or_bag_error(folder) -> None:
    with time_limit(30):
        try:
            report = analyse(folder)
        except BagError as exc:
            assert str(exc) and "\n" not in str(exc)
            return
    assert isinstance(report, dict) and "topics" in report


def test_the_undamaged_bag_is_analysed(small_bag):
    report = analyse(small_bag)
    assert report["topics"][PLANT_STATE] == 2000 and not report["problems"]


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_truncated_or_bit_flipped_bags_give_a_report_or_a_bag_error(small_bag, tmp_path_factory,
                                                                    data):
    size = (small_bag / "small.mcap").stat().st_size
    cut = data.draw(st.integers(0, size))
    flips = data.draw(st.lists(st.tuples(st.integers(0, size - 1), st.integers(0, 7)),
                               max_size=8))

    def mutate(blob: bytes) -> bytes:
        damaged = bytearray(blob)
        for offset, bit in flips:
            damaged[offset] ^= 1 << bit
        return bytes(damaged[:cut])
    folder = tmp_path_factory.mktemp("damaged") / "bag"
    damaged_copy(small_bag, folder, mutate)
    report_or_bag_error(folder)


@pytest.mark.parametrize("what", ["empty", "wrong schema", "not mcap", "metadata garbage"])
def test_malformed_bags_give_a_report_or_a_bag_error(small_bag, tmp_path, what):
    folder = tmp_path / "bag"
    if what == "empty":
        damaged_copy(small_bag, folder, lambda blob: b"")
    elif what == "wrong schema":  # every message claims to be another type
        damaged_copy(small_bag, folder, lambda blob: blob.replace(b"sensor_msgs/msg/JointState",
                                                                  b"sensor_msgs/msg/Imu_______"))
    elif what == "not mcap":
        damaged_copy(small_bag, folder, lambda blob: b"\x00" * 4096)
    else:
        damaged_copy(small_bag, folder, lambda blob: blob)
        (folder / "metadata.yaml").write_bytes(b"\xff\xfe: [unclosed")
    report_or_bag_error(folder)


# --- YAML of any depth and aliasing ------------------------------------------------------

def nested(depth: int) -> str:
    return "[" * depth + "1" + "]" * depth


def alias_chain(levels: int, width: int) -> str:
    items = []
    for level in range(levels):
        inner = ", ".join(["1" if level == 0 else f"*a{level - 1}"] * width)
        items.append(f"&a{level} [{inner}]")
    return "[" + ", ".join(items) + "]"


YAML_TEXTS = st.one_of(
    st.integers(0, 3000).map(nested),
    st.tuples(st.integers(1, 9), st.integers(1, 12)).map(lambda t: alias_chain(*t)),
    st.builds(lambda key, depth: f"{key}: {nested(depth)}", st.sampled_from(NAMES),
              st.integers(0, 40)),
    st.text(max_size=60))


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(YAML_TEXTS, st.sampled_from(["set", "file"]))
def test_yaml_of_any_depth_or_aliasing_gives_a_result_or_one_line(tmp_path, text, route):
    with time_limit(10):
        if route == "set":
            values_or_one_line_error(lambda: parse_assignments([f"KA={text}"]))
        else:
            path = tmp_path / "params.yaml"
            path.write_text(text)
            values_or_one_line_error(lambda: load_file(path))


# --- analysis inputs anywhere in the table's box ------------------------------------------

def anywhere(name: str):
    """Values of a physical parameter from its lower bound to its upper, log-spread."""
    p = SCHEMA[name]
    low = max(p.ge if p.ge is not None else (p.gt or 0.0), 1e-3 * p.default or 1e-6)
    return st.floats(math.log10(max(low, 1e-6)), math.log10(p.le)).map(lambda e: 10.0 ** e)


ANALYSIS_INPUTS = st.fixed_dictionaries(
    {}, optional={name: anywhere(name) for name in
                  ("M", "J", "B", "K", "Gp", "Gv", "E", "la", "KA", "Kd", "Kp")})


@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ANALYSIS_INPUTS, st.sampled_from(["routh", "critical-delay", "roots"]),
       st.floats(0.0, 0.5), st.floats(0.0, 0.5))
def test_the_analysis_anywhere_in_the_table_answers_or_says_why(capsys, params, command,
                                                               d1, d2):
    from fad_analysis import cli
    args = [command, "--json"] + [f"--set={k}={v!r}" for k, v in params.items()]
    if command == "roots":
        args += ["--d1", repr(d1), "--d2", repr(d2)]
    with time_limit(60):
        code = cli.main(args)
    out, err = capsys.readouterr()
    if code == 0:
        doc = json.loads(out)
        assert err == "" and isinstance(doc, dict)
        if command == "roots":
            assert isinstance(doc["unstable_roots"], int) and doc["unstable_roots"] >= 0
            assert doc["stable"] is (doc["unstable_roots"] == 0 and doc["spectral_abscissa"] < 0)
    else:
        assert code in (1, 2) and out == ""
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err


# --- output paths ------------------------------------------------------------------------

PATHS = st.one_of(st.text(max_size=30), st.sampled_from(
    ["", ".", "/", "/proc/x.png", "/dev/null", "/nonexistent/a.csv", "x.", "x.PNG", "a/b/c.pdf",
     "/etc/passwd/x.png", "\x00.png"]))


@settings(max_examples=200, deadline=None)
@given(PATHS, st.booleans())
def test_an_output_path_is_accepted_or_refused_in_one_line_and_nothing_is_made(path, plot):
    from fad_analysis.outputs import OutputError, check_file, check_folder
    before = set(os.listdir(ROOT))
    for check in (lambda: check_file(path, "--out", plot=plot),
                  lambda: check_folder(path, "--out")):
        try:
            check()
        except (OutputError, ValueError) as exc:  # ValueError: a NUL byte in the path
            assert str(exc) and "\n" not in str(exc)
    assert set(os.listdir(ROOT)) == before
