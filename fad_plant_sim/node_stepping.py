"""The plant node's two ways to step the carriage, one object each, so that the node itself
has no mode branches: `LockstepStepping` (the master clock: step as soon as the answers a
step needs are in, publish /clock) and `RealtimeStepping` (a fixed-rate thread on the wall
clock that waits for late answers a little, then holds them).

Both hand the node the same step (`PlantNode.step`) with the answers the `pipeline` scheme
gives it, so the two modes describe one loop.
"""

from __future__ import annotations

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray

from fad_msgs_py.codec import encode_clock
from fad_msgs_py.conversions import tick_of_ns
from fad_msgs_py.names import RECORDER_HOLD
from fad_msgs_py.topics import (CLOCK, DIAGNOSTICS, DIAGNOSTICS_QOS, HUMAN_STATE, MOTOR_FORCE,
                                RECORDER_SLACK, loop_publisher)
from fad_plant_sim.plant import Diverged
from fad_ros.health import recorded_ticks_in
from fad_ros.lockstep import finish
from fad_ros.realtime import FixedRateLoop, tick_priority

__all__ = ["LockstepStepping", "RealtimeStepping"]

# Realtime: how many of our newest states an answer may refer to (older answers are late).
RECENT_STATES = 64


class LockstepStepping:
    """Simulated time: tick k + 1 follows as soon as the answers to state k - `pipeline`
    are in, and no recorder is `RECORDER_SLACK` ticks behind; the plant's stamps are
    /clock."""

    loop = None  # no thread of its own

    def __init__(self, node):
        self.node = node
        self.clock_publisher = loop_publisher(node, CLOCK)
        self.recorded: dict[str, int] = {}  # ticks each reporting recorder has recorded
        self.held_since: float | None = None  # when the run began to wait for one
        if node.params["recorders"]:
            node.create_subscription(DiagnosticArray, DIAGNOSTICS, self.on_diagnostics,
                                     DIAGNOSTICS_QOS)
        if node.governor_feed is not None:
            node.governor_feed.on_new = lambda: node.running and self.advance()

    def on_diagnostics(self, array: DiagnosticArray) -> None:
        self.recorded.update(recorded_ticks_in(array))
        if self.held_since is not None and not self.behind_recorder():
            self.held_since = None
            self.node.watchdog.progress()  # the hold was not the peers' doing
            self.node.health.changed()
            self.advance()

    def behind_recorder(self) -> bool:
        """Would our next step take us more than `RECORDER_SLACK` ticks ahead of a
        recorder? (One that never reported, e.g. `ros2 bag record`, is not waited for.)"""
        return bool(self.recorded) and \
            self.node.plant.k + 1 - min(self.recorded.values()) > RECORDER_SLACK

    def clock_heard(self) -> bool:
        """/clock has no reader in the loop, nor in the runner's observer (its summary does
        not need it, and every reader of a topic costs its writer): a recorder's reader,
        matched after its others, would miss the first ticks."""
        return self.node.heard(self.clock_publisher, CLOCK, self.node.params["recorders"])

    def start(self) -> None:
        node = self.node
        # the human's first state, stamped 0, answers "state -1": where the hand is
        node.plant.y_h = node.answers.hand[-1]
        node.publish(0)
        self.advance()

    def publish_clock(self, stamp: int) -> None:
        self.clock_publisher.publish(encode_clock(stamp))

    def now(self) -> float:
        """The fail-safe's time base (s): simulated."""
        return self.node.plant.k * self.node.plant.h

    def state_of(self, stamp: int) -> int:
        return tick_of_ns(stamp, self.node.params["rate"])

    def answer(self, topic: str, inbox: dict[int, float], k: int, value: float) -> None:
        inbox[k] = value
        if self.node.running:
            self.advance()

    def watch(self) -> None:
        """The watchdog: an answer the next step needs that does not come in time."""
        node = self.node
        if node.finished or self.held_since is not None:
            return  # a long hold is the recorder's fault: the runner says so
        k = node.plant.k
        missing = node.answers.missing(k)
        topics = tuple(t for name, t in (("motor force", MOTOR_FORCE),
                                         ("hand position", HUMAN_STATE)) if name in missing)
        node.watchdog.check(f"{' and '.join(missing)} answering state "
                            f"{node.answers.answered(k)}", topics)

    def advance(self) -> None:
        """Step and publish while the answers each step needs are in (and we are not asked
        to stop: the graph would go on answering)."""
        node = self.node
        while not node.finished and node.stopping is None:
            k = node.plant.k
            if k == node.ticks - 1:
                finish(node)
                return
            if node.answers.missing(k):
                return
            if node.governor_feed is not None and node.governor_feed.missing(k + 1) is not None:
                return  # its decision takes effect at state k + 1: on_new steps on
            if self.behind_recorder():
                if self.held_since is None:
                    self.held_since = time.monotonic()
                    node.health.changed()
                return
            try:
                node.step(node.plant.applied, node.plant.y_h)
            except Diverged as exc:
                node.fail(str(exc))
            node.publish((k + 1) * node.period)
            node.watchdog.progress()

    def health(self, values: dict[str, str]) -> None:
        if self.held_since is not None:
            name, ticks = min(self.recorded.items(), key=lambda item: item[1])
            values[RECORDER_HOLD] = (
                f"tick {self.node.plant.k + 1} waits for {name}, which has recorded "
                f"{ticks} ticks (the run keeps within {RECORDER_SLACK} of it, so that the "
                "bag loses none)")


class RealtimeStepping:
    """Wall-clock time: a fixed-rate thread steps over each tick with the answers the
    scheme gives it. An answer not in yet is waited for, up to `answer_wait` past the tick:
    on a shared machine the scheduler, not the peer, is nearly always why it is late, and a
    simulated device must not be destabilised by its simulator's lateness (a held command
    adds a tick of delay to the stiff K_A E loop). One later still is replaced by the newest
    value received, and counted; an input missing for `stale_timeout` trips the safe state
    (GraphNode, on the executor thread)."""

    def __init__(self, node):
        self.node = node
        self.loop = FixedRateLoop(node.params["rate"], self.on_tick,
                                  tick_priority(node.params["realtime_priority"]))
        # the newest inputs (held when an answer is late), and the tick of each recent
        # state by its wall-clock stamp
        self.latest_motor = node.plant.applied
        self.latest_hand = node.plant.y_h
        self.answer_arrived = threading.Condition()
        self.recent_states: dict[int, int] = {}  # stamp (ns) -> tick
        self.start_ns = None  # wall-clock time of the first tick (ns)
        # how often a tick waited for its answers or, after `answer_wait`, went on without
        self.waited_ticks = 0
        self.late = {MOTOR_FORCE: 0, HUMAN_STATE: 0}
        self.first_late_tick = None  # the first tick stepped on a held answer

    def clock_heard(self) -> bool:
        return True  # no /clock in realtime

    def start(self) -> None:
        self.loop.start()

    def publish_clock(self, stamp: int) -> None:
        pass

    def now(self) -> float:
        """The fail-safe's time base (s): monotonic."""
        return time.monotonic()

    def state_of(self, stamp: int) -> int | None:
        """The tick of our state stamped `stamp` (None: not one of ours, or too old)."""
        return self.recent_states.get(stamp)

    def answer(self, topic: str, inbox: dict[int, float], k: int | None, value: float
               ) -> None:
        with self.answer_arrived:
            if topic == MOTOR_FORCE:
                self.latest_motor = value
            else:
                self.latest_hand = value
            if k is not None:
                inbox[k] = value
            self.answer_arrived.notify()
        if self.node.running:  # the human's first state comes before our first tick
            self.node.arrived(topic)

    def watch(self) -> None:
        pass  # staleness is GraphNode's check

    def on_tick(self, index: int) -> None:
        """Step over the tick that ends now, then publish the new state."""
        node = self.node
        if self.start_ns is None:  # the first tick: state 0 as it starts
            self.start_ns = node.get_clock().now().nanoseconds
        else:
            if not self.wait_for_answers() and node.stopping is not None:
                # the run is ending and the peers, stopping too, may no longer answer: a
                # tick on held answers would be the teardown's, not the device's
                return
            with node.stepping, self.answer_arrived:
                node.step(self.latest_motor, self.latest_hand)
        # stamped with the tick's nominal time on the wall clock: stamps lie on the tick
        # grid, so a subscriber sees any missing tick, and arrival - stamp is the latency
        stamp = self.start_ns + index * node.period
        with self.answer_arrived:  # before publishing: an answer may come back at once
            self.recent_states[stamp] = node.plant.k
            if len(self.recent_states) > RECENT_STATES:
                del self.recent_states[next(iter(self.recent_states))]
        node.publish(stamp)
        node.stale.sent(time.monotonic())  # from now on the human and controller owe answers

    def wait_for_answers(self) -> bool:
        """Whether every answer came in time (the late ones are counted)."""
        node = self.node
        deadline = None
        with self.answer_arrived:
            while True:
                # the fail-safe's holding force needs no command
                missing = [name for name in node.answers.missing(node.plant.k)
                           if not (name == "motor force" and node.fail_safe.tripped)]
                if not missing:
                    return True
                now = time.monotonic()
                if deadline is None:
                    self.waited_ticks += 1
                    deadline = now + node.params["answer_wait"]
                if now >= deadline:
                    if self.first_late_tick is None:
                        self.first_late_tick = node.plant.k
                    for name in missing:
                        self.late[MOTOR_FORCE if name == "motor force" else HUMAN_STATE] += 1
                    return False
                self.answer_arrived.wait(deadline - now)

    def health(self, values: dict[str, str]) -> None:
        values["waited_ticks"] = str(self.waited_ticks)
        values["skipped_ticks"] = str(self.loop.dropped)  # more than 50 behind
        values["ticks"] = str(self.loop.ticks)
        values["tick_scheduling"] = self.loop.scheduling
        for key, value in self.loop.lateness_us().items():
            values[f"tick_lateness_{key}_us"] = str(value)
        values["late_commands"] = str(self.late[MOTOR_FORCE])
        values["late_hand_positions"] = str(self.late[HUMAN_STATE])
        if self.first_late_tick is not None:
            values["first_late_tick"] = str(self.first_late_tick)
