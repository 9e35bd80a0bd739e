"""An rclpy node that records every sample of the graph's data topics, raw from the wire.

The runner uses it for its summary and `--series`; it takes serialized messages (no
deserialisation on the hot path) and decodes them once the run is over.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from fad_msgs_py.conversions import force_of, stamp_ns
from fad_msgs_py.topics import (DATA_QOS, FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, PLANT_STATE,
                                TOPICS)

__all__ = ["Observer", "Series"]

RECORDED = (PLANT_STATE, FORCE_SENSOR, MOTOR_FORCE, HUMAN_STATE)


@dataclass(frozen=True)
class Series:
    """Decoded samples per topic: stamps (ns) and values, in arrival order."""

    stamps: dict[str, np.ndarray]
    values: dict[str, np.ndarray]

    def counts(self) -> dict[str, int]:
        return {topic: int(s.size) for topic, s in self.stamps.items()}


class Observer(Node):
    def __init__(self, name: str = "fad_observer"):
        super().__init__(name)
        self.raw: dict[str, list[bytes]] = {topic: [] for topic in RECORDED}
        self.first_arrival: float | None = None  # monotonic seconds, first /fad/plant sample
        self.last_arrival: float | None = None
        for topic in RECORDED:
            callback = self._on_plant_state if topic == PLANT_STATE else self.raw[topic].append
            self.create_subscription(TOPICS[topic], topic, callback, DATA_QOS, raw=True)

    def _on_plant_state(self, blob: bytes) -> None:
        self.raw[PLANT_STATE].append(blob)
        self.last_arrival = time.monotonic()
        if self.first_arrival is None:
            self.first_arrival = self.last_arrival

    def active_seconds(self) -> float:
        """Wall time from the first to the last plant sample (the run proper)."""
        if self.first_arrival is None:
            return 0.0
        return self.last_arrival - self.first_arrival

    def count(self, topic: str) -> int:
        return len(self.raw[topic])

    def series(self) -> Series:
        stamps, values = {}, {}
        for topic, blobs in self.raw.items():
            messages = [deserialize_message(b, TOPICS[topic]) for b in blobs]
            stamps[topic] = np.array([stamp_ns(m.header.stamp) for m in messages], dtype=np.int64)
            if topic in (FORCE_SENSOR, MOTOR_FORCE):
                values[topic] = np.array([force_of(m) for m in messages])
            else:  # position, velocity, effort of every joint, side by side
                rows = [list(m.position) + list(m.velocity) + list(m.effort) for m in messages]
                values[topic] = np.array(rows) if rows else np.zeros((0, 0))
        return Series(stamps, values)
