"""`fad-controller-node`: eq. 8 on the graph. Force sensor and carriage state in, motor force out.

It does not know whether the plant is simulated: point it at a real device's topics.
Realtime mode: when the force sensor or the carriage state goes stale (`stale_timeout`), the
controller stops augmenting and commands the safe state of `fad_core.fail_safe`.
With `governor` on, K_A is the governor's (`fad_ros.governor_feed`): each decision from its
stamp on (lockstep: the tick waits for it), slewed at `KA_slew`; the parameter KA is the
user's request. A decision with no gain is the safe state, with its reason.
"""

from __future__ import annotations

import sys
import time


from fad_control.controller import AugmentingController
from fad_control.gain_slew import GainSlew
from fad_core.fail_safe import FailSafe
from fad_msgs_py.codec import encode_force
from fad_msgs_py.conversions import MOTOR_FRAME, tick_of_ns
from fad_ros.graph_node import GraphNode
from fad_ros.lockstep import finish
from fad_ros.node_main import run_nodes
from fad_core.tick import period_ns
from fad_core.update_ticks import starting_gain
from fad_msgs_py.topics import (FORCE_SENSOR, MOTOR_FORCE, PLANT_STATE, loop_publisher,
                                loop_subscription)


class ControllerNode(GraphNode):
    def __init__(self):
        super().__init__("controller")
        self.controller = AugmentingController.from_params(self.params)
        self.fail_safe = FailSafe(self.params)
        self.publisher = loop_publisher(self, MOTOR_FORCE)
        self.listening = False  # see `on_watch`
        self.period = period_ns(self.params["rate"])
        self.next_tick = 0
        self.forces: dict[int, float] = {}
        self.states: dict[int, tuple[float, float]] = {}
        self.latest_force = 0.0
        self.latest_state = None  # the newest good (y_e, y_e')
        self.last_command = 0.0
        self.last_publish = 0.0
        self.slew = None  # the governed K_A, where the governor is on
        if self.governor_feed is not None:
            self.slew = GainSlew(self.params, starting_gain(self.params))
            self.controller.KA = self.slew.KA
            self.governor_reason = "no estimate yet: the request, unverified"
            self.governor_feed.on_new = lambda: self.listening and self.advance()

    def current_tick(self) -> int:
        return self.next_tick

    def retune(self, params) -> None:
        self.controller.retune(params)
        if self.slew is not None:  # KA is the request: the gain in force stays the governor's
            self.slew.retune(params)
            self.controller.KA = self.slew.KA

    def governed_gain(self, stamp: int, now: float, y_e: float) -> None:
        """The governor's decisions in effect by `stamp` taken, the gain one slew step on;
        a decision with no gain trips the safe state."""
        for decision in self.governor_feed.taken_by(stamp):
            self.governor_reason = decision.reason
            if decision.KA is None:
                self.enter_safe_state(f"K_A governor: {decision.reason}", self.last_command,
                                      now, y_e)
            else:
                self.slew.target = decision.KA
                self.health.publish()  # the new target and its reason, at once
        self.controller.KA = self.slew.step()

    def health_report(self):
        level, message, values = super().health_report()
        if self.slew is not None:
            values.update(KA_effective=f"{self.slew.KA:.6g}", KA_target=f"{self.slew.target:.6g}",
                          governor_reason=self.governor_reason)
        return level, message, values

    def on_watch(self) -> None:
        if not self.listening:
            # We subscribe once the plant and the recorders hear us: the plant starts when
            # we (and they) hear it, so no command of the run can be missed by a recorder,
            # in realtime too, where we answer the first tick at once.
            if self.heard(self.publisher, MOTOR_FORCE, 1 + self.params["observers"]):
                self.listening = True
                loop_subscription(self, FORCE_SENSOR, self.on_force)
                loop_subscription(self, PLANT_STATE, self.on_state)
            return
        if self.lockstep:
            self.advance()
            self.watchdog.check(f"force sensor and carriage state for tick {self.next_tick}",
                                (FORCE_SENSOR, PLANT_STATE))

    def on_force(self, blob: bytes) -> None:
        stamp, force = self.inputs.force(FORCE_SENSOR, blob)
        force = self.screened(stamp, force, self.latest_force)
        if force is None:
            return
        self.latest_force = force
        if not self.lockstep:
            self.arrived(FORCE_SENSOR)
        self.forces[self.key(stamp)] = force
        self.advance()

    def on_state(self, blob: bytes) -> None:
        stamp, state = self.inputs.plant_state(PLANT_STATE, blob)
        state = self.screened(stamp, state, self.latest_state or (0.0, 0.0))
        if state is None:
            return
        self.latest_state = state
        if not self.lockstep:
            self.arrived(PLANT_STATE)
        self.states[self.key(stamp)] = state
        self.advance()

    def key(self, stamp: int) -> int:
        """Samples pair by stamp (ns): by tick in lockstep, as stamped in realtime."""
        return tick_of_ns(stamp, self.params["rate"]) if self.lockstep else stamp

    def advance(self) -> None:
        if not self.lockstep:
            self.answer_newest()
            return
        while not self.finished and self.next_tick in self.forces and \
                self.next_tick in self.states and not self.awaits_decision(self.next_tick):
            k = self.next_tick
            y_e, v_e = self.states.pop(k)
            force = self.forces.pop(k)
            if self.slew is not None:
                self.governed_gain(k * self.period, k * self.period * 1e-9, y_e)
            if self.fail_safe.tripped:  # the governor's: held on the run's clock
                self.controller.motor_force(force, y_e, v_e)  # its previous force moves on
                motor = self.fail_safe.command(k * self.period * 1e-9, y_e, v_e)
            else:
                motor = self.controller.motor_force(force, y_e, v_e)
            self.publisher.publish(encode_force(k * self.period, motor, MOTOR_FRAME))
            self.watchdog.progress()
            self.next_tick += 1
            if self.next_tick == self.ticks:
                finish(self)

    def awaits_decision(self, tick: int) -> bool:
        """Lockstep: a governor decision in effect by `tick` has not come yet."""
        return self.governor_feed is not None and self.governor_feed.missing(tick) is not None

    def answer_newest(self) -> None:
        """Realtime: once the force sample and the carriage state of a tick are both in, one
        command, stamped like them, for every such tick in order (a controller starved for
        a tick answers both, so that the plant has each answer its scheme needs); older
        unpaired samples are dropped.

        Driven by the plant's samples rather than by a timer of its own, the command reaches
        the plant before its next tick, as a hardware control loop would; a free-running
        timer would add up to a tick of lag that the stiff K_A E loop does not tolerate.
        """
        paired = sorted(self.forces.keys() & self.states.keys())
        if not paired:
            return
        for key in paired:
            force, (y_e, v_e) = self.forces[key], self.states[key]
            if self.slew is not None:
                self.governed_gain(key, time.monotonic(), y_e)
            if self.fail_safe.tripped:
                self.publish_safe(key)
            else:
                self.publish_command(key, self.controller.motor_force(force, y_e, v_e))
        for inbox in (self.forces, self.states):
            for old in [k for k in inbox if k <= paired[-1]]:
                del inbox[old]

    def on_stale(self, stale, now: float) -> None:
        """Stale inputs trip the safe state; while they stay stale, keep holding."""
        if self.latest_state is None:
            return
        self.enter_safe_state(self.stale.describe(stale, now), self.last_command, now,
                              self.latest_state[0])
        if now - self.last_publish >= 1.0 / self.params["rate"]:
            # a stale carriage state gives nothing to hold or damp: gravity compensation alone
            fresh = PLANT_STATE not in dict(stale)
            self.publish_safe(self.get_clock().now().nanoseconds, fresh)

    def publish_safe(self, stamp: int, fresh: bool = True) -> None:
        y_e, v_e = self.latest_state if fresh else (self.fail_safe.held_position, 0.0)
        self.publish_command(stamp, self.fail_safe.command(time.monotonic(), y_e, v_e))

    def publish_command(self, stamp: int, motor: float) -> None:
        self.publisher.publish(encode_force(stamp, motor, MOTOR_FRAME))
        self.last_command = motor
        self.last_publish = time.monotonic()


def main(args=None) -> None:
    sys.exit(run_nodes([ControllerNode], args))


if __name__ == "__main__":
    main()
