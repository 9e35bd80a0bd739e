"""The whole run: parameters, prediction, nodes, supervision, stop, summary."""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from typing import Any, Callable

from rclpy.executors import ExternalShutdownException
from rclpy.task import Future

from fad_analysis.outputs import quiet_on_closed_pipe
from fad_msgs_py.params import ParamError
from fad_msgs_py.scenarios import describe
from fad_msgs_py.topics import NODE_NAMES, PLANT_STATE
from fad_ros.node_main import make_executor, spin_for, spin_until_done
from fad_runner.capacity import FirstSecond
from fad_runner.command_line import (check_outputs, make_folder, parse_args, resolve_params,
                                     summary_from_bag)
from fad_runner.prediction import describe_prediction, prediction
from fad_runner.processes import (NodeUsage, external_profile, log_folder, loop_node_command,
                                  own_participant, start_nodes, stop, write_ros_params)
from fad_runner.summary import print_summary, save_series, series_of_bag, summarise
from fad_runner.supervisor import drain, intruder_named_since, supervise


def finish_uninterrupted() -> None:
    """From here on a further Ctrl-C or SIGTERM changes nothing: the nodes' stop ladder is
    bounded, and cut short it would leave them running, or raise inside rclpy's C++ code
    (a TypeError out of deserialising the observer's samples) instead of the summary.
    Ignored by the kernel, not by a Python handler: one landing as the interpreter exits
    would otherwise end it by the signal (exit -2) after its summary."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)


class InterruptsBetweenSpins:
    """The observer's executor, taking Ctrl-C and SIGTERM between its spins: raised by the
    default handler inside a subscription callback, a KeyboardInterrupt is logged by the
    EventsExecutor as a FATAL callback exception, with its stack, before it ends the run
    (CI, 2026-12-17). A signal now sets a flag, and the next spin's return raises (in
    `run`, the next step ends the spin)."""

    def __init__(self, executor):
        self.executor = executor
        self.pending = False
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum, frame) -> None:
        self.pending = True

    def _raise_pending(self) -> None:
        if self.pending:
            self.pending = False
            raise KeyboardInterrupt

    def spin_until_future_complete(self, future, timeout_sec: float | None = None) -> None:
        """The executor's, then a signal that came meanwhile is raised (so that
        `node_main.spin_for` and `supervisor.drain` take this as an executor)."""
        self.executor.spin_until_future_complete(future, timeout_sec=timeout_sec)
        self._raise_pending()

    def spin_for(self, seconds: float) -> None:
        spin_for(self, seconds)

    def run(self, node, step: Callable[[], Any], period: float) -> Any:
        """Spin, calling `step()` from a timer of `node` every `period` s, until it returns
        something other than None: that, or what it raised, once the spin has returned (a
        signal: KeyboardInterrupt). One spin for the run, not one a step: rclpy's
        EventsExecutor leaks at each spin call (`node_main.spin_until_done`), and a loop
        of 0.05 s spins grew the runner by 1.9 MiB an hour."""
        over, outcome = Future(), []

        def on_timer() -> None:
            if over.done():
                return
            try:
                self._raise_pending()
                value = step()
            except BaseException as exc:  # noqa: BLE001 - raised below, after the spin
                outcome.append(exc)
            else:
                if value is None:
                    return
                outcome.append(value)
            over.set_result(True)

        spin_until_done(self.executor, node, over, on_timer, period)
        if not outcome:  # the context shut down under the spin
            raise ExternalShutdownException()
        if isinstance(outcome[0], BaseException):
            raise outcome[0]
        return outcome[0]


def run_composed(ros_args: list[str], single_threaded: bool) -> int:
    from fad_control.node import ControllerNode
    from fad_human_model.node import HumanNode
    from fad_ros.node_main import run_nodes
    from fad_plant_sim.node import PlantNode
    argv = [sys.argv[0], *(["--single-threaded-executor"] if single_threaded else []), *ros_args]
    return run_nodes([PlantNode, HumanNode, ControllerNode], argv)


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

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with log_folder(args.logs) as folder:
        params_file = write_ros_params(params, folder)
        # Not rclpy's handlers, which shut the context down at once: interrupted, the
        # observer still drains what it holds. SIGTERM stops the run as Ctrl-C does.
        with own_participant(params, folder):
            rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
            executor = make_executor("single" if args.single_threaded_executor else "events")
            supervised = InterruptsBetweenSpins(executor)
            # not /clock, which the summary does not need: every reader costs its writer
            from_bag = summary_from_bag(args, params)
            observer = Observer(topics=() if from_bag else RECORDED,
                                counted=(PLANT_STATE,) if from_bag else ())
            executor.add_node(observer)
        children = start_nodes(params, params_file, args, folder)
        for role in args.external:
            command = loop_node_command(role, params, params_file, args)
            say(f"waiting for {NODE_NAMES[role]}, to be started elsewhere with: "
                f"{external_profile(role, params, folder)}{' '.join(command)}")
        code, message = 0, ""
        usage = NodeUsage(children)
        if params["mode"] == "realtime":
            usage.first_second = FirstSecond(
                {**usage.pids(), "fad_observer": os.getpid()}, params["rate"],
                lambda short, line: print(f"warning: {line}", file=sys.stderr) if short
                else say(f"capacity: {line}"))
        health: dict[str, dict[str, str]] = {}
        in_force = dict(params)
        started = time.monotonic()
        try:
            code, message, wall = supervise(params, children, observer, supervised, folder,
                                            usage, health, in_force, args.external)
        except (KeyboardInterrupt, ExternalShutdownException):
            code, message = 130, "interrupted: nodes stopped"
            wall = time.monotonic() - started
        finally:
            finish_uninterrupted()
            usage.sample(force=True)  # the nodes' CPU up to the run's end, before they stop
            observer_cpu = usage.own_cpu()  # and ours, before the summary's decoding
            stop(children)
        # what the nodes sent as they stopped, and what a starved observer still holds
        # (an interrupted run too: its summary counts accepted parameter changes)
        drain(observer, executor, quiet=0.5)
        message = intruder_named_since(message, health)
        series = observer.series()
        active = observer.active_seconds()
        observer.destroy_node()
        rclpy.try_shutdown()

    lockstep = params["mode"] == "lockstep"
    recorder = children.get("analysis")
    recorder_failed = recorder is not None and recorder.returncode not in (0, None)
    bag, unreadable = None, ""
    if args.bag and (code == 0 or lockstep or from_bag or recorder_failed):
        from fad_analysis.bag.report import BagError, read_bag
        try:
            bag = read_bag(args.bag, every_value=True)  # the summary's series has them
        except BagError as exc:
            unreadable = f"the bag cannot be read: {exc}"
        if from_bag and bag is not None:
            series = series_of_bag(bag, series)
    doc = summarise(params, series, wall, active, in_force)
    doc["peak_rss_mib"] = usage.mib
    doc["cpu_seconds"] = {**usage.cpu, "fad_observer": observer_cpu}  # start-up and run
    if usage.first_second is not None and usage.first_second.result is not None:
        doc["capacity"] = usage.first_second.result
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
    # Lost samples are said, never left for a report to find: after a lockstep run however
    # it ended (the plant stepped only on answers that were sent, so a gap before its last
    # ticks is the recorder's), after a realtime one that went well.
    if args.bag and (code == 0 or lockstep):
        from fad_analysis.bag.report import recording_problems, stopped_problem
        lost = [unreadable] if unreadable else recording_problems(
            args.bag, ended_early=code != 0, data=bag)
        if bag is not None and bag.stopped and bag.stopped in message:
            lost.remove(stopped_problem(bag.stopped))  # the recorder's own line said it
        if lost:
            said = f"recording incomplete: {lost[0]}" + (
                f" (and {len(lost) - 1} more: fad-analysis bag {args.bag})"
                if len(lost) > 1 else "")
            code, message = code or 1, f"{message}; {said}" if message else said
    if args.bag and recorder_failed and not lockstep:  # how much the failure cost
        message = f"{message}; {bag_holds(bag, health) if bag is not None else unreadable}"
    if message:
        doc["error"] = message
        print(f"error: {message}", file=sys.stderr)
    # a reader that closed the pipe (`| head`) gets no traceback; the exit code is the run's
    quiet_on_closed_pipe(lambda: print(json.dumps(doc)) if args.json else print_summary(doc))
    return code


def bag_holds(bag, health: dict[str, dict[str, str]]) -> str:
    """What a realtime bag kept of the run: its carriage states against the ticks the
    plant's last health report counts."""
    held = len(bag.stamps.get(PLANT_STATE, []))
    published = health.get(NODE_NAMES["plant"], {}).get("ticks", "")
    if not published.isdigit():
        return f"the bag holds {held} carriage states (the plant's count of its ticks unknown)"
    lost = max(int(published) - held, 0)
    return (f"the bag holds {held} of the {published} carriage states the plant published "
            f"({lost} lost, {100 * lost / max(int(published), 1):.1f} %)")


def entry() -> int:
    """`launch_fad.py` and `python -m fad_runner`: main, and Ctrl-C before any node started
    or after all stopped is one line and exit 130."""
    try:
        return main()
    except KeyboardInterrupt:
        print("launch_fad.py: interrupted", file=sys.stderr)
        return 130
