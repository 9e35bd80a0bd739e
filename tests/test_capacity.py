"""The runner's first-second capacity check (fad_runner.capacity): its arithmetic and its
verdict, on readings made up here and on this process's own /proc."""

import os

from fad_runner.capacity import (NEARLY_ALL, SHORT_OF_CPU, FirstSecond, capacity,
                                 describe_capacity, read_usage)

BEFORE = {"fad_plant": (1.0, 0.5), "fad_human": (2.0, 0.0), "fad_analysis": (3.0, 1.0)}


def after(plant_wait: float, analysis_wait: float = 2.0) -> dict:
    return {"fad_plant": (1.3, 0.5 + plant_wait), "fad_human": (2.2, 0.05),
            "fad_analysis": (3.2, 1.0 + analysis_wait), "gone_meanwhile": (9.0, 9.0)}


def test_capacity_is_cpu_and_waiting_per_second_of_each_process_seen_twice():
    result = capacity(BEFORE, after(0.1), 0.5, 2)
    assert result["used_cores"] == {"fad_plant": 0.6, "fad_human": 0.4, "fad_analysis": 0.4}
    assert result["waited_cores"] == {"fad_plant": 0.2, "fad_human": 0.1, "fad_analysis": 4.0}
    assert result["used"] == 1.4 and result["cores"] == 2


def test_only_a_loop_node_kept_waiting_makes_the_machine_too_small():
    # the recorder waits whenever a SCHED_FIFO loop node runs: not the machine's fault
    short, line = describe_capacity(capacity(BEFORE, after(0.0), 1.0, 2))
    assert not short and "up to 5% of the time (fad_human)" in line
    short, line = describe_capacity(capacity(BEFORE, after(SHORT_OF_CPU + 0.01), 1.0, 2))
    assert short and "(fad_plant)" in line and "lockstep, --compose, or fewer readers" in line


def test_a_graph_that_needs_nearly_every_core_is_told_so():
    busy = {name: (cpu + NEARLY_ALL, wait) for name, (cpu, wait) in BEFORE.items()}
    short, line = describe_capacity(capacity(BEFORE, busy, 1.0, 2))
    assert short and f"used {3 * NEARLY_ALL:.2f} of this machine's 2 cores" in line


def test_the_first_second_is_read_from_the_first_tick_on_and_said_once():
    said = []
    check = FirstSecond({"me": os.getpid()}, lambda short, line: said.append(line))
    check.poll(False, 0.0)
    assert check.before is None  # nothing ticks yet
    check.poll(True, 10.0)
    check.poll(True, 10.5)
    assert check.result is None
    sum(i * i for i in range(200_000))  # some CPU of this process between the readings
    check.poll(True, 11.0)
    check.poll(True, 12.0)
    assert len(said) == 1 and check.result["seconds"] == 1.0
    assert check.result["used_cores"]["me"] >= 0 and check.result["waited_cores"]["me"] >= 0


def test_a_process_that_is_gone_is_left_out():
    assert set(read_usage({"me": os.getpid(), "none": 2 ** 22 + 7})) == {"me"}
