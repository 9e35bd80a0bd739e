"""`fad-analysis play`: a bag back onto its topics, byte for byte, and clear refusals."""

import hashlib
import json
import signal
import subprocess
import sys

import numpy as np
import pytest

from bag_support import TICK_TOPICS, write_bag
from fad_analysis.bag.log_order import LogOrder
from fad_analysis.bag.recorder import BagRecorder, qos_profile
from fad_analysis.bag.report import bag_messages
from fad_analysis.ros.player import LatenessHistogram
from fad_msgs_py.params import defaults
from fad_msgs_py.topics import TOPICS, ros_type_name
from graph_support import ROOT, assert_error, isolated_env, launch

CLI = [sys.executable, "-m", "fad_analysis.cli"]


def scheme_like_bag(path, ticks: int = 400):
    stamps = np.arange(ticks) * 1_000_000
    write_bag(path, {t: stamps for t in TICK_TOPICS}, defaults(),
              {t: np.sin(np.arange(ticks) * 0.01) for t in TICK_TOPICS})


def interleaved_bag(path, ticks: int) -> None:
    """The tick topics as a recorder receives them: interleaved, each tick's human state
    logged 1.5 ticks after the others (a reader's lag), so the file is out of log-time
    order by a little everywhere and the chunks' times overlap."""
    recorder = BagRecorder(path, {t: (ros_type_name(TOPICS[t]), qos_profile(5000))
                                  for t in TICK_TOPICS})
    payload = bytes(200)  # the size of a sample: what fills the chunks, not its content
    for tick in range(ticks):
        for topic in TICK_TOPICS:
            lag = 1_500_000 if topic == TICK_TOPICS[-1] else 0
            recorder.put(topic, (tick + 2) * 1_000_000 - lag, payload + tick.to_bytes(4, "little"))
    recorder.close()


def sorted_by_log_time(path) -> list:
    """The independent answer: the whole bag, sorted (stable: equal times in file order)."""
    return sorted(((stamp, topic, data) for topic, stamp, data in bag_messages(path, {}, [])),
                  key=lambda m: m[0])


def test_log_order_is_the_stable_sort_holding_a_few_chunks_only(tmp_path):
    bag = tmp_path / "bag"
    interleaved_bag(bag, ticks=20_000)
    order = LogOrder(bag)
    assert order.bounded
    played = list(order.messages())
    assert played == sorted_by_log_time(bag)
    assert len(played) == 80_000 and order.problems == []
    assert 0 < order.most_held < len(played) / 4  # a chunk or two, not the bag
    assert list(order.messages()) == played  # a second pass (a loop) is the same
    assert order.topics == set(TICK_TOPICS) and order.end_ns == 20_001_000_000


@pytest.mark.parametrize("shortcut", ["PACK_CHUNK_INDEXES", "DIRECT_MESSAGES"])
def test_the_recorders_shortcuts_write_the_file_the_mcap_writer_would(tmp_path, monkeypatch,
                                                                      shortcut):
    """The recorder keeps the chunk indexes as their records' bytes (`PackedChunkIndexes`)
    and writes each message's record itself (`DirectMessages`, one struct call, where
    mcap's `add_message` builds it field by field): with either on or off the file is byte
    for byte the same (chunks, their message indexes and times out of log order, the
    statistics), and its summary leads mcap's indexed reader to every message."""
    from mcap.reader import make_reader

    from fad_analysis.bag import mcap_storage
    taken, plain = tmp_path / "taken" / "bag", tmp_path / "plain" / "bag"
    for folder in (taken, plain):
        folder.parent.mkdir()
        monkeypatch.setattr(mcap_storage, shortcut, folder == taken)
        interleaved_bag(folder, ticks=8_000)
    assert (taken / "bag.mcap").read_bytes() == (plain / "bag.mcap").read_bytes()
    with open(taken / "bag.mcap", "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert len(summary.chunk_indexes) >= 3
        assert summary.statistics.message_count == 8_000 * len(TICK_TOPICS)
        indexed = [(m.log_time, c.topic, m.data) for _, c, m in
                   reader.iter_messages(log_time_order=True)]
    assert indexed == sorted_by_log_time(taken)


def test_log_order_of_a_bag_written_topic_after_topic_and_of_one_cut_short(tmp_path):
    """Disorder as wide as the bag (write_bag writes one topic after another) still comes
    out sorted; a bag without its summary gives no bound and is sorted whole."""
    bag = tmp_path / "bag"
    scheme_like_bag(bag, ticks=300)
    assert list(LogOrder(bag).messages()) == sorted_by_log_time(bag)
    cut = tmp_path / "cut.mcap"
    blob = (bag / "bag.mcap").read_bytes()
    cut.write_bytes(blob[:len(blob) - 200])
    order = LogOrder(cut)
    assert not order.bounded
    assert list(order.messages()) == sorted_by_log_time(cut)
    assert any("cut short" in problem for problem in order.problems), order.problems


def test_lateness_percentiles_in_fixed_memory_match_numpy_to_their_bin():
    rng = np.random.default_rng(7)
    seconds = np.concatenate([rng.exponential(40e-6, 5000), rng.uniform(0.1, 3.0, 60)])
    histogram = LatenessHistogram()
    for value in seconds:
        histogram.add(float(value))
    got = histogram.percentiles_us()
    exact = {key: np.percentile(seconds, q, method="lower") * 1e6
             for key, q in (("p50", 50), ("p99", 99))}
    bin_us = {key: 1.0 if exact[key] < 1e5 else 1000.0 for key in exact}  # p99: coarse
    assert all(exact[k] - bin_us[k] < got[k] <= exact[k] for k in exact), (got, exact)
    assert got["max"] == round(seconds.max() * 1e6, 1)
    assert LatenessHistogram().percentiles_us() == {"p50": None, "p99": None, "max": None}


def test_play_publishes_every_recorded_message_byte_for_byte(tmp_path):
    bag = tmp_path / "bag"
    scheme_like_bag(bag)
    expected = {t: [0, hashlib.sha256()] for t in TICK_TOPICS}
    for topic, _, data in bag_messages(bag, {}, []):
        expected[topic][0] += 1
        expected[topic][1].update(data)
    env = isolated_env()
    # the reader records until the player has exited, which it does once every reader
    # acknowledged its samples (CI, 2026-12-22: a reader that stopped after 2 s of quiet had
    # 140-269 of the 400 on each topic, the rest perhaps waiting for a heartbeat's repair)
    reader = subprocess.Popen([sys.executable, str(ROOT / "tests" / "probes" / "record_raw.py"),
                               "eof", *TICK_TOPICS], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True, cwd=ROOT, env=env)
    try:
        played = subprocess.run([*CLI, "play", str(bag), "--rate", "4", "--wait-for-readers",
                                 "--json"], capture_output=True, text=True, timeout=120,
                                cwd=ROOT, env=env)
        out, _ = reader.communicate(input="", timeout=60)
    finally:
        if reader.poll() is None:
            reader.kill()
    assert played.returncode == 0, played.stderr
    doc = json.loads(played.stdout.strip().splitlines()[-1])  # Fast DDS logs to stdout too
    assert doc["played"] == {t: 400 for t in TICK_TOPICS}
    assert doc["log_span_seconds"] == 0.399  # stamps = log times in this bag
    late = doc["lateness_us"]  # measured, and ordered (rates and jitter belong in bench)
    assert 0 <= late["p50"] <= late["p99"] <= late["max"]
    got = json.loads(out.strip().splitlines()[-1])  # Fast DDS may log to stdout first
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
                               "eof", "/fad/human/joint_states", "/clock"],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=ROOT,
                              env=env)
    try:
        played = subprocess.run([*CLI, "play", str(bag), "--topics", "/fad/plant/joint_states",
                                 "--remap", "/fad/plant/joint_states:=/fad/human/joint_states",
                                 "--start-offset", "0.05", "--clock", "100",
                                 "--wait-for-readers", "--json"],
                                capture_output=True, text=True, timeout=120, cwd=ROOT, env=env)
        out, _ = reader.communicate(input="", timeout=60)
    finally:
        if reader.poll() is None:
            reader.kill()
    assert played.returncode == 0, played.stderr
    got = json.loads(out.strip().splitlines()[-1])  # Fast DDS may log to stdout first
    assert got["/fad/human/joint_states"][0] == 150  # ticks 50..199, under the new name
    assert got["/clock"][0] == 15  # 10 ms apart over 0.149 s of log time


@pytest.mark.slow  # a lockstep run, its replay and a second recorder: about 40 s
def test_a_replayed_lockstep_bag_recorded_again_is_the_same_run(tmp_path):
    """`play` into a second `fad-analysis-node`: every tick topic holds the same bytes in
    the same order as the original bag, and the second bag's report identifies the same
    mode as the original's."""
    import yaml
    from fad_analysis.bag.report import analyse
    from fad_msgs_py.topics import TICK_TOPICS as RECORDED_TICKS
    env = isolated_env()
    original, copy = tmp_path / "original", tmp_path / "copy"
    result = launch("--duration", "8", "--no-analysis", "--bag", str(original), env=env)
    assert result.returncode == 0, result.stderr
    params = json.loads((original / "fad_params.json").read_text())
    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump({"/**": {"ros__parameters": {
        **params, "bag_path": str(copy)}}}))
    recorder = subprocess.Popen([sys.executable, "-m", "fad_analysis.ros.node", "--ros-args",
                                 "--params-file", str(params_file), "-p", "use_sim_time:=true"],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                cwd=ROOT, env=env)
    try:
        played = subprocess.run([*CLI, "play", str(original), "--wait-for-readers", "--json"],
                                capture_output=True, text=True, timeout=300, cwd=ROOT, env=env)
        assert played.returncode == 0, played.stderr
        log, _ = recorder.communicate(timeout=120)  # lockstep: it ends with the last tick
    finally:
        if recorder.poll() is None:
            recorder.send_signal(signal.SIGINT)
            recorder.communicate(timeout=60)
    assert recorder.returncode == 0, log

    def per_topic(bag):
        out = {topic: [] for topic in RECORDED_TICKS}
        for topic, _, data in bag_messages(bag, {}, []):
            if topic in out:
                out[topic].append(data)
        return out
    before, after = per_topic(original), per_topic(copy)
    assert all(len(before[t]) == 8000 for t in RECORDED_TICKS)
    assert after == before
    identified = analyse(original)["identified"]
    assert identified["growth_rate"] is not None
    assert analyse(copy)["identified"] == identified


def test_the_player_offers_the_qos_the_bag_recorded():
    """rosbag2's offered_qos_profiles (strings since Jazzy's version 9, numbers before)
    become rclpy profiles; anything else is None, and the player falls back to fad's."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    from fad_analysis.ros.player import recorded_qos
    jazzy = ("- history: keep_last\n  depth: 7\n  reliability: best_effort\n"
             "  durability: transient_local\n")
    humble = "- history: 1\n  depth: 100\n  reliability: 1\n  durability: 2\n"
    qos = recorded_qos({"offered_qos_profiles": jazzy})
    assert (qos.history, qos.depth, qos.reliability, qos.durability) == (
        HistoryPolicy.KEEP_LAST, 7, ReliabilityPolicy.BEST_EFFORT,
        DurabilityPolicy.TRANSIENT_LOCAL)
    qos = recorded_qos({"offered_qos_profiles": humble})
    assert (qos.depth, qos.reliability, qos.durability) == (
        100, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)
    for text in ("", "[]", "[[[", "- {history: 7}", "- depth: -1", "just words", "- 3"):
        assert recorded_qos({"offered_qos_profiles": text}) is None, text
    assert recorded_qos({}) is None
