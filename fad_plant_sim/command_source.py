"""Who may command the device: the one controller the plant started with, nobody else.

This Fast DDS build has no DDS Security, so any process on the domain can publish motor
commands, and rclpy does not say which writer a sample came from (the message info that
would number each writer's samples raises SystemError in rclpy's EventsExecutor). Two
things do tell:
  * the subscription's matched-publisher count, which DDS raises when a writer matches,
    before that writer's first sample can arrive: more than one is an intrusion. The plant
    checks it on DDS's matched event, on every sample (so a sample is never applied while
    a second writer is matched) and every 10 ms; the event also counts the writers matched
    since the start, which catches one that came and went before the event was taken;
  * the graph: who publishes on the topic (node name and endpoint GID), asked then and
    every 100 ms. A node's name reaches the graph after its endpoints (ROS sends it on a
    discovery topic of its own), so an intruder is named once the graph has it, by GID
    before that, and as "a second writer" if it left before the graph showed it at all.
So the plant trusts the first publisher of the controller's name that it sees alone on the
topic, and treats any other writer (a stray `ros2 topic pub`, a second or restarted
controller) as an intrusion: it then refuses every motor command, since it cannot tell the
samples apart, and holds the load.
"""

from __future__ import annotations

from typing import Iterable, Protocol

from fad_msgs_py.names import UNKNOWN_NAME

__all__ = ["CommandSource"]


class Endpoint(Protocol):  # rclpy.topic_endpoint_info.TopicEndpointInfo
    node_name: str
    node_namespace: str
    endpoint_gid: list[int]


def _gid(endpoint: Endpoint) -> str:
    return ".".join(f"{b:02x}" for b in endpoint.endpoint_gid)


def _who(endpoint: Endpoint) -> str:
    namespace = endpoint.node_namespace.rstrip("/")
    return f"node {namespace}/{endpoint.node_name} (gid {_gid(endpoint)})"


class CommandSource:
    def __init__(self, controller_name: str, topic: str):
        self.controller_name = controller_name
        self.topic = topic
        self.trusted: str | None = None  # GID of the controller
        self.refused = False  # an intrusion was seen: every command is refused from then on
        self.strangers = ""  # who the last refusal named: "node /ns/name (gid ...)", ...

    def check(self, publishers: Iterable[Endpoint]) -> str:
        """'' while only our controller publishes; else why the commands are refused."""
        publishers = list(publishers)
        if self.trusted is None:
            if not publishers or any(p.node_name == UNKNOWN_NAME for p in publishers):
                return ""  # nothing yet, or discovery has not named every node yet
            ours = [p for p in publishers if p.node_name == self.controller_name]
            if len(ours) != 1:
                return self._refuse(publishers, f"{len(ours)} of them are named "
                                                f"{self.controller_name}")
            self.trusted = _gid(ours[0])
        strangers = [p for p in publishers if _gid(p) != self.trusted]
        return self._refuse(strangers, "") if strangers else ""

    def matched(self, count: int, publishers: Iterable[Endpoint], ever: int = 0) -> str:
        """'' while at most one writer is matched and (`ever`, where known) at most one
        has matched since the start; else why the commands are refused, naming the
        strangers the graph lists (`publishers`), if it lists them yet."""
        if count <= 1 and ever <= 1:
            return ""
        why = self.check(publishers)
        if why:
            return why
        self.refused = True
        if count <= 1:
            return (f"motor commands refused: {ever} writers have matched on {self.topic} "
                    "since the start, and one left before the graph named it (only the "
                    "controller the plant started with may command it)")
        return (f"motor commands refused: {count} writers are matched on {self.topic}, and "
                "the graph does not name the second yet (only the controller the plant "
                "started with may command it)")

    def _refuse(self, strangers: list[Endpoint], note: str) -> str:
        self.refused = True
        self.strangers = names = ", ".join(_who(p) for p in strangers)
        return (f"motor commands refused: {self.topic} is also published by {names}"
                f"{'; ' + note if note else ''} (only the controller the plant started "
                "with may command it)")
