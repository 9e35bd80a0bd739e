"""Bags fad did not write: another rosbag2 writer's bag of fad's topics is analysed like
fad's own, and a topic fad does not know is listed and skipped, never an error (issue 12)."""

import json

import numpy as np
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.msg import get_types_from_msg

from fad_analysis.bag.report import analyse, markdown_report
from fad_analysis.theory.scheme import run_scheme
from fad_msgs_py.names import FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, PLANT_STATE, TYPE_NAMES
from fad_msgs_py.params import defaults
from fad_msgs_py.scenarios import load_scenario

CUSTOM = "my_lab/msg/GripForce"


def write_foreign_bag(path, params, run):
    """The scheme's run as rosbags' own rosbag2 writer (its MCAP storage, CRC 0) writes it,
    with two topics of the lab's own: a standard type and a custom one."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg("float64 grip\nstring hand", CUSTOM))
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    JointState = store.types["sensor_msgs/msg/JointState"]
    WrenchStamped = store.types["geometry_msgs/msg/WrenchStamped"]
    Wrench, Vector3 = store.types["geometry_msgs/msg/Wrench"], store.types["geometry_msgs/msg/Vector3"]
    String, Grip = store.types["std_msgs/msg/String"], store.types[CUSTOM]
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_custom_data("fad_params", json.dumps(params))
    writer.open()
    connection = {topic: writer.add_connection(topic, TYPE_NAMES[topic], typestore=store)
                  for topic in (PLANT_STATE, FORCE_SENSOR, MOTOR_FORCE, HUMAN_STATE)}
    chatter = writer.add_connection("/lab/notes", "std_msgs/msg/String", typestore=store)
    grip = writer.add_connection("/lab/grip", CUSTOM, typestore=store)
    for k in range(len(run.t)):
        ns = k * 1_000_000
        header = Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="x")
        force = lambda value: WrenchStamped(header=header, wrench=Wrench(  # noqa: E731
            force=Vector3(x=0.0, y=0.0, z=float(value)), torque=Vector3(x=0.0, y=0.0, z=0.0)))
        messages = {
            PLANT_STATE: JointState(header=header, name=["carriage"],
                                    position=np.array([run.y_e[k]]),
                                    velocity=np.array([run.v_e[k]]), effort=np.zeros(1)),
            FORCE_SENSOR: force(run.force_sensor[k]), MOTOR_FORCE: force(run.motor_force[k]),
            HUMAN_STATE: JointState(header=header, name=["arm", "hand"],
                                    position=np.array([run.theta_h[k], run.y_h[k]]),
                                    velocity=np.zeros(2),
                                    effort=np.array([0.0, run.force_sensor[k]]))}
        for topic, msg in messages.items():
            writer.write(connection[topic], ns, store.serialize_cdr(msg, TYPE_NAMES[topic]))
        if k % 100 == 0:
            writer.write(chatter, ns, store.serialize_cdr(String(data="lifting"),
                                                          "std_msgs/msg/String"))
            writer.write(grip, ns, store.serialize_cdr(Grip(grip=1.5, hand="left"), CUSTOM))
    writer.close()


def test_another_writers_bag_is_analysed_and_its_own_topics_listed(tmp_path):
    params = {**defaults(), **load_scenario("paper"), "duration": 3.0}
    run = run_scheme(params)
    write_foreign_bag(tmp_path / "lab", params, run)
    report = analyse(tmp_path / "lab")
    assert report["foreign_topics"] == {"/lab/notes": "std_msgs/msg/String",
                                        "/lab/grip": CUSTOM}
    assert report["topics"]["/lab/grip"] == report["topics"]["/lab/notes"] == 31
    assert all(report["topics"][t] == len(run.t) for t in (PLANT_STATE, FORCE_SENSOR))
    assert not [p for p in report["problems"] if "lab" in p or "undecodable" in p]
    assert report["steady_force"] is not None
    assert np.isclose(report["steady_force"], np.mean(run.force_sensor[-1000:]), rtol=1e-9)
    assert "Not fad's topics" in markdown_report(report) and CUSTOM in markdown_report(report)


def test_another_writers_bag_is_played_and_a_type_this_python_lacks_is_named(tmp_path):
    import subprocess
    import sys
    from graph_support import ROOT, isolated_env
    params = {**defaults(), **load_scenario("paper"), "duration": 0.3}
    write_foreign_bag(tmp_path / "lab", params, run_scheme(params))
    played = subprocess.run([sys.executable, "-m", "fad_analysis.cli", "play",
                             str(tmp_path / "lab"), "--rate", "4", "--json"],
                            capture_output=True, text=True, timeout=120, cwd=ROOT,
                            env=isolated_env())
    assert played.returncode == 0, played.stderr
    doc = json.loads(played.stdout.strip().splitlines()[-1])  # Fast DDS logs to stdout too
    assert doc["played"]["/lab/notes"] == 4 and doc["played"][PLANT_STATE] == 301
    assert "/lab/grip" not in doc["played"]
    assert f"/lab/grip not played: no Python message type {CUSTOM}" in played.stderr
