"""The realtime checks' cadence (fad_ros/check_cadence.py), on a simulated clock: carried by
the input callbacks while inputs flow, taken over by the timer when they stop, and the
executor's idleness measured for the starvation test."""

from __future__ import annotations

import pytest

from fad_ros import check_cadence
from fad_ros.check_cadence import CheckCadence, backup_period

FAST, WATCH, TIMEOUT = 0.002, 0.01, 0.02


class FakeTimer:
    """A periodic timer on the simulated clock: fires at `next_at`, then every period."""

    def __init__(self, period: float, callback, now):
        self.timer_period_ns, self.callback, self.now = round(period * 1e9), callback, now
        self.next_at = now() + period
        self.changes = 0

    def reset(self) -> None:
        self.changes += 1
        self.next_at = self.now() + self.timer_period_ns * 1e-9


class Graph:
    """A node's executor on a simulated clock: inputs every `input_period` until
    `silent_from`, the cadence's timer between them, every check call logged."""

    def __init__(self, monkeypatch):
        self.t = 0.0
        monkeypatch.setattr(check_cadence.time, "monotonic", lambda: self.t)
        self.calls: dict[str, list[float]] = {"stale": [], "watch": []}
        self.timer = None
        self.cadence = CheckCadence(self, ((FAST, lambda: self.calls["stale"].append(self.t)),
                                           (WATCH, lambda: self.calls["watch"].append(self.t))),
                                    backup_period(FAST, TIMEOUT), clock=None)

    def create_timer(self, period, callback, clock):
        self.timer = FakeTimer(period, callback, lambda: self.t)
        return self.timer

    def run(self, until: float, input_period: float, silent_from: float = float("inf"),
            step: float = 1e-5) -> None:
        next_input = self.t + input_period
        while self.t < until:
            self.t = round(self.t + step, 9)
            if self.t >= next_input:
                next_input += input_period
                if self.t < silent_from:
                    self.cadence.after_input()
            if self.t >= self.timer.next_at:
                self.timer.next_at += self.timer.timer_period_ns * 1e-9
                self.timer.callback()


def test_inputs_at_1_khz_carry_the_checks_and_the_timer_backs_them_up(monkeypatch):
    graph = Graph(monkeypatch)
    graph.run(0.5, 0.001)
    stale, watch = graph.calls["stale"], graph.calls["watch"]
    gaps = [b - a for a, b in zip(stale, stale[1:])]
    assert FAST * 7 / 8 <= min(gaps) and max(gaps) <= FAST + 0.001 + 1e-9  # due, next input
    assert 0.5 / (FAST + 0.001) - 2 <= len(stale) <= 0.5 / FAST + 1
    assert len(watch) == pytest.approx(0.5 / (WATCH + 0.001), abs=5)
    assert graph.cadence.carried
    assert graph.timer.timer_period_ns == round(TIMEOUT / 4 * 1e9)
    assert graph.timer.changes == 1  # to the backup period once, and never back


def test_a_silence_is_checked_within_the_backup_and_two_fast_periods_then_every_fast(
        monkeypatch):
    graph = Graph(monkeypatch)
    graph.run(0.2, 0.001, silent_from=0.1)
    last_input = 0.1 - 0.001  # inputs land on the 1 ms grid, the last before 0.1 s
    after = [t for t in graph.calls["stale"] if t > 0.1]
    assert after[0] - last_input <= TIMEOUT / 4 + 2 * FAST + 1e-6
    assert max(b - a for a, b in zip(after, after[1:])) <= FAST + 2e-5  # the clock's step
    assert not graph.cadence.carried
    assert graph.timer.timer_period_ns == round(FAST * 1e9)
    # the executor was never idle past half the stale timeout: no starvation is read
    assert graph.cadence.idle_since_asked() <= TIMEOUT / 4 + 1e-6 < TIMEOUT / 2


def test_inputs_slower_than_the_checks_leave_them_to_the_timer(monkeypatch):
    graph = Graph(monkeypatch)
    graph.run(0.3, 0.005)  # 200 Hz: a check would wait up to 5 ms for an input
    assert not graph.cadence.carried and graph.timer.changes == 0
    stale = graph.calls["stale"]
    assert max(b - a for a, b in zip(stale, stale[1:])) <= FAST + 2e-5


def test_inputs_resuming_hand_the_checks_back_to_the_callbacks(monkeypatch):
    graph = Graph(monkeypatch)
    graph.run(0.1, 0.001, silent_from=0.05)
    graph.run(0.2, 0.001)
    assert graph.cadence.carried and graph.timer.changes == 3  # backup, fast, backup


def test_the_longest_idle_time_is_measured_and_taken_once(monkeypatch):
    graph = Graph(monkeypatch)
    graph.run(0.05, 0.001)
    graph.cadence.idle_since_asked()
    graph.t += 0.03  # the process stalled: no callback, no timer, for 30 ms
    graph.cadence.after_input()
    assert graph.cadence.idle_since_asked() == pytest.approx(0.03, abs=0.0011)
    assert graph.cadence.idle_since_asked() == 0.0


class Logger:
    def __init__(self):
        self.lines = []

    def warning(self, line):
        self.lines.append(line)


def a_node_that_was_idle(seconds: float, inputs: dict[str, float]):
    """What GraphNode._check_stale uses of a realtime node, idle for `seconds` before it."""
    from types import SimpleNamespace

    from fad_ros.inputs import StaleInputs
    stale = StaleInputs(TIMEOUT)
    for topic, when in inputs.items():
        stale.arrived(topic, when)
    logger = Logger()
    node = SimpleNamespace(stopping=None, stale=stale, stale_seen=[],
                           checks=SimpleNamespace(idle_since_asked=lambda: seconds),
                           health=SimpleNamespace(changed=lambda: None),
                           get_logger=lambda: logger)
    node.on_stale = lambda stale_inputs, now: node.stale_seen.append(stale_inputs)
    return node, logger


def test_an_idle_executor_is_a_starvation_once_inputs_are_watched(monkeypatch):
    from fad_ros import graph_node
    monkeypatch.setattr(graph_node.time, "monotonic", lambda: 10.0)
    node, logger = a_node_that_was_idle(0.03, {"/a": 10.0 - 0.03})
    graph_node.GraphNode._check_stale(node)
    assert node.stale.starved == 1 and node.stale_seen == []  # the 30 ms are ours, not /a's
    assert "starved for 30 ms" in logger.lines[0]
    # before any input came, our own 30 ms (a check creating subscriptions) excuse nothing
    node, logger = a_node_that_was_idle(0.03, {})
    graph_node.GraphNode._check_stale(node)
    assert node.stale.starved == 0 and logger.lines == []
