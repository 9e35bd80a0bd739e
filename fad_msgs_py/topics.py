"""The graph's topics: names, message types and the one QoS profile they share.

Standard message types only, so that `ros2 topic echo` and `ros2 bag` work on any ROS 2
install without fad's packages.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import ParameterEvent
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

__all__ = ["HUMAN_STATE", "PLANT_STATE", "FORCE_SENSOR", "MOTOR_FORCE", "CLOCK", "DIAGNOSTICS",
           "PARAMETER_EVENTS", "OPERATOR_ESTIMATE", "GOVERNOR", "TOPICS", "TICK_TOPICS", "DATA_QOS",
           "REALTIME_DATA_QOS", "data_qos", "RECORDING_QOS", "EVENTS_QOS", "DIAGNOSTICS_QOS",
           "RECORDER_SLACK", "RECORDER_LEASE", "NODE_NAMES", "qos_of", "loop_publisher",
           "loop_subscription", "ros_type_name"]

from fad_msgs_py.names import (CLOCK, DIAGNOSTICS, FORCE_SENSOR, GOVERNOR,  # noqa: F401
                               HUMAN_STATE, MOTOR_FORCE, NODE_NAMES, OPERATOR_ESTIMATE,
                               PARAMETER_EVENTS, PLANT_STATE)

TOPICS = {HUMAN_STATE: JointState, PLANT_STATE: JointState, FORCE_SENSOR: WrenchStamped,
          MOTOR_FORCE: WrenchStamped, CLOCK: Clock, DIAGNOSTICS: DiagnosticArray,
          PARAMETER_EVENTS: ParameterEvent, OPERATOR_ESTIMATE: DiagnosticArray,
          GOVERNOR: DiagnosticArray}
#: The 1 kHz topics of a run: in lockstep each holds exactly one message per tick.
TICK_TOPICS = (PLANT_STATE, FORCE_SENSOR, MOTOR_FORCE, HUMAN_STATE, CLOCK)

# Reliable, so that lockstep never loses a tick; a deep history, so that a slow observer
# (recorder, echo) has five seconds of slack at 1 kHz before the writer overwrites its
# samples, without ever making the graph wait for it.
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

#: Realtime: the same, with 0.2 s of history. What a writer does for a reader that stopped
#: or died grows with its history: repairing up to 5000 samples a topic when a stopped
#: recorder is continued, letting go of 5000 unacknowledged ones when its lease ends, long
#: enough to stall the loop past its stale timeout (docs/faults.md, measured with
#: bench/chaos.py). A recorder away longer loses samples, which the bag's report names.
REALTIME_DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                               reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.VOLATILE)


def data_qos(mode: str) -> QoSProfile:
    """The loop topics' writers' QoS in a run of `mode` ('lockstep' or 'realtime')."""
    return DATA_QOS if mode == "lockstep" else REALTIME_DATA_QOS


#: Lockstep: how many ticks the plant may run ahead of a recorder that reports its progress
#: (names.RECORDING_SUFFIX). A recorder that stops taking data (stopped, its disk stalled)
#: then holds the run, where it would otherwise lose the samples the writers' DATA_QOS
#: history no longer holds; the rest of that history covers the peers' ticks in flight and
#: a progress report up to a tenth of a second old.
RECORDER_SLACK = DATA_QOS.depth * 4 // 5

#: Realtime: the recorder participant's lease (s), given to it by the runner's Fast DDS
#: profile. Writers pay for every sample to a stopped or dead reader until its lease runs
#: out (20 s by Fast DDS's default); one let go is not always found again on every topic
#: (docs/faults.md).
RECORDER_LEASE = 5.0

# The runner's observer and the recorder read every tick topic with 60 s of slack of their
# own: the samples a reader has received but not yet taken sit in its history, and in
# lockstep a starved observer 5000 behind lost samples from a history of 5000. The
# writers keep DATA_QOS.
RECORDING_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=60000,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)

# rclpy's own /parameter_events profile (depth 1000, reliable) and a small one for /diagnostics.
EVENTS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE)
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE)


def qos_of(topic: str, mode: str = "lockstep") -> QoSProfile:
    """The QoS of one of the graph's topics in a run of `mode`, for its writers and for
    every reader that must keep up with them (the recorder, the player)."""
    if topic == PARAMETER_EVENTS:
        return EVENTS_QOS
    if topic in (DIAGNOSTICS, OPERATOR_ESTIMATE, GOVERNOR):
        return DIAGNOSTICS_QOS
    return data_qos(mode)


def _run_mode(node) -> str:
    """The mode of a graph node's run (`GraphNode.params`); lockstep's deep history for a
    writer that is not one (a probe, a test's peer)."""
    return getattr(node, "params", {}).get("mode", "lockstep")


def loop_publisher(node, topic: str):
    """A publisher of one of the loop's topics, with its type and the QoS of the node's
    run (its history: `REALTIME_DATA_QOS`); it takes the raw CDR bytes of
    `fad_msgs_py.codec` (or a message)."""
    return node.create_publisher(TOPICS[topic], topic, data_qos(_run_mode(node)))


def loop_subscription(node, topic: str, callback, on_matched=None):
    """A raw subscription to one of the loop's topics: `callback(bytes)`, or
    `callback(bytes, message_info)` (rclpy tells them apart by the signature).
    `on_matched(QoSSubscriptionMatchedInfo)`, if given, is called as a writer matches or
    leaves, on DDS's event: before a new writer's first sample can arrive. DATA_QOS in
    both modes: what a reader keeps of what came, before it takes it, costs no writer."""
    events = SubscriptionEventCallbacks(matched=on_matched) if on_matched else None
    return node.create_subscription(TOPICS[topic], topic, callback, DATA_QOS, raw=True,
                                    event_callbacks=events)


def ros_type_name(msg_type) -> str:
    """'sensor_msgs/msg/JointState' for sensor_msgs.msg.JointState."""
    module = msg_type.__module__.split(".")[0]
    return f"{module}/msg/{msg_type.__name__}"
