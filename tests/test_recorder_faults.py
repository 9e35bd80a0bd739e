"""The recorder under faults, and the live margins: a killed or stopped recorder, a run
that outlives its recorder, and margins that follow a parameter change."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest

from bag_support import assert_clean_logs, diagnostics_stamps
from fad_analysis.bag.report import BagError, analyse, read_bag
from fad_analysis.ros.node import SILENCE_MARGIN
from fad_core.tick import period_ns
from fad_msgs_py.params import defaults
from fad_msgs_py.topics import (FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, NODE_NAMES,
                                PLANT_STATE, RECORDER_LEASE, RECORDER_SLACK, TICK_TOPICS)
from fad_runner.processes import (PROFILES_VARIABLE, RANGE_VARIABLE, READER_RECEIVE_BUFFER,
                                  WRITER_HEARTBEAT, external_profile, fast_dds_env)
from graph_support import (ROOT, child_pid, ended, isolated_env, json_lines, next_where, probe,
                           probe_result, start, start_probe, stop)


@pytest.mark.slow  # 34 s on a slow day; CI's 10 minutes were reached (2026-12-16)
def test_killed_recorder_leaves_a_recoverable_bag(tmp_path):
    env = isolated_env()
    path = tmp_path / "killed"
    # lockstep, and a run far longer than the test: only the kill ends it
    runner = start("--duration", "600", "--no-analysis", "--bag", str(path), env=env)
    try:
        probe("topic_rate.py", "/fad/plant/force_sensor", "3.0", "2.0", env=env)
        os.kill(child_pid(runner, "fad_analysis.ros.node"), signal.SIGKILL)
        err = ended(runner, 30)
    finally:
        stop(runner)
    # a recording fault, said so; no graph node is blamed for it
    assert runner.returncode == 1 and "recording failed: fad_analysis was killed by SIGKILL" \
        in err, err
    assert "stalled" not in err, err
    report = analyse(path)
    assert report["topics"]["/fad/plant/force_sensor"] > 1000  # the chunks written survive
    assert any("not closed" in p for p in report["problems"])
    assert report["params"]["KA"] == 125.0  # from the side file written at start


@pytest.mark.wall
@pytest.mark.slow  # load-bound (docs/testing.md): a probe outlived the run on a slow day
def test_a_realtime_run_outlives_its_recorder(tmp_path):
    """A device in use is not stopped because its recording failed: the run goes to its
    end, then exits 1 saying the recording failed."""
    env = isolated_env()
    # 20 s: on a day the machine ran 2x slow the probe took 16 s to see the graph, and a
    # 4 s run had ended, its recorder killed in its drain, before the kill
    runner = start("--mode", "realtime", "--duration", "20", "--no-analysis", "--bag",
                   str(tmp_path / "killed"), "--set", "KA=20", "--set", "stale_timeout=0.5",
                   "--json", env=env)
    try:
        probe("topic_rate.py", "/fad/plant/force_sensor", "0.5", "0.5", env=env)
        os.kill(child_pid(runner, "fad_analysis.ros.node"), signal.SIGKILL)
        out, err = runner.communicate(timeout=60)
    finally:
        stop(runner)
    assert runner.returncode == 1, err
    assert "recording failed: fad_analysis was killed by SIGKILL" in err and "goes on" in err
    assert out.strip(), err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["error"].startswith("recording failed")
    # the whole 20 s, not cut short: the plant's own count, in its last (1 Hz) health
    # report, of the ticks it stepped and skipped (its stamps as the runner heard them are
    # no measure: a killed reader starves the writers until Fast DDS drops it, and the
    # runner's reader lost 4856 of 7702 states on 2026-12-21)
    plant = summary["health"]["fad_plant"]
    assert int(plant["ticks"]) + int(plant["skipped_ticks"]) >= 18_000, plant
    # and what the kill cost is said, against the plant's own count (before: nothing);
    # killed before its first chunk was written, the bag holds nothing readable
    try:
        held = len(read_bag(tmp_path / "killed").stamps["/fad/plant/joint_states"])
    except BagError:
        assert "the bag cannot be read" in summary["error"], summary["error"]
    else:
        assert f"the bag holds {held} of the {plant['ticks']} carriage states" in \
            summary["error"], summary["error"]


# found again by name in 5 of 5 runs (2026-12-22), but not always on every topic
# (docs/faults.md): CI does not wait for it
@pytest.mark.slow  # 14-23 s, a realtime run beside the other tests; CI reached 399 s (2026-12-23)
@pytest.mark.parametrize("continued", [False, True])
def test_a_stopped_realtime_recorder_is_let_go_by_its_writers(tmp_path, continued):
    """A realtime recorder that stops answering costs every writer of its topics dearly
    (docs/faults.md) until its participant's lease runs out: 20 s by Fast DDS's default,
    RECORDER_LEASE by the profile the runner gives the recorder's process. Continued, it
    is found again, by its name."""
    env = isolated_env()
    runner = start("--mode", "realtime", "--duration", "600", "--no-analysis", "--bag",
                   str(tmp_path / "let_go"), "--set", "stale_timeout=5", env=env)
    readers = start_probe("readers.py", PLANT_STATE, "120", env=env)
    recorder = NODE_NAMES["analysis"]
    try:
        changes = json_lines(readers)
        next_where(changes, lambda change: recorder in change["readers"], 60)
        if continued:  # stopped in the graph's start-up, it was not found again in 4 of 4
            probe("topic_rate.py", PLANT_STATE, "0.5", "0.5", env=env)
        pid = child_pid(runner, "fad_analysis.ros.node")
        os.kill(pid, signal.SIGSTOP)
        stopped = time.monotonic()
        # the probe's participant drops it on the same lease as the plant's writers do
        gone = next_where(changes, lambda change: recorder not in change["readers"], 30)
        assert gone["at"] - stopped < RECORDER_LEASE + 8, gone["at"] - stopped
        if continued:
            os.kill(pid, signal.SIGCONT)
            next_where(changes, lambda change: recorder in change["readers"], 30)
    finally:
        readers.kill()
        readers.wait()
        stop(runner)  # which continues the recorder first


def test_realtime_profiles_fast_heartbeats_deep_reader_sockets_recorder_lease_not_users(
        tmp_path):
    def seconds(profile, tag):
        found = profile.find(f".//{{*}}{tag}")
        if found is None:
            return None
        return int(found.find("{*}sec").text) + int(found.find("{*}nanosec").text) * 1e-9
    for role in ("plant", "human", "controller", "composed", "analysis", "observer"):
        realtime = fast_dds_env({"A": "1"}, role, lockstep=False, folder=tmp_path)
        assert realtime["A"] == "1"
        profile = ElementTree.parse(realtime[PROFILES_VARIABLE]).getroot()
        assert seconds(profile, "heartbeatPeriod") == WRITER_HEARTBEAT, role
        assert seconds(profile, "leaseDuration") == (
            RECORDER_LEASE if role == "analysis" else None), role
        # the readers off the loop: a socket deep enough to ride out a stall of theirs
        buffer = profile.find(".//{*}transport_descriptor/{*}receiveBufferSize")
        size = None if buffer is None else int(buffer.text)
        assert size == (READER_RECEIVE_BUFFER if role in ("analysis", "observer") else None), \
            role
        # frequent announcements, so that a participant made after it matches it at once
        assert seconds(profile, "initialAnnouncements/{*}period") == 0.2
        assert int(profile.find(".//{*}initialAnnouncements/{*}count").text) == 50
        # lockstep: the transports alone (below), no heartbeat, no lease
        lockstep = fast_dds_env({"A": "1"}, role, lockstep=True, folder=tmp_path)
        profile = ElementTree.parse(lockstep[PROFILES_VARIABLE]).getroot()
        assert seconds(profile, "heartbeatPeriod") is seconds(profile, "leaseDuration") is None
        assert profile.find(".//{*}receiveBufferSize") is None
        own = {PROFILES_VARIABLE: "/theirs.xml"}
        assert fast_dds_env(own, role, lockstep=False, folder=tmp_path) == own
        assert fast_dds_env(own, role, lockstep=True, folder=tmp_path) == own


@pytest.mark.parametrize("lockstep", [False, True], ids=["realtime", "lockstep"])
def test_the_runs_processes_talk_udp_only_in_the_users_discovery_range(tmp_path, lockstep):
    """No shared memory (a newcomer's port froze a node for 334 ms, docs/faults.md): the
    only transport is UDP, on 127.0.0.1 alone for LOCALHOST, which the profile does itself
    (rmw_fastrtps adds shared memory to a LOCALHOST participant's transports)."""
    def transports(env):
        profile = ElementTree.parse(env[PROFILES_VARIABLE]).getroot()
        kinds = [kind.text for kind in profile.iterfind(".//{*}transport_descriptor/{*}type")]
        builtin = profile.find(".//{*}useBuiltinTransports")
        allowed = [a.text for a in profile.iterfind(".//{*}interfaceWhiteList/{*}address")]
        peers = [a.text for a in profile.iterfind(".//{*}initialPeersList//{*}address")]
        return kinds, builtin is not None and builtin.text, allowed, peers
    local = fast_dds_env({RANGE_VARIABLE: "LOCALHOST"}, "plant", lockstep, tmp_path)
    assert local[RANGE_VARIABLE] == "SYSTEM_DEFAULT"
    assert transports(local) == (["UDPv4"], "false", ["127.0.0.1"], ["127.0.0.1"])
    for given in ("SUBNET", "SYSTEM_DEFAULT"):  # discovery as the user has it, over UDP
        other = fast_dds_env({RANGE_VARIABLE: given}, "analysis", lockstep, tmp_path)
        assert other[RANGE_VARIABLE] == given
        assert transports(other) == (["UDPv4"], "false", [], [])
    # static peers are rmw_fastrtps's to add: its transports then, shared memory included
    peers = {RANGE_VARIABLE: "LOCALHOST", "ROS_STATIC_PEERS": "192.168.1.2"}
    static = fast_dds_env(peers, "plant", lockstep, tmp_path)
    assert static[RANGE_VARIABLE] == "LOCALHOST" and transports(static)[:2] == ([], False)


def test_a_node_started_elsewhere_is_told_the_runs_profile_unless_the_user_has_one(
        tmp_path, monkeypatch):
    monkeypatch.delenv(PROFILES_VARIABLE, raising=False)
    monkeypatch.setenv(RANGE_VARIABLE, "LOCALHOST")
    told = external_profile("human", {"mode": "realtime"}, tmp_path)
    assert told == (f"{RANGE_VARIABLE}=SYSTEM_DEFAULT "
                    f"{PROFILES_VARIABLE}={tmp_path / 'fad_loop_profile.xml'} ")
    assert external_profile("human", {"mode": "lockstep"}, tmp_path) == (
        f"{RANGE_VARIABLE}=SYSTEM_DEFAULT "
        f"{PROFILES_VARIABLE}={tmp_path / 'fad_lockstep_profile.xml'} ")
    monkeypatch.setenv(PROFILES_VARIABLE, "/theirs.xml")  # theirs is in the environment
    assert external_profile("human", {"mode": "realtime"}, tmp_path) == ""
    assert external_profile("human", {"mode": "lockstep"}, tmp_path) == ""


@pytest.mark.slow  # 17-19 s; CI reached 399 s of its 6 minutes (2026-12-23)
def test_live_margins_follow_a_parameter_change(tmp_path):
    env = isolated_env()
    # lockstep: the margins follow the parameters in force, whatever the clock; a run far
    # longer than the test, which stops it
    runner = start("--duration", "600", "--no-analysis", "--bag", str(tmp_path / "live"),
                   env=env)
    try:
        first = probe("diagnostics.py", "KA", "125.0", "20", env=env)
        assert first["level"] in (0, 1) and "ray_margin" in first["values"]
        retune = probe("retune_latency.py", "fad_controller", "KA", "150", env=env)
        assert retune["accepted"] and retune["before"]["KA"] == "125.0"
        assert retune["latency_s"] is not None  # the margins followed, in the probe's window
    finally:
        stop(runner)

@pytest.mark.wall
@pytest.mark.slow  # load-bound: on a machine 2x slower than usual the recorder lost samples
def test_a_recorder_that_lags_to_the_end_says_every_tick_it_lacks(tmp_path):
    """Stopped for the last seconds of a realtime run, the recorder is continued by the
    runner's stop and drains its readers before it closes the bag. The realtime writers
    keep 0.2 s of history (REALTIME_DATA_QOS: a deeper one cost the loop its ticks when a
    recorder stopped or died), so what the recorder missed beyond it is lost, and the
    report names it: on every tick topic the samples held and those said missing are the
    ones expected. That is with Fast DDS's own lease, from a profile of the user's (under
    the runner's short one a recorder stopped longer than RECORDER_LEASE is let go)."""
    env = isolated_env()
    env[PROFILES_VARIABLE] = str(tmp_path / "users_own.xml")
    Path(env[PROFILES_VARIABLE]).write_text(
        '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">'
        '<participant profile_name="users_own" is_default_profile="true"><rtps/>'
        '</participant></profiles>')
    bag = tmp_path / "lagging"
    # the probe starts with the graph: started after it, it took 15 s to see the 5 s run
    # (2026-12-21), and stopped the recorder in its own drain instead
    running = start_probe("topic_rate.py", "/fad/plant/force_sensor", "0.5", "0.5", env=env)
    runner = start("--mode", "realtime", "--duration", "5", "--no-analysis", "--bag", str(bag),
                   "--set", "KA=20", "--set", "stale_timeout=0.5", "--logs",
                   str(tmp_path / "logs"), env=env)
    try:
        probe_result(running)
        os.kill(child_pid(runner, "fad_analysis.ros.node"), signal.SIGSTOP)  # until the stop
        err = ended(runner, 60)
    finally:
        stop(runner)
    report = analyse(bag)
    counts, stamps = report["topics"], read_bag(bag).stamps
    held = set(stamps["/fad/plant/joint_states"]) | set(stamps["/fad/plant/force_sensor"])
    for problem in report["problems"]:  # no problem but a loss, and each loss counted
        within = re.match(r"(\S+): (\d+) of its (\d+) expected samples missing", problem)
        tail = re.match(r"(\d+) of the (\d+) ticks fad_plant published", problem)
        assert within or tail, report["problems"]
        if within:
            assert counts[within[1]] + int(within[2]) == int(within[3]), (problem, counts)
        else:  # after the recorder's last sample: against the plant's own count
            assert len(held) + int(tail[1]) == int(tail[2]), (problem, len(held))
    # and the runner says so, as the end of the run it reports
    if report["problems"]:
        assert runner.returncode == 1 and "recording incomplete: " in err, err
    else:
        assert runner.returncode == 0, err
    assert all(s > 1.7e9 for s in diagnostics_stamps(bag))
    assert_clean_logs(tmp_path / "logs")


@pytest.mark.wall
@pytest.mark.slow  # a 12 s realtime run
def test_a_realtime_recorder_stopped_for_half_a_second_loses_nothing(tmp_path):
    """What the writers send it meanwhile waits in its socket (READER_RECEIVE_BUFFER).
    With the system's default buffer every stop of 0.3-3 s lost samples, and the writers'
    repairs of them put the loop in its safe state in 2 of 6 (BENCHMARKS.md)."""
    granted = 2 * min(READER_RECEIVE_BUFFER,
                      int(Path("/proc/sys/net/core/rmem_max").read_text()))
    if granted < 4 * 2**20:  # about 0.75 s of the loop's traffic
        pytest.skip(f"net.core.rmem_max grants the recorder's socket {granted} B only")
    env = isolated_env()
    bag = tmp_path / "stopped"
    runner = start("--mode", "realtime", "--duration", "12", "--no-analysis", "--bag",
                   str(bag), "--json", env=env)
    try:
        probe("topic_rate.py", PLANT_STATE, "0.5", "0.5", env=env)  # running
        recorder = child_pid(runner, "fad_analysis.ros.node")
        os.kill(recorder, signal.SIGSTOP)
        time.sleep(0.5)
        os.kill(recorder, signal.SIGCONT)
        err = ended(runner, 90)
    finally:
        stop(runner)
    # no safe state, and the runner found every message its observer saw in the bag
    assert runner.returncode == 0, err
    plant = json.loads(runner.final_stdout.strip().splitlines()[-1])["health"]["fad_plant"]
    data = read_bag(bag)
    assert not data.problems, data.problems
    # and every state the plant published: its stamps step by a tick but where it said
    # it skipped ticks, the other topics one a tick too
    states = np.array(data.stamps[PLANT_STATE])
    gaps = np.diff(states) // period_ns(defaults()["rate"]) - 1
    assert gaps.sum() == int(plant["skipped_ticks"]), (gaps.sum(), plant)
    for topic in (FORCE_SENSOR, MOTOR_FORCE, HUMAN_STATE):  # no /clock in realtime
        assert abs(len(data.stamps[topic]) - states.size) <= 1 + defaults()["pipeline"], topic


@pytest.mark.wall
@pytest.mark.slow  # 27 s alone (an 8 s stop); CI reached 399 s (2026-12-23)
def test_a_stopped_recorder_holds_a_lockstep_run_and_no_tick_is_lost_unsaid(tmp_path):
    """SIGSTOPped for 8 s, longer than the writers' 5000-sample history lasts at 1 kHz
    (a 7 s stop lost ticks 2637-3854 before the hold), the recorder holds the lockstep run
    RECORDER_SLACK ticks ahead of it. Continued, it records every state the plant
    published: the run goes on, or, if the hold outlasted the nodes' lockstep_timeout,
    ends saying the recording stalled, with no graph node blamed; a writer whose link to
    it Fast DDS wrote off is said to have lost its samples. Under Fast DDS's
    defaults the stopped reader also stalls the graph's own traffic (docs/faults.md), so
    this passed without the hold too in 2 of 2 tries; with that stall removed (a profile
    tried and reverted) it failed without the hold: 7349 plant states over 10.85 s."""
    env = isolated_env()
    bag = tmp_path / "held"
    runner = start("--duration", "600", "--no-analysis", "--bag", str(bag), env=env)
    try:
        probe("topic_rate.py", "/fad/plant/force_sensor", "0.5", "0.5", env=env)  # running
        recorder = child_pid(runner, "fad_analysis.ros.node")
        os.kill(recorder, signal.SIGSTOP)
        time.sleep(8.0)
        os.kill(recorder, signal.SIGCONT)
        time.sleep(1.0)
    finally:
        err = stop(runner)
    if runner.returncode == 1:
        assert "Traceback" not in err and "\nerror: recording stalled: " in f"\n{err}", err
    else:
        assert runner.returncode == 130, err
    assert "stalled: it never sent" not in err, err
    data = read_bag(bag)
    period = period_ns(defaults()["rate"])
    for topic in ("/fad/plant/joint_states", "/fad/plant/force_sensor"):
        stamps = np.array(data.stamps[topic])
        assert np.array_equal(stamps, np.arange(stamps.size) * period), topic
    published = len(data.stamps["/fad/plant/joint_states"])
    for topic in ("/fad/controller/motor_force", "/fad/human/joint_states"):
        stamps = np.array(data.stamps[topic])  # contiguous, up to the answers in flight
        assert np.array_equal(stamps, np.arange(stamps.size) * period), topic
        # the hold: never further ahead of what the recorder had than its slack
        assert published <= stamps.size + RECORDER_SLACK + 1, (topic, stamps.size, published)
        if stamps.size < published - 1 - defaults()["pipeline"]:
            # One writer's shared-memory link to the stopped reader can be written off by
            # Fast DDS (CI 2026-12-17: the human's samples after tick 1854 never came, the
            # plant held at 5853): not recoverable by the recorder, but said, by name.
            assert "recording incomplete: /fad/" in err, (topic, stamps.size, err)


def test_a_recorder_on_its_own_gives_up_on_a_silent_lockstep_graph(tmp_path):
    """Started without the runner, a lockstep recorder whose graph sent 20 of its 1000
    ticks and went silent closes its bag and exits 1 saying what is missing, after
    lockstep_timeout + SILENCE_MARGIN: its own 1 Hz margins on /diagnostics (and the
    nodes' health there) are not the graph's data, and once kept it waiting forever."""
    env = isolated_env()
    bag = tmp_path / "silent"
    recorder = subprocess.Popen(
        [sys.executable, "-m", "fad_analysis.ros.node", "--ros-args", "-p", "mode:=lockstep",
         "-p", "duration:=1.0", "-p", "lockstep_timeout:=0.5", "-p", f"bag_path:={bag}"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
    try:
        assert probe("few_ticks.py", "20", env=env) == {"sent": 20}
        err = ended(recorder, SILENCE_MARGIN + 60)
    finally:
        stop(recorder)
    assert recorder.returncode == 1, err
    assert "the graph went silent with messages missing" in err and "980" in err, err
    data = read_bag(bag)
    assert all(data.counts[topic] == 20 for topic in TICK_TOPICS), data.counts
    assert not data.problems, data.problems  # closed properly
