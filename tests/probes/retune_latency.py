"""Set a parameter on a graph node and time how long until /diagnostics reports it (JSON)."""

import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from fad_msgs_py.names import MARGINS_STATUS
from fad_msgs_py.topics import DIAGNOSTICS, DIAGNOSTICS_QOS

node_name, name, value = sys.argv[1], sys.argv[2], float(sys.argv[3])
rclpy.init()
node = rclpy.create_node("fad_retune_probe")
reports = []  # (arrival, values of the margins status)


def on_array(array):
    for status in array.status:
        if status.name == MARGINS_STATUS:  # node health shares the topic
            reports.append((time.monotonic(), {kv.key: kv.value for kv in status.values}))


node.create_subscription(DiagnosticArray, DIAGNOSTICS, on_array, DIAGNOSTICS_QOS)
setter = node.create_client(SetParameters, f"/{node_name}/set_parameters")
if not setter.wait_for_service(timeout_sec=20.0):
    sys.exit(f"/{node_name}/set_parameters never appeared")
deadline = time.monotonic() + 20.0
while not reports and time.monotonic() < deadline:  # margins are being published
    rclpy.spin_once(node, timeout_sec=0.05)
if not reports:
    sys.exit("no stability margins on /diagnostics within 20 s")
before = reports[-1][1]
future = setter.call_async(SetParameters.Request(
    parameters=[Parameter(name, value=value).to_parameter_msg()]))
rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
accepted_at = time.monotonic()
seen_at = None
while seen_at is None and time.monotonic() < accepted_at + 10.0:
    rclpy.spin_once(node, timeout_sec=0.02)
    for at, values in reports:
        if at >= accepted_at and values.get(name) == str(value):
            seen_at = at
            break
node.destroy_node()
rclpy.try_shutdown()
print(json.dumps({"before": before, "accepted": future.result().results[0].successful,
                  "latency_s": None if seen_at is None else seen_at - accepted_at}))
