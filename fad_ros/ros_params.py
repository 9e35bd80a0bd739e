"""ROS parameters of a fad node, declared from the one table in `fad_msgs_py.params`.

Every node declares every parameter (so one params file serves all), validates the set at
start-up, and refuses a bad `ros2 param set` at runtime with the schema's reason while it
keeps running on its old values.
"""

from __future__ import annotations

import json
from typing import Any, Callable

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python

from fad_core.operator_schedule import OPERATOR
from fad_msgs_py.names import HEALTH_SUFFIX, NODE_NAMES, OPERATOR_IN_FORCE
from fad_msgs_py.params import SCHEMA, ParamError, validate, validate_one

__all__ = ["READ_ONLY", "declare_all", "watch", "changed_in_force", "as_declared"]

#: Fixed for the life of a node: they shape its timers, queues and protocol, or the
#: experiment `fad-analysis identify` re-derives from the bag's parameters.
READ_ONLY = frozenset({"rate", "mode", "pipeline", "duration", "observers", "recorders",
                       "bag_path", "realtime_priority", "perturb_rms", "perturb_start", "perturb_period",
                       "perturb_low_hz", "perturb_high_hz", "perturb_lines", "perturb_seed",
                       "noise_force", "noise_position", "noise_velocity", "noise_seed"})


def declare_all(node: Node) -> dict[str, Any]:
    """Declare the whole schema on `node`; return the validated values (raises ParamError)."""
    for p in SCHEMA.values():
        descriptor = ParameterDescriptor(
            description=f"{p.description} [{p.unit}]" if p.unit else p.description,
            additional_constraints=p.rule(), read_only=p.name in READ_ONLY,
            dynamic_typing=p.kind is float)  # accept 150 as well as 150.0
        node.declare_parameter(p.name, p.default, descriptor)
    # a number's type stays double, as stock tools and bags expect, whether a params file
    # or `ros2 param set` wrote it as 150 or 150.0 (dynamic typing only lets 150 in)
    node.add_pre_set_parameters_callback(as_declared)
    declared = as_declared([node.get_parameter(name) for name in SCHEMA])
    node.set_parameters([p for p in declared if p.name in NUMBERS and
                         node.get_parameter(p.name).type_ is not Parameter.Type.DOUBLE])
    values = {name: node.get_parameter(name).value for name in SCHEMA}
    return {**values, **validate(values)}


#: The schema's real-valued parameters: declared double, kept double.
NUMBERS = frozenset(p.name for p in SCHEMA.values() if p.kind is float)


def as_declared(parameters: list[Parameter]) -> list[Parameter]:
    """`parameters` with each integer given to a real-valued parameter made a double."""
    return [Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            if p.name in NUMBERS and p.type_ is Parameter.Type.INTEGER else p
            for p in parameters]


def changed_in_force(event, in_force: dict[str, Any], nodes) -> dict[str, Any] | None:
    """The parameters in force after a /parameter_events `event`, when it changes any of
    the schema's on one of `nodes` (names like "/fad_controller") and the set stays valid
    (the node itself refused it otherwise); else None."""
    if event.node not in nodes:
        return None
    changes = {p.name: parameter_value_to_python(p.value)
               for p in list(event.new_parameters) + list(event.changed_parameters)
               if p.name in SCHEMA}
    return with_changes(in_force, changes)


def operator_in_force(array, in_force: dict[str, Any]) -> dict[str, Any] | None:
    """The parameters in force once the human's health in a /diagnostics `array` says which
    operator it has in force (an `operator_schedule` moves it during a run, without a
    parameter event), when that changes any of them and the set stays valid; else None."""
    for status in array.status:
        if status.name != NODE_NAMES["human"] + HEALTH_SUFFIX:
            continue
        told = next((kv.value for kv in status.values if kv.key == OPERATOR_IN_FORCE), None)
        try:
            operator = json.loads(told) if told is not None else {}
            changes = {name: float(operator[name]) for name in OPERATOR if name in operator}
        except (ValueError, TypeError):  # not the human's report as it writes it
            return None
        return with_changes(in_force, changes)
    return None


def with_changes(in_force: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any] | None:
    """`in_force` with `changes`, when they change anything and the set stays valid (the
    node itself refused it otherwise); else None."""
    if not changes or all(in_force.get(k) == v for k, v in changes.items()):
        return None
    try:
        validate({**in_force, **changes})
    except ParamError:
        return None
    return {**in_force, **changes}


def watch(node: Node, current: Callable[[], dict[str, Any]],
          apply: Callable[[dict[str, Any]], None]) -> None:
    """Validate runtime changes against the schema; hand accepted sets to `apply`."""
    pending: dict[str, Any] = {}

    def check(parameters) -> SetParametersResult:
        changes = {}
        try:
            for parameter in parameters:
                changes[parameter.name] = validate_one(parameter.name, parameter.value)
            merged = {**current(), **changes}
            validate(merged)
        except ParamError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        pending.clear()
        pending.update(merged)
        return SetParametersResult(successful=True)

    def accepted(parameters) -> None:
        if pending:
            apply(dict(pending))
            changed = ", ".join(f"{p.name}={p.value}" for p in parameters)
            node.get_logger().info(f"retuned: {changed}")

    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(accepted)
