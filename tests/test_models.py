"""The pure models, without ROS: delay queues, the brain's lift, plant options, eq. 8."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fad_control.controller import AugmentingController
from fad_human_model.arm import ArmModel
from fad_human_model.delay_queue import DelayQueue
from fad_core.trajectory import (MinimumJerkLift, equilibrium_angles, last_second,
                                 steady_force)
from fad_core.tick import HoldDiscretization
from fad_plant_sim.plant import PlantModel


def test_delay_queue_reads_whole_and_fractional_ticks():
    queue = DelayQueue(0.0, DelayQueue.capacity_for(0.0035, 0.001))
    for value in range(1, 8):
        queue.push(float(value))  # newest is 7
    assert queue.read(0.0) == 7.0 and queue.read(-0.5) == 7.0  # never newer than the newest
    assert queue.read(3.0) == 4.0
    assert queue.read(0.04 / 0.001 - 37.0) == 4.0  # 0.04/0.001 = 40.000000000000007
    assert_allclose(queue.read(2.25), 0.75 * 5.0 + 0.25 * 4.0)
    queue.ensure_capacity(20)  # growing keeps the history
    assert queue.read(3.0) == 4.0 and queue.sample(19) == queue.sample(5)


def test_minimum_jerk_lift_shape():
    lift = MinimumJerkLift(1.0, 2.0, 0.5, 2.0)
    assert lift(0.0) == (1.0, 0.0) and lift(3.0) == (2.0, 0.0)
    assert_allclose(lift(1.5), (1.5, 1.875 * 0.5))  # midpoint, peak rate 15/8 span/T
    t = np.linspace(0.5, 2.5, 2001)
    values = np.array([lift(x)[0] for x in t])
    assert_allclose(np.gradient(values, t)[1:-1], [lift(x)[1] for x in t[1:-1]], atol=1e-5)


def test_equilibrium_is_at_rest(paper):
    """Started at the static equilibrium, the arm and plant do not move."""
    for height in (0.0, 0.2):
        theta_h, theta_vd = equilibrium_angles(paper, height)
        force = steady_force(paper, height)
        J_acc = (-paper["K"] * theta_h + paper["K"] * ((1 + paper["Gp"]) * theta_vd
                 - paper["Gp"] * theta_h) - paper["la"] * force)
        assert abs(J_acc) < 1e-12
        assert_allclose(paper["E"] * (paper["la"] * theta_h - height), force)
    p = {**paper, "lift_height": 0.0}
    arm, plant = ArmModel(p), PlantModel(p)
    controller = AugmentingController.from_params(p)
    for _ in range(200):
        sample = plant.state()
        state = arm.step(sample.force_sensor)
        plant.step(controller.motor_force(sample.force_sensor, sample.y_e, sample.v_e), state.y_h)
    assert abs(plant.state().y_e) < 1e-12 and abs(arm.state().omega) < 1e-12


def test_hold_discretisation_is_exact_for_a_ramp():
    A = np.array([[0.0, 1.0], [-4.0, -0.4]])
    B = np.array([[0.0], [1.0]])
    hold = HoldDiscretization.of(A, B, 0.01)
    x = hold.step((0.1, 0.0, 0.0, 2.0))  # x0, then the input at the tick's two ends
    from scipy.integrate import solve_ivp
    exact = solve_ivp(lambda t, y: A @ y + B[:, 0] * (200.0 * t), (0, 0.01), [0.1, 0.0],
                      rtol=1e-12, atol=1e-14).y[:, -1]
    assert_allclose(x, exact, atol=1e-12)


def test_controller_is_eq_8(paper):
    controller = AugmentingController.from_params(paper)
    assert_allclose(controller.motor_force(2.0, 0.1, 0.3), 124 * 2.0 - 65 * 0.3 - 45 * 0.1)
    lead = AugmentingController(125.0, 0.0, 0.0, zoh_lead=0.5)
    lead.motor_force(2.0, 0.0, 0.0)
    assert_allclose(lead.motor_force(3.0, 0.0, 0.0), 124 * (3.0 + 0.5 * 1.0))


def test_the_hand_derived_carriage_row_is_the_controllers_law(paper):
    """characteristic.state_space writes eq. 8 out by hand on purpose: its carriage row
    must be M ye'' = F_e + F_A - Kf ye' with F_A from the one definition of the law."""
    from fad_analysis.theory.characteristic import state_space
    from fad_control.controller import augmenting_force
    A0 = state_space(paper)[0]
    p = paper

    def carriage_force(theta, omega, y_e, v_e):  # linear: its value at a unit state is its row
        f_e = p["E"] * (p["la"] * theta - y_e)
        f_a = augmenting_force(p["KA"], p["Kd"], p["Kp"], 0.0, f_e, f_e, y_e, v_e)
        return (f_e + f_a - p["Kf"] * v_e) / p["M"]
    assert_allclose(A0[3], [carriage_force(*row) for row in np.eye(4)], rtol=1e-12)


@pytest.mark.parametrize("option,check", [
    ({"motor_force_limit": 100.0}, lambda s: abs(s.motor_force) <= 100.0),
    ({"end_stops": True, "travel_max": 0.01}, lambda s: s.y_e <= 0.01),
])
def test_plant_options(paper, option, check):
    plant = PlantModel({**paper, **option})
    for _ in range(500):
        state = plant.step(1e4, plant.y_h)  # a huge upward push
        assert check(state)


def test_disturbance_pulse_moves_the_carriage(paper):
    quiet = PlantModel(paper)
    pushed = PlantModel({**paper, "pulse_force": 50.0, "pulse_start": 0.0,
                         "pulse_duration": 0.01})
    for plant in (quiet, pushed):
        for _ in range(20):
            plant.step(plant.applied, plant.y_h)
    assert abs(quiet.state().y_e) < 1e-15  # at rest but for rounding
    assert_allclose(pushed.state().y_e, 0.5 * 50 / 23.4 * 0.01**2 + 50 / 23.4 * 0.01 * 0.01,
                    rtol=0.05)


def test_the_last_second_is_1000_samples_at_1_khz_or_all_of_a_shorter_run():
    stamps = np.arange(3000) * 1_000_000
    assert last_second(stamps).sum() == 1000 and last_second(stamps)[-1000:].all()
    assert last_second(stamps[:400]).all() and last_second(np.array([], dtype=np.int64)).size == 0
