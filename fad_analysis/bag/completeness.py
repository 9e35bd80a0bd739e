"""Is every tick of a recorded run in the bag? The stamps each tick topic must hold.

The plant publishes its state and force-sensor sample together, stamped alike: what it
published is the union of the two (in lockstep also every tick from 0 to its last, since a
lockstep stamp is a tick index). The controller answers each state with a command stamped
like it; the human answers each force sample with a state stamped one tick later (its own
first state, at tick 0, comes before the run). A lockstep run ends at the plant's tick
N - 1, which the human does not answer. Stamps beyond these (the realtime human's first
state, stamped by the wall clock before the plant's first tick; commands of the safe state,
stamped by the wall clock) are not checked.

A realtime tick lost on both plant topics at once leaves no trace in the stamps (a
recorder stopped longer than the writers' history loses every topic's samples of those
ticks): the plant's own count of the ticks it published, in its last health report, says it.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from fad_msgs_py.names import FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, NODE_NAMES, PLANT_STATE

__all__ = ["expected_stamps", "until_the_stop", "missing_stamps", "describe_missing",
           "unrecorded_ticks", "off_the_run", "on_the_run", "is_sorted"]

#: Runs of missing stamps a problem line names before it says how many more there are.
SHOWN_RUNS = 3


def is_sorted(values: np.ndarray) -> bool:
    """Ascending (ties allowed): a recorder's file order is time order but for a fault,
    and an hour of 1 kHz stamps is 29 MB a copy that sorting it again would cost."""
    return values.size < 2 or bool(np.all(values[1:] >= values[:-1]))


def _plant_stamps(stamps: Mapping[str, Sequence[int]]) -> np.ndarray:
    """The ticks the bag holds of the plant: the union of its two topics' stamps (ns)."""
    states, forces = (np.asarray(stamps.get(topic, ()), dtype=np.int64)
                      for topic in (PLANT_STATE, FORCE_SENSOR))
    if np.array_equal(states, forces) and is_sorted(states) and (
            states.size < 2 or np.all(states[1:] != states[:-1])):
        return states  # the usual bag: no sort, no copy
    return np.union1d(states, forces)


def expected_stamps(stamps: Mapping[str, Sequence[int]], period: int, lockstep: bool,
                    ticks: int | None = None, unanswered: int = 0) -> dict[str, np.ndarray]:
    """Per tick topic, the stamps (ns) it must hold given what the plant published.
    `ticks`: a lockstep run's length N (its last tick, N - 1, has no human answer).
    `unanswered`: how many of the plant's last states may lack their answers (a lockstep
    run stopped early: the plant stepped past a state only once it had its answers, so it
    may have published `pipeline` + 1 states that were never answered)."""
    published = _plant_stamps(stamps)
    if lockstep:
        published = published[on_the_run(published, period, ticks)]
    if not published.size:
        return {}
    if lockstep:
        published = np.arange(0, published.max() + period, period, dtype=np.int64)
    asked = published[:published.size - unanswered]
    answered = asked + period
    if lockstep:
        answered = answered[answered <= (ticks - 1) * period] if ticks else answered
        # the human's first state, at tick 0, before its answers (sorted already: no
        # union1d, whose sort of an hour's stamps cost two more copies)
        answered = answered if answered.size and answered[0] == 0 else np.concatenate(
            [np.zeros(1, dtype=np.int64), answered])
    return {PLANT_STATE: published, FORCE_SENSOR: published, MOTOR_FORCE: asked,
            HUMAN_STATE: answered}


def until_the_stop(expected: Mapping[str, np.ndarray], period: int,
                   margin: int) -> dict[str, np.ndarray]:
    """`expected_stamps` of a recording that stopped before the run's end (its disk full):
    the ticks before the last `margin` the bag holds of the plant, whose second topic and
    answers may have come after the recorder stopped writing."""
    cut = int(expected[PLANT_STATE][-1]) - margin * period
    return {topic: stamps[stamps <= cut + (period if topic == HUMAN_STATE else 0)]
            for topic, stamps in expected.items()}


def on_the_run(values: np.ndarray, period: int, ticks: int | None) -> np.ndarray:
    """Which lockstep stamps are one of the run's ticks: a multiple of the period from 0 to
    the tick after its last (N, when the run's length is known: a record of the scheme's
    N + 1 states holds it)."""
    last = np.iinfo(np.int64).max if ticks is None else ticks * period
    return (values >= 0) & (values <= last) & (values % period == 0)


def off_the_run(stamps: Mapping[str, Sequence[int]], period: int,
                ticks: int | None) -> list[str]:
    """Lockstep: a problem line for each tick topic holding samples stamped on no tick of
    the run (not the graph's own: a second writer's, stamped by the wall clock; a
    NaN-stamped or garbled one). They are left out of what the plant published: one
    wall-clock stamp had made the ticks owed 1.8e12 (a 13 TiB array)."""
    problems = []
    for topic in (PLANT_STATE, FORCE_SENSOR, MOTOR_FORCE, HUMAN_STATE):
        values = np.asarray(stamps.get(topic, ()), dtype=np.int64)
        foreign = values[~on_the_run(values, period, ticks)]
        if foreign.size:
            problems.append(f"{topic}: {foreign.size} samples stamped on no tick of the run "
                            f"(the first at {foreign[0] * 1e-9:.9g} s): not the graph's own")
    return problems


def missing_stamps(stamps: Mapping[str, Sequence[int]], period: int, lockstep: bool,
                   ticks: int | None = None, unanswered: int = 0,
                   expected: Mapping[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Per tick topic with any, the expected stamps (ns) that are not in the bag
    (`expected`: `expected_stamps`' answer for the same arguments, if at hand)."""
    missing = {}
    if expected is None:
        expected = expected_stamps(stamps, period, lockstep, ticks, unanswered)
    for topic, expected in expected.items():
        gone = _absent(expected, np.asarray(stamps.get(topic, ()), dtype=np.int64))
        if gone.size:
            missing[topic] = gone
    return missing


def _absent(expected: np.ndarray, held: np.ndarray) -> np.ndarray:
    """The stamps of `expected` (sorted, unique) that `held` lacks: by binary search when
    `held` is sorted (no sorted copy of both, as setdiff1d makes)."""
    if not is_sorted(held):
        return np.setdiff1d(expected, held)
    if not held.size:
        return expected
    if held.size == expected.size and np.array_equal(held, expected):
        return expected[:0]  # the usual bag: nothing missing, no index arrays
    where = np.searchsorted(held, expected)
    np.minimum(where, held.size - 1, out=where)
    return expected[held[where] != expected]


def unrecorded_ticks(stamps: Mapping[str, Sequence[int]], published: int) -> str | None:
    """A problem line if the bag holds fewer of the plant's ticks (on either plant topic)
    than the `published` ticks its health reported; None otherwise. A report older than
    the bag's end counts fewer ticks than the bag holds, so it never reads as a loss."""
    recorded = _plant_stamps(stamps).size
    if recorded >= published:
        return None
    return (f"{published - recorded} of the {published} ticks {NODE_NAMES['plant']} published "
            "(its last health report) are on none of its topics in the bag: lost by the recorder")


def _runs(values: np.ndarray, period: int) -> list[tuple[int, int]]:
    """Contiguous runs (first, last) of sorted stamps `period` apart."""
    breaks = np.flatnonzero(np.diff(values) != period)
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [values.size - 1]])
    return [(int(values[a]), int(values[b])) for a, b in zip(starts, ends)]


def describe_missing(topic: str, gone: np.ndarray, expected: int, period: int,
                     lockstep: bool, origin: int = 0) -> str:
    """One problem line: how many stamps are missing and where (ticks in lockstep, seconds
    from the run's first state, `origin` ns, in realtime)."""
    def at(stamp: int) -> str:
        return str(stamp // period) if lockstep else f"{(stamp - origin) * 1e-9:.3f} s"

    runs = _runs(gone, period)
    where = ", ".join(at(a) if a == b else f"{at(a)}-{at(b)}" for a, b in runs[:SHOWN_RUNS])
    if len(runs) > SHOWN_RUNS:
        where += f" and {len(runs) - SHOWN_RUNS} more runs"
    unit = "ticks" if lockstep else "at"
    return (f"{topic}: {gone.size} of its {expected} expected samples missing ({unit} "
            f"{where}): lost by the recorder or never sent")
