"""The fault-handling models, without a graph: input checks, the safe hold, the command
source, the divergence guard, and the message builders that refuse NaN."""

import math
from collections import deque

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from fad_core.fail_safe import FailSafe
from fad_human_model.arm import ArmModel
from fad_msgs_py.conversions import NonFiniteValue, force_msg, plant_state_msg
from fad_ros.inputs import InputCheck, StaleInputs
from fad_msgs_py.params import defaults
from fad_plant_sim.command_source import CommandSource
from fad_plant_sim.plant import Diverged, PlantModel

P = defaults()
W = P["M"] * P["g"]


def wrench(value):
    msg = WrenchStamped()
    msg.wrench.force.z = value
    return msg


def test_input_check_refuses_nan_absurd_and_malformed_and_counts_them():
    check = InputCheck(P)
    assert check.force("/f", serialize_message(wrench(2.0))) == (0, 2.0)
    for bad, kind in ((math.nan, "non-finite"), (math.inf, "non-finite"),
                      (-2e9, "out-of-range")):
        assert check.force("/f", serialize_message(wrench(bad))) == (0, None)
        assert check.last_kind == f"{kind} force on /f", check.last_reason
    no_hand = JointState(name=["arm"], position=[0.0])
    assert check.hand_position("/h", serialize_message(no_hand)) == (0, None)
    carriage = JointState(name=["carriage"], position=[0.1], velocity=[1e6])
    assert check.plant_state("/p", serialize_message(carriage)) == (0, None)
    carriage.velocity = [0.2]
    assert check.plant_state("/p", serialize_message(carriage)) == (0, (0.1, 0.2))
    assert dict(check.rejected) == {"/f": 3, "/h": 1, "/p": 1}
    assert check.read == 7  # every sample read counted once, refused or not
    assert "velocity" in check.last_reason and "/p" in check.last_reason


def test_safe_hold_ramps_without_a_step_to_gravity_compensation_damping_and_stiffness():
    safe = FailSafe(P)
    safe.trip("test", last_command=100.0, now=10.0, position=0.2)
    t = np.linspace(10.0, 10.0 + 2 * P["safe_ramp"], 2001)
    command = np.array([safe.command(x, 0.21, 0.1) for x in t])
    assert command[0] == pytest.approx(100.0)  # continuous at the trip
    hold = W - P["safe_damping"] * 0.1 - P["safe_stiffness"] * 0.01
    assert command[-1] == pytest.approx(hold)
    slope = np.diff(command) / np.diff(t)
    assert abs(slope[0]) < 0.01 * abs(slope).max() and abs(slope[-1]) < 1e-9  # smoothstep
    # the steepest slope of a smoothstep is 1.5 x the straight ramp's
    assert abs(slope).max() == pytest.approx(1.5 * abs(hold - 100.0) / P["safe_ramp"],
                                             rel=1e-3)
    assert not safe.trip("second", 0.0, 11.0, 0.5) and safe.reason == "test"  # latched
    assert safe.held_position == 0.2


def held_run(params, start_position=0.1, start_speed=0.3, seconds=10.0):
    """Plant and arm models coupled tick by tick, the drive in the safe state from a moving
    start (mid-lift, moving up); the series of (y_e, y_e', F_e) after each tick."""
    plant, arm = PlantModel(params), ArmModel(params)
    plant.x = np.array([start_position, start_speed])
    safe = FailSafe(params)
    safe.trip("test", last_command=plant.applied, now=0.0, position=start_position)
    series = []
    hands = deque([plant.y_h] * params["pipeline"])  # the pipeline's hand positions in flight
    for k in range(int(seconds / plant.h)):
        hands.append(arm.step(plant.force_sensor()).y_h)
        state = plant.step(safe.command(k * plant.h, *plant.x), hands.popleft())
        series.append((state.y_e, state.v_e, state.force_sensor))
    return plant, np.array(series)


def test_safe_hold_starts_and_stays_within_the_device_force_limit():
    """A divergent last command (K_A = 1e5: -7.3e7 N) or a runaway carriage's damping does
    not become the drive's command: both are held to max_force; a NaN starts from W."""
    limit = P["max_force"]
    safe = FailSafe(P)
    safe.trip("test", -7.3e7, 0.0, -0.9)
    assert safe.command(0.0, -0.9, 0.0) == -limit  # the ramp starts at the limit
    assert abs(safe.command(0.5 * P["safe_ramp"], -0.9, -1e4)) <= limit
    assert safe.command(10.0, -0.9, -1e4) == limit  # the damping of -1e4 m/s, held to it
    assert safe.command(10.0, -0.9, 0.0) == pytest.approx(P["M"] * P["g"])  # at rest: W
    other = FailSafe(P)
    other.trip("test", float("nan"), 0.0, 0.0)
    assert other.command(0.0, 0.0, 0.0) == pytest.approx(P["M"] * P["g"])


def test_safe_hold_keeps_the_carriage_where_it_was_with_the_arm_pushing_on_it():
    plant, series = held_run(P)
    assert np.all(np.isfinite(series))
    assert np.abs(series[-1000:, 1]).max() < 0.01 * 0.3  # at rest, to 1 % of the start speed
    assert abs(plant.state().total_force) < 0.02 * W
    # held at the trip point, give or take the arm's push over the hold's stiffness
    push = np.abs(series[-1000:, 2]).max()
    assert np.abs(series[-1000:, 0] - 0.1).max() <= 1.01 * push / P["safe_stiffness"]
    # without the stiffness the same push drifts the carriage (the defect it mends)
    _, drifting = held_run({**P, "safe_stiffness": 0.0})
    assert abs(drifting[-1, 0] - 0.1) > 10 * abs(series[-1, 0] - 0.1)


@pytest.mark.parametrize("delay", [0.04, 0.06])
def test_safe_hold_moves_at_the_rate_the_analysis_gives_for_its_equivalent_gains(delay):
    """The hold is eq. 8 with K_A = 1, Kd = B_s, Kp = K_s: the models' own run (one method)
    decays, or grows, at the rate the sampled-loop analysis gives for those gains (another).
    The paper's 40 ms reflexes are held (-2.947 1/s); at 60 ms the human's reflex loop
    against the held load is itself unstable (+0.454 1/s), and the margins say so."""
    from fad_analysis.theory.identify import dominant_mode
    from fad_analysis.theory.margins import margins, safe_hold

    params = {**P, "d1": delay, "d2": delay}
    predicted = safe_hold(params)
    assert predicted.stable == (delay < 0.05)
    assert margins(params)["safe_hold_stable"] == predicted.stable
    still = {**params, "lift_start": 100.0}  # the brain's command constant: a free response
    _, series = held_run(still, seconds=4.0)
    after_ramp = int(2 * P["safe_ramp"] * P["rate"])  # the hold is time-invariant from here
    mode = dominant_mode(series[after_ramp:, 2], 1.0 / P["rate"])
    assert mode.growth_rate == pytest.approx(predicted.growth_rate, rel=1e-4)
    assert mode.frequency_hz == pytest.approx(predicted.dominant_frequency_hz, rel=1e-4)


def test_stale_inputs_are_named_with_their_age():
    stale = StaleInputs(0.02)
    stale.arrived("/a", 1.0)
    stale.sources["/a"] = "publisher x"
    assert stale.stale(1.01) == []
    (topic, age), = stale.stale(1.05)
    assert topic == "/a" and age == pytest.approx(0.05)
    described = stale.describe(stale.stale(1.05), 1.05)
    assert "50 ms" in described and "publisher x" in described
    assert "starved" not in described  # only the peer is silent


def test_a_silence_right_after_our_own_starvation_says_so():
    stale = StaleInputs(0.02)
    stale.arrived("/a", 1.0)
    stale.starved_for(1.5, 2.5)  # our own checks 1.5 s apart: the peer's age restarts
    assert stale.stale(2.51) == []
    described = stale.describe(stale.stale(2.6), 2.6)
    assert "nothing on /a for 100 ms" in described
    assert "itself starved for 1500 ms until 100 ms before" in described
    # long after it, a silence is the peer's alone
    assert "starved" not in stale.describe(stale.stale(10.0), 10.0)


def test_an_answer_is_silent_only_while_it_owes_one():
    # the plant publishes states; the human answers them; then the plant itself stops
    # publishing for 2 s (stuck in its writer): the human owes nothing and is not blamed
    stale = StaleInputs(0.02, answers=("/hand",))
    stale.arrived("/hand", 1.0)
    stale.arrived("/sensor", 1.0)  # not an answer: its age runs from its arrival
    assert [topic for topic, _ in stale.stale(3.0)] == ["/sensor"]
    # publishing again: from the first state on the hand owes its answer
    stale.sent(3.0)
    stale.sent(3.001)
    assert stale.stale(3.015) == [("/sensor", pytest.approx(2.015))]
    (topic, age), = [entry for entry in stale.stale(3.05) if entry[0] == "/hand"]
    assert age == pytest.approx(0.05)
    described = stale.describe([(topic, age)], 3.05)
    assert "nothing on /hand for 50 ms" in described and "2 of our states unanswered" in described
    # an answer clears the debt, even one to an older state (a peer catching up)
    stale.arrived("/hand", 3.06)
    assert all(topic != "/hand" for topic, _ in stale.stale(10.0))


def test_our_own_starvation_moves_what_an_answer_owes():
    stale = StaleInputs(0.02, answers=("/hand",))
    stale.arrived("/hand", 1.0)
    stale.sent(1.001)
    stale.starved_for(1.5, 2.5)  # the debt restarts after our own stall
    assert stale.stale(2.51) == []
    (topic, age), = stale.stale(2.6)
    assert topic == "/hand" and age == pytest.approx(0.099)


class Endpoint:
    def __init__(self, name, gid):
        self.node_name, self.node_namespace, self.endpoint_gid = name, "/", [gid] * 16


def test_command_source_trusts_the_first_controller_and_refuses_anyone_else():
    source = CommandSource("fad_controller", "/cmd")
    assert source.check([]) == ""
    assert source.check([Endpoint("_NODE_NAME_UNKNOWN_", 1)]) == ""  # not named yet: wait
    assert source.check([Endpoint("fad_controller", 1)]) == ""
    refused = source.check([Endpoint("fad_controller", 1), Endpoint("intruder", 2)])
    assert "/intruder" in refused and "02.02" in refused
    # a restarted controller is a different writer: refused too
    assert "gid 03" in source.check([Endpoint("fad_controller", 3)])


def test_a_writer_that_matched_and_left_before_the_event_was_taken_is_refused():
    """DDS's matched event counts every writer matched since the start: with one matched
    now but two ever, the second came and went (its samples may still be queued)."""
    source = CommandSource("fad_controller", "/cmd")
    ours = [Endpoint("fad_controller", 1)]
    assert source.matched(1, ours, ever=1) == "" and not source.refused
    refused = source.matched(1, ours, ever=2)
    assert "2 writers have matched on /cmd since the start" in refused and source.refused
    assert "2 writers are matched" in CommandSource("c", "/cmd").matched(2, [], ever=2)


def test_divergence_guard_stops_an_unstable_plant_before_any_nan():
    plant = PlantModel({**P, "max_position": 5.0})
    with pytest.raises(Diverged, match="diverged at t ="):
        for _ in range(100000):
            state = plant.step(1e6, plant.y_h)  # a runaway motor
            assert all(math.isfinite(v) for v in (state.y_e, state.v_e, state.total_force))


def test_message_builders_refuse_non_finite_values():
    with pytest.raises(NonFiniteValue):
        force_msg(None, math.nan, "f")
    with pytest.raises(NonFiniteValue):
        plant_state_msg(None, 0.0, math.inf, 0.0)


def test_the_replayed_hold_is_the_carriage_ode_under_the_smoothstep_hold():
    """`replay_hold` (the plant's exact per-tick hold) against scipy's DOP853 on
    M ye'' + Kf ye' = F_A + E (y_h - ye) - W, tick by tick, F_A written out here: the
    smoothstep from the last command to W - B_s ye' - K_s (ye - y_0), held over the tick,
    the hand ramping linearly. From a carriage moving up at 0.15 m/s (mid-lift), the hand
    pushing 3 N more each second."""
    from scipy.integrate import solve_ivp
    from fad_plant_sim.hold_replay import replay_hold
    M, Kf, E, h = P["M"], P["Kf"], P["E"], 1.0 / P["rate"]
    n = 600
    hand = 0.1 + 2.0 / E + 3.0 / E * np.arange(n) * h  # y_h: F_e = 2 N at the trip, rising
    last_command = 250.0
    y, v = 0.1, 0.15
    expected = [y]
    for j in range(1, n):
        a = min(1.0, (j - 1) * h / P["safe_ramp"])
        blend = a * a * (3 - 2 * a)
        hold = W - P["safe_damping"] * v - P["safe_stiffness"] * (y - 0.1)
        force = (1 - blend) * last_command + blend * hold

        def rhs(t, x, force=force, j=j):
            y_h = hand[j - 1] + (hand[j] - hand[j - 1]) * t / h
            return [x[1], (force + E * (y_h - x[0]) - W - Kf * x[1]) / M]
        y, v = solve_ivp(rhs, (0.0, h), [y, v], method="DOP853", rtol=1e-12,
                         atol=1e-14).y[:, -1]
        expected.append(y)
    # the recorded samples: only the trip state and the hand path enter the replay
    positions = np.full(n, 0.1)
    hand_forces = E * (hand - positions)
    totals = np.full(n, last_command + hand_forces[0] - W)  # F = F_A + F_e - W
    speeds = np.full(n, 0.15)
    replayed = replay_hold(P, positions, speeds, totals, hand_forces)
    assert np.abs(replayed - np.array(expected)).max() < 1e-9
    assert np.abs(replayed - 0.1).max() > 0.01  # it did move: mid-lift, the hold is not a wall
    with pytest.raises(ValueError, match="differ in number"):
        replay_hold(P, positions, speeds[:-1], totals, hand_forces)
