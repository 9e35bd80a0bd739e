"""Wait for a /diagnostics status whose key KEY has VALUE; print it as JSON."""

import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray

from fad_msgs_py.topics import DIAGNOSTICS, DIAGNOSTICS_QOS

key, value, timeout = sys.argv[1], sys.argv[2], float(sys.argv[3])
rclpy.init()
node = rclpy.create_node("fad_diagnostics_probe")
found = []


def on_array(array):
    for status in array.status:
        values = {kv.key: kv.value for kv in status.values}
        if values.get(key) == value:
            found.append({"level": int.from_bytes(status.level, "little")
                          if isinstance(status.level, bytes) else int(status.level),
                          "message": status.message, "values": values,
                          "received_at": time.monotonic()})


node.create_subscription(DiagnosticArray, DIAGNOSTICS, on_array, DIAGNOSTICS_QOS)
deadline = time.monotonic() + timeout
while not found and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
node.destroy_node()
rclpy.try_shutdown()
if not found:
    sys.exit(f"no /diagnostics status with {key} = {value} within {timeout} s")
print(json.dumps(found[0]))
