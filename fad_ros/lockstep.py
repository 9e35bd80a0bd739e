"""Helpers every node uses to take part in a run: inbox by tick, watchdog, clean finish."""

from __future__ import annotations

import time
from typing import Callable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from fad_msgs_py.names import HUMAN_STATE, MOTOR_FORCE, PLANT_STATE
from fad_ros.node_main import NodeFailure

__all__ = ["steady_clock", "Watchdog", "finish", "publisher_names",
           "stalled_role"]

# How long a node may wait for its peers to appear at start-up (DDS discovery).
STARTUP_LIMIT = 20.0
# Steps a node takes before `lockstep_timeout` applies: until the first answers have gone
# round, a peer still matching its readers (discovery) is start-up, not a stall.
STARTUP_STEPS = 3


def steady_clock() -> Clock:
    """Wall-clock timers that keep running when /clock stops (use_sim_time)."""
    return Clock(clock_type=ClockType.STEADY_TIME)


class Watchdog:
    """Fails the node (one line, exit 1) when a lockstep input stops arriving."""

    def __init__(self, node: Node, timeout: float):
        self.node = node
        self.timeout = timeout
        self.steps = 0
        self.last = time.monotonic()
        self.created = self.last
        # a wait that is not a peer's fault, (what, since when) or None: the timeout
        # pauses while it lasts, up to its own limit (`fad_ros.governor_feed`)
        self.hold: Callable[[], tuple[str, float] | None] | None = None
        self.hold_limit = 0.0

    @property
    def started(self) -> bool:
        """Past start-up: `lockstep_timeout` applies from here on."""
        return self.steps >= STARTUP_STEPS

    def progress(self) -> None:
        self.steps += 1
        self.last = time.monotonic()

    def check(self, waiting_for: str, topics: tuple[str, ...] = ()) -> None:
        """`topics`: where the awaited inputs come from, to name their publishers."""
        now = time.monotonic()
        held = self.hold() if self.hold is not None and self.started else None
        if held is not None:
            what, since = held
            if now - since > self.hold_limit:
                raise NodeFailure(f"{self.node.get_name()}: no {what} within "
                                  f"{self.hold_limit:g} s (the analysis node stopped or "
                                  "stalled)")
            self.last = now
            return
        if self.started and now - self.last > self.timeout:
            raise NodeFailure(f"{self.node.get_name()}: no {waiting_for} within "
                              f"{self.timeout:g} s ({publisher_names(self.node, topics)} "
                              "stopped or stalled)")
        if not self.started and now - self.created > max(STARTUP_LIMIT, self.timeout):
            raise NodeFailure(f"{self.node.get_name()}: peers never appeared "
                              f"(waiting for {waiting_for})")


def publisher_names(node: Node, topics) -> str:
    """'publisher fad_plant' for the nodes publishing on `topics`, as the graph knows them."""
    names = sorted({info.node_name for topic in topics
                    for info in node.get_publishers_info_by_topic(topic)})
    return "publisher " + ", ".join(names) if names else "a peer node"


def finish(node: Node) -> None:
    """The node's work is done: run_nodes stops spinning once every node's is, then lets
    the readers acknowledge what it published (`node_main.deliver`)."""
    node.finished = True
    getattr(node, "on_finished", lambda: None)()  # run_nodes: all done, stop spinning


def stalled_role(last_tick: dict[str, int | None], latency: int) -> tuple[str, str] | None:
    """Which node holds a lockstep run up, from the last tick seen on each topic: (role,
    what it never sent). After the plant's state for tick k, its next step needs the
    answers to state k - `latency` (the `pipeline` parameter): the human's hand position
    stamped k + 1 - latency and the controller's motor force stamped k - latency; with both
    in, the plant owes state k + 1. The nodes that wait on the stalled one time out as
    well, so the first to report is often not the one to blame."""
    k = last_tick.get(PLANT_STATE)
    if k is None:
        return None  # the run never started: nothing to reason from
    hand, motor = last_tick.get(HUMAN_STATE), last_tick.get(MOTOR_FORCE)
    if hand is None or hand < k + 1 - latency:
        return "human", f"hand position for tick {k + 1 - latency}"
    if motor is None or motor < k - latency:
        return "controller", f"motor force for tick {k - latency}"
    return "plant", f"state for tick {k + 1}"
