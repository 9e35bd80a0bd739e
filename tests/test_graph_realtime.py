"""The graph on the wall clock, and retuning a running node with ros2-param-set semantics.

These tests are about rates and retuning, not faults: a relaxed `stale_timeout` keeps a
scheduling hiccup of this 2-core machine from tripping the safe state (tests/test_faults.py
trips it on purpose).
"""

import os
import signal
import time

from graph_support import child_pid, ended, isolated_env, probe, start, stop

RELAXED = ("--set", "stale_timeout=0.5")
# K_A = 20 leaves the realtime loop a wide margin (it needs 287 Hz, not 1 kHz), so that
# the retuning test does not depend on how late this machine's commands come in
WIDE_MARGIN = ("--set", "KA=20")


def test_force_sensor_arrives_at_1khz_in_another_process():
    env = isolated_env()
    runner = start("--mode", "realtime", "--duration", "9", "--no-analysis", *RELAXED, *WIDE_MARGIN,
                   env=env)
    try:
        seen = probe("topic_rate.py", "/fad/plant/force_sensor", "2.0", "4.0", env=env)
    finally:
        err = stop(runner)
    assert abs(seen["rate_hz"] - 1000.0) <= 10.0, (seen, err)
    assert abs(seen["rate_by_stamp_hz"] - 1000.0) <= 10.0, seen


def test_interrupt_stops_every_node_and_exits_130():
    env = isolated_env()
    runner = start("--mode", "realtime", "--duration", "30", "--no-analysis", *RELAXED, env=env)
    probe("topic_rate.py", "/fad/plant/force_sensor", "0.2", "0.5", env=env)
    runner.send_signal(signal.SIGINT)
    _, err = runner.communicate(timeout=30)
    assert runner.returncode == 130
    assert "interrupted" in err


def test_bad_runtime_parameter_is_refused_and_the_node_keeps_running():
    env = isolated_env()
    runner = start("--mode", "realtime", "--duration", "12", "--no-analysis", *RELAXED,
                   *WIDE_MARGIN, env=env)
    try:
        refused = probe("set_param.py", "fad_controller", "KA", "-5", env=env)
        assert not refused["successful"]
        assert "KA" in refused["reason"] and "> 0" in refused["reason"]
        assert refused["value"] == 20.0
        accepted = probe("set_param.py", "fad_controller", "KA", "30", env=env)
        assert accepted["successful"] and accepted["value"] == 30.0
        seen = probe("topic_rate.py", "/fad/controller/motor_force", "0.5", "1.0", env=env)
        assert seen["rate_hz"] > 900  # still commanding the motor at its rate
        assert runner.poll() is None
        err = ended(runner, 60)  # it ends by itself, after its duration
    finally:
        stop(runner)
    assert runner.returncode == 0, err


def test_runner_names_the_node_that_died():
    env = isolated_env()
    runner = start("--duration", "60", "--no-analysis", "--set", "lockstep_timeout=1", env=env)
    try:
        victim = child_pid(runner, "fad_human_model.node")
        time.sleep(3.0)
        os.kill(victim, signal.SIGKILL)
        err = ended(runner, 30)
    finally:
        stop(runner)
    assert runner.returncode == 1
    assert "fad_human" in err and "-9" in err
