"""The bare rclpy baseline: a JointState ping-pong between two processes.

    python bench/ping_pong.py pong QOS KIND        # echoes every message back
    python bench/ping_pong.py ping QOS KIND SECONDS  # prints round trips per second (JSON)

QOS: reliable5000 (the graph's DATA_QOS), reliable100 or besteffort1; KIND: typed or raw
(serialized bytes in and out, as the graph's nodes use them). Both sides spin rclpy's
EventsExecutor, as the nodes do. Every graph figure in BENCHMARKS.md is also given as a
ratio to this, measured in the same run.
"""

from __future__ import annotations

import json
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

QOS = {
    "reliable5000": QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                               reliability=ReliabilityPolicy.RELIABLE),
    "reliable100": QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                              reliability=ReliabilityPolicy.RELIABLE),
    "besteffort1": QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                              reliability=ReliabilityPolicy.BEST_EFFORT),
}
SAMPLE = JointState(name=["carriage"], position=[0.1], velocity=[0.2], effort=[0.3])


def main(role: str, qos_name: str, kind: str, seconds: float = 0.0) -> None:
    rclpy.init()
    node = Node(f"fad_{role}")
    qos, raw = QOS[qos_name], kind == "raw"
    outgoing, incoming = ("/bench/ping", "/bench/pong") if role == "ping" else \
        ("/bench/pong", "/bench/ping")
    publisher = node.create_publisher(JointState, outgoing, qos)
    replies = [0]
    if role == "pong":
        node.create_subscription(JointState, incoming, publisher.publish, qos, raw=raw)
    else:
        node.create_subscription(JointState, incoming,
                                 lambda _: replies.__setitem__(0, replies[0] + 1), qos, raw=raw)
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        if role == "pong":  # spin_once: EventsExecutor.spin() busy-waited here, unmatched
            try:
                while rclpy.ok():
                    executor.spin_once(timeout_sec=0.1)
            except (KeyboardInterrupt, ExternalShutdownException):
                pass
            return
        message = serialize_message(SAMPLE) if raw else SAMPLE
        deadline = time.monotonic() + 30.0
        while publisher.get_subscription_count() < 1 or \
                node.count_publishers(incoming) < 1:
            if time.monotonic() > deadline:
                sys.exit("ping: the pong process never appeared")
            executor.spin_once(timeout_sec=0.05)
        time.sleep(1.0)  # let both ends finish matching

        def round_trips(window: float) -> float:
            start, sent = time.monotonic(), 0
            while time.monotonic() - start < window:
                expected = replies[0] + 1
                publisher.publish(message)
                sent += 1
                give_up = time.monotonic() + 1.0
                while replies[0] < expected and time.monotonic() < give_up:
                    executor.spin_once(timeout_sec=0.01)
            return sent / (time.monotonic() - start)

        round_trips(0.5)  # warm up
        print(json.dumps({"qos": qos_name, "kind": kind,
                          "round_trips_per_s": round(round_trips(seconds), 1)}))
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def parsed(args: list[str]) -> tuple | None:
    """(role, qos, kind[, seconds]) from the command line; None if it is not one."""
    if len(args) < 3 or args[1] not in QOS or args[2] not in ("typed", "raw"):
        return None
    if args[0] == "pong" and len(args) == 3:
        return tuple(args)
    try:
        return (*args[:3], float(args[3])) if args[0] == "ping" and len(args) == 4 \
            and float(args[3]) > 0 else None
    except ValueError:
        return None


if __name__ == "__main__":
    command = parsed(sys.argv[1:])
    if command is None:
        print(f"ping_pong.py: usage: pong|ping {'|'.join(QOS)} typed|raw, and ping's "
              "SECONDS > 0", file=sys.stderr)
        sys.exit(2)
    main(*command)
