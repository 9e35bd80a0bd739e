"""Inject faults into a running graph from a process of its own; print what was sent.

    inject.py bad-inputs      NaN, absurd and malformed samples on the hand and sensor topics
    inject.py rogue SECONDS   a second publisher ("intruder") on the motor-force topic, a
                              plausible 229.6 N at about 1 kHz, until a fault is reported or
                              SECONDS pass
    inject.py sneak COUNT     COUNT plausible samples at 1 ms, then exit at once; how long
                              after the first one the fault was seen on /diagnostics
"""

import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from fad_ros.health import faults_in
from fad_msgs_py.topics import (DATA_QOS, DIAGNOSTICS, DIAGNOSTICS_QOS, FORCE_SENSOR,
                                HUMAN_STATE, MOTOR_FORCE)


def wait_matched(node, publisher, count, limit=20.0):
    deadline = time.monotonic() + limit
    while publisher.get_subscription_count() < count and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    assert publisher.get_subscription_count() >= count, "the graph never subscribed"


def hand(y_h) -> JointState:
    return JointState(name=["arm", "hand"], position=[0.0, y_h], velocity=[0.0, 0.0],
                      effort=[0.0, 0.0])


def bad_inputs(node) -> dict:
    hand_pub = node.create_publisher(JointState, HUMAN_STATE, DATA_QOS)
    force_pub = node.create_publisher(WrenchStamped, FORCE_SENSOR, DATA_QOS)
    wait_matched(node, hand_pub, 1)  # the plant
    wait_matched(node, force_pub, 2)  # the human and the controller
    hands = [hand(float("nan"))] * 3 + [hand(1e6)] * 2 + [JointState(name=["arm"])] * 2
    forces = []
    for value in (float("nan"), float("inf"), -3e7):
        msg = WrenchStamped()
        msg.wrench.force.z = value
        forces.append(msg)
    for msg in hands:
        msg.header.stamp = node.get_clock().now().to_msg()
        hand_pub.publish(msg)
        time.sleep(0.01)
    for msg in forces:
        msg.header.stamp = node.get_clock().now().to_msg()
        force_pub.publish(msg)
        time.sleep(0.01)
    for publisher in (hand_pub, force_pub):
        publisher.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
    return {HUMAN_STATE: len(hands), FORCE_SENSOR: len(forces)}


def plausible_command(node) -> WrenchStamped:
    """What the controller sends at the lift's end: nothing a sample check could refuse."""
    msg = WrenchStamped()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.header.frame_id = "fad_carriage"  # it even looks like the controller's
    msg.wrench.force.z = 229.6
    return msg


def intruder(node) -> tuple[list, object]:
    """(the faults /diagnostics reports, as they come; a motor-command publisher that every
    reader of the topic has matched, the plant and the runner's observer (else its samples
    might reach only the observer), or that has already been reported)."""
    faults = []
    node.create_subscription(DiagnosticArray, DIAGNOSTICS,
                             lambda array: faults.extend(faults_in(array)), DIAGNOSTICS_QOS)
    publisher = node.create_publisher(WrenchStamped, MOTOR_FORCE, DATA_QOS)
    wait_matched(node, publisher, 1)  # the plant or the observer
    deadline = time.monotonic() + 20.0
    # the plant may trip at the match alone and the run end before the second reader comes
    while (publisher.get_subscription_count() < 2 and not faults
           and time.monotonic() < deadline):
        rclpy.spin_once(node, timeout_sec=0.05)
    return faults, publisher


def rogue(node, seconds: float) -> dict:
    """Publish plausible commands at about 1 kHz, as a stray `ros2 topic pub` would, until a
    node reports a fault on /diagnostics or `seconds` pass; how long the graph took."""
    faults, publisher = intruder(node)
    sent, start = 0, time.monotonic()
    while not faults and time.monotonic() - start < seconds:
        publisher.publish(plausible_command(node))
        sent += 1
        rclpy.spin_once(node, timeout_sec=0.001)
    return {"sent": sent, "faults": faults,
            "noticed_after_s": time.monotonic() - start if faults else None}


def sneak(node, count: int, listen: float = 10.0) -> dict:
    """`count` plausible samples 1 ms apart, then no more; listen for the fault report."""
    faults, publisher = intruder(node)
    start, first_publish_wall = time.monotonic(), time.time()
    for _ in range(count):
        publisher.publish(plausible_command(node))
        time.sleep(0.001)
    publisher.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
    node.destroy_publisher(publisher)  # gone, as a short-lived `ros2 topic pub` is
    while not faults and time.monotonic() - start < listen:
        rclpy.spin_once(node, timeout_sec=0.001)
    return {"sent": count, "faults": faults, "first_publish_wall": first_publish_wall,
            "noticed_after_s": time.monotonic() - start if faults else None}


def main() -> None:
    rclpy.init()
    node = rclpy.create_node("intruder")
    try:
        if sys.argv[1] == "bad-inputs":
            result = bad_inputs(node)
        elif sys.argv[1] == "sneak":
            result = sneak(node, int(sys.argv[2]))
        else:
            result = rogue(node, float(sys.argv[2]))
        print(json.dumps(result))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
