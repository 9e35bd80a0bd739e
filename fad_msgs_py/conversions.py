"""Model values <-> standard ROS messages, and tick index <-> stamp. The only place they meet."""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from fad_core.tick import period_ns

__all__ = ["NonFiniteValue", "stamp_of_tick", "tick_of_ns", "tick_of_stamp", "stamp_ns",
           "stamp_of_ns", "clock_msg", "force_msg", "force_of", "human_state_msg",
           "plant_state_msg"]

FORCE_SENSOR_FRAME = "fad_force_sensor"
MOTOR_FRAME = "fad_carriage"
ARM_JOINTS = ["arm", "hand"]
CARRIAGE_JOINTS = ["carriage"]


class NonFiniteValue(ValueError):
    """A node tried to publish NaN or inf: the last line of defence, no topic ever carries one."""


def _finite(what: str, *values: float) -> None:
    if not all(math.isfinite(v) for v in values):
        raise NonFiniteValue(f"refused to publish a non-finite {what} {values}")


def stamp_of_ns(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_of_tick(k: int, rate: float) -> Time:
    return stamp_of_ns(k * period_ns(rate))


def stamp_ns(stamp: Time) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec



def tick_of_ns(ns: int, rate: float) -> int:
    """The tick a stamp of `ns` nanoseconds belongs to."""
    return round(ns / period_ns(rate))


def tick_of_stamp(stamp: Time, rate: float) -> int:
    return tick_of_ns(stamp_ns(stamp), rate)


def clock_msg(stamp: Time) -> Clock:
    return Clock(clock=stamp)


def force_msg(stamp: Time, force: float, frame: str) -> WrenchStamped:
    _finite(frame, force)
    msg = WrenchStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.wrench.force.z = float(force)
    return msg


def force_of(msg: WrenchStamped) -> float:
    return msg.wrench.force.z


def human_state_msg(stamp: Time, theta: float, omega: float, torque: float, y_h: float,
                    la: float, force: float) -> JointState:
    _finite("arm state", theta, omega, torque, y_h, force)
    msg = JointState(name=ARM_JOINTS, position=[theta, y_h], velocity=[omega, la * omega],
                     effort=[torque, force])
    msg.header.stamp = stamp
    return msg


def plant_state_msg(stamp: Time, y_e: float, v_e: float, total_force: float) -> JointState:
    _finite("carriage state", y_e, v_e, total_force)
    msg = JointState(name=CARRIAGE_JOINTS, position=[y_e], velocity=[v_e], effort=[total_force])
    msg.header.stamp = stamp
    return msg
