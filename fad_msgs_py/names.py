"""The graph's names, free of rclpy: topics, node names, the /diagnostics status names.

`fad_msgs_py.topics` adds their message types and QoS; code that only reads bags (the
post-hoc report, the figures) imports the names from here.
"""

import json

HUMAN_STATE = "/fad/human/joint_states"  # JointState: arm [th_h, th_h', tau_h], hand [y_h, y_h', F_e]
PLANT_STATE = "/fad/plant/joint_states"  # JointState: carriage [y_e, y_e', F]
FORCE_SENSOR = "/fad/plant/force_sensor"  # WrenchStamped: F_e in force.z
MOTOR_FORCE = "/fad/controller/motor_force"  # WrenchStamped: F_A in force.z
CLOCK = "/clock"  # rosgraph_msgs/Clock, lockstep mode only
DIAGNOSTICS = "/diagnostics"  # diagnostic_msgs/DiagnosticArray: margins and node health
PARAMETER_EVENTS = "/parameter_events"  # rcl_interfaces/ParameterEvent, every node's changes
# diagnostic_msgs/DiagnosticArray: the live operator estimate (track_every), also on /diagnostics
OPERATOR_ESTIMATE = "/fad/analysis/operator_estimate"
# diagnostic_msgs/DiagnosticArray: each K_A governor decision (governor), also on /diagnostics
GOVERNOR = "/fad/analysis/governor"

#: Each topic's ROS type, by name (fad_msgs_py.topics has the classes; a test ties the two).
TYPE_NAMES = {HUMAN_STATE: "sensor_msgs/msg/JointState", PLANT_STATE: "sensor_msgs/msg/JointState",
              FORCE_SENSOR: "geometry_msgs/msg/WrenchStamped",
              MOTOR_FORCE: "geometry_msgs/msg/WrenchStamped", CLOCK: "rosgraph_msgs/msg/Clock",
              DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
              PARAMETER_EVENTS: "rcl_interfaces/msg/ParameterEvent",
              OPERATOR_ESTIMATE: "diagnostic_msgs/msg/DiagnosticArray",
              GOVERNOR: "diagnostic_msgs/msg/DiagnosticArray"}

NODE_NAMES = {"human": "fad_human", "plant": "fad_plant", "controller": "fad_controller",
              "analysis": "fad_analysis", "player": "fad_player"}
#: The loop's nodes by fully qualified name, as /parameter_events names them.
LOOP_NODES = frozenset(f"/{NODE_NAMES[role]}" for role in ("human", "plant", "controller"))
#: What the graph calls a node before its name is known: ROS sends a node's name on a
#: discovery topic of its own, after DDS has matched its endpoints.
UNKNOWN_NAME = "_NODE_NAME_UNKNOWN_"

#: Each graph node reports "<node>: health" on /diagnostics (`fad_ros.health`).
HEALTH_SUFFIX = ": health"
#: A node's health carries each parameter it changed at runtime as "param NAME": JSON value,
#: so that a reader that missed the /parameter_events message still learns it.
CHANGED_PARAM = "param "


#: The human's health carries the operator's parameters in force (J, B, K, Gp, Gv, d1, d2,
#: as JSON): they follow `operator_schedule`, so a recorded run holds its true operator.
OPERATOR_IN_FORCE = "operator"


def changed_params_in(values: dict[str, str]) -> dict[str, object]:
    """{name: value} of the runtime changes in one node's health values."""
    return {key[len(CHANGED_PARAM):]: json.loads(text) for key, text in values.items()
            if key.startswith(CHANGED_PARAM)}

#: The analysis node's live stability margins on /diagnostics.
MARGINS_STATUS = "fad: stability margins"
#: The analysis node's live operator estimate, on /diagnostics and OPERATOR_ESTIMATE; its
#: value OPERATOR_JSON holds the update whole (`fad_analysis.operator.tracking`).
OPERATOR_STATUS = "fad: operator estimate"
OPERATOR_JSON = "json"
#: The analysis node's K_A governor decisions, on /diagnostics and GOVERNOR, stamped with the
#: time they take effect; GOVERNOR_TICK names the tick of the window they rest on, KA_TARGET
#: the gain ("none": the safe state), GOVERNOR_REASON why (`fad_analysis.operator.governor`).
GOVERNOR_STATUS = "fad: K_A governor"
GOVERNOR_TICK = "window_tick"
KA_TARGET = "KA_target"
GOVERNOR_REASON = "governor_reason"


def governor_decision_in(values: dict[str, str]) -> tuple[int, float | None, str]:
    """(window tick, K_A or None for the safe state, why) of a GOVERNOR_STATUS's values;
    KeyError or ValueError where they are not a decision's."""
    target = values[KA_TARGET]
    return (int(values[GOVERNOR_TICK]), None if target == "none" else float(target),
            values.get(GOVERNOR_REASON, ""))


#: A recorder's progress on /diagnostics in lockstep ("<node>: recording", the value
#: RECORDED_TICKS): the plant runs at most `topics.RECORDER_SLACK` ticks ahead of it.
#: At ERROR, in either mode, the recording has stopped (its disk full; the message says
#: why) and NOT_RECORDED counts the messages dropped since: a recording fault, no loop's.
RECORDING_SUFFIX = ": recording"
RECORDED_TICKS = "recorded_ticks"
NOT_RECORDED = "not_recorded"
#: The plant's health value while a lockstep run waits for a recorder (what it waits for).
RECORDER_HOLD = "waiting_for_recorder"
#: The plant's health value naming who else published motor commands ("node /ns/name
#: (gid ...)"), by node name once the graph knows it: a trip can come before that.
COMMAND_INTRUDER = "command_intruder"
