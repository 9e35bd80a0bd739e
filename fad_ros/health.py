"""Each graph node's own health on /diagnostics: rejected inputs, safe state, faults.

One DiagnosticStatus named "<node>: health" (hardware_id "fad"), published once a second
and at once whenever its level or message changes. ERROR means the node is in its safe state
or has failed; the runner stops the run on it and names the node. `faults_in` reads them back.
"""

from __future__ import annotations

from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from fad_msgs_py.conversions import stamp_of_ns
from fad_ros.lockstep import steady_clock
from fad_msgs_py.names import HEALTH_SUFFIX, RECORDED_TICKS, RECORDING_SUFFIX
from fad_msgs_py.topics import DIAGNOSTICS, DIAGNOSTICS_QOS

__all__ = ["Health", "HEALTH_SUFFIX", "faults_in", "health_values_in", "recorded_ticks_in",
           "recording_failures_in", "OK", "WARN", "ERROR"]

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
HARDWARE_ID = "fad"

Report = tuple[bytes, str, dict[str, str]]  # level, message, values


class Health:
    """`stamp`: the status's time (ns) on the run's one clock, sim time in lockstep."""

    def __init__(self, node: Node, report: Callable[[], Report], stamp: Callable[[], int]):
        self.node = node
        self.report = report
        self.stamp = stamp
        self.publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.last: tuple[bytes, str] | None = None
        node.create_timer(1.0, self.publish, clock=steady_clock())

    def changed(self) -> None:
        """Publish now if the level or the message differs from the last report."""
        report = self.report()
        if report[:2] != self.last:
            self.publish(report)

    def publish(self, report: Report | None = None) -> None:
        level, message, values = report or self.report()
        self.last = (level, message)
        status = DiagnosticStatus(level=level, name=self.node.get_name() + HEALTH_SUFFIX,
                                  message=message, hardware_id=HARDWARE_ID,
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = stamp_of_ns(self.stamp())
        self.publisher.publish(array)


def faults_in(array: DiagnosticArray) -> list[tuple[str, str]]:
    """[(node name, message)] of the ERROR health statuses in a /diagnostics message."""
    return [(s.name[:-len(HEALTH_SUFFIX)], s.message) for s in array.status
            if s.name.endswith(HEALTH_SUFFIX) and s.level == ERROR]


def health_values_in(array: DiagnosticArray) -> dict[str, dict[str, str]]:
    """{node name: {key: value}} of the health statuses in a /diagnostics message."""
    return {s.name[:-len(HEALTH_SUFFIX)]: {kv.key: kv.value for kv in s.values}
            for s in array.status if s.name.endswith(HEALTH_SUFFIX)}


def recording_failures_in(array: DiagnosticArray) -> list[tuple[str, str]]:
    """[(recorder node, message)] of the recordings a /diagnostics message says stopped
    (RECORDING_SUFFIX statuses at ERROR)."""
    return [(s.name[:-len(RECORDING_SUFFIX)], s.message) for s in array.status
            if s.name.endswith(RECORDING_SUFFIX) and s.level == ERROR]


def recorded_ticks_in(array: DiagnosticArray) -> dict[str, int]:
    """{recorder node: ticks it has recorded} of the recording progress statuses in a
    /diagnostics message (lockstep recorders report it: `RECORDING_SUFFIX`)."""
    progress = {}
    for s in array.status:
        if s.name.endswith(RECORDING_SUFFIX):
            ticks = {kv.key: kv.value for kv in s.values}.get(RECORDED_TICKS, "")
            if ticks.isdigit():
                progress[s.name[:-len(RECORDING_SUFFIX)]] = int(ticks)
    return progress
