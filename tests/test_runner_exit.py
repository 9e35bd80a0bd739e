"""The runner's end of a lockstep run: a node that will not exit (Fast DDS's teardown
livelock ignores SIGINT and SIGTERM) is stopped once every tick is in, never waited for."""

import signal
import subprocess
import sys
import time

from fad_msgs_py.params import defaults
from fad_runner import processes, supervisor
from graph_support import ROOT

STUCK = ("import signal, time\n"
         "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
         "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
         "time.sleep(600)\n")


class CompleteObserver:
    """Every tick of a 0.01 s run is in on each recorded topic."""

    def __init__(self, ticks: int):
        self.raw = {t: [b""] * ticks for t in ("/a", "/b")}
        self.topics = list(self.raw)

    def count(self, topic):
        return len(self.raw[topic])

    def first_arrival(self, topic):
        return 0

    def create_subscription(self, *args, **kwargs):
        pass


class Idle:
    def spin_for(self, seconds):
        pass

    def run(self, node, step, period):
        """InterruptsBetweenSpins.run without a graph: the step every `period` s."""
        while (verdict := step()) is None:
            time.sleep(period)
        return verdict

    def sample(self, ticks=0, force=False):
        pass


def test_a_node_stuck_after_the_last_tick_is_stopped_and_the_run_succeeds(monkeypatch, capsys):
    monkeypatch.setattr(supervisor, "EXIT_GRACE", 0.5)
    monkeypatch.setattr(processes, "STOP_GRACE", 0.2)
    params = {**defaults(), "duration": 0.01}
    stuck = subprocess.Popen([sys.executable, "-c", STUCK])
    done = subprocess.Popen([sys.executable, "-c", "pass"])
    done.wait()
    def waited_forever(*_):
        raise AssertionError("the runner still waited for the stuck node after 30 s")

    signal.signal(signal.SIGALRM, waited_forever)
    signal.alarm(30)
    try:
        code, message, wall = supervisor.supervise(params, {"plant": stuck, "human": done},
                                                   CompleteObserver(10), Idle(), None, Idle(),
                                                   {})
    finally:
        signal.alarm(0)
        if stuck.poll() is None:
            stuck.kill()
        stuck.wait()
    assert (code, message) == (0, "")
    assert stuck.returncode == -9  # SIGINT and SIGTERM ignored: SIGKILL ended it
    assert 0.5 <= wall < 10.0
    warning = capsys.readouterr().err
    assert "fad_plant did not exit within 0.5 s of the last tick" in warning


STUCK_NODE = """
import sys, time
from rclpy.node import Node
from fad_ros import node_main

class StuckInTeardown(Node):
    finished = True  # its work is done at once

    def __init__(self):
        super().__init__("fad_stuck_teardown")

    def destroy_node(self):
        time.sleep(600)  # as the Fast DDS teardown livelock does

node_main.TEARDOWN_LIMIT = 1.0
sys.exit(node_main.run_nodes([StuckInTeardown], []))
"""


def test_a_node_stuck_in_its_own_teardown_ends_itself_with_its_stacks():
    """Started without the runner (by hand, by another launcher), the node ends itself."""
    from graph_support import isolated_env
    result = subprocess.run([sys.executable, "-c", STUCK_NODE], capture_output=True,
                            text=True, timeout=60, cwd=ROOT, env=isolated_env())
    assert result.returncode == 1
    assert "Timeout (0:00:01)!" in result.stderr and "destroy_node" in result.stderr


def test_an_external_node_that_never_joined_is_named_before_the_peer_that_timed_out():
    # the controller and the plant are on the graph, the human to be started elsewhere is not
    graph = ["fad_controller", "fad_plant", "fad_observer"]
    assert supervisor.never_joined(["human"], graph) == \
        "fad_human (--external) never joined the graph; "
    assert supervisor.never_joined(["human"], graph + ["fad_human"]) == ""
    assert supervisor.never_joined([], graph) == ""


class SteppingObserver:
    """The plant's samples so far, stamped at 1 kHz from 0."""

    def __init__(self):
        self.ticks = 1

    def count(self, topic):
        return self.ticks

    def last_stamp(self, topic):
        from builtin_interfaces.msg import Time
        ns = (self.ticks - 1) * 1_000_000
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class Child:
    """A child process as FaultLinger sees it: `poll()` None while it runs."""

    def __init__(self, code=None):
        self.code = code

    def poll(self):
        return self.code


def test_after_a_fault_a_lockstep_run_lingers_in_simulated_time():
    """The safe state's ramp and hold (0.5 s) must be in the recording however slowly a
    loaded machine steps: 0.5 s of simulated time, not of wall time; a graph that stops
    stepping ends the linger after 0.5 s of wall time once a node exited (which stalls
    it), after LINGER_STALL while every node runs (a loaded machine's pause)."""
    params = {**defaults(), "duration": 3.0, "safe_ramp": 0.2}
    observer = SteppingObserver()
    observer.ticks = 100  # the fault at 0.099 s
    running = {"plant": Child(), "human": Child()}
    linger = supervisor.FaultLinger(params, observer, 0.0, running)
    for wall, ticks in ((10.0, 300), (20.0, 598), (30.0, 599)):  # 0.05 s of sim per 10 s
        observer.ticks = ticks
        assert not linger.over(wall), (wall, ticks)
    observer.ticks = 600  # 0.599 s: 0.5 s after the fault
    assert linger.over(40.0)
    stalled = supervisor.FaultLinger(params, observer, 50.0, {**running, "human": Child(-9)})
    assert not stalled.over(50.4) and stalled.over(50.5)
    paused = supervisor.FaultLinger(params, observer, 60.0, running)
    assert not paused.over(60.5) and not paused.over(60.0 + supervisor.LINGER_STALL - 0.01)
    assert paused.over(60.0 + supervisor.LINGER_STALL)
    realtime = supervisor.FaultLinger({**params, "mode": "realtime"}, observer, 0.0, running)
    assert not realtime.over(0.49) and realtime.over(0.5)


def test_a_recorder_far_behind_at_the_end_is_named_as_the_stall_not_a_graph_node():
    plant = {"fad_plant": {"safe_state": "false"}}
    # the plant's health said it waited: that is the message
    held = {"fad_plant": {"waiting_for_recorder": "tick 5001 waits for fad_analysis"}}
    assert supervisor.recording_stall(held, {}, 5001).startswith(
        "recording stalled: tick 5001 waits for fad_analysis; the run held there")
    # its health held up too: the recorder's own progress, far behind, tells
    line = supervisor.recording_stall(plant, {"fad_analysis": 2602}, 5545)
    assert line.startswith("recording stalled: fad_analysis had recorded 2602 ticks of the "
                           "5545 published"), line
    # a recorder that caught up (a graph node stalled), or none reporting: not the recorder
    assert supervisor.recording_stall(plant, {"fad_analysis": 5540}, 5545) == ""
    assert supervisor.recording_stall(plant, {}, 5545) == ""
    # nor one far short of RECORDER_SLACK behind: its catch-up held up by a stopped human
    # (CI, 2026-12-17), it cannot have held the plant
    assert supervisor.recording_stall(plant, {"fad_analysis": 585}, 2030) == ""


def test_the_plant_timing_out_on_a_peer_names_that_peer(tmp_path):
    (tmp_path / "plant.log").write_text(
        "error: fad_plant: no hand position answering state 2026 within 1 s "
        "(fad_human publishing)\n")
    timed_out = subprocess.Popen([sys.executable, "-c", "raise SystemExit(1)"])
    running = subprocess.Popen([sys.executable, "-c", "pass"])
    timed_out.wait()
    running.wait()
    assert supervisor.plant_waited_for({"plant": timed_out}, tmp_path) == (
        "human", "hand position for tick 2027")
    assert supervisor.plant_waited_for({"plant": running}, tmp_path) is None  # exit 0


def test_a_peers_timeout_waits_for_the_plants_own_verdict(tmp_path):
    """The controller timed out for want of a plant state while the plant still runs: its
    own timeout will say what it lacks (CI, 2026-12-17: the observer had the stopped
    human's last hand position, the plant had not, and the plant was blamed). Once
    written, that verdict counts, before the plant exits: it then waits up to 10 s for its
    readers' acknowledgements, and a stopped human's never come (CI, 2026-12-21)."""
    (tmp_path / "controller.log").write_text(
        "error: fad_controller: no force sensor and carriage state for tick 2414 within 1 s "
        "(publisher fad_plant stopped or stalled)\n")
    (tmp_path / "human.log").write_text("error: fad_human: exploded\n")
    plant = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        children = {"plant": plant}
        assert supervisor.plant_verdict_due(children, "controller", {}, tmp_path, None)
        assert not supervisor.plant_verdict_due(children, "human", {}, tmp_path, None)  # a crash
        held = {"fad_plant": {"waiting_for_recorder": "tick 5001 waits for fad_analysis"}}
        assert not supervisor.plant_verdict_due(children, "controller", held, tmp_path, None)
        (tmp_path / "plant.log").write_text(
            "error: fad_plant: no hand position answering state 2413 within 1 s "
            "(publisher fad_human stopped or stalled)\n")
        verdict = supervisor.plant_waited_for(children, tmp_path)
        assert verdict == ("human", "hand position for tick 2414")
        assert not supervisor.plant_verdict_due(children, "controller", {}, tmp_path, verdict)
    finally:
        plant.kill()
        plant.wait()
    assert not supervisor.plant_verdict_due(children, "controller", {}, tmp_path, None)  # gone


def test_ctrl_c_inside_a_callback_is_raised_between_spins_not_inside_it():
    """A KeyboardInterrupt raised inside a subscription callback is logged by the
    EventsExecutor as a FATAL callback exception (CI, 2026-12-17): the runner's handler
    only notes the signal, and the spin's return raises it, once per signal."""
    import os
    from fad_runner.main import InterruptsBetweenSpins

    class CallbackExecutor:
        """Each spin runs a "callback" that receives the next of `signals` (None: none)."""

        def __init__(self, signals):
            self.signals, self.inside = list(signals), []

        def spin_until_future_complete(self, future, timeout_sec):
            sig = self.signals.pop(0)
            try:
                if sig is not None:
                    os.kill(os.getpid(), sig)  # delivered here, inside the callback
                self.inside.append("no exception")
            except KeyboardInterrupt:
                self.inside.append("raised inside the callback")

    def interrupted(spinning) -> bool:
        try:
            spinning.spin_for(0.05)
        except KeyboardInterrupt:
            return True
        return False

    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        executor = CallbackExecutor([signal.SIGINT, None, signal.SIGTERM])
        spinning = InterruptsBetweenSpins(executor)
        # SIGTERM stops the run as Ctrl-C does
        assert [interrupted(spinning) for _ in range(3)] == [True, False, True]
        assert executor.inside == ["no exception"] * 3
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


STARTED = ("human", "plant", "controller")


def test_a_realtime_safe_state_is_read_from_the_logs_the_first_one_named(tmp_path):
    """In realtime the runner reads a safe state in the nodes' logs, where it is written at
    once (its /diagnostics reader lagged 6-10 s behind the loop's 4 kHz of samples on
    this machine): the same words as /diagnostics, the node whose line is stamped first.
    The lines are a plant's and a controller's, as they logged them."""
    assert supervisor.safe_state_in_logs(tmp_path, STARTED) == ""  # no logs yet
    (tmp_path / "plant.log").write_text(
        "[INFO] [1797924007.969118515] [fad_plant]: realtime at 1000 Hz; stale after 0.5 s\n"
        "[WARN] [1797924008.317855451] [fad_plant]: this node was starved for 386 ms (its "
        "executor ran nothing for that long): its inputs' silence over it is not blamed on "
        "its peers\n")
    assert supervisor.safe_state_in_logs(tmp_path, STARTED) == ""
    (tmp_path / "controller.log").write_text(
        "[ERROR] [1797924014.611000000] [fad_controller]: SAFE STATE: nothing on "
        "/fad/plant/force_sensor for 501 ms (from publisher fad_plant: stopped or stalled); "
        "holding the load at y_e = 0.0458 m (gravity compensation, damping and stiffness, "
        "ramped over 0.2 s; latched until restart)\n")
    assert supervisor.safe_state_in_logs(tmp_path, STARTED) == (
        "fad_controller reported a fault: safe state: nothing on /fad/plant/force_sensor for "
        "501 ms (from publisher fad_plant: stopped or stalled)")
    with (tmp_path / "plant.log").open("a") as log:
        log.write(
            "[ERROR] [1797924014.502950052] [fad_plant]: SAFE STATE: motor commands refused: "
            "/fad/controller/motor_force is also published by node _NODE_NAMESPACE_UNKNOWN_/"
            "_NODE_NAME_UNKNOWN_ (gid 01.0f.78.fd.21.2b.68.22.00.00.00.00.00.00.14.03) (only "
            "the controller the plant started with may command it); holding the load at y_e = "
            "0.0461 m (gravity compensation, damping and stiffness, ramped over 0.2 s; latched "
            "until restart)\n")
    reported = supervisor.safe_state_in_logs(tmp_path, STARTED)
    # an --external plant's log in a kept folder is an earlier run's, not read
    assert supervisor.safe_state_in_logs(tmp_path, ("human", "controller")).startswith(
        "fad_controller reported")
    assert reported.startswith("fad_plant reported a fault: safe state: motor commands "
                               "refused: ") and reported.endswith("may command it)"), reported
    # the plant's health named that writer since: the runner's line says so
    who = "node /intruder (gid 01.0f.78.fd.21.2b.68.22.00.00.00.00.00.00.14.03)"
    health = {"fad_plant": {"command_intruder": who}}
    assert supervisor.intruder_named_since(reported, health) == (
        f"{reported}; the graph has named that writer since: {who}")
    assert supervisor.intruder_named_since(f"{reported} {who}", health) == f"{reported} {who}"
    assert supervisor.intruder_named_since("fad_human exited with code 1", health) == \
        "fad_human exited with code 1"


def test_a_summary_of_the_carriage_state_alone_says_what_it_can(capsys):
    """A realtime --bag run's observer reads only the carriage state; when its bag cannot
    be read (the recorder killed before it wrote a chunk) the summary is made of that
    alone: the carriage's figures, no force figures, and no traceback."""
    import numpy as np
    from fad_analysis.ros.observer import Series
    from fad_runner.summary import print_summary, summarise
    stamps = np.arange(5, dtype=np.int64) * 1_000_000
    rows = np.column_stack([np.linspace(0.0, 0.2, 5), np.zeros(5), np.full(5, 229.6)])
    series = Series({"/fad/plant/joint_states": stamps}, {"/fad/plant/joint_states": stamps},
                    {"/fad/plant/joint_states": rows})
    doc = summarise({**defaults(), "mode": "realtime"}, series, wall=1.0, active=1.0)
    assert doc["final_y_e"] == 0.2 and doc["max_abs_y_e"] == 0.2
    assert "steady_force" not in doc
    print_summary(doc)
    assert "carriage: final y_e = 0.2000 m" in capsys.readouterr().out


def test_a_counted_topic_keeps_its_count_and_ends_not_its_samples():
    """A realtime --bag run's observer counts the plant's states (when the run started and
    ended, the last stamp) and keeps none of them: it had grown 200 KiB a second."""
    from fad_analysis.ros.observer import Tally
    tally = Tally()
    assert (tally.count, tally.first, tally.blob) == (0, None, None)
    for i in range(1000):
        tally.add(b"%d" % i)
    assert tally.count == 1000 and tally.blob == b"999" and tally.first <= tally.last
    assert not hasattr(tally, "__dict__")  # its four slots: nothing else can grow


def test_a_second_writers_malformed_samples_are_left_out_of_the_summary():
    """bench/chaos.py's bad inputs on a lockstep run (a JointState with one joint, bytes
    that are no message) ended the runner's summary in a traceback (rows of two shapes):
    the observer keeps the topic's own shape, as its nodes refuse the rest."""
    from fad_analysis.ros.observer import _decoded, _well_formed
    from fad_msgs_py.codec import decode_joint_values, encode_human_state
    good = [encode_human_state(k * 1_000_000, 0.0, 0.0, 0.0, 0.0, 0.3, 2.0) for k in range(3)]
    decoded = [_decoded(decode_joint_values, blob) for blob in good]
    one_joint = (4_000_000, (0.0, 0.0, 0.0))
    garbage = _decoded(decode_joint_values, b"\x00\x01\x00\x00garbage")
    assert garbage is None
    kept = _well_formed([decoded[0], one_joint, decoded[1], garbage, decoded[2]])
    assert kept == decoded


def test_a_lockstep_end_drains_a_lagging_observer_through_the_signal_taking_executor():
    """At a lockstep run's end, once every node has exited, the supervisor drains an
    observer still short of ticks through the executor it was given, the runner's
    InterruptsBetweenSpins: before, `drain` called its `spin_until_future_complete`, which
    it did not have (an AttributeError for any observer behind at the end)."""
    from fad_runner.main import InterruptsBetweenSpins

    class Catching:
        """Each spin delivers one more tick on each topic of `observer`."""

        def __init__(self, observer):
            self.observer = observer

        def spin_until_future_complete(self, future, timeout_sec):
            for samples in self.observer.raw.values():
                samples.append(b"")

    observer = CompleteObserver(10)
    for samples in observer.raw.values():
        del samples[7:]  # three ticks behind
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        supervisor.drain(observer, InterruptsBetweenSpins(Catching(observer)), ticks=10)
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
    assert [observer.count(t) for t in observer.topics] == [10, 10]
