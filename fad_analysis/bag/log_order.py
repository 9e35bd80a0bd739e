"""A bag's messages in log-time order, in memory that does not grow with the bag.

A recorder writes messages as they arrive, so a file's order is its log-time order only
nearly: topics interleave, a chunk's messages span its time range. Sorting the whole bag
holds every message at once (an hour at 1 kHz: about 4 GB as Python objects). The MCAP
summary bounds the disorder instead: every message of a chunk lies in [start, end] of the
chunk's index, so after the reader has seen log time T, no later message in file order
can be earlier than T - D, where D is how far a chunk starts before the end of any chunk
before it (or its own). Messages are held in a heap until they are that far behind; what
comes out is the stable sort by log time, holding about D seconds of messages.

A file without a summary (a bag never closed, cut short) or with messages outside chunks
gives no such bound: that bag is sorted whole, as before. Should a summary's times be
wrong (a damaged index), a message that arrives after later ones went out is played in
file order and `problems` counts it.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

from fad_analysis.bag.bag_files import bag_files
from fad_analysis.bag.report import bag_messages

__all__ = ["LogOrder"]


@dataclass
class _Summaries:
    """What the files' MCAP summaries say: None where any file's cannot be read."""
    disorder_ns: int | None = 0
    topics: set[str] = field(default_factory=set)  # the topics that have messages
    end_ns: int | None = None


def _read_summaries(files: list[Path]) -> _Summaries:
    from mcap.reader import SeekingReader
    out = _Summaries()
    latest_end = None
    for path in files:
        try:
            with open(path, "rb") as stream:
                summary = SeekingReader(stream, validate_crcs=True).get_summary()
        except Exception:  # noqa: BLE001 - cut short or damaged: no bound from it
            summary = None
        statistics = summary.statistics if summary is not None else None
        if statistics is None or (statistics.message_count and not summary.chunk_indexes):
            return _Summaries(disorder_ns=None)
        for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            latest_end = index.message_end_time if latest_end is None else max(
                latest_end, index.message_end_time)
            out.disorder_ns = max(out.disorder_ns, latest_end - index.message_start_time)
        out.topics.update(summary.channels[channel].topic for channel, count
                          in statistics.channel_message_counts.items()
                          if count and channel in summary.channels)
        if statistics.message_count:
            out.end_ns = max(out.end_ns or 0, statistics.message_end_time)
    return out


class LogOrder:
    """The messages of the bag at `path` as (log time ns, topic, data), by log time (equal
    times in file order), once per `messages()` call. `types`, `metadata` (MCAP channel
    metadata) and `problems` are filled as `bag_messages` fills them; `end_ns`, the bag's
    last log time, and `topics`, those with messages, are known from the summaries (for a
    bag sorted whole, once the first pass has begun)."""

    def __init__(self, path: str | Path):
        self.path = path
        self.types: dict[str, str] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.problems: list[str] = []
        self.files = bag_files(path, self.problems)
        summaries = _read_summaries(self.files.files)
        self.disorder_ns = summaries.disorder_ns
        self.end_ns = summaries.end_ns
        self.topics = summaries.topics  # those with messages (after a pass, if unbounded)
        self.most_held = 0  # the most messages held at once by a pass (the bound's cost)
        self.out_of_order = 0
        self._sorted: list | None = None
        self._passes = 0

    @property
    def bounded(self) -> bool:
        """Whether the summaries bound the disorder (else the bag is sorted whole)."""
        return self.disorder_ns is not None

    def messages(self) -> Iterator[tuple[int, str, bytes]]:
        if not self.bounded:
            if self._sorted is None:
                self._sorted = sorted(((stamp, topic, data) for topic, stamp, data
                                       in self._file_order()), key=lambda m: m[0])
                self.most_held = len(self._sorted)
                self.end_ns = self._sorted[-1][0] if self._sorted else None
                self.topics = {topic for _, topic, _ in self._sorted}
            yield from self._sorted
            return
        yield from self._merged()

    def _file_order(self) -> Iterator[tuple[str, int, bytes]]:
        """The bag in file order; what is wrong with it is said by the first pass, as it
        is found (a loop's later passes find the same again, not repeated)."""
        problems = self.problems if not self._passes else []
        self._passes += 1
        yield from bag_messages(self.path, self.types, problems, self.metadata, self.files)

    def _merged(self) -> Iterator[tuple[int, str, bytes]]:
        held: list = []
        latest, released, sequence, out_of_order = None, None, 0, 0
        for topic, stamp, data in self._file_order():
            if released is not None and stamp < released:
                out_of_order += 1  # the summary's bound was wrong: file order for this one
                yield stamp, topic, data
                continue
            heapq.heappush(held, (stamp, sequence, topic, data))
            sequence += 1
            self.most_held = max(self.most_held, len(held))
            latest = stamp if latest is None else max(latest, stamp)
            while held and held[0][0] <= latest - self.disorder_ns:
                released, _, first_topic, first_data = heapq.heappop(held)
                yield released, first_topic, first_data
        while held:
            released, _, first_topic, first_data = heapq.heappop(held)
            yield released, first_topic, first_data
        if out_of_order and not self.out_of_order:
            self.out_of_order = out_of_order
            self.problems.append(f"{out_of_order} messages lie outside the times their "
                                 "chunk's index gives (a damaged summary): played in file "
                                 "order")
