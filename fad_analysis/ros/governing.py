"""The analysis node's side of the K_A governor (parameter `governor`).

Every tracking update's window (`TrackingFeed`) goes to the worker with the governor's
state as the last decision left it, one at a time and in order, so that the decisions are
those of `fad_analysis.operator.governed.run_governed` for the same record (lockstep); in
realtime a window that has not started when a newer one is due is left for it, and the
next decision counts it (`windows_skipped`). Each decision is published on GOVERNOR
(which the controller follows) and /diagnostics, stamped with the time it takes effect
(the window's end plus `governor_delay`), and written to the bag.
"""

from __future__ import annotations

import json
from collections import deque

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from fad_analysis.operator.governor import Decision, Governor
from fad_analysis.ros.live import live_govern
from fad_core.update_ticks import decision_delay
from fad_msgs_py.names import FORCE_SENSOR, GOVERNOR, GOVERNOR_STATUS, GOVERNOR_TICK, PLANT_STATE
from fad_msgs_py.topics import qos_of

__all__ = ["GovernorLink"]


class GovernorLink:
    def __init__(self, node, params):
        self.node = node
        self.governor = Governor(params)
        self.delay = decision_delay(params)
        self.queue: deque = deque()
        self.busy = False
        self.realtime = params["mode"] == "realtime"
        self.skipped = 0  # realtime: windows left undecided for a newer one, since the last
        self.publisher = node.create_publisher(DiagnosticArray, GOVERNOR, qos_of(GOVERNOR))

    def due(self, tick: int, window: dict[str, list[bytes]], origin: int) -> None:
        """An update is due with the window that ends at `tick`. In realtime a window still
        waiting gives way to it: a decision costs up to 0.6 s of CPU, and (at 1-10 s, before)
        one queued behind each other came 18 s after its window in a 20 s run that went unstable meanwhile; the
        newest window is the operator as they are. Lockstep decides every one, in order."""
        if self.realtime and self.queue:
            self.skipped += len(self.queue)
            self.queue.clear()
        self.queue.append((tick, window, origin))
        self._next()

    def working(self) -> bool:
        """A decision is being made or waits to be."""
        return self.busy or bool(self.queue)

    def _next(self) -> None:
        if self.busy or not self.queue:
            return
        tick, window, origin = self.queue.popleft()
        self.busy = True
        future = self.node.pool.submit(live_govern, dict(self.node.in_force), self.governor,
                                       window[FORCE_SENSOR], window[PLANT_STATE], tick, origin)
        self.node.pending_updates.append(future)
        future.add_done_callback(lambda done: self._done(done, tick))

    def _done(self, future, tick: int) -> None:
        result = self.node.worker_result(future, "governor update")
        if result is None:  # the worker failed: the operator is not known
            decision, seen = Decision(None, "the governor's update failed (see the log)"), {}
        else:
            decision, seen, self.governor = result
        self.publish(decision, seen, tick)
        self.busy = False
        self._next()

    def publish(self, decision: Decision, seen: dict, tick: int) -> None:
        level = (DiagnosticStatus.ERROR if decision.KA is None else DiagnosticStatus.OK
                 if decision.verified and decision.KA == self.governor.request
                 else DiagnosticStatus.WARN)
        values = {**decision.as_values(), GOVERNOR_TICK: str(tick),
                  "effective_tick": str(tick + self.delay),
                  "window": json.dumps(seen), "windows_skipped": str(self.skipped)}
        self.skipped = 0
        status = DiagnosticStatus(level=level, name=GOVERNOR_STATUS, message=decision.reason,
                                  hardware_id="fad",
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        array = self.node.stamped(status, self.node.tracking.stamp_of(tick + self.delay))
        self.node.publish_own(GOVERNOR, self.publisher, array)
