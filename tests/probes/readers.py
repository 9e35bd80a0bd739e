"""Watch who reads TOPIC: print a JSON line {"at": monotonic s, "readers": [node names]}
at the start and at every change, for SECONDS at most. Its own participant drops a
stopped one when that one's lease runs out, as every writer's does."""

import json
import sys
import time

import rclpy

topic, seconds = sys.argv[1], float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("fad_readers_probe")
deadline = time.monotonic() + seconds
seen = None
while time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.02)
    readers = sorted(info.node_name for info in node.get_subscriptions_info_by_topic(topic))
    if readers != seen:
        print(json.dumps({"at": time.monotonic(), "readers": readers}), flush=True)
        seen = readers
rclpy.try_shutdown()
