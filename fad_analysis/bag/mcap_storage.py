"""The MCAP file of a fad bag, written as rosbag2's own MCAP storage plugin writes it.

rosbags' rosbag2 Writer writes metadata.yaml exactly as Jazzy does, but its MCAP storage
writes every chunk with CRC 0 (a flipped byte goes unnoticed) and gives each channel only
`offered_qos_profiles`. This storage, plugged into that Writer, writes the file with the
`mcap` library instead: zstd chunks with their CRCs, schemas and channels repeated in the
summary (a reader can decode the chunks after a damaged first one), and each channel's
metadata as rosbag2_storage_mcap sets it, `offered_qos_profiles` and `topic_type_hash`
(the type's RIHS01 hash), so that a reader of the .mcap alone finds the QoS and the type.
"""

from __future__ import annotations

import errno
import struct
import sys
from array import array
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import ChunkIndex, MessageIndex
from mcap.writer import CompressionType, Writer as McapFileWriter
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionMode, StoragePlugin

__all__ = ["CheckedMcapStorage", "BagWriter", "PackedChunkIndexes", "DirectMessages"]

PACK_CHUNK_INDEXES = True  # bench: False measures the mcap writer's own list
DIRECT_MESSAGES = True  # bench and test: False writes each message with `add_message`


class PackedChunkIndexes:
    """The MCAP writer's chunk indexes, kept as the bytes of their summary records in one
    buffer: the writer keeps one ChunkIndex object per chunk until the summary, about
    790 B each with its dict of offsets (1.6 MiB an hour of a realtime bag), where the
    record is about 140 B. `finish()` writes each index it holds: this writes them all."""

    def __init__(self) -> None:
        self.records = bytearray()
        self.count = 0

    def append(self, index: ChunkIndex) -> None:
        builder = RecordBuilder()
        index.write(builder)
        self.records += builder.end()
        self.count += 1

    def __iter__(self):
        yield self

    def write(self, stream: RecordBuilder) -> None:
        stream.write(bytes(self.records))


class FlatMessageIndex(MessageIndex):
    """A chunk's MessageIndex of one channel with its (log time, offset) pairs in one flat
    array, written in one call (the record's own write makes two calls a pair)."""

    def __init__(self, channel_id: int):
        super().__init__(channel_id, array("Q"))

    def write(self, stream: RecordBuilder) -> None:
        pairs = self.records
        if sys.byteorder != "little":  # MCAP is little-endian
            pairs = array("Q", pairs)
            pairs.byteswap()
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(pairs) * 8)
        stream.write(pairs.tobytes())
        stream.finish_record()


class DirectMessages:
    """`add_message` of mcap 1.6.0's Writer (pinned) for a chunked writer, the same bytes
    and the same bookkeeping in one `struct` call and a few attribute updates: the writer's
    own builds a Message object and writes its six fields one call each, 58 Python calls a
    message, most of what the recorder's writer thread spends (BENCHMARKS.md)."""

    # a Message record: opcode, record length, channel id, sequence, log and publish time
    HEADER = struct.Struct("<BQHIQQ")
    FIXED = HEADER.size - 9  # the record's length less its data

    def __init__(self, writer: McapFileWriter):
        self.statistics = writer._Writer__statistics
        self.builder = writer._Writer__chunk_builder
        self.chunk_size = writer._Writer__chunk_size
        self.finalize_chunk = writer._Writer__finalize_chunk
        if self.builder is None:
            raise ValueError("DirectMessages writes chunks: the writer has no chunk builder")

    def add(self, channel: int, log_time: int, data: bytes) -> None:
        """`Writer.add_message(channel, log_time, data, publish_time=log_time)`."""
        statistics, builder = self.statistics, self.builder
        if not statistics.message_count or log_time < statistics.message_start_time:
            statistics.message_start_time = log_time
        if log_time > statistics.message_end_time:
            statistics.message_end_time = log_time
        statistics.channel_message_counts[channel] += 1
        statistics.message_count += 1
        if not builder.num_messages or log_time < builder.message_start_time:
            builder.message_start_time = log_time
        if log_time > builder.message_end_time:
            builder.message_end_time = log_time
        buffer = builder.record_writer._buffer  # a new one after each chunk
        offset = buffer.tell()
        index = builder.message_indices.get(channel)
        if index is None:
            index = builder.message_indices[channel] = FlatMessageIndex(channel)
        index.records.extend((log_time, offset))
        builder.num_messages += 1
        buffer.write(self.HEADER.pack(Opcode.MESSAGE, self.FIXED + len(data), channel, 0,
                                      log_time, log_time))
        buffer.write(data)
        if offset + self.HEADER.size + len(data) > self.chunk_size:
            self.finalize_chunk()


class WholeWrites:
    """The MCAP file, unbuffered, each write written whole: one the disk refuses for lack of
    space is taken up again, once, after `on_full` (the recorder gives back its reserve
    for it), so that the file never holds part of a record followed by more."""

    def __init__(self, path: Path):
        self.file = path.open("xb", buffering=0)
        self.position = 0
        self.on_full = None

    def write(self, data) -> int:
        rest = memoryview(data)
        while rest:
            try:
                rest = rest[self.file.write(rest):]
            except OSError as error:
                if error.errno != errno.ENOSPC or self.on_full is None:
                    raise
                on_full, self.on_full = self.on_full, None
                on_full()
        self.position += len(data)
        return len(data)

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        """Nothing is buffered here."""

    def close(self) -> None:
        self.file.close()


class CheckedMcapStorage:
    """rosbags' StorageWriter protocol over the `mcap` library's writer."""

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        self.path = path / f"{path.name}.mcap"
        self.stream = WholeWrites(self.path)
        self.mcap = McapFileWriter(
            self.stream, compression=CompressionType.ZSTD
            if compression == CompressionMode.STORAGE else CompressionType.NONE,
            enable_crcs=True)
        if PACK_CHUNK_INDEXES:  # the writer's own list (mcap 1.6.0, pinned): replaced
            assert isinstance(self.mcap._Writer__chunk_indices, list)
            self.mcap._Writer__chunk_indices = PackedChunkIndexes()
        self.mcap.start(profile="ros2", library="fad (mcap-python)")
        self.messages = DirectMessages(self.mcap) if DIRECT_MESSAGES else None
        self.schemas: dict[str, int] = {}
        self.channels: dict[int, int] = {}  # rosbags connection id -> MCAP channel id

    def add_msgtype(self, connection) -> None:
        encoding = ("ros2msg" if connection.msgdef.format == MessageDefinitionFormat.MSG
                    else "ros2idl")
        self.schemas[connection.msgtype] = self.mcap.register_schema(
            connection.msgtype, encoding, connection.msgdef.data.encode())

    def add_connection(self, connection, offered_qos_profiles: str) -> None:
        self.channels[connection.id] = self.mcap.register_channel(
            connection.topic, connection.ext.serialization_format,
            self.schemas[connection.msgtype],
            {"offered_qos_profiles": offered_qos_profiles, "topic_type_hash": connection.digest})

    def write(self, connection, timestamp: int, data: bytes | memoryview) -> None:
        if self.messages is not None:
            self.messages.add(self.channels[connection.id], timestamp, data)
            return
        self.mcap.add_message(self.channels[connection.id], log_time=timestamp,
                              data=bytes(data), publish_time=timestamp)

    def close(self, version: int, metadata: str) -> None:
        """The summary (with chunk indexes and CRCs), and metadata.yaml's text as rosbag2
        keeps it in the file: a metadata record `rosbag2`, key `serialized_metadata`."""
        self.mcap.add_metadata("rosbag2", {"serialized_metadata": metadata})
        self.mcap.finish()
        self.stream.close()

    def abort(self) -> None:
        self.stream.close()


class BagWriter(Writer):
    """rosbags' rosbag2 Writer with `CheckedMcapStorage` as its MCAP storage."""

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: CheckedMcapStorage}
