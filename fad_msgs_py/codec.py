"""The loop's messages as raw CDR bytes: built and read with one `struct` call each.

The nodes publish bytes (rclpy's `Publisher.publish` takes them) and subscribe with
`raw=True`, so that no Python message object is built per tick. The wire format stays the
standard one (every byte CDR defines; its alignment padding is written as zeros): each
layout is found, not typed in, by serialising a template from the typed builders of
`conversions` with rclpy's own `serialize_message` and locating sentinel values in it.
A blob that does not fit the layout (another frame_id, other joint names, another length)
is read the slow way, with `deserialize_message`, and its values found by joint name; one
that does not deserialise is refused as malformed.
"""

from __future__ import annotations

import contextlib
import math
import operator
import os
import struct
import sys
from typing import Callable, Sequence

from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from fad_msgs_py.conversions import (ARM_JOINTS, CARRIAGE_JOINTS, FORCE_SENSOR_FRAME,
                                     MOTOR_FRAME, NonFiniteValue, clock_msg, force_msg,
                                     human_state_msg, plant_state_msg, stamp_ns, stamp_of_ns)

__all__ = ["Malformed", "FixedLayout", "encode_clock", "encode_force", "encode_human_state",
           "encode_plant_state", "decode_clock", "decode_force", "decode_hand",
           "decode_plant_state", "decode_joint_values", "leading_time"]

_NS = 1_000_000_000


class Malformed(ValueError):
    """A blob that is not the message its topic carries; `stamp` (ns) when it has one."""

    def __init__(self, reason: str, stamp: int | None = None):
        super().__init__(reason)
        self.stamp = stamp


class FixedLayout:
    """Where a template's stamp and float fields sit in its CDR bytes.

    `build(sec, nanosec, *values)` must return the typed message; the layout is the bytes
    `serialize_message` gives for it, cut into constant runs and the fields (stamp int32,
    uint32, then float64 values in the order given).
    """

    def __init__(self, build: Callable[..., object], value_count: int):
        codes = "iI" + "d" * value_count
        sentinels = [0x1234_5601, 0x0123_4567] + [1.0 + (i + 1) * 2.0 ** -20 + math.pi * 1e-9
                                                   for i in range(value_count)]
        blob = serialize_message(build(*sentinels))
        if blob[1] != 1:
            raise RuntimeError("the template is not little-endian CDR")
        fields = []  # (offset, field index, struct code)
        for index, (code, value) in enumerate(zip(codes, sentinels)):
            packed = struct.pack("<" + code, value)
            at = blob.find(packed)
            if at < 0 or blob.find(packed, at + 1) >= 0:
                raise RuntimeError(f"sentinel {value!r} is not in the template exactly once")
            fields.append((at, index, code))
        field_at = {at: (index, code) for at, index, code in fields}
        msg_type = type(build(*sentinels))
        self.padding = _padding(blob, msg_type, {at + i for at, _, code in fields
                                                 for i in range(struct.calcsize(code))})
        fmt, position, slot = "<", 0, 0
        self.constants: list[tuple[int, bytes]] = []  # (struct slot, bytes that never change)
        self.field_slots = [0] * len(codes)  # the struct slot of sec, nanosec, values...
        while position < len(blob):
            if position in field_at:
                index, code = field_at[position]
                fmt += code
                self.field_slots[index] = slot
                slot += 1
                position += struct.calcsize("<" + code)
                continue
            end = position + 1
            kind = position in self.padding
            while end < len(blob) and end not in field_at and (end in self.padding) == kind:
                end += 1
            if kind:  # written as zeros, never compared
                fmt += f"{end - position}x"
            else:
                fmt += f"{end - position}s"
                self.constants.append((slot, blob[position:end]))
                slot += 1
            position = end
        self.struct = struct.Struct(fmt)
        self.template = blob
        # Encoding and decoding run several times a tick in every node: the slots are
        # gathered by one itemgetter each, not by a Python loop over them.
        self._constant_values = tuple(constant for _, constant in self.constants)
        self._constant_parts = _tuple_getter([s for s, _ in self.constants])
        self._field_parts = _tuple_getter(self.field_slots)
        # encoding: the struct's slots in order, from (*constants, sec, nanosec, *values)
        given = {s: i for i, (s, _) in enumerate(self.constants)}
        given.update({s: len(self.constants) + i for i, s in enumerate(self.field_slots)})
        self._in_slot_order = _tuple_getter([given[s] for s in range(slot)])

    def encode(self, stamp: int, values: Sequence[float]) -> bytes:
        """The CDR bytes with header.stamp = `stamp` (ns) and the float fields = `values`."""
        return self.struct.pack(*self._in_slot_order(
            (*self._constant_values, stamp // _NS, stamp % _NS, *values)))

    def decode(self, blob: bytes) -> tuple[int, tuple[float, ...]] | None:
        """(stamp in ns, values), or None when `blob` is not of this layout."""
        if len(blob) != self.struct.size:
            return None
        parts = self.struct.unpack(blob)
        if self._constant_parts(parts) != self._constant_values:
            return None
        sec, nanosec, *values = self._field_parts(parts)
        return sec * _NS + nanosec, tuple(values)


def _tuple_getter(slots: list[int]) -> Callable[[tuple], tuple]:
    """parts -> (parts[slot] for slot in slots), as a tuple however many slots."""
    if len(slots) == 1:
        only = slots[0]
        return lambda parts: (parts[only],)
    return operator.itemgetter(*slots) if slots else lambda parts: ()


def _padding(blob: bytes, msg_type, fields: set[int]) -> set[int]:
    """The bytes of `blob` that no field of the message depends on: CDR's alignment
    padding (rclpy leaves it uninitialised) and whatever else deserialisation ignores.
    Found by changing each byte in turn and reading the message back."""
    reference = deserialize_message(blob, msg_type)
    padding = set()
    with _quiet_stderr():  # the typesupport prints each broken length it meets
        for i in range(len(blob)):
            if i in fields:
                continue
            changed = bytearray(blob)
            changed[i] ^= 0x5A
            try:
                same = deserialize_message(bytes(changed), msg_type) == reference
            except Exception:  # noqa: BLE001 - a length or count byte broke the message
                same = False
            if same:
                padding.add(i)
    return padding


@contextlib.contextmanager
def _quiet_stderr():
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(devnull)
        os.close(saved)


def _finite(what: str, values: Sequence[float]) -> None:
    # a finite sum is finite values (a NaN or an infinity makes any sum non-finite); an
    # overflowing sum of finite values is told apart by the slow check
    if not math.isfinite(sum(values)) and not all(math.isfinite(v) for v in values):
        raise NonFiniteValue(f"refused to publish a non-finite {what} {tuple(values)}")


def _force_layout(frame: str) -> FixedLayout:
    return FixedLayout(lambda sec, nanosec, force: force_msg(
        stamp_of_ns(sec * _NS + nanosec), force, frame), 1)


def _human_template(sec, nanosec, theta, y_h, omega, omega_hand, torque, force) -> JointState:
    msg = human_state_msg(stamp_of_ns(sec * _NS + nanosec), theta, omega, torque, y_h, 1.0,
                          force)
    msg.velocity = [omega, omega_hand]  # la omega, set apart so that each sentinel is unique
    return msg


_FORCE = {frame: _force_layout(frame) for frame in (FORCE_SENSOR_FRAME, MOTOR_FRAME)}
# position [theta, y_h], velocity [omega, la omega], effort [torque, F_e]
_HUMAN = FixedLayout(_human_template, 6)
_PLANT = FixedLayout(lambda sec, nanosec, y_e, v_e, total: plant_state_msg(
    stamp_of_ns(sec * _NS + nanosec), y_e, v_e, total), 3)
_CLOCK = FixedLayout(lambda sec, nanosec: clock_msg(stamp_of_ns(sec * _NS + nanosec)), 0)


def encode_clock(stamp: int) -> bytes:
    """A rosgraph_msgs/Clock at `stamp` (ns)."""
    return _CLOCK.encode(stamp, ())



def encode_force(stamp: int, force: float, frame: str) -> bytes:
    """A WrenchStamped with force.z = `force` (N), as `conversions.force_msg` builds it."""
    _finite(frame, (force,))
    return _FORCE[frame].encode(stamp, (float(force),))


def encode_human_state(stamp: int, theta: float, omega: float, torque: float, y_h: float,
                       la: float, force: float) -> bytes:
    """The arm's JointState, as `conversions.human_state_msg` builds it."""
    values = (theta, y_h, omega, la * omega, torque, force)
    _finite("arm state", values)
    return _HUMAN.encode(stamp, tuple(map(float, values)))


def encode_plant_state(stamp: int, y_e: float, v_e: float, total_force: float) -> bytes:
    """The carriage's JointState, as `conversions.plant_state_msg` builds it."""
    values = (y_e, v_e, total_force)
    _finite("carriage state", values)
    return _PLANT.encode(stamp, tuple(map(float, values)))


def _typed(blob: bytes, msg_type):
    try:
        return deserialize_message(blob, msg_type)
    except Exception:  # noqa: BLE001 - rclpy raises bare exceptions for bad CDR
        raise Malformed("a malformed message") from None


def _joint(msg: JointState, joint: str, field: str) -> float:
    try:
        return getattr(msg, field)[list(msg.name).index(joint)]
    except (ValueError, IndexError):
        raise Malformed(f"a JointState without the {field} of joint '{joint}'",
                        stamp_ns(msg.header.stamp)) from None


def decode_force(blob: bytes) -> tuple[int, float]:
    """(stamp ns, force.z) of a WrenchStamped, whatever its frame."""
    for layout in _FORCE.values():
        fast = layout.decode(blob)
        if fast is not None:
            return fast[0], fast[1][0]
    msg = _typed(blob, WrenchStamped)
    return stamp_ns(msg.header.stamp), msg.wrench.force.z


def leading_time(blob: bytes) -> int | None:
    """The builtin_interfaces/Time (ns) a serialized message begins with: a std_msgs/Header's
    stamp (JointState, WrenchStamped, DiagnosticArray) or a Clock's time. It sits right
    after the 4-byte CDR encapsulation, unaligned by anything before it, in either byte
    order; None for a blob too short, of another encapsulation, or with nanosec >= 1e9."""
    if len(blob) < 12 or blob[0] != 0 or blob[1] not in (0, 1):
        return None
    sec, nanosec = struct.unpack_from("<iI" if blob[1] else ">iI", blob, 4)
    return sec * _NS + nanosec if nanosec < _NS else None


def decode_clock(blob: bytes) -> int:
    """The time (ns) of a rosgraph_msgs/Clock."""
    fast = _CLOCK.decode(blob)
    if fast is not None:
        return fast[0]
    return stamp_ns(_typed(blob, Clock).clock)


def decode_hand(blob: bytes) -> tuple[int, float]:
    """(stamp ns, y_h) of the arm's JointState (joint 'hand')."""
    fast = _HUMAN.decode(blob)
    if fast is not None:
        return fast[0], fast[1][1]
    msg = _typed(blob, JointState)
    return stamp_ns(msg.header.stamp), _joint(msg, ARM_JOINTS[1], "position")


def decode_plant_state(blob: bytes) -> tuple[int, float, float]:
    """(stamp ns, y_e, y_e') of the carriage's JointState (joint 'carriage')."""
    fast = _PLANT.decode(blob)
    if fast is not None:
        return fast[0], fast[1][0], fast[1][1]
    msg = _typed(blob, JointState)
    joint = CARRIAGE_JOINTS[0]
    return stamp_ns(msg.header.stamp), _joint(msg, joint, "position"), \
        _joint(msg, joint, "velocity")


def decode_joint_values(blob: bytes) -> tuple[int, tuple[float, ...]]:
    """(stamp ns, every joint's position, then velocity, then effort) of a JointState: the
    carriage's or the arm's by their layouts (14 times faster than deserializing), any
    other whole."""
    for layout in (_PLANT, _HUMAN):
        fast = layout.decode(blob)
        if fast is not None:
            return fast
    msg = _typed(blob, JointState)
    return stamp_ns(msg.header.stamp), (*msg.position, *msg.velocity, *msg.effort)
