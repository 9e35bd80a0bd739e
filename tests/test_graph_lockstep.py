"""The node graph in lockstep: the paper lift, determinism, and agreement with the equations."""

import numpy as np
import pytest

from fad_analysis.theory.scheme import run_scheme
from fad_core.trajectory import steady_force
from fad_msgs_py.params import defaults
from fad_msgs_py.scenarios import load_scenario
from graph_support import launch_json
from reference_dde import solve_reference

DURATION = 6.0  # the lift ends at 2.5 s; y_e is within 3e-8 of its target by 6 s
SCHEDULE = "3.5 1 Gp=2.5 K=4.5 d1=0.045; 5 0 Gv=0.35"  # a ramp, then a step
EXPERIMENT = ("--set", "perturb_rms=20", "--set", "perturb_start=3", "--set",
              "perturb_period=2", "--set", "noise_force=0.05", "--set", "noise_position=1e-5",
              "--set", "noise_velocity=1e-4", "--set", f"operator_schedule={SCHEDULE}")


@pytest.fixture(scope="module")
def paper_params():
    return {**defaults(), **load_scenario("paper"), "duration": DURATION}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lockstep")
    out = {}
    # the composed run also perturbs the carriage and adds sensor noise, as the `identify`
    # scenario does: the graph must publish exactly what the scheme computes for both
    for name, extra in (("separate", []), ("composed", ["--compose", *EXPERIMENT])):
        path = folder / f"{name}.npz"
        summary = launch_json("--scenario", "paper", "--duration", str(DURATION),
                              "--series", str(path), *extra)
        out[name] = (summary, dict(np.load(path)))
    return out


def test_every_tick_arrives_once_in_order(runs):
    summary, series = runs["separate"]
    ticks = int(DURATION * 1000)
    assert set(summary["messages"].values()) == {ticks}
    for key, stamps in series.items():
        if key.endswith("_stamp_ns"):
            assert np.array_equal(stamps, np.arange(ticks) * 1_000_000), key


def test_paper_lift_reaches_target_with_about_two_newtons(runs, paper_params):
    summary, series = runs["separate"]
    y_e = series["fad_plant_joint_states"][:, 0]
    force = series["fad_plant_force_sensor"]
    assert abs(y_e[-1] - paper_params["lift_height"]) < 0.005 * paper_params["lift_height"]
    expected = steady_force(paper_params, y_e[-1])  # (W + Kp y_e) / KA
    assert abs(np.mean(force[-1000:]) - expected) < 0.01 * expected
    assert 1.8 < expected < 2.0  # the paper's "about 2 N" for 24 kg
    assert abs(summary["steady_force"] - expected) < 0.01 * expected


def test_the_composed_experiment_equals_its_scheme_exactly(runs, paper_params):
    """Separate processes and one composed process each equal their per-tick scheme bit for
    bit: the composed run with the multisine and the sensor noise, tick-indexed draws, and
    an operator who changes (a ramp of three parameters, a delay among them, and a step)."""
    _, series = runs["composed"]
    experiment = {**paper_params, "perturb_rms": 20.0, "perturb_start": 3.0,
                  "perturb_period": 2.0, "noise_force": 0.05, "noise_position": 1e-5,
                  "noise_velocity": 1e-4, "operator_schedule": SCHEDULE}
    scheme = run_scheme(experiment)
    n = int(DURATION * 1000)
    assert np.array_equal(series["fad_plant_joint_states"][:, 0], scheme.y_e[:n])
    assert np.array_equal(series["fad_plant_joint_states"][:, 1], scheme.v_e[:n])
    assert np.array_equal(series["fad_plant_force_sensor"], scheme.force_sensor[:n])
    assert np.array_equal(series["fad_controller_motor_force"], scheme.motor_force[:n])
    assert np.array_equal(series["fad_human_joint_states"][:, 0], scheme.theta_h[:n])
    # and the experiment is in the data: noise on the sensor, the multisine after 3 s
    clean = run_scheme(paper_params)
    assert 0.02 < np.std(scheme.force_sensor[:2900] - clean.force_sensor[:2900]) < 0.08
    assert np.ptp(scheme.y_e[3000:n] - clean.y_e[3000:n]) > 1e-4
    unchanged = run_scheme({**experiment, "operator_schedule": ""})
    assert np.array_equal(scheme.theta_h[:3501], unchanged.theta_h[:3501])  # from 3.5 s on
    assert not np.array_equal(scheme.theta_h[:3600], unchanged.theta_h[:3600])


def test_graph_equals_the_single_process_scheme_exactly(runs, paper_params):
    _, series = runs["separate"]
    scheme = run_scheme(paper_params)
    n = int(DURATION * 1000)
    assert np.array_equal(series["fad_plant_joint_states"][:, 0], scheme.y_e[:n])
    assert np.array_equal(series["fad_plant_force_sensor"], scheme.force_sensor[:n])
    assert np.array_equal(series["fad_controller_motor_force"], scheme.motor_force[:n])
    assert np.array_equal(series["fad_human_joint_states"][:, 0], scheme.theta_h[:n])


def test_graph_follows_the_delay_equations(runs, paper_params):
    _, series = runs["separate"]
    y_e = series["fad_plant_joint_states"][:, 0]
    t = np.arange(y_e.size) * 1e-3
    reference = solve_reference(paper_params, DURATION, t)[:, 2]
    rms = np.sqrt(np.mean((y_e - reference) ** 2))
    assert rms < 0.01 * paper_params["lift_height"]
    # the graph's error is that of its 1 kHz holds: far below the 1 % bound, but not zero
    assert rms > 1e-7
