"""`fad-analysis play`: a bag back onto its topics, byte for byte, and clear refusals."""

import hashlib
import json
import subprocess
import sys

import numpy as np

from bag_support import TICK_TOPICS, write_bag
from fad_analysis.bag.report import bag_messages
from fad_msgs_py.params import defaults
from graph_support import ROOT, assert_error, isolated_env

CLI = [sys.executable, "-m", "fad_analysis.cli"]


def scheme_like_bag(path, ticks: int = 400):
    stamps = np.arange(ticks) * 1_000_000
    write_bag(path, {t: stamps for t in TICK_TOPICS}, defaults(),
              {t: np.sin(np.arange(ticks) * 0.01) for t in TICK_TOPICS})


def test_play_publishes_every_recorded_message_byte_for_byte(tmp_path):
    bag = tmp_path / "bag"
    scheme_like_bag(bag)
    expected = {t: [0, hashlib.sha256()] for t in TICK_TOPICS}
    for topic, _, data in bag_messages(bag, {}, []):
        expected[topic][0] += 1
        expected[topic][1].update(data)
    env = isolated_env()
    reader = subprocess.Popen([sys.executable, str(ROOT / "tests" / "probes" / "record_raw.py"),
                               "2.0", *TICK_TOPICS], stdout=subprocess.PIPE, text=True,
                              cwd=ROOT, env=env)
    try:
        played = subprocess.run([*CLI, "play", str(bag), "--rate", "4", "--wait-for-readers",
                                 "--json"], capture_output=True, text=True, timeout=120,
                                cwd=ROOT, env=env)
        out, _ = reader.communicate(timeout=60)
    finally:
        if reader.poll() is None:
            reader.kill()
    assert played.returncode == 0, played.stderr
    doc = json.loads(played.stdout)
    assert doc["played"] == {t: 400 for t in TICK_TOPICS}
    assert doc["log_span_seconds"] == 0.399  # stamps = log times in this bag
    late = doc["lateness_us"]  # measured, and ordered (rates and jitter belong in bench)
    assert 0 <= late["p50"] <= late["p99"] <= late["max"]
    got = json.loads(out)
    assert got == {t: [n, digest.hexdigest()] for t, (n, digest) in expected.items()}


def test_play_refuses_what_it_cannot_play_in_one_line(tmp_path):
    bag = tmp_path / "bag"
    scheme_like_bag(bag, ticks=10)
    run = lambda *a: subprocess.run([*CLI, "play", *a], capture_output=True, text=True,
                                    timeout=60, cwd=ROOT, env=isolated_env())
    assert_error(run(str(tmp_path / "none")), ["play", "no bag at"])
    assert_error(run(str(bag), "--rate", "0"), ["--rate", "> 0"])
    assert_error(run(str(bag), "--rate", "nan"), ["--rate"])
    assert_error(run(str(bag), "--topics", "/nope"), ["no topic /nope", "/fad/plant/joint_states"])
    assert_error(run(str(bag), "--remap", "/fad/plant/joint_states"), ["--remap", "/FROM:=/TO"])
    assert_error(run(str(bag), "--start-offset", "1"), ["no message to play", "--start-offset"])
    assert_error(run(str(bag), "--clock", "-1"), ["--clock", ">= 0"])


def test_play_remaps_skips_the_start_and_adds_a_clock(tmp_path):
    bag = tmp_path / "bag"
    scheme_like_bag(bag, ticks=200)
    env = isolated_env()
    reader = subprocess.Popen([sys.executable, str(ROOT / "tests" / "probes" / "record_raw.py"),
                               "2.0", "/fad/human/joint_states", "/clock"],
                              stdout=subprocess.PIPE, text=True, cwd=ROOT, env=env)
    try:
        played = subprocess.run([*CLI, "play", str(bag), "--topics", "/fad/plant/joint_states",
                                 "--remap", "/fad/plant/joint_states:=/fad/human/joint_states",
                                 "--start-offset", "0.05", "--clock", "100",
                                 "--wait-for-readers", "--json"],
                                capture_output=True, text=True, timeout=120, cwd=ROOT, env=env)
        out, _ = reader.communicate(timeout=60)
    finally:
        if reader.poll() is None:
            reader.kill()
    assert played.returncode == 0, played.stderr
    got = json.loads(out)
    assert got["/fad/human/joint_states"][0] == 150  # ticks 50..199, under the new name
    assert got["/clock"][0] == 15  # 10 ms apart over 0.149 s of log time
