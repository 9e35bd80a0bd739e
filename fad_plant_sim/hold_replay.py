"""Where the safe state should take the carriage after a trip, from a recorded run.

The drive's hold (`fad_core.fail_safe`) from the state at the trip, through the carriage
model of eqs. 1, 2 and 5, with the hand's recorded path as the input (the person is not
the device: how they push is what the run recorded). The hand position comes from the
plant's own samples, y_h = y_e + F_e / E, and the last command before the trip from the
trip state's total force, F_A = F - F_e + W (eq. 2, no disturbance pulse).

With the run's parameters this is the drift the hold permits for that push; a graph that
held the carriage otherwise did not apply the safe state it reports. Pure numpy.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from fad_core.fail_safe import FailSafe
from fad_plant_sim.plant import PlantModel

__all__ = ["replay_hold"]


def replay_hold(params: Mapping[str, float], positions: np.ndarray, speeds: np.ndarray,
                total_forces: np.ndarray, hand_forces: np.ndarray) -> np.ndarray:
    """The carriage positions (m) the hold gives at the plant's samples from the trip
    (index 0, the state it tripped at) on; inputs are those samples' y_e (m), y_e' (m/s),
    total force F (N) and force sensor F_e (N)."""
    if not len(positions) == len(speeds) == len(total_forces) == len(hand_forces) > 0:
        raise ValueError("replay_hold: the recorded samples differ in number or are none")
    hand = positions + hand_forces / params["E"]
    weight = params["M"] * params["g"]
    plant = PlantModel(params, y_h=float(hand[0]))
    plant.x = np.array([positions[0], speeds[0]], dtype=float)
    safe = FailSafe(params)
    safe.trip("replay", float(total_forces[0] - hand_forces[0] + weight), 0.0,
              float(positions[0]))
    path = [float(positions[0])]
    for j in range(1, len(positions)):
        command = safe.command((j - 1) * plant.h, float(plant.x[0]), float(plant.x[1]))
        path.append(plant.step(command, float(hand[j])).y_e)
    return np.array(path)
