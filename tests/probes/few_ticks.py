"""Send COUNT lockstep ticks on every tick topic, as the graph's nodes would, then leave:
a graph that went silent for a recorder started on its own. Prints {"sent": COUNT}."""

import json
import sys
import time

import rclpy

from fad_msgs_py.codec import encode_clock, encode_force, encode_human_state, encode_plant_state
from fad_msgs_py.conversions import FORCE_SENSOR_FRAME, MOTOR_FRAME
from fad_msgs_py.topics import (CLOCK, FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, PLANT_STATE,
                                TICK_TOPICS, loop_publisher)

count = int(sys.argv[1])
rclpy.init()
node = rclpy.create_node("fad_ticks_probe")
publishers = {topic: loop_publisher(node, topic) for topic in TICK_TOPICS}
deadline = time.monotonic() + 30.0
while not all(p.get_subscription_count() for p in publishers.values()):
    assert time.monotonic() < deadline, "the recorder never subscribed to every tick topic"
    rclpy.spin_once(node, timeout_sec=0.05)
encoders = {PLANT_STATE: lambda ns: encode_plant_state(ns, 0.0, 0.0, 235.2),
            FORCE_SENSOR: lambda ns: encode_force(ns, 2.0, FORCE_SENSOR_FRAME),
            MOTOR_FORCE: lambda ns: encode_force(ns, 233.2, MOTOR_FRAME),
            HUMAN_STATE: lambda ns: encode_human_state(ns, 0.0, 0.0, 0.0, 0.0, 0.3, 2.0),
            CLOCK: encode_clock}
for k in range(count):
    for topic, publisher in publishers.items():
        publisher.publish(encoders[topic](k * 1_000_000))
for publisher in publishers.values():
    assert publisher.wait_for_all_acked(rclpy.duration.Duration(seconds=20.0))
print(json.dumps({"sent": count}))
node.destroy_node()
rclpy.try_shutdown()
