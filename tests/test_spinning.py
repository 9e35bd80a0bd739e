"""How a node process spins: one executor call for the whole run (`spin_until_done`)."""

import json
import subprocess
import sys

from graph_support import ROOT, isolated_env

CHILD = """
import json, signal, threading, time
import rclpy
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.task import Future
from fad_ros.node_main import spin_until_done

class Counting:
    def __init__(self, executor):
        self.executor, self.calls = executor, 0
    def spin_until_future_complete(self, future, *args, **kwargs):
        self.calls += 1
        return self.executor.spin_until_future_complete(future, *args, **kwargs)

from rclpy.signals import SignalHandlerOptions
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = rclpy.create_node("fad_spin_probe")
executor = EventsExecutor()
executor.add_node(node)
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
