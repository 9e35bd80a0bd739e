"""A machine N times slower, on demand: on each core a SCHED_FIFO 99 process spins for a
share s of every millisecond and sleeps the rest.

    python bench/cpu_thief.py SHARE [SECONDS]      # 0 < SHARE <= 0.9; until killed

A FIFO 99 thread preempts everything else the moment it wakes, so each core is left
1 - s of every millisecond, in gaps of (1 - s) ms: what a slower machine, or a browser
and Foxglove beside the graph, look like to a 1 kHz loop. (The kernel keeps 5 % of each
second for ordinary tasks whatever the real-time ones do: sched_rt_runtime_us.) Without
the right to SCHED_FIFO it says so and exits 1.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from contextlib import contextmanager

PERIOD_NS = 1_000_000


def steal(core: int, share: float, seconds: float | None) -> None:
    """Spin `share` of every millisecond on `core` (this process), for `seconds` or ever."""
    os.sched_setaffinity(0, {core})
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))
    busy = int(share * PERIOD_NS)
    deadline = time.monotonic_ns()
    end = None if seconds is None else deadline + int(seconds * 1e9)
    while end is None or deadline < end:
        spin_until = deadline + busy
        while time.monotonic_ns() < spin_until:
            pass
        deadline += PERIOD_NS
        wait = deadline - time.monotonic_ns()
        if wait > 0:
            time.sleep(wait * 1e-9)
        else:  # preempted or throttled past a whole period: start afresh
            deadline = time.monotonic_ns()


@contextmanager
def thief(share: float, seconds: float | None = None):
    """One stealing process per core while the block runs (`share` 0: none)."""
    import subprocess
    if share <= 0:
        yield []
        return
    processes = [subprocess.Popen([sys.executable, __file__, "--core", str(core), str(share),
                                   *([str(seconds)] if seconds else [])])
                 for core in sorted(os.sched_getaffinity(0))]
    try:
        time.sleep(0.2)
        failed = [p for p in processes if p.poll() not in (None, 0)]
        if failed:
            raise RuntimeError("cpu_thief: SCHED_FIFO was refused (no CAP_SYS_NICE?)")
        yield processes
    finally:
        for process in processes:
            if process.poll() is None:
                process.send_signal(signal.SIGKILL)
            process.wait()


def _share(text: str) -> float:
    share = float(text)
    if not 0 < share <= 0.9:
        raise ValueError(text)
    return share


def main(args: list[str]) -> int:
    try:
        if args[:1] == ["--core"] and len(args) in (3, 4):
            try:
                steal(int(args[1]), _share(args[2]), float(args[3]) if len(args) == 4 else None)
            except PermissionError:
                print("cpu_thief: SCHED_FIFO was refused (no CAP_SYS_NICE?)", file=sys.stderr)
                return 1
            return 0
        if len(args) in (1, 2):
            share = _share(args[0])
            seconds = float(args[1]) if len(args) == 2 else None
            if seconds is not None and seconds <= 0:
                raise ValueError(args[1])
            with thief(share, seconds) as processes:
                for process in processes:
                    process.wait()
            return 0
    except ValueError:
        pass
    except KeyboardInterrupt:
        return 130
    print("cpu_thief.py: usage: SHARE [SECONDS], 0 < SHARE <= 0.9, SECONDS > 0",
          file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
