"""Is every tick in the bag? The stamps a recorded run must hold, and the report's problems."""

import numpy as np
import pytest

from bag_support import TICK_TOPICS, write_bag
from fad_analysis.bag.completeness import (describe_missing, expected_stamps, missing_stamps,
                                           off_the_run)
from fad_analysis.bag.report import analyse
from fad_msgs_py.params import defaults
from fad_msgs_py.topics import FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, PLANT_STATE

PERIOD = 1_000_000


def lockstep_run(ticks: int) -> dict[str, np.ndarray]:
    """What a complete lockstep run publishes: the human's states 0 .. N-1 (its first, then
    one answer per force sample but the last)."""
    every = np.arange(ticks, dtype=np.int64) * PERIOD
    return {PLANT_STATE: every, FORCE_SENSOR: every, MOTOR_FORCE: every, HUMAN_STATE: every}


def realtime_run(start: int, ticks: int, skipped=()) -> dict[str, np.ndarray]:
    """A realtime run's stamps: wall clock, skipped ticks left out by the plant itself; the
    human answers every force sample one tick later, and its first state is stamped 0."""
    index = np.setdiff1d(np.arange(ticks), skipped)
    states = start + index.astype(np.int64) * PERIOD
    return {PLANT_STATE: states, FORCE_SENSOR: states, MOTOR_FORCE: states,
            HUMAN_STATE: np.concatenate([[0], states + PERIOD])}


def test_a_complete_lockstep_run_misses_nothing():
    assert missing_stamps(lockstep_run(500), PERIOD, True, 500) == {}
    expected = expected_stamps(lockstep_run(500), PERIOD, True, 500)
    assert all(s.size == 500 for s in expected.values())


def test_a_second_writers_wall_clock_stamps_are_named_not_owed_in_lockstep():
    """A second writer on a lockstep run's force-sensor topic (bench/chaos.py's bad inputs:
    stamped by the wall clock, 1.8e18 ns) had the runner's end-of-run check owe 1.8e12
    ticks, a 13 TiB array, and end in a traceback: its samples are named and left out."""
    run = lockstep_run(500)
    wall = 1_798_120_423_114_000_000
    run[FORCE_SENSOR] = np.concatenate([run[FORCE_SENSOR], [wall, wall + 1]])
    run[HUMAN_STATE] = np.concatenate([run[HUMAN_STATE], [-PERIOD, 3 * PERIOD + 1]])
    expected = expected_stamps(run, PERIOD, True, 500)
    assert all(s.size == 500 for s in expected.values())
    assert missing_stamps(run, PERIOD, True, 500) == {}
    problems = off_the_run(run, PERIOD, 500)
    assert len(problems) == 2, problems
    assert problems[0].startswith(f"{FORCE_SENSOR}: 2 samples stamped on no tick of the run "
                                  "(the first at 1.79812042e+09 s)"), problems
    assert problems[1].startswith(f"{HUMAN_STATE}: 2 samples"), problems
    assert off_the_run(lockstep_run(500), PERIOD, 500) == []


def test_a_realtime_run_with_skipped_ticks_misses_nothing():
    """The plant skips ticks to catch up with the wall clock: no sample of them is owed."""
    run = realtime_run(1_797_000_000_000_000_000, 3000, skipped=range(1200, 1260))
    assert missing_stamps(run, PERIOD, False) == {}


def test_a_lost_tail_and_a_lost_middle_are_found_with_their_ranges():
    start = 1_797_000_000_000_000_000
    run = realtime_run(start, 3000)
    run[HUMAN_STATE] = run[HUMAN_STATE][:-489]  # the recorder lost the human's last 489
    run[MOTOR_FORCE] = np.delete(run[MOTOR_FORCE], [10, 11, 12, 500])
    missing = missing_stamps(run, PERIOD, False)
    assert sorted(missing) == [MOTOR_FORCE, HUMAN_STATE]
    assert missing[HUMAN_STATE].size == 489
    assert missing[MOTOR_FORCE].tolist() == [start + k * PERIOD for k in (10, 11, 12, 500)]
    line = describe_missing(HUMAN_STATE, missing[HUMAN_STATE], 3000, PERIOD, False, start)
    assert "489 of its 3000 expected samples missing (at 2.512 s-3.000 s)" in line
    line = describe_missing(MOTOR_FORCE, missing[MOTOR_FORCE], 3000, PERIOD, False, start)
    assert "(at 0.010 s-0.012 s, 0.500 s)" in line


def test_a_tick_lost_on_both_plant_topics_is_found_in_lockstep():
    """In lockstep a stamp is a tick: ticks 0 .. last are owed even where every topic lost
    one (a realtime gap of both would be a skipped tick)."""
    run = {t: np.delete(s, 7) for t, s in lockstep_run(100).items()}
    missing = missing_stamps(run, PERIOD, True, 100)
    assert {t: s.tolist() for t, s in missing.items()} == {
        t: [7 * PERIOD] for t in TICK_TOPICS}
    assert "ticks 7)" in describe_missing(PLANT_STATE, missing[PLANT_STATE], 100, PERIOD, True)


def test_the_report_names_the_loss_and_a_run_cut_short(tmp_path):
    run = lockstep_run(1500)  # of 2000 ticks: the human owes the answer to tick 1499 too
    run[HUMAN_STATE] = run[HUMAN_STATE][:1100]
    params = {**defaults(), "duration": 2.0}
    write_bag(tmp_path / "lossy", run, params)
    problems = analyse(tmp_path / "lossy")["problems"]
    assert any(p.startswith(f"{HUMAN_STATE}: 401 of its 1501 expected samples missing "
                            "(ticks 1100-1500)") for p in problems), problems
    assert "the run stopped at tick 1499 of 0..1999" in problems, problems
    write_bag(tmp_path / "whole", lockstep_run(2000), params)
    assert analyse(tmp_path / "whole")["problems"] == []


def test_the_runners_end_check_finds_what_the_report_finds(tmp_path):
    """`recording_problems` (a run's end, without the analysis) lists the same problems
    as the full report, and none for a whole bag."""
    from fad_analysis.bag.report import recording_problems
    params = {**defaults(), "mode": "realtime", "duration": 1.0}
    run = realtime_run(1_797_000_000 * 10**9, 1000)
    run[FORCE_SENSOR] = np.delete(run[FORCE_SENSOR], np.arange(300, 340))  # lost by it
    write_bag(tmp_path / "lossy", run, params)
    found = recording_problems(tmp_path / "lossy")
    assert found == analyse(tmp_path / "lossy")["problems"]
    assert len(found) == 1 and found[0].startswith(
        f"{FORCE_SENSOR}: 40 of its 1000 expected samples missing (at 0.300 s-0.339 s)"), found
    write_bag(tmp_path / "whole", realtime_run(1_797_000_000 * 10**9, 1000), params)
    assert recording_problems(tmp_path / "whole") == []


def test_a_realtime_span_lost_on_every_topic_is_found_from_the_plants_count(tmp_path):
    """A recorder stopped longer than the writers' history loses the same ticks on every
    topic: no stamp is owed by another, but the plant's health counts what it published.
    Its skipped ticks are in neither count."""
    from fad_analysis.bag.report import recording_problems
    params = {**defaults(), "mode": "realtime", "duration": 3.0}
    skipped = range(100, 160)
    run = realtime_run(1_797_000_000 * 10**9, 3000, skipped=skipped)
    published = run[PLANT_STATE].size
    gone = run[PLANT_STATE][1000:1700]  # 700 ticks, with the human's answers to them
    lossy = {t: s[~np.isin(s, gone + (PERIOD if t == HUMAN_STATE else 0))]
             for t, s in run.items()}
    assert missing_stamps(lossy, PERIOD, False) == {}  # what the stamps alone cannot see
    write_bag(tmp_path / "lossy", lossy, params, plant_ticks=published)
    assert recording_problems(tmp_path / "lossy") == [
        f"700 of the {published} ticks fad_plant published (its last health report) are on "
        "none of its topics in the bag: lost by the recorder"]
    write_bag(tmp_path / "whole", run, params, plant_ticks=published)
    assert recording_problems(tmp_path / "whole") == []
    write_bag(tmp_path / "early", run, params, plant_ticks=published - 500)  # an older report
    assert recording_problems(tmp_path / "early") == []


def test_a_lockstep_run_ended_early_owes_everything_but_its_answers_in_flight(tmp_path):
    """Ended by a fault or Ctrl-C, a lockstep run's last `pipeline` + 1 states may be
    unanswered and its length is not owed; a gap before them is the recorder's."""
    from fad_analysis.bag.report import recording_problems
    params = {**defaults(), "duration": 2.0}
    in_flight = params["pipeline"] + 1
    run = lockstep_run(1500)
    run[MOTOR_FORCE] = run[MOTOR_FORCE][:-in_flight]
    run[HUMAN_STATE] = run[HUMAN_STATE][:1500 - in_flight + 1]  # its stamps are one later
    write_bag(tmp_path / "ended", run, params)
    assert recording_problems(tmp_path / "ended", ended_early=True) == []
    owed = recording_problems(tmp_path / "ended")  # as if it had gone well: it did not
    assert "the run stopped at tick 1499 of 0..1999" in owed and len(owed) == 3, owed
    run[HUMAN_STATE] = run[HUMAN_STATE][:1100]  # lost by the recorder, as in CI 2026-12-17
    write_bag(tmp_path / "lossy", run, params)
    assert recording_problems(tmp_path / "lossy", ended_early=True) == [
        f"{HUMAN_STATE}: {1500 - in_flight - 1100 + 1} of its {1500 - in_flight + 1} expected "
        f"samples missing (ticks 1100-{1500 - in_flight}): lost by the recorder or never "
        "sent"]


def test_a_change_the_recorder_never_heard_of_is_taken_from_the_nodes_health(tmp_path):
    """A parameter set during start-up is in force but can miss the recorder's reader of
    /parameter_events; each node repeats its changes in its health, so the report predicts
    with it (before: K_A 125 from the recorded parameters, 1.9097 N expected against 1.5914
    N measured at K_A 150)."""
    params = {**defaults(), "mode": "lockstep", "duration": 1.0}
    run = lockstep_run(1000)
    write_bag(tmp_path / "bag", run, params, plant_ticks=1000,
              plant_health={"param KA": "150.0"})
    report = analyse(tmp_path / "bag")
    assert report["params"]["KA"] == 150.0
    assert report["parameter_changes"] == [["/fad_plant", "KA", 150.0]]


def test_an_intruder_the_graph_named_late_is_named_in_the_report(tmp_path):
    """The plant trips on a second motor writer before the graph has its node's name (by
    GID then); a later health report of the plant names it. The report gives the name (the
    bag report had said _NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_ of a writer the same
    bag named /_ros2cli_20829)."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    from fad_msgs_py.names import COMMAND_INTRUDER, HEALTH_SUFFIX, NODE_NAMES
    unnamed = "node _NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_ (gid 01.0f.aa.3c)"
    named, ours = "node /_ros2cli_20829 (gid 01.0f.aa.3c)", "node /other (gid 01.0f.bb.01)"

    def plant_error(message, intruders):
        return DiagnosticStatus(level=DiagnosticStatus.ERROR, message=message,
                                name=NODE_NAMES["plant"] + HEALTH_SUFFIX,
                                values=[KeyValue(key="tripped_at", value="0.5"),
                                        KeyValue(key=COMMAND_INTRUDER, value=intruders)])
    refused = ("safe state: motor commands refused: /fad/controller/motor_force is also "
               f"published by {unnamed}, {ours}")
    params = {**defaults(), "mode": "lockstep", "duration": 1.0}
    write_bag(tmp_path / "bag", lockstep_run(1000), params, statuses=[
        (500_000_000, plant_error(refused, f"{unnamed}, {ours}")),
        (700_000_000, plant_error(f"intruder: {named}", f"{named}, {ours}"))])
    report = analyse(tmp_path / "bag")
    reason = report["safe_state"]["reason"]
    assert reason == refused.replace(unnamed, named), reason
    assert report["health"]["fad_plant"]["first_error"] == reason


def test_stamps_out_of_order_or_repeated_give_what_sorted_ones_give():
    """The reads that skip a sort for stamps in file order (an hour of record is 29 MB a
    copy) against the same stamps shuffled and with repeats: the same missing stamps,
    from the binary search and from setdiff1d."""
    rng = np.random.default_rng(30)
    run = lockstep_run(5000)
    for topic in TICK_TOPICS:
        run[topic] = np.delete(run[topic], rng.choice(5000, 40, replace=False))
    found = missing_stamps(run, PERIOD, lockstep=True, ticks=5000)
    shuffled = {t: np.concatenate([rng.permutation(s), s[:7]]) for t, s in run.items()}
    again = missing_stamps(shuffled, PERIOD, lockstep=True, ticks=5000)
    assert found.keys() == again.keys() and all(np.array_equal(found[t], again[t]) for t in found)
    assert sum(g.size for g in found.values()) >= 40 * 3  # every topic's 40, less overlaps


def test_a_lockstep_report_reads_the_runs_own_samples_not_a_second_writers(tmp_path):
    """An absurd force sample stamped by the wall clock, as a second writer sends it: the
    report names it and its force is the graph's own (the "last second" had been such a
    sample's: a NaN one's gave "human force nan N")."""
    params = {**defaults(), "mode": "lockstep", "duration": 2.0}
    run = lockstep_run(2000)
    forces = np.full(2000, 1.9)
    run[FORCE_SENSOR] = np.concatenate([run[FORCE_SENSOR], [1_798_120_423_114_000_000]])
    write_bag(tmp_path / "intruded", run, params,
              values={FORCE_SENSOR: np.concatenate([forces, [-3e7]])})
    report = analyse(tmp_path / "intruded")
    assert any("1 samples stamped on no tick of the run" in p for p in report["problems"])
    assert report["steady_force"] == pytest.approx(1.9), report["steady_force"]
