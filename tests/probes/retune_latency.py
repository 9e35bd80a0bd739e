"""Set a parameter on a graph node and time how long until /diagnostics reports it (JSON)."""

import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from fad_msgs_py.topics import DIAGNOSTICS, DIAGNOSTICS_QOS

node_name, name, value = sys.argv[1], sys.argv[2], float(sys.argv[3])
rclpy.init()
node = rclpy.create_node("fad_retune_probe")
reports = []
node.create_subscription(DiagnosticArray, DIAGNOSTICS,
                         lambda a: reports.append((time.monotonic(), a)), DIAGNOSTICS_QOS)
setter = node.create_client(SetParameters, f"/{node_name}/set_parameters")
assert setter.wait_for_service(timeout_sec=20.0)
deadline = time.monotonic() + 20.0
while not reports and time.monotonic() < deadline:  # margins are being published
    rclpy.spin_once(node, timeout_sec=0.05)
before = {kv.key: kv.value for kv in reports[-1][1].status[0].values}
future = setter.call_async(SetParameters.Request(
    parameters=[Parameter(name, value=value).to_parameter_msg()]))
rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
accepted_at = time.monotonic()
seen_at = None
while seen_at is None and time.monotonic() < accepted_at + 10.0:
    rclpy.spin_once(node, timeout_sec=0.02)
    for at, array in reports:
        values = {kv.key: kv.value for kv in array.status[0].values}
        if at >= accepted_at and values.get(name) == str(value):
            seen_at = at
            break
node.destroy_node()
rclpy.try_shutdown()
print(json.dumps({"before": before, "accepted": future.result().results[0].successful,
                  "latency_s": None if seen_at is None else seen_at - accepted_at}))
