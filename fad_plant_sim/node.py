"""`fad-plant-node`: the ball-screw carriage on the graph, and the lockstep master clock.

Motor force and hand position in; carriage state, force sensor and (lockstep) /clock out.
The plant is the device, so it also plays the drive's part in a fault: it takes motor
commands only from the one controller it started with, and it holds the load (the safe
state of `fad_core.fail_safe`) when its command is refused, or, in realtime mode, when
the command or the hand position goes stale.
"""

from __future__ import annotations

import sys

import numpy as np

from fad_core.fail_safe import FailSafe
from fad_core.tick import period_ns
from fad_msgs_py.codec import encode_force, encode_plant_state
from fad_msgs_py.conversions import FORCE_SENSOR_FRAME
from fad_msgs_py.names import COMMAND_INTRUDER, RECORDER_HOLD, UNKNOWN_NAME
from fad_msgs_py.topics import (FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, NODE_NAMES,
                                PLANT_STATE, loop_publisher, loop_subscription)
from fad_plant_sim.answers import Answers
from fad_plant_sim.command_source import CommandSource
from fad_plant_sim.node_stepping import LockstepStepping, RealtimeStepping
from fad_plant_sim.plant import PlantModel
from fad_ros.graph_node import GraphNode
from fad_ros.health import WARN
from fad_ros.node_main import run_nodes


class PlantNode(GraphNode):
    ANSWERS = (MOTOR_FORCE, HUMAN_STATE)

    def __init__(self):
        super().__init__("plant")
        self.plant = PlantModel(self.params)
        self.fail_safe = FailSafe(self.params)
        self.state_publisher = loop_publisher(self, PLANT_STATE)
        self.force_publisher = loop_publisher(self, FORCE_SENSOR)
        self.motor_subscription = loop_subscription(self, MOTOR_FORCE, self.on_motor,
                                                    self.on_motor_writers)
        self.hand_subscription = loop_subscription(self, HUMAN_STATE, self.on_human)
        self.source = CommandSource(NODE_NAMES["controller"], MOTOR_FORCE)
        self.answers = Answers(self.params["pipeline"], self.plant.applied, self.plant.y_h)
        self.period = period_ns(self.params["rate"])  # ns; the steppers stamp with it too
        self.hand_heard = False  # the human's first state is in
        self.running = False  # our peers were ready and the first state is out
        self.watch_calls = 0
        self.intruder = ""  # why, as the graph last showed who else publishes commands
        self.intruder_nodes = ""  # and who they are (COMMAND_INTRUDER)
        self.stepper = LockstepStepping(self) if self.lockstep else RealtimeStepping(self)
        self.loop = self.stepper.loop  # run_nodes stops a realtime tick thread first

    def retune(self, params) -> None:
        self.plant.retune(params)

    def publish(self, stamp: int) -> None:
        state = self.plant.reading()  # what the sensors measure
        self.stepper.publish_clock(stamp)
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
        return (self.heard(self.force_publisher, FORCE_SENSOR, 1 + readers)
                and self.heard(self.state_publisher, PLANT_STATE, readers)
                and self.stepper.clock_heard()
                and self.hand_heard and self.motor_subscription.get_publisher_count() >= 1
                and any(info.node_name == controller
                        for info in self.get_subscriptions_info_by_topic(PLANT_STATE)))

    def on_watch(self) -> None:
        self.watch_calls += 1
        # the matched event comes at once (on_motor_writers) and the count is checked on
        # every sample; this poll is the fallback, and the graph cache can know a
        # publisher before it matches (and after a flicker), so it is asked every 100 ms
        if (self.motor_subscription.get_publisher_count() > 1 or self.source.trusted is None
                or self.watch_calls % 10 == 0):
            self.check_command_source()
        if self.running:
            self.stepper.watch()
        elif self.peers_ready():
            self.running = True
            self.watchdog.progress()
            self.stepper.start()

    def on_motor_writers(self, info) -> None:
        # a second writer: refuse it before its first sample. total_count counts every
        # writer matched since the start: one that matched and left before this event was
        # taken (the executor busy) shows only there, and its samples, taken after the
        # event, would otherwise pass (a 5-sample writer on a loaded CI machine, twice)
        if info.current_count > 1 or info.total_count > 1:
            self.check_command_source(info.total_count)

    def check_command_source(self, ever_matched: int = 0) -> None:
        """Refuse every motor command once anyone but our controller publishes them; name
        the intruder once the graph knows its node (a report of its own, after the trip).
        `ever_matched`: the writers matched since the start, where an event said it."""
        publishers = self.get_publishers_info_by_topic(MOTOR_FORCE)
        intruder = (self.source.matched(self.motor_subscription.get_publisher_count(),
                                        publishers, ever_matched)
                    or self.source.check(publishers))
        if not intruder:
            return
        tripped = self.fail_safe.tripped
        if tripped and (intruder == self.intruder or (UNKNOWN_NAME in intruder
                                                      and UNKNOWN_NAME not in self.intruder)):
            return  # nothing new, or the graph forgets a name as the intruder leaves
        self.intruder, self.intruder_nodes = intruder, self.source.strangers  # in the health
        if not tripped:
            self.enter_safe_state(intruder, self.plant.applied, self.now(), self.position())
        else:
            self.get_logger().error(f"intruder: {intruder}")
            self.health.publish()

    def now(self) -> float:
        """The fail-safe's time base (s): simulated in lockstep, monotonic in realtime."""
        return self.stepper.now()

    def position(self) -> float:
        return float(self.plant.x[0])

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
            self.stepper.answer(MOTOR_FORCE, self.answers.motor, self.stepper.state_of(stamp),
                                motor)

    def on_human(self, blob: bytes) -> None:
        stamp, y_h = self.inputs.hand_position(HUMAN_STATE, blob)
        y_h = self.screened(stamp, y_h, self.plant.y_h)
        if y_h is None:
            return
        self.hand_heard = True
        # stamped one tick after the state it answers
        self.stepper.answer(HUMAN_STATE, self.answers.hand,
                            self.stepper.state_of(stamp - self.period), y_h)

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

    def health_report(self):
        level, message, values = super().health_report()
        contacts = self.plant.end_stop_contacts
        values["end_stop_contacts"] = str(contacts)
        if self.intruder_nodes:
            values[COMMAND_INTRUDER] = self.intruder_nodes
        self.stepper.health(values)
        if contacts and level < WARN:
            level, message = WARN, f"the carriage hit an end-stop ({contacts} ticks)"
        if RECORDER_HOLD in values and level < WARN:
            level, message = WARN, values[RECORDER_HOLD]
        return level, message, values


def main(args=None) -> None:
    sys.exit(run_nodes([PlantNode], args))


if __name__ == "__main__":
    main()
