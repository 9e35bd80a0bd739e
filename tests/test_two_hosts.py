"""DDS is the distributed engine: the human on one host, plant, controller and recorder on
another, joined by a network link; the lockstep bag is the single-host one, bit for bit.

The single-host graph equals the single-process scheme bit for bit (test_graph_lockstep),
so the bag is compared with the scheme: the same check, one graph run fewer."""

import subprocess
import sys

import numpy as np
import pytest

import netns
from fad_analysis.bag.report import read_bag
from fad_analysis.theory.scheme import run_scheme
from fad_msgs_py.params import defaults
from fad_msgs_py.scenarios import load_scenario
from graph_support import ROOT, isolated_env, stop

# `slow` (33 s on a slow day): CI's 10 minutes were reached on 2026-12-16; the absent
# --external node's message is checked without a second host (test_runner_exit.py)
pytestmark = [pytest.mark.skipif(bool(netns.available()), reason=netns.available()),
              pytest.mark.slow]

DURATION = "3"


def test_human_on_another_host_gives_the_single_host_bag(tmp_path):
    env = {**isolated_env(), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    logs, split = tmp_path / "logs", tmp_path / "split"
    with netns.VethPair() as link:
        before = link.a.received_bytes()
        runner = subprocess.Popen(
            link.b.command(sys.executable, str(ROOT / "launch_fad.py"), "--duration", DURATION,
                           "--no-analysis", "--bag", str(split), "--logs", str(logs),
                           "--external", "human"),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
        human = None
        try:
            human = link.a.start_node(
                "fad_human_model.node", logs / "fad_params.yaml", "-p", "use_sim_time:=true",
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, env=env)
            out, err = runner.communicate(timeout=120)
            human_log = human.communicate(timeout=30)[0]
        finally:
            stop(runner)
            if human is not None and human.poll() is None:
                human.kill()
                human.communicate()
        crossed = link.a.received_bytes() - before
    assert runner.returncode == 0, err
    assert human.returncode == 0, human_log
    assert "waiting for fad_human, to be started elsewhere" in out

    bag = read_bag(split, every_value=True)
    ticks = int(float(DURATION) * 1000)
    scheme = run_scheme({**defaults(), **load_scenario("paper"), "duration": float(DURATION)})
    expected = {"/fad/plant/joint_states": np.c_[scheme.y_e, scheme.v_e],
                "/fad/plant/force_sensor": scheme.force_sensor,
                "/fad/controller/motor_force": scheme.motor_force,
                "/fad/human/joint_states": scheme.theta_h}
    for topic, values in expected.items():
        assert bag.counts[topic] == ticks, topic
        assert bag.stamps[topic].tolist() == [k * 1_000_000 for k in range(ticks)], topic
        recorded = np.array(bag.values[topic])
        recorded = recorded[:, 0] if topic == "/fad/human/joint_states" else recorded
        assert np.array_equal(recorded, values[:ticks]), topic
    # the human's inputs really came over the link: every force sample, 1 kHz for 3 s
    assert crossed > ticks * 100, crossed
