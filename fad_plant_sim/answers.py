"""Which motor command and hand position the plant applies in each tick (pure Python).

Both answer one of the plant's states: the controller's command is stamped like the state
it answers, the human's hand position one tick later. With `pipeline` L the step from
state k to k + 1 applies the answers to state k - L (L = 0: the same tick, a round trip
per tick; L = 1: the previous state's, so that every answer has a tick to arrive and, in
lockstep, two ticks are in flight). Before the first answers (k < L) the values at rest
stand in for them. Keys are the plant's tick index of the answered state, in both modes.
"""

from __future__ import annotations

__all__ = ["Answers"]


class Answers:
    def __init__(self, latency: int, rest_motor: float, rest_hand: float):
        self.latency = latency
        self.motor: dict[int, float] = {k: rest_motor for k in range(-latency, 0)}
        self.hand: dict[int, float] = {k: rest_hand for k in range(-latency, 0)}

    def answered(self, k: int) -> int:
        """The state whose answers the step from state k applies."""
        return k - self.latency

    def missing(self, k: int) -> list[str]:
        """'motor force' and/or 'hand position', where the step from k still needs them."""
        j = self.answered(k)
        return [name for name, inbox in (("motor force", self.motor),
                                         ("hand position", self.hand)) if j not in inbox]

    def take(self, k: int, held_motor: float, held_hand: float) -> tuple[float, float]:
        """(F_A, y_h at the end of the tick) for the step from k; an answer not in is
        replaced by the `held_*` value. Answers to older states are dropped."""
        j = self.answered(k)
        motor = self.motor.pop(j, held_motor)
        hand = self.hand.pop(j, held_hand)
        for inbox in (self.motor, self.hand):
            for old in [key for key in inbox if key < j]:
                del inbox[old]
        return motor, hand
