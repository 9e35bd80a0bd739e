"""`fad-plant-node`: the ball-screw carriage on the graph, and the lockstep master clock.

Motor force and hand position in; carriage state, force sensor and (lockstep) /clock out.
The plant is the device, so it also plays the drive's part in a fault: it takes motor
commands only from the one controller it started with, and it holds the load (the safe
state of `fad_control.fail_safe`) when its command is refused, or, in realtime mode, when
the command or the hand position goes stale.
"""

from __future__ import annotations

import sys
import threading
import time

from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from fad_control.fail_safe import FailSafe
from fad_msgs_py.conversions import (FORCE_SENSOR_FRAME, clock_msg, force_msg,
                                     plant_state_msg, stamp_after, stamp_of_tick,
                                     tick_of_stamp)
from fad_msgs_py.graph_node import GraphNode
from fad_msgs_py.health import WARN
from fad_msgs_py.lockstep import finish
from fad_msgs_py.node_main import run_nodes
from fad_msgs_py.realtime import FixedRateLoop
from fad_msgs_py.topics import (CLOCK, DATA_QOS, FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE,
                                NODE_NAMES, PLANT_STATE)
from fad_plant_sim.command_source import CommandSource
from fad_plant_sim.plant import Diverged, PlantModel


class PlantNode(GraphNode):
    def __init__(self):
        super().__init__("plant")
        self.plant = PlantModel(self.params)
        self.fail_safe = FailSafe(self.params)
        self.state_publisher = self.create_publisher(JointState, PLANT_STATE, DATA_QOS)
        self.force_publisher = self.create_publisher(WrenchStamped, FORCE_SENSOR, DATA_QOS)
        self.motor_subscription = self.create_subscription(WrenchStamped, MOTOR_FORCE,
                                                           self.on_motor, DATA_QOS)
        self.hand_subscription = self.create_subscription(JointState, HUMAN_STATE,
                                                          self.on_human, DATA_QOS)
        self.source = CommandSource(NODE_NAMES["controller"], MOTOR_FORCE)
        self.motor: dict[int, float] = {}
        self.hand: dict[int, float] = {}
        # realtime: the newest inputs, the answers to our last published state, and how
        # often a tick had to wait for them or, after `answer_wait`, went on without them
        self.latest_motor = self.plant.applied
        self.latest_hand = self.plant.y_h
        self.command_answered = threading.Event()
        self.hand_answered = threading.Event()
        self.published_stamp = None
        self.hand_stamp = None  # the stamp of the hand position that answers it
        self.waited_ticks = 0
        self.late = {MOTOR_FORCE: 0, HUMAN_STATE: 0}
        self.watch_calls = 0
        self.clock_publisher = self.create_publisher(Clock, CLOCK, DATA_QOS) \
            if self.lockstep else None
        self.loop = None if self.lockstep else FixedRateLoop(self.params["rate"],
                                                              self.on_realtime_tick)

    def retune(self, params) -> None:
        self.plant.retune(params)

    def publish(self, stamp) -> None:
        state = self.plant.state()
        if self.lockstep:
            self.clock_publisher.publish(clock_msg(stamp))
        self.state_publisher.publish(plant_state_msg(stamp, state.y_e, state.v_e,
                                                     state.total_force))
        self.force_publisher.publish(force_msg(stamp, state.force_sensor, FORCE_SENSOR_FRAME))

    def peers_ready(self) -> bool:
        """Human, controller and recorders hear us, and we hear them (lockstep: the human's
        first state is in)."""
        observers = self.params["observers"]
        heard = 0 in self.hand if self.lockstep else (
            self.motor_subscription.get_publisher_count() >= 1
            and self.hand_subscription.get_publisher_count() >= 1)
        return (self.force_publisher.get_subscription_count() >= 2 + observers
                and self.state_publisher.get_subscription_count() >= 1 + observers and heard)

    def on_watch(self) -> None:
        self.watch_calls += 1
        # the matched count changes at once; the graph cache can know a publisher before it
        # matches (and after a flicker), so it is also asked every 100 ms
        if (self.motor_subscription.get_publisher_count() > 1 or self.source.trusted is None
                or self.watch_calls % 10 == 0):
            self.check_command_source()
        if not self.watchdog.started:
            if self.peers_ready():
                self.watchdog.progress()
                if self.lockstep:
                    self.plant.y_h = self.hand.pop(0)
                    self.publish(stamp_of_tick(0, self.params["rate"]))
                else:
                    self.loop.start()
            return
        if not self.lockstep:
            return
        k = self.plant.k
        missing = [(name, topic) for name, topic, inbox, tick in (
            ("motor force", MOTOR_FORCE, self.motor, k),
            ("hand position", HUMAN_STATE, self.hand, k + 1)) if tick not in inbox]
        self.watchdog.check(f"{' and '.join(n for n, _ in missing)} for tick {k}",
                            tuple(t for _, t in missing))

    def check_command_source(self) -> None:
        """Refuse every motor command once anyone but our controller publishes them."""
        intruder = self.source.check(self.get_publishers_info_by_topic(MOTOR_FORCE))
        if intruder:
            self.enter_safe_state(intruder, self.plant.applied, self.now(), self.position())

    def now(self) -> float:
        """The fail-safe's time base (s): simulated in lockstep, monotonic in realtime."""
        return self.plant.k * self.plant.h if self.lockstep else time.monotonic()

    def position(self) -> float:
        return float(self.plant.x[0])

    def on_motor(self, msg: WrenchStamped) -> None:
        if self.motor_subscription.get_publisher_count() > 1:
            self.check_command_source()  # a second writer is matched: this may be its sample
        motor = self.inputs.force(MOTOR_FORCE, msg)
        if motor is None:
            self.rejected()
            self.enter_safe_state(f"motor command refused: {self.inputs.last_reason}",
                                  self.plant.applied, self.now(), self.position())
            motor = self.plant.applied
        if not self.lockstep:
            self.latest_motor = motor
            self.arrived(MOTOR_FORCE)
            if msg.header.stamp == self.published_stamp:
                self.command_answered.set()
            return
        self.motor[tick_of_stamp(msg.header.stamp, self.params["rate"])] = motor
        self.advance()

    def on_human(self, msg: JointState) -> None:
        y_h = self.checked(self.inputs.hand_position(HUMAN_STATE, msg), self.plant.y_h)
        if not self.lockstep:
            self.latest_hand = y_h
            self.arrived(HUMAN_STATE)
            if msg.header.stamp == self.hand_stamp:
                self.hand_answered.set()
            return
        self.hand[tick_of_stamp(msg.header.stamp, self.params["rate"])] = y_h
        if self.watchdog.started:
            self.advance()

    def on_stale(self, stale, now: float) -> None:
        self.enter_safe_state(self.stale.describe(stale), self.plant.applied, now,
                              self.position())

    def drive(self, commanded: float) -> float:
        """The motor force the drive applies: the command, or the safe state's."""
        if self.fail_safe.tripped:
            return self.fail_safe.command(self.now(), self.position(), float(self.plant.x[1]))
        return commanded

    def advance(self) -> None:
        """Step while the inputs of the current tick are in."""
        while not self.finished and self.plant.k in self.motor:
            k = self.plant.k
            if k == self.ticks - 1:
                self.motor.pop(k)
                finish(self, [self.state_publisher, self.force_publisher, self.clock_publisher])
                return
            if k + 1 not in self.hand:
                return
            try:
                self.plant.step(self.drive(self.motor.pop(k)), self.hand.pop(k + 1))
            except Diverged as exc:
                self.fail(str(exc))
            self.publish(stamp_of_tick(k + 1, self.params["rate"]))
            self.watchdog.progress()

    def on_realtime_tick(self) -> None:
        """Realtime: step over the tick that ends now with the motor command and the hand
        position that answer our last state, as in lockstep; then publish the new state.

        An answer not in yet is waited for, up to `answer_wait` past the tick: on this VM
        the scheduler, not the peer, is nearly always why it is late, and a simulated device
        must not be destabilised by its simulator's lateness (a held command adds a tick of
        delay to the stiff K_A E loop). One later still is held and counted; an answer
        missing for `stale_timeout` trips the safe state (on the executor thread).
        """
        if self.published_stamp is not None:
            self.wait_for_answers()
            with self.stepping:
                self.plant.step(self.drive(self.latest_motor), self.latest_hand)
        stamp = self.get_clock().now().to_msg()
        # the stamps first: an answer to the last state arriving now must not count
        self.published_stamp, self.hand_stamp = stamp, stamp_after(stamp, self.params["rate"])
        self.command_answered.clear()
        self.hand_answered.clear()
        self.publish(stamp)

    def wait_for_answers(self) -> None:
        # the fail-safe's holding force needs no command
        needed = [(topic, answer) for topic, answer in (
            (MOTOR_FORCE, self.command_answered), (HUMAN_STATE, self.hand_answered))
            if not answer.is_set() and not (topic == MOTOR_FORCE and self.fail_safe.tripped)]
        if not needed:
            return
        self.waited_ticks += 1
        until = time.monotonic() + self.params["answer_wait"]
        for topic, answer in needed:
            if not answer.wait(max(0.0, until - time.monotonic())):
                self.late[topic] += 1

    def health_report(self):
        level, message, values = super().health_report()
        contacts = self.plant.end_stop_contacts
        values["end_stop_contacts"] = str(contacts)
        if not self.lockstep:
            values["waited_ticks"] = str(self.waited_ticks)
            values["skipped_ticks"] = str(self.loop.dropped)  # more than 50 behind
            values["late_commands"] = str(self.late[MOTOR_FORCE])
            values["late_hand_positions"] = str(self.late[HUMAN_STATE])
        if contacts and level < WARN:
            level, message = WARN, f"the carriage hit an end-stop ({contacts} ticks)"
        return level, message, values


def main(args=None) -> None:
    sys.exit(run_nodes([PlantNode], args))


if __name__ == "__main__":
    main()
