"""Realtime: can this machine carry the graph at its rate? Said once, over the first second.

Over the first second of ticks the runner reads the CPU time of each of its processes
(every node and itself) and of every other process on the machine. What its own used per
tick, times the rate, is what the graph needs (a starved graph ticks less and so uses
less than it needs); the cores less what the others used is what it has. A
realtime loop needs headroom: a tick that waits for a CPU is late, and late or missed
ticks end in the safe state. The user hears it at once, with the knobs that need less,
not as a safe state later. (Per-process CPU time is the kernel's precise run time, so a
thief that hides from the tick-sampled /proc/stat is counted here.)
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["process_cpu_seconds", "process_status", "cpu_seconds", "capacity", "describe_capacity",
           "FirstSecond", "WINDOW", "HEADROOM"]

WINDOW = 1.0  # s of ticks the check reads, from the first tick the observer sees
# The graph is short of the machine when it needs more than this share of what the other
# processes leave it: between what the runs that kept every tick needed and what the runs
# with bench/cpu_thief.py that tripped needed (BENCHMARKS.md, 2026-12-23)
HEADROOM = 0.85


def process_cpu_seconds(pid: int | str) -> float:
    """User + system CPU time (s) of process `pid` so far (OSError once it is gone)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime


def process_status(pid: int | str) -> dict[str, int]:
    """The numeric fields of /proc/PID/status, their first word (VmHWM, VmRSS: KiB;
    Threads; ...); OSError once it is gone."""
    fields = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        name, _, value = line.partition(":")
        words = value.split()
        if words and words[0].isdigit():
            fields[name] = int(words[0])
    return fields


def cpu_seconds(pids: dict[str, int]) -> tuple[dict[str, float], float]:
    """({name: CPU s so far} of `pids` still there, CPU s of every other process)."""
    ours = {}
    for name, pid in pids.items():
        try:
            ours[name] = process_cpu_seconds(pid)
        except (OSError, IndexError, ValueError):
            continue
    mine = {str(pid) for pid in pids.values()}
    others = 0.0
    for entry in os.listdir("/proc"):
        if entry.isdigit() and entry not in mine:
            try:
                others += process_cpu_seconds(entry)
            except (OSError, IndexError, ValueError):
                continue  # gone meanwhile
    return ours, others


def capacity(before: tuple[dict[str, float], float], after: tuple[dict[str, float], float],
             seconds: float, cores: int, ticks: int | None = None, rate: float = 0.0) -> dict:
    """What the graph used and had between two `cpu_seconds` readings `seconds` apart, in
    cores: per process, in all, what the other processes used, and what that left. With
    the `ticks` made meanwhile at `rate` Hz: also what it needs to make every tick."""
    (ours0, others0), (ours1, others1) = before, after
    used = {n: round((ours1[n] - ours0[n]) / seconds, 3) for n in ours1 if n in ours0}
    others = round(max(0.0, others1 - others0) / seconds, 3)
    total = sum(used.values())
    due = rate * seconds
    needed = total * due / ticks if ticks and due > ticks else total
    available = cores - others
    return {"cores": cores, "seconds": round(seconds, 3), "used_cores": used,
            "used": round(total, 3), "ticks": ticks, "ticks_due": round(due),
            "needed": round(needed, 3), "others": others, "available": round(available, 3),
            "share": round(needed / available, 3) if available > 0 else float("inf")}


def describe_capacity(result: dict) -> tuple[bool, str]:
    """(short of the machine?, one line saying what the graph needs and has)."""
    used, needed, share = result["used"], result["needed"], result["share"]
    busiest = max(result["used_cores"], key=result["used_cores"].get, default="")
    made = "" if needed == used else (f", in {result['ticks']} of its {result['ticks_due']} "
                                      f"ticks: {needed:.2f} for them all")
    line = (f"the graph used {used:.2f} cores over its first {result['seconds']:g} s (most: "
            f"{busiest} {result['used_cores'].get(busiest, 0):.2f}{made}) of the "
            f"{result['available']:.2f} that the machine's other work left of its "
            f"{result['cores']} ({share:.0%})")
    short = share > HEADROOM
    if short:
        line += ("; a realtime loop needs headroom, and late or missed ticks end in the safe "
                 "state: lockstep, --compose, or fewer readers (no --bag, --series or "
                 "`ros2 topic echo`) need less")
    return short, line


class FirstSecond:
    """Reads `pids` and the machine as the first tick is seen and WINDOW later; then
    `result` holds the capacity and `say(short, line)` has been told. `rate`: the ticks
    per second due."""

    def __init__(self, pids: dict[str, int], rate: float, say):
        self.pids, self.rate, self.say = pids, rate, say
        self.cores = len(os.sched_getaffinity(0))
        self.before: tuple[float, int, tuple] | None = None
        self.result: dict | None = None

    def poll(self, ticks: int, now: float) -> None:
        """`ticks`: the plant's states seen so far (0: the run has not started)."""
        if self.result is not None or not ticks:
            return
        if self.before is None:
            self.before = (now, ticks, cpu_seconds(self.pids))
            return
        started, first, before = self.before
        if now - started >= WINDOW:
            self.result = capacity(before, cpu_seconds(self.pids), now - started, self.cores,
                                   ticks - first, self.rate)
            self.say(*describe_capacity(self.result))
