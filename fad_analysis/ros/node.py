"""`fad-analysis-node`: records every run as an MCAP bag and reports stability margins live.

Recording: raw subscriptions (serialized bytes straight from the wire) on every /fad topic,
/clock, /diagnostics and /parameter_events, handed to a writer thread. Margins: at start,
after every parameter event and whenever the human reports another operator in force (a
schedule moves it without a parameter event), a worker thread recomputes them with the
fad_analysis core for the parameters and delays in force; once a second the node publishes
them on /diagnostics with the dominant mode identified from the last `identify_window`
seconds of force data. Tracking (track_every > 0, a perturbed run): every track_every
seconds of run time the operator is identified over the newest window of the record
(fad_analysis.operator.tracking) and published on /fad/analysis/operator_estimate and
/diagnostics, stamped with the window's end; with `governor` on, each window gives instead
a K_A governor decision (fad_analysis.ros.governing), which the controller follows.
All these computations run in a worker process: the recording callbacks never wait for them.
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from collections import deque

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from fad_analysis.operator.tracking import TrackingFeed, status_of
from fad_analysis.ros.governing import GovernorLink
from fad_analysis.ros.live import (background_pool, live_margins, live_mode, live_track,
                                   warm_modules)
from fad_analysis.theory.gain_bands import describe_bands
from fad_core.trajectory import input_quiet_over
from fad_msgs_py.codec import Malformed, decode_clock, decode_force, leading_time
from fad_analysis.bag.recorder import BagRecorder, qos_profile
from fad_ros.lockstep import finish as finish_node, steady_clock
from fad_ros.node_main import STOP_LIMIT, TRACK_DRAIN, run_nodes
from fad_msgs_py.names import (LOOP_NODES, MARGINS_STATUS, NOT_RECORDED, OPERATOR_JSON,
                               OPERATOR_STATUS, RECORDED_TICKS, RECORDING_SUFFIX)
from fad_msgs_py.params import ParamError
from fad_ros.ros_params import changed_in_force, declare_all, operator_in_force
from fad_msgs_py.topics import (CLOCK, DIAGNOSTICS, DIAGNOSTICS_QOS, FORCE_SENSOR, NODE_NAMES,
                                GOVERNOR, OPERATOR_ESTIMATE, PARAMETER_EVENTS, PLANT_STATE,
                                RECORDER_LEASE, RECORDING_QOS, TICK_TOPICS, TOPICS, qos_of,
                                ros_type_name)
from fad_core.tick import period_ns, tick_count

LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN,
          "ERROR": DiagnosticStatus.ERROR}
# Lockstep topics whose messages begin with a sim-time stamp (the tick's, or /clock's own).
STAMPED_IN_SIM_TIME = frozenset(TICK_TOPICS) | {DIAGNOSTICS, OPERATOR_ESTIMATE, GOVERNOR}
OWN_TOPICS = (OPERATOR_ESTIMATE, GOVERNOR)  # recorded as we publish them, not read back
# Agreement between the identified and the predicted growth rate (1/s): 10 % or 0.05.
AGREEMENT = (0.10, 0.05)
# Asked to stop, the recorder first takes what its readers still hold: until nothing came
# for DRAIN_QUIET seconds, for node_main.STOP_LIMIT seconds at most.
DRAIN_QUIET = 1.0
# Lockstep: how often (s) the recorder says how far it has got, when that changed.
PROGRESS_PERIOD = 0.1
# Lockstep: the recorder gives up on a silent graph this long (s) after the nodes'
# lockstep_timeout: a stalled node's peers time out first and the runner names it (with
# no margin, a 1 s timeout had the recorder exit first, and the run ended as a recording
# failure, in 1 of 2 CI runs on 2026-12-21).
SILENCE_MARGIN = 10.0
# After a stop the recorder says its name on this many of its next seconds (announce_again).
ANNOUNCEMENTS = 3


def stamp_of(blob: bytes) -> int | None:
    """The stamp (ns) of a serialized force sample; None for one that is not one."""
    try:
        return decode_force(blob)[0]
    except Malformed as exc:
        return exc.stamp


class AnalysisNode(Node):
    def __init__(self):
        super().__init__(NODE_NAMES["analysis"])
        self.finished, self.exit_code = False, 0
        self.params = declare_all(self)
        self.in_force = dict(self.params)  # as the graph's nodes report it
        self.lockstep = self.params["mode"] == "lockstep"
        self.ticks = tick_count(self.params)
        self.recorder = None
        self.recording_said = False  # the recording's early stop is in the log
        self.sim_now = 0  # lockstep: the newest /clock (ns)
        if self.params["bag_path"]:
            topics = {t: (ros_type_name(TOPICS[t]),
                          qos_profile(qos_of(t, self.params["mode"]).depth))
                      for t in TOPICS}
            try:
                self.recorder = BagRecorder(self.params["bag_path"], topics,
                                            {"fad_params": json.dumps(self.params)})
            except (FileExistsError, OSError) as exc:
                raise ParamError(f"parameter 'bag_path': {exc}") from None
        window = int(self.params["identify_window"] * 1e9 / period_ns(self.params["rate"]))
        self.recent_force: deque[bytes] = deque(maxlen=window)
        self.first_force_ns: int | None = None  # the run's first force sample's stamp
        self.counts = {t: 0 for t in TOPICS}
        self.publisher = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.tracking = self.operator_publisher = self.governing = None
        self.pending_updates: list = []
        if self.params["track_every"] > 0:
            self.tracking = TrackingFeed(self.params, FORCE_SENSOR, PLANT_STATE)
            self.operator_publisher = self.create_publisher(
                DiagnosticArray, OPERATOR_ESTIMATE, qos_of(OPERATOR_ESTIMATE))
            if self.params["governor"]:
                self.governing = GovernorLink(self, self.params)
        self.margins: dict | None = None
        self.mode = None
        self._pending_mode = None
        self.pool = background_pool(warm_modules(self.params))
        # The worker's start-up (imports, first margins) is a CPU burst of about a second:
        # it is over before we subscribe, so it never falls on the first ticks of the run.
        self.margins = self.pool.submit(live_margins, dict(self.in_force)).result()
        for topic, msg_type in TOPICS.items():
            if topic in OWN_TOPICS:
                continue  # our own: recorded as we publish them (_on_update, governing)
            reading = RECORDING_QOS if topic in TICK_TOPICS else qos_of(topic)
            self.create_subscription(msg_type, topic, self._on_message(topic), reading,
                                     raw=True)
        self.last_second = time.monotonic()
        self.announcements_due = 0
        # When data last came, for the drain and the lockstep silence check: /diagnostics
        # is not data, and our own 1 Hz report there had kept the drain going to STOP_LIMIT
        # (10 s) at every stop, and a silent lockstep graph recorded forever
        self.last_data = self.last_second
        self.create_timer(1.0, self.on_second, clock=steady_clock())
        self.reported_ticks = -1
        if self.lockstep and self.recorder is not None:
            self.create_timer(PROGRESS_PERIOD, self.report_progress, clock=steady_clock())

    # --- recording -----------------------------------------------------------------------
    def log_time(self, topic: str, blob: bytes) -> int:
        """When the bag says a message was recorded (ns). Realtime: the wall clock at
        receipt. Lockstep: sim time, so that a player replays the run in simulated time;
        for a stamped message its own stamp (the tick's sim time), since the newest /clock
        at receipt (what rosbag2 records with --use-sim-time) runs ahead of a reader that
        lags: one such bag gave 5420 messages the same millisecond of log time; for the
        rest (/parameter_events, whose stamps are wall time) the newest /clock."""
        if not self.lockstep:
            return time.time_ns()
        if topic in STAMPED_IN_SIM_TIME:
            stamp = leading_time(blob)
            if stamp is not None:
                return stamp
        return self.sim_now

    def _on_message(self, topic: str):
        data = topic != DIAGNOSTICS

        def record(blob: bytes) -> None:  # one argument: safe on the EventsExecutor
            if data:
                self.last_data = time.monotonic()
            if self.lockstep and topic == CLOCK:
                with contextlib.suppress(Malformed):  # recorded all the same
                    self.sim_now = decode_clock(blob)
            if self.recorder is not None:
                self.recorder.put(topic, self.log_time(topic, blob), blob)
            self.counts[topic] += 1
            if self.tracking is not None and topic in (FORCE_SENSOR, PLANT_STATE):
                self.feed_tracking(topic, blob)
            if topic == FORCE_SENSOR:
                self.recent_force.append(blob)
                if self.first_force_ns is None:
                    self.first_force_ns = stamp_of(blob)
            elif topic == PARAMETER_EVENTS:
                self.on_parameter_event(deserialize_message(blob, TOPICS[topic]))
            elif topic == DIAGNOSTICS:
                self.on_health(blob)
            if self.lockstep and all(self.counts[t] >= self.ticks for t in TICK_TOPICS):
                self.finish()
        return record

    def report_progress(self) -> None:
        """Lockstep: the ticks every tick topic has recorded, on /diagnostics when that
        changed: the plant runs no further than `RECORDER_SLACK` ticks ahead of it, so a
        recorder that stops taking data holds the run instead of losing samples."""
        ticks = min(self.counts[t] for t in TICK_TOPICS)
        if ticks == self.reported_ticks:
            return
        self.reported_ticks = ticks
        self.publish_status(self.recording_status())

    def recording_status(self) -> DiagnosticStatus:
        """The recording's status: in lockstep the ticks it has taken from the graph
        (read, whether written or not: the graph waits for a reader, not for a disk); at
        ERROR once it stopped, with why and how many messages it dropped since."""
        values = {}
        if self.lockstep:
            values[RECORDED_TICKS] = str(min(self.counts[t] for t in TICK_TOPICS))
        level, message = DiagnosticStatus.OK, f"{values.get(RECORDED_TICKS)} ticks recorded"
        if self.recorder.stopped:
            level, message = DiagnosticStatus.ERROR, f"recording stopped: {self.recorder.stopped}"
            values[NOT_RECORDED] = str(sum(self.recorder.dropped.values()))
        return DiagnosticStatus(level=level, name=self.get_name() + RECORDING_SUFFIX,
                                message=message, hardware_id="fad",
                                values=[KeyValue(key=k, value=v) for k, v in values.items()])

    def request_stop(self) -> None:
        """SIGINT / SIGTERM (run_nodes): drain the readers, then finish."""
        started = time.monotonic()

        def check() -> None:
            now = time.monotonic()
            if now - self.last_data > DRAIN_QUIET or now - started > STOP_LIMIT:
                timer.cancel()
                self.finish()
        timer = self.create_timer(0.1, check, clock=steady_clock())

    def finish(self) -> None:
        self.wait_for_updates(TRACK_DRAIN if self.lockstep else 0.0)
        self.close_outputs()
        finish_node(self)

    def close_outputs(self) -> None:
        """SIGINT / SIGTERM / end of run: the bag is closed properly, before DDS teardown.
        A recording that stopped early ends the node with exit 1, saying why."""
        if self.recorder is not None and not self.recorder.closed:
            self.recorder.close()
            if self.recorder.stopped:
                self.exit_code = 1
                self.check_recording()

    def check_recording(self) -> None:
        """Once the recording has stopped (its disk full): say so at once, in the log and
        on /diagnostics (ERROR, the recording's status: no loop fault), and again each
        second. The node goes on: its margins, tracking and governor need no disk."""
        if self.recorder is None or not self.recorder.stopped:
            return
        if not self.recording_said:
            self.recording_said = True
            print(f"error: recording stopped: {self.recorder.stopped}", file=sys.stderr,
                  flush=True)
        self.publish_status(self.recording_status())

    def destroy_node(self) -> None:
        self.close_outputs()
        # waits for the worker (a margins computation: about a second at most): a pool left
        # running fails in its atexit hook on the pipe it has closed ("Exception ignored")
        self.pool.shutdown(wait=True, cancel_futures=True)
        super().destroy_node()

    # --- tracking the operator (track_every) -----------------------------------------------
    def feed_tracking(self, topic: str, blob: bytes) -> None:
        stamp = leading_time(blob)
        if stamp is None:
            return  # a foreign writer's bytes: recorded, and a gap in the window
        tick = self.tracking.add(topic, stamp, blob)
        if tick is not None and self.governing is not None:
            self.governing.due(tick, self.tracking.window(), self.tracking.origin)
        elif tick is not None:
            window = self.tracking.window()
            future = self.pool.submit(live_track, dict(self.in_force), window[FORCE_SENSOR],
                                      window[PLANT_STATE], tick, self.tracking.origin)
            self.pending_updates.append(future)
            future.add_done_callback(self._on_update)

    def _on_update(self, future) -> None:
        doc = self.worker_result(future, "operator update")
        if doc is None:
            return
        level, message, values = status_of(doc)
        values[OPERATOR_JSON] = json.dumps(doc)
        status = DiagnosticStatus(level=LEVELS[level], name=OPERATOR_STATUS, message=message,
                                  hardware_id="fad",
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        # stamped with the window's end: in lockstep the same in every run (sim time)
        array = self.stamped(status, self.tracking.stamp_of(doc["tick"]))
        self.publish_own(OPERATOR_ESTIMATE, self.operator_publisher, array)

    def publish_own(self, topic: str, publisher, array: DiagnosticArray) -> None:
        """One of OWN_TOPICS' arrays, on it and on /diagnostics, and into the bag."""
        self.publisher.publish(array)
        publisher.publish(array)
        if self.recorder is not None:  # ours, written directly: the bag may close before
            blob = serialize_message(array)  # our own reader would have it (end of a run)
            self.recorder.put(topic, self.log_time(topic, blob), blob)

    def wait_for_updates(self, limit: float) -> None:
        """The updates still being computed, for `limit` s at most; the log says how many
        of them the bag will lack."""
        from concurrent.futures import wait
        end = time.monotonic() + limit
        while True:  # a governor decision done submits the next one queued
            pending = [f for f in self.pending_updates if not f.done()]
            if not pending:
                break
            _, late = wait(pending, timeout=max(0.0, end - time.monotonic()))
            if late and time.monotonic() >= end:
                queued = len(self.governing.queue) if self.governing else 0
                self.get_logger().error(f"{len(late) + queued} operator updates not "
                                        f"computed within {limit:g} s of the run's end: "
                                        "not recorded")
                break
        self.pending_updates.clear()

    # --- margins -------------------------------------------------------------------------
    def on_parameter_event(self, event) -> None:
        self.follow(changed_in_force(event, self.in_force, LOOP_NODES))

    def on_health(self, blob: bytes) -> None:
        """The operator the human has in force, which a schedule moves without a
        parameter event: the margins follow it as they follow a retune."""
        try:
            array = deserialize_message(blob, TOPICS[DIAGNOSTICS])
        except Exception:  # noqa: BLE001 - a foreign writer's bytes: recorded, not read
            return
        self.follow(operator_in_force(array, self.in_force))

    def follow(self, in_force: dict | None) -> None:
        """Recompute the margins for the parameters now `in_force` (None: unchanged)."""
        if in_force is not None:
            self.in_force = in_force
            self.recompute()

    def recompute(self) -> None:
        future = self.pool.submit(live_margins, dict(self.in_force))
        future.add_done_callback(self._on_margins)

    def _on_margins(self, future) -> None:
        margins = self.worker_result(future, "margin computation")
        if margins is not None:
            self.margins = margins
            self.publish_diagnostics()

    def worker_result(self, future, what: str):
        """What the worker computed; None if cancelled or failed (said in the log)."""
        if future.cancelled():
            return None
        if future.exception() is not None:
            self.get_logger().error(f"{what} failed: {future.exception()}")
            return None
        return future.result()

    def on_second(self) -> None:
        """Identify the dominant mode of the recent force data, then report.

        In lockstep, a graph that has gone silent before every tick arrived means lost
        messages: the bag is closed and the node fails loudly instead of waiting forever.
        """
        now = time.monotonic()
        held_up = now - self.last_second  # this 1 s timer: longer, we were stopped or
        if held_up > 2.0:                 # starved, and the graph's silence is not a fault
            self.last_data = now
        if held_up >= RECORDER_LEASE:  # perhaps let go: say our name on the next seconds
            self.announcements_due = ANNOUNCEMENTS
        if self.announcements_due:
            self.announcements_due -= 1
            self.announce_again()
        self.last_second = now
        self.check_recording()
        if self.governing is not None and self.governing.working():
            self.last_data = now  # the lockstep graph waits for our decision, not silent
        silent = now - self.last_data
        if self.lockstep and self.counts[TICK_TOPICS[0]] and silent > self.params[
                "lockstep_timeout"] + SILENCE_MARGIN:
            lost = {t: self.ticks - self.counts[t] for t in TICK_TOPICS
                    if self.counts[t] < self.ticks}
            self.finish()
            self.exit_code = 1
            self.get_logger().error(f"error: the graph went silent with messages missing: {lost}")
            return
        if not self.window_is_quiet():
            self.mode = None  # of a window the input drives now: not the loop's any more
        elif self._pending_mode is None:
            h = period_ns(self.params["rate"]) * 1e-9
            self._pending_mode = self.pool.submit(live_mode, list(self.recent_force), h)
            self._pending_mode.add_done_callback(self._on_mode)
        self.publish_diagnostics()

    def announce_again(self) -> None:
        """Have rmw_fastrtps send our node's name to the graph again. A participant that
        let us go while we were stopped (the realtime recorder's short lease) finds us
        again, but not our name: rmw sends it only when our entities change (a
        recorder continued after 3 s read as _NODE_NAME_UNKNOWN_ in every other graph).
        Said on each of the next ANNOUNCEMENTS seconds: the others may find us later."""
        self.destroy_publisher(self.create_publisher(DiagnosticArray, DIAGNOSTICS,
                                                     DIAGNOSTICS_QOS))

    def window_is_quiet(self) -> bool:
        """A whole `identify_window` of force data, all of it where the input is quiet
        (`input_quiet_over`): an input-driven response is not free growth."""
        recent = self.recent_force
        if len(recent) < recent.maxlen or self.first_force_ns is None:
            return False
        oldest, newest = stamp_of(recent[0]), stamp_of(recent[-1])
        if oldest is None or newest is None:
            return False
        return input_quiet_over(self.in_force, (oldest - self.first_force_ns) * 1e-9,
                                (newest - self.first_force_ns) * 1e-9)

    def _on_mode(self, future) -> None:
        self._pending_mode = None
        if not future.cancelled() and future.exception() is None:
            self.mode = future.result()

    def publish_diagnostics(self) -> None:
        m, mode = self.margins, self.mode
        if m is None:
            return
        level = m["verdict"]
        message = (f"sampled loop at {m['rate']:g} Hz {'stable' if m['sampled_stable'] else 'UNSTABLE'}"
                   f" ({m['sampled_growth_rate']:+.3f} 1/s); continuous "
                   f"{'stable' if m['continuous_stable'] else 'UNSTABLE'}")
        values = {k: m[k] for k in ("d1", "d2", "KA", "d_c_equal", "ray_margin",
                                    "spectral_abscissa", "sampled_spectral_radius",
                                    "sampled_growth_rate", "one_tick_late_growth_rate",
                                    "safe_hold_growth_rate", "verdict")}
        values["pipeline"] = self.params["pipeline"]
        values["stable_KA_bands"] = json.dumps(m["stable_KA_bands"])
        if not m["sampled_stable"]:
            message += "; stable K_A: " + describe_bands(m["stable_KA_bands"])
        if not m["safe_hold_stable"]:
            message += "; the safe state's hold is UNSTABLE with these delays"
            level = "ERROR" if level == "ERROR" else "WARN"
        if mode is not None:
            values.update(identified_frequency_hz=mode.frequency_hz,
                          identified_growth_rate=mode.growth_rate)
            predicted = m["sampled_growth_rate"]
            tolerance = max(AGREEMENT[0] * abs(predicted), AGREEMENT[1])
            if abs(mode.growth_rate - predicted) > tolerance:
                message += f"; data disagree: identified {mode.growth_rate:+.3f} 1/s"
                level = "ERROR" if level == "ERROR" else "WARN"
            if mode.growth_rate > AGREEMENT[1]:
                message += f"; oscillation at {mode.frequency_hz:.2f} Hz grows"
                level = "ERROR" if level == "ERROR" else "WARN"
        self.publish_status(DiagnosticStatus(
            level=LEVELS[level], name=MARGINS_STATUS, message=message, hardware_id="fad",
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()]))

    def publish_status(self, status: DiagnosticStatus) -> None:
        self.publisher.publish(self.stamped(status))

    def stamped(self, status: DiagnosticStatus, stamp_ns: int | None = None) -> DiagnosticArray:
        """In an array stamped `stamp_ns` (default: now, by the node's clock)."""
        array = DiagnosticArray(status=[status])
        if stamp_ns is None:
            array.header.stamp = self.get_clock().now().to_msg()
        else:
            array.header.stamp.sec, array.header.stamp.nanosec = divmod(stamp_ns, 10**9)
        return array


def main(args=None) -> None:
    sys.exit(run_nodes([AnalysisNode], args))


if __name__ == "__main__":
    main()
