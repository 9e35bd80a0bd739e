"""Bags written for tests with fad's own recorder, from stamps and values given."""

from __future__ import annotations

import json
from typing import Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import serialize_message

from fad_analysis.bag.recorder import BagRecorder, qos_profile
from fad_msgs_py.conversions import (force_msg, human_state_msg, plant_state_msg,
                                     stamp_of_ns)
from fad_msgs_py.names import HEALTH_SUFFIX, NODE_NAMES
from fad_msgs_py.topics import (DIAGNOSTICS, FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE,
                                PLANT_STATE, TOPICS, ros_type_name)

TICK_TOPICS = (PLANT_STATE, FORCE_SENSOR, MOTOR_FORCE, HUMAN_STATE)


def write_bag(path, stamps: Mapping[str, Sequence[int]], params: dict,
              values: Mapping[str, Sequence[float]] | None = None,
              plant_ticks: int | None = None, plant_health: dict | None = None,
              statuses: Sequence[tuple[int, DiagnosticStatus]] = ()) -> None:
    """One message per stamp (ns) and topic; `values` (per topic, one per stamp) fills the
    carriage position y_e (plant state), the force (force sensor, motor) or y_h (human);
    `plant_ticks`: a last health report of the plant that counts so many ticks published,
    with `plant_health`'s values beside; `statuses`: more /diagnostics, each at its stamp."""
    topics = {t: (ros_type_name(TOPICS[t]), qos_profile(5000))
              for t in (*TICK_TOPICS, DIAGNOSTICS)}
    recorder = BagRecorder(path, topics, {"fad_params": json.dumps(params)})
    for topic, topic_stamps in stamps.items():
        column = (values or {}).get(topic)
        for i, ns in enumerate(topic_stamps):
            stamp, value = stamp_of_ns(int(ns)), (0.0 if column is None else float(column[i]))
            if topic == PLANT_STATE:
                msg = plant_state_msg(stamp, value, 0.0, 0.0)
            elif topic == HUMAN_STATE:
                msg = human_state_msg(stamp, 0.0, 0.0, 0.0, value, 0.0, 1.9)
            else:
                msg = force_msg(stamp, value if column is not None else 1.9, "s")
            recorder.put(topic, int(ns), serialize_message(msg))
    for ns, status in statuses:
        report = DiagnosticArray(status=[status])
        report.header.stamp = stamp_of_ns(int(ns))
        recorder.put(DIAGNOSTICS, int(ns), serialize_message(report))
    if plant_ticks is not None:
        last = max(int(max(s, default=0)) for s in stamps.values())
        health = {"ticks": str(plant_ticks), **(plant_health or {})}
        status = DiagnosticStatus(name=NODE_NAMES["plant"] + HEALTH_SUFFIX, message="ok",
                                  values=[KeyValue(key=k, value=v) for k, v in health.items()])
        report = DiagnosticArray(status=[status])
        report.header.stamp = stamp_of_ns(last)
        recorder.put(DIAGNOSTICS, last + 1, serialize_message(report))
    recorder.close()


def diagnostics_stamps(bag) -> list[float]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        wanted = [c for c in reader.connections if c.topic == "/diagnostics"]
        return [(m := reader.deserialize(raw, c.msgtype)).header.stamp.sec
                + m.header.stamp.nanosec * 1e-9 for c, _, raw in reader.messages(wanted)]


def assert_clean_logs(folder, nodes: int = 4) -> None:
    """A normal run's node logs (`nodes` of them: the loop's three and the recorder's):
    no exception, no FATAL line, no traceback, no Fast DDS profile refused (XMLPARSER)."""
    logs = sorted(folder.glob("*.log"))
    assert len(logs) >= nodes, logs
    for log in logs:
        text = log.read_text(errors="replace")
        for word in ("Exception", "FATAL", "Traceback", "XMLPARSER"):
            assert word not in text, f"{log.name}: {text}"


def statuses(bag, topic: str, name: str) -> list[tuple[int, dict]]:
    """(header stamp ns, {key: value}) of every status named `name` on `topic`."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    found = []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, _, raw in reader.messages(
                connections=[c for c in reader.connections if c.topic == topic]):
            message = reader.deserialize(raw, connection.msgtype)
            stamp = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
            found += [(stamp, {kv.key: kv.value for kv in status.values})
                      for status in message.status if status.name == name]
    return found
