"""`fad-plant-node`: the ball-screw carriage on the graph, and the lockstep master clock.

Motor force and hand position in; carriage state, force sensor and (lockstep) /clock out.
The plant is the device, so it also plays the drive's part in a fault: it takes motor
commands only from the one controller it started with, and it holds the load (the safe
state of `fad_core.fail_safe`) when its command is refused, or, in realtime mode, when
the command or the hand position goes stale.
"""

from __future__ import annotations

import sys
import threading
import time

import numpy as np

from fad_core.fail_safe import FailSafe
from fad_msgs_py.codec import encode_clock, encode_force, encode_plant_state
from fad_msgs_py.conversions import FORCE_SENSOR_FRAME, tick_of_ns
from fad_ros.graph_node import GraphNode
from fad_ros.health import WARN
from fad_ros.lockstep import finish
from fad_ros.node_main import run_nodes
from fad_ros.realtime import FixedRateLoop
from fad_core.tick import period_ns
from fad_msgs_py.topics import (CLOCK, FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, NODE_NAMES,
                                PLANT_STATE, loop_publisher, loop_subscription)
from fad_plant_sim.answers import Answers
from fad_plant_sim.command_source import UNKNOWN_NAME, CommandSource
from fad_plant_sim.plant import Diverged, PlantModel

# Realtime: how many of our newest states an answer may refer to (older answers are late).
RECENT_STATES = 64


class PlantNode(GraphNode):
    def __init__(self):
        super().__init__("plant")
        self.plant = PlantModel(self.params)
        self.fail_safe = FailSafe(self.params)
        self.state_publisher = loop_publisher(self, PLANT_STATE)
        self.force_publisher = loop_publisher(self, FORCE_SENSOR)
        self.motor_subscription = loop_subscription(self, MOTOR_FORCE, self.on_motor)
        self.hand_subscription = loop_subscription(self, HUMAN_STATE, self.on_human)
        self.source = CommandSource(NODE_NAMES["controller"], MOTOR_FORCE)
        self.answers = Answers(self.params["pipeline"], self.plant.applied, self.plant.y_h)
        self.period = period_ns(self.params["rate"])
        # realtime: the newest inputs (held when an answer is late), the tick of each
        # recent state by its wall-clock stamp, and how often a tick waited for its
        # answers or, after `answer_wait`, went on without them
        self.latest_motor = self.plant.applied
        self.latest_hand = self.plant.y_h
        self.answer_arrived = threading.Condition()
        self.recent_states: dict[int, int] = {}  # stamp (ns) -> tick
        self.start_ns = None  # realtime: wall-clock time of the first tick (ns)
        self.hand_heard = False  # the human's first state is in
        self.running = False  # our peers were ready and the first state is out
        self.waited_ticks = 0
        self.late = {MOTOR_FORCE: 0, HUMAN_STATE: 0}
        self.first_late_tick = None  # the first tick stepped on a held answer
        self.watch_calls = 0
        self.intruder = ""  # who the graph last showed publishing commands besides ours
        self.clock_publisher = loop_publisher(self, CLOCK) if self.lockstep else None
        self.loop = None if self.lockstep else FixedRateLoop(
            self.params["rate"], self.on_realtime_tick, self.params["realtime_priority"])

    def retune(self, params) -> None:
        self.plant.retune(params)

    def publish(self, stamp: int) -> None:
        state = self.plant.reading()  # what the sensors measure
        if self.lockstep:
            self.clock_publisher.publish(encode_clock(stamp))
        self.state_publisher.publish(encode_plant_state(stamp, state.y_e, state.v_e,
                                                        state.total_force))
        self.force_publisher.publish(encode_force(stamp, state.force_sensor,
                                                  FORCE_SENSOR_FRAME))

    def current_tick(self) -> int:
        return self.plant.k

    def peers_ready(self) -> bool:
        """Human, controller and recorders hear us (recorders our /clock too), and every
        reader hears the human and the controller: the human's first state is in (it
        publishes it once its readers match), and the controller has subscribed (it does
        once its readers match).

        Our readers are counted, and another reader (a probe, `ros2 topic echo`) counts
        too: the graph must also show the controller's reader of our state."""
        readers = 1 + self.params["observers"]
        controller = NODE_NAMES["controller"]
        # /clock has no reader in the loop: a recorder's reader, matched after its others,
        # would miss the first ticks
        clock_heard = (self.clock_publisher is None or
                       self.clock_publisher.get_subscription_count() >= self.params["observers"])
        return (self.force_publisher.get_subscription_count() >= 1 + readers
                and self.state_publisher.get_subscription_count() >= readers and clock_heard
                and self.hand_heard and self.motor_subscription.get_publisher_count() >= 1
                and any(info.node_name == controller
                        for info in self.get_subscriptions_info_by_topic(PLANT_STATE)))

    def on_watch(self) -> None:
        self.watch_calls += 1
        # the matched count changes at once; the graph cache can know a publisher before it
        # matches (and after a flicker), so it is also asked every 100 ms
        if (self.motor_subscription.get_publisher_count() > 1 or self.source.trusted is None
                or self.watch_calls % 10 == 0):
            self.check_command_source()
        if not self.running:
            if self.peers_ready():
                self.running = True
                self.watchdog.progress()
                if self.lockstep:
                    # the human's first state, stamped 0, answers "state -1": where the hand is
                    self.plant.y_h = self.answers.hand[-1]
                    self.publish(0)
                    self.advance()
                else:
                    self.loop.start()
            return
        if not self.lockstep or self.finished:
            return
        k = self.plant.k
        missing = self.answers.missing(k)
        topics = tuple(t for name, t in (("motor force", MOTOR_FORCE),
                                         ("hand position", HUMAN_STATE)) if name in missing)
        self.watchdog.check(f"{' and '.join(missing)} answering state "
                            f"{self.answers.answered(k)}", topics)

    def check_command_source(self) -> None:
        """Refuse every motor command once anyone but our controller publishes them; name
        the intruder once the graph knows its node (a report of its own, after the trip)."""
        publishers = self.get_publishers_info_by_topic(MOTOR_FORCE)
        intruder = (self.source.matched(self.motor_subscription.get_publisher_count(),
                                        publishers) or self.source.check(publishers))
        if not intruder:
            return
        if not self.fail_safe.tripped:
            self.enter_safe_state(intruder, self.plant.applied, self.now(), self.position())
        elif intruder == self.intruder or (UNKNOWN_NAME in intruder
                                           and UNKNOWN_NAME not in self.intruder):
            return  # nothing new, or the graph forgets a name as the intruder leaves
        elif self.source.refused:
            self.get_logger().error(f"intruder: {intruder}")
            self.health.publish()
        self.intruder = intruder

    def now(self) -> float:
        """The fail-safe's time base (s): simulated in lockstep, monotonic in realtime."""
        return self.plant.k * self.plant.h if self.lockstep else time.monotonic()

    def position(self) -> float:
        return float(self.plant.x[0])

    def state_of(self, stamp: int) -> int | None:
        """The tick of our state stamped `stamp` (ns; None: not one of ours, or too old)."""
        if self.lockstep:
            return tick_of_ns(stamp, self.params["rate"])
        return self.recent_states.get(stamp)

    def on_motor(self, blob: bytes) -> None:
        if self.motor_subscription.get_publisher_count() > 1:
            self.check_command_source()  # a second writer is matched: this may be its sample
        stamp, motor = self.inputs.force(MOTOR_FORCE, blob)
        if motor is None:
            self.rejected()
            self.enter_safe_state(f"motor command refused: {self.inputs.last_reason}",
                                  self.plant.applied, self.now(), self.position())
            motor = self.plant.applied
        if stamp is not None:
            self.answer(MOTOR_FORCE, self.answers.motor, stamp, motor)

    def on_human(self, blob: bytes) -> None:
        stamp, y_h = self.inputs.hand_position(HUMAN_STATE, blob)
        y_h = self.screened(stamp, y_h, self.plant.y_h)
        if y_h is None:
            return
        self.hand_heard = True
        # stamped one tick after the state it answers
        self.answer(HUMAN_STATE, self.answers.hand, stamp - self.period, y_h)

    def answer(self, topic: str, inbox: dict[int, float], answered_ns: int, value: float
               ) -> None:
        k = self.state_of(answered_ns)
        if self.lockstep:
            inbox[k] = value
            if self.running:
                self.advance()
            return
        with self.answer_arrived:
            if topic == MOTOR_FORCE:
                self.latest_motor = value
            else:
                self.latest_hand = value
            if k is not None:
                inbox[k] = value
            self.answer_arrived.notify()
        if self.running:  # the human's first state comes before our first tick
            self.arrived(topic)

    def on_stale(self, stale, now: float) -> None:
        self.enter_safe_state(self.stale.describe(stale, now), self.plant.applied, now,
                              self.position())

    def drive(self, commanded: float) -> float:
        """The motor force the drive applies: the command, or the safe state's."""
        if self.fail_safe.tripped:
            return self.fail_safe.command(self.now(), self.position(), float(self.plant.x[1]))
        return commanded

    def step(self, held_motor: float, held_hand: float) -> None:
        """One tick with the answers the scheme gives it (`held_*` for any not in)."""
        motor, hand = self.answers.take(self.plant.k, held_motor, held_hand)
        self.plant.step(self.drive(motor), hand)
        if self.plant.past_limits and not self.fail_safe.tripped:
            when = self.plant.k * self.plant.h
            self.enter_safe_state(f"device limit passed at t = {when:.3f} s: "
                                  f"{self.plant.past_limits}", self.plant.applied,
                                  self.now(), self.held_position())

    def held_position(self) -> float:
        """Where the safe state holds the carriage: here, or at the position limit when
        it is beyond it."""
        p = self.params
        return float(np.clip(self.position(), -p["max_position"], p["max_position"]))

    def advance(self) -> None:
        """Lockstep: step and publish while the answers each step needs are in (and we are
        not asked to stop: the graph would go on answering)."""
        while not self.finished and self.stopping is None:
            k = self.plant.k
            if k == self.ticks - 1:
                finish(self)
                return
            if self.answers.missing(k):
                return
            try:
                self.step(self.plant.applied, self.plant.y_h)
            except Diverged as exc:
                self.fail(str(exc))
            self.publish((k + 1) * self.period)
            self.watchdog.progress()

    def on_realtime_tick(self, index: int) -> None:
        """Realtime: step over the tick that ends now with the answers the scheme gives it
        (`pipeline`), as in lockstep; then publish the new state.

        An answer not in yet is waited for, up to `answer_wait` past the tick: on this VM
        the scheduler, not the peer, is nearly always why it is late, and a simulated device
        must not be destabilised by its simulator's lateness (a held command adds a tick of
        delay to the stiff K_A E loop). One later still is replaced by the newest value
        received, and counted; an input missing for `stale_timeout` trips the safe state
        (on the executor thread).
        """
        if self.start_ns is None:  # the first tick: state 0 as it starts
            self.start_ns = self.get_clock().now().nanoseconds
        else:
            if not self.wait_for_answers() and self.stopping is not None:
                # the run is ending and the peers, stopping too, may no longer answer: a
                # tick on held answers would be the teardown's, not the device's
                return
            with self.stepping, self.answer_arrived:
                self.step(self.latest_motor, self.latest_hand)
        # stamped with the tick's nominal time on the wall clock: stamps lie on the tick
        # grid, so a subscriber sees any missing tick, and arrival - stamp is the latency
        stamp = self.start_ns + index * self.period
        with self.answer_arrived:  # before publishing: an answer may come back at once
            self.recent_states[stamp] = self.plant.k
            if len(self.recent_states) > RECENT_STATES:
                del self.recent_states[next(iter(self.recent_states))]
        self.publish(stamp)

    def wait_for_answers(self) -> bool:
        """Whether every answer came in time (the late ones are counted)."""
        deadline = None
        with self.answer_arrived:
            while True:
                # the fail-safe's holding force needs no command
                missing = [name for name in self.answers.missing(self.plant.k)
                           if not (name == "motor force" and self.fail_safe.tripped)]
                if not missing:
                    return True
                now = time.monotonic()
                if deadline is None:
                    self.waited_ticks += 1
                    deadline = now + self.params["answer_wait"]
                if now >= deadline:
                    if self.first_late_tick is None:
                        self.first_late_tick = self.plant.k
                    for name in missing:
                        self.late[MOTOR_FORCE if name == "motor force" else HUMAN_STATE] += 1
                    return False
                self.answer_arrived.wait(deadline - now)

    def health_report(self):
        level, message, values = super().health_report()
        contacts = self.plant.end_stop_contacts
        values["end_stop_contacts"] = str(contacts)
        if self.intruder:
            values["command_intruder"] = self.intruder
        if not self.lockstep:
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
        if contacts and level < WARN:
            level, message = WARN, f"the carriage hit an end-stop ({contacts} ticks)"
        return level, message, values


def main(args=None) -> None:
    sys.exit(run_nodes([PlantNode], args))


if __name__ == "__main__":
    main()
