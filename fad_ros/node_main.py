"""The shared `main` of a fad node: init, build, spin, exit with a code; never a traceback."""

from __future__ import annotations

import faulthandler
import gc
import signal
import sys
import time
from pathlib import Path
from typing import Callable

import rclpy
from rclpy.duration import Duration
from rclpy.task import Future
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from fad_msgs_py.conversions import NonFiniteValue
from fad_msgs_py.params import ParamError

__all__ = ["NodeFailure", "NODE_FAILURES", "make_executor", "spin_for", "spin_until_done",
           "run_nodes", "die_with_parent",
           "STOP_LIMIT", "TRACK_DRAIN", "PEER_LOST"]

# Seconds the DDS teardown may take before the process ends itself (exit 1, every thread's
# stack on stderr). Fast DDS 2.14.5 can livelock destroying a participant while others
# leave (docs/faults.md) with the GIL held, so only faulthandler's own C thread can end it.
# Longer than the runner's EXIT_GRACE, which stops such a node first when it runs one.
TEARDOWN_LIMIT = 15.0
# How long a node's spin may go without running Python (where a signal is handled), and
# how long a node asked to stop may take to finish (`request_stop`; the runner waits that
# long), in seconds.
STOP_POLL = 0.1
STOP_LIMIT = 10.0
SPIN_CALL = 3600.0  # s: the longest call of the executor's spin (`spin_until_done`)
# However a node ends (finished, stopped, failed), its readers get this long in all to
# acknowledge what it published (s): samples a writer takes with it when it exits are lost.
# A reader starved by a busy machine (a second graph beside it) took more than 2 s; one
# continued after a stall catches up by the writers' heartbeats (Fast DDS: every 3 s).
DELIVERY_WAIT = 10.0
# When a peer has died (the runner stops the others with PEER_LOST), its readers never
# acknowledge and would hold every writer for the whole DELIVERY_WAIT (the runner took
# 12.4-12.9 s to end after a SIGKILL): the living readers (the recorder's, the runner's) get
# this long instead (s). What one of them still lacks then, its bag or summary says.
PEER_LOST = signal.SIGUSR2
PEER_LOST_WAIT = 2.0
# At the end of a lockstep run the recorder waits this long (s) at most for the operator
# updates still being computed (track_every), so that the bag holds every update its
# record gives; the runner gives it that much more before it stops a node that lingers.
TRACK_DRAIN = 60.0


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """In a child process: `sig` when the parent dies, even by SIGKILL (Linux prctl)."""
    import ctypes
    PR_SET_PDEATHSIG = 1
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, sig)


class NodeFailure(Exception):
    """A node cannot go on (lost input, bad state): the message is one line, exit code 1."""


#: What ends a node with its one `error:` line and exit code 1, raised while it is built
#: (run_nodes) or in a callback (GraphNode's guard): a value it refused to publish too.
NODE_FAILURES = (NodeFailure, NonFiniteValue)


def make_executor(kind: str = "single"):
    if kind == "events":
        from rclpy.experimental.events_executor import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


def spin_until_done(executor, node: Node, done: Future,
                    on_poll: Callable[[], None] = lambda: None,
                    period: float = STOP_POLL) -> None:
    """Spin until `done` completes, in one call of the executor an hour: rclpy's
    EventsExecutor leaks about 24 bytes at each call of `spin_until_future_complete` (the
    pybind11 function it makes for the future's callback), and a loop of STOP_POLL spins
    grew each node by 0.9 MiB an hour (BENCHMARKS.md). A timer on `node` calls `on_poll`
    every `period` s instead: it runs Python, where a signal is handled. (Without a
    timeout that executor's call never returned and never ran a timer here.)"""
    poll = node.create_timer(period, on_poll)
    try:
        while rclpy.ok() and not done.done():
            executor.spin_until_future_complete(done, timeout_sec=SPIN_CALL)
    finally:
        node.destroy_timer(poll)


def spin_for(executor, seconds: float) -> None:
    """Take every event that comes within `seconds`. (`spin_once` takes one: a loop that
    checks its own state between single events spent more on its checks than on the
    4 kHz of samples it reads, and fell seconds behind them.)"""
    executor.spin_until_future_complete(Future(), timeout_sec=seconds)


class StopRequests:
    """SIGINT and SIGTERM, caught instead of rclpy's handler, which shuts the context down
    at once: a node asked to stop may still need the graph (the recorder takes what its
    readers hold). The first signal asks each node to stop (`request_stop`), at once when
    the nodes are built: a peer's silence must not read as a fault while the others are
    still told. A second signal stops at once: it raises KeyboardInterrupt while the nodes
    are built, and once they spin ends the spin (`stop_now`), after which run_nodes raises
    it (raised inside a callback, the EventsExecutor would log it and spin on); later ones
    are ignored (the teardown in progress must not be cut short by a traceback). PEER_LOST
    asks the same as SIGINT and says a peer has died (`peer_lost`: deliver for
    PEER_LOST_WAIT only)."""

    def __init__(self):
        self.requested = False
        self.interrupted = False
        self.peer_lost = False
        self.nodes: list[Node] = []
        self.on_finished: Callable[[], None] = lambda: None
        self.stop_now: Callable[[], None] | None = None  # ends the spin, once it spins
        self.asked = False
        for sig in (signal.SIGINT, signal.SIGTERM, PEER_LOST):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum, frame) -> None:
        self.peer_lost = self.peer_lost or signum == PEER_LOST
        if self.interrupted:
            return
        if self.requested:
            self.interrupted = True
            if self.stop_now is None:
                raise KeyboardInterrupt
            self.stop_now()
            return
        self.requested = True
        self.ask()

    def ask(self) -> None:
        """A node with `request_stop` finishes in its own time (calling `finish`); any
        other is finished now."""
        if self.asked or not self.requested or not self.nodes:
            return
        self.asked = True
        for node in self.nodes:
            if hasattr(node, "request_stop"):
                node.request_stop()
            else:
                node.finished = True
        self.on_finished()


def deliver(nodes: list[Node], peer_lost: Callable[[], bool] = lambda: False) -> None:
    """Wait (DELIVERY_WAIT in all; PEER_LOST_WAIT once `peer_lost()`, which may turn true
    while we wait: a node that failed on its own is often told after) until every reader
    acknowledged what `nodes` published; say on stderr which topics it did not, and how
    long it took when it was slow."""
    start = time.monotonic()

    def left() -> float:
        wait = PEER_LOST_WAIT if peer_lost() else DELIVERY_WAIT
        return max(0.0, start + wait - time.monotonic())

    unacknowledged = []
    for node in nodes:
        for publisher in node.publishers:
            while not publisher.wait_for_all_acked(Duration(seconds=min(left(), STOP_POLL))):
                if not left():
                    unacknowledged.append(publisher.topic_name)
                    break
    took = time.monotonic() - start
    lost = f"a peer died: delivered for {took:.1f} s (at most {PEER_LOST_WAIT:g})" \
        if peer_lost() else ""
    if unacknowledged:
        why = f" ({lost}; its own readers never acknowledge)" if lost else ""
        print(f"warning: after {took:.1f} s a reader still had not acknowledged every sample "
              f"on {', '.join(unacknowledged)}{why}: it may lack the last of them",
              file=sys.stderr)
    elif lost:
        print(f"{lost}: every reader had acknowledged our samples", file=sys.stderr)
    elif took > 0.5:
        print(f"every reader acknowledged our samples after {took:.1f} s", file=sys.stderr)


def print_usage(program: str, factories: list[Callable[[], Node]]) -> None:
    """What `NODE --help` prints: how to start it, and what its module says it is."""
    about = (sys.modules[factories[0].__module__].__doc__ or "").strip().split("\n\n")[0]
    print(f"usage: {Path(program).name} [--single-threaded-executor] "
          "[--ros-args [--params-file FILE] [-p NAME:=VALUE ...]]\n\n"
          f"{about}\n\nParameters: docs/parameters.md, or `ros2 param describe` on the "
          "running node. A node started alone waits for its peers (docs/running.md).")


def run_nodes(factories: list[Callable[[], Node]], args: list[str] | None = None) -> int:
    """Build the nodes and spin them on one executor until they finish, fail or are stopped.

    The executor is rclpy's experimental EventsExecutor (cheaper per message than
    SingleThreadedExecutor: BENCHMARKS.md); `--single-threaded-executor` (before
    `--ros-args`) picks SingleThreadedExecutor.
    """
    argv = sys.argv if args is None else args
    ours = argv[1:argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    if "-h" in ours or "--help" in ours:
        print_usage(argv[0], factories)
        return 0
    # `kill -USR1 <pid>` writes every thread's Python stack to the node's log: where a
    # stalled node is stuck
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    executor_kind = "single" if "--single-threaded-executor" in argv else "events"
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stops = StopRequests()
    nodes: list[Node] = []
    executor = None
    code = 0
    try:
        nodes = [factory() for factory in factories]
        executor = make_executor(executor_kind)
        done = Future()

        def on_finished() -> None:  # a node's `finish` calls it; a failed node ends all
            over = all(getattr(n, "finished", False) for n in nodes) or any(
                getattr(n, "exit_code", 0) for n in nodes)
            if over and not done.done():
                done.set_result(True)

        for node in nodes:
            node.on_finished = on_finished
            executor.add_node(node)
        stops.nodes, stops.on_finished = nodes, on_finished
        stops.ask()  # a signal that came while they were built
        on_finished()  # a node may have nothing to do
        # Everything built so far (rclpy, numpy, scipy: some 70 000 objects) lives as long
        # as the process: out of the collector's sight, a full collection no longer holds
        # the GIL for 12-18 ms in the middle of a run.
        gc.collect()
        gc.freeze()
        stops.stop_now = lambda: done.done() or done.set_result(True)
        # one call spins every event in the executor's own loop: no Python per event
        spin_until_done(executor, nodes[0], done)
        if stops.interrupted:
            raise KeyboardInterrupt
        code = max((getattr(n, "exit_code", 0) for n in nodes), default=0)
    except ParamError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 2
    except NODE_FAILURES as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        for node in nodes:  # files first (the recorder's bag): never cut short by the limit
            getattr(node, "close_outputs", lambda: None)()
        faulthandler.dump_traceback_later(TEARDOWN_LIMIT, exit=True)
        for node in nodes:
            loop = getattr(node, "loop", None)  # realtime mode's fixed-rate thread
            if loop is not None:
                loop.stop()
        deliver(nodes, lambda: stops.peer_lost)
        if executor is not None:
            executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
    return code
