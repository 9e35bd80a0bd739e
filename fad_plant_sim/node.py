"""`fad-plant-node`: the ball-screw carriage on the graph, and the lockstep master clock.

Motor force and hand position in; carriage state, force sensor and (lockstep) /clock out.
"""

from __future__ import annotations

import sys

from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from fad_msgs_py.conversions import (FORCE_SENSOR_FRAME, clock_msg, force_msg, force_of,
                                     human_state_of, plant_state_msg, stamp_of_tick,
                                     tick_of_stamp)
from fad_msgs_py.graph_node import GraphNode
from fad_msgs_py.lockstep import finish, steady_clock
from fad_msgs_py.node_main import run_nodes
from fad_msgs_py.realtime import FixedRateLoop
from fad_msgs_py.topics import (CLOCK, DATA_QOS, FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE,
                                PLANT_STATE)
from fad_plant_sim.plant import PlantModel


class PlantNode(GraphNode):
    def __init__(self):
        super().__init__("plant")
        self.plant = PlantModel(self.params)
        self.state_publisher = self.create_publisher(JointState, PLANT_STATE, DATA_QOS)
        self.force_publisher = self.create_publisher(WrenchStamped, FORCE_SENSOR, DATA_QOS)
        self.create_subscription(WrenchStamped, MOTOR_FORCE, self.on_motor, DATA_QOS)
        self.create_subscription(JointState, HUMAN_STATE, self.on_human, DATA_QOS)
        self.motor: dict[int, float] = {}
        self.hand: dict[int, float] = {}
        self.latest_motor = self.plant.applied
        self.clock_publisher = self.create_publisher(Clock, CLOCK, DATA_QOS) \
            if self.lockstep else None
        self.loop = None if self.lockstep else FixedRateLoop(self.params["rate"],
                                                              self.on_realtime_tick)
        self.create_timer(0.01, self.on_watch, clock=steady_clock())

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
        """Human, controller and recorders hear us, and the human's first state is in."""
        observers = self.params["observers"]
        return (self.force_publisher.get_subscription_count() >= 2 + observers
                and self.state_publisher.get_subscription_count() >= 1 + observers
                and (0 in self.hand or not self.lockstep))

    def on_watch(self) -> None:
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
        missing = [name for name, inbox, tick in (
            ("motor force", self.motor, k), ("hand position", self.hand, k + 1))
            if tick not in inbox]
        self.watchdog.check(f"{' and '.join(missing)} for tick {k}")

    def on_motor(self, msg: WrenchStamped) -> None:
        if not self.lockstep:
            self.latest_motor = force_of(msg)
            return
        self.motor[tick_of_stamp(msg.header.stamp, self.params["rate"])] = force_of(msg)
        self.advance()

    def on_human(self, msg: JointState) -> None:
        if not self.lockstep:
            self.plant.y_h = human_state_of(msg)
            return
        self.hand[tick_of_stamp(msg.header.stamp, self.params["rate"])] = human_state_of(msg)
        if self.watchdog.started:
            self.advance()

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
            self.plant.step(self.motor.pop(k), self.hand.pop(k + 1))
            self.publish(stamp_of_tick(k + 1, self.params["rate"]))
            self.watchdog.progress()

    def on_realtime_tick(self) -> None:
        with self.stepping:
            self.plant.step(self.latest_motor, self.plant.y_h)
        self.publish(self.get_clock().now().to_msg())


def main(args=None) -> None:
    sys.exit(run_nodes([PlantNode], args))


if __name__ == "__main__":
    main()
