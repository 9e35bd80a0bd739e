"""How fad's processes spin: one executor call for a run (`spin_until_done`, `run`)."""

import json
import subprocess
import sys

from graph_support import ROOT, isolated_env

# A child process's own node and EventsExecutor, and a wrapper counting its spin calls
SPINNING = """
import json, os, signal, threading, time
import rclpy
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

class Counting:
    def __init__(self, executor):
        self.executor, self.calls = executor, 0
    def spin_until_future_complete(self, future, *args, **kwargs):
        self.calls += 1
        return self.executor.spin_until_future_complete(future, *args, **kwargs)

rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = rclpy.create_node("fad_spin_probe")
executor = EventsExecutor()
executor.add_node(node)
"""

CHILD = SPINNING + """
from fad_ros.node_main import spin_until_done
done, handled = Future(), []
start = time.monotonic()

def on_alarm(signum, frame):
    handled.append(time.monotonic() - start)
    done.set_result(True)

signal.signal(signal.SIGALRM, on_alarm)
signal.setitimer(signal.ITIMER_REAL, 0.3)
safety = threading.Timer(20.0, lambda: done.done() or done.set_result(False))
safety.start()
counting = Counting(executor)
spin_until_done(counting, node, done)
safety.cancel()
print(json.dumps({"calls": counting.calls, "handled": handled, "result": done.result()}))
executor.shutdown()
node.destroy_node()
rclpy.try_shutdown()
"""


def test_a_node_spins_once_for_its_run_and_still_handles_a_signal_while_idle():
    """rclpy's EventsExecutor leaks some 24 bytes at each `spin_until_future_complete`
    (BENCHMARKS.md): run_nodes' loop of 0.1 s spins grew every node by 0.9 MiB an hour.
    A node now spins once, and its poll timer runs Python, where a signal's handler runs,
    though nothing else happens on the node: here the handler ends the spin."""
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                         timeout=60, cwd=ROOT, env=isolated_env())
    assert out.returncode == 0, out.stderr
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    assert seen["calls"] == 1
    assert seen["result"] is True and len(seen["handled"]) == 1  # the handler, not the safety
    assert seen["handled"][0] < 10.0, seen


RUNNER_CHILD = SPINNING + """
from fad_runner.main import InterruptsBetweenSpins
counting = Counting(executor)
supervised = InterruptsBetweenSpins(counting)
steps = []

def step():
    steps.append(len(steps))
    return ("verdict", len(steps)) if len(steps) == 6 else None

verdict = supervised.run(node, step, 0.01)

def interrupted_step():
    if len(steps) == 8:
        os.kill(os.getpid(), signal.SIGINT)  # delivered inside the timer's callback
    steps.append(len(steps))
    return None

try:
    supervised.run(node, interrupted_step, 0.01)
    interrupted = False
except KeyboardInterrupt:
    interrupted = True
print(json.dumps({"verdict": verdict, "calls": counting.calls, "steps": len(steps),
                  "interrupted": interrupted}))
executor.shutdown()
node.destroy_node()
rclpy.try_shutdown()
"""


def test_the_runner_spins_once_for_its_supervision_and_a_signal_ends_it_after_the_spin():
    """The runner's look at the run runs from a timer of its observer inside one spin
    (`InterruptsBetweenSpins.run`), where a loop of 0.05 s spins grew it by 1.9 MiB an
    hour: the step's first verdict ends the run; a SIGINT delivered inside a callback is
    raised once the spin has returned (inside, the EventsExecutor would log it FATAL)."""
    out = subprocess.run([sys.executable, "-c", RUNNER_CHILD], capture_output=True,
                         text=True, timeout=60, cwd=ROOT, env=isolated_env())
    assert out.returncode == 0, out.stderr
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    assert seen["verdict"] == ["verdict", 6]
    assert seen["calls"] == 2  # one spin for each run
    assert seen["interrupted"] is True and seen["steps"] == 9  # no step after the signal's
    assert "FATAL" not in out.stderr and "Traceback" not in out.stderr, out.stderr
