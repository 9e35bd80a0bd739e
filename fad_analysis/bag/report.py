"""Post-hoc analysis of a recorded run: did it behave as the analysis predicted?

The bag is read record by record with the `mcap` library's stream reader, independent of
the writer, so that a bag cut short (SIGKILL, full disk) still yields every complete chunk;
CDR payloads are decoded with rosbags' Jazzy type store. No rclpy.
"""

from __future__ import annotations

import json
import re
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from fad_analysis.bag.bag_files import BagError, BagFiles, bag_files
from fad_analysis.bag.governor_log import decisions_in, governor_changes, governor_lines
from fad_analysis.bag.completeness import (describe_missing, expected_stamps, is_sorted,
                                           missing_stamps, off_the_run, on_the_run,
                                           unrecorded_ticks, until_the_stop)
from fad_analysis.bag.mcap_reading import mcap_records
from fad_analysis.bag.recorder import PARAMS_FILE, STOPPED_KEY
from fad_msgs_py.safe_yaml import MAX_FILE_BYTES
from fad_msgs_py.params import SCHEMA, ParamError, defaults, validate, validate_one
from fad_core.tick import period_ns, tick_count
from fad_msgs_py.names import (COMMAND_INTRUDER, DIAGNOSTICS, FORCE_SENSOR as FORCE, GOVERNOR,
                               HEALTH_SUFFIX, HUMAN_STATE as HUMAN, MARGINS_STATUS,
                               MOTOR_FORCE as MOTOR, NODE_NAMES, PARAMETER_EVENTS,
                               PLANT_STATE as PLANT, TYPE_NAMES, UNKNOWN_NAME,
                               changed_params_in)

__all__ = ["BagError", "BagData", "bag_messages", "read_bag", "analyse",
           "recording_problems", "markdown_report"]


@dataclass
class BagData:
    counts: dict[str, int] = field(default_factory=dict)
    # per tick topic, in file order: header stamps (ns, int64), and the force (N) or the
    # joint state's positions (then velocities, with `every_value`; one row a message);
    # numpy arrays once read, 8 bytes a number, so that an hour of 1 kHz record fits in
    # memory
    stamps: dict[str, Any] = field(default_factory=dict)
    values: dict[str, Any] = field(default_factory=dict)
    parameter_changes: list[tuple[str, str, Any]] = field(default_factory=list)
    types: dict[str, str] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    stopped: str = ""  # why the recorder stopped before the run's end, as the bag says
    params: dict[str, Any] = field(default_factory=dict)
    health: dict[str, dict[str, Any]] = field(default_factory=dict)  # per graph node
    foreign: dict[str, str] = field(default_factory=dict)  # not fad's topics: topic -> type
    # the live margins as the analysis node published them: (stamp ns, level, values)
    margins: list[tuple[int, str, dict[str, str]]] = field(default_factory=list)
    # the K_A governor's decisions (`governor_log.decisions_in`), as recorded
    governor: list[dict[str, Any]] = field(default_factory=list)
    # what happened when, for a time axis: (stamp ns, what): parameter changes and each
    # node's health changing level
    events: list[tuple[int, str]] = field(default_factory=list)
    files: list[str] = field(default_factory=list)  # the MCAP files read, in order
    widths: dict[str, int] = field(default_factory=dict)  # numbers a joint state row holds
    # (0: the topic's values are not kept)
    metadata: dict[str, Any] | None = None  # metadata.yaml's, when it could be read
    # joint states' velocities and the human's values kept too (`read_bag`); else a plant
    # row is its positions alone
    every_value: bool = False

    def in_time_order(self, topic: str, column: int | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
        """(stamps ns, values) of a tick topic sorted by stamp, `column` of a joint state's
        rows if given; both empty when the topic has no values."""
        stamps = np.asarray(self.stamps.get(topic, ()), dtype=np.int64)
        values = np.asarray(self.values.get(topic, ()), dtype=float)
        if not stamps.size or values.shape[:1] != stamps.shape:
            return np.empty(0, dtype=np.int64), np.empty(0)
        if self.params.get("mode") == "lockstep":  # a second writer's samples are not read
            own = on_the_run(stamps, period_ns(self.params["rate"]), tick_count(self.params))
            if not own.all():
                stamps, values = stamps[own], values[own]
        if not is_sorted(stamps):
            order = np.argsort(stamps, kind="stable")
            stamps, values = stamps[order], values[order]
        return stamps, values if column is None else values[:, column]


def _load_params(folder: Path, data: BagData) -> dict[str, Any]:
    params = defaults()
    sources = [folder / PARAMS_FILE]
    for source in sources:
        if source.is_file():
            try:
                if source.stat().st_size > MAX_FILE_BYTES:
                    raise ValueError("too large")
                return _recorded(params, json.loads(source.read_text()), data)
            except (ValueError, OSError):
                data.problems.append(f"{source.name} unreadable; using defaults")
    if data.metadata:  # read with the bag's files (a problem said there if unreadable)
        try:
            stored = json.loads((data.metadata.get("custom_data") or {}).get("fad_params",
                                                                             "{}"))
            return _recorded(params, stored, data)
        except (AttributeError, TypeError, ValueError):
            data.problems.append("metadata.yaml's fad_params unreadable")
    data.problems.append("no recorded parameters; the paper's defaults are assumed")
    return params


def _recorded(params: dict[str, Any], stored: Any, data: BagData) -> dict[str, Any]:
    """The defaults updated with each recorded value the schema accepts; each one it does
    not is a problem, and its default stands."""
    if not isinstance(stored, dict):
        data.problems.append("the recorded parameters are not a mapping; defaults are used")
        return params
    for name, value in stored.items():
        if name not in SCHEMA:
            continue
        try:
            params[name] = validate_one(name, value)
        except ParamError as exc:
            data.problems.append(f"recorded {exc}; its default is used")
    if stored and "pipeline" not in stored:
        params["pipeline"] = 0  # recorded before the pipeline existed: the same-tick loop
    return params


def bag_messages(path: str | Path, types: dict[str, str], problems: list[str],
                 channel_metadata: dict[str, dict[str, str]] | None = None,
                 files: BagFiles | None = None) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log time in ns, serialized message) of every message of the bag at `path`,
    file after file, in file order; `types` gets each topic's type name, `channel_metadata`
    (if given) each topic's MCAP channel metadata (rosbag2: offered_qos_profiles,
    topic_type_hash). A bag that was not closed, or is damaged, is read as far as it goes,
    and `problems` says so. `files`: the bag's files, found already (`bag_files`)."""
    files = bag_files(path, problems) if files is None else files
    read_any = False
    for mcap_path in files.files:
        count = 0
        for message in _file_messages(mcap_path, types, problems, channel_metadata):
            count += 1
            yield message
        read_any = read_any or count > 0
        listed = files.listed_count(mcap_path)
        if listed is not None and count < listed:
            problems.append(f"{mcap_path.name}: {count} of the {listed} messages "
                            "metadata.yaml counts could be read")
    if not read_any and not types:
        raise BagError(f"{', '.join(str(f) for f in files.files)} holds no readable MCAP "
                       "records" + (f" ({problems[-1]})" if problems else ""))


def _file_messages(mcap_path: Path, types: dict[str, str], problems: list[str],
                   channel_metadata: dict[str, dict[str, str]] | None
                   ) -> Iterator[tuple[str, int, bytes]]:
    from mcap.records import Channel, Message, Schema
    schemas: dict[int, str] = {}
    channels: dict[int, str] = {}
    for record in mcap_records(mcap_path, problems):
        if isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel):
            channels[record.id] = record.topic
            types[record.topic] = schemas.get(record.schema_id, "")
            if channel_metadata is not None:
                channel_metadata[record.topic] = dict(record.metadata)
        elif isinstance(record, Message) and record.channel_id in channels:
            yield channels[record.channel_id], record.log_time, record.data


def read_bag(path: str | Path, every_value: bool = False) -> BagData:
    """Every decodable message of the bag; problems are listed, not raised, where possible.
    The human's joint states are counted and stamped, and of the plant's the position is
    kept: the values no report reads (the human's, the carriage's velocity: 29 MB each an
    hour of record) are kept only if asked (`every_value`)."""
    from rosbags.typesys import Stores, get_typestore

    data = BagData(every_value=every_value)
    if not every_value:
        data.widths[HUMAN] = 0
    store = get_typestore(Stores.ROS2_JAZZY)
    undecodable: dict[str, int] = {}
    files = bag_files(path, data.problems)
    data.files, data.metadata = [f.name for f in files.files], files.info
    custom = data.metadata.get("custom_data") if isinstance(data.metadata, dict) else None
    stopped = custom.get(STOPPED_KEY) if isinstance(custom, dict) else None
    if stopped:
        data.stopped = str(stopped)
        data.problems.append(stopped_problem(data.stopped))
    for topic, _, payload in bag_messages(path, data.types, data.problems, files=files):
        if TYPE_NAMES.get(topic) != data.types[topic]:  # another writer's topic (or a fad
            # name with another type): listed and counted, not read
            data.foreign[topic] = data.types[topic]
            data.counts[topic] = data.counts.get(topic, 0) + 1
        elif not _decode(store, data, topic, data.types[topic], payload):
            undecodable[topic] = undecodable.get(topic, 0) + 1
    data.problems.extend(f"{n} undecodable message(s) on {topic}"
                         for topic, n in undecodable.items())
    kept: list[np.ndarray] = []
    for topic in list(data.stamps):  # the compact buffers as arrays (their memory, shared)
        stamps = np.frombuffer(data.stamps[topic], dtype=np.int64)
        # topics stamped alike (the plant's two, the controller's answers) share one
        # array: an hour of 1 kHz stamps is 29 MB a topic
        data.stamps[topic] = next((k for k in kept if np.array_equal(k, stamps)), stamps)
        if data.stamps[topic] is stamps:
            kept.append(stamps)
        if topic not in data.values:  # the human's, not asked for
            continue
        values = np.frombuffer(data.values[topic], dtype=float)
        data.values[topic] = values.reshape(data.stamps[topic].size, -1) \
            if topic in (PLANT, HUMAN) else values
    path = Path(path)
    data.params = _load_params(path if path.is_dir() else path.parent, data)
    for node, name, value in data.parameter_changes:
        try:
            data.params.update(validate({name: value}))
        except ParamError:
            data.problems.append(f"ignored refused change {node}: {name}={value!r}")
    # a change the recorder's /parameter_events reader missed (made while it matched, at
    # start-up) is still in its node's health, which every node repeats
    for node, health in sorted(data.health.items()):
        for name, value in changed_params_in(health.get("values", {})).items():
            if name in SCHEMA and data.params.get(name) != value:
                try:
                    data.params.update(validate({name: value}))
                except ParamError:
                    continue
                data.parameter_changes.append((f"/{node}", name, value))
    return data


def _decode(store, data: BagData, topic: str, msgtype: str, payload: bytes) -> bool:
    """Take one message of fad's topics into `data`; False if it cannot be decoded."""
    try:
        msg = store.deserialize_cdr(payload, msgtype)
    except Exception:  # one damaged message does not end the report
        return False
    data.counts[topic] = data.counts.get(topic, 0) + 1
    if topic == DIAGNOSTICS:
        _health(data, msg)
    if topic == GOVERNOR:
        data.governor.extend(decisions_in(msg, _ns))
        return True
    if topic == PARAMETER_EVENTS:
        for p in list(msg.new_parameters) + list(msg.changed_parameters):
            value = _parameter_value(p.value)
            if p.name in SCHEMA and value is not None:
                data.parameter_changes.append((msg.node, p.name, value))
                data.events.append((_ns(msg.stamp), f"{msg.node}: {p.name} = {value}"))
        return True
    header = getattr(msg, "header", None)
    if header is None:
        return True
    if topic in (PLANT, HUMAN) and data.widths.get(topic) != 0:  # 0: values not kept
        row = [*msg.position, *msg.velocity] if data.every_value else list(msg.position)
        width = data.widths.setdefault(topic, len(row))
        if len(row) != width:  # every state of a topic has the same joints
            data.counts[topic] -= 1
            return False
        data.values.setdefault(topic, array("d")).extend(row)
    elif topic in (FORCE, MOTOR):
        data.values.setdefault(topic, array("d")).append(msg.wrench.force.z)
    data.stamps.setdefault(topic, array("q")).append(_ns(header.stamp))
    return True


LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
LEVEL_OF_NAME = {name: level for level, name in LEVEL_NAMES.items()}


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _health(data: BagData, msg) -> None:
    """Keep each node's worst health, its first ERROR (a writer the graph could not name
    yet then named as a later report of the node names its GID) and its last report; the
    live margins; and each change of a node's level, as an event."""
    for status in msg.status:
        level = int(status.level[0] if isinstance(status.level, bytes) else status.level)
        if status.name == MARGINS_STATUS:
            data.margins.append((_ns(msg.header.stamp), LEVEL_NAMES.get(level, str(level)),
                                 {kv.key: kv.value for kv in status.values}))
        if not status.name.endswith(HEALTH_SUFFIX):
            continue
        name = status.name[:-len(HEALTH_SUFFIX)]
        node = data.health.setdefault(name, {"worst": "OK", "first_error": None})
        level_name = LEVEL_NAMES.get(level, str(level))
        if node.get("last_level", "OK") != level_name:
            data.events.append((_ns(msg.header.stamp), f"{name}: {level_name} {status.message}"))
        node["last_level"] = level_name
        if level > LEVEL_OF_NAME.get(node["worst"], level):
            node["worst"] = level_name
        if level >= 2 and node["first_error"] is None:
            node["first_error"] = status.message
        node["last"] = status.message
        node["values"] = {kv.key: kv.value for kv in status.values}
        if node["first_error"] and COMMAND_INTRUDER in node["values"]:
            node["first_error"] = _named(node["first_error"], node["values"][COMMAND_INTRUDER])


_ENDPOINT = re.compile(r"node (\S+) \(gid ([0-9a-f.]+)\)")  # as CommandSource names a writer


def _named(message: str, later: str) -> str:
    """`message` with each writer it could not name given the name `later` gives its GID."""
    names = {gid: name for name, gid in _ENDPOINT.findall(later) if UNKNOWN_NAME not in name}
    return _ENDPOINT.sub(lambda m: f"node {names.get(m[2], m[1])} (gid {m[2]})"
                         if UNKNOWN_NAME in m[1] else m[0], message)


def _parameter_value(value) -> Any:
    # rcl_interfaces/ParameterValue: type 1 bool, 2 integer, 3 double, 4 string
    return {1: value.bool_value, 2: value.integer_value, 3: value.double_value,
            4: value.string_value}.get(value.type)


def _gaps(stamps: np.ndarray, period: int) -> dict[str, Any]:
    if stamps.size < 2:
        return {"gaps": 0, "largest_gap_s": 0.0}
    steps = np.diff(stamps if is_sorted(stamps) else np.sort(stamps))
    # a step of n periods (rounded half up) misses n - 1 ticks: only steps of 1.5 periods
    # or more miss any, so only they are rounded (no more arrays of an hour's length)
    long = steps[steps >= 2 * period - period // 2]
    missing = int(np.sum((long + period // 2) // period - 1))
    return {"gaps": int(np.count_nonzero(steps > (3 * period) // 2)), "missing_ticks": missing,
            "largest_gap_s": float(steps.max() * 1e-9)}


def _completeness(data: BagData, p: dict[str, Any], period: int,
                  ended_early: bool = False) -> list[str]:
    """Problem lines for every tick topic that misses stamps the plant's own say it must
    hold, and for a lockstep run that stopped before its last tick (`ended_early`: the
    runner knows it did, and the answers still in flight are not owed; so is a recording
    that says it stopped early, which that problem names)."""
    ended_early = ended_early or bool(data.stopped)
    lockstep = p["mode"] == "lockstep"
    ticks = tick_count(p)
    problems = off_the_run(data.stamps, period, ticks) if lockstep else []
    unanswered = p["pipeline"] + 1 if ended_early else 0
    expected = expected_stamps(data.stamps, period, lockstep, ticks, unanswered)
    if data.stopped and expected:
        expected = until_the_stop(expected, period, p["pipeline"] + 1)
    origin = int(expected[PLANT][0]) if expected else 0
    for topic, gone in missing_stamps(data.stamps, period, lockstep, ticks, unanswered,
                                      expected).items():
        problems.append(describe_missing(topic, gone, expected[topic].size, period,
                                         lockstep, origin))
    if lockstep and expected and expected[PLANT].size < ticks and not ended_early:
        problems.append(f"the run stopped at tick {expected[PLANT].size - 1} of 0..{ticks - 1}")
    published = data.health.get(NODE_NAMES["plant"], {}).get("values", {}).get("ticks")
    if not lockstep and published is not None and published.isdigit():
        unrecorded = unrecorded_ticks(data.stamps, int(published))
        if unrecorded:
            problems.append(unrecorded)
    return problems


def stopped_problem(reason: str) -> str:
    """The problem of a bag whose recorder stopped early, for `reason` (its STOPPED_KEY)."""
    return f"the recording stopped before the run's end: {reason}"


def recording_problems(path: str | Path, ended_early: bool = False,
                       data: BagData | None = None) -> list[str]:
    """What `analyse` would list as the bag's problems about its recording alone (damage,
    parameters, missing ticks), without the analysis: the runner's check at a run's end.
    `ended_early`: a lockstep run the runner ended or saw interrupted before its last
    tick, which the bag is then not expected to reach. `data`: the bag, read already."""
    data = read_bag(path) if data is None else data
    period = period_ns(data.params["rate"])
    return data.problems + _completeness(data, data.params, period, ended_early)


#: The shortest free response the mode identification reads: this long, and 2 periods of
#: the predicted dominant mode.
MIN_QUIET_S = 1.0
#: The longest it reads, from the start of the quiet input: the pencil's Hankel matrix,
#: and its memory, grow with the window, and a stable mode has decayed far below its start
#: by then (at -1.15 1/s, by 1e-5 in 10 s)
MAX_QUIET_S = 10.0


def _identify(t: np.ndarray, force: np.ndarray, p: dict[str, Any], predicted_hz: float,
              h: float) -> dict[str, Any]:
    """The dominant mode of the force where the input is quiet, with the range its two
    halves give; or no numbers and a note saying why (too little quiet data, no mode)."""
    from fad_analysis.theory.identify import dominant_mode
    from fad_core.trajectory import input_quiet_from
    start = input_quiet_from(p)
    quiet = force[(t >= start) & (t < start + MAX_QUIET_S)]
    window = quiet.size * h
    needed = max(MIN_QUIET_S, 2.0 / predicted_hz if predicted_hz > 0 else 0.0)
    out: dict[str, Any] = {"frequency_hz": None, "growth_rate": None, "window_s": window,
                           "from_s": start}
    if p["perturb_rms"]:  # driven from perturb_start to the end: no free growth to see
        out.update(window_s=0.0, note=(
            f"a perturbed run: a multisine of {p['perturb_rms']:g} N rms drives the loop "
            f"from t = {p['perturb_start']:g} s to the end, a forced response, not free "
            f"growth or decay; `fad-analysis identify BAG` identifies the operator from "
            f"it and gives that operator's margins"))
        return out
    if window < needed:
        out["note"] = (f"not enough data where the input is quiet: {window:.2f} s after "
                       f"t = {start:g} s (the lift and any pulse), {needed:.2f} s needed")
        return out
    mode = dominant_mode(quiet, h)
    if mode is None:
        out["note"] = "no oscillation identified in the quiet data"
        return out
    halves = [dominant_mode(part, h) for part in np.array_split(quiet, 2)]
    rates = [mode.growth_rate] + [m.growth_rate for m in halves if m is not None]
    out.update(frequency_hz=mode.frequency_hz, growth_rate=mode.growth_rate,
               growth_rate_range=[min(rates), max(rates)])
    return out


def _diverged(t: np.ndarray, y_e: np.ndarray, p: dict[str, Any]) -> str | None:
    """'the carriage reached its end-stop ...' when it did: growth beyond any fit."""
    if not p["end_stops"]:
        return None
    hit = np.flatnonzero((y_e >= p["travel_max"] - 1e-9) | (y_e <= p["travel_min"] + 1e-9))
    if not hit.size:
        return None
    return (f"the carriage reached its end-stop (y_e = {y_e[hit[0]]:g} m) at "
            f"t = {t[hit[0]]:.3f} s")


def _seconds_from(stamps: np.ndarray, origin: int, chunk: int = 1 << 20) -> np.ndarray:
    """(stamps - origin) in seconds, exact in integers first (wall-clock stamps are beyond
    float64's 2^53 ns), a chunk at a time: no integer copy of an hour's stamps."""
    out = np.empty(stamps.size)
    for begin in range(0, stamps.size, chunk):
        out[begin:begin + chunk] = (stamps[begin:begin + chunk] - origin) * 1e-9
    return out


def _rise_and_settling(t: np.ndarray, y: np.ndarray, start: float, target: float):
    if target == 0 or t.size < 10:
        return None, None
    # first and last indices by argmax of masks, one float array worked in place: an
    # hour's record is 29 MB an array, and index arrays of nearly every sample were 58 MB
    moving = t >= start
    rel = y - y[0]
    rel /= target
    above10, above90 = moving & (rel >= 0.1), moving & (rel >= 0.9)
    rise = float(t[np.argmax(above90)] - t[np.argmax(above10)]) \
        if above10.any() and above90.any() else None
    rel -= 1.0
    outside = np.abs(rel, out=rel) > 0.02
    if not outside.any():
        return rise, 0.0
    last = outside.size - 1 - int(np.argmax(outside[::-1]))
    return rise, float(t[last + 1] - start) if last + 1 < t.size else None


def analyse(path: str | Path, data: BagData | None = None) -> dict[str, Any]:
    """The report of a bag as a JSON-ready dictionary (`data`: the bag, read already)."""
    from fad_analysis.theory.sampled import sampled_stability
    from fad_analysis.theory.spectrum import rightmost_roots
    from fad_core.trajectory import last_second, steady_force

    data = read_bag(path) if data is None else data
    p = data.params
    period = period_ns(p["rate"])
    report: dict[str, Any] = {"bag": str(path), "files": data.files,
                              "topics": dict(sorted(data.counts.items())),
                              "types": data.types, "problems": data.problems,
                              "params": {k: p[k] for k in ("KA", "Kd", "Kp", "zoh_lead", "d1",
                                                           "d2", "Gp", "Gv", "rate", "mode")},
                              "parameter_changes": [list(c) for c in data.parameter_changes],
                              "health": data.health, "foreign_topics": data.foreign}
    # In lockstep a stamp is a tick index, so a gap is a lost message; in realtime stamps
    # are wall-clock times and a gap is a late tick (the next ones catch up).
    # (the human's first state, stamped before a realtime run's first tick, is left out)
    plant_first = data.stamps.get(PLANT, np.zeros(1, dtype=np.int64))
    first = int(plant_first.min()) if plant_first.size else 0
    report["gaps"] = {topic: _gaps(s if not s.size or s.min() >= first else s[s >= first],
                                   period)
                      for topic, s in data.stamps.items() if topic in (FORCE, PLANT, MOTOR, HUMAN)}
    if p["mode"] == "realtime":
        for gap in report["gaps"].values():
            gap["late_ticks"] = gap.pop("missing_ticks", 0)
    data.problems.extend(_completeness(data, p, period))
    force_stamps, force = data.in_time_order(FORCE)
    plant_stamps, y_e = data.in_time_order(PLANT, 0)
    continuous = rightmost_roots(p, p["d1"], p["d2"])
    sampled = sampled_stability(p, p["rate"], p["d1"], p["d2"])
    top = continuous.roots[0]
    report["predicted"] = {
        "continuous": {"growth_rate": continuous.spectral_abscissa,
                       "frequency_hz": abs(top.imag) / (2 * np.pi), "stable": continuous.stable},
        "sampled": {"growth_rate": sampled.growth_rate, "spectral_radius": sampled.spectral_radius,
                    "frequency_hz": sampled.dominant_frequency_hz, "stable": sampled.stable,
                    "rate": p["rate"]},
    }
    report["steady_force"] = None
    report["identified"] = {"frequency_hz": None, "growth_rate": None}
    trip = _safe_state(data)
    if trip is not None and plant_stamps.size:
        # what follows the trip is the hold, not the loop: the observation ends there
        trip["at_s"] = round((trip.pop("stamp_ns") - int(plant_stamps[0])) * 1e-9, 6)
        report["safe_state"] = trip
        end = int(plant_stamps[0]) + int(round(trip["at_s"] * 1e9))
        force, force_stamps = force[force_stamps < end], force_stamps[force_stamps < end]
        y_e, plant_stamps = y_e[plant_stamps < end], plant_stamps[plant_stamps < end]
    if force.size and y_e.size:
        t = _seconds_from(plant_stamps, int(plant_stamps[0]))
        weight = p["M"] * p["g"]
        report["steady_force"] = float(np.mean(force[last_second(force_stamps)]))
        report["effort"] = {"weight_N": weight, "human_force_N": report["steady_force"],
                            "expected_N": steady_force(p, float(y_e[-1])),
                            "fraction_of_weight": report["steady_force"] / weight}
        rise, settling = _rise_and_settling(t, y_e, p["lift_start"], p["lift_height"])
        report["lift"] = {"final_y_e": float(y_e[-1]), "target": p["lift_height"],
                          "rise_time_s": rise, "settling_time_s": settling}
        force_t = t if np.array_equal(force_stamps, plant_stamps) else _seconds_from(
            force_stamps, int(plant_stamps[0]))
        report["identified"] = _identify(force_t, force, p, sampled.dominant_frequency_hz,
                                         period * 1e-9)
        report["diverged"] = _diverged(t, y_e, p)
    if data.governor or p["governor"]:
        report["governor"] = governor_changes(data.governor, p, data.counts.get(HUMAN, 0) > 0)
    report["verdict"] = _verdict(report)
    faults = _fault_notes(report)
    if faults:
        report["verdict"]["faults"] = faults
        report["verdict"]["summary"] = "; ".join(faults + [report["verdict"]["summary"]])
    return report


def _safe_state(data: BagData) -> dict[str, Any] | None:
    """The first safe state of the run, from the nodes' health on /diagnostics: which node,
    why, and when (the stamp, ns, on the run's clock); None when none engaged."""
    trips = []
    for node, health in data.health.items():
        at = float(health.get("values", {}).get("tripped_at", 0.0) or 0.0)
        if at > 0.0:
            trips.append({"node": node, "stamp_ns": int(round(at * 1e9)),
                          "reason": health["first_error"]})
    return min(trips, key=lambda trip: trip["stamp_ns"]) if trips else None


def _verdict(report: dict[str, Any]) -> dict[str, Any]:
    sampled, continuous = report["predicted"]["sampled"], report["predicted"]["continuous"]
    identified = report["identified"]
    growth = identified["growth_rate"]
    out: dict[str, Any] = {"predicted_sampled": "stable" if sampled["stable"] else "unstable",
                           "predicted_continuous": "stable" if continuous["stable"]
                           else "unstable"}
    prediction = (f"sampled-data prediction {out['predicted_sampled']} "
                  f"({sampled['growth_rate']:+.4f} 1/s at {sampled['frequency_hz']:.3f} Hz)")
    if report.get("diverged"):
        out["observed"] = "unstable"
        notes = [f"observed unstable: {report['diverged']}; {prediction}"]
    elif growth is None:
        out["observed"] = None
        notes = [f"{identified.get('note', 'no oscillation identified in the data')}; "
                 f"{prediction}"]
    else:
        out["observed"] = "unstable" if growth > 0 else "stable"
        tolerance = max(0.10 * abs(sampled["growth_rate"]), 0.05)
        out["agrees_with_sampled_prediction"] = bool(
            abs(growth - sampled["growth_rate"]) <= tolerance)
        low, high = identified["growth_rate_range"]
        notes = [f"observed {out['observed']} ({growth:+.4f} 1/s, {low:+.4f} to {high:+.4f} "
                 f"over the window's halves, at {identified['frequency_hz']:.3f} Hz, in the "
                 f"{identified['window_s']:.1f} s from t = {identified['from_s']:g} s); "
                 f"{prediction}"]
    out["marginal"] = bool(abs(sampled["growth_rate"]) < 0.05)
    if not sampled["stable"]:
        notes.append("the graph's loop grows because of its sampling (`fad-analysis sampled "
                     "--min-rate` finds the rate it would need)"
                     if report["predicted"]["continuous"]["stable"]
                     else "the loop is unstable in continuous time too")
    if out["predicted_sampled"] != out["predicted_continuous"]:
        notes.append(f"the continuous loop of the paper is {out['predicted_continuous']} "
                     f"({continuous['growth_rate']:+.4f} 1/s): sampling at {sampled['rate']:g} "
                     "Hz changes the verdict")
    trip = report.get("safe_state")
    if trip:  # said first: what came after it is the hold, left out of the observation
        notes.insert(0, f"the run ended in {trip['node']}'s safe state at "
                        f"t = {trip['at_s']:g} s (its FAULT above); observed up to then only")
    out["summary"] = "; ".join(notes)
    return out


def _fault_notes(report: dict[str, Any]) -> list[str]:
    return [f"FAULT {node}: {h['first_error']}" for node, h in report["health"].items()
            if h["first_error"]]


def markdown_report(report: dict[str, Any]) -> str:
    """A short Markdown report of `analyse`'s result."""
    lines = [f"# Run report: {report['bag']}", "", "## Verdict", "", report["verdict"]["summary"],
             "", "## Messages", "", "| topic | messages | gaps | missing (lockstep) or late "
             "(realtime) ticks |", "|---|---|---|---|"]
    for topic, count in report["topics"].items():
        gap = report["gaps"].get(topic, {})
        lines.append(f"| {topic} | {count} | {gap.get('gaps', '')} | "
                     f"{gap.get('missing_ticks', gap.get('late_ticks', ''))} |")
    if report.get("foreign_topics"):
        lines += ["", "Not fad's topics (counted, not analysed): " + ", ".join(
            f"{topic} ({kind})" for topic, kind in report["foreign_topics"].items())]
    lines += ["", "## Parameters in force", "",
              ", ".join(f"{k} = {v}" for k, v in report["params"].items())]
    if report.get("effort"):
        e = report["effort"]
        lines += ["", "## Human effort", "",
                  f"{e['human_force_N']:.4f} N held against a {e['weight_N']:.1f} N load "
                  f"({100 * e['fraction_of_weight']:.2f} %); (W + Kp y_e)/KA = "
                  f"{e['expected_N']:.4f} N"]
        lift = report["lift"]
        lines += [f"Lift: final y_e {lift['final_y_e']:.4f} m (target {lift['target']} m), "
                  f"rise {lift['rise_time_s']} s, settling (2 %) {lift['settling_time_s']} s"]
    ident, pred = report["identified"], report["predicted"]
    lines += ["", "## Dominant mode", "", "| | growth (1/s) | frequency (Hz) |", "|---|---|---|",
              f"| identified from the data | {ident['growth_rate']} | {ident['frequency_hz']} |",
              f"| predicted, sampled at {pred['sampled']['rate']:g} Hz | "
              f"{pred['sampled']['growth_rate']} | {pred['sampled']['frequency_hz']} |",
              f"| predicted, continuous | {pred['continuous']['growth_rate']} | "
              f"{pred['continuous']['frequency_hz']} |"]
    if "governor" in report:
        lines += governor_lines(report["governor"])
    if report["health"]:
        lines += ["", "## Node health", "", "| node | worst | first error | last report |",
                  "|---|---|---|---|"]
        lines += [f"| {node} | {h['worst']} | {h['first_error'] or ''} | {h.get('last', '')} |"
                  for node, h in sorted(report["health"].items())]
    if report["problems"]:
        lines += ["", "## Problems", ""] + [f"- {p}" for p in report["problems"]]
    return "\n".join(lines) + "\n"
