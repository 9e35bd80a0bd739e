"""Realtime: can this machine carry the graph at its rate? Said once, over the first second.

Over the first second of ticks the runner reads, for each of its processes (every node and
itself), the CPU it used and how long its threads waited for a CPU while runnable
(/proc/PID/task/*/schedstat). CPU used per second is what the graph needs of the machine;
a loop node's waiting is what it was not given when its tick was due (the recorder and the
observer wait whenever a loop node runs, by design: theirs is not counted against the
machine). A loop that waits for a CPU misses its deadlines: the user hears it at once,
with the knobs that need less, not as a safe state later.
"""

from __future__ import annotations

import os
from pathlib import Path

from fad_msgs_py.names import NODE_NAMES

__all__ = ["Usage", "read_usage", "capacity", "describe_capacity", "FirstSecond", "WINDOW",
           "SHORT_OF_CPU"]

WINDOW = 1.0  # s of ticks the check reads, from the first tick the observer sees
# The graph is short of the machine when a loop node's threads waited for a CPU this share
# of the window: on this 2-core machine they waited 0.05-0.11 in runs that kept every tick,
# 0.32-0.61 with bench/cpu_thief.py at 0.4, which tripped within seconds (BENCHMARKS.md)
SHORT_OF_CPU = 0.2
# ... or when it needs this share of the machine's cores: a burst of anything else trips it
NEARLY_ALL = 0.8
LOOP = tuple(NODE_NAMES[role] for role in ("plant", "human", "controller"))

Usage = dict[str, tuple[float, float]]  # process name -> (CPU s, runnable-waiting s)


def _process_usage(pid: int) -> tuple[float, float]:
    stat = Path(f"/proc/{pid}/stat").read_text()
    fields = stat.rsplit(")", 1)[1].split()  # utime, stime are fields 14, 15
    cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    waited = 0
    for task in os.listdir(f"/proc/{pid}/task"):
        try:  # run time, wait time on a runqueue (ns), timeslices
            waited += int(Path(f"/proc/{pid}/task/{task}/schedstat").read_text().split()[1])
        except (OSError, IndexError, ValueError):
            continue  # a thread that ended meanwhile
    return cpu, waited * 1e-9


def read_usage(pids: dict[str, int]) -> Usage:
    """(CPU s, waited s) so far of each process still there."""
    usage = {}
    for name, pid in pids.items():
        try:
            usage[name] = _process_usage(pid)
        except OSError:
            continue
    return usage


def capacity(before: Usage, after: Usage, seconds: float, cores: int) -> dict:
    """What the graph needed and was not given between two readings `seconds` apart:
    cores used, cores' worth of waiting for a CPU, per process and in all."""
    names = [n for n in after if n in before]
    used = {n: round((after[n][0] - before[n][0]) / seconds, 3) for n in names}
    waited = {n: round((after[n][1] - before[n][1]) / seconds, 3) for n in names}
    return {"cores": cores, "seconds": round(seconds, 3), "used_cores": used,
            "waited_cores": waited, "used": round(sum(used.values()), 3),
            "waited": round(sum(waited.values()), 3)}


def describe_capacity(result: dict) -> tuple[bool, str]:
    """(short of the machine?, one line saying what the graph needs and has)."""
    cores, used = result["cores"], result["used"]
    busiest = max(result["used_cores"], key=result["used_cores"].get, default="")
    waits = {n: w for n, w in result["waited_cores"].items() if n in LOOP}
    waiter = max(waits, key=waits.get, default="")
    line = (f"the graph used {used:.2f} of this machine's {cores} cores over its first "
            f"{result['seconds']:g} s (most: {busiest} "
            f"{result['used_cores'].get(busiest, 0):.2f}); its loop nodes waited for a CPU "
            f"up to {waits.get(waiter, 0):.0%} of the time ({waiter or 'none seen'})")
    short = waits.get(waiter, 0) > SHORT_OF_CPU or used > NEARLY_ALL * cores
    if short:
        line += ("; at this rate it needs more than the machine gives it, and late or "
                 "missed ticks end in the safe state: lockstep, --compose, or fewer readers "
                 "(no --bag, no `ros2 topic echo`) need less")
    return short, line


class FirstSecond:
    """Reads `pids` as the first tick is seen and WINDOW later; then `result` holds the
    capacity and `say(short, line)` has been told."""

    def __init__(self, pids: dict[str, int], say):
        self.pids, self.say = pids, say
        self.cores = len(os.sched_getaffinity(0))
        self.before: tuple[float, Usage] | None = None
        self.result: dict | None = None

    def poll(self, ticking: bool, now: float) -> None:
        if self.result is not None or not ticking:
            return
        if self.before is None:
            self.before = (now, read_usage(self.pids))
            return
        started, before = self.before
        if now - started >= WINDOW:
            self.result = capacity(before, read_usage(self.pids), now - started, self.cores)
            self.say(*describe_capacity(self.result))
