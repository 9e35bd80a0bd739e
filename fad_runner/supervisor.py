"""The run's end: every tick in, a node's fault or exit, and which node to blame."""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray

from fad_core.tick import tick_count
from fad_msgs_py.conversions import tick_of_stamp
from fad_msgs_py.names import COMMAND_INTRUDER, LOOP_NODES, RECORDER_HOLD, changed_params_in
from fad_msgs_py.topics import (DIAGNOSTICS, DIAGNOSTICS_QOS, EVENTS_QOS, HUMAN_STATE,
                                MOTOR_FORCE, NODE_NAMES, PARAMETER_EVENTS, PLANT_STATE,
                                RECORDER_SLACK, TOPICS)
from fad_ros.graph_node import safe_state_logged
from fad_ros.health import (faults_in, health_values_in, recorded_ticks_in,
                             recording_failures_in)
from fad_ros.lockstep import STARTUP_LIMIT, stalled_role
from fad_ros.node_main import TRACK_DRAIN, spin_for
from fad_ros.ros_params import changed_in_force, with_changes
from fad_runner.processes import NodeUsage, how_it_ended, last_error_line, stop

# s between two looks at the run (`supervise`'s step, a timer of the observer's)
POLL = 0.05
# what the step returns when a lockstep run's nodes have all exited: drain the observer,
# which cannot spin inside the step (a callback of its executor), then end the run
DRAIN_THEN_END = "drain, then end"

# Seconds a lockstep node may take to exit once every tick is in. Fast DDS 2.14.5 (the
# only one these wheels offer) can livelock destroying a participant while others leave
# at the same moment: the node spins in rmw destroy_participant ->
# DomainParticipant::set_listener while its discovery threads wait on the same mutex
# (docs/faults.md). It is stopped rather than waited for forever.
EXIT_GRACE = 5.0
# Ticks behind the plant at a lockstep run's end that mark a recorder as its stall, once
# it has had RECORDER_CATCH_UP more seconds to catch up with a graph that stands still.
# The plant holds only RECORDER_SLACK ahead of a recorder, but the observer's count of
# its states can trail the plant's own (2943 behind in one hold); a recorder that only
# lagged, its catch-up held up by a stopped peer, was 1445 behind.
RECORDER_LAG, RECORDER_CATCH_UP = RECORDER_SLACK // 2, 3.0
# Seconds beyond its lockstep_timeout the plant is given to time out itself once a peer
# did: only it knows which answer it lacks (a node stopped inside a publish can hand its
# last sample to the observer and not to the plant, which the observer would then blame).
PLANT_VERDICT_GRACE = 2.0
# Seconds a lockstep graph whose nodes all still run may make no step before a fault's
# linger ends anyway: a loaded machine stalled one 0.8 s (the linger's own length) and the
# run ended with 104 of its 500 ticks of hold recorded.
LINGER_STALL = 5.0
TIMED_OUT = re.compile(r": no .+ within \S+ s \(")  # a lockstep watchdog's words
FAIL_SAFE_ROLES = ("plant", "controller")  # the nodes with a safe state


def never_joined(external, node_names) -> str:
    """'fad_human (--external) never joined the graph; ' for each node to be started
    elsewhere that is not among the graph's `node_names`: a peer waiting for it times out
    and, not knowing why, would be the one blamed."""
    absent = [NODE_NAMES[role] for role in external if NODE_NAMES[role] not in node_names]
    return "".join(f"{name} (--external) never joined the graph; " for name in absent)


def intruder_named_since(message: str, health: dict[str, dict[str, str]]) -> str:
    """`message` and, if it is the plant's refusal of a second motor-command writer, who
    the plant's newest health says that writer is, when the message named it less: the
    plant trips as a writer matches, and ROS tells a node's name after its endpoints (the
    realtime runner's line gave `_NODE_NAME_UNKNOWN_` and a GID in 2 of 4 tries,
    2026-12-22, the plant's log the name 7-72 ms later)."""
    who = health.get(NODE_NAMES["plant"], {}).get(COMMAND_INTRUDER, "")
    if not who or who in message or "motor commands refused" not in message:
        return message
    return f"{message}; the graph has named that writer since: {who}"


def safe_state_in_logs(logs: Path, started) -> str:
    """'<node> reported a fault: safe state: <reason>', as /diagnostics would say it, for
    the loop node whose log says first that its safe state engaged; '' while none has.
    Only the logs of the nodes the runner `started` (their logs begin empty): a kept
    folder can hold an --external node's log of an earlier run."""
    logged = []
    for role in FAIL_SAFE_ROLES:
        path = logs / f"{role}.log"
        if role in started and path.exists():
            logged.append(safe_state_logged(path.read_text(errors="replace")))
    logged = [entry for entry in logged if entry is not None]
    if not logged:
        return ""
    _, name, reason = min(logged)
    return f"{name} reported a fault: safe state: {reason}"


def plant_hold(health: dict[str, dict[str, str]]) -> str | None:
    """What the plant's newest health says a lockstep run waits for, if it waits for a
    recorder."""
    return health.get(NODE_NAMES["plant"], {}).get(RECORDER_HOLD)


def recording_stall(health: dict[str, dict[str, str]], recorded: dict[str, int],
                    plant_ticks: int) -> str:
    """'recording stalled: ...' when a lockstep run waited for a recorder: the plant's newest
    health says so, or a recorder that reported its progress was still RECORDER_LAG or more
    of the plant's `plant_ticks` states behind once the run had ended (`supervise` gives a
    live one RECORDER_CATCH_UP seconds to catch up with the graph standing still). The
    plant's health may not have come: a stopped reader holds up Fast DDS's shared-memory
    delivery of the other traffic too. A peer that timed out waiting for the plant waited
    for that recorder."""
    hold = plant_hold(health)
    if not hold and recorded:
        name, ticks = min(recorded.items(), key=lambda item: item[1])
        if plant_ticks - ticks >= RECORDER_LAG:
            hold = f"{name} had recorded {ticks} ticks of the {plant_ticks} published"
    return (f"recording stalled: {hold}; the run held there for the recorder until its "
            "nodes' lockstep_timeout ended it") if hold else ""


def supervise(params, children, observer, executor, logs, usage: NodeUsage,
              health: dict[str, dict[str, str]], in_force: dict | None = None,
              external=()) -> tuple[int, str, float]:
    """Spin the observer until the run ends; (exit code, message, wall seconds). `health`
    gets each node's newest health values, `in_force` the parameters as the loop's nodes
    accept changes to them.

    A failure (a node exits non-zero, or reports ERROR health: its safe state, which in
    realtime its log tells first) ends the run once the `FaultLinger` is over, so that the
    recording shows the safe state take over.
    """
    lockstep = params["mode"] == "lockstep"
    in_force = dict(params) if in_force is None else in_force
    start = time.monotonic()
    failure, linger = "", None
    exited = ""  # the role whose exit is the failure
    completed_at = None  # lockstep: when the observer had every tick
    ticks = tick_count(params)
    faults: list[tuple[str, str]] = []
    recorded: dict[str, int] = {}  # lockstep: each recorder's progress
    stopped_recordings: list[tuple[str, str]] = []  # a recorder's disk filled
    verdict_from = None  # lockstep: when the linger ended and the stall's cause was sought
    # a tracking recorder finishes its operator updates before it exits
    exit_grace = EXIT_GRACE + (TRACK_DRAIN if params["track_every"] > 0 else 0.0)

    def on_diagnostics(msg: DiagnosticArray) -> None:
        faults.extend(faults_in(msg))
        recorded.update(recorded_ticks_in(msg))
        if not stopped_recordings:  # the first says it (the recorder repeats it each second)
            stopped_recordings.extend(recording_failures_in(msg))
        reported = health_values_in(msg)
        health.update(reported)
        for name, values in reported.items():  # a missed /parameter_events is caught here
            if f"/{name}" in LOOP_NODES:
                changed = with_changes(in_force, changed_params_in(values))
                if changed is not None:
                    in_force.update(changed)

    def on_parameter_event(event) -> None:
        changed = changed_in_force(event, in_force, LOOP_NODES)
        if changed is not None:
            in_force.update(changed)

    observer.create_subscription(DiagnosticArray, DIAGNOSTICS, on_diagnostics, DIAGNOSTICS_QOS)
    observer.create_subscription(TOPICS[PARAMETER_EVENTS], PARAMETER_EVENTS, on_parameter_event,
                                 EVENTS_QOS)
    recording = ""  # why the recorder failed: a recording fault, not the graph's
    watched = dict(children)

    def ended(code: int, message: str):
        if recording:
            code, message = 1, "; then ".join(m for m in (recording, message) if m)
        return code, message, now - start  # the run's wall time, before any stop

    def step():
        """One look at the run, every POLL s while the observer spins: None while it goes
        on, else (code, message, wall seconds), or DRAIN_THEN_END."""
        nonlocal failure, linger, exited, completed_at, verdict_from, recording, now
        usage.sample(ticks=0 if lockstep else observer.count(PLANT_STATE))
        now = time.monotonic()
        if failure:
            if linger.over(now):
                verdict_from = verdict_from or now
                waited = now - verdict_from
                plant_verdict = plant_waited_for(children, logs) if lockstep else None
                if lockstep and plant_verdict_due(children, exited, health, logs,
                                                  plant_verdict) and \
                        waited < params["lockstep_timeout"] + PLANT_VERDICT_GRACE:
                    return None
                # the plant's own timeout waiting for a peer rules the recorder out
                stall = lockstep and plant_verdict is None \
                    and recording_stall(health, recorded, observer.count(PLANT_STATE))
                if stall and not plant_hold(health) and waited < RECORDER_CATCH_UP:
                    return None  # a live recorder catches up meanwhile
                if stall:
                    return ended(1, stall)
                if lockstep and exited:
                    failure = blame_stall(params, observer, children, exited, logs) + failure
                return ended(1, failure)
            return None
        recording_failed = ""
        for role, child in list(watched.items()):
            code = child.poll()
            if code in (None, 0):
                continue
            if role != "analysis":
                name = NODE_NAMES.get(role, role)
                failure = (never_joined(external, observer.get_node_names())
                           + f"{name} {how_it_ended(code, logs, role)}")
                exited = role
                continue
            # A recording fault, not the graph's: no node is blamed. A lockstep run (which
            # can be rerun) ends now; a realtime one, a device in use, runs on to its end.
            del watched[role]
            recording_failed = (f"recording failed: fad_analysis "
                                f"{how_it_ended(code, logs, role)}; the bag holds what it "
                                "wrote before")
        if stopped_recordings and not recording_failed:  # or it lives on, its bag closed
            name, why = stopped_recordings[0]
            recording_failed = f"recording failed: {name}: {why}"
        if recording_failed and not recording:
            recording = recording_failed
            if lockstep:
                return ended(1, "")
            print(f"warning: {recording}; the run goes on", file=sys.stderr)
        if not failure and not lockstep:  # realtime: before /diagnostics, which can lag
            failure = safe_state_in_logs(logs, children)
        if not failure and faults:
            name, message = faults[0]
            failure = f"{name} reported a fault: {message}"
        if failure:
            linger = FaultLinger(params, observer, now, children)
            return None
        if lockstep and all(c.poll() == 0 for c in watched.values()):
            return DRAIN_THEN_END  # drained once the spin has returned
        if lockstep and completed_at is None and all(
                observer.count(t) >= ticks for t in observer.topics):
            completed_at = now
        if completed_at is not None and now - completed_at > exit_grace:
            stuck = [NODE_NAMES.get(r, r) for r, c in children.items() if c.poll() is None]
            stop(children)
            print(f"warning: {', '.join(stuck)} did not exit within {exit_grace:g} s of the "
                  "last tick and was stopped (a Fast DDS teardown livelock; the run's data "
                  "are complete)", file=sys.stderr)
            return ended(0, "")
        first = observer.first_arrival(PLANT_STATE)
        if not lockstep and first is not None \
                and time.time_ns() - first >= params["duration"] * 1e9:
            return ended(0, "")
        if not lockstep and first is None and now - start > STARTUP_LIMIT:
            return ended(1, "no plant sample arrived: the graph did not start")
        return None

    now = start
    verdict = executor.run(observer, step, POLL)
    if verdict is DRAIN_THEN_END:
        drain(observer, executor, ticks)
        return ended(0, "")
    return verdict


def drain(observer, executor, ticks: int | None = None, quiet: float = 5.0) -> None:
    """Take what the observer's readers still hold: until each topic has its `ticks`
    samples (None: no limit), or nothing came for `quiet` seconds. The nodes have gone once
    every reader acknowledged their samples, but the observer may lag thousands behind."""
    last, seen = time.monotonic(), -1
    while ticks is None or any(observer.count(t) < ticks for t in observer.topics):
        spin_for(executor, 0.05)
        total = sum(observer.count(t) for t in observer.topics)
        if total != seen:
            last, seen = time.monotonic(), total
        elif time.monotonic() - last > quiet:
            return


def plant_verdict_due(children, exited: str, health: dict[str, dict[str, str]],
                      logs: Path, plant_verdict: tuple[str, str] | None) -> bool:
    """Did a peer (`exited`) time out waiting while the plant, not waiting for a recorder,
    still runs and has not said yet what it lacks (`plant_verdict`, from
    `plant_waited_for`, None)? Its own timeout will."""
    plant = children.get("plant")
    return exited not in ("", "plant") and plant is not None and plant.poll() is None \
        and not plant_hold(health) and plant_verdict is None \
        and TIMED_OUT.search(last_error_line(logs, exited)) is not None


def plant_waited_for(children, logs: Path) -> tuple[str, str] | None:
    """(role, what it never sent) when the plant timed out waiting for a peer's answer, as
    its own last error line says; else None. Read as soon as it is written: the plant
    then waits up to node_main.DELIVERY_WAIT (10 s) for its readers' acknowledgements
    before it exits, and a stopped human's never come (CI, 2026-12-21: the runner gave up
    on the verdict after 3 s and blamed the plant from the observer's stamps)."""
    plant = children.get("plant")
    if plant is None or plant.poll() == 0 or not (logs / "plant.log").exists():
        return None
    waited = re.search(r"no (hand position|motor force) answering state (-?\d+)",
                       last_error_line(logs, "plant"))
    if not waited:
        return None
    state = int(waited[2])
    return ("human", f"hand position for tick {state + 1}") if waited[1] == "hand position" \
        else ("controller", f"motor force for tick {state}")


def blame_stall(params, observer, children, exited: str, logs: Path) -> str:
    """'fad_human stalled at ...; ' when a lockstep node that is still running (stalled,
    stopped) held the run up and `exited` only timed out waiting for it; else ''.

    The plant's own timeout says what it waited for; without it, the observer's last
    samples do. (A node stopped inside a publish can hand its last sample to the observer
    and not to the plant: then only the plant knows.)"""
    blamed = plant_waited_for(children, logs)
    if blamed is None:
        stamps = {topic: observer.last_stamp(topic) for topic in (PLANT_STATE, HUMAN_STATE,
                                                                   MOTOR_FORCE)}
        ticks = {topic: None if stamp is None else tick_of_stamp(stamp, params["rate"])
                 for topic, stamp in stamps.items()}
        blamed = stalled_role(ticks, params["pipeline"])
    if blamed is None or blamed[0] == exited or blamed[0] not in children \
            or children[blamed[0]].poll() is not None:
        return ""
    role, missing = blamed
    return f"{NODE_NAMES[role]} stalled: it never sent its {missing}; "


class FaultLinger:
    """After a fault the graph runs on for the safe state's ramp and 0.3 s of its hold, so
    that the recording shows the safe state take over: seconds of wall time in realtime;
    in lockstep, of simulated time (a loaded machine steps far slower than the wall
    clock) as the observer's newest carriage stamp tells, or to the run's last tick, or
    until the graph made no step for that long once a node exited (which stalls it), for
    LINGER_STALL while all run."""

    def __init__(self, params: dict, observer, now: float, children: dict):
        self.seconds = params["safe_ramp"] + 0.3
        self.lockstep = params["mode"] == "lockstep"
        self.ticks = tick_count(params)
        self.observer = observer
        self.children = children
        self.started_at = self.stepped_at = now
        self.count = observer.count(PLANT_STATE)
        self.sim_start = self.sim_now = self.newest_stamp()

    def newest_stamp(self) -> float:
        stamp = self.observer.last_stamp(PLANT_STATE)
        return 0.0 if stamp is None else stamp.sec + stamp.nanosec * 1e-9

    def over(self, now: float) -> bool:
        if not self.lockstep:
            return now - self.started_at >= self.seconds
        count = self.observer.count(PLANT_STATE)
        if count != self.count:
            self.count, self.stepped_at, self.sim_now = count, now, self.newest_stamp()
        exited = any(child.poll() is not None for child in self.children.values())
        return (count >= self.ticks or self.sim_now - self.sim_start >= self.seconds
                or now - self.stepped_at >= (self.seconds if exited else LINGER_STALL))
