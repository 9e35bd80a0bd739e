"""The nodes as processes: their commands, their start, their stop ladder, their usage."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from fad_msgs_py.topics import NODE_NAMES, RECORDER_LEASE
from fad_runner.capacity import process_cpu_seconds, process_status
from fad_ros.node_main import DELIVERY_WAIT, PEER_LOST, STOP_LIMIT, die_with_parent

NODE_MODULES = {"plant": "fad_plant_sim.node", "human": "fad_human_model.node",
                "controller": "fad_control.node"}  # the analysis node joins them with --bag
STOP_GRACE = 3.0  # seconds between SIGINT, SIGTERM and SIGKILL when stopping a node
KILL_WAIT = 30.0  # seconds a SIGKILLed node may take to be gone
RECORDER_ANNOUNCEMENT = 0.5  # seconds between the recorder participant's announcements
# A participant learns of one made after it at once (the newcomer announces itself), but
# the newcomer learns of it, and matches its endpoints, only at its next announcement:
# every 3 s by Fast DDS's default, after 5 at 0.1 s. So the loop's nodes waited about 3 s
# for the runner's observer, whose participant is made first, and a `ros2` tool joining
# a running graph up to 3 s. The run's participants announce every 0.2 s for their first
# 10 s, then every second (docs/faults.md, "A newcomer froze the loop").
INITIAL_ANNOUNCEMENTS, INITIAL_ANNOUNCEMENT_PERIOD, ANNOUNCEMENT = 50, 0.2, 1.0
# Seconds between a reliable writer's heartbeats in realtime (Fast DDS's default: 3 s). A
# reader that missed a sample delivers nothing after it until the writer's heartbeat has it
# sent again: after the whole graph stalled, a link stayed silent past the stale_timeout
# (BENCHMARKS.md, "Writer heartbeat").
WRITER_HEARTBEAT = 0.05
PROFILES_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"  # Fast DDS 2.x reads its XML profiles here
RANGE_VARIABLE = "ROS_AUTOMATIC_DISCOVERY_RANGE"
# The runner's processes talk UDP only, never shared memory, in these discovery ranges.
# Fast DDS opens a newcomer's shared-memory port (`ros2 param set`, `ros2 topic echo`)
# under its participant's one send lock, and when the newcomer's listener is not yet seen
# waiting it sleeps a third of the port's health check, 333 ms, lock held: every publish
# of the node waits, rclpy holds the GIL through publish, and the node froze for 334 ms
# and tripped the loop (docs/faults.md, "A newcomer froze the loop").
UDP_RANGES = ("LOCALHOST", "SUBNET", "SYSTEM_DEFAULT")
MAX_LOCAL_PARTICIPANTS = 32  # rmw_fastrtps's LOCALHOST maxInitialPeersRange
# Realtime: the UDP receive buffer (bytes) asked for the readers off the loop, the
# recorder's and the runner's observer's, which run at ordinary priority. The default
# (net.core.rmem_default, 212 992 B here) held about 0.04 s of the loop's 4 000 datagrams
# a second: every recorder stop of 0.3-3 s lost samples, and the writers' repairs of what
# the socket dropped then put the loop in its safe state in 2 of 6 (BENCHMARKS.md,
# "A stopped recorder"). The kernel caps the request at net.core.rmem_max and doubles it:
# 8 MiB here held about 1.5 s (docs/recording.md).
READER_RECEIVE_BUFFER = 16 * 2**20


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


def _duration(seconds: float) -> str:
    return f"<sec>{int(seconds)}</sec><nanosec>{round(seconds % 1 * 1e9)}</nanosec>"


def _udp_only(localhost: bool, receive_buffer: int = 0) -> tuple[str, str, str]:
    """A UDP-only participant's transport descriptor, builtin and rtps settings; on
    this host only (`localhost`, as rmw_fastrtps's LOCALHOST range does it: unicast
    discovery of the ports of MAX_LOCAL_PARTICIPANTS participants on 127.0.0.1); its
    sockets' `receive_buffer` in bytes (0: the system's default)."""
    loopback = "<locator><udpv4><address>127.0.0.1</address></udpv4></locator>"
    descriptor = (
        '  <transport_descriptors><transport_descriptor>\n'
        '    <transport_id>fad_udp</transport_id><type>UDPv4</type>\n'
        + (f'    <receiveBufferSize>{receive_buffer}</receiveBufferSize>\n'
           if receive_buffer else "")
        + (f'    <maxInitialPeersRange>{MAX_LOCAL_PARTICIPANTS}</maxInitialPeersRange>\n'
           '    <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>\n'
           if localhost else "") +
        '  </transport_descriptor></transport_descriptors>\n')
    builtin = (f'<initialPeersList>{loopback}</initialPeersList>'
               f'<metatrafficUnicastLocatorList>{loopback}</metatrafficUnicastLocatorList>'
               if localhost else "")
    return descriptor, builtin, ('<userTransports><transport_id>fad_udp</transport_id>'
                                 '</userTransports><useBuiltinTransports>false</useBuiltinTransports>')


def write_profile(folder: Path, role: str, lockstep: bool, discovery: str) -> Path:
    """The Fast DDS profile of a run's processes: their announcements (INITIAL_ANNOUNCEMENTS),
    UDP only (see UDP_RANGES) for a `discovery` range in UDP_RANGES; in realtime also every
    writer's heartbeat every WRITER_HEARTBEAT, for the readers off the loop (the
    recorder's and the observer's process) a deep receive buffer (READER_RECEIVE_BUFFER),
    and for the recorder's its participant's short lease. Not those in lockstep, where
    nothing times out on a link's repair and the run holds for a stopped recorder
    (RECORDER_SLACK), whose writers must keep it to repair what it missed."""
    recorder = role == "analysis" and not lockstep
    off_loop = role in ("analysis", "observer") and not lockstep
    descriptor, builtin, transports = (
        _udp_only(discovery == "LOCALHOST", READER_RECEIVE_BUFFER if off_loop else 0)
        if discovery in UDP_RANGES else ("", "", ""))
    name = ("lockstep" if lockstep else "recorder" if recorder else
            "observer" if off_loop else "loop")
    announcements = (f'<initialAnnouncements><count>{INITIAL_ANNOUNCEMENTS}</count><period>'
                     f'{_duration(INITIAL_ANNOUNCEMENT_PERIOD)}</period></initialAnnouncements>')
    lease = (f'<leaseDuration>{_duration(RECORDER_LEASE)}</leaseDuration>'
             f'<leaseAnnouncement>{_duration(RECORDER_ANNOUNCEMENT)}</leaseAnnouncement>'
             if recorder else f'<leaseAnnouncement>{_duration(ANNOUNCEMENT)}</leaseAnnouncement>')
    builtin = f'<discovery_config>{announcements}{lease}</discovery_config>' + builtin
    participant = (
        f'  <participant profile_name="fad_{name}" is_default_profile="true">\n'
        f'    <rtps><builtin>{builtin}</builtin>{transports}</rtps>\n'
        '  </participant>\n')
    writer = "" if lockstep else (
        '  <publisher profile_name="fad_writer" is_default_profile="true">\n'
        f'    <times><heartbeatPeriod>{_duration(WRITER_HEARTBEAT)}</heartbeatPeriod></times>\n'
        '  </publisher>\n')
    path = folder / f"fad_{name}_profile.xml"
    path.write_text(
        '<?xml version="1.0" encoding="UTF-8" ?>\n'
        '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
        + descriptor + participant + writer + '</profiles>\n')
    return path


def fast_dds_env(env: dict[str, str], role: str, lockstep: bool,
                 folder: Path) -> dict[str, str]:
    """A process's environment: the run's Fast DDS profile (`write_profile`; the
    recorder's own), unless profiles of the user's own are given. rmw_fastrtps adds
    shared memory to a LOCALHOST participant whatever its profile says, so that range
    becomes the profile's own (and the range SYSTEM_DEFAULT, which leaves the transports
    to the profile). Under rmw_fastrtps's LOCALHOST set-up a newcomer also took 2.3-2.6 s
    to match a writer present before it, under this profile 0.01 s (docs/faults.md)."""
    if PROFILES_VARIABLE in env:
        return env
    discovery = env.get(RANGE_VARIABLE, "LOCALHOST")
    if env.get("ROS_STATIC_PEERS"):  # rmw_fastrtps's to apply, with its own transports
        discovery = "static peers"
    profile = write_profile(folder, role, lockstep, discovery)
    moved = {RANGE_VARIABLE: "SYSTEM_DEFAULT"} if discovery == "LOCALHOST" else {}
    return {**env, PROFILES_VARIABLE: str(profile), **moved}


@contextlib.contextmanager
def own_participant(params: dict, folder: Path):
    """The runner's own participant (its observer) under the run's profile, as its nodes:
    the environment changed while rclpy starts in the block, then restored, so that
    the nodes started after it get their own."""
    saved = dict(os.environ)
    os.environ.update(fast_dds_env(saved, "observer", params["mode"] == "lockstep", folder))
    try:
        yield
    finally:
        os.environ.clear()
        os.environ.update(saved)


def external_profile(role: str, params: dict, folder: Path) -> str:
    """The environment a node started elsewhere (`--external`) needs to join the run as
    the runner's own nodes do ('NAME=VALUE ... ', or ''): the run's profile, unless the
    user has one of their own."""
    given = dict(os.environ)
    given.setdefault(RANGE_VARIABLE, "LOCALHOST")
    needed = fast_dds_env(given, role, params["mode"] == "lockstep", folder)
    return "".join(f"{name}={value} " for name, value in needed.items()
                   if given.get(name) != value)


def start_nodes(params: dict, params_file: Path, args, logs: Path) -> dict[str, subprocess.Popen]:
    lockstep = params["mode"] == "lockstep"
    env = dict(os.environ)
    env.setdefault(RANGE_VARIABLE, "LOCALHOST")
    # The nodes' matrices are 4 x 4: a BLAS thread pool only competes with the tick thread
    # (and the recorder's margins worker) for the two cores.
    for variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(variable, "1")
    if args.compose:
        plan = {"composed": [sys.executable, "-m", "fad_runner", "--composed-child",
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
            command, stdout=log, stderr=subprocess.STDOUT,
            env=fast_dds_env(env, role, lockstep, logs),
            start_new_session=True,
            preexec_fn=lambda sig=orphaned: die_with_parent(sig))
    return children


def how_it_ended(code: int, logs: Path, role: str) -> str:
    """'exited with code 3: <its last error line>', or 'was killed by SIGKILL': a process
    a signal ended wrote nothing about it, and its last line would be whatever it said
    before (a killed recorder's read as a resource_tracker warning)."""
    if code < 0:
        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with code {code}: {last_error_line(logs, role)}"


def last_error_line(logs: Path, role: str) -> str:
    lines = (logs / f"{role}.log").read_text(errors="replace").strip().splitlines()
    errors = [line for line in lines if "error" in line.lower()] or lines
    return errors[-1].strip() if errors else "(no output)"


def stop(children: dict[str, subprocess.Popen]) -> None:
    """The loop nodes first, then the recorder, which drains its readers before it closes
    the bag (within node_main.STOP_LIMIT): nothing it was sent is lost. All are continued
    first: a stalled reader would not acknowledge what the loop nodes wait to deliver.
    When a node was killed, the others are told so (PEER_LOST): its readers never
    acknowledge, and waiting for them held the end of the run for DELIVERY_WAIT."""
    for child in children.values():
        if child.poll() is None:
            child.send_signal(signal.SIGCONT)
    killed = any(child.poll() is not None and child.returncode < 0
                 for child in children.values())
    first = PEER_LOST if killed else signal.SIGINT
    loop = {r: c for r, c in children.items() if r != "analysis"}
    signal_until_gone(loop, DELIVERY_WAIT + STOP_GRACE, first)
    signal_until_gone({r: c for r, c in children.items() if r == "analysis"},
                      STOP_LIMIT + DELIVERY_WAIT + STOP_GRACE, first)


def signal_until_gone(children: dict[str, subprocess.Popen], grace: float,
                      first: int = signal.SIGINT) -> None:
    """`first` (SIGINT, or PEER_LOST), then `grace` seconds for the nodes to finish their
    work and go; then SIGTERM (which a node takes as "at once") and SIGKILL, STOP_GRACE
    seconds apart. A node SIGKILL had to end is waited for until it is gone (KILL_WAIT at
    most: a process tearing down its shared-memory segments can take seconds) and named on
    stderr."""
    for sig, wait in ((first, grace), (signal.SIGTERM, STOP_GRACE),
                      (signal.SIGKILL, KILL_WAIT)):
        alive = {r: c for r, c in children.items() if c.poll() is None}
        if not alive:
            return
        # continued at every step: a node SIGSTOPped while it stops sits out SIGINT and
        # SIGTERM, and SIGKILL then costs a recorder its bag
        for child in alive.values():
            try:
                child.send_signal(signal.SIGCONT)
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
        self.first_second = None  # realtime: a capacity.FirstSecond, polled with `sample`

    def own_cpu(self) -> float:
        """This process's CPU time (s): the runner's observer and its supervision."""
        times = os.times()
        return round(times.user + times.system, 2)

    def pids(self) -> dict[str, int]:
        """Each child's pid by the name its figures go under (the composed child: "composed")."""
        return {NODE_NAMES.get(role, role): child.pid for role, child in self.children.items()}

    def sample(self, ticks: int = 0, force: bool = False) -> None:
        """At most twice a second (`force`: now): the runner's loop must keep up with 4 kHz
        of samples. `ticks`: the plant's states seen so far."""
        now = time.monotonic()
        if self.first_second is not None:
            self.first_second.poll(ticks, now)
        if now < self.next_at and not force:
            return
        self.next_at = now + 0.5
        for name, pid in self.pids().items():
            try:
                status = process_status(pid)
                cpu = process_cpu_seconds(pid)
            except OSError:
                continue  # gone: its last reading stands
            if "VmHWM" in status:
                self.mib[name] = round(status["VmHWM"] / 1024, 1)
            self.cpu[name] = round(cpu, 2)
