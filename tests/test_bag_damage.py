"""A damaged bag keeps what is intact, and its damage is caught and named (issue 12).

The bag is written by fad's own recorder (chunk CRCs, rosbag2's channel metadata); the
damage is made as a disk or a copy would: bytes zeroed in the middle, a few bytes
flipped inside a chunk, the file cut short."""

import numpy as np
import pytest

from bag_support import TICK_TOPICS, write_bag
from fad_analysis.bag.report import analyse, read_bag
from fad_msgs_py.params import defaults

TICKS = 8000  # four chunks of 1 MiB


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("intact") / "bag"
    stamps = {topic: np.arange(TICKS) * 1_000_000 for topic in TICK_TOPICS}
    rng = np.random.default_rng(1)  # values that zstd cannot squeeze to nothing
    values = {topic: rng.normal(size=TICKS) for topic in TICK_TOPICS}
    write_bag(path, stamps, {**defaults(), "duration": (TICKS - 1) * 1e-3}, values)
    return path


def damaged(bag, tmp_path, mutate, report=False):
    """What the bag report makes of a copy of `bag` damaged by `mutate`: its counts per
    topic and problems as read (`read_bag`), or the whole report."""
    folder = tmp_path / "bag"
    folder.mkdir()
    blob = bytearray((bag / "bag.mcap").read_bytes())
    (folder / "bag.mcap").write_bytes(bytes(mutate(blob)))
    (folder / "metadata.yaml").write_bytes((bag / "metadata.yaml").read_bytes())
    if report:
        return analyse(folder)
    data = read_bag(folder)
    return {"topics": data.counts, "problems": data.problems}


def chunk_spans(bag) -> list[tuple[int, int]]:
    """(start byte, end byte) of each chunk, from the summary's chunk indexes."""
    from mcap.reader import make_reader
    with open(bag / "bag.mcap", "rb") as stream:
        summary = make_reader(stream).get_summary()
    return [(c.chunk_start_offset, c.chunk_start_offset + c.chunk_length)
            for c in summary.chunk_indexes]


def test_the_intact_bag_has_every_tick_and_no_problem(bag):
    report = analyse(bag)
    assert report["problems"] == []
    assert all(report["topics"][topic] == TICKS for topic in TICK_TOPICS)
    assert len(chunk_spans(bag)) >= 4  # the damage below hits one chunk of several


def zeroed(start: int, length: int):
    def mutate(blob):
        blob[start:start + length] = bytes(length)
        return blob
    return mutate


def chunk_messages(bag, span) -> int:
    """How many messages the intact bag's chunk at `span` holds."""
    from io import BytesIO
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk
    body = (bag / "bag.mcap").read_bytes()[span[0] + 9:span[1]]
    return sum(isinstance(r, Message)
               for r in breakup_chunk(Chunk.read(ReadDataStream(BytesIO(body)))))


def test_zeroed_bytes_between_chunks_lose_nothing(bag, tmp_path):
    """The issue's case, 64 KiB zeroed at byte 200 000 (before: "holds no readable MCAP
    records", exit 2, though the chunks after it were intact). In this bag those bytes
    are the message index after the first chunk, which the report does not read (MCAP
    gives index records no CRC, so their damage cannot be seen): every message is there."""
    spans = chunk_spans(bag)
    assert not any(s < 200_000 + 65_536 and e > 200_000 for s, e in spans)
    report = damaged(bag, tmp_path, zeroed(200_000, 65_536))
    assert all(report["topics"][topic] == TICKS for topic in TICK_TOPICS), report
    assert report["problems"] == []


def test_zeroed_bytes_in_a_chunk_lose_that_chunk_only(bag, tmp_path):
    """64 KiB zeroed inside the second chunk: it is named, and every other chunk is read
    (before, a damaged middle chunk lost the intact ones after it too)."""
    spans = chunk_spans(bag)
    start, end = spans[1]
    report = damaged(bag, tmp_path, zeroed(start + 1000, 65_536), report=True)
    assert any(f"damaged chunk at bytes {start}-{end}" in p and "reading on" in p
               for p in report["problems"]), report["problems"]
    kept = sum(report["topics"][topic] for topic in TICK_TOPICS)
    assert kept == len(TICK_TOPICS) * TICKS - chunk_messages(bag, spans[1])
    # what is missing is named, with its range, by the completeness check
    assert any("missing" in p for p in report["problems"]), report["problems"]


def test_a_damaged_record_header_is_named_and_reading_resumes_at_the_next_chunk(
        bag, tmp_path):
    """Zeros over the record header after the first chunk (its message index): the
    framing is lost there, and reading resumes at the next well-formed chunk header."""
    spans = chunk_spans(bag)
    report = damaged(bag, tmp_path, zeroed(spans[0][1], 64))
    assert any(f"no MCAP record at byte {spans[0][1]}" in p
               and f"reading on from byte {spans[1][0]}" in p
               for p in report["problems"]), report["problems"]
    assert all(report["topics"][topic] == TICKS for topic in TICK_TOPICS)


def test_a_few_zeroed_bytes_inside_a_chunk_are_caught(bag, tmp_path):
    """16 bytes zeroed at byte 100 000, inside the first chunk: before, chunks had CRC 0
    and one plant state changed silently; here zstd's own check refuses the chunk."""
    start, end = next(s for s in chunk_spans(bag) if s[0] < 100_000 < s[1] - 16)
    report = damaged(bag, tmp_path, zeroed(100_000, 16))
    assert any(f"damaged chunk at bytes {start}-{end}" in p for p in report["problems"]), \
        report["problems"]
    kept = sum(report["topics"].get(topic, 0) for topic in TICK_TOPICS)
    assert kept == len(TICK_TOPICS) * TICKS - chunk_messages(bag, (start, end))


def test_a_changed_message_that_decompresses_cleanly_fails_its_chunk_crc(bag, tmp_path):
    """A chunk whose records were changed and compressed again (so zstd sees nothing
    wrong) keeping its CRC: the CRC, which the writer now computes, refuses it."""
    import struct
    import zstandard
    start, end = chunk_spans(bag)[1]

    def tamper(blob):
        head = start + 9  # opcode and length
        begin, stop, size, crc, name_length = struct.unpack_from("<QQQII", blob, head)
        name_end = head + 32 + name_length
        (compressed_length,) = struct.unpack_from("<Q", blob, name_end)
        records = bytearray(zstandard.ZstdDecompressor().decompress(
            bytes(blob[name_end + 8:name_end + 8 + compressed_length]), max_output_size=size))
        records[-1] ^= 0xFF  # the last byte of the chunk's last message
        again = zstandard.ZstdCompressor().compress(bytes(records))
        body = (struct.pack("<QQQII", begin, stop, size, crc, name_length)
                + bytes(blob[head + 32:name_end]) + struct.pack("<Q", len(again)) + again)
        return blob[:start] + struct.pack("<BQ", 0x06, len(body)) + body + blob[end:]
    report = damaged(bag, tmp_path, tamper)
    assert any(f"damaged chunk at bytes {start}-" in p and "crc" in p.lower()
               for p in report["problems"]), report["problems"]
    kept = sum(report["topics"].get(topic, 0) for topic in TICK_TOPICS)
    assert kept == len(TICK_TOPICS) * TICKS - chunk_messages(bag, (start, end))


def test_a_bag_cut_short_keeps_every_chunk_before_the_cut(bag, tmp_path):
    spans = chunk_spans(bag)
    cut = spans[2][1] + 10  # just past the third chunk's end
    report = damaged(bag, tmp_path, lambda blob: blob[:cut])
    assert any("cut short" in p for p in report["problems"]), report["problems"]
    kept = sum(report["topics"].get(topic, 0) for topic in TICK_TOPICS)
    assert kept >= sum(chunk_messages(bag, span) for span in spans[:3])


def test_a_bag_without_its_footer_is_said_to_be_cut(bag, tmp_path):
    """The last 100 bytes gone (footer, end magic): every message is still in the
    chunks, and the loss of the file's end is said (rosbags: 'File end magic is
    invalid')."""
    report = damaged(bag, tmp_path, lambda blob: blob[:-100])
    assert all(report["topics"][topic] == TICKS for topic in TICK_TOPICS)
    assert any("does not end with the MCAP end magic" in p
               for p in report["problems"]), report["problems"]


def test_a_damaged_summary_fails_its_crc(bag, tmp_path):
    import struct

    def flip_summary(blob):
        footer = len(blob) - 8 - 9 - 20
        (summary_start,) = struct.unpack_from("<Q", blob, footer + 9)
        for i in range(summary_start + 100, summary_start + 300):
            blob[i] ^= 0xFF
        return blob
    report = damaged(bag, tmp_path, flip_summary)
    assert all(report["topics"][topic] == TICKS for topic in TICK_TOPICS)
    assert any("summary section" in p and "CRC does not match" in p
               for p in report["problems"]), report["problems"]


def copy_bag(bag, folder):
    folder.mkdir()
    for item in bag.iterdir():
        (folder / item.name).write_bytes(item.read_bytes())
    return folder


def test_garbage_metadata_is_a_problem_and_the_bag_is_read(bag, tmp_path):
    folder = copy_bag(bag, tmp_path / "bag")
    (folder / "metadata.yaml").write_text("}}} not: [yaml\n")
    data = read_bag(folder)
    assert all(data.counts[topic] == TICKS for topic in TICK_TOPICS)
    assert any(p.startswith("metadata.yaml unreadable") for p in data.problems), data.problems
    assert data.files == ["bag.mcap"]


def test_only_the_files_metadata_lists_are_the_bag(bag, tmp_path):
    """A stray, truncated a_old.mcap beside the bag's file (alphabetically first) is
    named and not read; without metadata.yaml the reader asks which file to read."""
    from fad_analysis.bag.report import BagError
    folder = copy_bag(bag, tmp_path / "bag")
    (folder / "a_old.mcap").write_bytes((bag / "bag.mcap").read_bytes()[:200_000])
    report = analyse(folder)
    assert report["files"] == ["bag.mcap"]
    assert all(report["topics"][topic] == TICKS for topic in TICK_TOPICS)
    assert report["problems"] == ["a_old.mcap is not one of the bag's files (metadata.yaml "
                                  "lists bag.mcap): not read"]
    (folder / "metadata.yaml").unlink()
    with pytest.raises(BagError, match="2 .mcap files .* give the file to read"):
        read_bag(folder)
    assert read_bag(folder / "bag.mcap").counts == report["topics"]  # the file, named


def test_a_split_bag_is_read_file_after_file_and_a_short_file_is_counted(bag, tmp_path):
    """metadata.yaml lists two files: both are read, in order; a file holding fewer
    messages than metadata.yaml counts for it is said to."""
    import yaml
    folder = copy_bag(bag, tmp_path / "bag")
    (folder / "bag_1.mcap").write_bytes((bag / "bag.mcap").read_bytes())
    meta = yaml.safe_load((folder / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = ["bag.mcap", "bag_1.mcap"]
    first = dict(info["files"][0])
    info["files"] = [first, {**first, "path": "bag_1.mcap",
                             "message_count": first["message_count"] + 7}]
    (folder / "metadata.yaml").write_text(yaml.safe_dump(meta))
    data = read_bag(folder)
    assert data.files == ["bag.mcap", "bag_1.mcap"]
    assert all(data.counts[topic] == 2 * TICKS for topic in TICK_TOPICS)
    listed = first["message_count"]
    assert f"bag_1.mcap: {listed} of the {listed + 7} messages metadata.yaml counts could be " \
        "read" in data.problems, data.problems


def test_a_chunk_that_fails_as_its_records_are_read_keeps_those_before_and_says_so():
    """A chunk with a good CRC is parsed record by record as it is read (`_guarded`): a
    malformed record (a writer's bug under a good CRC) ends that chunk, said, not the run."""
    from fad_analysis.bag.mcap_reading import _guarded

    def records():
        yield "first"
        yield "second"
        raise ValueError("unpack requires a buffer of 8 bytes")
    problems = []
    assert list(_guarded(records(), problems, 100, 900)) == ["first", "second"]
    assert problems == ["damaged chunk at bytes 100-900 (unpack requires a buffer of 8 "
                        "bytes): the rest of it skipped"]
