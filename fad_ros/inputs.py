"""What a node accepts from a topic: decoded, finite and within the physical limits, or nothing.

A NaN force, an absurd position or a malformed message (a JointState without the joint it
should carry) is never integrated or passed on: `InputCheck` returns None for it, counts it
per topic and keeps the reason; in realtime the node drops the sample (not integrated, not
answered, not an arrival), in lockstep it answers that tick with its last good value (the
loop must go on); a refused motor command sends the plant's drive to the safe state.
In realtime mode `StaleInputs` says which inputs stopped arriving.
No node and no graph: testable on bytes alone.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any, Mapping

from fad_msgs_py.codec import Malformed, decode_force, decode_hand, decode_plant_state

__all__ = ["InputCheck", "StaleInputs"]


class InputCheck:
    """Reads the loop's raw CDR samples (`codec`) and checks their values.

    Each reader returns (stamp in ns, value): the stamp is None only when the blob is not
    the topic's message at all; the value is None when it is refused.
    """

    def __init__(self, params: Mapping[str, Any]):
        self.limits: dict[str, float] = {}
        self.rejected: Counter[str] = Counter()
        self.last_reason = ""
        self.last_kind = ""  # the reason without its value: 'out-of-range force on /topic'
        self.read = 0  # samples read: a node asked to stop waits for this to stand still
        self.retune(params)

    def retune(self, params: Mapping[str, Any]) -> None:
        self.limits = {"position": params["max_position"], "velocity": params["max_velocity"],
                       "force": params["max_force"]}

    def force(self, topic: str, blob: bytes) -> tuple[int | None, float | None]:
        """F (N) of a WrenchStamped. (A good sample, the human's every tick, takes the
        short way: one comparison, false for NaN, infinity and an out-of-range value.)"""
        self.read += 1
        try:
            stamp, force = decode_force(blob)
        except Malformed as exc:
            return exc.stamp, self._reject(topic, str(exc), "malformed")
        if abs(force) <= self.limits["force"]:
            return stamp, force
        return stamp, self._values(topic, (force,), ("force",))

    def plant_state(self, topic: str, blob: bytes
                    ) -> tuple[int | None, tuple[float, float] | None]:
        """(y_e, y_e') of the carriage's JointState."""
        return self._checked(topic, blob, decode_plant_state, ("position", "velocity"))

    def hand_position(self, topic: str, blob: bytes) -> tuple[int | None, float | None]:
        """y_h (m) of the arm's JointState."""
        return self._checked(topic, blob, decode_hand, ("position",))

    def _checked(self, topic, blob, decode, kinds):
        self.read += 1
        try:
            stamp, *values = decode(blob)
        except Malformed as exc:
            return exc.stamp, self._reject(topic, str(exc), "malformed")
        return stamp, self._values(topic, values, kinds)

    def _values(self, topic, values, kinds):
        """The decoded `values` (one, or a tuple), or None when one of them is not finite
        or out of its limit (counted, its reason kept)."""
        for value, kind in zip(values, kinds):
            if not math.isfinite(value):
                return self._reject(topic, f"a non-finite {kind} ({value})",
                                    f"non-finite {kind}")
            if abs(value) > self.limits[kind]:
                return self._reject(topic, f"an out-of-range {kind} ({value:.6g}, "
                                           f"limit {self.limits[kind]:g})",
                                    f"out-of-range {kind}")
        return tuple(values) if len(values) > 1 else values[0]

    def _reject(self, topic: str, what: str, kind: str) -> None:
        self.rejected[topic] += 1
        self.last_reason = f"rejected {what} on {topic}"
        self.last_kind = f"{kind} on {topic}"
        return None


# s after a starvation of its own in which a node's report of a silent peer says so
STARVATION_AFTERMATH = 2.0


class StaleInputs:
    """When each input topic last delivered, and which are older than `stale_timeout`.

    A topic is watched from its first arrival on (a slow start-up is the start-up
    watchdog's business); `sources` names who published it then, for the report.

    `answers` are the topics that answer states this node publishes (the plant's motor
    command and hand position): one of those is silent only while it owes an answer, so
    its age runs from the first state `sent` after its last arrival. A node that stopped
    publishing (stuck in its own writer) blames no peer for the answers it never asked."""

    def __init__(self, timeout: float, answers=()):
        self.timeout = timeout
        self.answers = frozenset(answers)
        self.last: dict[str, float] = {}
        # answer topic -> when the first state since its last arrival went out (None: none
        # has), and how many have gone out since
        self.owed: dict[str, float | None] = {}
        self.unanswered: dict[str, int] = {}
        self.sources: dict[str, str] = {}
        self.starved = 0  # times this node itself was starved past half the timeout
        self.longest_starvation = 0.0  # s
        self.last_starvation = None  # (when it ended, how long it was), monotonic s

    def arrived(self, topic: str, now: float) -> None:
        self.last[topic] = now
        if topic in self.answers:
            self.unanswered[topic] = 0
            self.owed[topic] = None

    def sent(self, now: float) -> None:
        """This node published a state now: every answer topic watched owes an answer.
        (Called from the tick thread while arrivals come on the executor's: a tuple of the
        keys, never the dict itself, is iterated.)"""
        for topic in tuple(self.owed):
            if self.owed[topic] is None:
                self.owed[topic] = now
            self.unanswered[topic] = self.unanswered.get(topic, 0) + 1

    def starved_for(self, gap: float, now: float) -> None:
        """This node's own checks were `gap` s apart: it was starved (the machine stalled,
        or this process), so its inputs' silence over that gap is no evidence against its
        peers. Their ages restart after it."""
        self.starved += 1
        self.longest_starvation = max(self.longest_starvation, gap)
        self.last = {topic: t + gap for topic, t in self.last.items()}
        self.owed = {topic: None if t is None else t + gap for topic, t in self.owed.items()}
        self.last_starvation = (now, gap)

    def recently_starved(self, now: float) -> str:
        """Why a silence right after our own starvation may be no peer's fault: peers
        stalled with us (a whole-machine stall) are still catching up. '' otherwise."""
        if self.last_starvation is None:
            return ""
        ended, gap = self.last_starvation
        if now - ended > max(STARVATION_AFTERMATH, 5 * self.timeout):
            return ""
        return (f"; this node was itself starved for {1e3 * gap:.0f} ms until "
                f"{1e3 * (now - ended):.0f} ms before: the machine, not only its peers, "
                "may have stalled")

    def stale(self, now: float) -> list[tuple[str, float]]:
        """[(topic, age in s)] of the inputs older than the timeout; an answer topic's age
        runs from the first state it has not answered."""
        ages = ((topic, now - t) for topic, t in self.last.items() if topic not in self.answers)
        owed = ((topic, now - t) for topic, t in self.owed.items() if t is not None)
        return [(topic, age) for topic, age in (*ages, *owed) if age > self.timeout]

    def describe(self, stale: list[tuple[str, float]], now: float) -> str:
        return "; ".join(f"nothing on {topic} for {1e3 * age:.0f} ms (from "
                         f"{self.sources.get(topic, 'its publisher')}: stopped or stalled"
                         + (f"; {self.unanswered.get(topic, 0)} of our states unanswered"
                            if topic in self.answers else "") + ")"
                         for topic, age in stale) + self.recently_starved(now)
