"""The base of the human, plant and controller nodes: what every node of the graph shares."""

from __future__ import annotations

import functools
import json
import re
import sys
import threading
import time
from typing import Any

from rclpy.node import Node

from fad_msgs_py.names import CHANGED_PARAM, UNKNOWN_NAME
from fad_ros.check_cadence import CheckCadence, backup_period
from fad_ros.health import ERROR, OK, WARN, Health
from fad_ros.inputs import InputCheck, StaleInputs
from fad_ros.node_main import NODE_FAILURES, NodeFailure
from fad_ros.lockstep import Watchdog, finish, publisher_names, steady_clock
from fad_core.tick import period_ns, tick_count
from fad_ros.governor_feed import HOLD_LIMIT, GovernorFeed
from fad_ros.realtime import raise_priority
from fad_ros.ros_params import declare_all, watch
from fad_msgs_py.topics import NODE_NAMES

__all__ = ["GraphNode", "safe_state_logged"]

GIL_SWITCH_INTERVAL = 1e-4  # s
WATCH_PERIOD = 0.01  # s between `on_watch` calls
# Asked to stop, a node answers what its readers still hold, until no input came for this
# long (s); run_nodes then lets its own readers acknowledge what it published.
STOP_QUIET = 0.2
# How a node's log says that its safe state engaged: "[ERROR] [<stamp>] [<node>]: SAFE STATE:
# <reason>; holding the load at y_e = ...". The runner reads it there in realtime: its
# /diagnostics reader shares a port with its 4 kHz of samples, and lagged 6-10 s behind
# the trip on this 2-core machine (2026-12-22).
SAFE_STATE_LINE = re.compile(r"^\[ERROR\] \[(\d+\.\d+)\] \[([^\]]+)\]: SAFE STATE: (.*?); "
                             r"holding the load at y_e = ", re.MULTILINE)


def safe_state_logged(text: str) -> tuple[float, str, str] | None:
    """(log stamp in s, node name, reason) of the SAFE STATE line in a node's log text."""
    found = SAFE_STATE_LINE.search(text)
    return (float(found[1]), found[2], found[3]) if found else None


class GraphNode(Node):
    """Declares the parameter table, reads mode and run length, keeps the lockstep watchdog,
    checks every input (`self.inputs`), reports its health on /diagnostics, and applies
    runtime parameter changes through `retune`, never in the middle of a realtime tick
    (subclasses step their model under `self.stepping`).

    Subclasses implement `retune` and `on_watch` (called every WATCH_PERIOD of wall time); the
    plant and the controller set `self.fail_safe` and enter it with `enter_safe_state`.
    """

    #: the input topics that answer the states this node publishes (see StaleInputs)
    ANSWERS: tuple[str, ...] = ()
    #: what ended the node (`_end_with`); a class attribute: rclpy's Node.__init__ makes
    #: entities before ours are set
    failure: Exception | None = None
    #: realtime: the stale and watch checks, run after input callbacks (CheckCadence)
    checks: CheckCadence | None = None

    def __init__(self, role: str):
        super().__init__(NODE_NAMES[role])
        self.finished, self.exit_code = False, 0
        self.params: dict[str, Any] = declare_all(self)
        self.start_params = dict(self.params)  # health reports what changed since
        self.lockstep = self.params["mode"] == "lockstep"
        self.ticks = tick_count(self.params)
        self.watchdog = Watchdog(self, self.params["lockstep_timeout"])
        self.governor_feed = None  # the K_A governor's decisions, where it is on
        if self.params["governor"] and self.params["track_every"] > 0:
            self.governor_feed = GovernorFeed(self, self.params)
            if self.lockstep:  # a decision awaited is not a stalled peer
                self.watchdog.hold = lambda: self.governor_feed.hold(self.current_tick() + 1)
                self.watchdog.hold_limit = HOLD_LIMIT
        self.stepping = threading.Lock()
        self.loop = None  # realtime mode's FixedRateLoop, where the node has one
        self.inputs = InputCheck(self.params)
        self.stale = StaleInputs(self.params["stale_timeout"], self.ANSWERS)  # realtime
        self.fail_safe = None  # the plant's and the controller's FailSafe
        self.tripped_at = 0.0  # when it engaged (s), on the run's one clock (stamp_ns)
        self.fault = ""  # why the node failed, once it has
        self._warned: set[str] = set()
        self.health = Health(self, self.health_report, self.stamp_ns)
        watch(self, lambda: self.params, self._apply)
        self.scheduling = "not raised"  # realtime: this node's threads', see `arrived`
        self.stopping = None  # (inputs read, since when) once asked to stop
        if self.lockstep:
            self.create_timer(WATCH_PERIOD, self._watch, clock=steady_clock())
        else:
            # a thread waiting for the GIL gets it within this (Python's default is 5 ms,
            # a tick in realtime is 1 ms)
            sys.setswitchinterval(GIL_SWITCH_INTERVAL)
            # Checked on the executor thread, where arrivals are noted: a message that came
            # in while this process was starved is handled before the next check, so our
            # own starvation never reads as a peer's silence.
            period = min(0.005, max(0.001, self.params["stale_timeout"] / 10))
            self.checks = CheckCadence(
                self, ((period, self._check_stale), (WATCH_PERIOD, self._watch)),
                backup_period(period, self.params["stale_timeout"]), steady_clock())
        # also warms up rcutils logging: a node's first log line costs tens of ms, which
        # must not fall on the first fault report
        self.get_logger().info(
            f"{self.params['mode']} at {self.params['rate']:g} Hz; inputs beyond "
            f"|y| {self.params['max_position']:g} m, |v| {self.params['max_velocity']:g} m/s, "
            f"|F| {self.params['max_force']:g} N are refused"
            + ("" if self.lockstep else f"; stale after {self.params['stale_timeout']:g} s"))

    def _apply(self, params: dict[str, Any]) -> None:
        with self.stepping:
            self.params = params
            self.inputs.retune(params)
            self.stale.timeout = params["stale_timeout"]
            if self.checks is not None:
                self.checks.retune(backup_period(self.checks.fast, params["stale_timeout"]))
            if self.fail_safe is not None:
                self.fail_safe.retune(params)
            self.retune(params)

    def _watch(self) -> None:
        if self.stopping is not None:
            self._drain()
            return
        if self.loop is not None and self.loop.failure is not None:
            self.fail(str(self.loop.failure))
        self._name_sources()
        if not self.watchdog.started and not self.stale.last:
            # the start-up limit, also for a node whose readers never match (started alone)
            self.watchdog.check("its peers to match its topics")
        self.on_watch()

    def _name_sources(self) -> None:
        """Realtime: who publishes each input, asked again while the graph had no name for
        it at its first sample (the name comes after the endpoints: a stopped human was
        reported as publisher _NODE_NAME_UNKNOWN_, 1 run in 13)."""
        for topic, source in tuple(self.stale.sources.items()):
            if UNKNOWN_NAME in source:
                self.stale.sources[topic] = publisher_names(self, (topic,))

    def _check_stale(self) -> None:
        if self.stopping is not None:
            return  # the peers are stopping too: their silence is no fault
        now = time.monotonic()
        # from the first spin on: the time from construction to it (the node's start-up,
        # a gc.freeze) is not a starvation; nor, before any input came, is a check of our
        # own (the controller subscribing): there is no silence yet to excuse
        gap = self.checks.idle_since_asked()
        if gap > self.stale.timeout / 2 and self.stale.last:
            longest = self.stale.longest_starvation
            self.stale.starved_for(gap, now)
            if gap > longest:  # logged when a new longest, counted on its health always
                self.get_logger().warning(
                    f"this node was starved for {1e3 * gap:.0f} ms (its executor ran nothing "
                    "for that long): its inputs' silence over it is not blamed on its peers")
            self.health.changed()
        stale = self.stale.stale(now)
        if stale:
            self.on_stale(stale, now)

    def stamp_ns(self) -> int:
        """Now on the run's one clock (ns): the sim time of our tick in lockstep (no node
        follows /clock), the wall clock in realtime."""
        if self.lockstep:
            return self.current_tick() * period_ns(self.params["rate"])
        return time.time_ns()

    def current_tick(self) -> int:
        """Lockstep: the tick this node is at."""
        raise NotImplementedError

    def on_stale(self, stale: list[tuple[str, float]], now: float) -> None:
        """Realtime: inputs older than `stale_timeout` (the plant and controller go safe)."""

    def retune(self, params: dict[str, Any]) -> None:
        """Hand accepted parameters to the model."""
        raise NotImplementedError

    def on_watch(self) -> None:
        """Start-up and lockstep watchdog checks."""
        raise NotImplementedError

    def heard(self, publisher, topic: str, readers: int) -> bool:
        """Do `readers` readers hear `publisher` on `topic`, the recorders among them? They
        are counted (another reader, a probe or `ros2 topic echo`, counts too, which is why
        the recorders are also looked for by name: a probe that matched first must not
        start a run whose first samples the recorder then misses)."""
        if publisher.get_subscription_count() < readers:
            return False
        recorders = self.params["recorders"]
        return not recorders or recorders <= sum(
            info.node_name == NODE_NAMES["analysis"]
            for info in self.get_subscriptions_info_by_topic(topic))

    def arrived(self, topic: str) -> None:
        """Realtime: an input came in now (the first time, note who publishes it, and raise
        the priority of this node's threads: DDS has started)."""
        if topic not in self.stale.last:
            self.stale.sources[topic] = publisher_names(self, (topic,))
            if self.scheduling == "not raised":
                self.scheduling = raise_priority(self.params["realtime_priority"],
                                                 whole_process=True)
        self.stale.arrived(topic, time.monotonic())

    def screened(self, stamp: int | None, value, held):
        """The value to use of an input `self.inputs` read, or None to drop it. A refused
        one is counted and reported. In realtime it is dropped: never integrated, never
        answered, not an arrival (a stream of refused samples is a silent input). In
        lockstep, where every tick must be answered for the loop to go on, the tick it is
        stamped with is answered with `held`, the last good value."""
        if value is not None:
            return value
        self.rejected()
        return held if self.lockstep and stamp is not None else None

    def rejected(self) -> None:
        """An input was refused by `self.inputs`: warn once per reason, report it."""
        kind = self.inputs.last_kind  # once per kind and topic, not once per value
        if kind not in self._warned:
            self._warned.add(kind)
            self.get_logger().warning(f"{self.inputs.last_reason}; not integrated (every "
                                      "rejection is counted on /diagnostics)")
        self.health.changed()

    def enter_safe_state(self, reason: str, last_command: float, now: float,
                         position: float) -> None:
        """Trip the fail-safe: hold the carriage at `position` (m), from `last_command` (N)."""
        if self.fail_safe.trip(reason, last_command, now, position):
            self.tripped_at = self.stamp_ns() * 1e-9  # `now` is monotonic in realtime
            self.get_logger().error(
                f"SAFE STATE: {reason}; holding the load at y_e = {position:.4f} m (gravity "
                f"compensation, damping and stiffness, ramped over "
                f"{self.params['safe_ramp']:g} s; latched until restart)")
            self.health.publish()

    def request_stop(self) -> None:
        """SIGINT / SIGTERM (run_nodes): no more ticks of our own, no more watchdog or
        stale checks; the inputs already sent are answered (`_drain`), then we finish."""
        if self.loop is not None:
            self.loop.stop()
        self.stopping = (self.inputs.read, time.monotonic())

    def _drain(self) -> None:
        read, since = self.stopping
        now = time.monotonic()
        if self.inputs.read != read:
            self.stopping = (self.inputs.read, now)
            return
        if now - since < STOP_QUIET or self.finished:
            return
        self.health.publish()  # the final counts, delivered before the node goes
        finish(self)

    def create_subscription(self, msg_type, topic, callback, *args, **kwargs):
        return super().create_subscription(msg_type, topic,
                                           self._guarded(self._then_checks(callback)), *args,
                                           **kwargs)

    def _then_checks(self, callback):
        """`callback`, then the checks that are due (realtime; after the callback's answer
        has gone out, so that no check delays it)."""
        @functools.wraps(callback)
        def then_checks(*args):
            result = callback(*args)
            if self.checks is not None:
                self.checks.after_input()
            return result
        return then_checks

    def create_timer(self, period, callback, *args, **kwargs):
        return super().create_timer(period, self._guarded(callback), *args, **kwargs)

    def _guarded(self, callback):
        """`callback`, but a failure it raises ends the node here (`_end_with`), and once
        the node has failed no callback runs. Raised through rclpy's executor, a failure
        was logged FATAL with a Python traceback before the node's one-line error."""
        @functools.wraps(callback)  # rclpy reads the callback's signature
        def guarded(*args):
            if self.failure is not None:
                return None
            try:
                return callback(*args)
            except NODE_FAILURES as failure:
                self._end_with(failure)
                return None
        return guarded

    def _end_with(self, failure: Exception) -> None:
        """The node cannot go on: its one `error:` line on stderr at once (the runner reads
        it in the node's log), exit code 1, and run_nodes stops spinning and tears down."""
        self.failure = failure
        print(f"error: {failure}", file=sys.stderr, flush=True)
        self.exit_code = 1
        finish(self)

    def fail(self, reason: str) -> None:
        """Report the failure on /diagnostics, then end the node with exit code 1."""
        self.fault = reason
        self.health.publish()  # delivered before the node goes (run_nodes)
        raise NodeFailure(f"{self.get_name()}: {reason}")

    def health_report(self):
        rejected = self.inputs.rejected
        values = {f"rejected {topic}": str(n) for topic, n in rejected.items()}
        values.update({CHANGED_PARAM + name: json.dumps(value)
                       for name, value in self.params.items()
                       if self.start_params.get(name) != value})
        level, message = OK, "running"
        if rejected:
            level = WARN
            message = f"{sum(rejected.values())} input(s) rejected, last: " \
                      f"{self.inputs.last_reason}"
        if self.fail_safe is not None:
            values["safe_state"] = str(self.fail_safe.tripped).lower()
            if self.fail_safe.tripped:
                level, message = ERROR, f"safe state: {self.fail_safe.reason}"
                values["held_position"] = f"{self.fail_safe.held_position:.6g}"
                values["tripped_at"] = f"{self.tripped_at:.6f}"
        if self.fault:
            level, message = ERROR, self.fault
        if not self.lockstep:
            values["scheduling"] = self.scheduling
            if self.stale.starved:
                values["starved"] = str(self.stale.starved)
                values["longest_starvation_ms"] = f"{1e3 * self.stale.longest_starvation:.0f}"
                if level == OK:
                    level = WARN
                    message = (f"starved {self.stale.starved} time(s), longest "
                               f"{1e3 * self.stale.longest_starvation:.0f} ms: the machine "
                               "or this process stalled (its peers are not blamed for it)")
        return level, message, values
