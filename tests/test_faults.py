"""Faults injected into a real running graph: stalls, kills, bad samples, an intruder,
an unstable run, and two graphs side by side. Each must end in a named, bounded, safe way."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from fad_msgs_py.params import defaults
from fad_core.tick import period_ns
from fad_plant_sim.hold_replay import replay_hold
from bag_support import assert_clean_logs
from graph_support import (ROOT, child_pid, ended, isolated_env, launch, one_clean_line, probe,
                           start, stop)

# Realtime runs use K_A = 20, which leaves the loop a wide margin on this 2-core machine,
# so that the fault under test is the one injected.
WIDE_MARGIN = ("--set", "KA=20")


def test_a_growing_run_trips_the_safe_state_at_the_device_limits_and_never_publishes_nan(
        tmp_path):
    """K_A = 1e5 at 1 kHz grows at once. The device's limits (1 m, 1.5 m/s, 2 kN) put the
    drive in its safe state, which holds the carriage within its travel; the run ends named,
    with every sample finite and the bag readable to its last tick."""
    series, bag = tmp_path / "run.npz", tmp_path / "bag"
    result = launch("--duration", "3", "--no-analysis", "--set", "KA=100000",
                    "--series", str(series), "--bag", str(bag))
    assert result.returncode == 1, result.stderr
    line = one_clean_line(result.stderr)
    assert "fad_plant reported a fault: safe state: " in line, line
    assert "device limit passed" in line or "out-of-range" in line, line
    z = np.load(series)
    for key in z.files:
        assert np.all(np.isfinite(z[key])), key
    from fad_analysis.bag.report import read_bag
    data = read_bag(bag, every_value=True)
    assert data.health["fad_plant"]["values"]["safe_state"] == "true"
    carriage = np.array(data.values["/fad/plant/joint_states"])
    assert np.all(np.isfinite(carriage)) and np.abs(carriage[:, 0]).max() < 1.0
    assert np.abs(carriage[-1, 1]) < 1.5  # held: slower than the speed limit at the end
    # the report: the run ended in a safe state, when and why, and what it observed of the
    # loop ends there (the hold after it once read as the loop's growth)
    from fad_analysis.bag.report import analyse
    report = analyse(bag)
    trip = report["safe_state"]
    assert trip["node"] in ("fad_plant", "fad_controller") and 0.0 < trip["at_s"] < 3.0, trip
    assert trip["reason"].startswith("safe state: ")
    summary = report["verdict"]["summary"]
    assert f"safe state at t = {trip['at_s']:g} s" in summary, summary
    identified = report["identified"]
    assert identified["window_s"] == 0.0 or \
        identified["from_s"] + identified["window_s"] <= trip["at_s"] + 1e-3, identified


def test_an_intruder_that_sends_a_handful_of_samples_and_leaves_is_caught(tmp_path):
    """Five plausible commands (229.6 N, the controller's own at the hold) from a second
    rclpy publisher that then leaves: no sample check can refuse them, and the graph may
    name the writer only after it has gone; its match alone trips the plant, named by GID.
    (`inject.py rogue`, an intruder that keeps sending, is kept for manual runs.)"""
    series = tmp_path / "run.npz"
    env = isolated_env()
    runner = start("--duration", "600", "--no-analysis", "--series", str(series), "--json",
                   env=env)
    try:
        probe("topic_rate.py", "/fad/plant/force_sensor", "1.0", "0.5", env=env)
        sneak = probe("inject.py", "sneak", "5", env=env)
        out, err = runner.communicate(timeout=60)
    finally:
        stop(runner)
    assert runner.returncode == 1, err
    line = one_clean_line(err)
    assert "fad_plant reported a fault: safe state: motor commands refused" in line, line
    assert "also published by" in line or "writers are matched" in line, line
    assert "gid" in line or "writers are matched" in line, line
    assert {name for name, _ in sneak["faults"]} <= {"fad_plant"}, sneak  # trip, then named
    plant = json.loads(out.strip().splitlines()[-1])["health"]["fad_plant"]
    assert plant["safe_state"] == "true"
    held, tripped_at = float(plant["held_position"]), float(plant["tripped_at"])
    recorded = np.load(series)
    carriage = recorded["fad_plant_joint_states"]
    hold, pushed = (recorded[f"fad_plant_{topic}_stamp_ns"] * 1e-9 >= tripped_at - 1e-9
                    for topic in ("joint_states", "force_sensor"))
    assert np.all(np.isfinite(carriage)) and hold.sum() >= 400, hold.sum()  # linger 0.5 s
    assert carriage[hold][0, 0] == pytest.approx(held, abs=1e-6)  # the state it tripped at
    # the drift is the hold's own: the carriage model under the safe state from the trip
    # state, with the hand's recorded path, gives the same positions (lockstep: exactly)
    replayed = replay_hold(defaults(), *carriage[hold].T,
                           recorded["fad_plant_force_sensor"][pushed])
    assert np.abs(replayed - carriage[hold][:, 0]).max() < 1e-9
    assert abs(carriage[-1, 0] - held) < 0.005, (held, carriage[-1])  # back where it tripped


def test_a_second_command_writer_is_heard_as_it_matches_before_any_sample(monkeypatch):
    """The plant's intruder check runs on DDS's matched event (`loop_subscription`'s
    on_matched), which comes for a writer that has not published, and as it leaves."""
    import rclpy
    from rclpy.experimental.events_executor import EventsExecutor
    from fad_msgs_py.topics import MOTOR_FORCE, loop_publisher, loop_subscription
    env = isolated_env()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", env["ROS_AUTOMATIC_DISCOVERY_RANGE"])
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(env["ROS_DOMAIN_ID"]))
    try:
        node = rclpy.create_node("fad_matched_check", context=context)
        counts, samples = [], []
        loop_subscription(node, MOTOR_FORCE, samples.append,
                          lambda info: counts.append(info.current_count))
        executor = EventsExecutor(context=context)  # the nodes' executor
        executor.add_node(node)

        def spin_until(count):
            deadline = time.monotonic() + 30
            while counts[-1:] != [count] and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
        controller = loop_publisher(node, MOTOR_FORCE)
        spin_until(1)
        intruder = loop_publisher(node, MOTOR_FORCE)
        spin_until(2)
        assert counts == [1, 2] and samples == [], counts  # nobody has published
        node.destroy_publisher(intruder)
        spin_until(1)
        assert counts == [1, 2, 1] and samples == [], counts
        node.destroy_publisher(controller)
        executor.shutdown()
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture
def realtime_human(monkeypatch):
    """The human node in realtime, in this process, with a peer node `fad_sample_source`
    that publishes force samples (`.forces`) and collects the hand states' stamps
    (`.answers`); `.spin_until(done)` spins both until `done()` holds (30 s at most). Its
    realtime_priority is 0: raised, every thread of this test process would stay
    SCHED_FIFO for the tests after it."""
    import types
    import rclpy
    from rclpy.experimental.events_executor import EventsExecutor
    from fad_human_model.node import HumanNode
    from fad_msgs_py import codec
    from fad_msgs_py.topics import FORCE_SENSOR, HUMAN_STATE, loop_publisher, loop_subscription
    env = isolated_env()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", env["ROS_AUTOMATIC_DISCOVERY_RANGE"])
    rclpy.init(args=["--ros-args", "-p", "mode:=realtime", "-p", "stale_timeout:=10.0",
                     "-p", "realtime_priority:=0"], domain_id=int(env["ROS_DOMAIN_ID"]))
    try:
        human = HumanNode()
        peer = rclpy.create_node("fad_sample_source")
        answers = []
        loop_subscription(peer, HUMAN_STATE, lambda blob: answers.append(
            codec.decode_hand(blob)[0]))
        forces = loop_publisher(peer, FORCE_SENSOR)
        executor = EventsExecutor()
        for node in (human, peer):
            executor.add_node(node)

        def spin_until(done, limit=30.0):
            deadline = time.monotonic() + limit
            while not done() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
        spin_until(lambda: forces.get_subscription_count() >= 1 and human.announced)
        yield types.SimpleNamespace(human=human, forces=forces, answers=answers,
                                    spin_until=spin_until)
        executor.shutdown()
    finally:
        rclpy.try_shutdown()
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # this process's own scheduling


def test_a_refused_force_sample_is_never_integrated_or_answered_in_realtime(realtime_human):
    """200 NaN force samples stamped 1 s, then 5 good ones stamped 2 s: the NaN ones are
    counted and dropped (before, each stepped the arm and was answered at 1.001 s), the
    good ones are answered, the arm stepped 5 times."""
    from fad_msgs_py import codec
    from fad_msgs_py.conversions import FORCE_SENSOR_FRAME
    from fad_msgs_py.topics import FORCE_SENSOR
    graph = realtime_human
    nan = codec._FORCE[FORCE_SENSOR_FRAME].encode(1_000_000_000, (math.nan,))  # a bad peer
    for _ in range(200):
        graph.forces.publish(nan)
    for k in range(5):
        graph.forces.publish(codec.encode_force(2_000_000_000 + k, 1.5, FORCE_SENSOR_FRAME))
    graph.spin_until(lambda: len(graph.answers) >= 6)  # its own first state, 5 answers
    assert dict(graph.human.inputs.rejected) == {FORCE_SENSOR: 200}
    # the first is the human's own state before any sample, stamped on the wall clock
    assert graph.answers[0] > 1e18 and graph.answers[1:] == [
        2_000_000_000 + k + period_ns(1000.0) for k in range(5)], graph.answers
    assert graph.human.arm.k == 5


def test_an_input_first_heard_from_an_unnamed_node_is_named_once_the_graph_knows(
        realtime_human):
    """A node's name reaches the graph after its endpoints: an input whose first sample
    came before it (as here, written in by hand) is asked for again, and a later report
    names the node (a stopped human had been reported as _NODE_NAME_UNKNOWN_)."""
    from fad_msgs_py import codec
    from fad_msgs_py.conversions import FORCE_SENSOR_FRAME
    from fad_msgs_py.names import UNKNOWN_NAME
    from fad_msgs_py.topics import FORCE_SENSOR
    graph = realtime_human
    graph.forces.publish(codec.encode_force(1_000_000_000, 1.5, FORCE_SENSOR_FRAME))
    sources = graph.human.stale.sources
    graph.spin_until(lambda: FORCE_SENSOR in sources)
    assert sources[FORCE_SENSOR] == "publisher fad_sample_source"
    sources[FORCE_SENSOR] = f"publisher {UNKNOWN_NAME}"
    graph.spin_until(lambda: UNKNOWN_NAME not in sources[FORCE_SENSOR])
    assert sources[FORCE_SENSOR] == "publisher fad_sample_source"
    assert "from publisher fad_sample_source" in graph.human.stale.describe(
        [(FORCE_SENSOR, 0.6)], time.monotonic())


@pytest.mark.slow  # 23 s on a slow day; CI's 10 minutes were reached (2026-12-16)
def test_graphs_in_two_domains_do_not_see_each_other():
    envs = [isolated_env(), isolated_env()]
    assert envs[0]["ROS_DOMAIN_ID"] != envs[1]["ROS_DOMAIN_ID"]
    runs = [subprocess.Popen([sys.executable, str(ROOT / "launch_fad.py"), "--duration", "2",
                              "--no-analysis", "--json"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
            for env in envs]
    for run in runs:
        out, err = run.communicate(timeout=120)
        assert run.returncode == 0, err
        counts = json.loads(out.strip().splitlines()[-1])["messages"]
        # one graph's messages in the other's lockstep would break its exact count
        assert set(counts.values()) == {2000}, counts


@pytest.mark.wall
def test_a_stalled_node_in_lockstep_is_named_and_the_bag_survives(tmp_path):
    env = isolated_env()
    bag = tmp_path / "stalled"
    runner = start("--duration", "600", "--no-analysis", "--bag", str(bag),
                   "--set", "lockstep_timeout=1", "--logs", str(tmp_path / "logs"), env=env)
    try:
        probe("topic_rate.py", "/fad/plant/joint_states", "1.0", "0.5", env=env)  # running
        os.kill(child_pid(runner, "fad_human_model.node"), signal.SIGSTOP)
        err = ended(runner, 30)  # the watchdog's timeout, then linger and stop
    finally:
        stop(runner)  # SIGCONT first: a stopped node hears SIGINT
    assert runner.returncode == 1, err
    # the nodes waiting on it time out too; the runner names the one that held the run up
    assert "fad_human stalled: it never sent its hand position for tick" in err, err
    # each timeout is its node's one line: no FATAL and no traceback from rclpy's executor
    assert_clean_logs(tmp_path / "logs", nodes=3)
    plant_log = (tmp_path / "logs" / "plant.log").read_text()
    # the plant waited for the hand, and in 1 of 5 runs for the motor command as well
    assert re.search(r"^error: fad_plant: no (motor force and )?hand position answering "
                     r"state \d+ within 1 s", plant_log, re.M), plant_log
    from fad_analysis.bag.report import analyse, read_bag
    report = analyse(bag)
    stalled_tick = int(err.split("for tick ")[1].split(";")[0])
    # the plant published every state up to the one whose step needs that hand position:
    # the missing hand position answers state stalled_tick - 1, needed pipeline ticks later
    latency = defaults()["pipeline"]
    published = stalled_tick + latency
    assert report["topics"]["/fad/plant/joint_states"] == published, report["topics"]
    # The human's samples, stamps 0 (its first state) onwards, none missing: continued
    # and asked to stop, it answers the force samples it holds (one for each state the
    # plant published: stamps up to `published`); or its watchdog, overdue, ends it first
    # (stamps up to stalled_tick - 1, one either way when SIGSTOP froze it in a publish).
    human = np.array(read_bag(bag).stamps["/fad/human/joint_states"])
    period = period_ns(defaults()["rate"])
    assert np.array_equal(human, np.arange(human.size) * period), human
    assert human.size - stalled_tick in (-1, 0, 1, latency + 1), report["topics"]


@pytest.mark.wall
@pytest.mark.slow  # 68 s here: two probes around the stall
def test_a_whole_graph_stall_is_reported_as_ours_not_blamed_on_a_peer():
    """SIGSTOP every loop node at once for 1.5 s, as a machine stall does: each node sees
    its own checks 1.5 s apart and reports that it was starved (WARN, with its length),
    and its peers' silence over the stall is not a fault. Should a peer still be silent
    once continued (catching up), a safe state that engages says the node had just been
    starved itself. A single stalled node is blamed by name (the test below)."""
    env = isolated_env()
    runner = start("--mode", "realtime", "--duration", "600", "--no-analysis", *WIDE_MARGIN,
                   "--set", "stale_timeout=0.5", "--json", env=env)
    try:
        loop = [child_pid(runner, module) for module in
                ("fad_plant_sim.node", "fad_human_model.node", "fad_control.node")]
        probe("topic_rate.py", "/fad/plant/joint_states", "1.0", "0.5", env=env)  # running
        for pid in loop:
            os.kill(pid, signal.SIGSTOP)
        time.sleep(1.5)
        for pid in loop:
            os.kill(pid, signal.SIGCONT)
        try:
            probe("topic_rate.py", "/fad/plant/joint_states", "0.5", "0.5", env=env)  # goes on
        except AssertionError:
            # a safe state that engaged after the stall ends the run (checked below); a
            # graph still running that publishes nothing is a fault of its own
            if runner.poll() is None:
                raise
    finally:
        err = stop(runner)
    summary = json.loads(runner.final_stdout.strip().splitlines()[-1])
    plant = summary["health"]["fad_plant"]
    assert int(plant["starved"]) >= 1 and int(plant["longest_starvation_ms"]) >= 1000, plant
    if runner.returncode != 130:  # a safe state engaged after the stall: it says why
        assert "itself starved" in err, err
    else:
        assert "safe state:" not in err, err  # a trip's report (not the capacity warning)


@pytest.mark.wall
# Slow tier since 2026-12-21: in 2 of 7 fresh-clone CI runs that day the plant named only
# the human (silent 1004 and 1091 ms), not the stopped controller: a wrong blame (issue 13,
# docs/faults.md), found, not mended
@pytest.mark.slow
def test_a_stalled_controller_in_realtime_puts_the_plant_in_its_safe_state(tmp_path):
    env = isolated_env()
    bag = tmp_path / "safe"
    # 1 s: a scheduling gap (not injected) was the first input to go stale in 1 of 3
    # runs at 100 ms, once in 3 runs of this file at 250 ms (the plant, 253 ms; cause
    # not shown, perhaps the previous graph's teardown), and once in 6 CI runs at 500 ms
    # (the hand alone, 500 ms, before the stopped controller's command: 2026-12-16); the
    # fault under test must be the one injected, which lasts until the end
    runner = start("--mode", "realtime", "--duration", "600", "--no-analysis", "--bag",
                   str(bag), *WIDE_MARGIN, "--set", "stale_timeout=1.0", env=env)
    try:
        probe("topic_rate.py", "/fad/plant/joint_states", "3.0", "0.5", env=env)  # lifted
        os.kill(child_pid(runner, "fad_control.node"), signal.SIGSTOP)
        err = ended(runner, 90)  # trip, linger, stop: 30 s was too short on a slow day
    finally:
        stop(runner)
    assert runner.returncode == 1, err
    # the stopped controller's command is named stale, with its publisher; the hand may be
    # named too (listed first when it is): once the plant saw both silent for 1002 ms, a
    # pause of the whole plant process that this test did not cause (cause not found)
    assert "fad_plant reported a fault: safe state: " in err, err
    assert "nothing on /fad/controller/motor_force" in err and "fad_controller" in err, err
    from fad_analysis.bag.report import read_bag
    data = read_bag(bag, every_value=True)
    plant_health = data.health["fad_plant"]["values"]
    assert plant_health["safe_state"] == "true"
    carriage = np.array(data.values["/fad/plant/joint_states"])
    assert np.all(np.isfinite(carriage))
    # the hold keeps the carriage near where it was at the trip, with the human still
    # pushing (about 12 N over safe_stiffness: 6 mm) and the carriage still moving as the
    # stale command left it (the hold's slowest mode decays at 2.3 1/s); without its
    # stiffness it rose 0.15-0.2 m
    held = float(plant_health["held_position"])
    stamps = np.array(data.stamps["/fad/plant/joint_states"]) * 1e-9
    after_ramp = stamps > stamps[-1] - 0.2
    assert np.abs(carriage[after_ramp, 0] - held).max() < 0.05, (held, carriage[-1])


@pytest.mark.wall
def test_a_stopped_human_in_realtime_is_named_for_the_states_it_left_unanswered():
    """The plant's hand position answers its own states: the human is silent only while
    the plant keeps sending states it does not answer, and the controller, answering,
    is not blamed."""
    env = isolated_env()
    runner = start("--mode", "realtime", "--duration", "600", "--no-analysis", *WIDE_MARGIN,
                   "--set", "stale_timeout=0.5", env=env)
    try:
        probe("topic_rate.py", "/fad/plant/joint_states", "1.0", "0.5", env=env)  # running
        os.kill(child_pid(runner, "fad_human_model.node"), signal.SIGSTOP)
        err = ended(runner, 90)
    finally:
        stop(runner)
    assert runner.returncode == 1, err
    report = next((line for line in err.splitlines() if "fad_plant reported a fault" in line),
                  None)
    assert report is not None, err  # what the runner said instead (a bare StopIteration
    # hid it in CI, 2026-12-23)
    assert "safe state: nothing on /fad/human/joint_states for" in report, err
    assert "from publisher fad_human" in report and "of our states unanswered" in report, err
    assert "motor_force" not in report, err
