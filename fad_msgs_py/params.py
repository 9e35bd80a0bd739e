"""The one table of fad parameters: name, unit, default (the paper's values), bounds, meaning.

Everything else is derived from `SCHEMA`: the nodes' ROS parameter declarations, the
runner's and the CLI's `--set KEY=VALUE` parser, the YAML loader and docs/parameters.md.
Symbols are spelled as in Gadi et al. (2017): K_A -> ``KA``, l_a -> ``la``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from fad_core.operator_schedule import parse_schedule
from fad_msgs_py.safe_yaml import YamlLimitError, load_path, load_text

__all__ = [
    "ParamError",
    "Param",
    "SCHEMA",
    "PHYSICAL",
    "defaults",
    "validate",
    "validate_one",
    "parse_assignments",
    "load_file",
    "read_file",
    "shown",
    "resolve",
    "markdown_table",
]


MAX_VALUE_CHARS = 4096  # of one `--set KEY=VALUE` value


class ParamError(ValueError):
    """A parameter value or file that breaks the schema; the message is one line."""


@dataclass(frozen=True)
class Param:
    name: str
    default: Any
    unit: str
    description: str
    gt: float | None = None  # value must be > gt
    ge: float | None = None  # value must be >= ge
    le: float | None = None  # value must be <= le
    choices: tuple[str, ...] | None = None

    @property
    def kind(self) -> type:
        return type(self.default)

    def rule(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        parts = []
        if self.gt is not None:
            parts.append(f"> {self.gt:g}")
        if self.ge is not None:
            parts.append(f">= {self.ge:g}")
        if self.le is not None:
            parts.append(f"<= {self.le:g}")
        if self.kind is bool:
            return "true or false"
        if self.kind is str:
            return "text"
        kind = "an integer" if self.kind is int else "a number"
        return f"{kind} {' and '.join(parts)}" if parts else kind

    def check(self, value: Any) -> Any:
        """Return `value` coerced to this parameter's type, or raise ParamError."""
        kind = self.kind
        if kind is bool:
            if isinstance(value, bool):
                return value
            if isinstance(value, str) and value.lower() in ("true", "false"):
                return value.lower() == "true"
            raise self._error(value)
        if kind is str:
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise self._error(value)
            return value
        if isinstance(value, (bool, str, bytes)):  # "130" is text, not a number: the type
            raise self._error(value)               # is part of the rule, at runtime too
        if kind is int:
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            if not isinstance(value, int):
                raise self._error(value)
        try:
            number = float(value)
        except (TypeError, ValueError, OverflowError):  # OverflowError: an int beyond 1e308
            raise self._error(value) from None
        if not math.isfinite(number):
            raise self._error(value)
        if self.gt is not None and not number > self.gt:
            raise self._error(value)
        if self.ge is not None and not number >= self.ge:
            raise self._error(value)
        if self.le is not None and not number <= self.le:
            raise self._error(value)
        return int(number) if kind is int else number

    def _error(self, value: Any) -> ParamError:
        return ParamError(f"parameter '{self.name}' must be {self.rule()} (got {shown(value)})")


def shown(value: Any, limit: int = 60) -> str:
    """repr(value) cut to `limit` characters: an error line never echoes a huge value."""
    text = repr(value) if not isinstance(value, (list, dict)) else _short_repr(value, limit)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _short_repr(value: Any, limit: int) -> str:
    """repr of a (possibly aliased, exponentially large) container, built only to `limit`."""
    out: list[str] = []
    size = 0
    stack: list[Any] = [value]
    while stack and size <= limit:
        item = stack.pop()
        if isinstance(item, _Mark):
            piece = str(item)
        elif isinstance(item, (list, dict)):
            close, pairs = ("]", [(None, x) for x in item]) if isinstance(item, list) else \
                ("}", list(item.items()))
            stack.append(_Mark(close))
            for k, (key, element) in enumerate(reversed(pairs)):
                stack.append(element)
                if key is not None:
                    stack.append(_Mark(repr(key) + ": "))
                if k < len(pairs) - 1:
                    stack.append(_Mark(", "))
            piece = "[" if close == "]" else "{"
        else:
            piece = repr(item)
        out.append(piece)
        size += len(piece)
    return "".join(out)


class _Mark(str):
    """Punctuation pushed by `_short_repr`, told apart from string values."""


_TABLE = (
    # The paper's section 5 values.
    Param("M", 23.4, "kg", "mass of the moving block (carriage and load)", ge=0.01,
          le=1e4),
    Param("g", 9.81, "m/s^2", "gravity; the load's weight is W = M g", gt=0, le=100),
    Param("Kf", 0.0, "N s/m", "viscous friction of the FAD", ge=0, le=1e6),
    Param("J", 0.1, "kg m^2", "moment of inertia of the human arm", ge=1e-4, le=100),
    Param("B", 0.89, "N m s/rad", "viscous friction of the arm", ge=0, le=1e4),
    Param("K", 4.0, "N m/rad", "muscle stiffness", gt=0, le=1e5),
    Param("Gp", 2.0, "1", "spinal position-reflex gain", ge=0, le=1e3),
    Param("Gv", 0.3, "s", "spinal velocity-reflex gain", ge=0, le=100),
    Param("E", 920.0, "N/m", "stiffness of the flesh between hand and force sensor",
          gt=0, le=1e6),
    Param("la", 0.35, "m", "arm length (hand displacement y_h = la * theta_h)", gt=0,
          le=10),
    Param("KA", 125.0, "1", "force augmenting factor of eq. 8", gt=0, le=1e6),
    Param("Kd", 65.0, "N s/m", "controller derivative gain", ge=0, le=1e6),
    Param("Kp", 45.0, "N/m", "controller proportional gain", ge=0, le=1e6),
    Param("zoh_lead", 2.0, "tick", "ticks the controller extrapolates F_e by, to offset the "
          "lag of the motor's zero-order hold (half a tick) and of the pipeline (a tick); "
          "0 = eq. 8 sampled as written", ge=0, le=3),
    Param("pipeline", 1, "tick", "ticks from a plant state to the plant applying the motor "
          "command and hand position that answer it: 0 = the same tick (every tick a round "
          "trip), 1 = the next (pipelined, as a digital drive; every answer has a period)",
          ge=0, le=1),
    Param("d1", 0.04, "s", "position-reflex delay", ge=0, le=5.0),
    Param("d2", 0.04, "s", "velocity-reflex delay", ge=0, le=5.0),
    Param("operator_schedule", "", "", "changes of the operator during the run, `AT RAMP "
          "NAME=VALUE ...` separated by `;` (s of run time, s of linear ramp, new values of "
          "J, B, K, Gp, Gv, d1, d2); empty: the operator stays as given"),
    # The node graph.
    Param("rate", 1000.0, "Hz", "tick rate of every node", ge=10, le=20000),
    Param("mode", "lockstep", "", "lockstep (sim time, deterministic) or realtime (wall clock)",
          choices=("lockstep", "realtime")),
    Param("duration", 10.0, "s", "run length; the plant ends a lockstep run there", gt=0,
          le=86400),
    Param("observers", 0, "", "readers beside the loop's own (the runner's observer, "
          "recorders) that every data topic must have before the first tick",
          ge=0, le=16),
    Param("recorders", 0, "", "of the observers, the recorders (fad_analysis): every loop "
          "node awaits their readers by name before the first tick, the plant their "
          "readers of /clock too, and in lockstep it keeps within reach of the progress they "
          "report", ge=0, le=16),
    Param("lockstep_timeout", 5.0, "s", "wall time a lockstep node waits for an input",
          gt=0, le=600),
    # Faults: what a node accepts from a topic, and the safe state it falls back to.
    Param("stale_timeout", 0.02, "s", "realtime: an input older than this is stale and puts "
          "the controller or the plant's drive in the safe state", gt=0, le=10),
    Param("answer_wait", 0.004, "s", "realtime: how long past its tick the plant waits for "
          "the motor command and hand position its step needs (see pipeline) before it goes "
          "on with the newest ones it has (late, counted); 0 = never wait", ge=0, le=0.1),
    Param("realtime_priority", 50, "", "realtime: SCHED_FIFO priority of every thread of "
          "each node once samples flow, the plant's tick thread one above (needs root or an "
          "rtprio limit; if refused, the node runs on and its health status says so); "
          "0 = ordinary scheduling", ge=0, le=99),
    Param("safe_damping", 200.0, "N s/m", "safe state: damping added to gravity "
          "compensation while holding the load", ge=0, le=1e5),
    Param("safe_stiffness", 2000.0, "N/m", "safe state: stiffness holding the carriage at "
          "its position at the trip, against the human's push", ge=0, le=1e6),
    Param("safe_ramp", 0.2, "s", "safe state: time the motor force ramps from its last "
          "command to the holding force", gt=0, le=10),
    # The device's limits, from a ball-screw drive of this size: under 1 m of stroke,
    # 0.35-1.5 m/s (Matara UK, "Specifying a linear actuator", 2021) and a drive force of
    # about 9 times the load's weight.
    Param("max_position", 1.0, "m", "largest |position| a node accepts from a topic; the "
          "plant puts its drive in the safe state when the carriage goes beyond it (and ends "
          "the run, diverged, 1000 times beyond)", gt=0, le=1e6),
    Param("max_velocity", 1.5, "m/s", "largest |velocity| accepted; the plant's device "
          "limit as for max_position", gt=0, le=1e7),
    Param("max_force", 2000.0, "N", "largest |force| accepted from a topic; the plant's "
          "device limit as for max_position (sensor force and total force)", gt=0, le=1e12),
    # The analysis node.
    Param("bag_path", "", "", "folder the analysis node records the run to; empty: none"),
    Param("identify_window", 4.0, "s", "seconds of force-sensor data the live mode estimate "
          "uses", gt=0.5, le=60),
    Param("track_every", 0.0, "s", "run time between two updates of the live operator "
          "estimate (fad_analysis.operator.tracking; needs the perturbation and --bag); 0 = "
          "no tracking", ge=0, le=3600),
    Param("track_window", 30.0, "s", "longest window of the live operator estimate: its "
          "newest whole periods of the perturbation (at least two)", gt=0, le=3600),
    # The K_A governor (fad_analysis.operator.governor): off, K_A is the user's alone.
    Param("governor", False, "", "govern K_A from the live operator estimate: the gain in "
          "[KA_min, KA_max] nearest the request KA whose sampled growth is <= -sigma_min "
          "across the estimate's 95 % region (needs track_every)"),
    Param("KA_min", 1.0, "1", "governor: the least K_A the device may use", gt=0, le=1e6),
    Param("KA_max", 1e4, "1", "governor: the largest K_A the device may use", gt=0, le=1e6),
    Param("sigma_min", 0.5, "1/s", "governor: the decay rate every gain it uses must keep "
          "(sampled growth <= -sigma_min)", ge=0, le=100),
    Param("KA_slew", 100.0, "1/s", "governor: the most the effective K_A moves per second, "
          "so that F_A has no step", gt=0, le=1e6),
    Param("governor_hold", 3.0, "s", "governor: run time an estimate must keep allowing a "
          "gain nearer the request before the governor moves there (moves away at once)",
          ge=0, le=3600),
    Param("governor_patience", 2.0, "s", "governor: run time the gain in force may stand "
          "while the windows cannot tell the operator, after an estimate; then the safe "
          "state (the operator is no longer known)", ge=0, le=3600),
    Param("governor_delay", 0.5, "s", "governor: run time from an update's window end to "
          "its gain taking effect (lockstep: fixed, so that two runs are bit-identical)",
          ge=0, le=60),
    # The brain's virtual desired trajectory: a minimum-jerk lift, then hold.
    Param("lift_height", 0.2, "m", "carriage height the brain aims for", ge=-1, le=1),
    Param("lift_start", 0.5, "s", "time the lift begins", ge=0, le=86400),
    Param("lift_duration", 2.0, "s", "duration of the minimum-jerk lift", gt=0, le=86400),
    # Plant options, off by default so the paper case is reproduced exactly.
    Param("motor_force_limit", 0.0, "N", "saturation of |F_A| at the plant; 0 = none", ge=0,
          le=1e12),
    Param("end_stops", False, "", "clamp the carriage to [travel_min, travel_max]"),
    Param("travel_min", -0.1, "m", "lower end-stop of the ball screw", ge=-10, le=10),
    Param("travel_max", 0.6, "m", "upper end-stop of the ball screw", ge=-10, le=10),
    Param("pulse_force", 0.0, "N", "disturbance force pulse on the carriage; 0 = none",
          ge=-1e4, le=1e4),
    Param("pulse_start", 5.0, "s", "time the disturbance pulse begins", ge=0, le=86400),
    Param("pulse_duration", 0.01, "s", "duration of the disturbance pulse", gt=0, le=86400),
    # The identification experiment (fad_core.perturbation, `fad-analysis identify`).
    Param("perturb_rms", 0.0, "N", "rms of the multisine perturbation force the drive adds "
          "on the carriage; 0 = none", ge=0, le=1e3),
    Param("perturb_start", 5.0, "s", "time the perturbation begins (its first period is "
          "the transient the identification skips)", ge=0, le=86400),
    Param("perturb_period", 10.0, "s", "period of the multisine: its lines are multiples "
          "of 1 / period", gt=0.1, le=600),
    Param("perturb_low_hz", 0.5, "Hz", "lowest line of the multisine", gt=0, le=1e3),
    Param("perturb_high_hz", 20.0, "Hz", "highest line of the multisine", gt=0, le=1e3),
    Param("perturb_lines", 30, "", "number of log-spaced lines of the multisine", ge=1,
          le=1000),
    Param("perturb_seed", 1, "", "seed of the multisine's random phases", ge=0, le=2**31),
    Param("noise_force", 0.0, "N", "rms of the white noise on the published force sensor",
          ge=0, le=1e3),
    Param("noise_position", 0.0, "m", "rms of the white noise on the published carriage "
          "position", ge=0, le=1),
    Param("noise_velocity", 0.0, "m/s", "rms of the white noise on the published carriage "
          "velocity", ge=0, le=10),
    Param("noise_seed", 1, "", "seed of the sensor noise", ge=0, le=2**31),
)

SCHEMA: dict[str, Param] = {p.name: p for p in _TABLE}

#: The symbols of the paper's model (what the analysis needs), in the paper's order.
PHYSICAL = ("M", "Kf", "J", "B", "K", "Gp", "Gv", "E", "la", "KA", "Kd", "Kp", "g")


def defaults() -> dict[str, Any]:
    """Every parameter at its default (the paper's values)."""
    return {p.name: p.default for p in _TABLE}


def validate_one(name: str, value: Any) -> Any:
    """`value` checked and coerced for parameter `name`, or ParamError."""
    if name not in SCHEMA:
        raise ParamError(f"unknown parameter {name!r} (known: {', '.join(SCHEMA)})")
    return SCHEMA[name].check(value)


def validate(values: Mapping[str, Any]) -> dict[str, Any]:
    """Validate a full or partial set; also the rules between parameters."""
    checked = {name: validate_one(name, value) for name, value in values.items()}
    merged = {**defaults(), **checked}
    if merged["travel_min"] >= merged["travel_max"]:
        raise ParamError(
            f"parameter 'travel_min' must be < travel_max "
            f"(got {merged['travel_min']} >= {merged['travel_max']})")
    if merged["perturb_low_hz"] > merged["perturb_high_hz"]:
        raise ParamError(
            f"parameter 'perturb_low_hz' must be <= perturb_high_hz "
            f"(got {merged['perturb_low_hz']} > {merged['perturb_high_hz']})")
    if merged["KA_min"] > merged["KA_max"]:
        raise ParamError(f"parameter 'KA_min' must be <= KA_max "
                         f"(got {merged['KA_min']} > {merged['KA_max']})")
    if checked.get("operator_schedule"):
        _check_schedule(checked["operator_schedule"])
    return checked


def _check_schedule(text: str) -> None:
    """The schedule's form (`fad_core.operator_schedule`) and each value's own rule."""
    try:
        changes = parse_schedule(text)
        for number, change in enumerate(changes, 1):
            for name, value in change.values.items():
                try:
                    validate_one(name, value)
                except ParamError as exc:
                    raise ValueError(f"change {number}: {exc}") from None
    except ValueError as exc:
        raise ParamError(f"parameter 'operator_schedule': {exc}") from None


def parse_assignments(items: Iterable[str]) -> dict[str, Any]:
    """Parse ``KEY=VALUE`` strings (the ``--set`` option)."""
    values: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise ParamError(f"--set expects KEY=VALUE (got {item!r})")
        values[name.strip()] = validate_one(name.strip(), _scalar(name.strip(), text))
    return validate(values)


def _scalar(name: str, text: str) -> Any:
    """The value of `--set name=text`, read as YAML (so 150, 1e-3, true, ~ mean what they say)."""
    if name not in SCHEMA:
        validate_one(name, None)  # says it is unknown
    if len(text) > MAX_VALUE_CHARS:
        raise ParamError(f"parameter '{name}': the value is {len(text)} characters long; "
                         f"the limit is {MAX_VALUE_CHARS}")
    try:
        return load_text(text) if text else text
    except YamlLimitError as exc:
        raise ParamError(f"parameter '{name}': "
                         + str(exc).replace("the document", "the value", 1)) from None
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise ParamError(f"parameter '{name}': cannot read {shown(text)} ({problem})") from None


def load_file(path: str | Path) -> dict[str, Any]:
    """Load parameters from a flat YAML mapping or a ROS params file (``node: ros__parameters``)."""
    data = read_file(path)
    data.pop("description", None)
    return validate(data)


def read_file(path: str | Path) -> dict[str, Any]:
    """The mapping of names to values a parameter file holds, not yet validated (a
    scenario's also has `base`: fad_msgs_py.scenarios)."""
    path = Path(path)
    try:
        data = load_path(path)
    except YamlLimitError as exc:
        raise ParamError(f"parameter file {path}: {exc}") from None
    except OSError as exc:
        raise ParamError(f"cannot read parameter file {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ParamError(f"parameter file {path} is not UTF-8 text (byte {exc.start})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise ParamError(f"malformed YAML in {path}{where}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ParamError(f"parameter file {path} must hold a mapping of names to values")
    return _without_ros_owned(_unwrap_ros_params(data, path), path)


#: Parameters every ROS 2 node has, which `ros2 param dump` writes beside fad's: the runner
#: decides them per node (the loop's nodes count ticks by stamp, the lockstep recorder
#: follows /clock), so a file's values are read and left to it.
ROS_OWNED = frozenset({"use_sim_time", "start_type_description_service"})


def _unwrap_ros_params(data: dict, path: Path) -> dict:
    """A ROS params file's parameters: ``{NODE: {ros__parameters: {...}}}`` for one or more
    NODE (``/**``, ``/fad_controller``, as `ros2 param dump` writes), merged; a file where
    two nodes disagree on a value is refused. A flat mapping is returned as it is."""
    if not data or not all(isinstance(v, dict) and set(v) == {"ros__parameters"}
                           for v in data.values()):
        return dict(data)
    merged: dict[str, Any] = {}
    for node, inner in data.items():
        params = inner["ros__parameters"]
        if not isinstance(params, dict):
            raise ParamError(f"parameter file {path}: {node}: ros__parameters must hold a "
                             "mapping of names to values")
        for name, value in params.items():
            if name in merged and merged[name] != value and name not in ROS_OWNED:
                raise ParamError(f"parameter file {path}: '{name}' is {merged[name]!r} for one "
                                 f"node and {value!r} for {node}; one run has one value")
            merged[name] = value
    return merged


def _without_ros_owned(data: dict, path: Path) -> dict:
    """`data` less the ROS-owned parameters (checked to be what ROS would accept)."""
    for name in [n for n in data if n in ROS_OWNED or str(n).startswith("qos_overrides.")]:
        if name in ROS_OWNED and not isinstance(data[name], bool):
            raise ParamError(f"parameter file {path}: '{name}' must be true or false "
                             f"(got {data[name]!r})")
        del data[name]
    return data


def resolve(files: Iterable[str | Path] = (), assignments: Iterable[str] = (),
            scenario: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Defaults, overridden by the `scenario`'s values, by each file in turn, then by
    ``--set`` assignments."""
    values = {**defaults(), **(scenario or {})}
    for path in files:
        values.update(load_file(path))
    values.update(parse_assignments(assignments))
    return {**values, **validate(values)}


def markdown_table() -> str:
    """The table as Markdown, for docs/parameters.md."""
    rows = ["| name | unit | default | rule | meaning |", "|---|---|---|---|---|"]
    for p in _TABLE:
        rows.append(f"| `{p.name}` | {p.unit} | {p.default} | {p.rule()} | {p.description} |")
    return "\n".join(rows)
