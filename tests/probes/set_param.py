"""Set parameters on a running node through its set_parameters service, one NAME=VALUE
after the other (one process: each probe's start-up and discovery cost seconds on a busy
machine), once the loop runs (a motor command has come); print as JSON the list of
answers, with the value and its type read back after each."""

import json
import sys
import time

import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter

from fad_msgs_py.topics import DATA_QOS, MOTOR_FORCE, TOPICS

node_name, settings = sys.argv[1], [arg.split("=", 1) for arg in sys.argv[2:]]
rclpy.init()
node = rclpy.create_node("fad_param_probe")
setter = node.create_client(SetParameters, f"/{node_name}/set_parameters")
getter = node.create_client(GetParameters, f"/{node_name}/get_parameters")
assert setter.wait_for_service(timeout_sec=20.0) and getter.wait_for_service(timeout_sec=20.0)
# the runner's observer follows /parameter_events for its summary: a change made before
# it listens would be one the summary never heard of
deadline = time.monotonic() + 20.0
while not any(info.node_name == "fad_observer"
              for info in node.get_subscriptions_info_by_topic("/parameter_events")):
    assert time.monotonic() < deadline, "the runner's observer never followed /parameter_events"
    rclpy.spin_once(node, timeout_sec=0.1)
# the loop runs: a change made before the plant's first tick proves nothing of a running node
commands = []
node.create_subscription(TOPICS[MOTOR_FORCE], MOTOR_FORCE, commands.append, DATA_QOS, raw=True)
deadline = time.monotonic() + 30.0
while not commands:
    assert time.monotonic() < deadline, "no motor command within 30 s: the loop never ran"
    rclpy.spin_once(node, timeout_sec=0.1)
answers = []
for name, value in settings:
    # typed as written, as `ros2 param set` does: 30 an integer, 30.0 a double
    value = int(value) if value.lstrip("-").isdigit() else float(value)
    future = setter.call_async(SetParameters.Request(
        parameters=[Parameter(name, value=value).to_parameter_msg()]))
    rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
    result = future.result().results[0]
    future = getter.call_async(GetParameters.Request(names=[name]))
    rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
    now = Parameter.from_parameter_msg(ParameterMsg(name=name, value=future.result().values[0]))
    answers.append({"successful": result.successful, "reason": result.reason,
                    "value": now.value, "type": now.type_.name})
print(json.dumps(answers))
node.destroy_node()
rclpy.try_shutdown()
