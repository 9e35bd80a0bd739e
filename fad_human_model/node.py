"""`fad-human-node`: the arm model on the graph. Force sensor in, arm and hand state out.

The arm steps once per force-sensor sample, in both modes: its clock is the device's
ticks, so that realtime mode, when every answer is on time, is the lockstep run paced by
the wall clock. Each state is stamped one tick after the sample it answers: it is the hand
position at the end of that tick.
"""

from __future__ import annotations

import json
import sys

from fad_human_model.arm import ArmModel, ArmState
from fad_msgs_py.codec import encode_human_state
from fad_msgs_py.names import OPERATOR_IN_FORCE
from fad_msgs_py.conversions import tick_of_ns
from fad_ros.graph_node import GraphNode
from fad_ros.lockstep import finish
from fad_ros.node_main import run_nodes
from fad_core.tick import period_ns
from fad_msgs_py.topics import FORCE_SENSOR, HUMAN_STATE, loop_publisher, loop_subscription


class HumanNode(GraphNode):
    def __init__(self):
        super().__init__("human")
        self.arm = ArmModel(self.params)
        self.period = period_ns(self.params["rate"])
        self.publisher = loop_publisher(self, HUMAN_STATE)
        loop_subscription(self, FORCE_SENSOR, self.on_force)
        self.forces: dict[int, float] = {}
        self.latest_force = self.arm.force
        self.announced = False  # our first state is out: every reader hears us

    def current_tick(self) -> int:
        return self.arm.k

    def retune(self, params) -> None:
        self.arm.retune(params)

    def health_report(self):
        """Also the operator's parameters in force (they follow `operator_schedule`)."""
        level, message, values = super().health_report()
        values[OPERATOR_IN_FORCE] = json.dumps(self.arm.operator)
        return level, message, values

    def publish(self, state: ArmState, stamp: int) -> None:
        self.publisher.publish(encode_human_state(
            stamp, state.theta, state.omega, state.torque, state.y_h, self.params["la"],
            self.arm.force))

    def on_watch(self) -> None:
        if not self.announced:
            if self.heard(self.publisher, HUMAN_STATE, 1 + self.params["observers"]):
                self.announced = True  # the plant needs y_h at tick 0 before its first tick
                # stamped now: tick 0 in lockstep, the wall clock before the plant's first
                # tick in realtime (not 0: a bag of 1970 and 2026)
                self.publish(self.arm.state(), self.stamp_ns())
            return
        if self.lockstep:
            self.watchdog.check(f"force sensor sample for tick {self.arm.k}", (FORCE_SENSOR,))

    def on_force(self, blob: bytes) -> None:
        stamp, force = self.inputs.force(FORCE_SENSOR, blob)
        force = self.screened(stamp, force, self.latest_force)
        if force is None:
            return  # refused in realtime: nothing to integrate, nothing to answer
        self.latest_force = force
        if not self.lockstep:
            self.arrived(FORCE_SENSOR)
            with self.stepping:
                state = self.arm.step(force)
            self.publish(state, stamp + self.period)
            return
        self.forces[tick_of_ns(stamp, self.params["rate"])] = force
        while self.arm.k in self.forces and not self.finished:
            force = self.forces.pop(self.arm.k)
            if self.arm.k == self.ticks - 1:
                finish(self)
                return
            state = self.arm.step(force)
            self.publish(state, state.k * self.period)
            self.watchdog.progress()


def main(args=None) -> None:
    sys.exit(run_nodes([HumanNode], args))


if __name__ == "__main__":
    main()
