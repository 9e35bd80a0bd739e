"""`fad-controller-node`: eq. 8 on the graph. Force sensor and carriage state in, motor force out.

It does not know whether the plant is simulated: point it at a real device's topics.
"""

from __future__ import annotations

import sys

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from fad_control.controller import AugmentingController
from fad_msgs_py.conversions import (MOTOR_FRAME, force_msg, force_of, plant_state_of,
                                     stamp_of_tick, tick_of_stamp)
from fad_msgs_py.graph_node import GraphNode
from fad_msgs_py.lockstep import finish, steady_clock
from fad_msgs_py.node_main import run_nodes
from fad_msgs_py.topics import DATA_QOS, FORCE_SENSOR, MOTOR_FORCE, PLANT_STATE


class ControllerNode(GraphNode):
    def __init__(self):
        super().__init__("controller")
        self.controller = AugmentingController.from_params(self.params)
        self.publisher = self.create_publisher(WrenchStamped, MOTOR_FORCE, DATA_QOS)
        self.create_subscription(WrenchStamped, FORCE_SENSOR, self.on_force, DATA_QOS)
        self.create_subscription(JointState, PLANT_STATE, self.on_state, DATA_QOS)
        self.next_tick = 0
        self.forces: dict[int, float] = {}
        self.states: dict[int, tuple[float, float]] = {}
        self.latest_state = None  # realtime mode: the newest (y_e, y_e')
        if self.lockstep:
            self.create_timer(0.01, self.on_watch, clock=steady_clock())

    def retune(self, params) -> None:
        self.controller.retune(params)

    def on_watch(self) -> None:
        self.advance()
        self.watchdog.check(f"force sensor and carriage state for tick {self.next_tick}")

    def on_force(self, msg: WrenchStamped) -> None:
        if not self.lockstep:
            self.on_realtime_sample(msg)
            return
        self.forces[tick_of_stamp(msg.header.stamp, self.params["rate"])] = force_of(msg)
        self.advance()

    def on_state(self, msg: JointState) -> None:
        if not self.lockstep:
            self.latest_state = plant_state_of(msg)
            return
        self.states[tick_of_stamp(msg.header.stamp, self.params["rate"])] = plant_state_of(msg)
        self.advance()

    def advance(self) -> None:
        if self.publisher.get_subscription_count() < 1 + self.params["observers"]:
            # the plant (and the recorders) cannot hear us yet
            return
        while not self.finished and self.next_tick in self.forces and \
                self.next_tick in self.states:
            k = self.next_tick
            y_e, v_e = self.states.pop(k)
            motor = self.controller.motor_force(self.forces.pop(k), y_e, v_e)
            self.publisher.publish(force_msg(stamp_of_tick(k, self.params["rate"]), motor,
                                             MOTOR_FRAME))
            self.watchdog.progress()
            self.next_tick += 1
            if self.next_tick == self.ticks:
                finish(self, [self.publisher])

    def on_realtime_sample(self, msg: WrenchStamped) -> None:
        """Realtime: each force-sensor sample triggers one command, stamped like the sample.

        Driven by the sensor rather than by a timer of its own, the command reaches the
        plant before its next tick, as a hardware control loop would; a free-running timer
        would add up to a tick of lag that the stiff K_A E loop does not tolerate.
        """
        if self.latest_state is None:
            return  # no carriage state yet: command nothing
        y_e, v_e = self.latest_state
        motor = self.controller.motor_force(force_of(msg), y_e, v_e)
        self.publisher.publish(force_msg(msg.header.stamp, motor, MOTOR_FRAME))


def main(args=None) -> None:
    sys.exit(run_nodes([ControllerNode], args))


if __name__ == "__main__":
    main()
