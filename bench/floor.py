"""The floor of the graph's topology: the same topics, types, QoS, executor and pipelining as
the node graph, and nothing else. Every graph figure in BENCHMARKS.md is also given as a
ratio to this, measured in the same run.

    python bench/floor.py run lockstep|realtime TICKS [--readers N] [--fifo P]
                                                # JSON: ticks/s, CPU s; realtime: timing

Four roles, each a process of its own spinning rclpy's EventsExecutor on raw CDR bytes
(stamped blobs of the graph's own `fad_msgs_py.codec`): the plant publishes a JointState
and a WrenchStamped per tick, the human answers each force sample with a JointState
stamped a tick later, the controller answers each (state, force) pair with a WrenchStamped.
In lockstep the plant publishes state k + 1 once the answers to state k - 1 are in (two
ticks in flight, as `pipeline: 1`); in realtime a thread publishes on absolute 1 ms
deadlines, and the plant measures what the graph's plant watches (tick lateness, late
answers, the longest silence of an answer topic: RealtimeTiming); `--fifo P` puts the loop
roles in SCHED_FIFO P once samples flow, as the graph's `realtime_priority`. `--readers N`
(0-2): N more processes each take every sample of the four topics, as the runner's
observer and the recorder do. Every role
gets the Fast DDS profile the runner gives the graph's processes in the mode (UDP only,
fad_runner/processes.py). No physics, no checks, no health.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

LOOP_ROLES = ("plant", "human", "controller")
READERS = ("reader", "reader2")
PERIOD_NS = 1_000_000
SETTLE = 1.0  # s after every endpoint matched, before the first tick (as ping_pong.py)
GIVE_UP = 60.0  # s beyond the ticks' own time after which a role stops waiting
# s a role may take to tear down once its figures are out: Fast DDS 2.14.5 can livelock in
# `destroy_node` (docs/faults.md), and a controller spun there for minutes
TEARDOWN_WAIT = 10.0


def _blobs():
    from fad_msgs_py.codec import encode_force, encode_human_state, encode_plant_state
    from fad_msgs_py.conversions import FORCE_SENSOR_FRAME, MOTOR_FRAME
    return {"state": lambda k: encode_plant_state(k * PERIOD_NS, 0.1, 0.0, 229.6),
            "force": lambda k: encode_force(k * PERIOD_NS, 1.9, FORCE_SENSOR_FRAME),
            "hand": lambda k: encode_human_state(k * PERIOD_NS, 0.1, 0.0, 0.5, 0.1, 0.3, 1.9),
            "motor": lambda k: encode_force(k * PERIOD_NS, 229.6, MOTOR_FRAME)}


class RealtimeTiming:
    """What the graph's plant watches, on the floor: how late each tick started, answers
    that came too late for the step that needs them (state k's answers by tick k + 2, as
    `pipeline: 1`), and the longest silence of each answer topic (the graph goes to its
    safe state after STALE_NS)."""

    STALE_NS = 20_000_000  # the graph's default stale_timeout

    def __init__(self):
        self.start = 0
        self.lateness_ns: list[int] = []
        self.late = 0
        self.last = {True: None, False: None}  # motor command, hand position: last receipt
        self.longest_silence_ns = 0
        self.silences_over_stale = 0

    def answered(self, motor: bool, tick: int) -> None:
        now = time.monotonic_ns()
        self.late += now > self.start + (tick + 2) * PERIOD_NS
        if self.last[motor] is not None:
            silence = now - self.last[motor]
            self.longest_silence_ns = max(self.longest_silence_ns, silence)
            self.silences_over_stale += silence > self.STALE_NS
        self.last[motor] = now

    def summary(self, ticks: int) -> dict:
        lateness = sorted(self.lateness_ns)
        return {"tick_lateness_p99_us": round(lateness[int(0.99 * (ticks - 1))] / 1e3, 1),
                "tick_lateness_max_us": round(lateness[-1] / 1e3, 1),
                "late_answers_percent": round(100.0 * self.late / (2 * ticks), 3),
                "longest_answer_silence_ms": round(self.longest_silence_ns / 1e6, 2),
                "silences_over_stale_timeout": self.silences_over_stale}


def _wait(executor, ready, what: str) -> None:
    deadline = time.monotonic() + 30.0
    while not ready():
        if time.monotonic() > deadline:
            sys.exit(f"floor: {what} never matched")
        executor.spin_once(timeout_sec=0.02)


def child(role: str, mode: str, ticks: int, readers: int, fifo: int) -> None:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.node import Node
    from fad_ros.node_main import spin_for
    from fad_ros.realtime import raise_priority
    from fad_msgs_py.codec import leading_time as stamp_of
    from fad_msgs_py.topics import (FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, PLANT_STATE,
                                    RECORDING_QOS, TOPICS, loop_publisher, loop_subscription)
    rclpy.init(args=[])
    node = Node(f"floor_{role}")
    node.params = {"mode": mode}  # the graph's QoS for the mode (`loop_publisher`)
    executor = EventsExecutor()
    executor.add_node(node)
    blobs = _blobs()
    done = threading.Event()
    publishers = []
    if role in READERS:
        counts = dict.fromkeys((PLANT_STATE, FORCE_SENSOR, MOTOR_FORCE, HUMAN_STATE), 0)
        kept: list = []

        def reader(topic):
            def take(blob: bytes) -> None:
                kept.append((time.time_ns(), blob))
                counts[topic] += 1
                if min(counts.values()) >= ticks:
                    done.set()
            return take
        for topic in counts:
            node.create_subscription(TOPICS[topic], topic, reader(topic), RECORDING_QOS,
                                     raw=True)
    elif role == "human":
        hand = loop_publisher(node, HUMAN_STATE)
        publishers.append(hand)
        _wait(executor, lambda: hand.get_subscription_count() >= 1 + readers, "the human")
        answered = [0]

        def on_force(blob: bytes) -> None:
            hand.publish(blobs["hand"](stamp_of(blob) // PERIOD_NS + 1))
            if answered[0] == 0 and mode == "realtime":  # as the graph: once samples flow
                raise_priority(fifo, whole_process=True)
            answered[0] += 1
            if answered[0] >= ticks:
                done.set()
        loop_subscription(node, FORCE_SENSOR, on_force)
    elif role == "controller":
        motor = loop_publisher(node, MOTOR_FORCE)
        publishers.append(motor)
        _wait(executor, lambda: motor.get_subscription_count() >= 1 + readers,
              "the controller")
        forces: set[int] = set()
        states: set[int] = set()
        answered = [0]

        def pair(mine: set[int], other: set[int]):
            def on_sample(blob: bytes) -> None:
                stamp = stamp_of(blob)
                if stamp in other:
                    other.discard(stamp)
                    motor.publish(blobs["motor"](stamp // PERIOD_NS))
                    if answered[0] == 0 and mode == "realtime":
                        raise_priority(fifo, whole_process=True)
                    answered[0] += 1
                    if answered[0] >= ticks:
                        done.set()
                else:
                    mine.add(stamp)
            return on_sample
        loop_subscription(node, FORCE_SENSOR, pair(forces, states))
        loop_subscription(node, PLANT_STATE, pair(states, forces))
    else:
        plant, gave_up = _plant(node, executor, mode, ticks, readers, blobs, done, publishers,
                                fifo)
    # a starved reader loses what its writers' history (depth 5000) no longer holds, and its
    # peers then wait forever: give up in time and say what was missing
    give_up = time.monotonic() + GIVE_UP + ticks * PERIOD_NS * 1e-9
    try:
        while not done.is_set() and time.monotonic() < give_up:
            spin_for(executor, 0.05)
        for publisher in publishers:
            publisher.wait_for_all_acked(Duration(seconds=10))
        if role == "plant":
            figures = plant if done.is_set() else gave_up()
        elif role in READERS:
            figures = {"missing": len(counts) * ticks - sum(counts.values())}
        else:
            figures = {}
        times = os.times()  # the work's CPU, not the teardown's (TEARDOWN_WAIT)
        print(json.dumps({**figures, "cpu_s": round(times.user + times.system, 3)}), flush=True)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def _plant(node, executor, mode, ticks, readers, blobs, done, publishers,
           fifo: int) -> tuple[dict, Callable[[], dict]]:
    """Start the plant's ticks: (a dict that gets `ticks_per_s` once all are answered, what
    to say instead if they never are)."""
    from fad_msgs_py.codec import leading_time as stamp_of
    from fad_msgs_py.topics import (FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, PLANT_STATE,
                                    loop_publisher, loop_subscription)
    state = loop_publisher(node, PLANT_STATE)
    force = loop_publisher(node, FORCE_SENSOR)
    publishers += [state, force]
    motors: set[int] = set()
    hands: set[int] = set()
    lock = threading.Lock()
    sent = [0]  # states published
    start = [0.0]
    result: dict = {}

    def publish(k: int) -> None:
        state.publish(blobs["state"](k))
        force.publish(blobs["force"](k))

    def finished() -> None:
        result["ticks_per_s"] = round((ticks - 1) / (time.monotonic() - start[0]), 1)
        done.set()

    def gave_up() -> dict:
        with lock:
            missing = {"answers_missing": 2 * ticks - len(motors) - len(hands)}
            return {**timing.summary(ticks), **missing} if mode == "realtime" else missing

    def advance() -> None:  # lockstep: state k + 1 once state k - 1 is answered
        while sent[0] < ticks:
            answered = sent[0] - 2
            if answered >= 0 and not (answered in motors and answered + 1 in hands):
                return
            motors.discard(answered)
            hands.discard(answered + 1)
            publish(sent[0])
            sent[0] += 1
        if sent[0] - 2 in motors and sent[0] - 1 in hands:
            finished()

    timing = RealtimeTiming()

    def answers(inbox: set[int], ticks_later: int):
        """An answer stamped `ticks_later` after the state it answers goes to `inbox`."""
        def on_answer(blob: bytes) -> None:
            with lock:
                tick = stamp_of(blob) // PERIOD_NS - ticks_later
                inbox.add(tick)
                if mode == "realtime":
                    timing.answered(inbox is motors, tick)
                if mode == "lockstep":
                    advance()
                elif len(motors) >= ticks and len(hands) >= ticks:
                    result.update(timing.summary(ticks))
                    finished()
        return on_answer

    motor = loop_subscription(node, MOTOR_FORCE, answers(motors, 0))
    hand = loop_subscription(node, HUMAN_STATE, answers(hands, 1))
    _wait(executor, lambda: force.get_subscription_count() >= 2 + readers
          and state.get_subscription_count() >= 1 + readers
          and motor.get_publisher_count() >= 1 and hand.get_publisher_count() >= 1,
          "the plant's peers")
    deadline = time.monotonic() + SETTLE
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
    start[0] = time.monotonic()
    if mode == "lockstep":
        with lock:
            advance()
        return result, gave_up

    def tick_thread() -> None:
        deadline = timing.start = time.monotonic_ns()
        for k in range(ticks):
            wait = deadline - time.monotonic_ns()
            if wait > 0:
                time.sleep(wait * 1e-9)
            timing.lateness_ns[k] = time.monotonic_ns() - deadline
            publish(k)
            deadline += PERIOD_NS
    from fad_ros.realtime import raise_priority
    timing.lateness_ns = [0] * ticks
    raise_priority(fifo, whole_process=True)
    threading.Thread(target=tick_thread, daemon=True).start()
    return result, gave_up


def run(mode: str, ticks: int, readers: int, fifo: int = 0) -> dict:
    """Start the roles, wait for them; {ticks_per_s, cpu_s: {role: user + system s}}."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    for variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(variable, "1")
    roles = LOOP_ROLES + READERS[:readers]
    from fad_ros.node_main import die_with_parent
    from fad_runner.processes import fast_dds_env
    folder = tempfile.TemporaryDirectory(prefix="fad_floor_")
    # the transports and profile the runner gives the graph's processes in this mode
    env = fast_dds_env(env, "plant", mode == "lockstep", Path(folder.name))
    children = {role: subprocess.Popen(  # killed with this driver, whatever ends it
        [sys.executable, __file__, role, mode, str(ticks), str(readers), str(fifo)],
        env=env,
        stdout=subprocess.PIPE, text=True, preexec_fn=lambda: die_with_parent(signal.SIGKILL))
        for role in roles}
    last = {}
    try:
        for role, process in children.items():
            for line in process.stdout:  # its figures come once its work is done
                if line.startswith("{"):
                    last[role] = json.loads(line)
                    break
            else:
                process.wait()
                raise RuntimeError(f"floor {role} exited with code {process.returncode} "
                                   "before its figures")
        for role, process in children.items():
            try:
                process.wait(timeout=TEARDOWN_WAIT)
            except subprocess.TimeoutExpired:
                print(f"floor.py: {role} still tearing down after {TEARDOWN_WAIT:g} s "
                      "(its figures are in): killed", file=sys.stderr)
    finally:
        for process in children.values():
            if process.returncode is None:
                process.send_signal(signal.SIGKILL)
                process.wait()
        folder.cleanup()
    # the plant's figures: ticks/s (or what never came), in realtime its timing; the readers'
    # losses
    cpu = {role: figures.pop("cpu_s") for role, figures in last.items()}
    return {**last["plant"], "cpu_s": cpu,
            "readers_missing": {role: last[role]["missing"] for role in READERS if role in last}}


def parsed(args: list[str]) -> tuple | None:
    """('run', mode, ticks, readers, fifo) or (role, mode, ticks, readers, fifo); None if
    neither. A run's options: `--readers N`, `--fifo P`, each at most once."""
    try:
        if len(args) == 5 and args[0] in LOOP_ROLES + READERS:
            return args[0], args[1], int(args[2]), int(args[3]), int(args[4])
        pairs = list(zip(args[3::2], (int(value) for value in args[4::2])))
        options = dict(pairs)
        readers, fifo = options.pop("--readers", 0), options.pop("--fifo", 0)
        if args[0] == "run" and args[1] in ("lockstep", "realtime") and int(args[2]) > 2 \
                and not options and len(args) == 3 + 2 * len(pairs) \
                and len(dict(pairs)) == len(pairs) and 0 <= readers <= len(READERS) \
                and 0 <= fifo <= 99:
            return "run", args[1], int(args[2]), readers, fifo
    except (ValueError, IndexError):
        pass
    return None


if __name__ == "__main__":
    command = parsed(sys.argv[1:])
    if command is None:
        print(f"floor.py: usage: run lockstep|realtime TICKS [--readers 0-{len(READERS)}] "
              "[--fifo 0-99], TICKS an integer > 2", file=sys.stderr)
        sys.exit(2)
    if command[0] == "run":
        print(json.dumps(run(*command[1:])))
    else:
        child(*command)
