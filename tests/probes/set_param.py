"""Set one parameter on a running node through its set_parameters service; print the answer."""

import json
import sys

import rclpy
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter

node_name, name, value = sys.argv[1], sys.argv[2], float(sys.argv[3])
rclpy.init()
node = rclpy.create_node("fad_param_probe")
setter = node.create_client(SetParameters, f"/{node_name}/set_parameters")
getter = node.create_client(GetParameters, f"/{node_name}/get_parameters")
assert setter.wait_for_service(timeout_sec=20.0) and getter.wait_for_service(timeout_sec=20.0)
future = setter.call_async(SetParameters.Request(
    parameters=[Parameter(name, value=value).to_parameter_msg()]))
rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
result = future.result().results[0]
future = getter.call_async(GetParameters.Request(names=[name]))
rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
now = future.result().values[0].double_value
print(json.dumps({"successful": result.successful, "reason": result.reason, "value": now}))
node.destroy_node()
rclpy.try_shutdown()
