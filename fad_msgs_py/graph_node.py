"""The base of the human, plant and controller nodes: what every node of the graph shares."""

from __future__ import annotations

import threading
from typing import Any

from rclpy.node import Node

from fad_msgs_py.lockstep import Watchdog, tick_count
from fad_msgs_py.ros_params import declare_all, watch
from fad_msgs_py.topics import NODE_NAMES

__all__ = ["GraphNode"]


class GraphNode(Node):
    """Declares the parameter table, reads mode and run length, keeps the lockstep watchdog,
    and applies runtime parameter changes through `retune`, never in the middle of a
    realtime tick (subclasses step their model under `self.stepping`)."""

    def __init__(self, role: str):
        super().__init__(NODE_NAMES[role])
        self.finished, self.exit_code = False, 0
        self.params: dict[str, Any] = declare_all(self)
        self.lockstep = self.params["mode"] == "lockstep"
        self.ticks = tick_count(self.params)
        self.watchdog = Watchdog(self, self.params["lockstep_timeout"])
        self.stepping = threading.Lock()
        self.loop = None  # realtime mode's FixedRateLoop, where the node has one
        watch(self, lambda: self.params, self._apply)

    def _apply(self, params: dict[str, Any]) -> None:
        with self.stepping:
            self.params = params
            self.retune(params)

    def retune(self, params: dict[str, Any]) -> None:
        """Hand accepted parameters to the model."""
        raise NotImplementedError
