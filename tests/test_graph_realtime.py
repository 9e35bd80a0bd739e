"""The graph on the wall clock, and retuning a running node with ros2-param-set semantics.

These tests are about rates and retuning, not faults: a relaxed `stale_timeout` keeps a
scheduling hiccup of this 2-core machine from tripping the safe state (tests/test_faults.py
trips it on purpose).
"""

import json
import os
import signal
import time

import numpy as np
import pytest

from fad_analysis.theory.scheme import run_scheme
from fad_core.trajectory import steady_force
from fad_msgs_py.params import defaults
from fad_ros.realtime import MAX_BEHIND
from fad_msgs_py.scenarios import load_scenario
from bag_support import assert_clean_logs
from graph_support import child_pid, ended, isolated_env, launch_json, probe, start, stop

RELAXED = ("--set", "stale_timeout=0.5")
# K_A = 20 leaves the loop a wide margin, so that retuning K_A to 30 keeps it stable
WIDE_MARGIN = ("--set", "KA=20")


def shared_memory_segments(pid: int) -> set[str]:
    """The Fast DDS shared-memory files the process `pid` has mapped."""
    with open(f"/proc/{pid}/maps") as maps:
        return {line.split()[-1] for line in maps if "/dev/shm/fastrtps_" in line}


@pytest.mark.wall
def test_realtime_stamps_are_contiguous_ticks_in_another_process_and_ctrl_c_stops_all():
    """Rates are bench's business (a loaded machine slows them); what holds under any
    load: every sample a subscriber gets is stamped on the tick grid, in order, and none
    is missing, except where the plant's loop skipped ticks to catch up (more than
    MAX_BEHIND at once, and it counts them). The loop's nodes talk UDP only."""
    env = isolated_env()
    runner = start("--mode", "realtime", "--duration", "600", "--no-analysis", *RELAXED,
                   env=env)
    try:
        nodes = [child_pid(runner, module) for module in
                 ("fad_plant_sim.node", "fad_human_model.node", "fad_control.node")]
        seen = probe("topic_rate.py", "/fad/plant/force_sensor", "1.0", "2.0", env=env)
        # UDP only: no port of a newcomer's (here the probe's) opened in shared memory,
        # where Fast DDS's health check froze a node for 334 ms (docs/faults.md)
        shared = {pid: shared_memory_segments(pid) for pid in nodes}
    finally:
        err = stop(runner)  # Ctrl-C: every node stopped, exit 130
    assert not any(shared.values()), shared
    assert runner.returncode == 130 and "interrupted" in err, err
    assert not [pid for pid in nodes if os.path.exists(f"/proc/{pid}")], err
    assert seen["count"] > 0, (seen, err)
    assert seen["off_grid"] == 0, seen
    gaps = np.array(seen["tick_gaps"])
    assert np.all(gaps >= 1), seen  # in order, never twice
    assert np.all((gaps == 1) | (gaps > MAX_BEHIND)), seen


@pytest.mark.wall
@pytest.mark.parametrize("processes", [(), ("--compose",)], ids=["separate", "composed"])
def test_paced_realtime_is_the_lockstep_scheme_on_the_wall_clock(tmp_path, processes):
    """The plant waits for the answers to each state (here up to 100 ms, its limit, so that
    hardly any is late): then every tick is computed as in lockstep, whatever this
    machine's scheduling, and the plant's series equals the single-process scheme's bit for
    bit, in separate processes and composed in one. K_A = 125 with the pipeline and its
    two-tick lead: the paper lift, which held commands destabilise."""
    path = tmp_path / "paced.npz"
    early_lift = ("--set", "lift_start=0.1")  # the lift under way whatever the tick count
    summary = launch_json("--scenario", "paper", "--mode", "realtime", "--duration", "3",
                          "--no-analysis", "--set", "answer_wait=0.1", *RELAXED, *early_lift,
                          "--series", str(path), "--logs", str(tmp_path / "logs"), *processes)
    # no callback after shutdown (issue 13)
    assert_clean_logs(tmp_path / "logs", nodes=1 if processes else 3)
    # what the graph needed of the machine over its first second: every process read twice
    capacity = summary["capacity"]
    nodes = {"composed"} if processes else {"fad_plant", "fad_human", "fad_controller"}
    assert set(capacity["used_cores"]) == nodes | {"fad_observer"}, capacity
    assert capacity["seconds"] >= 1.0 and capacity["others"] >= 0
    assert capacity["used"] == pytest.approx(sum(capacity["used_cores"].values()), abs=0.01)
    series = np.load(path)
    # the run is cut at its duration between the plant's two publications of a tick
    n = min(summary["messages"][t] for t in ("/fad/plant/force_sensor", "/fad/plant/joint_states"))
    # A held answer changes every state after it: the states up to the first one stepped
    # on a held answer must be the scheme's (a stall of more than answer_wait, seen under
    # a CPU hog; asked to stop, the plant publishes no tick its stopping peers left
    # unanswered)
    pacing = summary["health"]["fad_plant"]
    n = min(n, int(pacing.get("first_late_tick", n)) + 1)
    assert n > 500, (summary, pacing)  # 0.4 s of the lift at least, even on a starved machine
    scheme = run_scheme({**defaults(), **load_scenario("paper"), "lift_start": 0.1},
                        duration=n * 1e-3)
    assert np.array_equal(series["fad_plant_force_sensor"][:n], scheme.force_sensor[:n])
    assert np.array_equal(series["fad_plant_joint_states"][:n, 0], scheme.y_e[:n])
    assert np.array_equal(series["fad_plant_joint_states"][:n, 1], scheme.v_e[:n])


@pytest.mark.wall
def test_bad_runtime_parameter_is_refused_and_the_node_keeps_running(tmp_path):
    env = isolated_env()
    # a long run, ended by the test: a probe is a process of its own whose start-up and
    # discovery took up to 20 s on a busy machine. The run lasts 45-65 s here, long enough
    # for a node to be kept off the CPU past a 0.5 s stale_timeout (CI, 2026-12-22: the
    # runner ended by itself with exit 1, a node's fault, before the test stopped it, what
    # it printed not shown then); retuning is what is tested here, not the safe state
    path = tmp_path / "retuned.npz"
    runner = start("--mode", "realtime", "--duration", "600", "--no-analysis",
                   "--set", "stale_timeout=5", *WIDE_MARGIN, "--json", "--series", str(path),
                   env=env)
    try:
        refused, accepted = probe("set_param.py", "fad_controller", "KA=-5", "KA=30", env=env)
        set_at = time.time_ns()  # realtime stamps are wall-clock time
        assert not refused["successful"]
        assert "KA" in refused["reason"] and "> 0" in refused["reason"]
        assert refused["value"] == 20.0
        # 30 an integer, as `ros2 param set` sends it: accepted, and K_A stays a double
        assert accepted["successful"] and accepted["value"] == 30.0
        assert accepted["type"] == "DOUBLE", accepted
        # commands after the sets, seen by a reader of our own: the sets can be taken
        # before the graph has stepped at all (CI, 2026-12-22: a run stopped 1 s after
        # them had not one motor command in its series)
        probe("topic_rate.py", "/fad/controller/motor_force", "0.5", "0.5", env=env)
    finally:
        err = stop(runner)
    assert runner.returncode == 130 and "interrupted" in err, err  # stopped by us, no fault
    # still commanding the motor after both sets, every command on the tick grid
    commands = np.load(path)["fad_controller_motor_force_stamp_ns"]
    assert commands[-1] > set_at + 0.5e9, (commands[-1] - set_at) * 1e-9
    assert np.all((commands - commands[0]) % 1_000_000 == 0)
    # the summary expects what the parameters in force at the end give, not the start's
    summary = json.loads(runner.final_stdout.strip().splitlines()[-1])
    assert summary["parameter_changes"] == {"KA": 30.0}
    assert summary["scenario_params"]["KA"] == 20.0
    expected = steady_force({**defaults(), "KA": 30.0}, summary["final_y_e"])
    assert summary["expected_steady_force"] == pytest.approx(expected, rel=1e-12)


def test_runner_names_the_node_that_died(tmp_path):
    """A SIGKILLed node is named; the survivors are told a peer died (its readers never
    acknowledge: waiting for them held the run's end 10 s), and still deliver to the
    living: the recorder's bag holds every carriage state the runner counted, or says
    which it lacks."""
    env = isolated_env()
    # the runner sees the exit at once; the default lockstep_timeout leaves a slow start-up
    # on a busy machine the time it needs
    runner = start("--duration", "60", "--json", "--bag", str(tmp_path / "bag"),
                   "--logs", str(tmp_path / "logs"), env=env)
    try:
        victim = child_pid(runner, "fad_human_model.node")
        time.sleep(3.0)
        os.kill(victim, signal.SIGKILL)
        err = ended(runner, 30)
    finally:
        stop(runner)
    assert runner.returncode == 1
    assert "fad_human was killed by SIGKILL" in err, err
    plant_log = (tmp_path / "logs" / "plant.log").read_text()
    assert "a peer died: delivered for" in plant_log, plant_log[-2000:]
    from fad_analysis.bag.report import read_bag, recording_problems
    summary = json.loads(runner.final_stdout.strip().splitlines()[-1])
    counted = summary["messages"].get("/fad/plant/joint_states", 0)
    bag = read_bag(str(tmp_path / "bag"))
    # a recorder far behind (a loaded machine) may miss the last samples: then it says so
    if bag.counts.get("/fad/plant/joint_states", 0) != counted:
        problems = recording_problems(str(tmp_path / "bag"), ended_early=True, data=bag)
        assert any("/fad/plant/joint_states" in problem for problem in problems), problems


@pytest.mark.wall
def test_a_realtime_bag_run_is_summarised_from_its_bag(tmp_path):
    """With --bag and no --series a realtime run's observer reads only the carriage state
    (every reader costs the writers a delivery per tick) and its summary is the bag's:
    the counts and the last carriage position an independent MCAP reader finds there."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    bag = tmp_path / "rt"
    summary = launch_json("--mode", "realtime", "--duration", "2", "--no-analysis", "--bag",
                          str(bag), *RELAXED, *WIDE_MARGIN)
    counts, last, first = {}, None, {}
    with open(next(bag.glob("*.mcap")), "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/fad/plant/joint_states":
                last = message.data
            if channel.topic.endswith("/joint_states") and channel.topic not in first:
                stamp = deserialize_message(message.data, JointState).header.stamp
                first[channel.topic] = stamp.sec + 1e-9 * stamp.nanosec
    # the human's first state (its hand before the run) is stamped on the wall clock too,
    # before the plant's first tick (once stamped 0: a bag of 1970 and 2026)
    start = first["/fad/plant/joint_states"]
    assert start - 30.0 < first["/fad/human/joint_states"] < start, first
    assert summary["messages"] == {topic: counts[topic] for topic in summary["messages"]}
    assert summary["messages"]["/fad/plant/joint_states"] > 1000, summary["messages"]
    assert summary["final_y_e"] == deserialize_message(last, JointState).position[0]
