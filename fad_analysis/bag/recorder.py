"""A rosbag2 bag (MCAP storage, ros2msg schemas, CDR, zstd chunks) written off the hot path.

rosbags' rosbag2 Writer writes what Jazzy's own recorder writes: metadata.yaml version 9
with `offered_qos_profiles` as a list, and `<bag>/<bag>.mcap` with the `ros2` profile, here
through `mcap_storage` (chunk CRCs, rosbag2's channel metadata). A
writer thread takes serialized messages from a queue, so that a subscription callback only
appends bytes and lockstep never waits for the disk.
"""

from __future__ import annotations

import queue
import threading
from pathlib import Path
from typing import Mapping

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.typesys import Stores, get_typestore

from fad_analysis.bag.mcap_storage import BagWriter

__all__ = ["BagRecorder", "qos_profile", "PARAMS_FILE"]

#: Beside metadata.yaml: the parameters a run started with, readable even if it is killed.
PARAMS_FILE = "fad_params.json"

_INFINITE = QosTime(sec=9223372036, nsec=854775807)  # how rosbag2 writes "no deadline"


def qos_profile(depth: int, reliable: bool = True) -> Qos:
    return Qos(QosHistory.KEEP_LAST, depth,
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.VOLATILE, _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC,
               _INFINITE, False)


class BagRecorder:
    """Record `topics` (name -> (ROS type name like 'sensor_msgs/msg/JointState', Qos))."""

    def __init__(self, path: str | Path, topics: Mapping[str, tuple[str, Qos]],
                 custom_data: Mapping[str, str] = ()):
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"bag {self.path} exists already; pick a new path")
        store = get_typestore(Stores.ROS2_JAZZY)
        self.writer = BagWriter(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for key, value in dict(custom_data).items():
            self.writer.set_custom_data(key, value)
        self.writer.open()
        if "fad_params" in dict(custom_data):
            (self.path / PARAMS_FILE).write_text(dict(custom_data)["fad_params"])
        self.connections = {
            topic: self.writer.add_connection(topic, msgtype, typestore=store,
                                              offered_qos_profiles=[qos])
            for topic, (msgtype, qos) in topics.items()}
        self.counts = {topic: 0 for topic in topics}
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._drain, daemon=True, name="fad-bag-writer")
        self._thread.start()
        self.closed = False

    def put(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        self._queue.put((topic, timestamp_ns, data))

    def _drain(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            topic, timestamp, data = item
            self.writer.write(self.connections[topic], timestamp, data)
            self.counts[topic] += 1

    def close(self) -> None:
        """Write what is queued, the MCAP summary and metadata.yaml. Idempotent."""
        if self.closed:
            return
        self.closed = True
        self._queue.put(None)
        self._thread.join()
        self.writer.close()
