"""Where a node's CPU time goes: py-spy samples of a running node, summed per function.

py-spy's raw output is one line per distinct stack, `frame;frame;...;leaf count`, idle
threads left out. A function's share is the fraction of samples in which it is on the
stack (inclusive) or at its top (self).
"""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

_FRAME = re.compile(r"^(?P<function>.*?) \((?P<file>[^:()]+)(?::\d+)?\)$")


RATE = 229  # samples per second: prime, so that its phase does not lock to the 1 kHz tick's


def record_command(pid: int, seconds: float, out: Path, rate: int = RATE,
                   gil: bool = False, fifo: int = 0) -> list[str]:
    """py-spy's command line; `gil`: only samples of a thread holding the GIL (a thread
    waiting in the executor's C++ loop has released it, and reads as busy otherwise);
    `fifo` > 0: py-spy in SCHED_FIFO at that priority, above the nodes' own (a sampler
    that runs only when they do not would rarely see them on CPU)."""
    return [*(["chrt", "-f", str(fifo)] if fifo else []), "py-spy", "record", "--pid",
            str(pid), "--duration", str(int(seconds)), "--rate", str(rate), "--format", "raw",
            "--output", str(out), "--nonblocking", *(["--gil"] if gil else [])]


def _name(frame: str) -> str:
    match = _FRAME.match(frame.strip())
    if not match:
        return frame.strip()
    return f"{match['function']} ({Path(match['file']).name})"


def shares(raw: Path) -> tuple[int, Counter, Counter]:
    """(samples, inclusive counts, self counts) per function."""
    total, inclusive, own = 0, Counter(), Counter()
    for line in raw.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack or not count.isdigit():
            continue
        n = int(count)
        frames = [_name(f) for f in stack.split(";")]
        total += n
        own[frames[-1]] += n
        for name in set(frames):
            inclusive[name] += n
    return total, inclusive, own


def top(raw: Path, count: int = 8) -> list[tuple[str, float, float]]:
    """[(function, self share, inclusive share)], the largest self shares first."""
    total, inclusive, own = shares(raw)
    if not total:
        return []
    return [(name, n / total, inclusive[name] / total) for name, n in own.most_common(count)]


#: What a sample was spent on: in rclpy's publish (the middleware's write), in the
#: executor's own loop (taking messages and dispatching them: the leaf is the function that
#: spins, whose time is in C), in the realtime tick thread's own loop (its sleep and
#: wake-up: the leaf is the loop), or in the callbacks' Python (the node's code or the
#: probe's).
CATEGORIES = ("publish", "callbacks' Python", "executor", "tick loop")
SPINNING = frozenset({"run_nodes", "spin_for", "child"})  # fad_ros.node_main, bench/floor.py
TICKING = frozenset({"FixedRateLoop._run", "_plant.<locals>.tick_thread"})  # fad_ros, floor


def _category(frames: list[str]) -> str:
    names = [_name(frame).split(" (")[0] for frame in frames]
    if "Publisher.publish" in names:
        return "publish"
    if names[-1] in TICKING:
        return "tick loop"
    return "executor" if names[-1] in SPINNING else "callbacks' Python"


def categories(raw: Path) -> dict[str, float]:
    """{category: share of the samples} of a raw py-spy record (CATEGORIES), and 'samples'
    (how many)."""
    counts: Counter = Counter()
    for line in raw.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        if stack and count.isdigit():
            counts[_category(stack.split(";"))] += int(count)
    total = sum(counts.values())
    return {**{name: counts[name] / (total or 1) for name in CATEGORIES}, "samples": total}
