"""Every record an MCAP file still holds, chunk by chunk, however it was cut or damaged.

The `mcap` library's readers stop at the first bad byte. Here the file's top-level records
are framed by hand (opcode, length, body) and each is parsed on its own by the library's
record classes, chunks broken up with their CRCs checked: a chunk that fails (CRC,
compression, a length that runs past the end) is skipped and named in `problems`, and
reading goes on at the next record, or, when the framing itself is damaged, at the next
byte run that is a well-formed chunk header. The summary's schemas and channels come first
when the footer can be read, so that the chunks after a damaged first one (which held them)
still decode. A file that does not end in a footer and the end magic (cut short, never
closed), or whose summary fails its CRC, is said to be so.
"""

from __future__ import annotations

import mmap
import struct
import zlib
from io import BytesIO
from typing import Iterator

__all__ = ["MAGIC", "mcap_records"]

MAGIC = b"\x89MCAP0\r\n"
CHUNK, FOOTER, DATA_END = 0x06, 0x02, 0x0F
SCHEMA, CHANNEL, MESSAGE = 0x03, 0x04, 0x05  # the records a player reads
_FRAME = struct.Struct("<BQ")  # opcode, record length
#: a chunk's body before its compressed records: start and end time, uncompressed size,
#: uncompressed CRC, then the compression name (u32 length + text) and the records' length
_CHUNK_HEAD = struct.Struct("<QQQII")
_COMPRESSIONS = (b"", b"zstd", b"lz4")
#: the footer's body: summary start, summary offset start, summary CRC
_FOOTER = struct.Struct("<QQI")
MAX_EXPANSION = 1000  # zstd of CDR samples gives 3-20x; 1000x is a damaged size field


def mcap_records(path, problems: list[str]) -> Iterator:
    """The records (mcap.records) of the MCAP file at `path`, in file order, chunks broken
    up; what could not be read is added to `problems`, one line each."""
    with open(path, "rb") as stream:
        size = stream.seek(0, 2)
        stream.seek(0)
        if size < len(MAGIC):
            return
        with mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) as data:
            if data[:len(MAGIC)] != MAGIC:
                problems.append("not an MCAP file (its first bytes are not the MCAP magic)")
                return
            yield from _summary_definitions(stream)
            yield from _data_records(data, size, problems)
            problems.extend(_end_problems(data, size))


def _end_problems(data, size: int) -> list[str]:
    """What is wrong with the file's end: no footer and end magic (the summary, its
    indexes and counts, lost), or a summary whose CRC does not match."""
    footer_at = size - len(MAGIC) - _FRAME.size - _FOOTER.size
    if footer_at < len(MAGIC) or data[size - len(MAGIC):] != MAGIC:
        return ["the file does not end with the MCAP end magic: cut short or never closed "
                "(its summary is lost; the records before the cut are read)"]
    opcode, length = _FRAME.unpack_from(data, footer_at)
    if opcode != FOOTER or length != _FOOTER.size:
        return ["no MCAP footer before the end magic: the file's end is damaged"]
    summary_start, _, summary_crc = _FOOTER.unpack_from(data, footer_at + _FRAME.size)
    # the CRC covers the summary and the footer up to the CRC itself (0: not computed)
    covered_to = footer_at + _FRAME.size + _FOOTER.size - 4
    if summary_crc and 0 < summary_start < footer_at and \
            zlib.crc32(data[summary_start:covered_to]) != summary_crc:
        return [f"the summary section (bytes {summary_start}-{footer_at}) is damaged: its "
                "CRC does not match"]
    return []


def _summary_definitions(stream) -> Iterator:
    """The summary's schemas and channels, when the footer and summary are intact."""
    from mcap.reader import SeekingReader
    from mcap.records import Channel, Schema
    try:
        summary = SeekingReader(stream, validate_crcs=True).get_summary()
    except Exception:  # noqa: BLE001 - cut short or damaged: the chunks still hold them
        return
    if summary is not None:
        yield from (s for s in summary.schemas.values() if isinstance(s, Schema))
        yield from (c for c in summary.channels.values() if isinstance(c, Channel))


def _parsed(data, position: int, end: int, opcode: int) -> list:
    """The records of the top-level record at `position`: a schema, a channel, a message,
    or the records of a chunk (its CRC checked); none for any other kind."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import breakup_chunk, get_chunk_data_stream
    kinds = {SCHEMA: Schema, CHANNEL: Channel, MESSAGE: Message, CHUNK: Chunk}
    if opcode not in kinds:
        return []
    body = ReadDataStream(BytesIO(data[position + _FRAME.size:end]))
    if opcode == CHUNK:
        _check_chunk_size(data, position, end - position - _FRAME.size)
        chunk = Chunk.read(body)
        if chunk.uncompressed_crc:  # decompressed and checked whole here, parsed as read
            return _chunk_records(*get_chunk_data_stream(chunk, validate_crc=True))
        return breakup_chunk(chunk, validate_crc=True)
    return [kinds[opcode].read(body)]


def _chunk_records(stream, length: int) -> Iterator:
    """A checked chunk's records, each parsed as it is asked for (as `breakup_chunk`
    parses them all): a player then spreads a chunk's 10 k messages over their due times
    instead of taking tens of ms when the first is due."""
    from mcap.records import Channel, Message, Schema
    kinds = {SCHEMA: Schema, CHANNEL: Channel}
    while stream.count < length:
        opcode, size = stream.read1(), stream.read8()
        if opcode == MESSAGE:  # its reader needs the record's length
            yield Message.read(stream, size)
        elif opcode in kinds:
            yield kinds[opcode].read(stream)
        else:
            stream.read(size)


def _guarded(records, problems: list[str], position: int, end: int) -> Iterator:
    """`records`, and where a chunk parsed as it is read fails (a writer's malformed
    record under a good CRC), the rest of it skipped and said."""
    try:
        yield from records
    except Exception as exc:  # noqa: BLE001 - struct and decode errors on malformed bytes
        what = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        problems.append(f"damaged chunk at bytes {position}-{end} ({what}): the rest of it "
                        "skipped")


def _data_records(data, size: int, problems: list[str]) -> Iterator:
    position = len(MAGIC)
    while position < size:
        if size - position < _FRAME.size:
            problems.append(f"the file ends inside a record header at byte {position} "
                            "(cut short)")
            return
        opcode, length = _FRAME.unpack_from(data, position)
        end = position + _FRAME.size + length
        if not _plausible_record(data, position, size):
            where = (f"a record at byte {position} runs past the end of the file"
                     if end > size else f"no MCAP record at byte {position} (opcode "
                     f"0x{opcode:02x})")
            resumed = _next_chunk(data, position + 1, size)
            problems.append(f"{where} (cut short or damaged)" + _resumed(resumed))
            if resumed is None:
                return
            position = resumed
            continue
        try:
            records = _parsed(data, position, end, opcode)
        except Exception as exc:  # noqa: BLE001 - CRC, zstd, struct errors on damaged bytes
            what = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            kind = "chunk" if opcode == CHUNK else f"record (opcode 0x{opcode:02x})"
            resumed = end if _plausible_record(data, end, size) else _next_chunk(
                data, position + 1, size)
            problems.append(f"damaged {kind} at bytes {position}-{end} ({what}): skipped"
                            + _resumed(resumed))
            if resumed is None:
                return
            position = resumed
            continue
        yield from _guarded(records, problems, position, end)
        if opcode in (FOOTER, DATA_END):
            return  # the summary follows, read already
        position = end


def _check_chunk_size(data, position: int, length: int) -> None:
    """A chunk's uncompressed size is what its decompression allocates: a damaged one
    (say 2^60) must be refused before it is asked for."""
    head = position + _FRAME.size
    if length < _CHUNK_HEAD.size:
        raise ValueError("a chunk too short for its header")
    uncompressed = _CHUNK_HEAD.unpack_from(data, head)[2]
    if uncompressed > max(MAX_EXPANSION * length, 1 << 24):
        raise ValueError(f"an uncompressed size of {uncompressed} bytes for "
                         f"{length} compressed")


def _resumed(position: int | None) -> str:
    return ("; nothing readable after it" if position is None
            else f"; reading on from byte {position}")


def _plausible_record(data, position: int, size: int) -> bool:
    """Whether a known record's header starts at `position` and fits in the file."""
    if position == size:
        return True
    if size - position < _FRAME.size:
        return False
    opcode, length = _FRAME.unpack_from(data, position)
    return 0x01 <= opcode <= 0x10 and position + _FRAME.size + length <= size


def _next_chunk(data, start: int, size: int) -> int | None:
    """The next position from `start` where a well-formed chunk header begins: its length
    fits in the file, its compression is one MCAP knows, and its fields add up."""
    position = data.find(bytes([CHUNK]), start)
    while position != -1:
        if _chunk_header_fits(data, position, size):
            return position
        position = data.find(bytes([CHUNK]), position + 1)
    return None


def _chunk_header_fits(data, position: int, size: int) -> bool:
    head = position + _FRAME.size
    if head + _CHUNK_HEAD.size > size:
        return False
    _, length = _FRAME.unpack_from(data, position)
    start_time, end_time, _, _, name_length = _CHUNK_HEAD.unpack_from(data, head)
    if name_length > 4 or start_time > end_time or head + length > size:
        return False
    name_at = head + _CHUNK_HEAD.size
    if data[name_at:name_at + name_length] not in _COMPRESSIONS:
        return False
    records_at = name_at + name_length
    if records_at + 8 > size:
        return False
    (records_length,) = struct.unpack_from("<Q", data, records_at)
    return records_at + 8 + records_length == head + length
