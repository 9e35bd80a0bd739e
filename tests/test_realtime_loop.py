"""The realtime tick thread (fad_ros.realtime.FixedRateLoop), without a graph."""

import time

from fad_ros.realtime import FixedRateLoop


def test_a_loop_stopped_before_it_started_stops_quietly():
    """A realtime node asked to stop before its peers appeared never started its loop:
    stopping it raised RuntimeError ("cannot join thread before it is started") and the
    node's log ended in a traceback."""
    loop = FixedRateLoop(1000.0, lambda index: None)
    loop.stop()
    loop.stop()
    assert loop.ticks == 0


def test_ticks_count_periods_and_a_failure_is_handed_over():
    seen = []

    def tick(index):
        seen.append(index)
        if len(seen) == 5:
            raise ValueError("boom")

    loop = FixedRateLoop(1000.0, tick)
    loop.start()
    deadline = time.monotonic() + 30.0
    while loop.failure is None and time.monotonic() < deadline:
        time.sleep(0.01)
    loop.stop()
    assert isinstance(loop.failure, ValueError)
    assert loop.ticks == 4  # the failed tick is not counted
    # indices count periods since the start, skipped ones included: strictly increasing
    assert seen[0] == 0 and all(b > a for a, b in zip(seen, seen[1:]))


def test_the_tick_thread_stays_above_its_process_when_the_node_raises_the_rest():
    """The tick thread runs one FIFO level above its node's other threads, so that it
    starts its tick the moment it wakes instead of queueing behind a DDS thread of the
    graph; raising the whole process once samples flow leaves it there. (In a child
    process: FIFO threads here would stay FIFO for the tests after this one.)"""
    import json
    import subprocess
    import sys
    import textwrap
    child = textwrap.dedent("""
        import json, os, threading, time
        from fad_ros.realtime import FixedRateLoop, raise_priority, tick_priority
        tick_ids = []
        loop = FixedRateLoop(1000.0, lambda index: tick_ids.append(threading.get_native_id()),
                             tick_priority(50))
        loop.start()
        while not tick_ids:
            time.sleep(0.01)
        outcome = raise_priority(50, whole_process=True)
        priorities = {t: os.sched_getparam(int(t)).sched_priority
                      for t in os.listdir("/proc/self/task")}
        loop.stop()
        print(json.dumps({"outcome": outcome, "loop": loop.scheduling, "tick": tick_ids[0],
                          "priorities": priorities}))
        """)
    out = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True,
                         timeout=60, check=True)
    seen = json.loads(out.stdout)
    if "not granted" in seen["outcome"]:
        import pytest
        pytest.skip(f"SCHED_FIFO refused here: {seen['outcome']}")
    assert seen["loop"] == "SCHED_FIFO 51"
    priorities = seen["priorities"]
    assert priorities.pop(str(seen["tick"])) == 51
    assert priorities and set(priorities.values()) == {50}, priorities
