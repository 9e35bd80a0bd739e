"""An operator who changes during a run: the arm's parameters as a function of run time.

The schedule is one line of text, so that it is one ROS string parameter, a scenario
value and a `--set` value alike: changes separated by ``;``, each ``AT RAMP NAME=VALUE
...`` (seconds of run time, seconds of linear ramp from the values in force at AT, then
the new values). ``"8 4 Gp=3 Gv=0.6 K=6 B=1.4"`` stiffens the paper's operator from 8 s
to 12 s. The values in force at tick k are those at t = k h: the model holds them over the
tick, so a lockstep run stays deterministic and the truth is a function of the recorded
parameters alone.
"""

from __future__ import annotations

from typing import Mapping, NamedTuple

__all__ = ["OPERATOR", "Change", "parse_schedule", "operator_at", "largest"]

#: The arm's parameters a schedule may change (eqs. 3-4).
OPERATOR = ("J", "B", "K", "Gp", "Gv", "d1", "d2")
MAX_CHANGES = 100


class Change(NamedTuple):
    at: float  # s of run time the ramp begins
    ramp: float  # s the ramp lasts (0: a step)
    values: dict[str, float]  # the operator's parameters it ends at


def parse_schedule(text: str) -> tuple[Change, ...]:
    """The changes of `text` in time order, or ValueError saying what is wrong (the
    values' own rules are the parameter table's: `fad_msgs_py.params.validate`)."""
    changes = []
    for number, part in enumerate((p.strip() for p in text.split(";") if p.strip()), 1):
        words = part.split()
        if len(words) < 3:
            raise ValueError(f"change {number} ({part!r}) must be 'AT RAMP NAME=VALUE ...'")
        try:
            at, ramp = float(words[0]), float(words[1])
        except ValueError:
            raise ValueError(f"change {number} ({part!r}): AT and RAMP must be numbers of "
                             "seconds") from None
        if not (0.0 <= at <= 86400.0 and 0.0 <= ramp <= 86400.0):
            raise ValueError(f"change {number}: AT and RAMP must be 0 to 86400 s "
                             f"(got {words[0]} {words[1]})")
        values = {}
        for word in words[2:]:
            name, sep, value = word.partition("=")
            if not sep or name not in OPERATOR:
                raise ValueError(f"change {number}: {word!r} must be NAME=VALUE with NAME "
                                 f"one of {', '.join(OPERATOR)}")
            if name in values:
                raise ValueError(f"change {number} sets {name} twice")
            try:
                values[name] = float(value)
            except ValueError:
                raise ValueError(f"change {number}: {name} must be a number "
                                 f"(got {value!r})") from None
        if changes and at < changes[-1].at + changes[-1].ramp:
            raise ValueError(f"change {number} begins at {at:g} s, before change "
                             f"{number - 1} has ended: changes must follow each other")
        changes.append(Change(at, ramp, values))
    if len(changes) > MAX_CHANGES:
        raise ValueError(f"{len(changes)} changes; the limit is {MAX_CHANGES}")
    return tuple(changes)


def operator_at(base: Mapping[str, float], changes: tuple[Change, ...],
                t: float) -> dict[str, float]:
    """The operator's parameters in force at run time t (s): `base` until the first
    change, each change ramped linearly from the values in force at its start."""
    now = {name: float(base[name]) for name in OPERATOR}
    for change in changes:
        if t < change.at:
            break
        share = 1.0 if change.ramp == 0.0 else min(1.0, (t - change.at) / change.ramp)
        now.update({name: now[name] + share * (value - now[name])
                    for name, value in change.values.items()})
    return now


def largest(base: Mapping[str, float], changes: tuple[Change, ...], name: str) -> float:
    """The largest value `name` takes over the run (a delay queue's length)."""
    return max([float(base[name])] + [c.values[name] for c in changes if name in c.values])
