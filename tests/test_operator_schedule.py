"""An operator who changes during a run: the schedule, the arm that follows it, and the
shipped scenarios' growth against the sampled analysis of the operator they end with."""

import math

import numpy as np
import pytest

from fad_analysis.theory import sampled
from fad_analysis.theory.gain_bands import gain_bands
from fad_analysis.theory.scheme import run_scheme
from fad_core.operator_schedule import operator_at, parse_schedule
from fad_human_model.arm import ArmModel
from fad_msgs_py.params import ParamError, defaults, resolve
from fad_msgs_py.scenarios import describe, load_scenario


def test_a_schedule_steps_and_ramps_from_the_values_in_force():
    base = defaults()
    changes = parse_schedule("2 4 Gp=3 K=6; 6 0 Gp=1; 10 2 d1=0.08")
    assert operator_at(base, changes, 1.999)["Gp"] == 2.0
    at = operator_at(base, changes, 3.0)  # a quarter of the ramp
    assert at["Gp"] == pytest.approx(2.25) and at["K"] == pytest.approx(4.5)
    assert at["Gv"] == base["Gv"] and at["d1"] == base["d1"]
    assert operator_at(base, changes, 6.0)["Gp"] == 1.0 and operator_at(base, changes, 7)["K"] == 6
    assert operator_at(base, changes, 11.0)["d1"] == pytest.approx(0.06)
    assert operator_at(base, changes, 1e9)["d1"] == 0.08


@pytest.mark.parametrize("text, words", [
    ("2 1 Gp=-1", "change 1: parameter 'Gp' must be a number >= 0"),
    ("2 1 KA=3", "'KA=3' must be NAME=VALUE with NAME one of J, B, K, Gp, Gv, d1, d2"),
    ("2 x Gp=3", "AT and RAMP must be numbers of seconds"),
    ("2 1", "must be 'AT RAMP NAME=VALUE ...'"),
    ("2 4 Gp=3; 5 1 K=5", "change 2 begins at 5 s, before change 1 has ended"),
    ("2 1 Gp=3 Gp=4", "change 1 sets Gp twice"),
    ("2 1 d2=9", "change 1: parameter 'd2' must be a number >= 0 and <= 5"),
])
def test_a_bad_schedule_is_refused_in_one_line_naming_the_change(text, words):
    with pytest.raises(ParamError) as caught:
        resolve(assignments=[f"operator_schedule={text}"])
    message = str(caught.value)
    assert message.startswith("parameter 'operator_schedule': ") and words in message, message
    assert "\n" not in message


@pytest.mark.parametrize("schedule", ["0.3 0.2 Gp=3 K=5 d1=0.05; 0.6 0 Gv=0.5",
                                      "0.2 0 Gp=3; 0.2 0 K=5; 0.2 0.1 Gv=0.4; 0.5 0 d2=0.03"])
def test_the_arm_holds_each_ticks_values_as_an_arm_retuned_by_hand(schedule):
    """The arm with a schedule (a ramp and a step; three steps at one time, then a ramp)
    against an arm without one whose parameters are set before each tick to the
    schedule's values at that tick (through `retune`, the runtime path): the same states,
    bit for bit. (No delay grows past its start: a queue grown at runtime has no older
    history to give, where the scheduled arm's was sized for the schedule.)"""
    p = {**defaults(), "operator_schedule": schedule}
    scheduled = ArmModel(p)
    changes = parse_schedule(p["operator_schedule"])
    by_hand = ArmModel({**p, "operator_schedule": ""})
    for k in range(1000):
        force = 1.9 + 0.5 * math.sin(0.01 * k)
        wanted = {**p, "operator_schedule": "", **operator_at(p, changes, k * 1e-3)}
        if any(wanted[n] != by_hand.params[n] for change in changes for n in change.values):
            by_hand.retune(wanted, by_hand.trajectory)
        assert scheduled.step(force) == by_hand.step(force), k


def test_a_set_during_the_run_wins_and_later_changes_still_come():
    """Retuned at 1 s: the parameter set takes effect, the others stay as the schedule had
    them (not the values given at the start), the change at 0.5 s is spent and the one at
    2 s still comes."""
    p = {**defaults(), "operator_schedule": "0.5 0 Gp=3 K=6; 2 0 Gv=0.5"}
    arm = ArmModel(p)
    for _ in range(1000):
        arm.step(1.9)
    assert arm.operator["Gp"] == 3.0 and arm.operator["K"] == 6.0
    arm.retune({**p, "B": 1.2}, arm.trajectory)
    assert arm.operator["B"] == 1.2 and arm.operator["Gp"] == 3.0 and arm.operator["K"] == 6.0
    for _ in range(1001):
        arm.step(1.9)
    assert arm.operator["Gv"] == 0.5 and arm.operator["Gp"] == 3.0


def envelope_growth(force: np.ndarray, start_s: float, end_s: float) -> float:
    """Growth rate (1/s) of the force's oscillation: the slope of log(peak-to-peak) of
    each second from start_s to end_s, least squares."""
    seconds = np.arange(start_s, end_s)
    ptp = [np.ptp(force[int(s * 1000):int(s * 1000) + 1000]) for s in seconds]
    return float(np.polyfit(seconds, np.log(ptp), 1)[0])


@pytest.mark.parametrize("name, window", [("cocontraction", (15, 19)),
                                          ("operator_swap", (18, 29))])
def test_a_shipped_change_grows_as_the_sampled_loop_of_the_operator_it_ends_with(name, window):
    """The scheme of the scenario (the graph equals it: test_graph_lockstep), its force's
    envelope after the pulse against the growth rate of the sampled loop with the operator
    after the change (eigenvalues): within 2 %; and the numbers its description gives."""
    p = {**defaults(), **load_scenario(name)}
    changes = parse_schedule(p["operator_schedule"])
    after = {**p, **operator_at(p, changes, 1e9)}
    predicted = sampled.sampled_stability(after, 1000.0, after["d1"], after["d2"])
    run = run_scheme(p, window[1] + 1.0)
    assert envelope_growth(run.force_sensor, *window) == pytest.approx(
        predicted.growth_rate, rel=0.02)
    before = sampled.sampled_stability(p, 1000.0, p["d1"], p["d2"])
    (low, high), = gain_bands(after, 1000.0, after["d1"], after["d2"])
    text = describe(name)
    for number in (f"{before.growth_rate:+.3f}"[1:], f"{predicted.growth_rate:+.3f}",
                   f"K_A {low:.4g} to {high:.4g}", f"{predicted.dominant_frequency_hz:.1f} Hz"):
        assert number in text, (number, text)


def test_the_co_contraction_loses_its_margin_where_its_description_says():
    p = {**defaults(), **load_scenario("cocontraction")}
    changes = parse_schedule(p["operator_schedule"])

    def growth(t):
        q = {**p, **operator_at(p, changes, t)}
        return sampled.growth_rate(q, 1000.0, q["d1"], q["d2"])
    assert growth(10.45) < 0.0 < growth(10.55) and "crossing 0 at 10.5 s" in describe(
        "cocontraction")


def test_the_live_margins_follow_the_operator_the_human_reports():
    """A schedule moves the operator without a parameter event: the analysis node takes it
    from the human's health (OPERATOR_IN_FORCE) and recomputes with it; the same operator,
    another node's report or bytes it cannot read change nothing."""
    import json
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from fad_core.operator_schedule import OPERATOR
    from fad_msgs_py.names import HEALTH_SUFFIX, NODE_NAMES, OPERATOR_IN_FORCE
    from fad_ros.ros_params import operator_in_force

    def health(node, told):
        return DiagnosticArray(status=[DiagnosticStatus(
            name=NODE_NAMES[node] + HEALTH_SUFFIX,
            values=[KeyValue(key=OPERATOR_IN_FORCE, value=told)])])
    p = defaults()
    stiff = {**{name: p[name] for name in OPERATOR}, "Gp": 3.2, "Gv": 0.7, "K": 6.5, "B": 1.6}
    followed = operator_in_force(health("human", json.dumps(stiff)), p)
    assert followed == {**p, **stiff}
    assert operator_in_force(health("human", json.dumps(stiff)), followed) is None
    assert operator_in_force(health("plant", json.dumps(stiff)), p) is None
    assert operator_in_force(health("human", "{not json"), p) is None
    assert operator_in_force(health("human", json.dumps({**stiff, "K": -1.0})), p) is None
