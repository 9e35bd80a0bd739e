"""The analysis node: bags that any ROS 2 tool reads, live margins, and post-hoc reports."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from fad_analysis.bag.report import analyse
from bag_support import assert_clean_logs, diagnostics_stamps
from graph_support import ROOT, launch, launch_json

DURATION = 8.0


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "paper"
    summary = launch_json("--scenario", "paper", "--duration", str(DURATION), "--bag",
                          str(path), "--logs", str(path.parent / "logs"))
    return path, summary


@pytest.fixture(scope="module")
def paper_bag(paper_run):
    return paper_run[0]


def test_the_runner_and_the_bag_report_give_one_human_force(paper_run):
    """The same window, the last second, read by the runner's observer and from the bag:
    the same number (before, the runner averaged min(1 s, a fifth of the run))."""
    path, summary = paper_run
    report = analyse(path)
    assert summary["steady_force_window_s"] == 1.0
    assert summary["steady_force"] == report["steady_force"]


def test_the_stable_bands_of_k_a_reach_the_summary_and_the_live_margins(paper_run):
    """The runner's --json prediction and every live margins report in the bag give the
    bands of `gain_bands` (the two-band operator in-process: test_gain_bands.py)."""
    from fad_analysis.bag.report import read_bag
    from fad_analysis.theory.gain_bands import gain_bands
    from fad_msgs_py.params import defaults
    path, summary = paper_run
    p = defaults()
    truth = [list(band) for band in gain_bands(p, p["rate"], p["d1"], p["d2"])]
    assert summary["prediction"]["stable_KA_bands"] == truth
    live = [values for _, _, values in read_bag(path).margins]
    assert live and all(json.loads(v["stable_KA_bands"]) == truth for v in live), live


@pytest.mark.slow  # load-bound: failed 1 of its first 6 runs, in the parallel tier of CI
def test_the_live_margins_follow_a_scheduled_operator(tmp_path):
    """The operator stiffens 2 s in (a schedule: no parameter event): the live margins
    end with that operator's, as `sampled` and `gain_bands` give them (before, they kept
    the starting operator's to the end). The margins worker runs at nice 19, which a
    lockstep graph on a busy machine can starve until the bag is closed: then the bag's
    last report is still the first operator's (the unit test of `operator_in_force` in
    test_operator_schedule.py holds under any load)."""
    from fad_analysis.bag.report import read_bag
    from fad_analysis.theory.gain_bands import gain_bands
    from fad_analysis.theory.sampled import sampled_stability
    from fad_msgs_py.params import defaults
    stiff = {"Gp": 3.2, "Gv": 0.7, "K": 6.5, "B": 1.6}
    change = "2 0 " + " ".join(f"{name}={value}" for name, value in stiff.items())
    # unstable from then on (+0.805 1/s): 6 s keeps the motor force within its limit
    launch_json("--duration", "6", "--no-analysis", "--bag", str(tmp_path / "stiff"),
                "--set", f"operator_schedule={change}")
    p = {**defaults(), **stiff}
    growth = sampled_stability(p, p["rate"], p["d1"], p["d2"]).growth_rate
    bands = [list(band) for band in gain_bands(p, p["rate"], p["d1"], p["d2"])]
    live = [values for _, _, values in read_bag(tmp_path / "stiff").margins]
    assert json.loads(live[-1]["stable_KA_bands"]) == bands, live[-1]
    assert growth > 0
    assert float(live[-1]["sampled_growth_rate"]) == pytest.approx(growth, rel=1e-9), live[-1]


def test_the_human_reports_the_operator_in_force(paper_bag):
    """The truth a report compares an estimate with (it follows `operator_schedule`)."""
    from rosbags.highlevel import AnyReader
    from fad_core.operator_schedule import OPERATOR
    from fad_msgs_py.names import OPERATOR_IN_FORCE
    from fad_msgs_py.params import defaults
    seen = []
    with AnyReader([paper_bag]) as reader:
        connections = [c for c in reader.connections if c.topic == "/diagnostics"]
        for connection, _, raw in reader.messages(connections=connections):
            for status in reader.deserialize(raw, connection.msgtype).status:
                if status.name == "fad_human: health":
                    seen.append({kv.key: kv.value for kv in status.values}[OPERATOR_IN_FORCE])
    assert seen and all(json.loads(v) == {n: defaults()[n] for n in OPERATOR} for v in seen)


def test_a_lockstep_run_has_one_clock_and_clean_logs(paper_bag):
    stamps = diagnostics_stamps(paper_bag)
    assert len(stamps) >= 4 and all(0.0 <= s <= DURATION for s in stamps), stamps  # sim time
    assert_clean_logs(paper_bag.parent / "logs")
    # and its bag's log time is sim time, so that a player replays it in simulated time,
    # not at the pace this machine recorded it: a stamped message's own stamp (the tick's)
    from fad_analysis.bag.report import bag_messages
    from fad_msgs_py.codec import leading_time
    from fad_msgs_py.topics import TICK_TOPICS
    log_times: dict[str, list[int]] = {}
    for topic, log_time, data in bag_messages(paper_bag, {}, []):
        log_times.setdefault(topic, []).append(log_time)
        if topic in TICK_TOPICS:
            assert log_time == leading_time(data), topic
    for topic in TICK_TOPICS:  # one writer each: in order (/diagnostics has several)
        assert np.all(np.diff(log_times[topic]) >= 0), f"log time went back on {topic}"
    every = np.concatenate([np.array(t) for t in log_times.values()]) * 1e-9
    assert every.min() >= 0.0 and DURATION - 0.01 <= every.max() <= DURATION


def test_bag_is_rosbag2_mcap_that_rosbags_reads(paper_bag):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    info = yaml.safe_load((paper_bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    for entry in info["topics_with_message_count"]:
        assert isinstance(entry["topic_metadata"]["offered_qos_profiles"], list)
    with AnyReader([paper_bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        first = next(reader.messages(connections=[c for c in reader.connections
                                                  if c.topic == "/fad/plant/force_sensor"]))
        msg = reader.deserialize(first[2], first[0].msgtype)
    ticks = int(DURATION * 1000)
    for topic in ("/fad/plant/joint_states", "/fad/plant/force_sensor",
                  "/fad/controller/motor_force", "/fad/human/joint_states", "/clock"):
        assert counts[topic] == ticks, topic  # lockstep: not one message lost
    assert counts["/diagnostics"] >= 1
    assert types["/fad/plant/force_sensor"] == "geometry_msgs/msg/WrenchStamped"
    assert types["/fad/plant/joint_states"] == "sensor_msgs/msg/JointState"
    assert abs(msg.wrench.force.z - 1.836432) < 1e-9  # W / KA at rest


def test_mcap_layout_matches_the_ros2_profile(paper_bag):
    from mcap.reader import make_reader
    with open(next(paper_bag.glob("*.mcap")), "rb") as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == "ros2"
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}


def test_post_hoc_report_of_the_paper_lift(paper_bag, tmp_path):
    result = subprocess.run([sys.executable, "-m", "fad_analysis.cli", "bag", str(paper_bag),
                             "--json", "--report", str(tmp_path / "r.md"), "--plots",
                             str(tmp_path / "plots")], capture_output=True, text=True,
                            cwd=ROOT, timeout=120)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["topics"]["/fad/plant/force_sensor"] == int(DURATION * 1000)
    assert report["problems"] == []  # every tick of every tick topic is in the bag
    assert abs(report["steady_force"] - report["effort"]["expected_N"]) < 0.01 * 1.9
    predicted = report["predicted"]["sampled"]["growth_rate"]
    assert abs(report["identified"]["growth_rate"] - predicted) <= max(0.1 * abs(predicted), 0.05)
    assert report["verdict"]["observed"] == "stable"
    assert (tmp_path / "r.md").read_text().startswith("# Run report")
    assert len(list((tmp_path / "plots").glob("*.png"))) == 3


# One point in the graph, p7: stable in continuous time, unstable as the graph samples it
# (the graph equals the per-tick scheme bit for bit, tests/test_graph_lockstep.py); all
# eight on bags of the scheme in tests/test_verdict.py. p1 was dropped to keep the suite
# under its 10 minutes.
@pytest.mark.slow  # 58 s on a slow day; the verdicts run on scheme bags in test_verdict.py
@pytest.mark.parametrize("point", ["p7"])
def test_fig4_as_a_node_graph_experiment(point, tmp_path):
    """Each recorded run's identified growth matches the sampled-data prediction."""
    path = tmp_path / point
    launch_json("--scenario", f"fig4_{point}", "--duration", str(DURATION), "--bag", str(path),
                "--no-analysis")
    report = analyse(path)
    verdict = report["verdict"]
    sampled = report["predicted"]["sampled"]
    assert verdict["observed"] == verdict["predicted_sampled"], verdict["summary"]
    tolerance = max(0.1 * abs(sampled["growth_rate"]), 0.05)
    assert abs(report["identified"]["growth_rate"] - sampled["growth_rate"]) <= tolerance
    if verdict["predicted_sampled"] != verdict["predicted_continuous"]:
        assert "sampling at 1000 Hz changes the verdict" in verdict["summary"]
    # the same-tick graph is the per-tick scheme bit for bit, as the pipelined one is
    from fad_analysis.bag.report import read_bag
    from fad_analysis.theory.scheme import run_scheme
    from fad_msgs_py.params import defaults
    from fad_msgs_py.scenarios import load_scenario
    data = read_bag(path)
    order = np.argsort(data.stamps["/fad/plant/joint_states"])
    y_e = np.array(data.values["/fad/plant/joint_states"])[order, 0]
    scheme = run_scheme({**defaults(), **load_scenario(f"fig4_{point}"), "duration": DURATION})
    assert np.array_equal(y_e, scheme.y_e[:y_e.size]) and y_e.size == int(DURATION * 1000)


def test_corrupt_and_empty_bags_give_one_line(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + os.urandom(5000))
    for folder, words in ((empty, "no .mcap file"), (junk, "no readable MCAP records"),
                          (tmp_path / "missing", "no bag at")):
        result = subprocess.run([sys.executable, "-m", "fad_analysis.cli", "bag", str(folder)],
                                capture_output=True, text=True, cwd=ROOT, timeout=60)
        assert result.returncode == 2
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and words in lines[0] and "Traceback" not in result.stderr


def test_existing_bag_path_is_refused(tmp_path):
    (tmp_path / "taken").mkdir()
    result = launch("--bag", str(tmp_path / "taken"), "--no-analysis")
    assert result.returncode == 2 and "exists already" in result.stderr


def description_settings(scenario: str) -> tuple[str, ...]:
    """The `--set` options a scenario's description gives, as the runner's arguments."""
    from fad_msgs_py.scenarios import describe
    words = describe(scenario).split()
    return tuple(x for i, w in enumerate(words) if w == "--set" for x in ("--set", words[i + 1]))


@pytest.mark.slow  # a graph run into the end-stops, 8-9 s
def test_fig5_as_shipped_trips_as_its_description_says():
    """Fig. 5 at 1 kHz grows at +543 1/s: the plant refuses the command once it passes
    its 2000 N input limit and holds the load (before, the description promised a run
    bounded by the end-stops, and every run ended so, exit 1)."""
    run = launch("--scenario", "fig5_gv03", "--no-analysis")
    assert run.returncode == 1, run.stderr
    assert "out-of-range force" in run.stderr and "limit 2000" in run.stderr, run.stderr
    assert "max_force=1e12" in description_settings("fig5_gv03")


# Fig. 5's lift grows far past the device's limits (which trip the safe state, above);
# these tests follow it, so they lift the limits out of its way as the description says.
WIDE_LIMITS = description_settings("fig5_gv03")


@pytest.mark.slow  # a graph run into the end-stops
def test_fig5_in_the_graph_diverges_and_the_report_says_why(tmp_path):
    path = tmp_path / "fig5"
    launch_json("--scenario", "fig5_gv03", "--duration", "3", "--bag", str(path), "--no-analysis",
                *WIDE_LIMITS)
    report = analyse(path)
    assert report["predicted"]["continuous"]["stable"]  # Fig. 5b: stable in continuous time
    assert not report["predicted"]["sampled"]["stable"]
    # it needs about 708 kHz (fad-analysis sampled --min-rate --max-rate 2e6, 31 s); the
    # report points there and answers in seconds (before: 80-100 s of search to 2 MHz)
    assert "min_stable_rate_hz" not in report["predicted"]["sampled"]
    assert "grows because of its sampling (`fad-analysis sampled --min-rate`" in \
        report["verdict"]["summary"]
    assert report["verdict"]["observed"] == "unstable"
    assert report["lift"]["final_y_e"] == 0.6  # it diverged into the upper end-stop


@pytest.mark.slow  # a graph run, 25-37 s in CI on a slow day (2026-12-21)
def test_fig5_with_motor_saturation_stays_bounded(tmp_path):
    path = tmp_path / "saturated"
    summary = launch_json("--scenario", "fig5_gv03", "--duration", "3", "--bag", str(path),
                          "--set", "end_stops=false", "--set", "motor_force_limit=300",
                          "--no-analysis", *WIDE_LIMITS)
    assert summary["max_abs_y_e"] < 0.5  # the paper's explanation of its stable prototype


def test_a_reader_that_came_first_does_not_stand_for_the_recorder():
    """A loop node starts when its readers hear it; they are counted, and a subscriber
    that came first (a probe, `ros2 topic echo`) counts too, so the recorder is also looked
    for by name: a run started without it would lose its first samples from the bag."""
    from types import SimpleNamespace
    from fad_ros.graph_node import GraphNode

    def node(readers: list[str], recorders: int = 1):
        infos = [SimpleNamespace(node_name=name) for name in readers]
        return SimpleNamespace(params={"recorders": recorders},
                               get_subscriptions_info_by_topic=lambda topic: infos), \
            SimpleNamespace(get_subscription_count=lambda: len(readers))

    loop = ["fad_human", "fad_controller"]
    for readers, recorders, heard in ((loop + ["fad_jitter_probe"], 1, False),
                                      (loop + ["fad_analysis"], 1, True),
                                      (loop + ["fad_jitter_probe", "fad_analysis"], 1, True),
                                      (loop + ["fad_jitter_probe"], 0, True),
                                      (loop, 0, False)):
        self, publisher = node(readers, recorders)
        assert GraphNode.heard(self, publisher, "/fad/plant/force_sensor", 3) is heard, readers
