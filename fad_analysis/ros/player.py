"""`fad-analysis play`: a recorded bag back onto its topics, as `ros2 bag play` would.

Each message is published as the bytes recorded (raw CDR), with the QoS the bag recorded
as offered on its topic (fad_msgs_py's for a topic whose bag says none), at its log time
scaled by `rate`: simulated time for a lockstep bag (each tick's sim time), the wall clock
of the recording for a realtime one.
"""

from __future__ import annotations

import gc
import importlib
import itertools
import time
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from fad_analysis.bag.log_order import LogOrder
from fad_analysis.bag.report import BagError
from fad_msgs_py.topics import CLOCK, NODE_NAMES, TOPICS, qos_of, ros_type_name

__all__ = ["play", "READERS_WAIT"]

READERS_WAIT = 30.0  # s `--wait-for-readers` waits for a reader on every topic played
# s more once every topic has one: our writer sees a reader before that reader has matched
# our writer, and a volatile reader drops what is sent in between (on the loaded CI
# machine: 272 of 400 lost to a reader that matched 70 ms late; with 1 s more, one reader
# matched over 1.1 s late and got 0 of 400)
READERS_SETTLE = 2.5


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
         wait_for_readers: bool = False, warn: Callable[[str], None] = print,
         start_offset: float = 0.0, loop: bool = False, remap: dict[str, str] | None = None,
         clock_hz: float = 0.0, progress: Callable[[str], None] | None = None) -> dict:
    """Replay the bag; what was played (counts per topic, seconds, pace).

    `start_offset` s of log time are skipped; `loop` plays again until interrupted;
    `remap` publishes a topic under another name; `clock_hz` > 0 also publishes /clock at
    that rate from the bag's log time (for `use_sim_time` nodes; a lockstep bag carries
    its own /clock, played as recorded)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock

    from fad_msgs_py.codec import encode_clock
    from fad_ros.node_main import deliver

    order = LogOrder(path)  # in log-time order without holding the bag (see log_order)
    wanted = None if topics is None else set(topics)
    first_pass = order.messages()
    head = next(first_pass, None)  # read first: it brings the summaries' types and channels
    known_problems = len(order.problems)
    for problem in order.problems:
        warn(f"warning: {problem}")
    for name, topics_named in (("topic", wanted), ("remapped topic", set(remap or ()))):
        unknown = (topics_named or set()) - set(order.types)
        if unknown:
            raise BagError(f"{path} has no {name} {', '.join(sorted(unknown))} "
                           f"(it has {', '.join(sorted(order.types))})")
    classes = {topic: message_class(order.types[topic]) for topic in order.topics
               if wanted is None or topic in wanted}
    for topic in sorted(t for t, cls in classes.items() if cls is None):
        warn(f"warning: {topic} not played: no Python message type {order.types[topic]} here")
    if clock_hz > 0 and CLOCK in classes:
        raise BagError(f"{path} has its own {CLOCK} (a lockstep bag): --clock would publish "
                       "a second one; leave --clock out")
    first_pass = itertools.chain([head] if head else [], first_pass)
    asked = next((m for m in first_pass if wanted is None or m[1] in wanted), None)
    # --start-offset counts from the first message of the topics asked for
    begin = 0 if asked is None else asked[0] + int(round(start_offset * 1e9))

    def playable(messages):
        return (m for m in messages if m[0] >= begin and classes.get(m[1]) is not None)
    first_round = playable(itertools.chain([asked] if asked else [], first_pass))
    first = next(first_round, None)
    if first is None:
        raise BagError(f"{path} holds no message to play"
                       + (f" after --start-offset {start_offset:g} s" if start_offset else ""))
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(NODE_NAMES["player"])
    counts = {topic: 0 for topic in classes if classes[topic] is not None}
    took, rounds, last = 0.0, 0, first[0]
    lateness = LatenessHistogram()  # s past each message's time, first round
    try:
        publishers = {topic: node.create_publisher(
                          cls, (remap or {}).get(topic, topic),
                          recorded_qos(order.metadata.get(topic, {})) or qos_of(topic))
                      for topic, cls in classes.items() if cls is not None}
        clock = node.create_publisher(Clock, CLOCK, qos_of(CLOCK)) if clock_hz > 0 else None
        if wait_for_readers:
            _wait_for_readers(publishers)
        # a full collection would stop the replay mid-way: what lives now is frozen out of
        # the collector's sight (as run_nodes does for a node)
        gc.collect()
        gc.freeze()
        start = time.monotonic()
        end_s = ((order.end_ns or first[0]) - first[0]) * 1e-9
        try:
            messages = itertools.chain([first], first_round)
            while True:
                started = time.monotonic()
                next_tick = first[0]
                for index, (stamp, topic, data) in enumerate(messages):
                    due = started + (stamp - first[0]) * 1e-9 / rate
                    delay = due - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    if not rounds:
                        lateness.add(time.monotonic() - due)
                    while clock is not None and next_tick <= stamp:
                        clock.publish(encode_clock(next_tick))
                        next_tick += int(1e9 / clock_hz)
                    publishers[topic].publish(data)
                    counts[topic] += 1
                    last = stamp
                    if progress is not None and index % 1000 == 0:
                        progress(f"played {(stamp - first[0]) * 1e-9:.1f} of {end_s:.1f} s")
                rounds += 1
                if not loop:
                    break
                messages = playable(order.messages())
        finally:
            took = time.monotonic() - start
            gc.unfreeze()  # play() may be called again in this process
            deliver([node])  # the readers acknowledge the last samples before we go
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    for problem in order.problems[known_problems:]:
        warn(f"warning: {problem}")
    span = (last - first[0]) * 1e-9 * rounds
    return {"bag": str(path), "played": counts, "log_span_seconds": round(span, 6),
            "seconds": round(took, 3), "pace": round(span / took, 3) if took > 0 else None,
            "rate": rate, "rounds": rounds, "problems": order.problems,
            # how late each message of the first round went out against its time in the
            # bag scaled by `rate` (publish call start; a reader sees the transport on top)
            "lateness_us": lateness.percentiles_us(),
            # messages held at once to play in log-time order (the whole bag: no summary)
            "held_most": order.most_held}


class LatenessHistogram:
    """Lateness percentiles in fixed memory: 1 us bins to 100 ms, 1 ms bins to 100 s."""
    FINE_S, COARSE_S = 1e-6, 1e-3
    FINE_BINS = COARSE_BINS = 100_000

    def __init__(self):
        self.fine = np.zeros(self.FINE_BINS, dtype=np.int64)
        self.coarse = np.zeros(self.COARSE_BINS, dtype=np.int64)
        self.most = 0.0

    def add(self, seconds: float) -> None:
        seconds = max(seconds, 0.0)
        self.most = max(self.most, seconds)
        fine = int(seconds / self.FINE_S)
        if fine < self.FINE_BINS:
            self.fine[fine] += 1
        else:
            self.coarse[min(int(seconds / self.COARSE_S), self.COARSE_BINS - 1)] += 1

    def percentiles_us(self) -> dict[str, float | None]:
        """p50 and p99 to their bin's lower edge (1 us, or 1 ms past 100 ms); max exact."""
        counts = np.concatenate([self.fine, self.coarse])
        edges_us = np.concatenate([np.arange(self.FINE_BINS) * (self.FINE_S * 1e6),
                                   np.arange(self.COARSE_BINS) * (self.COARSE_S * 1e6)])
        total = int(counts.sum())
        if not total:
            return {"p50": None, "p99": None, "max": None}
        ranks = np.cumsum(counts)
        at = {key: round(float(edges_us[np.searchsorted(ranks, int(q / 100 * (total - 1))
                                                        + 1)]), 1)
              for key, q in (("p50", 50), ("p99", 99))}
        return {**at, "max": round(self.most * 1e6, 1)}


def recorded_qos(channel_metadata: dict[str, str]):
    """The first QoS profile a bag recorded as offered on a topic (rosbag2's
    `offered_qos_profiles`, YAML) as rclpy's QoSProfile: history, depth, reliability and
    durability, as `ros2 bag play` adapts them; None where the bag says none or nonsense."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from fad_msgs_py.safe_yaml import load_text
    try:
        profiles = load_text(channel_metadata.get("offered_qos_profiles", "") or "[]")
        first = profiles[0] if isinstance(profiles, list) and profiles else None
        if not isinstance(first, dict):
            return None
        history = {"keep_last": HistoryPolicy.KEEP_LAST, "keep_all": HistoryPolicy.KEEP_ALL,
                   1: HistoryPolicy.KEEP_LAST, 2: HistoryPolicy.KEEP_ALL}[first["history"]]
        reliability = {"reliable": ReliabilityPolicy.RELIABLE, 1: ReliabilityPolicy.RELIABLE,
                       "best_effort": ReliabilityPolicy.BEST_EFFORT,
                       2: ReliabilityPolicy.BEST_EFFORT}[first["reliability"]]
        durability = {"volatile": DurabilityPolicy.VOLATILE, 2: DurabilityPolicy.VOLATILE,
                      "transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
                      1: DurabilityPolicy.TRANSIENT_LOCAL}[first["durability"]]
        depth = int(first.get("depth", 1))
        if not 0 <= depth <= 1_000_000:
            return None
        return QoSProfile(history=history, depth=max(depth, 1), reliability=reliability,
                          durability=durability)
    except Exception:  # noqa: BLE001 - a foreign bag's text: any shape, any value
        return None


def _wait_for_readers(publishers: dict) -> None:
    deadline = time.monotonic() + READERS_WAIT
    while True:
        unread = sorted(t for t, p in publishers.items() if p.get_subscription_count() < 1)
        if not unread:
            time.sleep(READERS_SETTLE)
            return
        if time.monotonic() > deadline:
            raise BagError(f"no reader on {', '.join(unread)} after {READERS_WAIT:g} s "
                           "(--wait-for-readers)")
        time.sleep(0.05)
