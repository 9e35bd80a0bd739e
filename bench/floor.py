"""The floor of the graph's topology: the same topics, types, QoS, executor and pipelining as
the node graph, and nothing else. Every graph figure in BENCHMARKS.md is also given as a
ratio to this, measured in the same run.

    python bench/floor.py run lockstep|realtime TICKS [--readers N]   # JSON: ticks/s, CPU s

Four roles, each a process of its own spinning rclpy's EventsExecutor on raw CDR bytes
(stamped blobs of the graph's own `fad_msgs_py.codec`): the plant publishes a JointState
and a WrenchStamped per tick, the human answers each force sample with a JointState
stamped a tick later, the controller answers each (state, force) pair with a WrenchStamped.
In lockstep the plant publishes state k + 1 once the answers to state k - 1 are in (two
ticks in flight, as `pipeline: 1`); in realtime a thread publishes on absolute 1 ms
deadlines and the answers are only counted. `--readers N` (0-2): N more processes each take
every sample of the four topics, as the runner's observer and the recorder do. Every role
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

LOOP_ROLES = ("plant", "human", "controller")
READERS = ("reader", "reader2")
PERIOD_NS = 1_000_000
SETTLE = 1.0  # s after every endpoint matched, before the first tick (as ping_pong.py)


def _blobs():
    from fad_msgs_py.codec import encode_force, encode_human_state, encode_plant_state
    from fad_msgs_py.conversions import FORCE_SENSOR_FRAME, MOTOR_FRAME
    return {"state": lambda k: encode_plant_state(k * PERIOD_NS, 0.1, 0.0, 229.6),
            "force": lambda k: encode_force(k * PERIOD_NS, 1.9, FORCE_SENSOR_FRAME),
            "hand": lambda k: encode_human_state(k * PERIOD_NS, 0.1, 0.0, 0.5, 0.1, 0.3, 1.9),
            "motor": lambda k: encode_force(k * PERIOD_NS, 229.6, MOTOR_FRAME)}


def _wait(executor, ready, what: str) -> None:
    deadline = time.monotonic() + 30.0
    while not ready():
        if time.monotonic() > deadline:
            sys.exit(f"floor: {what} never matched")
        executor.spin_once(timeout_sec=0.02)


def child(role: str, mode: str, ticks: int, readers: int) -> None:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.node import Node
    from fad_ros.node_main import spin_for
    from fad_msgs_py.codec import leading_time as stamp_of
    from fad_msgs_py.topics import (FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, PLANT_STATE,
                                    RECORDING_QOS, TOPICS, loop_publisher, loop_subscription)
    rclpy.init(args=[])
    node = Node(f"floor_{role}")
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
                    answered[0] += 1
                    if answered[0] >= ticks:
                        done.set()
                else:
                    mine.add(stamp)
            return on_sample
        loop_subscription(node, FORCE_SENSOR, pair(forces, states))
        loop_subscription(node, PLANT_STATE, pair(states, forces))
    else:
        plant = _plant(node, executor, mode, ticks, readers, blobs, done, publishers)
    try:
        while not done.is_set():
            spin_for(executor, 0.05)
        for publisher in publishers:
            publisher.wait_for_all_acked(Duration(seconds=10))
        if role == "plant":
            print(json.dumps(plant), flush=True)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def _plant(node, executor, mode, ticks, readers, blobs, done, publishers) -> dict:
    """Start the plant's ticks; the dict it returns gets `ticks_per_s` once all are answered."""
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

    def answers(inbox: set[int], ticks_later: int):
        """An answer stamped `ticks_later` after the state it answers goes to `inbox`."""
        def on_answer(blob: bytes) -> None:
            with lock:
                inbox.add(stamp_of(blob) // PERIOD_NS - ticks_later)
                if mode == "lockstep":
                    advance()
                elif len(motors) >= ticks and len(hands) >= ticks:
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
        return result

    def tick_thread() -> None:
        deadline = time.monotonic_ns()
        for k in range(ticks):
            wait = deadline - time.monotonic_ns()
            if wait > 0:
                time.sleep(wait * 1e-9)
            publish(k)
            deadline += PERIOD_NS
    threading.Thread(target=tick_thread, daemon=True).start()
    return result


def run(mode: str, ticks: int, readers: int) -> dict:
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
        [sys.executable, __file__, role, mode, str(ticks), str(readers)], env=env,
        stdout=subprocess.PIPE, text=True, preexec_fn=lambda: die_with_parent(signal.SIGKILL))
        for role in roles}
    cpu, out = {}, {}
    try:
        for role, process in children.items():
            _, status, usage = os.wait4(process.pid, 0)
            process.returncode = os.waitstatus_to_exitcode(status)
            out[role] = process.stdout.read()
            if process.returncode != 0:
                raise RuntimeError(f"floor {role} exited with code {process.returncode}")
            cpu[role] = usage.ru_utime + usage.ru_stime
    finally:
        for process in children.values():
            if process.returncode is None:
                process.send_signal(signal.SIGKILL)
                process.wait()
        folder.cleanup()
    return {"ticks_per_s": json.loads(out["plant"].strip().splitlines()[-1])["ticks_per_s"],
            "cpu_s": cpu}


def parsed(args: list[str]) -> tuple | None:
    """('run', mode, ticks, readers) or (role, mode, ticks, readers); None if neither."""
    try:
        if len(args) == 4 and args[0] in LOOP_ROLES + READERS:
            return args[0], args[1], int(args[2]), int(args[3])
        readers = int(args[4]) if len(args) == 5 and args[3] == "--readers" else \
            0 if len(args) == 3 else -1
        if args[0] == "run" and args[1] in ("lockstep", "realtime") and int(args[2]) > 2 \
                and 0 <= readers <= len(READERS):
            return "run", args[1], int(args[2]), readers
    except (ValueError, IndexError):
        pass
    return None


if __name__ == "__main__":
    command = parsed(sys.argv[1:])
    if command is None:
        print(f"floor.py: usage: run lockstep|realtime TICKS [--readers 0-{len(READERS)}], "
              "TICKS an integer > 2", file=sys.stderr)
        sys.exit(2)
    if command[0] == "run":
        print(json.dumps(run(*command[1:])))
    else:
        child(*command)
