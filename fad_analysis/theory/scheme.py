"""The node graph's per-tick scheme in one process: the three models, called as the nodes call them.

Tick k: the plant publishes y_e, y_e', F_e at t_k (as its sensors read them); the human
steps with F_e_k and publishes y_h at t_{k+1}; the controller turns the t_k samples into
F_A_k. With `pipeline` L the plant then steps from t_k to t_{k+1} with the answers to its
state k - L: F_A_{k-L} held, y_h ramping from the hand position answering state k-L-1 to
the one answering k-L (before the first answers: the values at rest). This is the
reference the graph must match bit for bit, and the oracle of the sampled-data analysis.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from fad_control.controller import AugmentingController
from fad_human_model.arm import ArmModel
from fad_plant_sim.plant import PlantModel
from fad_core.tick import period_ns

__all__ = ["SchemeRun", "Loop", "run_scheme"]


@dataclass(frozen=True)
class SchemeRun:
    """Series at ticks 0..n (index = tick)."""

    t: np.ndarray
    y_e: np.ndarray
    v_e: np.ndarray
    force_sensor: np.ndarray
    motor_force: np.ndarray
    theta_h: np.ndarray
    y_h: np.ndarray


class Loop:
    """The three models wired as the graph wires them."""

    def __init__(self, params: Mapping[str, float]):
        self.arm = ArmModel(params)
        self.plant = PlantModel(params, y_h=self.arm.state().y_h)
        self.controller = AugmentingController.from_params(params)
        # answers in flight, oldest first: (F_A, y_h) answering states k-L .. k-1
        self.in_flight = deque([(self.plant.applied, self.plant.y_h)] * int(params["pipeline"]))

    def tick(self) -> tuple[float, float]:
        """One tick; returns (F_e_k, F_A_k)."""
        sample = self.plant.reading()
        arm_next = self.arm.step(sample.force_sensor)
        motor = self.controller.motor_force(sample.force_sensor, sample.y_e, sample.v_e)
        self.in_flight.append((motor, arm_next.y_h))
        self.plant.step(*self.in_flight.popleft())
        return sample.force_sensor, motor


def run_scheme(params: Mapping[str, float], duration: float | None = None,
               each_tick: Callable[[int, Loop, np.ndarray], bool] | None = None) -> SchemeRun:
    """Run the per-tick scheme for `duration` seconds (default: the `duration` parameter).
    `each_tick(k, loop, series)` is called once tick k's samples are in `series` (rows as
    SchemeRun's, columns by tick), before the loop steps; False ends the run there."""
    duration = params["duration"] if duration is None else duration
    h = period_ns(params["rate"]) * 1e-9
    n = int(round(duration / h))
    loop = Loop(params)
    out = np.zeros((7, n + 1))
    for k in range(n + 1):
        plant, arm = loop.plant.reading(), loop.arm.state()
        out[:, k] = (k * h, plant.y_e, plant.v_e, plant.force_sensor, 0.0, arm.theta, arm.y_h)
        if each_tick is not None and not each_tick(k, loop, out):
            n = k
            out = out[:, :k + 1]
            break
        if k < n:
            out[4, k] = loop.tick()[1]
    out[4, n] = out[4, n - 1] if n else 0.0
    return SchemeRun(*out)
