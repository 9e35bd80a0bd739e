"""Raw CDR on the loop's topics: the bytes are rclpy's own, and bad blobs are refused."""

import math

import pytest
from geometry_msgs.msg import WrenchStamped
from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from fad_msgs_py import codec
from fad_msgs_py.conversions import (FORCE_SENSOR_FRAME, MOTOR_FRAME, NonFiniteValue,
                                     clock_msg, force_msg, human_state_msg, plant_state_msg,
                                     stamp_ns, stamp_of_ns)
from fad_ros.inputs import InputCheck
from fad_msgs_py.params import defaults

FINITE = st.floats(allow_nan=False, allow_infinity=False)


def same_wire_bytes(blob, typed, layout):
    """`blob` is rclpy's serialisation of `typed` on every byte CDR defines: its alignment
    padding is left uninitialised by rclpy (heap garbage), and written as zeros by us."""
    reference = serialize_message(typed)
    assert len(blob) == len(reference)
    differ = [i for i, (a, b) in enumerate(zip(blob, reference)) if a != b]
    assert set(differ) <= layout.padding, differ
    assert all(blob[i] == 0 for i in layout.padding)
    return True


STAMPS = st.integers(min_value=0, max_value=2**31 * 10**9 - 1)


def joint_row(msg: JointState) -> tuple[float, ...]:
    """Every joint's position, then velocity, then effort, as rclpy reads them."""
    return (*msg.position, *msg.velocity, *msg.effort)


@given(STAMPS, FINITE, st.sampled_from([FORCE_SENSOR_FRAME, MOTOR_FRAME]))
def test_force_bytes_are_serialize_message_and_decode_back(stamp, force, frame):
    typed = force_msg(stamp_of_ns(stamp), force, frame)
    blob = codec.encode_force(stamp, force, frame)
    assert same_wire_bytes(blob, typed, codec._FORCE[frame])
    assert codec.decode_force(blob) == (stamp, force)
    assert deserialize_message(blob, WrenchStamped) == typed


@given(STAMPS, FINITE, FINITE, FINITE, FINITE, FINITE, FINITE)
def test_human_state_bytes_are_serialize_message(stamp, theta, omega, torque, y_h, la, force):
    if not math.isfinite(la * omega):
        return  # the builders refuse it, as below
    typed = human_state_msg(stamp_of_ns(stamp), theta, omega, torque, y_h, la, force)
    blob = codec.encode_human_state(stamp, theta, omega, torque, y_h, la, force)
    assert same_wire_bytes(blob, typed, codec._HUMAN)
    assert codec.decode_hand(blob) == (stamp, y_h)
    assert deserialize_message(blob, JointState) == typed
    assert codec.decode_joint_values(blob) == (stamp, joint_row(typed))


@given(STAMPS, FINITE, FINITE, FINITE)
def test_plant_state_and_clock_bytes_are_serialize_message(stamp, y_e, v_e, total):
    typed = plant_state_msg(stamp_of_ns(stamp), y_e, v_e, total)
    blob = codec.encode_plant_state(stamp, y_e, v_e, total)
    assert same_wire_bytes(blob, typed, codec._PLANT)
    assert deserialize_message(blob, JointState) == typed
    assert codec.decode_plant_state(blob) == (stamp, y_e, v_e)
    assert codec.decode_joint_values(blob) == (stamp, joint_row(typed))
    clock = codec.encode_clock(stamp)
    assert same_wire_bytes(clock, clock_msg(stamp_of_ns(stamp)), codec._CLOCK)
    assert stamp_ns(deserialize_message(clock, Clock).clock) == stamp


def test_non_finite_values_are_never_encoded():
    with pytest.raises(NonFiniteValue):
        codec.encode_force(0, math.nan, MOTOR_FRAME)
    with pytest.raises(NonFiniteValue):
        codec.encode_plant_state(0, 0.0, math.inf, 0.0)
    with pytest.raises(NonFiniteValue):
        codec.encode_human_state(0, 0.0, 1e308, 0.0, 0.0, 10.0, 0.0)  # la omega overflows


def test_other_layouts_are_read_by_joint_name_the_slow_way():
    # another frame, joints in another order, an extra joint: still the same values
    wrench = WrenchStamped()
    wrench.header.frame_id = "a_real_sensor"
    wrench.wrench.force.z = 2.5
    assert codec.decode_force(serialize_message(wrench)) == (0, 2.5)
    arm = JointState(name=["hand", "elbow", "arm"], position=[0.07, 9.0, 0.2])
    assert codec.decode_hand(serialize_message(arm)) == (0, 0.07)
    carriage = JointState(name=["rail", "carriage"], position=[1.0, 0.3], velocity=[0.0, -0.1])
    assert codec.decode_plant_state(serialize_message(carriage)) == (0, 0.3, -0.1)
    assert codec.decode_joint_values(serialize_message(carriage)) == (0, (1.0, 0.3, 0.0, -0.1))


@pytest.mark.parametrize("blob", [
    b"", b"\x00\x01\x00\x00", b"\xff" * 7, b"junk" * 40,
    codec.encode_force(5, 1.0, MOTOR_FRAME)[:-3],  # cut short
])
def test_alien_and_short_blobs_are_refused_as_malformed(blob):
    check = InputCheck(defaults())
    for read, topic in ((check.force, "/f"), (check.hand_position, "/h"),
                        (check.plant_state, "/p")):
        assert read(topic, blob)[1] is None
    assert check.rejected == {"/f": 1, "/h": 1, "/p": 1}
    assert "malformed" in check.last_reason or "without the" in check.last_reason


def test_wrong_joints_nan_and_out_of_range_are_refused_with_their_stamp():
    check = InputCheck(defaults())
    elbow = JointState(name=["arm", "elbow"], position=[0.1, 0.2])
    assert check.hand_position("/h", serialize_message(elbow)) == (0, None)
    assert "joint 'hand'" in check.last_reason
    nan = codec._HUMAN.encode(7, (0.1, math.nan, 0.0, 0.0, 0.0, 0.0))  # as a bad peer would
    assert check.hand_position("/h", nan) == (7, None)
    assert "non-finite position" in check.last_reason
    far = codec.encode_plant_state(9, 2e6, 0.0, 0.0)
    assert check.plant_state("/p", far) == (9, None)
    assert "out-of-range position" in check.last_reason
    assert check.last_kind == "out-of-range position on /p"
    # a node warns once per kind: a second, different value is the same kind
    check.plant_state("/p", codec.encode_plant_state(10, 3e6, 0.0, 0.0))
    assert check.last_kind == "out-of-range position on /p" and "3e+06" in check.last_reason
    assert check.rejected == {"/h": 2, "/p": 2}


def test_the_type_names_of_the_pure_interface_are_the_topics_classes():
    """fad_msgs_py.names.TYPE_NAMES (read by the rclpy-free bag report) names the classes
    of fad_msgs_py.topics.TOPICS: one definition each, tied here."""
    from fad_msgs_py.names import TYPE_NAMES
    from fad_msgs_py.topics import TOPICS, ros_type_name
    assert TYPE_NAMES == {topic: ros_type_name(kind) for topic, kind in TOPICS.items()}


@given(st.integers(0, 2**31 - 1), st.integers(0, 999_999_999))
def test_the_leading_time_is_the_header_stamp_or_the_clock(sec, nanosec):
    """What the recorder takes as a lockstep message's log time, read from the bytes."""
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray
    stamp = Time(sec=sec, nanosec=nanosec)
    ns = sec * 1_000_000_000 + nanosec
    force = WrenchStamped()
    force.header.stamp = stamp
    joints = JointState(name=["a"], position=[1.0])
    joints.header.stamp = stamp
    diagnostics = DiagnosticArray()
    diagnostics.header.stamp = stamp
    for msg in (force, joints, diagnostics, Clock(clock=stamp)):
        assert codec.leading_time(serialize_message(msg)) == ns


def test_a_blob_without_a_leading_time_gives_none():
    assert codec.leading_time(b"") is None
    assert codec.leading_time(b"\x00\x01\x00\x00" + b"\x00" * 4) is None  # too short
    assert codec.leading_time(b"\x00\x07\x00\x00" + b"\x00" * 12) is None  # not CDR
    assert codec.leading_time(b"\x00\x01\x00\x00\x00\x00\x00\x00\xff\xff\xff\xff") is None
