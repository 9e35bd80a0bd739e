"""The graph's topics: names, message types and the one QoS profile they share.

Standard message types only, so that `ros2 topic echo` and `ros2 bag` work on any ROS 2
install without fad's packages.
"""

from __future__ import annotations

from geometry_msgs.msg import WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

__all__ = ["HUMAN_STATE", "PLANT_STATE", "FORCE_SENSOR", "MOTOR_FORCE", "CLOCK", "TOPICS",
           "DATA_QOS", "NODE_NAMES"]

HUMAN_STATE = "/fad/human/joint_states"  # JointState: arm [th_h, th_h', tau_h], hand [y_h, y_h', F_e]
PLANT_STATE = "/fad/plant/joint_states"  # JointState: carriage [y_e, y_e', F]
FORCE_SENSOR = "/fad/plant/force_sensor"  # WrenchStamped: F_e in force.z
MOTOR_FORCE = "/fad/controller/motor_force"  # WrenchStamped: F_A in force.z
CLOCK = "/clock"  # rosgraph_msgs/Clock, lockstep mode only

TOPICS = {HUMAN_STATE: JointState, PLANT_STATE: JointState, FORCE_SENSOR: WrenchStamped,
          MOTOR_FORCE: WrenchStamped, CLOCK: Clock}

# Reliable, so that lockstep never loses a tick; a deep history, so that a slow observer
# (recorder, echo) has a second of slack at 1 kHz before the writer overwrites its samples.
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

NODE_NAMES = {"human": "fad_human", "plant": "fad_plant", "controller": "fad_controller"}
