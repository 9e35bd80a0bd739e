"""A rosbag2 bag (MCAP storage, ros2msg schemas, CDR, zstd chunks) written off the hot path.

rosbags' rosbag2 Writer writes what Jazzy's own recorder writes: metadata.yaml version 9
with `offered_qos_profiles` as a list, and `<bag>/<bag>.mcap` with the `ros2` profile, here
through `mcap_storage` (chunk CRCs, rosbag2's channel metadata). A
writer thread takes serialized messages from a queue, so that a subscription callback only
appends bytes and lockstep never waits for the disk.

A disk that fills ends the recording, not the bag: the writer stops while the disk still
has room for the next chunk and the summary (`SpaceGuard`), closes the bag properly and
says why in it (`STOPPED_KEY`); a write the disk refuses anyway (another program filled
it) leaves the file as written, which the report recovers. Either way `stopped` says what
happened and every message dropped after it is counted.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import threading
from collections import deque
from pathlib import Path
from typing import Mapping

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.typesys import Stores, get_typestore

from fad_analysis.bag.mcap_storage import BagWriter

__all__ = ["BagRecorder", "SpaceGuard", "qos_profile", "PARAMS_FILE", "STOPPED_KEY"]

#: Beside metadata.yaml: the parameters a run started with, readable even if it is killed.
PARAMS_FILE = "fad_params.json"
#: metadata.yaml's custom data: why the recording stopped before the run's end, if it did.
STOPPED_KEY = "fad_recording_stopped"

#: s between two writes of what was queued (about 100 messages of a realtime graph)
WRITE_EVERY = 0.02

_INFINITE = QosTime(sec=9223372036, nsec=854775807)  # how rosbag2 writes "no deadline"


def qos_profile(depth: int, reliable: bool = True) -> Qos:
    return Qos(QosHistory.KEEP_LAST, depth,
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.VOLATILE, _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC,
               _INFINITE, False)


class SpaceGuard:
    """Room on the bag's disk to close it properly, whoever fills the disk.

    While recording, a reserve file (RESERVE_FILE) holds the room to close the bag: the
    chunk in memory and its message index (NEXT_WRITE), and the closing summary, metadata
    and metadata.yaml (CLOSING, and PER_CHUNK more for each chunk written: the reserve
    grows with the bag). The writer stops when the free space beside the reserve could no
    longer take the next chunk, written whole at most once between two checks; the
    reserve is then given back and the bag closes into it. A chunk the disk refuses
    (another program filled it between two checks) is written into the reserve
    (`mcap_storage.WholeWrites`), and the next check stops the recording."""

    CHECK_EVERY = 256  # messages between two looks at the free space (a statvfs each)
    CHUNK = 1 << 20  # mcap.writer.Writer's chunk_size (before compression), the storage's
    # a chunk's finishing write: at most the chunk (zstd never grows it by much) and its
    # message index, 16 bytes a message of 64 bytes or more
    NEXT_WRITE = CHUNK + CHUNK // 4
    CLOSING = 256 << 10  # summary, metadata record and metadata.yaml of a short bag
    PER_CHUNK = 256  # bytes of summary each chunk adds (its chunk index)
    RESERVE_FILE = ".fad_space_reserve"

    def __init__(self, folder: Path, free_bytes=None):
        self.folder = folder
        self.reserve = folder / self.RESERVE_FILE
        self.free_bytes = free_bytes or (lambda: shutil.disk_usage(self.folder).free)
        self.written = 0  # bytes of messages written, before compression
        self.held = 0  # bytes the reserve holds: 0 once given back, to close or to a chunk

    def reserve_size(self) -> int:
        return self.NEXT_WRITE + self.CLOSING + self.PER_CHUNK * (self.written // self.CHUNK)

    def hold(self) -> None:
        """Take (or grow) the reserve; OSError when the disk lacks the room."""
        size = self.reserve_size()
        with open(self.reserve, "ab") as reserve:
            try:
                os.posix_fallocate(reserve.fileno(), 0, size)
            except OSError as error:
                if error.errno not in (errno.EOPNOTSUPP, errno.EINVAL):
                    raise OSError(error.errno, f"no room for the {size >> 10} KiB a bag "
                                  f"needs to close ({error.strerror})") from None
                reserve.write(bytes(size - reserve.tell()))  # no fallocate on this disk
        self.held = size

    def release(self) -> None:
        self.held = 0
        with contextlib.suppress(OSError):
            self.reserve.unlink()

    def short(self, messages: int, size: int) -> str:
        """'' while there is room; otherwise why the recording must stop now."""
        self.written += size
        if messages % self.CHECK_EVERY:
            return ""
        if not self.held:
            return (f"the disk holding {self.folder} filled: a chunk took the room held to "
                    "close the bag")
        if self.held < self.reserve_size():
            try:
                self.hold()
            except OSError as error:
                return f"the disk holding {self.folder} has {error.strerror}"
        free = self.free_bytes()
        if free >= self.NEXT_WRITE:
            return ""
        return (f"the disk holding {self.folder} has {free / 2**20:.2f} MiB free beside the "
                f"bag's reserve, less than the {self.NEXT_WRITE / 2**20:.2f} MiB its next "
                "chunk needs")


class BagRecorder:
    """Record `topics` (name -> (ROS type name like 'sensor_msgs/msg/JointState', Qos)).
    `free_bytes`: the free space of the bag's disk (tests give their own)."""

    def __init__(self, path: str | Path, topics: Mapping[str, tuple[str, Qos]],
                 custom_data: Mapping[str, str] = (), free_bytes=None):
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"bag {self.path} exists already; pick a new path")
        store = get_typestore(Stores.ROS2_JAZZY)
        self.writer = BagWriter(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for key, value in dict(custom_data).items():
            self.writer.set_custom_data(key, value)
        self.writer.open()
        self.guard = SpaceGuard(self.path, free_bytes)
        try:
            self.guard.hold()
        except OSError:
            self.writer.storage.abort()
            shutil.rmtree(self.path, ignore_errors=True)
            raise
        self.writer.storage.stream.on_full = self.guard.release  # a disk filled by others
        if "fad_params" in dict(custom_data):
            (self.path / PARAMS_FILE).write_text(dict(custom_data)["fad_params"])
        self.connections = {
            topic: self.writer.add_connection(topic, msgtype, typestore=store,
                                              offered_qos_profiles=[qos])
            for topic, (msgtype, qos) in topics.items()}
        self.counts = {topic: 0 for topic in topics}
        self.dropped = {topic: 0 for topic in topics}  # put after the recording stopped
        self.stopped = ""  # why the recording stopped early ('' while it records)
        self._pending: deque[tuple[str, int, bytes]] = deque()
        self._closing = threading.Event()
        self._written, self._first = 0, None
        self._thread = threading.Thread(target=self._drain, daemon=True, name="fad-bag-writer")
        self._thread.start()
        self.closed = False

    def put(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Queue a message (a deque append: no lock, no wake-up of the writer)."""
        if self.closed:
            self.dropped[topic] += 1  # the writer has gone: counted, never lost unsaid
            return
        self._pending.append((topic, timestamp_ns, data))

    def _drain(self) -> None:
        """Every WRITE_EVERY s, write what was queued: at most 50 wake-ups a second
        whatever the message rate (a blocking queue may wake the writer for each message:
        twice the context switches of a paced feeder, BENCHMARKS.md)."""
        while True:
            closing = self._closing.wait(WRITE_EVERY)
            pending = self._pending
            while pending:
                self._write(*pending.popleft())
            if closing:
                return

    def _write(self, topic: str, timestamp: int, data: bytes) -> None:
        if self.stopped:
            self.dropped[topic] += 1
            return
        try:
            self.writer.write(self.connections[topic], timestamp, data)
        except OSError as error:
            self._abort(f"writing {self.path.name}.mcap failed: {error.strerror or error}"
                        "; the file ends with the last record written", topic)
            return
        self.counts[topic] += 1
        self._written += 1
        self._first = timestamp if self._first is None else self._first
        short = self.guard.short(self._written, len(data))
        if short:
            self._stop(f"{short}: stopped {(timestamp - self._first) * 1e-9:.2f} s into the "
                       f"recording, after {self._written} messages")

    def _stop(self, reason: str) -> None:
        """Close the bag now, into the reserve, saying in it why it ends here."""
        self.writer.set_custom_data(STOPPED_KEY, reason)
        failed = self._close_writer()  # `stopped` is read by the node's thread: set once
        self.stopped = f"{reason}; {failed}" if failed else f"{reason}; the bag is closed"

    def _abort(self, reason: str, topic: str) -> None:
        """The disk refused a write (it filled faster than the checks saw): the MCAP
        writer's state is lost with it, so the file stays as written (the report reads its
        whole records) and metadata.yaml is not written."""
        self.stopped = reason
        self.dropped[topic] += 1
        self.guard.release()
        with contextlib.suppress(OSError):
            self.writer.storage.abort()

    def _close_writer(self) -> str:
        """The summary and metadata.yaml, into the room the reserve held; '' if they were
        written, else what failed."""
        self.guard.release()
        try:
            self.writer.close()
            return ""
        except OSError as error:
            with contextlib.suppress(OSError):
                self.writer.storage.abort()
            return (f"closing the bag failed ({error.strerror or error}): its summary and "
                    "metadata.yaml are lost, the records before are read")

    def close(self) -> None:
        """Write what is queued, the MCAP summary and metadata.yaml. Idempotent. A failure
        of the disk is not raised: `stopped` says it."""
        if self.closed:
            return
        self.closed = True
        self._closing.set()
        self._thread.join()
        if not self.stopped:
            self.stopped = self._close_writer()
