"""`fad-analysis play`: a recorded bag back onto its topics, as `ros2 bag play` would.

Each message is published as the bytes recorded (raw CDR), with the topic's QoS from
fad_msgs_py, at its log time scaled by `rate`: simulated time for a lockstep bag (its log
time is the run's /clock), the wall clock of the recording for a realtime one.
"""

from __future__ import annotations

import importlib
import time
from pathlib import Path
from typing import Callable, Iterable

from fad_analysis.bag.report import BagError, bag_messages
from fad_msgs_py.topics import TOPICS, qos_of, ros_type_name

__all__ = ["play", "MAX_RATE", "READERS_WAIT"]

MAX_RATE = 1000.0  # fastest replay, times the recorded pace
READERS_WAIT = 30.0  # s `--wait-for-readers` waits for a reader on every topic played


def message_class(type_name: str):
    """The Python class of 'pkg/msg/Type': fad's own topics' types, else an import of it."""
    for msg_type in TOPICS.values():
        if ros_type_name(msg_type) == type_name:
            return msg_type
    package, _, name = type_name.partition("/msg/")
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError, ValueError):
        return None


def play(path: str | Path, rate: float = 1.0, topics: Iterable[str] | None = None,
         wait_for_readers: bool = False, warn: Callable[[str], None] = print) -> dict:
    """Replay the bag; what was played (counts per topic, seconds, pace)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from fad_ros.node_main import deliver

    types: dict[str, str] = {}
    problems: list[str] = []
    wanted = None if topics is None else set(topics)
    messages = sorted(((stamp, topic, data) for topic, stamp, data
                       in bag_messages(path, types, problems)
                       if wanted is None or topic in wanted), key=lambda m: m[0])
    for problem in problems:
        warn(f"warning: {problem}")
    if wanted is not None and wanted - set(types):
        raise BagError(f"{path} has no topic {', '.join(sorted(wanted - set(types)))} "
                       f"(it has {', '.join(sorted(types))})")
    classes = {topic: message_class(types[topic]) for topic in {m[1] for m in messages}}
    for topic in sorted(t for t, cls in classes.items() if cls is None):
        warn(f"warning: {topic} not played: no Python message type {types[topic]} here")
    messages = [m for m in messages if classes[m[1]] is not None]
    if not messages:
        raise BagError(f"{path} holds no message to play")
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("fad_player")
    try:
        publishers = {topic: node.create_publisher(cls, topic, qos_of(topic))
                      for topic, cls in classes.items() if cls is not None}
        if wait_for_readers:
            _wait_for_readers(publishers)
        counts = {topic: 0 for topic in publishers}
        first = messages[0][0]
        start = time.monotonic()
        for stamp, topic, data in messages:
            delay = start + (stamp - first) * 1e-9 / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            publishers[topic].publish(data)
            counts[topic] += 1
        took = time.monotonic() - start
        deliver([node])  # the readers acknowledge the last samples before we go
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    span = (messages[-1][0] - first) * 1e-9
    return {"bag": str(path), "played": counts, "log_span_seconds": round(span, 6),
            "seconds": round(took, 3), "pace": round(span / took, 3) if took > 0 else None,
            "rate": rate, "problems": problems}


def _wait_for_readers(publishers: dict) -> None:
    deadline = time.monotonic() + READERS_WAIT
    while True:
        unread = sorted(t for t, p in publishers.items() if p.get_subscription_count() < 1)
        if not unread:
            return
        if time.monotonic() > deadline:
            raise BagError(f"no reader on {', '.join(unread)} after {READERS_WAIT:g} s "
                           "(--wait-for-readers)")
        time.sleep(0.05)
