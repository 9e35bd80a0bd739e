"""DDS is the distributed engine: the human on one host, plant, controller and recorder on
another, joined by a network link; the lockstep bag is the single-host one, bit for bit."""

import subprocess
import sys
import time

import numpy as np
import pytest

import netns
from fad_analysis.bag_report import read_bag
from graph_support import ROOT, isolated_env, launch, stop

pytestmark = pytest.mark.skipif(bool(netns.available()), reason=netns.available())

DURATION = "3"


def wait_for(path, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} did not appear in {timeout:g} s"
        time.sleep(0.05)


def test_human_on_another_host_gives_the_single_host_bag(tmp_path):
    single = tmp_path / "single"
    result = launch("--duration", DURATION, "--no-analysis", "--bag", str(single))
    assert result.returncode == 0, result.stderr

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
            wait_for(logs / "fad_params.yaml", 60)
            human = subprocess.Popen(
                link.a.command(sys.executable, "-m", "fad_human_model.node", "--ros-args",
                               "--params-file", str(logs / "fad_params.yaml"),
                               "-p", "use_sim_time:=true"),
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

    one, two = read_bag(single), read_bag(split)
    ticks = int(float(DURATION) * 1000)
    for topic in ("/fad/plant/joint_states", "/fad/plant/force_sensor",
                  "/fad/controller/motor_force", "/fad/human/joint_states"):
        assert one.counts[topic] == two.counts[topic] == ticks, topic
        assert one.stamps[topic] == two.stamps[topic], topic
        assert np.array_equal(np.array(one.values[topic]), np.array(two.values[topic])), topic
    # the human's inputs really came over the link: every force sample, 1 kHz for 3 s
    assert crossed > ticks * 100, crossed
