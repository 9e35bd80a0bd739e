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
