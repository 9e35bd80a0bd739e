"""The runner's first-second capacity check (fad_runner.capacity): its arithmetic and its
verdict, on readings made up here and on this machine's own /proc."""

import os

from fad_runner.capacity import HEADROOM, FirstSecond, capacity, cpu_seconds, describe_capacity

BEFORE = ({"fad_plant": 1.0, "fad_human": 2.0, "fad_analysis": 3.0}, 10.0)


def after(others: float) -> tuple:
    return ({"fad_plant": 1.3, "fad_human": 2.2, "fad_analysis": 3.2, "gone": 9.0},
            10.0 + others)


def test_capacity_is_what_each_process_used_and_what_the_others_left():
    result = capacity(BEFORE, after(0.4), 0.5, 2)
    assert result["used_cores"] == {"fad_plant": 0.6, "fad_human": 0.4, "fad_analysis": 0.4}
    assert (result["used"], result["others"], result["available"]) == (1.4, 0.8, 1.2)


def test_a_graph_without_headroom_is_told_so_with_the_knobs():
    short, line = describe_capacity(capacity(BEFORE, after(1.0), 1.0, 2))
    assert not short and "used 0.70 cores" in line and "of the 1.00 that" in line
    assert "(70%)" in line and "fad_plant 0.30" in line
    short, line = describe_capacity(capacity(BEFORE, after(2.0 - 0.7 / HEADROOM + 0.01),
                                             1.0, 2))
    assert short and "lockstep, --compose, or fewer readers" in line


def test_a_machine_with_nothing_left_is_short_whatever_the_graph_uses():
    short, line = describe_capacity(capacity(BEFORE, after(2.5), 1.0, 2))
    assert short and "of the -0.50 that" in line


def test_a_starved_graph_needs_what_its_missed_ticks_would_have_cost():
    result = capacity(BEFORE, after(1.0), 1.0, 2, ticks=500, rate=1000.0)
    assert (result["used"], result["needed"], result["ticks_due"]) == (0.7, 1.4, 1000)
    short, line = describe_capacity(result)
    assert short and "in 500 of its 1000 ticks: 1.40 for them all" in line and "(140%)" in line
    assert capacity(BEFORE, after(1.0), 1.0, 2, ticks=1000, rate=1000.0)["needed"] == 0.7


def test_the_first_second_is_read_from_the_first_tick_on_and_said_once():
    said = []
    check = FirstSecond({"me": os.getpid()}, 1000.0, lambda short, line: said.append(line))
    check.poll(0, 0.0)
    assert check.before is None  # nothing ticks yet
    check.poll(3, 10.0)
    check.poll(500, 10.5)
    assert check.result is None
    check.poll(1003, 11.0)
    check.poll(2000, 12.0)
    assert len(said) == 1 and check.result["seconds"] == 1.0 and check.result["ticks"] == 1000
    assert set(check.result["used_cores"]) == {"me"} and check.result["others"] >= 0


def test_a_process_that_is_gone_is_left_out_and_the_others_are_counted():
    ours, others = cpu_seconds({"me": os.getpid(), "none": 2 ** 22 + 7})
    assert set(ours) == {"me"} and ours["me"] > 0
    # pid 1 is another process of this machine: its CPU time is among the others'
    with open("/proc/1/stat") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()
    assert others >= (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
