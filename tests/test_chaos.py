"""The chaos bench's schedule and its verdicts (bench/chaos.py; its tables are in
BENCHMARKS.md): the same seed draws the same faults, and each verdict follows from what
the graph said. A short storm on a real graph is in the slow tier."""

import json
import subprocess
import sys

import numpy as np
import pytest

from graph_support import ROOT, isolated_env

sys.path.insert(0, str(ROOT / "bench"))
import chaos  # noqa: E402

STOP = {"kind": "stop_node", "at": 3.0, "node": "fad_controller", "seconds": 0.4}
NAMED = ("error: fad_plant reported a fault: safe state: nothing on "
         "/fad/controller/motor_force for 21 ms (from publisher fad_controller: stopped)")


def test_the_same_seed_draws_the_same_storm():
    def storm(seed):
        rng = np.random.default_rng(seed)
        return [chaos.draw(rng, chaos.KINDS) for _ in range(20)]
    assert storm(31) == storm(31) and storm(31) != storm(32)
    faults = storm(31)
    assert {f["kind"] for f in faults} <= set(chaos.KINDS)
    for fault in faults:
        if "seconds" in fault:
            low, high = (0.5, 10.0) if fault["kind"] == "stop_recorder" else (0.05, 3.0)
            assert low <= fault["seconds"] <= high, fault


def test_a_stopped_node_is_judged_by_the_name_the_graph_gave():
    assert chaos.verdict(STOP, "realtime", {"code": 1, "said": NAMED}) == "true"
    blamed_human = NAMED.replace("/fad/controller/motor_force", "/fad/human/joint_states") \
        .replace("publisher fad_controller", "publisher fad_human")
    assert chaos.verdict(STOP, "realtime", {"code": 1, "said": blamed_human}) == \
        "wrong culprit"
    assert chaos.verdict(STOP, "realtime", {"code": 130, "said": ""}) == "not reported"
    # lockstep waits for a stopped node: a fault there is a false alarm
    assert chaos.verdict(STOP, "lockstep", {"code": 130, "said": ""}) == "true"
    assert chaos.verdict(STOP, "lockstep", {"code": 1, "said": NAMED}) == "false alarm"


def test_a_stall_may_trip_only_as_a_starvation_and_a_bad_value_must_be_refused():
    stall = {"kind": "stall_graph", "at": 3.0, "seconds": 1.0}
    assert chaos.verdict(stall, "realtime", {"code": 130, "said": ""}) == "true"
    assert chaos.verdict(stall, "realtime", {"code": 1, "said": NAMED}) == "false alarm"
    assert chaos.verdict(stall, "realtime", {"code": 1, "said": NAMED + "; this node was "
                                             "itself starved for 1000 ms"}) == "true"
    bad = {"kind": "param_bad", "at": 3.0}
    refused = {"successful": False, "reason": "parameter 'KA' must be a number > 0"}
    assert chaos.verdict(bad, "realtime", {"code": 130, "said": "", "answer": refused}) \
        == "true"
    assert chaos.verdict(bad, "realtime", {"code": 130, "said": "", "answer": {
        "successful": True, "reason": ""}}) == "refusal missing"
    # a retune that trips the device hurts it, whatever the safe state says of the cause
    assert chaos.verdict(bad, "realtime", {"code": 1, "said": NAMED, "answer": refused}) \
        == "loop hurt"
    assert chaos.verdict(bad, "realtime", {"code": 1, "answer": refused, "said": NAMED +
                                           "; this node was itself starved"}) == "loop hurt"


def test_a_recorder_fault_must_cost_the_loop_nothing():
    stop = {"kind": "stop_recorder", "at": 3.0, "seconds": 1.0}
    starved = NAMED + "; this node was itself starved for 12 ms"
    assert chaos.verdict(stop, "realtime", {"code": 1, "said": starved}) == "loop hurt"
    assert chaos.verdict(stop, "realtime", {"code": 130, "said": "", "skipped_ticks": 117}) \
        == "loop hurt"
    assert chaos.verdict(stop, "realtime", {"code": 130, "said": ""}) == "true"
    kill = {"kind": "kill_recorder", "at": 3.0}
    warned = "warning: recording failed: fad_analysis was killed by SIGKILL"
    assert chaos.verdict(kill, "realtime", {"code": 130, "said": warned}) == "true"
    assert chaos.verdict(kill, "realtime", {"code": 130, "said": ""}) == "not reported"
    # lockstep ends the run at once, exit 1: the recording's fault, not the loop's
    assert chaos.verdict(kill, "lockstep", {"code": 1, "said": "error: " + warned[9:]}) \
        == "true"
    # a retune that ends the run, whatever else the setter saw, hurt the loop
    storm = {"kind": "param_storm", "at": 3.0}
    assert chaos.verdict(storm, "lockstep", {"code": 1, "said": NAMED}) == "loop hurt"


def test_a_fault_never_injected_is_counted_as_not_run():
    assert chaos.verdict(STOP, "realtime", {"not_run": "the loop never ran"}) == "not run"


def test_our_own_interruption_is_not_what_the_graph_said():
    assert chaos.said("error: interrupted: nodes stopped\n") == ""
    assert chaos.said("info\nerror: fad_human was killed by SIGKILL\n") == \
        "error: fad_human was killed by SIGKILL"


@pytest.mark.slow
@pytest.mark.wall
def test_a_short_realtime_storm_is_reported_true():
    """Three faults of the kinds every run so far reported true (BENCHMARKS.md)."""
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "chaos.py"), "--faults", "3",
                          "--seed", "5", "--kinds", "stop_node,kill_node,param_bad",
                          "--json"], capture_output=True, text=True, timeout=900, cwd=ROOT,
                         env=isolated_env())
    assert out.returncode == 0, out.stderr[-2000:]
    results = json.loads(out.stdout.strip().splitlines()[-1])["results"]
    assert len(results) == 3
    assert all(r["verdict"] == "true" for r in results), results
