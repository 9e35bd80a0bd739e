"""An rclpy node that records every sample of some of the graph's topics, raw from the wire.

The runner uses it for its summary and `--series`, the probes of tests and benchmarks for
rates and latencies. It keeps serialized messages (no deserialisation on the hot path) with
their wall-clock arrival times, and decodes them once the run is over.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass
from typing import Iterable

import numpy as np
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from fad_msgs_py.codec import Malformed, decode_clock, decode_force, decode_joint_values
from fad_msgs_py.topics import (CLOCK, FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, PLANT_STATE,
                                RECORDING_QOS, TOPICS)

__all__ = ["Observer", "Series", "Tally", "RECORDED", "record_for"]

RECORDED = (PLANT_STATE, FORCE_SENSOR, MOTOR_FORCE, HUMAN_STATE)


@dataclass(frozen=True)
class Series:
    """Decoded samples per topic, in arrival order: stamps (ns), arrivals (ns), values."""

    stamps: dict[str, np.ndarray]
    arrivals: dict[str, np.ndarray]
    values: dict[str, np.ndarray]

    def counts(self) -> dict[str, int]:
        return {topic: int(s.size) for topic, s in self.stamps.items()}


class Tally:
    """What a counted topic keeps: how many samples, the first and the last arrival (ns),
    and the last sample; a reader that keeps every sample grew the runner of a realtime
    `--bag` run by 200 KiB a second (bench/soak.py)."""

    __slots__ = ("count", "first", "last", "blob")

    def __init__(self):
        self.count, self.first, self.last, self.blob = 0, None, None, None

    def add(self, blob: bytes) -> None:  # one argument: safe on the EventsExecutor
        self.last = time.time_ns()
        if self.first is None:
            self.first = self.last
        self.count += 1
        self.blob = blob


class Observer(Node):
    """Keeps every sample of `topics`, and of `counted` ones only a `Tally`."""

    def __init__(self, name: str = "fad_observer", topics: Iterable[str] = RECORDED,
                 counted: Iterable[str] = ()):
        super().__init__(name)
        self.raw: dict[str, list[bytes]] = {}
        self.arrivals: dict[str, list[int]] = {}
        self.tallies: dict[str, Tally] = {topic: Tally() for topic in counted}
        for topic in topics:
            self.raw[topic], self.arrivals[topic] = [], []
            self.create_subscription(TOPICS[topic], topic, self._recorder(topic), RECORDING_QOS,
                                     raw=True)
        for topic, tally in self.tallies.items():
            self.create_subscription(TOPICS[topic], topic, tally.add, RECORDING_QOS, raw=True)

    def _recorder(self, topic: str):
        blobs, arrivals = self.raw[topic], self.arrivals[topic]

        def record(blob: bytes) -> None:  # one argument: safe on the EventsExecutor
            arrivals.append(time.time_ns())
            blobs.append(blob)
        return record

    @property
    def topics(self) -> list[str]:
        return [*self.raw, *self.tallies]

    def count(self, topic: str) -> int:
        return self.tallies[topic].count if topic in self.tallies else len(self.raw[topic])

    def last_stamp(self, topic: str):
        """The header stamp of the newest sample of `topic`, or None."""
        blob = self.tallies[topic].blob if topic in self.tallies else \
            (self.raw[topic][-1] if self.raw[topic] else None)
        return None if blob is None else deserialize_message(blob, TOPICS[topic]).header.stamp

    def first_arrival(self, topic: str = PLANT_STATE) -> int | None:
        """Wall clock (ns) of the first sample of `topic`, or None."""
        if topic in self.tallies:
            return self.tallies[topic].first
        return self.arrivals[topic][0] if self.arrivals[topic] else None

    def active_seconds(self, topic: str = PLANT_STATE) -> float:
        """Wall time from the first to the last sample of `topic` (the run proper)."""
        if topic in self.tallies:
            tally = self.tallies[topic]
            return 0.0 if tally.first is None else (tally.last - tally.first) * 1e-9
        arrivals = self.arrivals[topic]
        return (arrivals[-1] - arrivals[0]) * 1e-9 if arrivals else 0.0

    def series(self) -> Series:
        """Decoded by the messages' fixed layouts (`fad_msgs_py.codec`): a 60 s realtime run
        holds 240000 samples, which `deserialize_message` took seconds to read."""
        stamps, values = {}, {}
        for topic, blobs in self.raw.items():
            if topic == CLOCK:  # the simulated time (s)
                stamps[topic] = np.array([decode_clock(b) for b in blobs], dtype=np.int64)
                values[topic] = stamps[topic] * 1e-9
                continue
            decode = decode_force if topic in (FORCE_SENSOR, MOTOR_FORCE) else \
                decode_joint_values  # position, velocity, effort of every joint, side by side
            decoded = _well_formed([_decoded(decode, b) for b in blobs])
            stamps[topic] = np.array([stamp for stamp, _ in decoded], dtype=np.int64)
            rows = [value for _, value in decoded]
            values[topic] = np.array(rows) if rows else (
                np.zeros(0) if decode is decode_force else np.zeros((0, 0)))
        arrivals = {t: np.array(a, dtype=np.int64) for t, a in self.arrivals.items()}
        return Series(stamps, arrivals, values)


def _decoded(decode, blob: bytes):
    """(stamp, value) of a sample, or None for bytes that are not its message."""
    try:
        return decode(blob)
    except Malformed:
        return None


def _well_formed(decoded: list) -> list:
    """The samples of the topic's own shape: a second writer's malformed ones (bytes that
    are not the message, a JointState with another number of joints) are refused by the
    nodes and left out here, where one had ended the runner's summary in a traceback."""
    samples = [d for d in decoded if d is not None]
    widths = Counter(np.size(value) for _, value in samples)
    if len(widths) <= 1:
        return samples
    width = widths.most_common(1)[0][0]
    return [d for d in samples if np.size(d[1]) == width]


def record_for(topic: str, seconds: float, name: str = "fad_probe",
               give_up: float = 60.0) -> Series:
    """Record `topic` in this process from its first sample for `seconds` of wall time."""
    from rclpy.experimental.events_executor import EventsExecutor
    from fad_ros.node_main import spin_for
    observer = Observer(name, [topic])
    executor = EventsExecutor()
    executor.add_node(observer)
    deadline = time.monotonic() + give_up
    try:
        while time.monotonic() < deadline and not (
                observer.count(topic) and observer.active_seconds(topic) >= seconds):
            spin_for(executor, 0.05)
        return observer.series()
    finally:
        executor.shutdown()
        observer.destroy_node()
