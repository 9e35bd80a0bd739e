#!/usr/bin/env python3
"""Run the FAD node graph: human, plant and controller nodes, then print a short summary.

    python launch_fad.py --scenario paper --duration 10 --mode lockstep
    python launch_fad.py --scenario fig4_p3 --set KA=150 --series out.npz
    python launch_fad.py --mode realtime --duration 5 --compose

Every node is its own process (or, with --compose, all share one process and executor,
still talking only through topics). All get the same parameters. The graph runs in the ROS
domain of the environment (ROS_DOMAIN_ID); discovery stays on this host unless
ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise. Exit codes: 0 done, 1 a node failed (named),
2 bad input, 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

try:
    import yaml
    from diagnostic_msgs.msg import DiagnosticArray

    from fad_analysis.outputs import OutputError, check_file, check_folder, quiet_on_closed_pipe
    from fad_msgs_py.params import ParamError, resolve, validate
    from fad_msgs_py.scenarios import describe, scenario_names, scenario_path
    from fad_ros.lockstep import STARTUP_LIMIT, stalled_role
    from fad_core.tick import tick_count
    from fad_ros.health import changed_params_in, faults_in, health_values_in
    from fad_ros.node_main import DELIVERY_WAIT, STOP_LIMIT, die_with_parent
    from fad_ros.ros_params import changed_in_force, with_changes
    from fad_msgs_py.conversions import tick_of_stamp
    from fad_msgs_py.names import LOOP_NODES
    from fad_msgs_py.topics import (DIAGNOSTICS, DIAGNOSTICS_QOS, EVENTS_QOS, HUMAN_STATE,
                                    MOTOR_FORCE, NODE_NAMES, PARAMETER_EVENTS, PLANT_STATE,
                                    TOPICS)
except KeyboardInterrupt:  # Ctrl-C while starting up: one line, as at any other moment
    sys.stderr.write("launch_fad.py: interrupted\n")
    sys.exit(130)

NODE_MODULES = {"plant": "fad_plant_sim.node", "human": "fad_human_model.node",
                "controller": "fad_control.node"}  # the analysis node joins them with --bag
STOP_GRACE = 3.0  # seconds between SIGINT, SIGTERM and SIGKILL when stopping a node
KILL_WAIT = 30.0  # seconds a SIGKILLed node may take to be gone
# Seconds a lockstep node may take to exit once every tick is in. Fast DDS 2.14.5 (the
# only one these wheels offer) can livelock destroying a participant while others leave
# at the same moment: the node spins at 85 % CPU in rmw destroy_participant ->
# DomainParticipant::set_listener while its discovery threads wait on the same mutex
# (gdb, seen in 1 of about 200 runs here). It is stopped rather than waited for forever.
EXIT_GRACE = 5.0  # a normal exit takes 1-2 s here


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise ParamError(f"launch_fad.py: {message}")


def parse_args(argv):
    parser = _Parser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="paper",
                        help="one of: " + ", ".join(scenario_names()))
    parser.add_argument("--duration", type=float, help="seconds of simulated (lockstep) or "
                        "wall (realtime) time")
    parser.add_argument("--mode", choices=("lockstep", "realtime"))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--params", action="append", default=[], metavar="FILE")
    parser.add_argument("--bag", metavar="PATH", help="record the run as a rosbag2 MCAP bag "
                        "(a new folder) with the analysis node, which also reports margins")
    parser.add_argument("--compose", action="store_true",
                        help="all nodes in one process on one executor")
    parser.add_argument("--single-threaded-executor", action="store_true",
                        help="spin with SingleThreadedExecutor instead of the EventsExecutor")
    parser.add_argument("--series", metavar="FILE.npz", help="save every recorded sample")
    parser.add_argument("--logs", metavar="DIR", help="keep each node's log as DIR/ROLE.log "
                        "(by default they go to a temporary folder, removed at the end)")
    parser.add_argument("--external", action="append", default=[], choices=tuple(NODE_MODULES),
                        metavar="ROLE", help="do not start this node (human, plant or "
                        "controller): it runs on another host, started there with the "
                        "parameter file this run writes to the --logs folder")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--no-analysis", action="store_true",
                        help="skip the stability prediction printed before the run")
    parser.add_argument("--composed-child", action="store_true", help=argparse.SUPPRESS)
    return parser.parse_known_args(argv)


def resolve_params(args) -> dict:
    files = [scenario_path(args.scenario), *args.params]
    params = resolve(files, args.set)
    if params["observers"] != 0:
        raise ParamError("launch_fad.py: 'observers' is the runner's to set (1, or 2 with "
                         f"--bag), not a --set or --params value (got {params['observers']})")
    if args.duration is not None:
        params["duration"] = args.duration
    if args.mode is not None:
        params["mode"] = args.mode
    params["observers"] = 2 if args.bag else 1  # the runner's observer, the recorder
    if args.bag:
        params["bag_path"] = str(Path(args.bag).resolve())
    return {**params, **validate(params)}


def check_outputs(args) -> None:
    """Every output path before the run (ParamError): a run never ends in a failed save."""
    try:
        if args.bag is not None:
            check_folder(args.bag, "--bag")
            if Path(args.bag).exists():
                raise OutputError(f"--bag {args.bag} exists already; pick a new path")
        if args.series is not None:
            check_file(args.series, "--series")
        if args.logs is not None:
            check_folder(args.logs, "--logs")
    except OutputError as exc:
        raise ParamError(f"launch_fad.py: {exc}") from None


def make_folder(path: str) -> None:
    try:
        Path(path).mkdir(exist_ok=True)  # only the folder asked for: its parent exists
    except OSError as exc:
        raise ParamError(f"launch_fad.py: --logs {path}: {exc.strerror or exc}") from None


@contextlib.contextmanager
def log_folder(kept: str | None):
    """The folder of the nodes' logs and parameter file: `kept`, or a temporary one."""
    if kept:
        yield Path(kept)
        return
    with tempfile.TemporaryDirectory(prefix="fad_run_") as folder:
        yield Path(folder)


def write_ros_params(params: dict, folder: Path) -> Path:
    path = folder / "fad_params.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}))
    return path


def prediction(params: dict) -> dict:
    from fad_analysis.theory.margins import one_tick_late, safe_hold
    from fad_analysis.theory.sampled import sampled_stability
    from fad_analysis.theory.spectrum import rightmost_roots
    continuous = rightmost_roots(params, params["d1"], params["d2"])
    sampled = sampled_stability(params, params["rate"], params["d1"], params["d2"])
    late = one_tick_late(params)
    hold = safe_hold(params)
    return {"continuous_abscissa": continuous.spectral_abscissa,
            "continuous_stable": continuous.stable, "sampled_stable": sampled.stable,
            "sampled_growth_rate": sampled.growth_rate,
            "one_tick_late_stable": late.stable, "one_tick_late_growth_rate": late.growth_rate,
            "safe_hold_stable": hold.stable, "safe_hold_growth_rate": hold.growth_rate}


def describe_prediction(params: dict, pred: dict) -> str:
    rate = params["rate"]
    lines = [f"continuous loop: spectral abscissa {pred['continuous_abscissa']:+.3f} 1/s "
             f"({'stable' if pred['continuous_stable'] else 'UNSTABLE'})"]
    growth = pred["sampled_growth_rate"]
    if pred["sampled_stable"]:
        lines.append(f"sampled loop at {rate:g} Hz: stable (growth {growth:+.3f} 1/s)")
    else:
        doubling = 0.693 / growth if growth else None
        detail = "" if doubling is None else (
            f", growth {growth:+.3f} 1/s: x2 every "
            + (f"{doubling:.2f} s" if doubling >= 0.1 else f"{1e3 * doubling:.2f} ms"))
        lines.append(f"WARNING: sampled loop at {rate:g} Hz is UNSTABLE{detail}. "
                     "See `fad-analysis sampled` for the rate it needs.")
    late = pred["one_tick_late_growth_rate"]
    lines.append("with every answer a tick later, for good: "
                 + ("stable" if pred["one_tick_late_stable"] else "UNSTABLE")
                 + ("" if late is None else f" (growth {late:+.3f} 1/s)"))
    hold = pred["safe_hold_growth_rate"]
    lines.append(f"safe state's hold with this human: stable (growth {hold:+.3f} 1/s)"
                 if pred["safe_hold_stable"] else
                 f"WARNING: the safe state's hold is UNSTABLE with these reflex delays "
                 f"(growth {hold:+.3f} 1/s): a fault would not bring the carriage to rest")
    return "\n".join(lines)


def node_command(module: str, params_file: Path, args, use_sim_time: bool) -> list[str]:
    command = [sys.executable, "-m", module]
    if args.single_threaded_executor:
        command.append("--single-threaded-executor")
    command += ["--ros-args", "--params-file", str(params_file)]
    if use_sim_time:
        command += ["-p", "use_sim_time:=true"]
    return command


def loop_node_command(role: str, params: dict, params_file: Path, args) -> list[str]:
    """How to start the human, plant or controller. None follows /clock: each counts the
    plant's ticks by stamp, and a /clock subscription would cost each a message a tick."""
    return node_command(NODE_MODULES[role], params_file, args, False)


def start_nodes(params: dict, params_file: Path, args, logs: Path) -> dict[str, subprocess.Popen]:
    lockstep = params["mode"] == "lockstep"
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    # The nodes' matrices are 4 x 4: a BLAS thread pool only competes with the tick thread
    # (and the recorder's margins worker) for the two cores.
    for variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(variable, "1")
    if args.compose:
        plan = {"composed": [sys.executable, str(Path(__file__).resolve()), "--composed-child",
                             *(["--single-threaded-executor"] if args.single_threaded_executor else []),
                             "--ros-args", "--params-file", str(params_file)]}
    else:
        plan = {role: loop_node_command(role, params, params_file, args)
                for role in NODE_MODULES if role not in args.external}
    if args.bag:  # the recorder always runs in a process of its own
        plan["analysis"] = node_command("fad_analysis.ros.node", params_file, args, lockstep)
    children = {}
    for role, command in plan.items():
        log = open(logs / f"{role}.log", "wb")
        # Orphaned, the recorder closes its bag (SIGTERM); a loop node has nothing to save
        # and must not linger: one caught in the teardown livelock (EXIT_GRACE) ignores
        # SIGTERM, and one left spinning at 85 % CPU starved the runs after it.
        orphaned = signal.SIGTERM if role == "analysis" else signal.SIGKILL
        children[role] = subprocess.Popen(
            command, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True,
            preexec_fn=lambda sig=orphaned: die_with_parent(sig))
    return children


def last_error_line(logs: Path, role: str) -> str:
    lines = (logs / f"{role}.log").read_text(errors="replace").strip().splitlines()
    errors = [line for line in lines if "error" in line.lower()] or lines
    return errors[-1].strip() if errors else "(no output)"


def stop(children: dict[str, subprocess.Popen]) -> None:
    """The loop nodes first, then the recorder, which drains its readers before it closes
    the bag (within node_main.STOP_LIMIT): nothing it was sent is lost. All are continued
    first: a stalled reader would not acknowledge what the loop nodes wait to deliver."""
    for child in children.values():
        if child.poll() is None:
            child.send_signal(signal.SIGCONT)
    loop = {r: c for r, c in children.items() if r != "analysis"}
    signal_until_gone(loop, DELIVERY_WAIT + STOP_GRACE)
    signal_until_gone({r: c for r, c in children.items() if r == "analysis"},
                      STOP_LIMIT + DELIVERY_WAIT + STOP_GRACE)


def signal_until_gone(children: dict[str, subprocess.Popen], grace: float) -> None:
    """SIGINT, then `grace` seconds for the nodes to finish their work and go; then
    SIGTERM (which a node takes as "at once") and SIGKILL, STOP_GRACE seconds apart. A
    node SIGKILL had to end is waited for until it is gone (KILL_WAIT at most: a process
    tearing down its shared-memory segments can take seconds) and named on stderr."""
    for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, STOP_GRACE),
                      (signal.SIGKILL, KILL_WAIT)):
        alive = {r: c for r, c in children.items() if c.poll() is None}
        if not alive:
            return
        for child in alive.values():
            try:
                child.send_signal(sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline and any(c.poll() is None for c in alive.values()):
            time.sleep(0.02)
    for role, child in alive.items():
        state = "was killed" if child.poll() is not None else "is still not gone"
        print(f"warning: {NODE_NAMES.get(role, role)} (pid {child.pid}) ignored SIGINT and "
              f"SIGTERM and {state} after SIGKILL", file=sys.stderr)


class NodeUsage:
    """Each node's peak resident memory (VmHWM, MiB) and CPU time (s), read while it runs."""

    def __init__(self, children: dict[str, subprocess.Popen]):
        self.children = children
        self.mib: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self.next_at = 0.0
        self.clock_ticks = os.sysconf("SC_CLK_TCK")

    def sample(self) -> None:
        """At most twice a second: the runner's loop must keep up with 4 kHz of samples."""
        now = time.monotonic()
        if now < self.next_at:
            return
        self.next_at = now + 0.5
        for role, child in self.children.items():
            name = NODE_NAMES.get(role, role)
            try:
                status = Path(f"/proc/{child.pid}/status").read_text()
                stat = Path(f"/proc/{child.pid}/stat").read_text()
            except OSError:
                continue  # gone: its last reading stands
            for line in status.splitlines():
                if line.startswith("VmHWM:"):
                    self.mib[name] = round(int(line.split()[1]) / 1024, 1)
            fields = stat.rsplit(")", 1)[1].split()  # utime, stime are fields 14, 15
            self.cpu[name] = round((int(fields[11]) + int(fields[12])) / self.clock_ticks, 2)


def never_joined(external, node_names) -> str:
    """'fad_human (--external) never joined the graph; ' for each node to be started
    elsewhere that is not among the graph's `node_names`: a peer waiting for it times out
    and, not knowing why, would be the one blamed."""
    absent = [NODE_NAMES[role] for role in external if NODE_NAMES[role] not in node_names]
    return "".join(f"{name} (--external) never joined the graph; " for name in absent)


def supervise(params, children, observer, executor, logs, usage: NodeUsage,
              health: dict[str, dict[str, str]], in_force: dict | None = None,
              external=()) -> tuple[int, str, float]:
    """Spin the observer until the run ends; (exit code, message, wall seconds). `health`
    gets each node's newest health values, `in_force` the parameters as the loop's nodes
    accept changes to them.

    A failure (a node exits non-zero, or reports ERROR health: its safe state) ends the run
    once the `FaultLinger` is over, so that the recording shows the safe state take over.
    """
    lockstep = params["mode"] == "lockstep"
    in_force = dict(params) if in_force is None else in_force
    start = time.monotonic()
    failure, linger = "", None
    exited = ""  # the role whose exit is the failure
    completed_at = None  # lockstep: when the observer had every tick
    ticks = tick_count(params)
    faults: list[tuple[str, str]] = []

    def on_diagnostics(msg: DiagnosticArray) -> None:
        faults.extend(faults_in(msg))
        reported = health_values_in(msg)
        health.update(reported)
        for name, values in reported.items():  # a missed /parameter_events is caught here
            if f"/{name}" in LOOP_NODES:
                changed = with_changes(in_force, changed_params_in(values))
                if changed is not None:
                    in_force.update(changed)

    def on_parameter_event(event) -> None:
        changed = changed_in_force(event, in_force, LOOP_NODES)
        if changed is not None:
            in_force.update(changed)

    observer.create_subscription(DiagnosticArray, DIAGNOSTICS, on_diagnostics, DIAGNOSTICS_QOS)
    observer.create_subscription(TOPICS[PARAMETER_EVENTS], PARAMETER_EVENTS, on_parameter_event,
                                 EVENTS_QOS)
    recording = ""  # why the recorder failed: a recording fault, not the graph's
    watched = dict(children)

    def ended(code: int, message: str):
        if recording:
            code, message = 1, "; then ".join(m for m in (recording, message) if m)
        return code, message, now - start  # the run's wall time, before any stop

    while True:
        executor.spin_once(timeout_sec=0.05)
        usage.sample()
        now = time.monotonic()
        if failure:
            if linger.over(now):
                if lockstep and exited:
                    failure = blame_stall(params, observer, children, exited, logs) + failure
                return ended(1, failure)
            continue
        for role, child in list(watched.items()):
            code = child.poll()
            if code in (None, 0):
                continue
            if role != "analysis":
                name = NODE_NAMES.get(role, role)
                failure = (never_joined(external, observer.get_node_names())
                           + f"{name} exited with code {code}: {last_error_line(logs, role)}")
                exited = role
                continue
            # A recording fault, not the graph's: no node is blamed. A lockstep run (which
            # can be rerun) ends now; a realtime one, a device in use, runs on to its end.
            del watched[role]
            recording = (f"recording failed: fad_analysis exited with code {code}: "
                         f"{last_error_line(logs, role)}; the bag holds what it wrote before")
            if lockstep:
                return ended(1, "")
            print(f"warning: {recording}; the run goes on", file=sys.stderr)
        if not failure and faults:
            name, message = faults[0]
            failure = f"{name} reported a fault: {message}"
        if failure:
            linger = FaultLinger(params, observer, now)
            continue
        if lockstep and all(c.poll() == 0 for c in watched.values()):
            drain(observer, executor, ticks)
            return ended(0, "")
        if lockstep and completed_at is None and all(
                observer.count(t) >= ticks for t in observer.raw):
            completed_at = now
        if completed_at is not None and now - completed_at > EXIT_GRACE:
            stuck = [NODE_NAMES.get(r, r) for r, c in children.items() if c.poll() is None]
            stop(children)
            print(f"warning: {', '.join(stuck)} did not exit within {EXIT_GRACE:g} s of the "
                  "last tick and was stopped (a Fast DDS teardown livelock; the run's data "
                  "are complete)", file=sys.stderr)
            return ended(0, "")
        first = observer.arrivals[PLANT_STATE][:1]
        if not lockstep and first and time.time_ns() - first[0] >= params["duration"] * 1e9:
            return ended(0, "")
        if not lockstep and not first and now - start > STARTUP_LIMIT:
            return ended(1, "no plant sample arrived: the graph did not start")


def drain(observer, executor, ticks: int | None = None, quiet: float = 5.0) -> None:
    """Take what the observer's readers still hold: until each topic has its `ticks`
    samples (None: no limit), or nothing came for `quiet` seconds. The nodes have gone once
    every reader acknowledged their samples, but the observer may lag thousands behind."""
    last, seen = time.monotonic(), -1
    while ticks is None or any(observer.count(t) < ticks for t in observer.raw):
        executor.spin_once(timeout_sec=0.05)
        total = sum(observer.count(t) for t in observer.raw)
        if total != seen:
            last, seen = time.monotonic(), total
        elif time.monotonic() - last > quiet:
            return


def blame_stall(params, observer, children, exited: str, logs: Path) -> str:
    """'fad_human stalled at ...; ' when a lockstep node that is still running (stalled,
    stopped) held the run up and `exited` only timed out waiting for it; else ''.

    The plant's own timeout says what it waited for; without it, the observer's last
    samples do. (A node stopped inside a publish can hand its last sample to the observer
    and not to the plant: then only the plant knows.)"""
    blamed = None
    plant = children.get("plant")
    if plant is not None and plant.poll() not in (None, 0):  # it timed out itself
        waited = re.search(r"no (hand position|motor force) answering state (-?\d+)",
                           last_error_line(logs, "plant"))
        if waited:
            state = int(waited[2])
            blamed = ("human", f"hand position for tick {state + 1}") \
                if waited[1] == "hand position" else \
                ("controller", f"motor force for tick {state}")
    if blamed is None:
        stamps = {topic: observer.last_stamp(topic) for topic in (PLANT_STATE, HUMAN_STATE,
                                                                   MOTOR_FORCE)}
        ticks = {topic: None if stamp is None else tick_of_stamp(stamp, params["rate"])
                 for topic, stamp in stamps.items()}
        blamed = stalled_role(ticks, params["pipeline"])
    if blamed is None or blamed[0] == exited or blamed[0] not in children \
            or children[blamed[0]].poll() is not None:
        return ""
    role, missing = blamed
    return f"{NODE_NAMES[role]} stalled: it never sent its {missing}; "


class FaultLinger:
    """After a fault the graph runs on for the safe state's ramp and 0.3 s of its hold, so
    that the recording shows the safe state take over: seconds of wall time in realtime;
    in lockstep, of simulated time (a loaded machine steps far slower than the wall
    clock) as the observer's newest carriage stamp tells, or to the run's last tick, or
    until the graph made no step for that long (a node that exited stalls it)."""

    def __init__(self, params: dict, observer, now: float):
        self.seconds = params["safe_ramp"] + 0.3
        self.lockstep = params["mode"] == "lockstep"
        self.ticks = tick_count(params)
        self.observer = observer
        self.started_at = self.stepped_at = now
        self.count = observer.count(PLANT_STATE)
        self.sim_start = self.sim_now = self.newest_stamp()

    def newest_stamp(self) -> float:
        stamp = self.observer.last_stamp(PLANT_STATE)
        return 0.0 if stamp is None else stamp.sec + stamp.nanosec * 1e-9

    def over(self, now: float) -> bool:
        if not self.lockstep:
            return now - self.started_at >= self.seconds
        count = self.observer.count(PLANT_STATE)
        if count != self.count:
            self.count, self.stepped_at, self.sim_now = count, now, self.newest_stamp()
        return (count >= self.ticks or now - self.stepped_at >= self.seconds
                or self.sim_now - self.sim_start >= self.seconds)


def summarise(params, series, wall: float, active: float, in_force: dict | None = None
              ) -> dict:
    """The run's summary; its expectations follow `in_force`, the parameters at the end
    (`params`, those it started with, plus the changes the nodes accepted)."""
    from fad_core.trajectory import steady_force
    from fad_msgs_py.topics import FORCE_SENSOR
    import numpy as np
    start, params = params, params if in_force is None else in_force
    counts = series.counts()
    doc = {"scenario_params": {k: start[k] for k in ("KA", "d1", "d2", "rate", "mode")},
           "messages": counts, "wall_seconds": round(wall, 3)}
    changed = {k: v for k, v in params.items() if start.get(k) != v}
    if changed:
        doc["parameter_changes"] = changed  # accepted by the nodes while the run went on
    if params["mode"] == "lockstep":
        ticks = tick_count(params)
        short = {topic: ticks - n for topic, n in counts.items() if n < ticks}
        if short:
            doc["observer_missed"] = short  # of a run that ended early, or samples lost
    y = series.values[PLANT_STATE][:, 0] if counts[PLANT_STATE] else np.array([])
    force = series.values[FORCE_SENSOR]
    if y.size:
        stamps = series.stamps[FORCE_SENSOR] * 1e-9
        tail = stamps >= stamps[-1] - min(1.0, 0.2 * (stamps[-1] - stamps[0] + 1e-9))
        simulated = (series.stamps[PLANT_STATE][-1] - series.stamps[PLANT_STATE][0]) * 1e-9
        doc.update({
            "final_y_e": float(y[-1]), "target_y_e": params["lift_height"],
            "steady_force": float(np.mean(force[tail])),
            "expected_steady_force": steady_force(params, float(y[-1])),
            "force_peak_to_peak_last_second": float(np.ptp(force[tail])),
            "max_abs_y_e": float(np.max(np.abs(y))),
        })
        if params["mode"] == "lockstep" and active > 0:
            doc["real_time_factor"] = round(simulated / active, 3)
    return doc


def print_summary(doc: dict) -> None:
    counts = ", ".join(f"{t}: {n}" for t, n in doc["messages"].items())
    print(f"messages: {counts}")
    if doc.get("observer_missed") and "error" not in doc:
        missed = ", ".join(f"{t}: {n}" for t, n in doc["observer_missed"].items())
        print(f"warning: the runner's observer missed samples of a complete run ({missed})",
              file=sys.stderr)
    if doc.get("parameter_changes"):
        print("in force at the end (accepted while running): " + ", ".join(
            f"{k} = {v}" for k, v in doc["parameter_changes"].items()))
    if "final_y_e" in doc:
        print(f"carriage: final y_e = {doc['final_y_e']:.4f} m (target {doc['target_y_e']} m), "
              f"max |y_e| = {doc['max_abs_y_e']:.4f} m")
        print(f"human force: {doc['steady_force']:.4f} N over the last second (expected "
              f"(W + Kp y_e)/KA = {doc['expected_steady_force']:.4f} N), peak-to-peak "
              f"{doc['force_peak_to_peak_last_second']:.4f} N")
    if "real_time_factor" in doc:
        print(f"real-time factor {doc['real_time_factor']} (simulated time / wall time from the "
              f"first to the last tick; {doc['wall_seconds']} s wall in all)")
    pacing = doc.get("health", {}).get(NODE_NAMES["plant"], {})
    if "waited_ticks" in pacing:
        print(f"realtime pacing (the plant's last report): {pacing['waited_ticks']} ticks "
              f"waited for their answers, {pacing['late_commands']} motor commands and "
              f"{pacing['late_hand_positions']} hand positions came too late and were held, "
              f"{pacing['skipped_ticks']} ticks skipped to catch up with the wall clock")
    if doc.get("peak_rss_mib"):
        print("peak memory (MiB): " + ", ".join(f"{name} {mib:g}" for name, mib
                                                in doc["peak_rss_mib"].items()))


def run_composed(ros_args: list[str], single_threaded: bool) -> int:
    from fad_control.node import ControllerNode
    from fad_human_model.node import HumanNode
    from fad_ros.node_main import run_nodes
    from fad_plant_sim.node import PlantNode
    argv = [sys.argv[0], *(["--single-threaded-executor"] if single_threaded else []), *ros_args]
    return run_nodes([PlantNode, HumanNode, ControllerNode], argv)


def save_series(series, path: str) -> None:
    """Every recorded sample, with its stamp and arrival time, as one .npz (OSError)."""
    import numpy as np
    arrays = {}
    for topic, stamps in series.stamps.items():
        key = topic.strip("/").replace("/", "_")
        arrays[f"{key}_stamp_ns"] = stamps
        arrays[f"{key}_arrival_ns"] = series.arrivals[topic]  # at the runner, wall clock
        arrays[key] = series.values[topic]
    with open(path, "wb") as stream:  # np.savez would add ".npz" to a name without it
        np.savez(stream, **arrays)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        args, rest = parse_args(argv)
        if args.composed_child:
            return run_composed(rest, args.single_threaded_executor)
        if rest:
            raise ParamError(f"launch_fad.py: unrecognized arguments: {' '.join(rest)}")
        check_outputs(args)
        if args.external and (args.compose or not args.logs):
            raise ParamError("launch_fad.py: --external needs --logs DIR (where the other "
                             "host reads the parameter file) and no --compose")
        if args.logs:
            make_folder(args.logs)
        params = resolve_params(args)
    except ParamError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    # progress lines; a reader that closes the pipe (`| head`) stops them, not the run
    say = (lambda text: None) if args.json else (
        lambda text: quiet_on_closed_pipe(lambda: print(text)))
    say(f"scenario {args.scenario}: {describe(args.scenario)}")
    say(f"mode {params['mode']}, {params['duration']:g} s at {params['rate']:g} Hz, "
        f"K_A = {params['KA']:g}, d1 = {params['d1']:g} s, d2 = {params['d2']:g} s")
    pred = None
    if not args.no_analysis:
        pred = prediction(params)
        say(describe_prediction(params, pred))

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions
    from fad_analysis.ros.observer import RECORDED, Observer
    from fad_msgs_py.topics import TICK_TOPICS
    from fad_ros.node_main import make_executor

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with log_folder(args.logs) as folder:
        params_file = write_ros_params(params, folder)
        # Not rclpy's handlers, which shut the context down at once: interrupted, the
        # observer still drains what it holds. SIGTERM stops the run as Ctrl-C does.
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
        signal.signal(signal.SIGTERM, signal.default_int_handler)
        # in lockstep it reads /clock too: the plant waits for every observer to hear it
        observer = Observer(topics=TICK_TOPICS if params["mode"] == "lockstep" else RECORDED)
        executor = make_executor("single" if args.single_threaded_executor else "events")
        executor.add_node(observer)
        children = start_nodes(params, params_file, args, folder)
        for role in args.external:
            command = loop_node_command(role, params, params_file, args)
            say(f"waiting for {NODE_NAMES[role]}, to be started elsewhere with: "
                f"{' '.join(command)}")
        code, message = 0, ""
        usage = NodeUsage(children)
        health: dict[str, dict[str, str]] = {}
        in_force = dict(params)
        started = time.monotonic()
        try:
            code, message, wall = supervise(params, children, observer, executor, folder,
                                            usage, health, in_force, args.external)
        except (KeyboardInterrupt, ExternalShutdownException):
            code, message = 130, "interrupted: nodes stopped"
            wall = time.monotonic() - started
        finally:
            stop(children)
        # what the nodes sent as they stopped, and what a starved observer still holds
        # (an interrupted run too: its summary counts accepted parameter changes)
        drain(observer, executor, quiet=0.5)
        series = observer.series()
        active = observer.active_seconds()
        observer.destroy_node()
        rclpy.try_shutdown()

    doc = summarise(params, series, wall, active, in_force)
    doc["peak_rss_mib"] = usage.mib
    doc["cpu_seconds"] = usage.cpu  # start-up and run, up to the last reading
    doc["health"] = health
    if pred:
        doc["prediction"] = pred
    if args.series:
        try:
            save_series(series, args.series)
            doc["series"] = args.series
        except OSError as exc:  # checked before the run, yet the disk can still fill up
            failed = f"--series {args.series} not saved: {exc.strerror or exc}"
            message = f"{message}; {failed}" if message else failed
            code = code or 1
    if message:
        doc["error"] = message
        print(f"error: {message}", file=sys.stderr)
    # a reader that closed the pipe (`| head`) gets no traceback; the exit code is the run's
    quiet_on_closed_pipe(lambda: print(json.dumps(doc)) if args.json else print_summary(doc))
    return code


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # before any node started, or after all stopped
        print("launch_fad.py: interrupted", file=sys.stderr)
        sys.exit(130)
